"""`hgeo.diagnostics` on hand-built GT and submissions with known answers, and `hgeo diagnose` end to end
on an untrained tiny model (real SUMO + Mitsuba frames)."""

from __future__ import annotations

import json
import pickle
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from hgeo import diagnostics as dg
from hgeo.metrics import evaluate_centerline
from hgeo.metrics.prefilter import centerline_matrix

ROOT = Path(__file__).resolve().parents[2]
OFFSETS = (-3.5, 0.0, 3.5)  # three parallel lanes, 3.5 m apart
TOKENS = (('val', 's', '1'), ('val', 's', '2'))


def lane(y: float, x0: float = 5.0, x1: float = 45.0) -> np.ndarray:
    """A straight 11-point centerline along x at lateral offset y (metres, ego), float32."""
    xs = np.linspace(x0, x1, 11)
    return np.stack([xs, np.full(11, y), np.zeros(11)], axis=1).astype(np.float32)


def ground_truth() -> dict:
    """Two frames of the three lanes of `OFFSETS`, no traffic element, no topology."""
    n = len(OFFSETS)
    ann = {'lane_centerline': [{'id': str(i), 'points': lane(y)} for i, y in enumerate(OFFSETS)],
           'traffic_element': [], 'topology_lclc': np.zeros((n, n), np.int8),
           'topology_lcte': np.zeros((n, 0), np.int8)}
    return {t: {'annotation': ann} for t in TOKENS}


def submission(lanes: list, conf: list) -> dict:
    """Every frame predicts `lanes` with confidences `conf`."""
    n = len(lanes)
    preds = {'lane_centerline': [{'id': i, 'points': p, 'confidence': c} for i, (p, c) in enumerate(zip(lanes, conf))],
             'traffic_element': [], 'topology_lclc': np.zeros((n, n)), 'topology_lcte': np.zeros((n, 0))}
    return {'method': 'test', 'results': {t: {'predictions': preds} for t in TOKENS}}


def diagnosed(lanes: list, conf: list, score_threshold: float = dg.SCORE_THRESHOLD):
    gt, sub = ground_truth(), submission(lanes, conf)
    frames = dg.lane_frames(gt, sub)
    return (dg.localisation(dg.min_frechet(frames)), dg.scoring(frames), dg.duplicates(frames, score_threshold),
            evaluate_centerline(gt, sub)['DET_l'])


def test_perfect_predictions_recall_everything_and_score_one():
    loc, sc, dup, official = diagnosed([lane(y) for y in OFFSETS], [0.9, 0.8, 0.7])
    assert loc['gt_lanes'] == 6
    assert loc['recall'] == {'1m': 1.0, '2m': 1.0, '3m': 1.0, '5m': 1.0}
    assert loc['median_min_frechet_m'] == 0.0
    assert sc['DET_l_oracle_scores'] == pytest.approx(1.0)
    assert sc['DET_l'] == pytest.approx(official) and official == pytest.approx(1.0)
    assert sc['loss_from_scoring'] == pytest.approx(0.0)
    assert dup['count'] == 0


def test_a_sideways_shift_of_1_5_m_is_found_between_1_and_2_m():
    loc, sc, _, official = diagnosed([lane(y + 1.5) for y in OFFSETS], [0.9, 0.8, 0.7])
    assert loc['recall']['1m'] == 0.0 and loc['recall']['2m'] == 1.0 and loc['recall']['5m'] == 1.0
    # the devkit's relaxation: 1.5 m times 1 - 5e-3 * (distance of the GT's nearest point); the outer lanes
    # (4 of the 6) start hypot(5, 3.5) m away
    assert loc['median_min_frechet_m'] == pytest.approx(1.5 * (1 - 5e-3 * np.hypot(5.0, 3.5)), rel=1e-6)
    assert sc['DET_l'] == pytest.approx(official) and official == pytest.approx(2 / 3)  # matches at 2, 3 m, not 1 m
    curve = dict(zip(loc['recall_curve']['thresholds_m'], loc['recall_curve']['recall'], strict=True))
    assert curve[1.4] == 0.0 and curve[1.5] == 1.0
    assert sum(loc['histogram']['counts']) == 6 and loc['histogram']['counts'][5] == 6  # the [1.25, 1.5) bin


