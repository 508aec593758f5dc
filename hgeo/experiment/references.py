"""Reference predictors: the scores a model of the `hgeo experiment` protocol has to beat.

Both copy training frames' GT, with no learning and no camera image, and are scored with the
OpenLane-V2 centerline metrics (`hgeo.metrics.evaluate_centerline`) on a held-out split's GT
(`hgeo.train.evaluate.gt_collection`):

* **constant**: one training frame's centerlines and lane-lane topology, copied with confidence 1
  into every frame of the split (no traffic elements); `frames` training frames spread evenly over
  the split are tried and the best (by DET_l) is reported, with the median. A model that does not
  beat it has learnt a fixed layout.
* **nearest prior**: per frame, the lanes and lane-lane topology of the training frame whose
  road-structure prior (`prior_bev`, read through `hgeo.data.OpenLaneDataset` with the run's data
  config, so any `data.prior.source`) is nearest, moved by the best shift (no traffic elements).
  Nearness is the IoU of the binarised priors: a cell is set when the evidence of **any** prior class
  exceeds `THRESHOLD` (the classes OR'ed into one road-structure mask), maximised over the integer
  cell shifts up to `max_shift_m` metres in x and y, rounded to whole cells (`DataConfig.cell_size`;
  ±3 m is ±6 cells of the default 0.512 m grid). The copied lanes move by the best shift in metres
  (ego frame). This is what retrieving a layout by its prior alone scores: a model that uses the
  prior and the images should beat it. (With an empty prior, `data.prior.source = "none"`, every
  IoU is 0 and every frame gets the first training frame.)

* **untrained**: the model as `hgeo train` initialises it, seeded by `train.seed`
  (`untrained_checkpoint`): what training has to improve on.

`hgeo experiment references` (`write_references`) computes both for a protocol split and writes
`DATA/references/{split}.json`, reused while its inputs (data, prior config, parameters) stay the
same; `load_references` reads it back.
"""

from __future__ import annotations

import hashlib
import json
import statistics
import time
from pathlib import Path

import numpy as np

METRICS = ('DET_l', 'TOP_ll', 'DET_t', 'TOP_lt', 'OLS')
#: prior evidence above which a BEV cell counts as road structure (as `hgeo prior` scores it)
THRESHOLD = 0.5
#: largest shift, metres in x and in y, that the nearest-prior search tries
MAX_SHIFT_M = 3.0
#: training frames the constant predictor tries
CONST_FRAMES = 8
#: bump when the references' definition changes: stored files are recomputed
VERSION = 1


def copied_prediction(annotation: dict, shift_m: tuple[float, float] = (0.0, 0.0)) -> dict:
    """A frame's GT centerlines and lane-lane topology as a prediction, confidence 1, no traffic elements.

    Args:
        annotation: a GT frame's `annotation` (`gt_collection`: `lane_centerline` with (11, 3) points,
            `topology_lclc`).
        shift_m: (dx, dy) metres added to every point's x and y (ego frame).

    Returns:
        `{'predictions': {...}}` of one frame in the submission format (`hgeo.train.submission`).
    """
    lanes = []
    for i, lane in enumerate(annotation['lane_centerline']):
        pts = np.array(lane['points'], dtype=np.float32)
        pts[:, 0] += shift_m[0]
        pts[:, 1] += shift_m[1]
        lanes.append({'id': i, 'points': pts, 'confidence': 1.0})
    n = len(lanes)
    topo = np.asarray(annotation['topology_lclc'], dtype=np.float32).reshape(n, n)
    return {'predictions': {'lane_centerline': lanes, 'traffic_element': [], 'topology_lclc': topo,
                            'topology_lcte': np.zeros((n, 0), dtype=np.float32)}}


def score(gt: dict, results: dict, split: str, method: str) -> dict:
    """`{metric: float}` of per-frame `results` against `gt` (`evaluate_centerline` of `submission`)."""
    from hgeo.metrics import evaluate_centerline
    from hgeo.train.submission import submission

    m = evaluate_centerline(gt, submission(results, method), split=split)
    return {k: float(m[k]) for k in METRICS}


