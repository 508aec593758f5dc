"""Where centerline DET_l is lost: localisation, scoring, duplicates, per-layer error, match stability.

A diagnostic, not an OpenLane-V2 metric (docs/metrics.md, "Diagnostic"). Every distance is in metres
in the ego frame. The Fréchet distance is the one DET_l thresholds: the devkit's discrete Fréchet
distance times its ego-distance relaxation (`hgeo.metrics.prefilter.relaxation_factors`), here
without the devkit's Chamfer mask, which only hides pairs at >= 3 m (Chamfer <= Fréchet): below
3 m every distance is DET_l's own. `hgeo diagnose` writes `diagnostic.json` and `diagnostic.png`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hgeo.metrics.centerline import LANE_THRESHOLDS
from hgeo.metrics.detection import detection_ap
from hgeo.metrics.distances import pairwise_frechet
from hgeo.metrics.io import centerline_gt, load_pair, value_budget
from hgeo.metrics.matching import confidence_order, greedy_match
from hgeo.metrics.prefilter import centerline_matrix, relaxation_factors
from hgeo.metrics.validation import check_submission
from simdata.files import atomic_write_figure, atomic_write_json

RECALL_THRESHOLDS_M = (1.0, 2.0, 3.0, 5.0)
MATCH_RADIUS_M = LANE_THRESHOLDS[-1]  # 3 m: the largest DET_l threshold
SCORE_THRESHOLD = 0.3
CURVE_THRESHOLDS_M = np.round(np.arange(0.0, 6.0 + 1e-9, 0.1), 1)
HISTOGRAM_EDGES_M = np.arange(0.0, 5.0 + 1e-9, 0.25)
SUMMARY_COLUMNS = ('median_matched_frechet_m', 'recall_3m', 'det_l_beyond_recall0')


# --------------------------------------------------------------------------- submissions against GT

def frechet_matrix(gts: list, preds: list) -> np.ndarray:
    """Relaxed discrete Fréchet distance of every (GT, prediction) pair, as DET_l computes it, unmasked.

    Args:
        gts: G GT centerlines (n, 3), metres.
        preds: P predicted centerlines (m, 3), metres.

    Returns:
        float64 (G, P) metres.
    """
    if len(gts) == 0:
        return np.zeros((0, len(preds)))
    return pairwise_frechet(gts, preds) * relaxation_factors(gts)[:, None]


def lane_frames(gt, submission, split: str | None = 'auto') -> list[dict]:
    """The centerlines of a submission and of its GT, frame by frame, read and checked as
    `hgeo.metrics.evaluate_centerline` reads them.

    Args:
        gt: collected GT `.pkl`, dataset directory or `{token: frame}` dict.
        submission: submission `.pkl` or dict.
        split: the GT split to take (`hgeo.metrics.io.load_pair`: 'auto', None for all, or a name).

    Returns:
        One dict per GT frame: 'token'; 'gts' (G arrays (n, 3)); 'preds' (P arrays (m, 3)); 'conf'
        (P confidences, as the submission gives them); 'frechet' (G, P) from `frechet_matrix`.

    Raises:
        SubmissionError / GroundTruthError: as `evaluate_centerline`.
    """
    gt, sub = load_pair(gt, submission, 'centerline', 20, split)
    tokens = list(gt)
    preds = check_submission(sub, tokens, 'centerline', value_budget(submission))
    frames = []
    for token in tokens:
        gts, p = centerline_gt(gt, token)['lanes'], preds[token]
        frames.append({'token': token, 'gts': gts, 'preds': p['lanes'], 'conf': p['lane_conf'],
                       'frechet': frechet_matrix(gts, p['lanes'])})
    return frames


def min_frechet(frames: list[dict]) -> np.ndarray:
    """Per GT lane, the smallest Fréchet distance to any prediction of its frame (scores ignored).

    Args:
        frames: from `lane_frames`.

    Returns:
        float64 (total GT lanes,) metres; inf for a GT lane whose frame has no prediction.
    """
    per = [f['frechet'].min(axis=1) if f['frechet'].shape[1] else np.full(len(f['gts']), np.inf) for f in frames]
    return np.concatenate(per) if per else np.zeros(0)


def recall(minima: np.ndarray, threshold: float) -> float:
    """Fraction of GT lanes with a prediction closer than `threshold` metres (strictly, as DET_l).

    Args:
        minima: (N,) from `min_frechet`.
        threshold: metres.

    Returns:
        The fraction; nan without GT lanes.
    """
    return float(np.mean(minima < threshold)) if len(minima) else float('nan')


def localisation(minima: np.ndarray, thresholds=RECALL_THRESHOLDS_M) -> dict:
    """How close the predictions come to the GT lanes, whatever their scores.

    Args:
        minima: (N,) per-GT minimum Fréchet distances from `min_frechet`.
        thresholds: metres at which to report the recall.

    Returns:
        {'gt_lanes', 'recall': {'1m': ..., ...}, 'median_min_frechet_m', 'recall_curve': {'thresholds_m',
        'recall'}, 'histogram': {'edges_m', 'counts', 'beyond'}} ('beyond': lanes at >= the last edge).
    """
    inside = minima[minima < HISTOGRAM_EDGES_M[-1]]
    return {
        'gt_lanes': len(minima),
        'recall': {f'{t:g}m': recall(minima, t) for t in thresholds},
        'median_min_frechet_m': float(np.median(minima)) if len(minima) else float('nan'),
        'recall_curve': {'thresholds_m': CURVE_THRESHOLDS_M.tolist(),
                         'recall': [recall(minima, t) for t in CURVE_THRESHOLDS_M]},
        'histogram': {'edges_m': HISTOGRAM_EDGES_M.tolist(),
                      'counts': np.histogram(inside, HISTOGRAM_EDGES_M)[0].tolist(),
                      'beyond': int(len(minima) - len(inside))},
    }


def summary(frames: list[dict]) -> dict:
    """The continuous columns of the experiment reports (`SUMMARY_COLUMNS`).

    Args:
        frames: from `lane_frames`.

    Returns:
        {'median_matched_frechet_m': median over GT lanes of the min Fréchet distance to any prediction,
        'recall_3m': fraction of GT lanes with a prediction within 3 m, 'det_l_beyond_recall0': DET_l
        minus the part its recall-0 point gives (`recall_zero_part`)}.
    """
    minima = min_frechet(frames)
    matrices = lane_matrices(frames)
    conf = [f['conf'] for f in frames]
    return {'median_matched_frechet_m': float(np.median(minima)) if len(minima) else float('nan'),
            'recall_3m': recall(minima, MATCH_RADIUS_M),
            'det_l_beyond_recall0': det_l(matrices, conf) - recall_zero_part(matrices, conf)}


def oracle_confidences(frechet: np.ndarray, radius: float = MATCH_RADIUS_M) -> np.ndarray:
    """Confidences that know the answer: 1 for the predictions a one-to-one assignment to the GT
    (Hungarian on the Fréchet distance) puts within `radius` metres of their GT, 0 for the others.

    Args:
        frechet: (G, P) from `frechet_matrix`.
        radius: metres.

    Returns:
        float64 (P,) of 0 and 1.
    """
    from scipy.optimize import linear_sum_assignment

    conf = np.zeros(frechet.shape[1])
    if frechet.size:
        rows, cols = linear_sum_assignment(frechet)
        conf[cols[frechet[rows, cols] < radius]] = 1.0
    return conf


def lane_matrices(frames: list[dict]) -> list:
    """Per frame of `lane_frames` the devkit's (G, P) distance matrix DET_l matches on."""
    return [centerline_matrix(f['gts'], f['preds'], LANE_THRESHOLDS[-1]) for f in frames]


