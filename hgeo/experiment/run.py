"""Run a table: one run folder per (row, seed), finished runs reused, failures reported.

    RUNS/<table>/<row>/seed<k>/run.json      what the run is (flat config with train.seed = k, evaluations)
    RUNS/<table>/<row>/seed<k>/train/        the `hgeo train` run folder (last.pt, metrics.jsonl)
    RUNS/<table>/<row>/seed<k>/eval/         one metrics JSON (+ submission .pkl) per evaluation
    RUNS/<table>/<row>/seed<k>/log.txt       the worker's output
    RUNS/<table>/<row>/seed<k>/metrics.json  written last: the run is finished
    RUNS/<table>/<row>/seed<k>/error.txt     the one-line cause of a failed run

Each run is a `python -m hgeo.experiment.worker` process; `workers` of them run at once, each with
cores // workers torch threads. A run whose `metrics.json` exists for the same config is reused; an
interrupted one resumes from its `last.pt`; a failed one is reported and the others go on.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from hgeo.dataformat import split_cameras
from hgeo.experiment.protocol import SIMDATA_SPLIT, Protocol, ProtocolError, Table, config_hash, data_hash
from simdata.files import atomic_write_json

EVAL_SPLITS = ('val', 'ood')


@dataclass(frozen=True)
class RunResult:
    """What became of one (row, seed).

    Attributes:
        row / seed: the run.
        path: its folder.
        status: ``reused``, ``done`` or ``failed``.
        seconds: wall time of this invocation (0 when reused).
        error: the one-line cause of a failure ('' otherwise).
    """

    row: str
    seed: int
    path: Path
    status: str
    seconds: float = 0.0
    error: str = ''


def evaluations(table: Table, cameras: tuple[str, ...] = ()) -> list[dict]:
    """The scores every run of `table` gets: val and ood with all views; with `missing_views`, val
    with each of `cameras` (the dataset's: `hgeo.dataformat.split_cameras`) dropped in turn."""
    evs = [{'split': s, 'simdata_split': SIMDATA_SPLIT[s], 'condition': 'all', 'drop': []} for s in EVAL_SPLITS]
    if table.missing_views:
        evs += [{'split': 'val', 'simdata_split': SIMDATA_SPLIT['val'], 'condition': cam, 'drop': [cam]}
                for cam in cameras]
    return evs


def run_spec(protocol: Protocol, table: Table, row: str, seed: int, cameras: tuple[str, ...] = ()) -> dict:
    """The `run.json` of (row, seed); `cameras`: the dataset's, dropped one at a time by `missing_views`."""
    r = table.rows[row]
    config = dict(r.config)
    config['train.eval_interval'] = 0
    key = config_hash({**config, 'untrained': r.untrained, 'data': data_hash(protocol)})
    config['train.seed'] = seed
    return {'protocol': protocol.name, 'protocol_hash': protocol.hash, 'table': table.name, 'row': row,
            'seed': seed, 'untrained': r.untrained, 'overrides': r.overrides, 'config_hash': key,
            'config': config, 'evaluations': evaluations(table, cameras)}


def recorded_cameras(path: Path) -> tuple[str, ...]:
    """The cameras the run at `path` drops one at a time (its `run.json`); `()` without one."""
    try:
        spec = json.loads((Path(path) / 'run.json').read_text())
    except (OSError, ValueError):
        return ()
    return tuple(e['condition'] for e in spec.get('evaluations', ()) if e.get('drop'))


def run_dir(runs: Path, table: str, row: str, seed: int) -> Path:
    return Path(runs) / table / row / f'seed{seed}'


def is_finished(path: Path, spec: dict) -> bool:
    """`metrics.json` exists for the same config and holds every evaluation of `spec`."""
    m = path / 'metrics.json'
    if not m.exists():
        return False
    try:
        metrics = json.loads(m.read_text())
    except (OSError, ValueError):
        return False
    have = {(s, c) for s, conds in metrics.get('scores', {}).items() for c in conds}
    want = {(e['split'], e['condition']) for e in spec['evaluations']}
    return metrics.get('config_hash') == spec['config_hash'] and want <= have


def _prepare_folder(path: Path, spec: dict) -> str:
    """Write `run.json` (a new run) or check the folder holds this run; '' or the reason it cannot."""
    existing = path / 'run.json'
    if existing.exists():
        try:
            old = json.loads(existing.read_text())
        except (OSError, ValueError) as e:
            return f'{existing} is unreadable ({e}); remove the folder'
        if old.get('config_hash') != spec['config_hash'] or old.get('seed') != spec['seed']:
            return (f'{path} holds a run of another config (hash {old.get("config_hash")}, now '
                    f'{spec["config_hash"]}): the row changed; remove the folder or use another --runs')
        (path / 'metrics.json').unlink(missing_ok=True)  # e.g. evaluations were added: score again
    atomic_write_json(existing, spec, indent=2, allow_nan=True)
    return ''


def reuse_training(runs: Path, path: Path, spec: dict) -> Path | None:
    """Copy the training (and the scores) of a finished run of the same config and seed in another table.

    Tables share rows (the models of `core` are those of `missing_views`; `controls` has the full
    model): a run already trained elsewhere under `runs` is copied into `path` (its `train/` and
    `eval/`), so only the evaluations it lacks are made. Returns the donor folder, or None.
    """
    import shutil

    if (path / 'train').exists():
        return None
    for other in sorted(runs.glob(f'*/*/seed{spec["seed"]}/run.json')):
        donor = other.parent
        if donor == path:
            continue
        try:
            metrics = json.loads((donor / 'metrics.json').read_text())
        except (OSError, ValueError):
            continue
        if metrics.get('config_hash') != spec['config_hash'] or not (donor / 'train' / 'last.pt').exists():
            continue
        shutil.copytree(donor / 'train', path / '.train.tmp', dirs_exist_ok=True)
        (path / '.train.tmp').rename(path / 'train')
        if (donor / 'eval').is_dir():
            shutil.copytree(donor / 'eval', path / 'eval', dirs_exist_ok=True)
        return donor
    return None


def available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def check_prepared(protocol: Protocol, data: Path) -> None:
    """Raise `ProtocolError` unless `data` holds what `prepare` made of the protocol's splits."""
    if not (data / 'experiment.json').exists():
        raise ProtocolError(f'--data: {data} holds no prepared experiment data (no experiment.json): '
                            f'run hgeo experiment prepare --protocol {protocol.name} --out {data}')
    prepared = json.loads((data / 'experiment.json').read_text())
    if prepared.get('data_hash') != data_hash(protocol):
        raise ProtocolError(f'--data: {data} was prepared from other splits than {protocol.path} '
                            'experiment.splits (prepare it again into another folder)')


def run_table(protocol: Protocol, table_name: str, data, runs, *, seeds: int | None = None,
              rows: list[str] | None = None, workers: int = 1, echo=print) -> list[RunResult]:
    """Run every (row, seed) of a table that is not finished yet.

    Args:
        seeds: seeds per row (default: the protocol's); the seeds are 0 .. seeds-1.
        rows: only these rows (default: all; the baseline is needed by `report`).
        workers: runs at the same time, each with cores // workers torch threads.
        echo: progress lines go here.

    Returns:
        one `RunResult` per (row, seed), in table order.
    """
    table = protocol.table(table_name)
    names = list(table.rows) if not rows else rows
    unknown = [r for r in names if r not in table.rows]
    if unknown:
        raise ProtocolError(f'--rows: {unknown[0]!r} is not a row of {table_name} ({", ".join(table.rows)})')
    data = Path(data)
    check_prepared(protocol, data)
    cameras = split_cameras(data, SIMDATA_SPLIT['val']) if table.missing_views else ()
    n_seeds = seeds or protocol.seeds
    threads = max(1, available_cores() // max(1, workers))
    results: list[RunResult] = []
    pending = []
    for row in names:
        for seed in range(n_seeds):
            spec = run_spec(protocol, table, row, seed, cameras)
            path = run_dir(runs, table_name, row, seed)
            if is_finished(path, spec):
                results.append(RunResult(row, seed, path, 'reused'))
                echo(f'{row} seed {seed}: reused ({path})')
                continue
            problem = _prepare_folder(path, spec)
            if problem:
                results.append(RunResult(row, seed, path, 'failed', error=problem))
                echo(f'{row} seed {seed}: FAILED: {problem}')
                continue
            donor = reuse_training(Path(runs), path, spec)
            if donor:
                echo(f'{row} seed {seed}: the same run is finished in {donor}: its training and scores are reused')
            pending.append((row, seed, path))
    running: list = []
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), MKL_NUM_THREADS=str(threads))
    try:
        _run_pending(pending, running, results, data, threads, workers, env, echo)
    except BaseException:  # Ctrl-C, SIGTERM (as KeyboardInterrupt), a bug: no worker outlives the parent
        _stop(running)
        raise
    order = {(r, s): i for i, (r, s) in enumerate((r, s) for r in names for s in range(n_seeds))}
    return sorted(results, key=lambda r: order[(r.row, r.seed)])