def test_a_second_prediction_on_a_matched_lane_is_a_duplicate():
    lanes = [lane(y) for y in OFFSETS] + [lane(0.2), lane(-3.3)]
    conf = [0.9, 0.9, 0.5, 0.8, 0.1]  # one duplicate above the threshold (and above a true lane), one below it
    loc, sc, dup, official = diagnosed(lanes, conf)
    assert dup['count'] == 2 and dup['per_frame_mean'] == 1.0  # one per frame: the 0.1 one does not count
    assert diagnosed(lanes, conf, score_threshold=0.85)[2]['count'] == 0
    assert diagnosed(lanes, conf, score_threshold=0.0)[2]['count'] == 4
    assert loc['recall']['1m'] == 1.0
    assert sc['DET_l'] == pytest.approx(official) and official < 0.95  # DET_l pays for it ...
    assert sc['DET_l_oracle_scores'] == pytest.approx(1.0)  # ... and oracle scores put it last


def test_oracle_scores_recover_true_predictions_scored_low():
    lanes = [lane(y) for y in OFFSETS] + [lane(y) for y in (20.0, 30.0, -20.0)]
    conf = [0.1, 0.1, 0.1, 0.9, 0.9, 0.9]  # the true lanes below three false positives
    _, sc, dup, official = diagnosed(lanes, conf)
    assert sc['DET_l'] == pytest.approx(official) and sc['DET_l'] < 0.9
    assert sc['DET_l_oracle_scores'] == pytest.approx(1.0) and sc['DET_l_oracle_scores'] >= sc['DET_l']
    assert sc['loss_from_scoring'] == pytest.approx(sc['DET_l_oracle_scores'] - sc['DET_l']) and sc['loss_from_scoring'] > 0
    assert dup['count'] == 0  # false positives far from every lane are no duplicates


def test_one_true_lane_on_top_of_false_ones_splits_det_l_at_the_recall_zero_point():
    """One of the three lanes found, ranked first, and ten far false ones: precision 1 up to recall 1/3,
    so the recall points 0, 0.1, 0.2 and 0.3 score 1 and the rest almost nothing; the recall-0 point
    is 1 / 11 of it."""
    far = [lane(y) for y in np.linspace(20.0, 60.0, 10)]
    _, sc, _, official = diagnosed([lane(0.0)] + far, [0.9] + [0.5] * 10)
    assert sc['DET_l'] == pytest.approx(official) and official == pytest.approx(4 / 11, abs=0.01)
    assert sc['DET_l_recall0'] == pytest.approx(1 / 11)
    assert sc['DET_l_beyond_recall0'] == pytest.approx(official - 1 / 11)


def test_perfect_predictions_are_mostly_beyond_the_recall_zero_point():
    _, sc, _, _ = diagnosed([lane(y) for y in OFFSETS], [0.9, 0.8, 0.7])
    assert sc['DET_l_recall0'] == pytest.approx(1 / 11) and sc['DET_l_beyond_recall0'] == pytest.approx(10 / 11)


