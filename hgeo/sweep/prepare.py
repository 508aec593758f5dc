"""`hgeo sweep prepare`: one held-out set per factor value, generated through simdata.

    DATA/v<i>/scene.toml    the base scene with the fixed keys and value i applied (`overrides.apply`)
    DATA/v<i>/set.json      what the set is (scene overrides, segments, frames, seed), written last
    DATA/v<i>/val/...       `simdata generate` of that scene (split val), run inside DATA/v<i>
    DATA/base/...           the one set of an evaluation factor (`eval.*`), every value scores it
    DATA/sweep.json         the sweep, each set's segment seeds and whether the values share networks

Every set is generated with the sweep's `seed`, so segment i has the same seed at every value: the
factor is applied on top of the same sampled segment. Where the factor does not change the road
(traffic, looks, calibration, resolution) the SUMO networks are the same file at every value
(`sweep.json` `same_networks`); lanes and curvature change them, by design. simdata runs in the set's
folder with relative paths, so preparing twice (anywhere) gives the same bytes; preparing again
resumes (simdata `--resume` keeps the segments whose files match their checksums).
"""

from __future__ import annotations

import json
from pathlib import Path

from hgeo.experiment.prepare import network_hashes, simdata_generate
from hgeo.experiment.protocol import ProtocolError
from hgeo.sweep.overrides import apply
from hgeo.sweep.sweepfile import Sweep, SweepError
from simdata.files import atomic_write, atomic_write_json

SPLIT = 'val'


def scene_text(sweep: Sweep, index: int) -> str:
    """The scene file of set `index`: the base scene's table with the set's overrides, as TOML."""
    import tomllib

    import tomli_w

    base = tomllib.loads(sweep.base.read_text())
    try:
        table = apply(base, sweep.scene_overrides(index))
    except ValueError as e:
        raise SweepError(f'{sweep.path}: sweep.factor.values[{index}]: {e} in {sweep.base}') from None
    head = f'# {sweep.base.name} with {json.dumps(sweep.scene_overrides(index), sort_keys=True)} (hgeo sweep {sweep.name})\n'
    return head + tomli_w.dumps(table)


def set_record(sweep: Sweep, index: int) -> dict:
    """The `set.json` of set `index`: what its data is made of."""
    import hashlib

    return {'scene_overrides': sweep.scene_overrides(index), 'base': sweep.base.name,
            'base_sha256': hashlib.sha256(sweep.base.read_bytes()).hexdigest(), 'segments': sweep.segments,
            'frames': sweep.frames, 'seed': sweep.seed, 'split': SPLIT}


def segment_seeds(set_dir: Path) -> dict:
    """`{segment id: seed}` of a generated set (its `segment.json` files)."""
    return {p.parent.name: json.loads(p.read_text())['seed'] for p in sorted((set_dir / SPLIT).glob('*/segment.json'))}


def check_prepared(sweep: Sweep, data: Path) -> None:
    """Raise `SweepError` unless `data` holds every set of `sweep` as `prepare` made it."""
    for i, name in enumerate(sweep.set_names):
        record = data / name / 'set.json'
        if not record.exists():
            raise SweepError(f'--data: {data} has no set {name} (no {record}): run hgeo sweep prepare '
                             f'--sweep {sweep.path} --out {data}')
        if json.loads(record.read_text()) != set_record(sweep, i):
            raise SweepError(f'--data: {data / name} was prepared from another sweep file or base scene '
                             f'(its set.json differs): prepare it again with hgeo sweep prepare')


def check_scenes(sweep: Sweep, data: Path, names: list[str]) -> None:
    """Read every set's `scene.toml` with simdata's scene reader (`simdata check`) before any is generated.

    Raises:
        SweepError: the reader's one-line error, prefixed with the sweep file and the value it came from.
    """
    import subprocess
    import sys

    from hgeo.experiment.prepare import simdata_env

    paths = [f'{name}/scene.toml' for name in names]
    proc = subprocess.run([sys.executable, '-m', 'simdata.cli', 'check', *paths], cwd=data, env=simdata_env(),
                          capture_output=True, text=True, check=False)
    if proc.returncode == 0:
        return
    lines = [line.strip() for line in proc.stderr.splitlines() if line.strip()]
    why = lines[-1].removeprefix('simdata: error: ') if lines else f'simdata check: exit status {proc.returncode}'
    bad = next((n for n in names if why.startswith(f'{n}/scene.toml')), None)
    if sweep.factor.evaluation or bad is None:
        raise SweepError(f'{sweep.path}: sweep.base / sweep.set: {why}')
    raise SweepError(f'{sweep.path}: sweep.factor.values[{sweep.set_names.index(bad)}]: {why}')


def prepare(sweep: Sweep, data, workers: int | None = None, echo=print, progress: bool = False) -> dict:
    """Generate (or resume) every set of `sweep` under `data`; write and return `DATA/sweep.json`.

    Every set's scene is read by simdata's scene reader before the first is generated.

    Raises:
        SweepError: a folder holds a set of another sweep, or simdata refused a set's scene (its
            one-line error, naming the key, prefixed with the sweep file and value).
    """
    data = Path(data)
    first = {name: sweep.set_names.index(name) for name in sweep.set_names}  # set -> its first value
    for name, i in first.items():
        set_dir = data / name
        marker = set_dir / 'set.json'
        if marker.exists() and json.loads(marker.read_text()) != set_record(sweep, i):
            raise SweepError(f'--out: {set_dir} holds a set of another sweep (its set.json differs): '
                             'prepare into another folder')
        set_dir.mkdir(parents=True, exist_ok=True)
        atomic_write(set_dir / 'scene.toml', scene_text(sweep, i).encode())
    check_scenes(sweep, data, list(first))
    sets: dict = {}
    for name, i in first.items():
        set_dir = data / name
        record = set_record(sweep, i)
        marker = set_dir / 'set.json'
        what = 'every value' if sweep.factor.evaluation else json.dumps(sweep.factor.values[i])
        echo(f'{name} ({what}): simdata generate scene.toml --segments {sweep.segments} --frames {sweep.frames} '
             f'--seed {sweep.seed}')
        where = f'{sweep.path}: sweep.factor.values[{i}]' if not sweep.factor.evaluation else f'{sweep.path}: sweep.base'
        try:
            simdata_generate('scene.toml', '.', SPLIT, sweep.segments, sweep.frames, sweep.seed,
                             workers=workers or sweep.workers, progress=progress, where=where, cwd=set_dir)
        except ProtocolError as e:
            raise SweepError(str(e)) from None
        atomic_write_json(marker, record, indent=2)
        sets[name] = {'values': [v for j, v in enumerate(sweep.factor.values) if sweep.set_names[j] == name],
                      'segment_seeds': segment_seeds(set_dir),
                      'networks': sorted(network_hashes(set_dir, SPLIT))}
    seeds = {json.dumps(s['segment_seeds'], sort_keys=True) for s in sets.values()}
    if len(seeds) > 1:
        raise SweepError(f'{data}: the sets have different segment seeds (a value changed the sampled '
                         'segments); expected the same seeds at every value')
    summary = {'sweep': sweep.name, 'sweep_file': sweep.path.name, 'sweep_hash': sweep.hash,
               'factor': {'keys': list(sweep.factor.keys), 'values': list(sweep.factor.values),
                          'axis': list(sweep.factor.axis), 'label': sweep.factor.label},
               'sets': sets, 'same_seeds': True,
               'same_networks': len({tuple(s['networks']) for s in sets.values()}) == 1}
    atomic_write_json(data / 'sweep.json', summary, indent=2)
    return summary