def det_l(matrices: list, confidences: list) -> float:
    """The official DET_l (`evaluate_centerline`'s: AP at 1, 2, 3 m, averaged) of given confidences.

    Args:
        matrices: per frame the devkit's (G, P) distances (`hgeo.metrics.prefilter.centerline_matrix`).
        confidences: per frame P confidences.

    Returns:
        DET_l.
    """
    aps, _ = detection_ap(list(zip(matrices, confidences)), LANE_THRESHOLDS)
    return float(aps.mean())


def _recall_zero_point(curve) -> np.float32:
    """The recall-0 term of `hgeo.metrics.ap.ap_11point`: the best precision anywhere on the curve, / 11."""
    if curve is None:
        return np.float32(1 / 11)
    _recall, precision = curve
    return np.float32(precision.max() / np.float32(11)) if len(precision) else np.float32(0)


def recall_zero_part(matrices: list, confidences: list) -> float:
    """The part of DET_l that its 11-point AP's first point (recall >= 0) gives: per threshold the best
    precision anywhere on the ranked list, / 11, averaged over the thresholds.

    A list whose top-ranked prediction is a true positive at every threshold has 1 / 11 = 0.091 from
    this point alone, whatever follows it; DET_l minus this part is what the recall points 0.1 .. 1.0
    give. Not an official metric.

    Args:
        matrices / confidences: as `det_l`.
    """
    aps, _ = detection_ap(list(zip(matrices, confidences)), LANE_THRESHOLDS, ap_fn=_recall_zero_point)
    return float(aps.mean())


