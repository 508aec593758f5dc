import os
import signal
import time

import pytest

from simdata.signals import Terminated, sigterm_interrupts


def test_sigterm_raises_once_inside_the_block_and_the_handler_is_restored():
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Terminated), sigterm_interrupts():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(30)  # interrupted at once
    assert signal.getsignal(signal.SIGTERM) is before
    with sigterm_interrupts():  # a second SIGTERM, while the first one's cleanup runs, changes nothing
        with pytest.raises(Terminated):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(30)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.2)
    assert issubclass(Terminated, KeyboardInterrupt)  # every Ctrl-C path handles it
