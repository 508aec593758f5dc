"""simdata.writer: the frame JSON record, the data_dict update and the collected (official) form."""

import json

import numpy as np
import pytest

from simdata.writer import COORD_DECIMALS, JSON_VERSION, collect_frame, frame_record, update_data_dict


def _meta(n_lanes=2, n_te=1):
    lanes = [{"id": str(i), "points": np.linspace(0, 1, 201 * 3).reshape(201, 3).tolist()} for i in range(n_lanes)]
    tes = [{"id": "t", "points": [[1.0, 2.0], [3.0, 4.0]]} for _ in range(n_te)]
    cam = {"extrinsic": {"rotation": np.eye(3).tolist(), "translation": [0, 0, 1]},
           "intrinsic": {"K": np.eye(3).tolist(), "distortion": []}}
    return {"pose": {"rotation": np.eye(3).tolist(), "translation": [1, 2, 3]}, "sensor": {"CAM_FRONT": cam},
            "annotation": {"lane_centerline": lanes, "traffic_element": tes,
                           "topology_lclc": np.zeros((n_lanes, n_lanes), int).tolist(),
                           "topology_lcte": np.ones((n_lanes, n_te), int).tolist()}}


def test_frame_record_rounds_annotations_but_not_the_pose():
    pose = np.eye(4)
    pose[:3, :3] = [[np.cos(0.3), -np.sin(0.3), 0], [np.sin(0.3), np.cos(0.3), 0], [0, 0, 1]]
    rec = frame_record(segment_id="00001", timestamp=1600000000000000, sensor={}, world_SE3_ego=pose,
                       annotation={"lane_centerline": [{"points": np.array([[1 / 3, 2 / 3, 0.0]])}]})
    assert rec["version"] == JSON_VERSION and rec["timestamp"] == "1600000000000000"
    assert rec["annotation"]["lane_centerline"][0]["points"] == [[round(1 / 3, COORD_DECIMALS), round(2 / 3, COORD_DECIMALS),
                                                                  0.0]]
    assert np.array_equal(rec["pose"]["rotation"], pose[:3, :3])  # full float64: still orthonormal


def test_collect_frame_gives_official_dtypes_and_subsamples_centerlines():
    meta = collect_frame(_meta(), point_interval=20)
    lane = meta["annotation"]["lane_centerline"][0]["points"]
    assert lane.dtype == np.float32 and lane.shape == (11, 3)
    assert meta["pose"]["translation"].dtype == np.float64
    assert meta["sensor"]["CAM_FRONT"]["intrinsic"]["K"].dtype == np.float64
    assert meta["annotation"]["topology_lcte"].dtype == np.int8
    assert meta["annotation"]["traffic_element"][0]["points"].dtype == np.float32


@pytest.mark.parametrize("n_lanes, n_te", [(0, 2), (3, 0), (0, 0)])
def test_empty_topology_matrices_keep_their_2d_shape(n_lanes, n_te):
    meta = json.loads(json.dumps(_meta(n_lanes, n_te)))  # through JSON, as a frame file is read
    ann = collect_frame(meta, point_interval=1)["annotation"]
    assert ann["topology_lclc"].shape == (n_lanes, n_lanes) and ann["topology_lcte"].shape == (n_lanes, n_te)


def test_update_data_dict_replaces_one_split_sorted(tmp_path):
    update_data_dict(tmp_path, "train", {"00001": ["5.json", "3.json"], "00000": ["1.json"]})
    data = update_data_dict(tmp_path, "val", {"00000": ["9.json"]})
    assert data == {"train": {"00000": ["1.json"], "00001": ["3.json", "5.json"]}, "val": {"00000": ["9.json"]}}
    assert list(json.loads((tmp_path / "data_dict_subset_B.json").read_text())["train"]) == ["00000", "00001"]
    (tmp_path / "data_dict_subset_B.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match=r"data_dict_subset_B\.json: expected \{split: .*got list"):
        update_data_dict(tmp_path, "val", {})
