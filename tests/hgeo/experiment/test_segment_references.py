"""The lane-segment constant guess copies a frame's GT: into that frame it scores 1."""

from __future__ import annotations

import pytest

from hgeo.experiment.segment_references import copied_segments
from hgeo.metrics import evaluate_lanesegment
from hgeo.train.submission import submission
from tests.hgeo.train.test_segment_submission import gt_frames


def test_a_frame_copied_into_itself_scores_one_and_elsewhere_less():
    gt = gt_frames([('val', 'a', '0')])
    (token, frame), = gt.items()
    pred = copied_segments(frame['annotation'])
    assert [a['category'] for a in pred['predictions']['area']] == [1]
    m = evaluate_lanesegment(gt, submission({token: pred}))
    assert m['AP_ls'] == pytest.approx(1.0) and m['AP_ped'] == pytest.approx(1.0) and m['TOP_lsls'] == pytest.approx(1.0)
    moved = {**frame['annotation'], 'lane_segment': [
        {**s, **{k: s[k] + [0, 6.0, 0] for k in ('centerline', 'left_laneline', 'right_laneline')}}
        for s in frame['annotation']['lane_segment']]}
    assert evaluate_lanesegment(gt, submission({token: copied_segments(moved)}))['AP_ls'] == 0.0