def test_by_group_scores_each_family_on_its_own_frames(tmp_path):
    """Frame 1 is found exactly, frame 2 not at all: each family holds one of them."""
    gt = ground_truth()
    sub = submission([lane(y) for y in OFFSETS], [0.9] * 3)
    sub['results'][TOKENS[1]] = {'predictions': dict(sub['results'][TOKENS[1]]['predictions'])}  # its own copy
    sub['results'][TOKENS[1]]['predictions']['lane_centerline'] = [
        {'id': i, 'points': lane(y + 20.0), 'confidence': 0.9} for i, y in enumerate(OFFSETS)]
    frames = dg.lane_frames(gt, sub)
    (tmp_path / 'val' / 's').mkdir(parents=True)
    (tmp_path / 'val' / 's' / 'segment.json').write_text(json.dumps({'params': {'family': 'crossroad'}}))
    fam = dg.segment_families(tmp_path, [('val', 's', '1'), ('val', 'missing', '1')])
    assert fam == {('val', 's', '1'): 'crossroad', ('val', 'missing', '1'): 'unknown'}
    assert dg.segment_param(tmp_path, [('val', 's', '1')], ('traffic', 'ego_start')) == {('val', 's', '1'): None}
    out = dg.by_group(frames, {TOKENS[0]: 'found', TOKENS[1]: 'lost'})
    assert list(out) == ['found', 'lost'] and out['found']['frames'] == 1 and out['found']['gt_lanes'] == 3
    assert out['found']['recall_3m'] == 1.0 and out['found']['DET_l'] == pytest.approx(1.0)
    assert out['lost']['recall_3m'] == 0.0 and out['lost']['DET_l'] == 0.0
    assert out['lost']['median_min_frechet_m'] > 3.0
    assert list(dg.by_group(frames, {})) == ['unknown']


def test_oracle_confidences_are_one_to_one_within_3_m():
    d = np.array([[0.5, 0.6, 9.0],
                  [4.0, 0.7, 3.5]])
    assert dg.oracle_confidences(d).tolist() == [1.0, 1.0, 0.0]  # Hungarian: 0 -> 0, 1 -> 1
    assert dg.oracle_confidences(np.array([[3.2, 0.1]])).tolist() == [0.0, 1.0]
    assert dg.oracle_confidences(np.zeros((0, 2))).tolist() == [0.0, 0.0]


def test_frechet_matrix_is_the_devkit_distance_below_3_m():
    gts = [lane(y) for y in OFFSETS]
    preds = [lane(0.4), lane(3.0), lane(-2.0), lane(1.0, 6.0, 44.0), lane(10.0)]
    ours, devkit = dg.frechet_matrix(gts, preds), centerline_matrix(gts, preds)
    near = devkit < 3.0
    assert near.sum() >= 6 and np.allclose(ours[near], devkit[near], rtol=0, atol=1e-9)
    assert (ours[~near] >= 3.0).all()
    assert np.isinf(dg.min_frechet([{'gts': gts, 'frechet': np.zeros((3, 0))}])).all()


def test_summary_is_the_median_and_recall_at_3_m():
    gt = ground_truth()
    frames = dg.lane_frames(gt, submission([lane(0.0), lane(3.5 + 2.5)], [0.9, 0.9]))
    s = dg.summary(frames)
    assert set(s) == set(dg.SUMMARY_COLUMNS)
    # per frame: lane 0 at 0 m, lane 3.5 at ~2.4 m (2.5 m relaxed), lane -3.5 at 3.5 m from lane 0
    assert s['recall_3m'] == pytest.approx(2 / 3)
    assert s['median_matched_frechet_m'] == pytest.approx(2.5 * (1 - 5e-3 * np.hypot(5.0, 3.5)), rel=1e-6)
    # pooled ranking (ties in file order): frame 1's two lanes, then frame 2's. At 1 and 2 m only the lane
    # at 0 m matches: precision 1, 1/2, 2/3, 1/2 at recall 1/6, 1/6, 2/6, 2/6, so the points 0.1 .. 0.3 give
    # 1 + 2/3 + 2/3; at 3 m all four match: the points 0.1 .. 0.6 give 6
    assert s['det_l_beyond_recall0'] == pytest.approx((2 * (1 + 4 / 3) + 6) / 33, abs=1e-6)