def untrained_checkpoint(cfg, path) -> Path:
    """A step-0 checkpoint at `path` of the model as `hgeo train` initialises it (seeded by `cfg.train.seed`)."""
    from hgeo.train.checkpoint import save_checkpoint
    from hgeo.train.factory import build_model
    from hgeo.train.loop import seed_everything

    seed_everything(cfg.train.seed)
    model, _, _ = build_model(cfg.model)
    save_checkpoint(path, model=model, optimizer=None, scheduler=None, step=0, config_flat=cfg.flat())
    return Path(path)


def constant_sources(source_gt: dict, frames: int = CONST_FRAMES) -> list:
    """The `frames` source tokens the constant guess tries: evenly spread over the sorted tokens of
    `source_gt`, without repeats."""
    tokens = sorted(source_gt)
    picks = [tokens[i] for i in np.linspace(0, len(tokens) - 1, min(frames, len(tokens))).round().astype(int)]
    return list(dict.fromkeys(picks))


def constant_predictor(data_root, frames: int = CONST_FRAMES, split: str = 'val',
                       source_split: str = 'train') -> dict:
    """The constant guess: one `source_split` frame's lanes copied into every `split` frame.

    Args:
        data_root: a dataset with the `data_dict_*_{split}.pkl` GT collections of both splits.
        frames: source frames tried, evenly spread over the sorted tokens of `source_split`.
        split, source_split: the simdata split scored, and the one the lanes are copied from.

    Returns:
        `{'best': {'source': token, **metrics} of the best source frame by DET_l, 'median_DET_l',
        'median_TOP_ll', 'frames': k, 'rows': [{'source', **metrics}] per source frame}`.
    """
    from hgeo.train.evaluate import gt_collection

    source_gt = gt_collection(data_root, source_split)
    gt = gt_collection(data_root, split)
    rows = []
    for src in constant_sources(source_gt, frames):
        pred = copied_prediction(source_gt[src]['annotation'])
        rows.append({'source': list(map(str, src)), **score(gt, {t: pred for t in gt}, split, 'constant')})
    best = max(rows, key=lambda r: r['DET_l'])
    return {'best': best, 'median_DET_l': statistics.median(r['DET_l'] for r in rows),
            'median_TOP_ll': statistics.median(r['TOP_ll'] for r in rows), 'frames': len(rows), 'rows': rows}


def prior_masks(data_root, split: str, data_cfg, threshold: float = THRESHOLD, progress: bool = False):
    """The binarised road-structure priors of a split, as `OpenLaneDataset` yields them.

    Args:
        data_cfg: the `hgeo.data.DataConfig` of the run (its prior source, grid and cache).
        threshold: a cell is set when any class's `prior_bev` evidence exceeds it.

    Returns:
        (tokens `[(split, segment, timestamp)]`, masks (n, H, W) bool).
    """
    from tqdm import tqdm

    from hgeo.data import OpenLaneDataset

    ds = OpenLaneDataset(data_root, split, data_cfg, with_images=False)
    masks = np.zeros((len(ds), *data_cfg.bev_size), bool)
    for i in tqdm(range(len(ds)), desc=f'priors {split}', disable=not progress, leave=False):
        masks[i] = (ds[i]['prior_bev'] > threshold).any(0).numpy()
    return [tuple(t) for t in ds.tokens], masks


def shift_grid(max_shift_m: float, cell_size: tuple[float, float]) -> np.ndarray:
    """(S, 2) int cell shifts (rows, columns) up to `max_shift_m` metres in x and in y, rounded to whole
    cells (3 m on 0.512 m cells: ±6), the smallest first ((0, 0) leads, so ties go to the smaller shift)."""
    mr, mc = (round(max_shift_m / c) for c in cell_size)
    grid = np.array([(r, c) for r in range(-mr, mr + 1) for c in range(-mc, mc + 1)], dtype=np.int64)
    order = np.lexsort((grid[:, 1], grid[:, 0], np.abs(grid).max(1), np.abs(grid).sum(1)))
    return grid[order]


