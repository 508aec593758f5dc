"""Reports from run folders with known metrics: means, intervals, paired differences, missing-view
drops and their verdicts, the written JSON / Markdown / PNG, and `check` against the stored report."""

from __future__ import annotations

import json
import math

import pytest
from scipy import stats

from hgeo.experiment.check import compare
from hgeo.experiment.protocol import load_protocol
from hgeo.experiment.report import build, markdown, write
from hgeo.experiment.run import is_finished, run_dir, run_spec
from simdata.files import atomic_write_json

CAMERAS = ('CAM_FRONT', 'CAM_FRONT_RIGHT', 'CAM_FRONT_LEFT', 'CAM_BACK', 'CAM_BACK_LEFT', 'CAM_BACK_RIGHT')
# DET_l per (row, seed) with all views, and the drop with CAM_FRONT dropped (the other cameras: 0)
ALL = {'baseline': [0.30, 0.34, 0.32], 'drop_views': [0.31, 0.35, 0.36]}
FRONT_DROP = {'baseline': [-0.20, -0.22, -0.18], 'drop_views': [-0.05, -0.06, -0.04]}


def _fake_runs(root, protocol, table, cameras=CAMERAS):
    for row in ALL:
        for seed in range(3):
            spec = run_spec(protocol, protocol.table(table), row, seed, cameras)
            path = run_dir(root, table, row, seed)
            atomic_write_json(path / 'run.json', spec)
            full = ALL[row][seed]
            score = {'DET_l': full, 'TOP_ll': full / 2, 'DET_t': 0.5, 'TOP_lt': 0.1, 'OLS': 0.4, 'frames': 4}
            val = {'all': score}
            for cam in cameras:
                drop = FRONT_DROP[row][seed] if cam == cameras[0] else 0.0
                val[cam] = {**score, 'DET_l': full + drop}
            atomic_write_json(path / 'metrics.json', {
                'row': row, 'seed': seed, 'config_hash': spec['config_hash'], 'step': 3,
                'params': 1000, 'train_s_per_step': 0.1, 'eval_ms_per_frame': 5.0,
                'scores': {'val': val, 'ood': {'all': score}}})
            assert is_finished(path, spec)


def test_missing_views_are_the_cameras_of_the_dataset(tmp_path):
    """subset_A's seven ring cameras: seven columns, the mean over seven."""
    ring = ('ring_front_center', 'ring_front_right', 'ring_front_left', 'ring_side_right', 'ring_side_left',
            'ring_rear_right', 'ring_rear_left')
    protocol = load_protocol('smoke')
    _fake_runs(tmp_path / 'runs', protocol, 'missing_views', ring)
    report = build(protocol, 'missing_views', tmp_path / 'runs', seeds=3)
    assert report['missing_runs'] == [] and report['cameras'] == list(ring)
    mv = report['rows']['drop_views']['missing_views']['DET_l']
    assert set(mv) == {*ring, 'mean'} and mv['mean']['mean'] == pytest.approx(-0.05 / 7)
    assert '| row | ' + ' | '.join(ring) + ' | mean |' in markdown(report)


def test_missing_view_report_from_known_runs(tmp_path):
    protocol = load_protocol('smoke')
    _fake_runs(tmp_path / 'runs', protocol, 'missing_views')
    report = build(protocol, 'missing_views', tmp_path / 'runs', seeds=3)
    assert report['missing_runs'] == [] and report['baseline'] == 'baseline'
    row = report['rows']['drop_views']
    det = row['val']['DET_l']
    ref = stats.t.interval(0.95, 2, loc=sum(ALL['drop_views']) / 3,
                           scale=stats.tstd(ALL['drop_views']) / math.sqrt(3))
    assert det['mean'] == pytest.approx(sum(ALL['drop_views']) / 3) and (det['low'], det['high']) == pytest.approx(ref)
    diffs = [a - b for a, b in zip(ALL['drop_views'], ALL['baseline'], strict=True)]  # 0.01, 0.01, 0.04
    assert det['diff']['mean'] == pytest.approx(0.02) and det['diff']['low'] < 0 < det['diff']['high']
    assert det['verdict'] == 'no detectable difference' and det['diff']['n'] == len(diffs)

    front = row['missing_views']['DET_l']['CAM_FRONT']
    assert front['mean'] == pytest.approx(-0.05) and front['verdict'] == 'better'  # degrades less than the baseline
    assert front['diff']['mean'] == pytest.approx(0.15) and front['diff']['low'] > 0
    assert row['missing_views']['DET_l']['CAM_BACK']['mean'] == 0.0
    assert row['missing_views']['DET_l']['mean']['mean'] == pytest.approx(-0.05 / 6)
    assert row['missing_views']['DET_l']['mean']['relative'] == pytest.approx(-0.05 / 6 / det['mean'])

    paths = write(report, tmp_path / 'results')
    assert [p.name for p in paths] == ['missing_views.json', 'missing_views.md', 'missing_views.png']
    md = paths[1].read_text()
    assert '## Missing views' in md and '| `drop_views` | 3 |' in md and 'better' in md
    assert '### DET_l' in md and '### OLS' in md
    assert paths[2].read_bytes()[:4] == b'\x89PNG'
    assert json.loads(paths[0].read_text())['rows']['baseline']['val']['DET_l']['n'] == 3

    stored = json.loads(paths[0].read_text())
    moved, checked = compare(report, stored)
    assert moved == [] and checked == 2 * 11
    # one seed of the baseline scores 0.3 higher: its mean leaves the stored interval
    metrics = run_dir(tmp_path / 'runs', 'missing_views', 'baseline', 0) / 'metrics.json'
    m = json.loads(metrics.read_text())
    m['scores']['val']['all']['DET_l'] += 0.3
    atomic_write_json(metrics, m)
    moved, _ = compare(build(protocol, 'missing_views', tmp_path / 'runs', seeds=3), stored)
    assert [(x.row, x.key) for x in moved] == [('baseline', 'val.DET_l')]


