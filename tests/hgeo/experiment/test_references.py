"""The reference predictors (`hgeo.experiment.references`): the shift search on synthetic rasters, the
nearest-prior and constant predictors on a prepared tiny protocol, and `hgeo experiment references`."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hgeo.data import DataConfig
from hgeo.experiment.references import (
    METRICS,
    best_shifts,
    cells_to_metres,
    constant_predictor,
    copied_prediction,
    load_references,
    nearest_prior_predictor,
    references_path,
    score,
    shift_grid,
)

CELL = DataConfig().cell_size  # 0.512 m


def _pattern(rng, shape=(200, 100), box=(40, 160, 20, 80), p=0.1) -> np.ndarray:
    out = np.zeros(shape, bool)
    r0, r1, c0, c1 = box
    out[r0:r1, c0:c1] = rng.random((r1 - r0, c1 - c0)) < p
    return out


def _shifted(mask: np.ndarray, dr: int, dc: int) -> np.ndarray:
    """`mask` moved down `dr` rows and right `dc` columns; what leaves the raster is lost."""
    out = np.zeros_like(mask)
    H, W = mask.shape
    out[max(dr, 0): H + min(dr, 0), max(dc, 0): W + min(dc, 0)] = mask[max(-dr, 0): H - max(dr, 0),
                                                                       max(-dc, 0): W - max(dc, 0)]
    return out


def test_shift_grid_covers_the_range_smallest_first():
    grid = shift_grid(3.0, CELL)
    assert len(grid) == 13 * 13 and grid[0].tolist() == [0, 0]  # ±3 m = ±6 cells of 0.512 m
    assert np.abs(grid).max() == 6 and len({tuple(g) for g in grid.tolist()}) == len(grid)
    assert (np.diff(np.abs(grid).sum(1)) >= 0).all()
    assert shift_grid(0.0, CELL).tolist() == [[0, 0]]


def test_the_search_recovers_a_known_shift():
    rng = np.random.default_rng(0)
    library = np.stack([_pattern(rng) for _ in range(5)])
    shifts = shift_grid(3.0, CELL)
    truth = [(3, -2), (0, 0), (-6, 6), (1, 5)]
    picks = [3, 0, 4, 1]
    query = np.stack([_shifted(library[k], *s) for k, s in zip(picks, truth)])
    idx, shift, iou = best_shifts(query, library, shifts)
    assert idx.tolist() == picks and shift.tolist() == [list(s) for s in truth]
    assert np.allclose(iou, 1.0)
    # a partial match: half of the query's cells are noise, the shift is still found
    noisy = query[:1] | _pattern(np.random.default_rng(1), p=0.1)
    idx, shift, iou = best_shifts(noisy, library, shifts)
    assert idx.tolist() == [3] and shift.tolist() == [[3, -2]] and 0.3 < iou[0] < 1.0
    # a shift beyond the range is not reached: the best in range is worse than a perfect match
    _, _, iou = best_shifts(_shifted(library[2], 9, 0)[None], library[2:3], shifts)
    assert iou[0] < 0.5


def test_content_leaving_the_raster_is_lost_not_counted():
    library = np.zeros((1, 200, 100), bool)
    library[0, 190:200, 40:60] = True  # a block at the back edge of the raster
    query = _shifted(library[0], 4, 0)[None]  # 4 of its 10 rows leave the raster
    _, shift, iou = best_shifts(query, library, shift_grid(3.0, CELL))
    assert shift.tolist() == [[4, 0]] and iou[0] == 1.0


def test_empty_and_tied_queries():
    shifts = shift_grid(3.0, CELL)
    library = np.stack([_pattern(np.random.default_rng(2))] * 2)  # two identical masks
    idx, shift, iou = best_shifts(np.zeros((1, 200, 100), bool), library, shifts)
    assert idx.tolist() == [0] and shift.tolist() == [[0, 0]] and iou.tolist() == [0.0]
    idx, shift, iou = best_shifts(library[:1], library, shifts)
    assert idx.tolist() == [0] and shift.tolist() == [[0, 0]]  # ties: the lower index, the smaller shift


def test_the_shift_in_metres_moves_the_library_lanes_onto_the_query():
    """Rasterise lane points on the BEV grid (`hgeo.data.ipm`: row 0 front = +x, column 0 left = +y), move
    them by a known offset in metres, rasterise again: the search's shift in metres is that offset."""
    cfg = DataConfig()
    (xh, yh), (dx, dy) = cfg.bev_range, cfg.cell_size
    t = np.linspace(0, 1, 400)
    lanes = [np.stack([-20 + 40 * t, y + 2 * np.sin(3 * t)], 1) for y in (-5.0, -1.5, 2.0, 6.0)]
    lanes.append(np.stack([8 + 0 * t, -10 + 20 * t], 1))  # a stop line

    def raster(offset):
        m = np.zeros(cfg.bev_size, bool)
        for pts in lanes:
            p = pts + offset
            m[np.floor((xh - p[:, 0]) / dx).astype(int), np.floor((yh - p[:, 1]) / dy).astype(int)] = True
        return m

    offset = np.array([4 * dx, -3 * dy])  # 2.048 m forward, 1.536 m to the right
    _, shift, iou = best_shifts(raster(offset)[None], raster(np.zeros(2))[None], shift_grid(3.0, CELL))
    assert iou[0] == 1.0 and np.allclose(cells_to_metres(shift[0], cfg.cell_size), offset)


# ------------------------------------------------------------------ on prepared data

@pytest.fixture(scope='module')
def data_cfg(tiny_protocol):
    from hgeo.experiment.protocol import load_protocol, row_config

    protocol = load_protocol(tiny_protocol)
    return row_config(protocol.run, {}, str(protocol.path), 'the run config').data