def scoring(frames: list[dict], radius: float = MATCH_RADIUS_M) -> dict:
    """DET_l with the model's confidences and with `oracle_confidences` (every prediction kept), and
    the part of DET_l that the recall-0 point gives (`recall_zero_part`).

    Args:
        frames: from `lane_frames`.
        radius: the oracle's match radius, metres.

    Returns:
        {'DET_l', 'DET_l_oracle_scores', 'loss_from_scoring' (oracle - real), 'DET_l_recall0' (the
        recall-0 part), 'DET_l_beyond_recall0' (DET_l minus it)}.
    """
    matrices = lane_matrices(frames)
    conf = [f['conf'] for f in frames]
    real = det_l(matrices, conf)
    oracle = det_l(matrices, [oracle_confidences(f['frechet'], radius) for f in frames])
    r0 = recall_zero_part(matrices, conf)
    return {'DET_l': real, 'DET_l_oracle_scores': oracle, 'loss_from_scoring': oracle - real,
            'DET_l_recall0': r0, 'DET_l_beyond_recall0': real - r0}


def duplicates(frames: list[dict], score_threshold: float = SCORE_THRESHOLD, radius: float = MATCH_RADIUS_M) -> dict:
    """Predictions scored above `score_threshold` whose nearest GT lane, within `radius` metres, a
    higher-scoring prediction already matched (the greedy DET_l matching at `radius`: false positives
    that DET_l pays for although they lie on a GT lane).

    Args:
        frames: from `lane_frames`.
        score_threshold: only predictions with a confidence above it count.
        radius: metres.

    Returns:
        {'count', 'per_frame_mean', 'score_threshold', 'radius_m'}.
    """
    count = 0
    for f in frames:
        conf = np.asarray(f['conf'], dtype=np.float64)
        keep = conf > score_threshold
        d = f['frechet'][:, keep]
        if d.size == 0:
            continue
        tp, _ = greedy_match(d, confidence_order(conf[keep]), [radius])
        count += int(((d.min(axis=0) < radius) & (tp[0] == 0)).sum())
    return {'count': count, 'per_frame_mean': count / len(frames) if frames else float('nan'),
            'score_threshold': score_threshold, 'radius_m': radius}


# --------------------------------------------------------------------------- model outputs

def decoder_layers(outputs: dict) -> list[dict]:
    """The lane outputs of every decoder layer, first to last (the last is the model's prediction).

    Args:
        outputs: the model's outputs (`hgeo.models.TopoModel`): 'aux' and the final 'lane_logits',
            'lane_points'.

    Returns:
        L dicts with 'lane_logits' (B, Q) and 'lane_points' (B, Q, 11, 3) metres.
    """
    return [*outputs.get('aux', []), outputs]


def layer_point_errors(matcher, outputs: dict, batch) -> list[np.ndarray]:
    """Per decoder layer, the point error of each (query, GT lane) pair its own Hungarian matching makes.

    Args:
        matcher: `hgeo.models.matcher.HungarianMatcher` of the model's config.
        outputs: the model's outputs for `batch`.
        batch: `hgeo.data.batch.Batch` with 'lanes' (B, N, 11, 3) metres and 'lane_valid' (B, N).

    Returns:
        L float64 arrays (M_l,): per matched pair the mean over the 11 points of the x/y Euclidean
        distance, metres.
    """
    errors = []
    for layer in decoder_layers(outputs):
        matches = matcher.match_lanes(layer['lane_logits'], layer['lane_points'], batch.lanes, batch.lane_valid)
        per = [(layer['lane_points'][b, q.to(batch.lanes.device), :, :2] - batch.lanes[b, g.to(batch.lanes.device), :, :2])
               .norm(dim=-1).mean(dim=-1).double().cpu().numpy() for b, (q, g) in enumerate(matches)]
        errors.append(np.concatenate(per) if per else np.zeros(0))
    return errors


