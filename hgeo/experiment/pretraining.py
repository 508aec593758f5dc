"""The `pretraining` table of `hgeo experiment`: does a model pretrained on our scenes learn a shifted
target from few frames faster than the same model trained from scratch on those frames?

The protocol's `[experiment.pretraining]` table says what is pretrained, on which targets it is
fine-tuned and for how long:

    [experiment.pretraining]
    pretrain = { "model.bev_neck" = 4 }   # overrides of the run config: the pretrained model
    pretrain_steps = 4000                 # its steps on the protocol's train split
    steps = 500                           # steps of every fine-tuning and from-scratch run
    every = 100                           # steps between the learning curves' points (target val)
    frames = [10, 30, 100]                # target frames: the first N of the target's train split
    finetune = { "train.lr" = 1e-3 }      # overrides of the fine-tuning runs
    scratch = {}                          # overrides of the runs from scratch
    freeze = { none = [] }                # fine-tuning variants: name -> train.freeze (modules)

    [experiment.pretraining.shifts.family]   # a target: a new family, rig or look
    scene = "configs/experiments/scenes/cpu_roundabout.toml"
    train_segments = 100                  # one frame each (train_frames), seed `seed`
    val_segments = 8                      # val_frames each, seed `seed + 1`: networks the target
    val_frames = 10                       #   train split does not have
    seed = 120
    subset = ""                           # subset_A renders the seven Argoverse 2 cameras
    set = {}                              # scene overrides (simdata generate --set)

`hgeo experiment prepare` writes each target into `DATA/shifts/<name>/` (an OpenLane-V2 root with a
train and a val split, its prior cache, the constant and nearest-prior references of its val split
copied from its train split, `references/val.json`, and `shift.json`). Runs, each a `hgeo.experiment.worker`:

    RUNS/pretraining/pretrain/seed<k>/             pretrain_steps on the protocol's train split
    RUNS/pretraining/<shift>/zero_shot/seed<k>/    the pretrained weights on the target, no step
    RUNS/pretraining/<shift>/scratch_<n>/seed<k>/  `steps` from the seeded initial weights, n frames
    RUNS/pretraining/<shift>/finetune_<freeze>_<n>/seed<k>/   `steps` from pretrain seed k

Fine-tuning and scratch share the seed, the frames and the steps, so their difference is paired.
`--pretrained TEMPLATE` (`{seed}` in the path) fine-tunes checkpoints trained elsewhere instead of
the `pretrain` runs; its model config must be the table's, which is checked before any run.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated

from hgeo.experiment.pool import Finished, Job, available_cores, run_pool
from hgeo.experiment.protocol import (
    Protocol,
    ProtocolError,
    Row,
    Table,
    _plain,
    config_hash,
    run_config,
    scene_path,
)
from hgeo.experiment.run import RunResult, _prepare_folder, check_prepared, is_finished, run_spec
from simdata.tomlconfig import ConfigError, Number, build, flatten, show

TABLE = 'pretraining'
#: the target metrics of the table and its figure
METRICS = ('DET_l', 'TOP_ll', 'OLS')
VERDICT_METRICS = ('DET_l', 'OLS')
#: what a fine-tuning run may differ in from its checkpoint's model without losing tensors silently
ALLOWED_MODEL_DIFFERENCES = ('model.num_cams',)


def _at_least(low: int):
    return Annotated[int, Number(low, integer=True)]


@dataclass(frozen=True)
class ShiftSpec:
    """One `[experiment.pretraining.shifts.NAME]` table: a target the pretrained model is moved to.

    Attributes:
        scene: scene preset name or TOML path (relative to the repository root).
        train_segments: segments of the target's train split (the fine-tuning frames are its first N).
        val_segments: segments of the target's held-out val split.
        seed: `simdata generate --seed` of the train split; val uses `seed + 1`.
        train_frames: frames per train segment.
        val_frames: frames per val segment.
        subset: `simdata generate --subset` ('': the scene's rig; `subset_A`: seven Argoverse 2 cameras).
        set: scene overrides, `{dotted key: value}` (`{"appearance.look" = "heldout"}`).
        name: the table's name.
    """

    scene: str
    train_segments: _at_least(1)
    val_segments: _at_least(1)
    seed: _at_least(0)
    train_frames: _at_least(1) = 1
    val_frames: _at_least(1) = 10
    subset: str = ''
    set: dict = field(default_factory=dict)
    name: str = field(default='', metadata={'toml': False})

    def splits(self) -> dict:
        """`{simdata split: (segments, frames, seed)}` of the target."""
        return {'train': (self.train_segments, self.train_frames, self.seed),
                'val': (self.val_segments, self.val_frames, self.seed + 1)}

    def hash(self) -> str:
        """sha256 (hex, 16 digits) of what the target's data depends on, its scene file included."""
        import hashlib

        h = hashlib.sha256(json.dumps([self.scene, self.splits(), self.subset, self.set], sort_keys=True).encode())
        p = Path(scene_path(self.scene))
        if p.is_file():
            h.update(p.read_bytes())
        return h.hexdigest()[:16]


@dataclass(frozen=True)
class PretrainingSpec:
    """The `[experiment.pretraining]` table (see the module docstring).

    Attributes:
        shifts: `{name: ShiftSpec}`.
        frames: target frame counts, each a fine-tuning and a from-scratch run per seed.
        steps: steps of every fine-tuning and from-scratch run.
        every: steps between the learning curves' points; divides `steps`.
        pretrain: overrides of the protocol's run config that make the pretrained model.
        pretrain_steps: its steps on the protocol's train split.
        finetune: overrides of the fine-tuning runs.
        scratch: overrides of the from-scratch runs.
        freeze: fine-tuning variants, `{name: [top-level modules]}` (`train.freeze`).
    """

    shifts: dict[str, ShiftSpec]
    frames: tuple[int, ...]
    steps: _at_least(1)
    every: _at_least(1)
    pretrain: dict = field(default_factory=dict)
    pretrain_steps: _at_least(1) = 1500
    finetune: dict = field(default_factory=dict)
    scratch: dict = field(default_factory=dict)
    freeze: dict = field(default_factory=lambda: {'none': []})


@dataclass(frozen=True)
class Pretraining:
    """A checked `[experiment.pretraining]`: the configs every run of the table trains with.

    Attributes:
        spec: the table as written.
        pretrain: the pretrained model's flat config (without `train.seed`).
        finetune: `{freeze name: flat config}` of the fine-tuning runs (without steps' frame count).
        scratch: the flat config of the runs from scratch.
    """

    spec: PretrainingSpec
    pretrain: dict
    finetune: dict
    scratch: dict

    @property
    def shifts(self) -> dict:
        return self.spec.shifts


def parse(protocol: Protocol) -> Pretraining | None:
    """The protocol file's `[experiment.pretraining]` (`protocol.pretraining`, as read), checked; None
    without one.

    Raises:
        ProtocolError: a bad key or value, naming the file and the key.
    """
    table = protocol.pretraining
    if table is None:
        return None
    source = str(protocol.path)
    where = 'experiment.pretraining'
    try:
        spec = build(PretrainingSpec, table, where, source)
    except ConfigError as e:
        raise ProtocolError(str(e)) from None
    if not spec.shifts:
        raise ProtocolError(f'{source}: {where}.shifts: expected at least one target table')
    if not spec.frames or any(not isinstance(n, int) or n < 1 for n in spec.frames):
        raise ProtocolError(f'{source}: {where}.frames: expected frame counts >= 1, got {show(list(spec.frames))}')
    if spec.steps % spec.every:
        raise ProtocolError(f'{source}: {where}.every: {spec.every} must divide steps ({spec.steps}): '
                            'the curves end at the last step')
    shifts = {}
    for name, s in spec.shifts.items():
        if max(spec.frames) > s.train_segments * s.train_frames:
            raise ProtocolError(f'{source}: {where}.shifts.{name}.train_segments: {s.train_segments} x '
                                f'{s.train_frames} frames, fewer than frames = {max(spec.frames)}')
        shifts[name] = ShiftSpec(**{**s.__dict__, 'name': name})
    if not spec.freeze:
        raise ProtocolError(f'{source}: {where}.freeze: expected at least one variant (none = [])')
    run = protocol.run
    pretrain = flatten(spec.pretrain)
    base = {**pretrain, 'train.steps': spec.pretrain_steps}
    pre_cfg = run_config(run, base, f'{source} {where}.pretrain').flat()
    finetune = {}
    for variant, modules in spec.freeze.items():
        if not isinstance(modules, list) or not all(isinstance(m, str) for m in modules):
            raise ProtocolError(f'{source}: {where}.freeze.{variant}: expected a list of module names, got {show(modules)}')
        over = {**pretrain, **flatten(spec.finetune), 'train.freeze': modules, 'train.steps': spec.steps}
        finetune[variant] = run_config(run, over, f'{source} {where}.finetune (freeze {variant})').flat()
    over = {**pretrain, **flatten(spec.scratch), 'train.steps': spec.steps}
    scratch = run_config(run, over, f'{source} {where}.scratch').flat()
    for cfg in (pre_cfg, scratch, *finetune.values()):
        cfg.pop('train.seed')
    import dataclasses
    return Pretraining(dataclasses.replace(spec, shifts=shifts), pre_cfg, finetune, scratch)


def shift_data(data, shift: str) -> Path:
    """The folder `prepare` writes target `shift` into: DATA/shifts/<shift>."""
    return Path(data) / 'shifts' / shift


def prepare_shifts(protocol: Protocol, data, workers: int = 1, echo=print, progress: bool = False) -> list[Path]:
    """Generate (or resume) every target of the table into `shift_data`, cache its priors for the
    table's prior config, and write `shift.json` (the target's hash) last."""
    from hgeo.prior_score import cache_priors, unrendered
    from simdata.files import atomic_write_json
    from simdata.invoke import GenerateCommandError, generate
    from simdata.tomlconfig import toml_value

    table = parse(protocol)
    if table is None:
        return []
    out = []
    for name, s in table.shifts.items():
        root = shift_data(data, name)
        for split, (segments, frames, seed) in s.splits().items():
            echo(f'pretraining target {name}: simdata generate {s.scene} --split {split} --segments {segments} '
                 f'--frames {frames} --seed {seed}' + (f' --subset {s.subset}' if s.subset else '')
                 + ''.join(f" --set '{k}={toml_value(v)}'" for k, v in s.set.items()))
            try:
                generate(scene_path(s.scene), root, split=split, segments=segments, frames=frames, seed=seed,
                         workers=workers, sets=s.set, subset=s.subset or None, progress=progress)
            except GenerateCommandError as e:
                raise ProtocolError(f'experiment.pretraining.shifts.{name}: {e}') from None
        cfg = _data_config(protocol, table.pretrain)
        problem = unrendered(root, ['train', 'val'], cfg.prior.source, cfg.subset)
        if problem:
            echo(f'pretraining target {name}: prior cache not written: {problem}')
        elif cfg.prior.source != 'none' and cfg.prior.cache:
            res = cache_priors(root, cfg, ['train', 'val'], progress=progress, desc=f'prior {name}')
            echo(f'pretraining target {name}: prior cache {res["key"]}: {res["written"]} written, {res["kept"]} kept')
        refs = shift_references(root, cfg)
        echo(f'pretraining target {name}: references on val: ' + ', '.join(
            f'{k} DET_l {v["metrics"]["DET_l"]:.4f} TOP_ll {v["metrics"]["TOP_ll"]:.4f}' for k, v in refs.items()))
        atomic_write_json(root / 'shift.json', {'shift': name, 'hash': s.hash(), 'scene': s.scene,
                                                'splits': s.splits(), 'subset': s.subset, 'set': s.set}, indent=2)
        out.append(root)
    return out


def _data_config(protocol: Protocol, flat: dict):
    from hgeo.train.config import Config
    return Config.from_flat({**flat, 'train.seed': 0}, str(protocol.path)).data


def check_shift(root: Path, shift: ShiftSpec) -> None:
    """Raise `ProtocolError` unless `root` holds what `prepare` made of `shift`."""
    marker = root / 'shift.json'
    try:
        prepared = json.loads(marker.read_text())
    except (OSError, ValueError):
        raise ProtocolError(f'--data: {root} holds no prepared target {shift.name} (no readable shift.json): run '
                            'hgeo experiment prepare first') from None
    if prepared.get('hash') != shift.hash():
        raise ProtocolError(f'--data: {root} was prepared from another experiment.pretraining.shifts.{shift.name} '
                            '(prepare again into another folder)')


@dataclass(frozen=True)
class PlannedRun:
    """One run of the table.

    Attributes:
        shift: the target ('' for a pretraining run).
        arm: `pretrain`, `zero_shot`, `scratch` or `finetune_<freeze>`.
        frames: the target frames it trains on (0: pretraining, zero-shot).
        seed: train.seed; fine-tuning starts from the pretrained model of the same seed.
        path: its folder.
        data: the OpenLane-V2 root it trains and is scored on.
        spec: its `run.json`.
    """

    shift: str
    arm: str
    frames: int
    seed: int
    path: Path
    data: Path
    spec: dict


def row_name(arm: str, frames: int) -> str:
    return arm if not frames else f'{arm}_{frames}'


def pretrained_path(runs, seed: int, template: str | None) -> Path:
    """The checkpoint fine-tuning of `seed` starts from: `template` with `{seed}`, or the table's own
    pretraining run."""
    if template:
        return Path(template.format(seed=seed))
    return Path(runs) / TABLE / 'pretrain' / f'seed{seed}' / 'train' / 'last.pt'


def plan(protocol: Protocol, data, runs, *, seeds: int | None = None, shifts: list[str] | None = None,
         frames: list[int] | None = None, freeze: list[str] | None = None,
         pretrained: str | None = None) -> list[PlannedRun]:
    """Every run of the table, pretraining first (none with `pretrained`), in a fixed order.

    Raises:
        ProtocolError: an unknown shift, frame count or freeze variant.
    """
    table = parse(protocol)
    if table is None:
        raise ProtocolError(f'{protocol.path}: no [experiment.pretraining] table')
    names = _pick(shifts, list(table.shifts), '--shifts')
    counts = _pick(frames, list(table.spec.frames), '--frames')
    variants = _pick(freeze, list(table.finetune), '--freeze')
    runs = Path(runs)
    n_seeds = seeds or protocol.seeds
    out = []
    if not pretrained:
        row = Row('pretrain', {}, False, table.pretrain)
        t = Table(TABLE, {'pretrain': row}, 'pretrain', False)
        for seed in range(n_seeds):
            out.append(PlannedRun('', 'pretrain', 0, seed, runs / TABLE / 'pretrain' / f'seed{seed}', Path(data),
                                  run_spec(protocol, t, 'pretrain', seed)))
    for name in names:
        shift = table.shifts[name]
        root = shift_data(data, name)
        arms = [('zero_shot', 0, next(iter(table.finetune.values())), True)]  # untrained: freeze is moot
        for n in counts:
            arms.append(('scratch', n, table.scratch, False))
            arms += [(f'finetune_{v}', n, table.finetune[v], False) for v in variants]
        for arm, n, base, untrained in arms:
            for seed in range(n_seeds):
                init = None if arm == 'scratch' else str(pretrained_path(runs, seed, pretrained))
                spec = _target_spec(protocol, name, shift, arm, n, seed, base, untrained, init, table.spec.every)
                out.append(PlannedRun(name, arm, n, seed, runs / TABLE / name / row_name(arm, n) / f'seed{seed}',
                                      root, spec))
    return out


def _pick(chosen, available: list, flag: str) -> list:
    if not chosen:
        return available
    bad = [c for c in chosen if c not in available]
    if bad:
        raise ProtocolError(f'{flag}: {bad[0]!r} is not in the table (expected some of '
                            f'{", ".join(map(str, available))})')
    return list(chosen)


def _target_spec(protocol: Protocol, shift_name: str, shift: ShiftSpec, arm: str, frames: int, seed: int,
                 base: dict, untrained: bool, init_from: str | None, every: int) -> dict:
    config = dict(base)
    config.update({'train.frames': frames, 'train.eval_interval': 0 if untrained else every,
                   'train.eval_split': 'val', 'train.ckpt_interval': every})
    key = config_hash({**config, 'untrained': untrained, 'init_from': init_from, 'data': shift.hash()})
    config['train.seed'] = seed
    return {'protocol': protocol.name, 'protocol_hash': protocol.hash, 'table': TABLE, 'shift': shift_name,
            'row': row_name(arm, frames), 'arm': arm, 'frames': frames, 'seed': seed, 'untrained': untrained,
            'init_from': init_from, 'overrides': {}, 'config_hash': key, 'config': config,
            'evaluations': [{'split': 'val', 'simdata_split': 'val', 'condition': 'all', 'drop': []}]}


def check_pretrained(table: Pretraining, path: Path) -> None:
    """Refuse a checkpoint whose model config differs from the fine-tuning runs' (its tensors would be
    skipped, and the runs would be trained from scratch under the fine-tuning's name)."""
    from hgeo.train.checkpoint import load_checkpoint

    try:
        saved = load_checkpoint(path)['config']
    except (OSError, KeyError, RuntimeError, ValueError) as e:
        raise ProtocolError(f'--pretrained: cannot read {path}: {e}') from None
    want = next(iter(table.finetune.values()))
    for k in sorted(k for k in want if k.startswith('model.') and k not in ALLOWED_MODEL_DIFFERENCES):
        if _plain(saved.get(k)) != _plain(want[k]):
            raise ProtocolError(f'--pretrained: {path} has {k} = {saved.get(k)!r}, the table\'s fine-tuning has '
                                f'{want[k]!r}: set experiment.pretraining.pretrain to the checkpoint\'s model')


def run_pretraining(protocol: Protocol, data, runs, *, seeds: int | None = None, shifts: list[str] | None = None,
                    frames: list[int] | None = None, freeze: list[str] | None = None,
                    pretrained: str | None = None, workers: int = 1, echo=print) -> list[RunResult]:
    """Run every unfinished run of the table: the pretraining runs first, then the targets' runs
    (each target's zero-shot, scratch and fine-tuning runs of every seed).

    Returns:
        one `RunResult` per run (row `<shift>/<row>`), in plan order.
    """
    planned = plan(protocol, data, runs, seeds=seeds, shifts=shifts, frames=frames, freeze=freeze,
                   pretrained=pretrained)
    table = parse(protocol)
    if not pretrained:
        check_prepared(protocol, Path(data))
    for name in {p.shift for p in planned if p.shift}:
        check_shift(shift_data(data, name), table.shifts[name])
    if pretrained:
        for seed in sorted({p.seed for p in planned}):
            check_pretrained(table, pretrained_path(runs, seed, pretrained))
    threads = max(1, available_cores() // max(1, workers))
    results: list[RunResult] = []
    waves = [[p for p in planned if p.arm == 'pretrain'], [p for p in planned if p.arm != 'pretrain']]
    for wave in waves:
        pending = []
        for p in wave:
            label = f'{p.shift}/{p.spec["row"]}' if p.shift else 'pretrain'
            if is_finished(p.path, p.spec):
                results.append(RunResult(label, p.seed, p.path, 'reused'))
                echo(f'{label} seed {p.seed}: reused ({p.path})')
                continue
            if p.spec.get('init_from') and not Path(p.spec['init_from']).exists():
                why = f'no pretrained checkpoint {p.spec["init_from"]}'
                results.append(RunResult(label, p.seed, p.path, 'failed', error=why))
                echo(f'{label} seed {p.seed}: FAILED: {why}')
                continue
            problem = _prepare_folder(p.path, p.spec)
            if problem:
                results.append(RunResult(label, p.seed, p.path, 'failed', error=problem))
                echo(f'{label} seed {p.seed}: FAILED: {problem}')
                continue
            pending.append((label, p))
        jobs = [Job((label, p), [sys.executable, '-m', 'hgeo.experiment.worker', str(p.path), '--data',
                                 str(p.data), '--threads', str(threads)], p.path / 'log.txt', threads)
                for label, p in pending]

        def started(job: Job) -> None:
            label, p = job.key
            echo(f'{label} seed {p.seed}: started ({threads} threads) -> {p.path}')

        def ended(f: Finished) -> None:
            label, p = f.job.key
            if f.returncode == 0 and (p.path / 'metrics.json').exists():
                results.append(RunResult(label, p.seed, p.path, 'done', f.seconds))
                echo(f'{label} seed {p.seed}: done in {f.seconds:.1f} s')
            else:
                err = p.path / 'error.txt'
                why = err.read_text().strip() if err.exists() else f'exit status {f.returncode}'
                results.append(RunResult(label, p.seed, p.path, 'failed', f.seconds, why))
                echo(f'{label} seed {p.seed}: FAILED after {f.seconds:.1f} s: {why} (log: {p.path / "log.txt"})')

        run_pool(jobs, workers, started, ended)
    order = {id(p): i for i, p in enumerate(planned)}
    by_path = {p.path: p for p in planned}
    return sorted(results, key=lambda r: order[id(by_path[r.path])])


__all__ = [
    'PlannedRun',
    'Pretraining',
    'PretrainingSpec',
    'ShiftSpec',
    'check_pretrained',
    'check_shift',
    'parse',
    'plan',
    'prepare_shifts',
    'pretrained_path',
    'run_pretraining',
    'shift_data',
]


def references_file(root: Path) -> Path:
    """Where `shift_references` keeps a target's references: `<target>/references/val.json`."""
    return Path(root) / 'references' / 'val.json'


def shift_references(root, data_cfg, progress: bool = False) -> dict:
    """The constant and nearest-prior references (`hgeo.experiment.references`) of a target's val split,
    copied from its whole train split, computed into `references_file` or read from it while its
    inputs are unchanged; `{'constant': {...}, 'nearest_prior': {...}}`, each with `metrics`."""
    from hgeo.experiment.references import CONST_FRAMES, MAX_SHIFT_M, compute_references, reference_inputs
    from simdata.files import atomic_write_json

    path = references_file(root)
    inputs = reference_inputs(root, 'val', data_cfg, CONST_FRAMES, MAX_SHIFT_M)
    try:
        stored = json.loads(path.read_text())
        if stored.get('inputs') == inputs:
            return stored['references']
    except (OSError, ValueError):
        pass
    refs = compute_references(root, 'val', data_cfg, CONST_FRAMES, MAX_SHIFT_M, progress)
    atomic_write_json(path, {'inputs': inputs, 'references': refs}, indent=1)
    return json.loads(json.dumps(refs))