def test_nearest_prior_on_its_own_split_finds_every_frame_itself(prepared, data_cfg, tiny_frames):
    res = nearest_prior_predictor(prepared, data_cfg, split='train', source_split='train')
    assert res['frames'] == tiny_frames['train']
    assert res['metrics']['DET_l'] == 1.0 and res['metrics']['TOP_ll'] == 1.0
    for m in res['matches']:
        assert m['source'] == m['token'] and m['shift_m'] == [0.0, 0.0] and m['iou'] == 1.0
    assert res['shifted_frames'] == 0 and res['mean_iou'] == 1.0


def test_nearest_prior_on_val_copies_a_training_frame(prepared, data_cfg):
    from hgeo.train.evaluate import gt_collection

    res = nearest_prior_predictor(prepared, data_cfg, split='val', source_split='train')
    train = set(gt_collection(prepared, 'train'))
    assert res['frames'] == 1 and all(tuple(m['source']) in train for m in res['matches'])
    assert 0.0 < res['mean_iou'] < 1.0 and 0.0 <= res['metrics']['DET_l'] <= 1.0
    assert all(abs(v) <= 6 * CELL[0] + 1e-9 for m in res['matches'] for v in m['shift_m'])


def test_constant_predictor_returns_the_best_of_its_frames(prepared, tiny_frames):
    from hgeo.train.evaluate import gt_collection

    train, val = gt_collection(prepared, 'train'), gt_collection(prepared, 'val')
    res = constant_predictor(prepared, frames=8, split='val')
    assert res['frames'] == tiny_frames['train'] == len(res['rows'])  # at most the split's frames
    assert {tuple(r['source']) for r in res['rows']} == set(train)
    for row in res['rows']:  # each row is that one frame copied into every val frame
        pred = copied_prediction(train[tuple(row['source'])]['annotation'])
        assert score(val, {t: pred for t in val}, 'val', 'x') == {k: row[k] for k in METRICS}
    assert res['best'] == max(res['rows'], key=lambda r: r['DET_l'])
    assert res['median_DET_l'] == sorted(r['DET_l'] for r in res['rows'])[1]
    one = constant_predictor(prepared, frames=1, split='val')
    assert one['frames'] == 1 and one['best']['source'] == list(min(train))
    # on its own split, copying a frame scores it perfectly on that frame only
    own = constant_predictor(prepared, frames=8, split='train')
    assert 0.0 < own['best']['DET_l'] < 1.0


def test_references_command_writes_reuses_and_loads(tiny_protocol, prepared, tmp_path, capsys):
    from hgeo.cli import main

    argv = ['experiment', 'references', '--protocol', str(tiny_protocol), '--data', str(prepared)]
    assert load_references(prepared, 'ood') is None
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert 'constant: DET_l' in out and 'nearest_prior: DET_l' in out and 'computed in' in out
    path = references_path(prepared, 'val')
    stored = load_references(prepared, 'val')
    assert stored == json.loads(path.read_text()) and stored['split'] == 'val'
    for name in ('constant', 'nearest_prior'):
        assert set(stored['references'][name]['metrics']) == set(METRICS)
    assert stored['references']['nearest_prior']['frames'] == 1
    mtime = path.stat().st_mtime_ns
    assert main(argv) == 0 and 'reused' in capsys.readouterr().out and path.stat().st_mtime_ns == mtime
    assert main([*argv, '--const-frames', '2']) == 0 and 'computed in' in capsys.readouterr().out
    assert load_references(prepared, 'val')['inputs']['const_frames'] == 2

    for bad, match in (([*argv, '--split', 'train'], '--split: expected one of val, ood'),
                       (['experiment', 'references', '--protocol', str(tiny_protocol), '--data', str(tmp_path)],
                        'holds no prepared experiment data')):
        assert main(bad) == 2
        err = capsys.readouterr().err
        assert match in err and err.startswith('hgeo experiment references') and err.count('\n') == 1, err


def test_the_vector_map_constant_guess_copies_one_training_frame(tiny_protocol, prepared, tiny_frames, capsys):
    from hgeo.cli import main
    from hgeo.experiment.segment_references import constant_segment_predictor, segment_references_path
    from hgeo.metrics import evaluate_vectormap
    from hgeo.metrics.oracle import oracle_submission
    from hgeo.train.segment_evaluate import segment_gt
    from hgeo.train.submission import submission

    res = constant_segment_predictor(prepared, frames=8, split='val', benchmark='vectormap')
    assert set(res['metrics']) == {'AP_ped', 'AP_div', 'AP_boun', 'mAP'} and res['frames'] == tiny_frames['train']
    assert res['best'] == max(res['rows'], key=lambda r: r['mAP'])
    train, val = segment_gt(prepared, 'train'), segment_gt(prepared, 'val')
    row = res['rows'][0]  # that training frame's map elements copied into every val frame
    pred = oracle_submission({tuple(row['source']): train[tuple(row['source'])]}, 'vectormap')['results']
    m = evaluate_vectormap(val, submission({t: pred[tuple(row['source'])] for t in val}), split='val')
    assert {k: float(m[k]) for k in res['metrics']} == {k: row[k] for k in res['metrics']}
    argv = ['experiment', 'references', '--protocol', str(tiny_protocol), '--data', str(prepared), '--benchmark',
            'vectormap']
    assert main(argv) == 0 and 'constant: AP_ped' in capsys.readouterr().out
    assert json.loads(segment_references_path(prepared, 'val', 'vectormap').read_text())['split'] == 'val'