def test_missing_runs_are_listed(tmp_path):
    protocol = load_protocol('smoke')
    _fake_runs(tmp_path / 'runs', protocol, 'missing_views')
    (run_dir(tmp_path / 'runs', 'missing_views', 'drop_views', 2) / 'metrics.json').unlink()
    report = build(protocol, 'missing_views', tmp_path / 'runs', seeds=3)
    assert report['missing_runs'] == [['drop_views', 2]]
    assert report['rows']['drop_views']['val']['DET_l']['n'] == 2 and report['rows']['drop_views']['seeds'] == [0, 1]


def test_a_row_without_runs_reads_not_measured(tmp_path):
    protocol = load_protocol('smoke')
    _fake_runs(tmp_path / 'runs', protocol, 'missing_views')
    for seed in range(3):
        (run_dir(tmp_path / 'runs', 'missing_views', 'drop_views', seed) / 'metrics.json').unlink()
    report = build(protocol, 'missing_views', tmp_path / 'runs', seeds=3)
    assert report['rows']['drop_views']['val']['DET_l']['n'] == 0
    assert report['rows']['drop_views']['val']['DET_l']['verdict'] == 'not measured'
    md = write(report, tmp_path / 'results')[1].read_text()
    row = next(line for line in md.splitlines() if line.startswith('| `drop_views` | 0 |'))
    assert 'not measured' in row and 'no detectable difference' not in row


def test_summary_columns_beside_the_metrics_and_dashes_without_them(tmp_path):
    from hgeo.diagnostics import SUMMARY_COLUMNS
    from hgeo.experiment.report import markdown

    protocol = load_protocol('smoke')
    _fake_runs(tmp_path / 'runs', protocol, 'missing_views')
    for seed in range(3):  # the baseline's runs have the columns, drop_views' (older runs) do not
        path = run_dir(tmp_path / 'runs', 'missing_views', 'baseline', seed) / 'metrics.json'
        m = json.loads(path.read_text())
        m['scores']['val']['all'] |= {'median_matched_frechet_m': 1.0 + seed, 'recall_3m': 0.5}
        atomic_write_json(path, m)
    report = build(protocol, 'missing_views', tmp_path / 'runs', seeds=3)
    base, old = report['rows']['baseline']['val'], report['rows']['drop_views']['val']
    assert base['median_matched_frechet_m']['mean'] == pytest.approx(2.0) and base['recall_3m']['n'] == 3
    assert old['recall_3m']['n'] == 0 and math.isnan(old['recall_3m']['mean'])
    assert all(c not in report['rows']['baseline']['ood'] for c in SUMMARY_COLUMNS)
    md = write(report, tmp_path / 'results')[1].read_text()
    head = next(line for line in md.splitlines() if line.startswith('| row |'))
    assert head.index('OLS') < head.index('median Fréchet m') < head.index('recall@3m') < head.index('#params')
    cells = next(line for line in md.splitlines() if line.startswith('| `drop_views` |')).split(' | ')
    assert cells[7:9] == ['–', '–']
    assert '| 2.000 [' in md and '| 0.500 |' not in md  # three equal seeds: a zero-width interval
    # a report stored before the columns existed: check compares what it has, markdown shows dashes
    stored = json.loads((tmp_path / 'results' / 'missing_views.json').read_text())
    for row in stored['rows'].values():
        for c in SUMMARY_COLUMNS:
            del row['val'][c]
    moved, checked = compare(report, stored)
    assert moved == [] and checked == 2 * 11
    assert '| `baseline` | 3 |' in markdown(stored)


def test_a_lane_segment_table_reports_the_lane_segment_metrics(tmp_path):
    """ls_core's rows are lane-segment runs: the report's columns and verdicts are AP_ls, AP_ped, mAP,
    TOP_lsls (no centerline diagnostics)."""
    protocol = load_protocol('configs/experiments/cpu_ls_reduced.toml')
    table = protocol.table('ls_core')
    ap = {'ls_baseline': [0.10, 0.12, 0.11], 'ls_gal': [0.20, 0.23, 0.21]}
    for row in table.rows:
        for seed in range(3):
            spec = run_spec(protocol, table, row, seed)
            path = run_dir(tmp_path / 'runs', 'ls_core', row, seed)
            atomic_write_json(path / 'run.json', spec)
            v = ap.get(row, [0.0, 0.0, 0.0])[seed]
            score = {'AP_ls': v, 'AP_ped': v / 2, 'mAP': 0.75 * v, 'TOP_lsls': v / 4, 'frames': 30}
            atomic_write_json(path / 'metrics.json', {
                'row': row, 'seed': seed, 'config_hash': spec['config_hash'], 'step': 3, 'params': 1000,
                'train_s_per_step': 0.1, 'eval_ms_per_frame': 5.0, 'scores': {'val': {'all': score}, 'ood': {'all': score}}})
    report = build(protocol, 'ls_core', tmp_path / 'runs', seeds=3)
    assert report['task'] == 'lanesegment' and report['metrics'] == ['AP_ls', 'AP_ped', 'mAP', 'TOP_lsls']
    assert report['rows']['ls_gal']['val']['AP_ls']['verdict'] == 'better'
    assert 'recall_3m' not in report['rows']['ls_gal']['val']
    _json, md, png = write(report, tmp_path / "results")
    text = md.read_text()
    assert '| row | seeds | AP_ls | AP_ped | mAP | TOP_lsls |' in text and 'verdict mAP' in text and 'DET_l' not in text
    assert png.stat().st_size > 0