def query_assignments(matcher, outputs: dict, batch) -> dict:
    """The GT lane each query of the final layer is matched to (the training matching).

    Args:
        matcher: `HungarianMatcher` of the model's config.
        outputs: the model's outputs for `batch`.
        batch: the `Batch`.

    Returns:
        {token: int64 (Q,) GT lane index (the frame's lane order), -1 for an unmatched query}.
    """
    matches = matcher.match_lanes(outputs['lane_logits'], outputs['lane_points'], batch.lanes, batch.lane_valid)
    out = {}
    for b, (q, g) in enumerate(matches):
        assigned = np.full(outputs['lane_logits'].shape[1], -1, dtype=np.int64)
        assigned[q.numpy()] = g.numpy()
        out[tuple(batch.tokens[b])] = assigned
    return out


def run_model(ckpt, data_root, split: str = 'val', *, batch_size: int = 1, subset: str = '',
              device: str | None = None, progress: bool = False) -> dict:
    """Run checkpoint `ckpt` over a split (`hgeo.train.evaluate.open_split` and `predict`).

    Args:
        ckpt: checkpoint path.
        data_root: dataset root.
        split: the split to run.
        batch_size / subset / device / progress: as `hgeo.train.evaluate.evaluate`.

    Returns:
        {'submission': the official submission of the GT frames (every query kept), 'gt': `{token: frame}`,
        'layer_errors': per layer (M_l,) from `layer_point_errors`, 'assignments': `query_assignments`
        of every frame, 'step': the checkpoint's step}.
    """
    from hgeo.models.matcher import HungarianMatcher
    from hgeo.train.evaluate import open_split, predict
    from hgeo.train.submission import submission

    model, cfg, state, gt, ds, loader, device = open_split(ckpt, data_root, split, batch_size=batch_size,
                                                           device=device, subset=subset)
    matcher = HungarianMatcher(cfg.model)
    errors: list[list[np.ndarray]] = []
    assignments: dict = {}

    def collect(outputs, batch):
        for k, e in enumerate(layer_point_errors(matcher, outputs, batch)):
            if k == len(errors):
                errors.append([])
            errors[k].append(e)
        assignments.update(query_assignments(matcher, outputs, batch))

    results = predict(model, loader, device, progress=progress, cameras=ds.cameras, on_outputs=collect)
    return {'submission': submission({t: r for t, r in results.items() if t in gt}), 'gt': gt,
            'layer_errors': [np.concatenate(e) for e in errors], 'assignments': assignments,
            'step': int(state['step'])}


def layer_summary(layer_errors: list[np.ndarray]) -> list[dict]:
    """Per decoder layer, the mean and spread of its matched point errors.

    Args:
        layer_errors: per layer (M_l,) metres, from `layer_point_errors`.

    Returns:
        L dicts {'layer' (1-based, the last is the prediction), 'matched', 'mean_point_error_m', 'std_m'}.
    """
    return [{'layer': k + 1, 'matched': len(e),
             'mean_point_error_m': float(e.mean()) if len(e) else float('nan'),
             'std_m': float(e.std()) if len(e) else float('nan')} for k, e in enumerate(layer_errors)]


def match_stability(a: dict, b: dict) -> dict:
    """How many queries change their GT lane from one checkpoint to another.

    Args:
        a, b: `{token: (Q,) GT index or -1}` of the two checkpoints (`query_assignments`), same Q.

    Returns:
        {'frames', 'queries' (matched in either), 'changed', 'fraction_changed'} over the common frames.

    Raises:
        ValueError: the checkpoints have different query counts.
    """
    tokens = [t for t in a if t in b]
    queries = changed = 0
    for t in tokens:
        if a[t].shape != b[t].shape:
            raise ValueError(f'--compare-ckpt: {len(b[t])} lane queries, the --ckpt model has {len(a[t])}')
        either = (a[t] >= 0) | (b[t] >= 0)
        queries += int(either.sum())
        changed += int((either & (a[t] != b[t])).sum())
    return {'frames': len(tokens), 'queries': queries, 'changed': changed,
            'fraction_changed': changed / queries if queries else float('nan')}


# --------------------------------------------------------------------------- entry points

