"""simdata.executors: segments run in worker processes, and every segment's result or failure comes back
to the parent as (index, ...), whatever the others do (real SUMO, no render, one frame)."""

import os

import pytest

from simdata.executors import EXECUTORS, run_processes
from simdata.job import GenerateError, GenerateJob


def test_processes_report_every_segment_done_or_failed(tmp_path):
    out = tmp_path / "out"
    (out / "train").mkdir(parents=True)
    (out / "train" / "00001").write_text("a file where the segment folder must go")
    job = GenerateJob(scene="tiny", out=out, split="train", frames=1, segments=2, seed=0, render=False, workers=2)
    done, failed = {}, {}
    run_processes(job, {0: None, 1: None}, lambda i, record, info: done.setdefault(i, (record, info)),
                  lambda i, exc: failed.setdefault(i, exc))
    assert sorted(done) == [0] and sorted(failed) == [1]
    record, info = done[0]
    assert record["segment_id"] == "00000" and (out / "train" / "00000" / "segment.json").is_file()
    assert info["pid"] != os.getpid() and not info["reused"]  # built in a worker process
    assert isinstance(failed[1], GenerateError) and "segment 00001" in str(failed[1])
    assert "NotADirectoryError" in str(failed[1])
    assert EXECUTORS["process"] is run_processes and set(EXECUTORS) == {"process", "ray"}


def test_an_interrupted_worker_starts_no_queued_segment(monkeypatch):
    """After a worker's first Ctrl-C, the segments already queued to it raise at once (the pool shuts
    down without building them) instead of running to the end."""
    from simdata import executors

    calls = []
    monkeypatch.setattr(executors, "build_segment", lambda *a: calls.append(a) or ("record", {}))
    assert executors._build_segment("job", 0, None) == ("record", {})
    monkeypatch.setattr(executors, "_interrupted", False)
    monkeypatch.setattr(executors, "_busy", True)  # the signal arrives while a segment is being built
    with pytest.raises(KeyboardInterrupt):
        executors._on_signal(2, None)
    assert executors._interrupted
    monkeypatch.setattr(executors, "_busy", False)
    with pytest.raises(KeyboardInterrupt):
        executors._build_segment("job", 1, None)
    assert calls == [("job", 0, None)]
