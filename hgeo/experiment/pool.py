"""Child processes with pinned torch threads, a few at a time: the runs of `hgeo experiment run`
and of the benchmarks that train several configs (benchmarks/overfit.py, overfit_ladder.py).

Each `Job` is a command whose output goes to its log file; its process gets ``OMP_NUM_THREADS``
and ``MKL_NUM_THREADS`` set to the job's thread count (the command pins torch itself, e.g.
``--threads``), so ``workers`` jobs at once share the cores without spinning against each other.
"""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class Job:
    """One child process.

    Attributes:
        key: what the caller knows the job by (returned with its result).
        cmd: the command line.
        log: the file its stdout and stderr are appended to.
        threads: its OMP / MKL thread count.
        env: more environment variables for it.
    """

    key: object
    cmd: list
    log: Path
    threads: int = 1
    env: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Finished:
    """A job that ended. Attributes: job; returncode; seconds: its wall time."""

    job: Job
    returncode: int
    seconds: float


def available_cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def pinned_env(threads: int, extra: dict | None = None) -> dict:
    """This process's environment with ``threads`` OMP / MKL threads (and ``extra``)."""
    return {**os.environ, 'OMP_NUM_THREADS': str(threads), 'MKL_NUM_THREADS': str(threads), **(extra or {})}


def stop(running: list, grace: float = 30.0) -> None:
    """SIGTERM to every running child, SIGKILL to one still alive after ``grace`` seconds; logs closed.
    ``running``: ``(job, process, log file, start time)`` tuples. A stopped experiment run resumes from
    its last checkpoint next time."""
    for _job, proc, _log, _t0 in running:
        if proc.poll() is None:
            proc.terminate()
    deadline = time.perf_counter() + grace
    for _job, proc, log, _t0 in running:
        try:
            proc.wait(timeout=max(0.0, deadline - time.perf_counter()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()


def run_pool(jobs, workers: int = 1, on_start: Callable[[Job], None] | None = None,
             on_done: Callable[[Finished], None] | None = None, poll_s: float = 0.2) -> list[Finished]:
    """Run ``jobs`` with at most ``workers`` at a time, in order; every job runs even when others fail.
    An exception in the parent (Ctrl-C, SIGTERM turned into ``KeyboardInterrupt``) stops the running
    children (`stop`) before it propagates.

    Returns:
        one `Finished` per job, in the order they ended (``on_done`` sees each as it ends).
    """
    pending, running, done = list(jobs), [], []
    try:
        while pending or running:
            while pending and len(running) < max(1, workers):
                job = pending.pop(0)
                Path(job.log).parent.mkdir(parents=True, exist_ok=True)
                log = open(job.log, 'ab')  # noqa: SIM115 - closed when the process ends
                proc = subprocess.Popen(job.cmd, stdout=log, stderr=subprocess.STDOUT, env=pinned_env(job.threads, job.env))
                running.append((job, proc, log, time.perf_counter()))
                if on_start is not None:
                    on_start(job)
            time.sleep(poll_s)
            for item in list(running):
                job, proc, log, t0 = item
                if proc.poll() is None:
                    continue
                running.remove(item)
                log.close()
                finished = Finished(job, proc.returncode, time.perf_counter() - t0)
                done.append(finished)
                if on_done is not None:
                    on_done(finished)
    except BaseException:  # Ctrl-C, SIGTERM (as KeyboardInterrupt), a bug: no child outlives the parent
        stop(running)
        raise
    return done
