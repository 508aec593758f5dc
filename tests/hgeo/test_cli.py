import json
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hgeo.cli import main

ROOT = Path(__file__).resolve().parents[2]


def frame(lanes):
    n = len(lanes)
    return {'annotation': {
        'lane_centerline': [{'id': str(i), 'points': p} for i, p in enumerate(lanes)],
        'traffic_element': [], 'topology_lclc': np.zeros((n, n), np.int8), 'topology_lcte': np.zeros((n, 0), np.int8)}}


def write(tmp_path, shift=0.0, lanes_key='lane_centerline'):
    lane = np.stack([np.linspace(0, 20, 11), np.zeros(11), np.zeros(11)], 1).astype(np.float32)
    token = ('val', 's', '1')
    (tmp_path / 'gt.pkl').write_bytes(pickle.dumps({token: frame([lane])}))
    preds = {lanes_key: [{'id': 0, 'points': lane + [0, shift, 0], 'confidence': 0.9}],
             'traffic_element': [], 'topology_lclc': np.zeros((1, 1)), 'topology_lcte': np.zeros((1, 0))}
    (tmp_path / 'pred.pkl').write_bytes(pickle.dumps({'method': 't', 'results': {token: {'predictions': preds}}}))


def test_score_prints_table_and_writes_json(tmp_path, capsys):
    write(tmp_path, shift=1.5)
    out = tmp_path / 'm.json'
    rc = main(['score', '--gt', str(tmp_path / 'gt.pkl'), '--pred', str(tmp_path / 'pred.pkl'), '--out', str(out)])
    assert rc == 0
    metrics = json.loads(out.read_text())
    assert set(metrics) == {'DET_l', 'DET_t', 'TOP_ll', 'TOP_lt', 'OLS'}
    assert abs(metrics['DET_l'] - 2 / 3) < 1e-6
    assert 'DET_l' in capsys.readouterr().out


def test_malformed_submission_exits_2_with_one_line(tmp_path, capsys):
    write(tmp_path, lanes_key='lanes')
    rc = main(['score', '--gt', str(tmp_path / 'gt.pkl'), '--pred', str(tmp_path / 'pred.pkl')])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count('\n') == 1 and "('val', 's', '1')" in err and 'lane_centerline' in err
    assert 'Traceback' not in err


def test_missing_file_exits_2(tmp_path, capsys):
    rc = main(['score', '--gt', str(tmp_path / 'nope.pkl'), '--pred', str(tmp_path / 'nope2.pkl')])
    assert rc == 2 and 'not found' in capsys.readouterr().err


def write_two_splits(root):
    """A dataset folder holding train and val (as `make demo` writes): centerline and lane-segment GT."""
    xs = np.linspace(0, 20, 201)
    index = {}
    for split, segs in (('train', ('00000', '00001')), ('val', ('00000',))):
        index[split] = {}
        for seg in segs:
            info = root / split / seg / 'info'
            info.mkdir(parents=True)
            index[split][seg] = []
            for ts in ('100', '200'):
                y = float(len(index[split][seg]))
                pts = np.stack([xs, np.full(201, y), np.zeros(201)], 1)
                cl = {'annotation': {
                    'lane_centerline': [{'id': '0', 'points': pts.tolist(), 'is_intersection_or_connector': False}],
                    'traffic_element': [], 'topology_lclc': [[0]], 'topology_lcte': [[]]}}
                ten = pts[::20]
                ls = {'annotation': {
                    'lane_segment': [{'id': '0', 'centerline': ten.tolist(), 'left_laneline': (ten + [0, 1.6, 0]).tolist(),
                                      'right_laneline': (ten - [0, 1.6, 0]).tolist(), 'left_laneline_type': 2,
                                      'right_laneline_type': 1, 'is_intersection_or_connector': False}],
                    'area': [], 'traffic_element': [], 'topology_lsls': [[0]], 'topology_lste': [[]]}}
                (info / f'{ts}.json').write_text(json.dumps(cl))
                (info / f'{ts}-ls.json').write_text(json.dumps(ls))
                index[split][seg].append(f'{ts}.json')
    (root / 'data_dict_subset_B.json').write_text(json.dumps(index))


