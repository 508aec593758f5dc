"""hgeo.train plots (centerline, lane-segment, vector-map): one PNG each, written atomically, predictions below the threshold left out."""

import numpy as np

from hgeo.train.plots import plot_bev, plot_submission


def _lane(x0, conf=None):
    pts = np.stack([np.linspace(x0, x0 + 20, 11), np.zeros(11), np.zeros(11)], 1)
    return {'points': pts, **({'confidence': conf} if conf is not None else {})}


def test_plot_submission_writes_one_png_per_frame(tmp_path):
    gt = {('val', '00000', '1'): {'annotation': {'lane_centerline': [_lane(0), _lane(20)],
                                                 'topology_lclc': np.array([[0, 1], [0, 0]])}}}
    pred = {'lane_centerline': [_lane(1, 0.9), _lane(30, 0.1)], 'topology_lclc': np.eye(2)}
    sub = {'results': {('val', '00000', '1'): {'predictions': pred}, ('val', '00000', '2'): {'predictions': pred}}}
    paths = plot_submission(tmp_path / 'png', sub, gt, limit=1)
    assert [p.name for p in paths] == ['val_00000_1.png']
    assert paths[0].read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert sorted(p.name for p in (tmp_path / 'png').iterdir()) == ['val_00000_1.png']  # no temporary left


def test_the_score_threshold_hides_predictions(tmp_path):
    pred = {'lane_centerline': [_lane(1, 0.9), _lane(-30, 0.2)]}
    shown = plot_bev(tmp_path / 'a.png', pred, score_threshold=0.0).read_bytes()
    hidden = plot_bev(tmp_path / 'b.png', pred, score_threshold=0.5).read_bytes()
    alone = plot_bev(tmp_path / 'c.png', {'lane_centerline': [_lane(1, 0.9)]}, score_threshold=0.5).read_bytes()
    assert hidden == alone != shown  # the lane below 0.5 is not drawn at all


def _segment(y, conf=None):
    line = lambda dy: np.stack([np.linspace(0, 20, 10), np.full(10, y + dy), np.zeros(10)], 1)
    return {'centerline': line(0.0), 'left_laneline': line(1.75), 'right_laneline': line(-1.75),
            'left_laneline_type': 1, 'right_laneline_type': 2, **({'confidence': conf} if conf is not None else {})}


def test_lane_segment_and_vector_figures_hide_low_scores_and_leave_one_png(tmp_path):
    from hgeo.train.segment_plots import plot_segments
    from hgeo.train.vector_plots import plot_vectors

    gt = {'lane_segment': [_segment(0.0)], 'area': []}
    shown = plot_segments(tmp_path / 'a.png', {'lane_segment': [_segment(0.5, 0.9), _segment(8.0, 0.2)]}, gt,
                          score_threshold=0.0).read_bytes()
    hidden = plot_segments(tmp_path / 'b.png', {'lane_segment': [_segment(0.5, 0.9), _segment(8.0, 0.2)]}, gt).read_bytes()
    alone = plot_segments(tmp_path / 'c.png', {'lane_segment': [_segment(0.5, 0.9)]}, gt).read_bytes()
    assert shown[:8] == b'\x89PNG\r\n\x1a\n' and hidden == alone != shown
    line = np.stack([np.linspace(0, 20, 20), np.full(20, 3.0)], 1)
    plot_vectors(tmp_path / 'v.png', {'vectors': [{'category': 'divider', 'points': line, 'confidence': 0.9}]},
                 {'divider': [line]})
    assert (tmp_path / 'v.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['a.png', 'b.png', 'c.png', 'v.png']