def test_layer_point_errors_and_query_assignments_follow_the_hungarian_matching():
    from hgeo.models.config import ModelConfig
    from hgeo.models.matcher import HungarianMatcher

    gt = torch.stack([torch.from_numpy(lane(y)) for y in OFFSETS])[None]  # (1, 3, 11, 3)
    batch = SimpleNamespace(lanes=gt, lane_valid=torch.ones(1, 3, dtype=torch.bool), tokens=[TOKENS[0]])
    # queries: GT lane 2 off by 0.3 m, lane 0 exact, a far query, lane 1 off by 0.6 m (in x)
    early = torch.stack([gt[0, 2] + torch.tensor([0, 0.3, 0]), gt[0, 0], gt[0, 0] + 40, gt[0, 1] + torch.tensor([0.6, 0, 0])])
    final = torch.stack([gt[0, 2], gt[0, 0], gt[0, 0] + 40, gt[0, 1]])
    logits = torch.tensor([[2.0, 2.0, -3.0, 2.0]])
    outputs = {'lane_logits': logits, 'lane_points': final[None],
               'aux': [{'lane_logits': logits, 'lane_points': early[None]}]}
    matcher = HungarianMatcher(ModelConfig())
    errors = dg.layer_point_errors(matcher, outputs, batch)
    assert [len(e) for e in errors] == [3, 3]
    assert sorted(errors[0].tolist()) == pytest.approx([0.0, 0.3, 0.6], abs=1e-5)
    assert errors[1].tolist() == pytest.approx([0.0, 0.0, 0.0], abs=1e-6)
    layers = dg.layer_summary(errors)
    assert [r['layer'] for r in layers] == [1, 2] and layers[0]['mean_point_error_m'] == pytest.approx(0.3, abs=1e-5)
    assigned = dg.query_assignments(matcher, outputs, batch)
    assert assigned[TOKENS[0]].tolist() == [2, 0, -1, 1]


def test_match_stability_counts_queries_matched_in_either():
    a = {'f1': np.array([0, 1, -1, -1]), 'f2': np.array([2, -1]), 'only_a': np.array([0])}
    b = {'f1': np.array([0, 2, 1, -1]), 'f2': np.array([2, -1])}
    s = dg.match_stability(a, b)
    assert s == {'frames': 2, 'queries': 4, 'changed': 2, 'fraction_changed': 0.5}
    with pytest.raises(ValueError, match='lane queries'):
        dg.match_stability({'f': np.zeros(3)}, {'f': np.zeros(4)})


# --------------------------------------------------------------------------- end to end


@pytest.fixture(scope='module')
def tiny_run(tmp_path_factory):
    """Two rendered val frames of configs/overfit_scene.toml and two untrained configs/tiny.toml checkpoints."""
    pytest.importorskip('mitsuba')
    pytest.importorskip('libsumo')
    from hgeo.experiment.references import untrained_checkpoint
    from hgeo.train.config import Config
    from simdata.generate import GenerateJob, generate

    root = tmp_path_factory.mktemp('diagnose')
    generate(GenerateJob(scene=str(ROOT / 'configs' / 'overfit_scene.toml'), out=root / 'data', split='val', frames=2, segments=1, seed=3, render=True),
             progress=False)
    cfg = Config.load(ROOT / 'configs' / 'tiny.toml')
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    a = untrained_checkpoint(cfg, root / 'a.pt')
    b = untrained_checkpoint(cfg.replace_train(seed=1), root / 'b.pt')
    yield SimpleNamespace(data=root / 'data', a=a, b=b, cfg=cfg)
    torch.set_num_threads(threads)