def test_score_directory_with_train_and_val_uses_the_submission_split(tmp_path, capsys):
    from hgeo.metrics.oracle import oracle_submission
    write_two_splits(tmp_path)
    for bench in ('centerline', 'lanesegment'):
        val = oracle_submission(tmp_path, bench, split='val')
        assert {t[0] for t in val['results']} == {'val'} and len(val['results']) == 2
        (tmp_path / 'val.pkl').write_bytes(pickle.dumps(val))
        out = tmp_path / 'm.json'
        args = ['score', '--gt', str(tmp_path), '--pred', str(tmp_path / 'val.pkl'), '--benchmark', bench]
        assert main(args + ['--out', str(out)]) == 0  # default --split auto: the submission's split
        metrics = json.loads(out.read_text())
        key = 'DET_l' if bench == 'centerline' else 'AP_ls'
        assert abs(metrics[key] - 1) < 1e-6 and abs(metrics['TOP_ll' if bench == 'centerline' else 'TOP_lsls'] - 1) < 1e-6
        assert main(args + ['--split', 'val']) == 0
        capsys.readouterr()
        assert main(args + ['--split', 'all']) == 2  # every split: the train frames are missing
        assert "4 GT token(s) missing, e.g. ('train'" in capsys.readouterr().err
        assert main(args + ['--split', 'test']) == 2
        assert "split 'test' not in" in capsys.readouterr().err
    both = oracle_submission(tmp_path, 'centerline')  # mixed tokens: auto scores every split
    assert len(both['results']) == 6
    (tmp_path / 'both.pkl').write_bytes(pickle.dumps(both))
    assert main(['score', '--gt', str(tmp_path), '--pred', str(tmp_path / 'both.pkl')]) == 0


def test_score_a_directory_of_two_subsets_needs_subset(tmp_path, capsys):
    """Both subsets' data_dict_* in one folder: refused in one line unless --subset picks one."""
    from hgeo.metrics.oracle import oracle_submission
    write_two_splits(tmp_path)
    val = oracle_submission(tmp_path, 'centerline', split='val')
    (tmp_path / 'val.pkl').write_bytes(pickle.dumps(val))
    index = json.loads((tmp_path / 'data_dict_subset_B.json').read_text())
    (tmp_path / 'data_dict_subset_A.json').write_text(json.dumps({'train': index['train']}))
    args = ['score', '--gt', str(tmp_path), '--pred', str(tmp_path / 'val.pkl')]
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and str(tmp_path) in err and 'subset_A, subset_B' in err and '--subset' in err
    out = tmp_path / 'm.json'
    assert main(args + ['--subset', 'subset_B', '--out', str(out)]) == 0
    assert abs(json.loads(out.read_text())['DET_l'] - 1) < 1e-6
    capsys.readouterr()
    assert main(args + ['--subset', 'subset_A']) == 2  # subset_A has no val split
    assert "split 'val' not in" in capsys.readouterr().err
    assert main(args + ['--subset', 'subset_C']) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'data_dict_subset_C.json' in err
    assert main(['score', '--gt', str(tmp_path / 'val.pkl'), '--pred', str(tmp_path / 'val.pkl'),
                 '--subset', 'subset_B']) == 2
    assert 'needs a dataset directory' in capsys.readouterr().err


# --------------------------------------------------------------------------- error paths: one line, exit 2


@pytest.fixture(scope='module')
def gt_only(tmp_path_factory):
    """A real ground-truth-only dataset (SUMO, no rendering): 2 frames of the tiny crossroad, train split."""
    pytest.importorskip('libsumo')
    from simdata.generate import GenerateJob, generate

    out = tmp_path_factory.mktemp('gt_only') / 'data'
    generate(GenerateJob(scene='tiny', out=out, split='train', frames=2, segments=1, seed=0, render=False),
             progress=False)
    assert not list(out.glob('train/*/image'))
    return out


