"""Where segments run: local worker processes or Ray tasks. Both call `simdata.segment.build_segment`.

An executor calls ``on_done(index, record, info)`` or ``on_fail(index, exception)`` in the parent
process for every segment of ``work`` ({index: previous record or None}); the parent alone writes
the manifest. Segments are independent and idempotent, so neither the order in which they finish
nor a retried Ray task changes a byte.
"""

from __future__ import annotations

import os
import signal
import sys
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import get_context

from simdata.job import GenerateJob
from simdata.segment import build_segment

#: Ray: how often a task lost to a dead worker or node is started again (segments are idempotent)
RAY_MAX_RETRIES = 3


#: set in a worker process by its first SIGINT or SIGTERM: the segments queued to it after that start no more
_interrupted = False
#: in a worker process: a segment is being built (an interrupt then stops it, and it cleans up after itself)
_busy = False
#: in a worker process: the pid of the process that started it
_parent = None


def _parent_gone() -> bool:
    return _parent is not None and os.getppid() != _parent


def _on_signal(signum, frame) -> None:
    """A worker's SIGINT / SIGTERM: the first one stops the segment in progress (KeyboardInterrupt; it
    removes what it wrote) and every segment queued after it; later ones, and one that finds the
    worker idle, change nothing more. An idle worker whose parent is gone exits at once."""
    global _interrupted
    first = not _interrupted
    _interrupted = True
    if not _busy:
        if _parent_gone():
            os._exit(128 + signum)
        return
    if first:
        raise KeyboardInterrupt


def _set_parent_death_signal() -> None:
    """Linux: SIGTERM to this worker when its parent dies, even by SIGKILL (prctl PR_SET_PDEATHSIG)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM, 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _init_worker(parent: int) -> None:
    """Worker start: Ctrl-C (SIGINT to the process group) and SIGTERM (the parent's, on its own
    SIGTERM or Ctrl-C, or the kernel's when the parent dies) stop the segment in progress (it cleans up
    after itself) and every segment already queued to this worker, so that the pool shuts down at
    once. A worker whose SIGINT is ignored (a run started in the background) keeps it ignored."""
    global _parent
    _parent = parent
    signal.signal(signal.SIGTERM, _on_signal)
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        signal.signal(signal.SIGINT, _on_signal)
    _set_parent_death_signal()
    if _parent_gone():  # the parent died before the death signal was set
        os._exit(128 + signal.SIGTERM)


def _build_segment(job: GenerateJob, index: int, prev):
    global _busy
    if _interrupted:
        raise KeyboardInterrupt
    _busy = True
    try:
        return build_segment(job, index, prev)
    finally:
        _busy = False
        if _parent_gone():  # nobody to report to: write nothing more
            os._exit(128 + signal.SIGTERM)


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """SIGTERM to every worker of ``pool`` (each stops its segment in progress and skips the queued ones)."""
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        try:
            os.kill(proc.pid, signal.SIGTERM)
        except (ProcessLookupError, AttributeError):
            pass


def run_processes(job: GenerateJob, work: dict, on_done, on_fail) -> None:
    """Segments in ``job.workers`` local processes (spawned: one libsumo and one Mitsuba each)."""
    workers = min(job.workers, max(1, len(work)))
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"), initializer=_init_worker,
                             initargs=(os.getpid(),)) as pool:
        futures: dict = {}
        try:
            for i, prev in work.items():
                futures[pool.submit(_build_segment, job, i, prev)] = i
            pending = set(futures)
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in sorted(finished, key=futures.get):
                    try:
                        result = fut.result()
                    except Exception as exc:  # noqa: BLE001 - one failed segment does not stop the run
                        on_fail(futures[fut], exc)
                    else:
                        on_done(futures[fut], *result)
        except BaseException:  # Ctrl-C, SIGTERM (simdata.cli turns it into KeyboardInterrupt), a bug
            for f in futures:
                f.cancel()
            _stop_workers(pool)  # the pool's exit then waits for them: no worker outlives the run
            raise


def run_ray(job: GenerateJob, work: dict, on_done, on_fail) -> None:
    """Segments as Ray tasks (one CPU each), locally or on the cluster at ``job.ray_address``.

    Every node writes into ``job.out``, so on a cluster it must be a shared file system. A task
    lost with its worker or node is retried (``RAY_MAX_RETRIES``); an error raised by the segment
    itself is deterministic and is reported, not retried.
    """
    import ray

    started = not ray.is_initialized()
    if started:
        ray.init(address=job.ray_address, include_dashboard=False, log_to_driver=False)
    task = ray.remote(num_cpus=1, max_retries=RAY_MAX_RETRIES, retry_exceptions=False)(build_segment)
    pending = {task.remote(job, i, prev): i for i, prev in work.items()}
    try:
        while pending:
            finished, _ = ray.wait(list(pending), num_returns=1)
            index = pending.pop(finished[0])
            try:
                result = ray.get(finished[0])
            except ray.exceptions.RayTaskError as exc:
                on_fail(index, exc.cause if exc.cause is not None else exc)
            except ray.exceptions.RayError as exc:  # worker or node lost beyond the retries
                on_fail(index, exc)
            else:
                on_done(index, *result)
    except BaseException:
        for ref in pending:
            ray.cancel(ref)
        raise
    finally:
        if started:
            ray.shutdown()


EXECUTORS = {"process": run_processes, "ray": run_ray}
