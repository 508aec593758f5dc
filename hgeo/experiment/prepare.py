"""`hgeo experiment prepare`: a protocol's benchmark data, generated through simdata.

    DATA/train/ ... DATA/val/ ... DATA/test/     train, held-out val, out-of-distribution val (`ood`,
                                                 written as simdata's `test` split)
    DATA/experiment.json                         the protocol, its data hash, each split's inputs and
                                                 GT group statistics

Each split is `simdata generate` of its scene with its own seed (`[experiment.splits.*]`), so
segment seeds, and with them the networks, differ between splits; `prepare` checks that no SUMO
network (`sumo/segment.net.xml`) of one split appears in another. Preparing again resumes: segments
whose files match their checksums are kept, so the bytes are the same.

A row with the learned prior (``"data.prior.source" = "learned"``) whose ``data.prior.segmenter`` is a
relative path names a file of DATA: ``prepare`` trains that segmenter on the train split's rendered
labels (``hgeo segmenter train`` with ``[experiment] segmenter_config``, default
``configs/segmenter.toml``) when it is not there yet, and the runs read it from DATA
(``hgeo.experiment.worker``).

Then ``prepare`` caches the IPM prior of every frame of every split (``cache_priors``), once per
distinct prior config the runs read (the baseline's ``[data]`` and each row's: ``prior_configs``), in
``{split}/{seg}/prior/{key}/{ts}.npz``, which ``OpenLaneDataset`` reads instead of rebuilding the
prior for every run; preparing again keeps the frames whose cache is valid. The cache is not part of
simdata's segment checksums, so it never makes ``--resume`` rebuild a segment.

The group statistics are those of GCL's grouping (`hgeo.models.gcl.group_lanes`, with the
protocol's `[model.gcl]`) applied to each frame's GT centerlines as the model sees them (11 points,
the first `data.max_lanes`): curved, G_l1, G_l2, and the frames where the contrastive term has
negatives (two non-empty groups).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from hgeo.experiment.protocol import SIMDATA_SPLIT, SPLITS, Protocol, ProtocolError, data_hash
from simdata.files import atomic_write_json
from simdata.invoke import GenerateCommandError, generate, simdata_env  # noqa: F401 - simdata_env: hgeo.sweep

LANE_STRIDE = 20  # 201-point JSON centerlines -> 11 points, as hgeo.data.dataset


def simdata_generate(scene: str, out: Path, split: str, segments: int, frames: int, seed: int, *,
                     workers: int = 1, progress: bool = False, where: str = '', cwd=None) -> None:
    """`simdata generate --resume` of `segments` x `frames` of `scene` into `out`/`split`
    (`simdata.invoke.generate`: the command line, so hgeo uses simdata's public interface only).

    Args:
        where: what the error names (a protocol or sweep key).
        cwd: the working folder of simdata (relative `scene` and `out` are taken from there).

    Raises:
        ProtocolError: simdata failed; its last error line and the command to reproduce it.
    """
    try:
        generate(scene, out, split=split, segments=segments, frames=frames, seed=seed, workers=workers,
                 progress=progress, cwd=cwd)
    except GenerateCommandError as e:
        raise ProtocolError(f'{where}: {e}') from None


def generate_split(protocol: Protocol, name: str, data: Path, workers: int = 1, progress: bool = False) -> None:
    """`simdata_generate` of one protocol split into `data`.

    Raises:
        ProtocolError: simdata failed; its last error line and the command to reproduce it.
    """
    s = protocol.splits[name]
    simdata_generate(s.scene_path, data, SIMDATA_SPLIT[name], s.segments, s.frames, s.seed, workers=workers,
                     progress=progress, where=f'experiment.splits.{name}')


def network_hashes(data: Path, split: str) -> dict:
    """`{sha256 of segment.net.xml: segment id}` of a simdata split."""
    out = {}
    for net in sorted((data / split).glob('*/sumo/segment.net.xml')):
        out[hashlib.sha256(net.read_bytes()).hexdigest()] = net.parents[1].name
    return out


def check_disjoint(data: Path) -> None:
    """Raise `ProtocolError` when a SUMO network appears in two splits."""
    seen: dict = {}
    for name in SPLITS:
        split = SIMDATA_SPLIT[name]
        for h, seg in network_hashes(data, split).items():
            if h in seen:
                raise ProtocolError(f'{data}: segment {split}/{seg} has the network of {seen[h]}: '
                                    'the splits share a network (give the splits other seeds or wider scene ranges)')
            seen[h] = f'{split}/{seg}'


def group_statistics(data: Path, split: str, gcl_cfg, max_lanes: int) -> dict:
    """GT lane groups of a simdata split: frames, lanes, curved, G_l1, G_l2, frames with negatives."""
    import numpy as np
    import torch

    from hgeo.models.gcl import CURVED, STRAIGHT_1, group_lanes

    counts = {'frames': 0, 'lanes': 0, 'curved': 0, 'G_l1': 0, 'G_l2': 0, 'frames_with_negatives': 0}
    for info in sorted((data / split).glob('*/info/*.json')):
        if info.name.endswith('-ls.json'):
            continue
        ann = json.loads(info.read_text())['annotation']
        lanes = [np.asarray(lane['points'], np.float64)[::LANE_STRIDE] for lane in ann.get('lane_centerline', [])]
        lanes = lanes[:max_lanes]
        counts['frames'] += 1
        if not lanes:
            continue
        t = torch.from_numpy(np.stack(lanes))
        g = group_lanes(t, torch.ones(len(lanes), dtype=torch.bool), gcl_cfg)
        n = [int((g == k).sum()) for k in (CURVED, STRAIGHT_1, STRAIGHT_1 + 1)]
        counts['lanes'] += len(lanes)
        counts['curved'] += n[0]
        counts['G_l1'] += n[1]
        counts['G_l2'] += n[2]
        counts['frames_with_negatives'] += int(sum(x > 0 for x in n) >= 2)
    return counts


def describe(name: str, stats: dict) -> str:
    f = max(1, stats['frames'])
    return (f'{name}: {stats["frames"]} frames, {stats["lanes"]} lanes: {stats["curved"]} curved, '
            f'{stats["G_l1"]} G_l1, {stats["G_l2"]} G_l2; {stats["frames_with_negatives"]} frames '
            f'({100 * stats["frames_with_negatives"] / f:.0f} %) with two groups or more')


def learned_segmenters(protocol: Protocol) -> list[str]:
    """The relative `data.prior.segmenter` paths (files of DATA) of the protocol's learned-prior rows."""
    found = set()
    for table in protocol.tables.values():
        for row in table.rows.values():
            path = row.config.get('data.prior.segmenter') or ''
            if row.config.get('data.prior.source') == 'learned' and path and not Path(path).is_absolute():
                if Path(path).name != 'last.pt' or '..' in Path(path).parts:
                    raise ProtocolError(f'{protocol.path}: table {table.name}, row {row.name}: data.prior.segmenter '
                                        f'{path!r}: expected DIR/last.pt inside the prepared data (hgeo segmenter '
                                        'train --out DIR writes DIR/last.pt), or an absolute path')
                found.add(path)
    return sorted(found)


def segmenter_config(protocol: Protocol) -> Path:
    """`[experiment] segmenter_config` of the protocol file (default `hgeo.experiment.protocol.SEGMENTER_CONFIG`)."""
    value = protocol.segmenter_config
    if not Path(value).is_file():
        raise ProtocolError(f'{protocol.path}: experiment.segmenter_config: expected a segmenter TOML file '
                            f'(configs/segmenter.toml), got {value!r}')
    return Path(value)


def train_segmenters(protocol: Protocol, data: Path, echo=print) -> None:
    """Train the segmenter of every learned-prior row whose checkpoint is not in `data` yet."""
    from hgeo.segmenter.config import SegmenterConfig
    from hgeo.segmenter.train import train

    wanted = learned_segmenters(protocol)
    config = segmenter_config(protocol) if wanted else None
    for rel in wanted:
        ckpt = Path(data) / rel
        if ckpt.exists():
            echo(f'{rel}: kept')
            continue
        echo(f'{rel}: hgeo segmenter train --data {data} --out {ckpt.parent} --config {config}')
        train(SegmenterConfig.load(config), Path(data), ckpt.parent, log=echo)


def prior_configs(protocol: Protocol, data) -> list:
    """The distinct prior configs whose priors the protocol's runs read: the baseline's `[data]` and
    every table row's, as `(what, DataConfig)`, one per prior cache key, in protocol order.

    Left out: the rows that read no prior (`data.prior.source = "none"`, `data.prior.control = "zero"`,
    `data.prior.cache = false`) and a learned prior whose segmenter is not there (its runs report it).
    A learned prior's relative segmenter is the one `prepare` trains inside `data`.
    """
    from hgeo.data.dataset import prior_cache_key
    from hgeo.experiment.worker import data_segmenter
    from hgeo.train.config import Config

    candidates = [('the baseline', protocol.config())]
    for table in protocol.tables.values():
        for row in table.rows.values():
            candidates.append((f'{table.name}.{row.name}', Config.from_flat(row.config, str(protocol.path))))
    seen, out = set(), []
    for what, cfg in candidates:
        d = data_segmenter(cfg, data).data
        if d.prior.source == 'none' or d.prior.control == 'zero' or not d.prior.cache:
            continue
        try:
            key = prior_cache_key(d)
        except (OSError, ValueError):  # a learned prior's missing segmenter
            continue
        if key not in seen:
            seen.add(key)
            out.append((what, d))
    return out


def cache_priors(protocol: Protocol, data: Path, echo=print, progress: bool = False) -> list[dict]:
    """Write the prior cache (`hgeo.prior_score.cache_priors`: `{split}/{seg}/prior/{key}/{ts}.npz`) of
    every split for each of `prior_configs`; frames whose cache is valid are kept. A config whose
    prior the data cannot give (`hgeo.prior_score.unrendered`: no rendered `semantic/` for `gt`) is
    left out with a line saying why."""
    from hgeo.prior_score import cache_priors as write_cache
    from hgeo.prior_score import unrendered

    splits = [SIMDATA_SPLIT[name] for name in SPLITS]
    done = []
    for what, cfg in prior_configs(protocol, data):
        problem = unrendered(data, splits, cfg.prior.source, cfg.subset)
        if problem:  # e.g. splits generated without rendering: the runs compute (or fail) on their own
            echo(f'prior cache ({cfg.prior.source} prior of {what}): not written: {problem}')
            continue
        res = write_cache(data, cfg, splits, progress=progress, desc=f'prior {cfg.prior.source}')
        echo(f'prior cache ({cfg.prior.source} prior of {what}, key {res["key"]}): {res["written"]} frames '
             f'written, {res["kept"]} kept')
        done.append({'source': cfg.prior.source, 'row': what, **res})
    return done


def prepare(protocol: Protocol, data, workers: int | None = None, echo=print, progress: bool = False) -> dict:
    """Generate (or resume) the three splits, check them, write and return `DATA/experiment.json`."""
    data = Path(data)
    marker = data / 'experiment.json'
    if marker.exists():
        old = json.loads(marker.read_text())
        if old.get('data_hash') != data_hash(protocol):
            raise ProtocolError(f'--out: {data} holds the data of other splits (protocol {old.get("protocol")!r}); '
                                'prepare into another folder')
    cfg = protocol.config()
    record = {'protocol': protocol.name, 'protocol_file': protocol.path.name, 'data_hash': data_hash(protocol),
              'splits': {}}
    for name in SPLITS:
        s = protocol.splits[name]
        echo(f'{name}: simdata generate {s.scene} --segments {s.segments} --frames {s.frames} --seed {s.seed} '
             f'--split {SIMDATA_SPLIT[name]}')
        generate_split(protocol, name, data, workers or protocol.workers, progress)
    check_disjoint(data)
    train_segmenters(protocol, data, echo)
    cache_priors(protocol, data, echo, progress)
    for name in SPLITS:
        s = protocol.splits[name]
        stats = group_statistics(data, SIMDATA_SPLIT[name], cfg.model.gcl, cfg.data.max_lanes)
        record['splits'][name] = {'simdata_split': SIMDATA_SPLIT[name], 'scene': s.scene, 'segments': s.segments,
                                  'frames': s.frames, 'seed': s.seed, 'groups': stats}
        echo(describe(name, stats))
    atomic_write_json(marker, record, indent=2)
    return record