def summary_columns(ckpt, data_root, split: str = 'val', *, submission=None, subset: str | None = None,
                    point_interval: int = 20) -> dict:
    """`summary` of checkpoint `ckpt` on `data_root`'s `split`.

    Args:
        ckpt: checkpoint path.
        data_root: dataset root.
        split: the split.
        submission: the checkpoint's submission on that split (`hgeo eval`'s `.pkl`, or a dict) to
            score instead of running the model again.
        subset: the `data_dict_{subset}` index (None: the checkpoint's `data.subset`; '': any).
        point_interval: as `hgeo.train.evaluate.gt_collection`.

    Returns:
        {'median_matched_frechet_m', 'recall_3m', 'det_l_beyond_recall0'}.
    """
    from hgeo.train.checkpoint import load_checkpoint
    from hgeo.train.config import Config
    from hgeo.train.evaluate import gt_collection

    if submission is None:
        run = run_model(ckpt, data_root, split, subset=subset or '')
        gt, submission = run['gt'], run['submission']
    else:
        if subset is None:
            subset = Config.from_flat(load_checkpoint(ckpt)['config'], f'{ckpt} config').data.subset
        gt = gt_collection(data_root, split, point_interval, subset)
    return summary(lane_frames(gt, submission, split))


# --------------------------------------------------------------------------- which frames

def segment_param(data_root, tokens, keys: tuple[str, ...]):
    """One scene parameter of each frame's segment (``SPLIT/SEGMENT/segment.json`` ``params``).

    Args:
        data_root: dataset root.
        tokens: (split, segment_id, timestamp) frame tokens.
        keys: the path into ``params``, e.g. ``('family',)`` or ``('traffic', 'ego_start')``.

    Returns:
        {token: value}; None for a segment without a readable ``segment.json`` or that parameter.
    """
    import json

    cache: dict = {}
    out = {}
    for token in tokens:
        seg = (token[0], token[1])
        if seg not in cache:
            try:
                value = json.loads((Path(data_root) / seg[0] / seg[1] / 'segment.json').read_text())['params']
                for k in keys:
                    value = value[k]
            except (OSError, ValueError, KeyError, TypeError):
                value = None
            cache[seg] = value
        out[token] = cache[seg]
    return out


def segment_families(data_root, tokens) -> dict:
    """The road family of each frame's segment (``segment_param`` ``('family',)``).

    Returns:
        {token: family}; ``'unknown'`` for a segment without a readable ``segment.json`` or family.
    """
    return {t: str(v or 'unknown') for t, v in segment_param(data_root, tokens, ('family',)).items()}


def frames_by_segment(frames: list[dict]) -> dict:
    """The frames of each segment in drive order.

    Args:
        frames: dicts with a (split, segment_id, timestamp) 'token' (`lane_frames`).

    Returns:
        {segment_id: its frames sorted by timestamp}; index k is the k-th frame of the drive.
    """
    out: dict = {}
    for f in frames:
        out.setdefault(f['token'][1], []).append(f)
    return {seg: sorted(part, key=lambda f: int(f['token'][2])) for seg, part in out.items()}


def by_group(frames: list[dict], group_of: dict) -> dict:
    """Localisation and DET_l of the frames of each group (a road family, for ``hgeo diagnose``).

    Args:
        frames: from `lane_frames`.
        group_of: {token: group name}; a frame missing from it is in ``'unknown'``.

    Returns:
        {group: {'frames', 'gt_lanes', 'recall_3m', 'median_min_frechet_m', 'DET_l'}}, groups sorted by
        name. DET_l is the official AP over that group's frames alone.
    """
    groups: dict = {}
    for f in frames:
        groups.setdefault(group_of.get(f['token'], 'unknown'), []).append(f)
    out = {}
    for name in sorted(groups):
        part = groups[name]
        minima = min_frechet(part)
        out[name] = {'frames': len(part), 'gt_lanes': len(minima), 'recall_3m': recall(minima, MATCH_RADIUS_M),
                     'median_min_frechet_m': float(np.median(minima)) if len(minima) else float('nan'),
                     'DET_l': det_l(lane_matrices(part), [f['conf'] for f in part])}
    return out


