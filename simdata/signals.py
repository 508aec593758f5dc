"""SIGTERM handled as Ctrl-C: what a scheduler, ``timeout`` or ``kill`` sends stops a command the way
an interrupt does (its workers stopped, unfinished work removed), instead of killing the parent at
once and leaving its worker processes running. Used by ``simdata generate`` and ``hgeo experiment run``.
"""

from __future__ import annotations

import contextlib
import signal
import threading


class Terminated(KeyboardInterrupt):
    """Raised in the main thread by the first SIGTERM inside ``sigterm_interrupts()``."""


@contextlib.contextmanager
def sigterm_interrupts():
    """While the block runs, the first SIGTERM raises ``Terminated`` (a ``KeyboardInterrupt``) in the
    main thread; later ones are ignored while the block cleans up. The previous handler is restored
    after. Outside the main thread (where no handler can be set) the block runs unchanged."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    fired = []

    def on_term(signum, frame):
        if not fired:
            fired.append(signum)
            raise Terminated

    before = signal.signal(signal.SIGTERM, on_term)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, before)


__all__ = ["Terminated", "sigterm_interrupts"]