def _one_line(capsys, argv, *needles):
    """Run `hgeo argv`: exit 2, exactly one line on stderr holding every needle, no traceback."""
    try:
        rc = main(argv)
    except SystemExit as e:  # argparse usage errors
        rc = e.code
    err = capsys.readouterr().err.split('\r')[-1]  # what a terminal shows once a progress bar is erased
    assert rc == 2, (argv, err)
    assert err.count('\n') == 1 and err.startswith('hgeo'), (argv, err)
    assert 'Traceback' not in err
    for needle in needles:
        assert needle in err, (argv, needle, err)
    return err


def test_config_values_of_the_wrong_type_name_file_key_and_type(tmp_path, capsys, gt_only):
    for body, key, expected in (('[model]\nbev_h = "50"\n', 'model.bev_h', 'expected an integer'),
                                ('[train]\nlr = "fast"\n', 'train.lr', 'expected a number'),
                                ('[train]\namp = 1\n', 'train.amp', 'expected true or false'),
                                ('[model]\npillar_heights = [0.0, "a"]\n', 'model.pillar_heights', 'list of numbers'),
                                ('[data]\nimage_size = [128]\n', 'data.image_size', 'list of 2 integers'),
                                ('[model]\ngal = true\n', 'model.gal', 'expected a table'),
                                ('[data.prior]\nsource = 3\n', 'data.prior.source', 'expected a string'),
                                ('[train\n', 'invalid TOML', '')):
        cfg = tmp_path / 'bad.toml'
        cfg.write_text(body)
        _one_line(capsys, ['summary', '--config', str(cfg)], str(cfg), key, expected)
        _one_line(capsys, ['train', '--config', str(cfg), '--data', str(gt_only), '--out', str(tmp_path / 'r')],
                  str(cfg), key)
    assert not (tmp_path / 'r').exists()


def test_train_set_is_checked_like_the_file(tmp_path, capsys, gt_only):
    tiny = str(ROOT / 'configs' / 'tiny.toml')
    base = ['train', '--config', tiny, '--data', str(gt_only), '--out', str(tmp_path / 'r')]
    _one_line(capsys, [*base, '--set', 'train.stepz=3'], tiny, 'unknown key train.stepz (known: ')
    _one_line(capsys, [*base, '--set', 'model.bev_h="50"'], tiny, 'model.bev_h: expected an integer, got "50"')
    _one_line(capsys, [*base, '--set', 'train.lr'], '--set train.lr: expected KEY=VALUE')
    _one_line(capsys, [*base, '--set', 'data.prior.source=noisy'], 'data.prior.source=noisy', 'TOML value')
    # a valid override gets as far as the data check
    _one_line(capsys, [*base, '--set', 'train.lr=1e-3', '--set', 'model.gal.enabled=false'], 'no rendered images')
    assert not (tmp_path / 'r').exists()


def test_train_error_paths(tmp_path, capsys, gt_only):
    tiny = str(ROOT / 'configs' / 'tiny.toml')
    run = tmp_path / 'run'
    _one_line(capsys, ['train', '--config', tiny, '--data', str(gt_only), '--out', str(run)],
              'no rendered images', str(gt_only / 'train'))
    _one_line(capsys, ['train', '--config', tiny, '--data', str(gt_only), '--out', str(run), '--steps', '0'],
              '--steps', 'positive integer')
    _one_line(capsys, ['train', '--config', tiny, '--data', str(tmp_path / 'nowhere'), '--out', str(run)],
              'no such directory')
    _one_line(capsys, ['train', '--data', str(gt_only), '--out', str(run)], '--config is required')
    _one_line(capsys, ['train', '--data', str(gt_only), '--out', str(run), '--resume'], 'no checkpoint')
    run.mkdir()
    (run / 'last.pt').write_text('not a checkpoint')
    _one_line(capsys, ['train', '--data', str(gt_only), '--out', str(run), '--resume'], '--resume', 'last.pt')
    assert sorted(p.name for p in run.iterdir()) == ['last.pt']  # nothing written beside it
    assert not (tmp_path / 'nowhere').exists()