def cells_to_metres(shift: np.ndarray, cell_size: tuple[float, float]) -> np.ndarray:
    """(..., 2) cell shifts (rows, columns) of BEV content -> (..., 2) (dx, dy) metres in the ego frame.

    Row 0 of the BEV grid is the front (+x) and column 0 the left (+y) (`hgeo.data.ipm`), so content that
    moves down `dr` rows and right `dc` columns moves by `(-dr * cell_x, -dc * cell_y)`."""
    return -np.asarray(shift, np.float64) * np.asarray(cell_size, np.float64) + 0.0  # no -0.0


def best_shifts(query: np.ndarray, library: np.ndarray, shifts: np.ndarray):
    """For each query mask, the library mask and shift of the highest IoU.

    For a shift (dr, dc) the library mask is moved by dr rows and dc columns (content leaving the
    raster is lost) and its IoU with the query taken; all pairs at once, one matrix product per shift
    over the crop that holds every set cell (plus the largest shift).

    Args:
        query: (nq, H, W) bool.  library: (nl, H, W) bool.
        shifts: (S, 2) int cell shifts, in order of preference (`shift_grid`): on equal IoU the earlier
            shift wins, then the lower library index.

    Returns:
        (index (nq,) int of the library mask, shift (nq, 2) int cells, iou (nq,) float). A query with
        no set cell (IoU 0 with everything) gets library mask 0 and the first shift.
    """
    import torch

    nq, nl = len(query), len(library)
    best_iou, best_idx = np.zeros(nq), np.zeros(nq, np.int64)
    best_shift = np.tile(shifts[0], (nq, 1)) if nq else np.zeros((0, 2), np.int64)
    occupied = np.concatenate([query, library]).any(0)
    if not nq or not nl or not occupied.any():
        return best_idx, best_shift, best_iou
    H, W = occupied.shape
    m = int(np.abs(shifts).max())
    rows, cols = np.nonzero(occupied.any(1))[0], np.nonzero(occupied.any(0))[0]
    r0, r1 = max(0, rows[0] - m), min(H, rows[-1] + 1 + m)
    c0, c1 = max(0, cols[0] - m), min(W, cols[-1] + 1 + m)
    h, w = r1 - r0, c1 - c0
    q = torch.from_numpy(query[:, r0:r1, c0:c1].reshape(nq, -1).astype(np.float32))
    lib = torch.nn.functional.pad(torch.from_numpy(library[:, r0:r1, c0:c1].astype(np.float32)), (m, m, m, m))
    q_count = q.sum(1, keepdim=True)
    for dr, dc in shifts.tolist():
        # moved[r, c] = library[r - dr, c - dc]: inside the crop, exactly the cells still on the raster
        moved = lib[:, m - dr: m - dr + h, m - dc: m - dc + w].reshape(nl, -1)
        inter = q @ moved.T
        union = q_count + moved.sum(1)[None, :] - inter
        iou = torch.where(union > 0, inter / union.clamp(min=1), torch.zeros(())).double().numpy()
        idx = iou.argmax(1)
        val = iou[np.arange(nq), idx]
        better = val > best_iou
        best_iou[better], best_idx[better], best_shift[better] = val[better], idx[better], (dr, dc)
    return best_idx, best_shift, best_iou