def test_diagnose_cli_writes_json_and_png(tiny_run, tmp_path, capsys):
    from hgeo.cli import main
    from hgeo.train.evaluate import evaluate

    out = tmp_path / 'diag'
    assert main(['diagnose', '--ckpt', str(tiny_run.a), '--data', str(tiny_run.data), '--compare-ckpt',
                 str(tiny_run.b), '--out', str(out)]) == 0
    assert 'loss from scoring' in capsys.readouterr().out
    report = json.loads((out / 'diagnostic.json').read_text())
    assert (out / 'diagnostic.png').read_bytes()[:4] == b'\x89PNG'
    assert sorted(p.name for p in out.iterdir()) == ['diagnostic.json', 'diagnostic.png']  # no temporary file left
    assert report['frames'] == 2 and report['split'] == 'val' and report['step'] == 0
    assert sum(r['frames'] for r in report['by_family'].values()) == 2 and 'unknown' not in report['by_family']
    loc = report['localisation']
    recalls = [loc['recall'][k] for k in ('1m', '2m', '3m', '5m')]
    assert recalls == sorted(recalls) and all(0 <= r <= 1 for r in recalls) and loc['gt_lanes'] > 0
    assert sum(loc['histogram']['counts']) + loc['histogram']['beyond'] == loc['gt_lanes']
    layers = report['layers']
    assert [r['layer'] for r in layers] == list(range(1, tiny_run.cfg.model.decoder_layers + 1))
    assert all(r['matched'] > 0 and r['mean_point_error_m'] > 0 for r in layers)
    stability = report['match_stability']
    assert stability['frames'] == 2 and 0 <= stability['fraction_changed'] <= 1 and stability['queries'] > 0
    # the real DET_l is the one hgeo eval reports
    metrics = evaluate(tiny_run.a, tiny_run.data, split='val', out=tmp_path / 'eval.json', progress=False)
    assert report['scoring']['DET_l'] == pytest.approx(metrics['DET_l'], abs=1e-7)
    # the experiment columns, from the eval submission and from running the model, agree with the report
    cols = dg.summary_columns(tiny_run.a, tiny_run.data, 'val', submission=tmp_path / 'eval.pkl')
    assert cols == dg.summary_columns(tiny_run.a, tiny_run.data, 'val')
    assert cols == {'median_matched_frechet_m': loc['median_min_frechet_m'], 'recall_3m': loc['recall']['3m'],
                    'det_l_beyond_recall0': pytest.approx(report['scoring']['DET_l_beyond_recall0'], abs=1e-7)}
    # a user error is one line
    assert main(['diagnose', '--ckpt', str(tmp_path / 'none.pt'), '--data', str(tiny_run.data), '--out', str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'no checkpoint at' in err


def test_experiment_worker_stores_the_summary_columns(tiny_run, tmp_path):
    import shutil

    from hgeo.experiment.worker import run_one

    run = tmp_path / 'run'
    (run / 'train').mkdir(parents=True)
    shutil.copy(tiny_run.a, run / 'train' / 'last.pt')  # an untrained row: nothing to train
    spec = {'row': 'r', 'seed': 0, 'config_hash': 'h', 'config': tiny_run.cfg.flat(), 'untrained': True,
            'evaluations': [{'split': 'val', 'simdata_split': 'val', 'condition': 'all', 'drop': []}]}
    (run / 'run.json').write_text(json.dumps(spec))
    scores = run_one(run, str(tiny_run.data))['scores']['val']['all']
    assert {'DET_l', 'OLS', 'frames', *dg.SUMMARY_COLUMNS} <= set(scores)
    stored = json.loads((run / 'eval' / 'val-all.json').read_text())
    assert {k: stored[k] for k in dg.SUMMARY_COLUMNS} == {k: scores[k] for k in dg.SUMMARY_COLUMNS}
    # an evaluation scored before the columns existed gets them from its submission
    for k in dg.SUMMARY_COLUMNS:
        del stored[k]
    (run / 'eval' / 'val-all.json').write_text(json.dumps(stored))
    again = run_one(run, str(tiny_run.data))['scores']['val']['all']
    assert again == scores


def _benchmark(name: str):
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, ROOT / 'benchmarks' / f'{name}.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_lane_breakdown_bins_every_gt_lane_once_per_breakdown(tiny_run, tmp_path, monkeypatch):
    bd = _benchmark('lane_breakdown')
    report = bd.breakdown(tiny_run.a, tiny_run.data, 'val', tuple(tiny_run.cfg.data.ipm_range))
    assert report['frames'] == 2 and report['lanes'] > 0
    for key in bd.KEYS:
        bins = report['bins'][key]
        assert sum(b['lanes'] for b in bins.values()) == report['lanes'], key
        assert all(0.0 <= b['recall_3m'] <= 1.0 for b in bins.values())
    assert sorted(report['bins']['frame in segment']) == ['00', '01']  # the two frames of one drive
    (seg,) = [p.name for p in (tiny_run.data / 'val').iterdir() if p.is_dir()]
    (start,) = dg.segment_param(tiny_run.data, [('val', seg, '')], ('traffic', 'ego_start')).values()
    assert isinstance(start, float) and list(report['bins']['ego start']) == [bd.ego_start_bin(start)]
    assert [bd.ego_start_bin(v) for v in (-60.0, -50.0, -0.1, 0.0, 19.9, 20.0, None)] == [
        'past it, > 50 m', 'past it, 0-50 m', 'past it, 0-50 m', 'ahead, 0-20 m', 'ahead, 0-20 m', 'ahead, >= 20 m',
        'unknown']
    assert all('DET_l' in b for key in bd.FRAME_KEYS for b in report['bins'][key].values())
    sheet = _benchmark('frame_sheet')
    out = tmp_path / 'sheet.png'
    seg = next(iter(report['bins']['segment']))
    monkeypatch.setattr('sys.argv', ['frame_sheet', '--ckpt', str(tiny_run.a), '--data', str(tiny_run.data),
                                     '--frames', f'{seg}:0', f'{seg}:1', '--out', str(out)])
    sheet.main()
    assert out.read_bytes()[:4] == b'\x89PNG'


def test_lane_nms_zeroes_the_lower_of_two_near_lanes_only():
    sc = _benchmark('lane_scoring')
    x = np.linspace(0.0, 20.0, 11)
    line = lambda y: np.stack([x, np.full_like(x, y), np.zeros_like(x)], 1)
    preds = [line(0.0), line(0.5), line(4.0)]
    conf = np.array([0.6, 0.9, 0.3])
    assert sc.nms_confidences(preds, conf, 1.0).tolist() == [0.0, 0.9, 0.3]
    assert sc.nms_confidences(preds, conf, 0.4).tolist() == conf.tolist()  # nothing within 0.4 m
    assert sc.nms_confidences(preds, conf, 5.0).tolist() == [0.0, 0.9, 0.0]
    assert sc.nms_confidences(preds[:1], conf[:1], 1.0).tolist() == [0.6]


def test_lane_scoring_report_on_a_trained_run(tiny_run, tmp_path, monkeypatch):
    sc = _benchmark('lane_scoring')
    out = tmp_path / 'scoring.json'
    monkeypatch.setattr('sys.argv', ['lane_scoring', '--ckpt', str(tiny_run.a), '--data', str(tiny_run.data),
                                     '--radii', '0', '2', '--out', str(out)])
    assert sc.main() == 0
    report = json.loads(out.read_text())
    assert report['DET_l'] == pytest.approx(report['DET_l_official'], abs=1e-6)
    assert report['DET_l_nms']['0'] == report['DET_l']  # a radius of 0 suppresses nothing
    assert 0.0 <= report['DET_l_oracle_scores'] <= 1.0
    sub = pickle.loads((tmp_path / 'scoring_eval.pkl').read_bytes())
    assert sum(b['predictions'] for b in report['bins']) == sum(
        len(r['predictions']['lane_centerline']) for r in sub['results'].values())


def test_lane_rescoring_weights_the_heatmap_in_and_zero_keeps_the_models_scores(tiny_run, tmp_path, monkeypatch):
    from hgeo.experiment.references import untrained_checkpoint
    from hgeo.train.config import Config
    from hgeo.train.evaluate import evaluate

    rs = _benchmark('lane_rescoring')
    lanes = [{'id': 0, 'confidence': 0.64}, {'id': 1, 'confidence': 0.25}]
    results = {('val', 's', '0'): {'predictions': {'lane_centerline': lanes, 'traffic_element': []}}}
    heat = {('val', 's', '0'): np.array([0.25, 1.0])}
    conf = lambda w: [x['confidence'] for x in rs.rescored(results, heat, w)[('val', 's', '0')]['predictions']['lane_centerline']]
    assert conf(0.0) == [0.64, 0.25] and conf(1.0) == [0.25, 1.0] and conf(0.5) == pytest.approx([0.4, 0.5])
    assert lanes[0]['confidence'] == 0.64  # the input is left as it was

    with pytest.raises(SystemExit, match='bev_seg'):  # the tiny config has no dense head
        rs.main(['--ckpt', str(tiny_run.a), '--data', str(tiny_run.data)])
    ckpt = untrained_checkpoint(Config.load(ROOT / 'configs' / 'tiny.toml', {'model.bev_seg': True}), tmp_path / 'seg.pt')
    out = tmp_path / 'rescoring.json'
    png = tmp_path / 'rescoring.png'
    assert rs.main(['--ckpt', str(ckpt), '--data', str(tiny_run.data), '--weights', '0', '1', '--out', str(out),
                    '--figure', str(png)]) == 0
    assert png.read_bytes()[:4] == b'\x89PNG'
    report = json.loads(out.read_text())
    official = evaluate(ckpt, tiny_run.data, split='val', progress=False)
    assert report['weights']['0']['DET_l'] == pytest.approx(official['DET_l'], abs=1e-6)
    assert report['weights']['0']['TOP_ll'] == pytest.approx(official['TOP_ll'], abs=1e-6)
    assert set(report['weights']) == {'0', '1'} and report['frames'] == 2
    assert all(0.0 <= m['top13_within_3m'] <= 1.0 for m in report['weights'].values())


def test_second_stage_scorer_features_read_the_prior_where_the_lane_lies():
    from hgeo.data.config import DataConfig

    ss = _benchmark('second_stage_scorer')
    cfg = DataConfig()
    H, W = cfg.bev_size
    grid = np.zeros((2, H, W), np.float32)
    grid[0, 0, 0] = 1.0  # the front-left corner cell of the divider channel
    assert ss.sample_bev(grid, np.array([[cfg.bev_range[0] - 0.1, cfg.bev_range[1] - 0.1], [0.0, 0.0], [99.0, 0.0]]),
                         cfg.bev_range).tolist() == [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    prior = np.zeros((4, H, W), np.float32)
    dy = 2 * cfg.bev_range[1] / W
    for y in (1.6, -1.6):  # road boundaries 1.6 m to either side of the lane along x at y = 0
        prior[1, :, int((cfg.bev_range[1] - y) / dy)] = 1.0
    on_road, off_road, duplicate = lane(0.0, 0.0, 20.0), lane(12.0, 0.0, 20.0), lane(0.3, 0.0, 20.0)
    X = ss.geometry_features([on_road, off_road, duplicate], np.array([0.9, 0.8, 0.4]), prior, cfg)
    assert X.shape == (3, 2 * 4 + 14)
    left, right = X[:, 8], X[:, 9]
    assert left[0] == right[0] == 1.0 and left[1] == right[1] == 0.0
    assert X[:, 12].tolist() == [1.0, 1.0, 1.0]  # every point inside the IPM range
    assert X[:, 13] == pytest.approx([20.0, 20.0, 20.0])  # length
    assert X[:, 20].tolist() == [0.0, 0.0, 1.0] and X[2, 21] == pytest.approx(0.9)  # the higher-scored lane 0.3 m away


def test_second_stage_scorer_fits_soft_targets_and_reports_the_models_own_det_l(tiny_run, tmp_path):
    from hgeo.train.evaluate import evaluate

    ss = _benchmark('second_stage_scorer')
    assert ss.soft_target(np.array([0.5, 1.5, 2.5, 4.0, np.inf])).tolist() == pytest.approx([1.0, 2 / 3, 1 / 3, 0.0, 0.0])
    rng = np.random.default_rng(0)
    X = rng.normal(size=(400, 3)).astype(np.float32)
    y = (X[:, 1] > 0).astype(np.float32)
    score = ss.fit_scorer(X, y, seed=0)(X)
    pairs = score[y == 1][:, None] > score[y == 0][None, :]
    assert pairs.mean() > 0.99  # a separable target is ranked (almost) perfectly: the AUC
    assert np.array_equal(score, ss.fit_scorer(X, y, seed=0)(X))  # seeded: the same scores

    with pytest.raises(SystemExit, match='DATA:SPLIT'):
        ss.main(['--ckpt', str(tiny_run.a), '--calib', 'nosplit', '--data', str(tiny_run.data)])
    with pytest.raises(SystemExit, match='--features'):
        ss.main(['--ckpt', str(tiny_run.a), '--calib', f'{tiny_run.data}:val', '--data', str(tiny_run.data),
                 '--features', 'logit,colour'])
    out = tmp_path / 'scorer.json'
    assert ss.main(['--ckpt', str(tiny_run.a), '--seeds', '0', '--calib', f'{tiny_run.data}:val', '--data',
                    str(tiny_run.data), '--features', 'logit,emb,geo', '--out', str(out)]) == 0
    report = json.loads(out.read_text())
    official = evaluate(tiny_run.a, tiny_run.data, split='val', progress=False)
    assert report['DET_l']['own']['mean'] == pytest.approx(official['DET_l'], abs=1e-6)
    assert set(report['DET_l']) == {'own', 'scorer', 'geometric_mean', 'ranked_by_distance'}
    assert all(0.0 <= v['mean'] <= 1.0 for v in report['DET_l'].values())
    assert report['DET_l']['scorer']['minus_own']['verdict'] == 'no detectable difference'  # one seed: no interval


def test_compare_curves_draws_the_seeds_of_one_label_as_their_mean(tmp_path):
    cc = _benchmark('compare_curves')

    def run(val, train, refs=False):
        d = {'points': [{'step': s, 'val': {'DET_l': v, 'TOP_ll': 0.0, 'OLS': 0.0}, 'train': {'DET_l': t}}
                        for s, v, t in zip((0, 10, 20), val, train)], 'median_step_seconds': 0.5}
        if refs:
            d['constant'] = {'best': {'DET_l': 0.03}}
        return d

    a0, a1 = run([0.0, 0.1, 0.3], [0.0, 0.2, 0.4]), run([0.0, 0.3, 0.5], [0.0, 0.4, 0.6])
    b = run([0.0, 0.2, 0.2], [0.0, 0.1, 0.1], refs=True)
    runs = [('a', a0), ('b', b), ('a', a1)]
    assert list(cc.arms(runs)) == ['a', 'b'] and len(cc.arms(runs)['a']) == 2
    steps, lo, mean, hi = cc.curve([a0, a1], 'val')
    assert steps == [0, 10, 20] and lo == [0.0, 0.1, 0.3] and hi == [0.0, 0.3, 0.5]
    assert mean == pytest.approx([0.0, 0.2, 0.4])
    a1['points'] = a1['points'][:2]  # a run stopped early: only the steps every run has
    assert cc.curve([a0, a1], 'train')[0] == [0, 10]
    out = tmp_path / 'cmp.png'
    cc.figure(runs, out)
    assert out.stat().st_size > 0
    assert cc.table(runs).count('\n') == 2 + 5 - 1  # header, rule, one row per run and step > 0
