"""simdata -> hgeo: generated data scores exactly as the OpenLane-V2 semantics say it must."""

import pytest

from hgeo.metrics import evaluate_centerline, evaluate_lanesegment
from hgeo.metrics.oracle import oracle_submission
from simdata.generate import GenerateJob, generate


@pytest.fixture(scope="module")
def crossroad_val(tmp_path_factory):
    root = tmp_path_factory.mktemp("pipeline") / "data"
    generate(GenerateJob(scene="crossroad", out=root, split="val", frames=6, segments=1, seed=1, render=False),
             progress=False)
    return root


@pytest.mark.parametrize("source", ["pkl", "dir"])
def test_perfect_submission_scores_one(crossroad_val, source):
    gt = crossroad_val / "data_dict_subset_B_val.pkl" if source == "pkl" else crossroad_val
    scores = evaluate_centerline(gt, oracle_submission(gt))
    assert scores == pytest.approx({"DET_l": 1.0, "DET_t": 1.0, "TOP_ll": 1.0, "TOP_lt": 1.0, "OLS": 1.0})


def test_perfect_lanesegment_submission_scores_one(crossroad_val):
    gt = crossroad_val / "data_dict_subset_B_val_lanesegnet.pkl"
    scores = evaluate_lanesegment(gt, oracle_submission(gt, "lanesegment"))
    assert scores["AP_ls"] == pytest.approx(1.0)
    assert scores["AP_ped"] == pytest.approx(1.0)
    assert scores["TOP_lsls"] == pytest.approx(1.0)
    assert scores["DET_a"] == pytest.approx(1.0)


def test_lateral_shift_lowers_det_l_monotonically(crossroad_val):
    gt = crossroad_val / "data_dict_subset_B_val.pkl"
    det = [evaluate_centerline(gt, oracle_submission(gt, shift=s))["DET_l"] for s in (0.0, 0.5, 1.5, 2.5)]
    assert det[0] == pytest.approx(1.0)
    assert det[0] >= det[1] > det[2] > det[3]