def nearest_prior_predictor(data_root, data_cfg, split: str = 'val', source_split: str = 'train',
                            max_shift_m: float = MAX_SHIFT_M, threshold: float = THRESHOLD,
                            progress: bool = False) -> dict:
    """The nearest-prior guess: each `split` frame gets the lanes of the `source_split` frame whose
    binarised prior has the highest IoU with its own over the shifts of `shift_grid`, moved by that shift.

    Args:
        data_root: the dataset.  data_cfg: the run's `DataConfig` (which prior, which grid).
        split, source_split: the simdata split scored and the one the lanes are copied from (the same
            split: every frame finds itself at shift 0).
        max_shift_m: the largest shift tried, metres in x and y.
        threshold: prior evidence above which a cell is set.

    Returns:
        `{'metrics': {...}, 'frames', 'mean_iou', 'median_iou', 'mean_shift_m', 'shifted_frames',
        'matches': [{'token', 'source', 'iou', 'shift_m': [dx, dy]}], 'seconds': {'priors', 'search'}}`.
    """
    from hgeo.train.evaluate import gt_collection

    t0 = time.perf_counter()
    src_tokens, src_masks = prior_masks(data_root, source_split, data_cfg, threshold, progress)
    if split == source_split:
        tokens, masks = src_tokens, src_masks
    else:
        tokens, masks = prior_masks(data_root, split, data_cfg, threshold, progress)
    t1 = time.perf_counter()
    shifts = shift_grid(max_shift_m, data_cfg.cell_size)
    idx, shift, iou = best_shifts(masks, src_masks, shifts)
    t2 = time.perf_counter()
    metres = cells_to_metres(shift, data_cfg.cell_size)
    source_gt = gt_collection(data_root, source_split)
    gt = gt_collection(data_root, split)
    results, matches = {}, []
    for k, token in enumerate(tokens):
        src = src_tokens[idx[k]]
        dxy = (float(metres[k, 0]), float(metres[k, 1]))
        if token in gt:
            results[token] = copied_prediction(source_gt[src]['annotation'], dxy)
        matches.append({'token': list(token), 'source': list(src), 'iou': round(float(iou[k]), 6),
                        'shift_m': [round(dxy[0], 6), round(dxy[1], 6)]})
    gt = {t: v for t, v in gt.items() if t in results}
    dist = np.hypot(metres[:, 0], metres[:, 1]) if len(metres) else np.zeros(0)
    return {'metrics': score(gt, results, split, 'nearest_prior'), 'frames': len(results),
            'mean_iou': float(iou.mean()) if len(iou) else 0.0,
            'median_iou': float(np.median(iou)) if len(iou) else 0.0,
            'mean_shift_m': float(dist.mean()) if len(dist) else 0.0,
            'shifted_frames': int((dist > 0).sum()), 'matches': matches,
            'seconds': {'priors': round(t1 - t0, 3), 'search': round(t2 - t1, 3)}}


# ------------------------------------------------------------------ the protocol's stored references

def references_path(data, split: str) -> Path:
    """`DATA/references/{split}.json` (`split`: a protocol split, `val` or `ood`)."""
    return Path(data) / 'references' / f'{split}.json'


def load_references(data, split: str) -> dict | None:
    """The stored references of a protocol split (`write_references`' JSON), or None when there are none.

    Returns:
        `{'split', 'simdata_split', 'inputs', 'references': {'constant': {...}, 'nearest_prior': {...}}}`;
        every reference has `'metrics': {DET_l, TOP_ll, DET_t, TOP_lt, OLS}`.
    """
    path = references_path(data, split)
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _gt_files(data: Path, split: str) -> list[Path]:
    return [p for p in sorted(data.glob(f'data_dict_*_{split}.pkl')) if not p.name.endswith('_lanesegnet.pkl')]


def reference_inputs(data, simdata_split: str, data_cfg, const_frames: int, max_shift_m: float) -> dict:
    """What the stored references of a dataset depend on: the GT collections of train and the split
    (sha256), the prior config (cache key), the parameters and `VERSION` (`write_references` adds the
    protocol's data hash)."""
    from hgeo.data.dataset import prior_cache_key

    data = Path(data)
    digests = {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
               for s in dict.fromkeys(('train', simdata_split)) for p in _gt_files(data, s)}
    return {'version': VERSION, 'gt': digests, 'prior_key': prior_cache_key(data_cfg),
            'prior_source': data_cfg.prior.source, 'const_frames': const_frames, 'max_shift_m': max_shift_m,
            'threshold': THRESHOLD}


