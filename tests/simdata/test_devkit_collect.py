"""The official devkit reads our output: its own collectors turn our dataset folder into the same
.pkl files we write. Needs `.venv-devkit/bin/python` (`make devkit`); skipped where it is missing."""

import pickle
import subprocess
from pathlib import Path

import numpy as np
import pytest

from simdata.geometry import distance_to_polyline

from .conftest import make_dataset

ROOT = Path(__file__).resolve().parents[2]
DEVKIT_PYTHON = ROOT / ".venv-devkit" / "bin" / "python"

pytestmark = pytest.mark.skipif(not DEVKIT_PYTHON.exists(),
                                reason=f"official devkit interpreter {DEVKIT_PYTHON} not found (`make devkit`)")

COLLECT = """
import json, sys
from openlanev2.centerline.preprocessing import collect as collect_cl
from openlanev2.lanesegment.preprocessing import collect as collect_ls
root = sys.argv[1]
data_dict = json.load(open(root + '/data_dict_subset_B.json'))
collect_cl(root, data_dict, 'devkit_val', point_interval=20)
collect_ls(root, data_dict, 'devkit_val_ls',
           n_points={'centerline': 10, 'left_laneline': 10, 'right_laneline': 10, 'area': 20})
"""


def _assert_same(ours, theirs, path="", resampled=False):
    if isinstance(ours, dict):
        assert set(theirs) <= set(ours), f"{path}: devkit keys {set(theirs) - set(ours)} missing from ours"
        for key in theirs:
            _assert_same(ours[key], theirs[key], f"{path}/{key}", resampled)
    elif isinstance(ours, list):
        assert len(ours) == len(theirs), path
        for i, (a, b) in enumerate(zip(ours, theirs)):
            _assert_same(a, b, f"{path}[{i}]", resampled)
    elif isinstance(ours, np.ndarray):
        assert ours.dtype == theirs.dtype and ours.shape == theirs.shape, f"{path}: {ours.dtype}{ours.shape}"
        if resampled and ours.ndim == 2 and ours.shape[1] == 3:
            # the devkit resampled our curve again: its points must lie on ours, same endpoints
            assert distance_to_polyline(theirs.astype(float), ours).max() < 1e-4, path
            np.testing.assert_allclose(ours[[0, -1]], theirs[[0, -1]], atol=1e-5, err_msg=path)
        else:
            np.testing.assert_array_equal(ours, theirs, err_msg=path)
    else:
        assert ours == theirs, path


def test_devkit_collectors_reproduce_our_collections(tmp_path):
    root = make_dataset(tmp_path / "data", segments=1, frames=3)
    subprocess.run([str(DEVKIT_PYTHON), "-c", COLLECT, str(root)], check=True, capture_output=True,
                   cwd=tmp_path)
    # The lane-segment collector resamples our 10/20-point curves once more, evenly along their
    # chords (ours are evenly spaced along the dense SUMO curve), so its points slide along our
    # curves; everything else must be identical.
    for ours_name, theirs_name, resampled in (("data_dict_subset_B_val.pkl", "devkit_val.pkl", False),
                                              ("data_dict_subset_B_val_lanesegnet.pkl", "devkit_val_ls.pkl", True)):
        with open(root / ours_name, "rb") as f:
            ours = pickle.load(f)
        with open(root / theirs_name, "rb") as f:
            theirs = pickle.load(f)
        assert list(ours) == list(theirs)
        _assert_same(ours, theirs, ours_name, resampled)