def diagnose(ckpt, data_root, split: str = 'val', *, compare_ckpt=None, score_threshold: float = SCORE_THRESHOLD,
             batch_size: int = 1, subset: str = '', progress: bool = False) -> dict:
    """Every number of `diagnostic.json` for checkpoint `ckpt` on `data_root`'s `split`.

    Args:
        ckpt: checkpoint path.
        data_root: dataset root.
        split: the split.
        compare_ckpt: a second checkpoint for `match_stability`, or None.
        score_threshold: the confidence above which `duplicates` counts a prediction.
        batch_size / subset / progress: as `hgeo.train.evaluate.evaluate`.

    Returns:
        {'checkpoint', 'step', 'split', 'frames', 'localisation', 'scoring', 'duplicates', 'layers',
        'match_stability' (None without `compare_ckpt`), 'by_family' (`by_group` over `segment_families`)}.
    """
    run = run_model(ckpt, data_root, split, batch_size=batch_size, subset=subset, progress=progress)
    frames = lane_frames(run['gt'], run['submission'], split)
    stability = None
    if compare_ckpt is not None:
        other = run_model(compare_ckpt, data_root, split, batch_size=batch_size, subset=subset, progress=progress)
        stability = match_stability(run['assignments'], other['assignments']) | {'compare_checkpoint': str(compare_ckpt)}
    return {'checkpoint': str(ckpt), 'step': run['step'], 'split': split, 'frames': len(frames),
            'localisation': localisation(min_frechet(frames)), 'scoring': scoring(frames),
            'duplicates': duplicates(frames, score_threshold), 'layers': layer_summary(run['layer_errors']),
            'match_stability': stability,
            'by_family': by_group(frames, segment_families(data_root, [f['token'] for f in frames]))}


def figure(report: dict, path) -> None:
    """`diagnostic.png`: recall against the distance threshold, the histogram of the per-GT minimum
    Fréchet distance, the matched point error per decoder layer, and DET_l against oracle-score DET_l.

    Args:
        report: from `diagnose`.
        path: the PNG to write (atomically).
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    loc, layers, scores = report['localisation'], report['layers'], report['scoring']
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.4))
    curve = loc['recall_curve']
    axes[0].plot(curve['thresholds_m'], curve['recall'])
    for t in LANE_THRESHOLDS:
        axes[0].axvline(t, color='0.7', lw=0.8, ls=':')
    axes[0].set(xlabel='Fréchet threshold (m)', ylabel='GT recall (scores ignored)', ylim=(0, 1.02),
                title='recall vs distance')
    hist = loc['histogram']
    edges = np.asarray(hist['edges_m'])
    axes[1].bar(edges[:-1], hist['counts'], width=np.diff(edges), align='edge')
    axes[1].bar([edges[-1]], [hist['beyond']], width=edges[1] - edges[0], align='edge', color='0.6',
                label=f'>= {edges[-1]:g} m')
    axes[1].legend(fontsize=7)
    axes[1].set(xlabel='min Fréchet to any prediction (m)', ylabel='GT lanes', ylim=(0, None),
                title='per-GT minimum Fréchet')
    axes[2].bar([str(r['layer']) for r in layers], [r['mean_point_error_m'] for r in layers],
                yerr=[r['std_m'] for r in layers], capsize=3)
    axes[2].set(xlabel='decoder layer', ylabel='matched point error (m)', title='per decoder layer (mean, sd)')
    axes[3].bar(['DET_l', 'oracle scores'], [scores['DET_l'], scores['DET_l_oracle_scores']],
                color=['tab:blue', 'tab:orange'])
    axes[3].set(ylim=(0, 1), title=f'loss from scoring {scores["loss_from_scoring"]:.3f}')
    fig.suptitle(f'{report["checkpoint"]} (step {report["step"]}), {report["split"]}: {report["frames"]} frames '
                 '(diagnostic, not an OpenLane-V2 metric)', fontsize=9)
    fig.tight_layout()
    atomic_write_figure(path, fig, dpi=100, metadata={'Software': None})


def write(report: dict, out_dir) -> tuple[Path, Path]:
    """Write `out_dir/diagnostic.json` and `out_dir/diagnostic.png`, each atomically.

    Args:
        report: from `diagnose`.
        out_dir: the folder (created when missing).

    Returns:
        (JSON path, PNG path).
    """
    out_dir = Path(out_dir)
    paths = out_dir / 'diagnostic.json', out_dir / 'diagnostic.png'
    atomic_write_json(paths[0], report, indent=2, allow_nan=True)
    figure(report, paths[1])
    return paths