def compute_references(data, simdata_split: str, data_cfg, const_frames: int = CONST_FRAMES,
                       max_shift_m: float = MAX_SHIFT_M, progress: bool = False) -> dict:
    """Both references of one simdata split, from the `train` split.

    Returns:
        `{'constant': {'metrics', 'best', 'median_DET_l', ...}, 'nearest_prior': {'metrics', ...}}`
        with the wall time of each under `seconds`.
    """
    t = time.perf_counter()
    const = constant_predictor(data, const_frames, simdata_split, 'train')
    const = {'metrics': {k: const['best'][k] for k in METRICS}, **const,
             'seconds': round(time.perf_counter() - t, 3)}
    t = time.perf_counter()
    nearest = nearest_prior_predictor(data, data_cfg, simdata_split, 'train', max_shift_m, progress=progress)
    nearest['seconds']['total'] = round(time.perf_counter() - t, 3)
    return {'constant': const, 'nearest_prior': nearest}


def summary_line(name: str, ref: dict) -> str:
    """`name: DET_l 0.1234 TOP_ll 0.0123 OLS 0.2345` (and what it copies)."""
    m = ref['metrics']
    extra = (f'best of {ref["frames"]} training frames, median DET_l {ref["median_DET_l"]:.4f}'
             if 'median_DET_l' in ref else
             f'{ref["frames"]} frames, mean prior IoU {ref["mean_iou"]:.3f}, mean shift {ref["mean_shift_m"]:.2f} m')
    return f'{name}: DET_l {m["DET_l"]:.4f} TOP_ll {m["TOP_ll"]:.4f} OLS {m["OLS"]:.4f} ({extra})'


def write_references(protocol, data, split: str = 'val', const_frames: int = CONST_FRAMES,
                     max_shift_m: float = MAX_SHIFT_M, progress: bool = False) -> tuple[dict, bool]:
    """The references of a protocol split, computed into `DATA/references/{split}.json` (atomically) or
    read from it when its inputs are unchanged.

    Args:
        protocol: a `hgeo.experiment.protocol.Protocol`; its baseline `[data]` is the prior config.
        data: the prepared data (`hgeo experiment prepare`).
        split: a protocol split other than train (`val`, `ood`).

    Returns:
        (the stored dict, as `load_references` reads it; True when it was reused).

    Raises:
        ProtocolError: an unknown split, or data that `prepare` has not written from these splits.
    """
    from hgeo.experiment.protocol import SIMDATA_SPLIT, ProtocolError, data_hash
    from hgeo.experiment.run import check_prepared
    from hgeo.experiment.worker import data_segmenter
    from simdata.files import atomic_write_json

    data = Path(data)
    if split not in SIMDATA_SPLIT or split == 'train':
        raise ProtocolError(f'--split: expected one of {", ".join(s for s in SIMDATA_SPLIT if s != "train")}, '
                            f'got {split!r}')
    check_prepared(protocol, data)
    simdata_split = SIMDATA_SPLIT[split]
    cfg = data_segmenter(protocol.config(), data).data
    inputs = {'data_hash': data_hash(protocol), **reference_inputs(data, simdata_split, cfg, const_frames,
                                                                    max_shift_m)}
    stored = load_references(data, split)
    if stored is not None and stored.get('inputs') == inputs:
        return stored, True
    record = {'protocol': protocol.name, 'split': split, 'simdata_split': simdata_split, 'source_split': 'train',
              'inputs': inputs,
              'references': compute_references(data, simdata_split, cfg, const_frames, max_shift_m, progress)}
    atomic_write_json(references_path(data, split), record, indent=1)
    return json.loads(json.dumps(record)), False
