import numpy as np
import pytest

from hgeo.metrics import SubmissionError, check_submission, evaluate_centerline

T = ('val', 'seg', '1')


@pytest.fixture
def sub(build):
    lanes = [build.straight(0, 10, 0), build.straight(0, 10, 4)]
    return {'method': 'm', 'results': {T: build.pred_frame(lanes, [0.9, 0.8], [([[0, 0], [5, 5]], 1, 0.7)])}}


def test_valid_submission_is_normalized(sub):
    out = check_submission(sub, [T])
    assert len(out[T]['lanes']) == 2 and out[T]['lanes'][0].dtype == np.float64
    assert out[T]['te_boxes'].shape == (1, 2, 2)


@pytest.mark.parametrize('mutate, field', [
    (lambda p: p['lane_centerline'][1].update(points=np.zeros((11, 2))), 'lane_centerline[1].points'),
    (lambda p: p['lane_centerline'][0].pop('confidence'), 'lane_centerline[0].confidence'),
    (lambda p: p['lane_centerline'][0].update(confidence=float('nan')), 'lane_centerline[0].confidence'),
    (lambda p: p['traffic_element'][0].update(points=np.zeros((3, 2))), 'traffic_element[0].points'),
    (lambda p: p['traffic_element'][0].update(id=1), 'traffic_element[0].id'),
    (lambda p: p.update(topology_lclc=np.zeros((2, 3))), 'topology_lclc'),
    (lambda p: p.update(topology_lcte=np.zeros((2, 2))), 'topology_lcte'),
    (lambda p: p.pop('traffic_element'), 'predictions/traffic_element'),
    (lambda p: p['lane_centerline'][0].update(points=np.full((3, 3), np.inf)), 'lane_centerline[0].points'),
])
def test_malformed_field_is_named(sub, mutate, field):
    mutate(sub['results'][T]['predictions'])
    with pytest.raises(SubmissionError) as info:
        check_submission(sub, [T])
    assert str(T) in str(info.value) and field in str(info.value)


def test_token_sets_must_be_equal(sub):
    with pytest.raises(SubmissionError, match='token sets differ'):
        check_submission(sub, [T, ('val', 'seg', '2')])
    with pytest.raises(SubmissionError, match='not in the GT'):
        check_submission(sub, [])


def test_not_a_dict_and_missing_results():
    with pytest.raises(SubmissionError, match='submission'):
        check_submission([], [T])
    with pytest.raises(SubmissionError, match='results: missing'):
        check_submission({'method': 'x'}, [T])


def test_evaluate_raises_submission_error(build, sub):
    gt = {T: build.gt_frame([build.straight(0, 10, 0)])}
    sub['results'][T]['predictions']['lane_centerline'][0]['points'] = 'oops'
    with pytest.raises(SubmissionError, match='lane_centerline\\[0\\].points'):
        evaluate_centerline(gt, sub)


def test_out_of_range_attribute_and_category_are_accepted_like_check_results(build):
    """The devkit's check_results checks neither value (see test_devkit_parity for its numbers)."""
    lane = build.straight(0, 20, 0)
    box = [[0, 0], [50, 40]]
    gt = {('val', 's', '1'): build.gt_frame([lane], [(box, 1)], lcte=[[1]])}
    sub = {'results': {('val', 's', '1'): build.pred_frame([lane], [0.9], [(box, 99, 0.9)], lcte=[[0.9]])}}
    sub['results'][('val', 's', '1')]['predictions']['traffic_element'][0]['category'] = 7
    out = evaluate_centerline(gt, sub)
    assert out['DET_t'] == pytest.approx(12 / 13) and out['TOP_lt'] == pytest.approx(1.0)