def _stop(running: list, grace: float = 30.0) -> None:
    """SIGTERM to every running worker, SIGKILL to one still alive after ``grace`` seconds; logs closed.
    A stopped run resumes from its last checkpoint next time."""
    for *_, proc, _log, _t0 in running:
        if proc.poll() is None:
            proc.terminate()
    deadline = time.perf_counter() + grace
    for *_, proc, log, _t0 in running:
        try:
            proc.wait(timeout=max(0.0, deadline - time.perf_counter()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        log.close()


def _run_pending(pending, running, results, data, threads, workers, env, echo) -> None:
    """Start the pending (row, seed) runs, ``workers`` at a time, and record each as it ends."""
    while pending or running:
        while pending and len(running) < max(1, workers):
            row, seed, path = pending.pop(0)
            log = open(path / 'log.txt', 'ab')  # noqa: SIM115 - closed when the process ends
            cmd = [sys.executable, '-m', 'hgeo.experiment.worker', str(path), '--data', str(data),
                   '--threads', str(threads)]
            proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
            running.append((row, seed, path, proc, log, time.perf_counter()))
            echo(f'{row} seed {seed}: started ({threads} threads) -> {path}')
        time.sleep(0.2)
        for item in list(running):
            row, seed, path, proc, log, t0 = item
            if proc.poll() is None:
                continue
            running.remove(item)
            log.close()
            dt = time.perf_counter() - t0
            if proc.returncode == 0 and (path / 'metrics.json').exists():
                results.append(RunResult(row, seed, path, 'done', dt))
                echo(f'{row} seed {seed}: done in {dt:.1f} s')
            else:
                err = path / 'error.txt'
                why = err.read_text().strip() if err.exists() else f'exit status {proc.returncode}'
                results.append(RunResult(row, seed, path, 'failed', dt, why))
                echo(f'{row} seed {seed}: FAILED after {dt:.1f} s: {why} (log: {path / "log.txt"})')