def test_eval_error_paths_and_the_default_split(tmp_path, capsys, gt_only):
    from hgeo.cli import choose_split

    assert choose_split(str(gt_only), None) == 'train'  # the one split present
    write_two_splits(tmp_path / 'two')
    assert choose_split(str(tmp_path / 'two'), None) == 'val'
    junk = tmp_path / 'junk.pt'
    junk.write_bytes(b'\x00 not a torch file')
    _one_line(capsys, ['eval', '--ckpt', str(junk), '--data', str(gt_only)], '--ckpt', str(junk))
    not_ours = tmp_path / 'dict.pt'
    import torch
    torch.save({'weights': torch.zeros(2)}, not_ours)
    _one_line(capsys, ['eval', '--ckpt', str(not_ours), '--data', str(gt_only)], 'not an hgeo checkpoint', "'model'")
    _one_line(capsys, ['eval', '--ckpt', str(junk), '--data', str(gt_only), '--split', 'val'],
              '--split val', 'it has train')
    _one_line(capsys, ['eval', '--ckpt', str(tmp_path / 'missing.pt'), '--data', str(gt_only)], 'no checkpoint at')
    _one_line(capsys, ['eval', '--ckpt', str(junk), '--data', str(gt_only), '--drop-cams', 'CAM_TOP'], 'CAM_TOP')
    _one_line(capsys, ['eval', '--ckpt', str(junk), '--data', str(gt_only), '--batch-size', '0'], '--batch-size')


def test_prior_error_paths_and_source_none(tmp_path, capsys, gt_only):
    _one_line(capsys, ['prior', str(gt_only), '--out', str(tmp_path / 'p')], 'no rendered semantic images',
              '--source none')
    _one_line(capsys, ['prior', str(gt_only), '--source', 'bogus'], '--source')
    _one_line(capsys, ['prior', str(tmp_path / 'nowhere')], 'no such dataset directory', 'nowhere')
    _one_line(capsys, ['prior', str(gt_only), '--split', 'val', '--source', 'none'], '--split val')
    _one_line(capsys, ['prior', str(gt_only), '--classes', 'divider,kerb'], 'kerb')
    assert main(['prior', str(gt_only), '--source', 'none', '--no-cache', '--out', str(tmp_path / 'p')]) == 0
    report = json.loads((tmp_path / 'p' / 'prior_iou.json').read_text())
    assert report['source'] == 'none' and report['frames'] == 2


def test_score_summary_and_usage_error_paths(tmp_path, capsys):
    write(tmp_path)
    _one_line(capsys, ['score', '--gt', str(tmp_path / 'gt.pkl'), '--pred', str(tmp_path / 'nope.pkl')], 'nope.pkl')
    (tmp_path / 'text.pkl').write_text('hello')
    _one_line(capsys, ['score', '--gt', str(tmp_path / 'gt.pkl'), '--pred', str(tmp_path / 'text.pkl')], 'text.pkl')
    _one_line(capsys, ['score', '--gt', str(tmp_path / 'text.pkl'), '--pred', str(tmp_path / 'pred.pkl')], 'text.pkl')
    _one_line(capsys, ['score', '--gt', str(tmp_path / 'gt.pkl'), '--pred', str(tmp_path / 'pred.pkl'),
                       '--benchmark', 'lanes'], '--benchmark', 'lanes')
    _one_line(capsys, ['score', '--gt', str(tmp_path / 'gt.pkl'), '--pred', str(tmp_path / 'pred.pkl'),
                       '--out', str(tmp_path / 'no' / 'dir' / 'm.json')], 'cannot write')
    _one_line(capsys, ['summary', '--config', str(tmp_path / 'missing.toml')], 'no such config file')
    for body in ('[model]\nbev_h = -1\n', '[model]\nnum_heads = 3\n'):  # well typed, but no model can be built
        (tmp_path / 'c.toml').write_text(body)
        _one_line(capsys, ['summary', '--config', str(tmp_path / 'c.toml')], str(tmp_path / 'c.toml'))
    _one_line(capsys, [], 'command')
    _one_line(capsys, ['bogus'], 'bogus')


