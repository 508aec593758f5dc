"""``run_table`` stops its worker processes when it is interrupted (Ctrl-C, or SIGTERM through
``hgeo experiment run``): none outlives it."""

from __future__ import annotations

import subprocess

import pytest


def test_an_interrupt_stops_the_running_workers(prepared, tiny_protocol, tmp_path, monkeypatch):
    from hgeo.experiment import pool
    from hgeo.experiment import run as run_mod
    from hgeo.experiment.protocol import load_protocol

    started = []
    popen = subprocess.Popen

    def spy(*args, **kwargs):
        started.append(popen(*args, **kwargs))
        return started[-1]

    monkeypatch.setattr(pool.subprocess, "Popen", spy)  # the pool starts the workers

    def echo(line):
        if len(started) == 2:  # both workers started: interrupt, as Ctrl-C would in the parent
            raise KeyboardInterrupt

    protocol = load_protocol(tiny_protocol)
    with pytest.raises(KeyboardInterrupt):
        run_mod.run_table(protocol, "priors", prepared, tmp_path / "runs", seeds=1, rows=["baseline", "noisy"],
                          workers=2, echo=echo)
    assert len(started) == 2
    assert all(p.returncode is not None for p in started)  # stopped and reaped before run_table returned