def test_oracle_error_paths(tmp_path, capsys):
    write_two_splits(tmp_path)
    out = str(tmp_path / 'o.pkl')
    _one_line(capsys, ['oracle', '--data', str(tmp_path / 'nowhere'), '--out', out], 'nowhere')
    _one_line(capsys, ['oracle', '--data', str(tmp_path), '--out', out, '--split', 'test'], '--split test', 'train, val')
    _one_line(capsys, ['oracle', '--data', str(tmp_path), '--out', out, '--noise', '-1'], '--noise')
    _one_line(capsys, ['oracle', '--data', str(tmp_path), '--out', out, '--noise', 'far'], '--noise')
    _one_line(capsys, ['oracle', '--data', str(tmp_path), '--out', out, '--benchmark', 'maps'], '--benchmark')
    _one_line(capsys, ['oracle', '--data', str(tmp_path), '--out', str(tmp_path / 'data_dict_subset_B.json' / 'x')],
              'cannot write')
    (tmp_path / 'val' / '00000' / 'info' / '100.json').write_text('{"annotation": ')
    _one_line(capsys, ['oracle', '--data', str(tmp_path), '--out', out], '100.json')
    assert not (tmp_path / 'o.pkl').exists()


def test_oracle_scores_one_and_the_expected_drop_with_noise(tmp_path, capsys):
    write_two_splits(tmp_path)
    pred = tmp_path / 'o.pkl'
    for noise, det in ((0.0, 1.0), (1.5, 2 / 3), (2.5, 1 / 3), (3.5, 0.0)):
        assert main(['oracle', '--data', str(tmp_path), '--out', str(pred), '--noise', str(noise)]) == 0
        assert main(['score', '--gt', str(tmp_path), '--pred', str(pred), '--out', str(tmp_path / 'm.json')]) == 0
        metrics = json.loads((tmp_path / 'm.json').read_text())
        assert abs(metrics['DET_l'] - det) < 1e-6, (noise, metrics)
    assert main(['oracle', '--data', str(tmp_path), '--out', str(pred), '--benchmark', 'lanesegment',
                 '--split', 'val']) == 0
    assert main(['score', '--gt', str(tmp_path), '--pred', str(pred), '--benchmark', 'lanesegment',
                 '--out', str(tmp_path / 'm.json')]) == 0
    metrics = json.loads((tmp_path / 'm.json').read_text())
    assert abs(metrics['AP_ls'] - 1) < 1e-6 and abs(metrics['TOP_lsls'] - 1) < 1e-6
    assert 'hgeo oracle: 2 frames, lanesegment' in capsys.readouterr().out


def test_oracle_vectormap_on_generated_data_scores_one(tmp_path, gt_only):
    pred = tmp_path / 'v.pkl'
    assert main(['oracle', '--data', str(gt_only), '--out', str(pred), '--benchmark', 'vectormap']) == 0
    sub = pickle.loads(pred.read_bytes())
    cats = {v['category'] for frame in sub['results'].values() for v in frame['predictions']['vectors']}
    assert 'divider' in cats and 'boundary' in cats
    out = tmp_path / 'm.json'
    assert main(['score', '--gt', str(gt_only), '--pred', str(pred), '--benchmark', 'vectormap', '--out', str(out)]) == 0
    assert abs(json.loads(out.read_text())['mAP'] - 1) < 1e-6


def test_errors_through_the_entry_point_have_no_traceback(tmp_path):
    """The installed entry point (a fresh interpreter): one stderr line, exit 2."""
    junk = tmp_path / 'junk.pt'
    junk.write_text('junk')
    cfg = tmp_path / 'c.toml'
    cfg.write_text('[model]\nbev_h = "50"\n')
    for argv in (['eval', '--ckpt', str(junk), '--data', str(tmp_path)], ['summary', '--config', str(cfg)]):
        proc = subprocess.run([sys.executable, '-m', 'hgeo.cli', *argv], capture_output=True, text=True, timeout=120,
                              check=False)
        assert proc.returncode == 2 and proc.stderr.count('\n') == 1 and 'Traceback' not in proc.stderr, proc.stderr
