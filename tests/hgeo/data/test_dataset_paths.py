"""The dataset checks names from the data_dict and each image_path before they become paths."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from hgeo.cli import main
from hgeo.data import OpenLaneDataset
from hgeo.train.checkpoint import save_checkpoint
from hgeo.train.config import Config
from hgeo.train.factory import build_model
from simdata.rig import Rig
from simdata.safe_paths import UnsafePathError

TS = '1600000000000000'
TINY = Path(__file__).resolve().parents[3] / 'configs' / 'tiny.toml'


def write_frame(root, seg='00000', image_path=None):
    """One val frame with six JPEGs; ``image_path`` replaces CAM_FRONT's."""
    rig = Rig.nuscenes(160, 90)
    for cam in rig.names:
        (root / 'val' / seg / 'image' / cam).mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(root / 'val' / seg / 'image' / cam / f'{TS}.jpg'), np.full((90, 160, 3), 100, np.uint8))
    sensor = rig.sensor_block(lambda cam: f'val/{seg}/image/{cam}/{TS}.jpg')
    if image_path is not None:
        sensor['CAM_FRONT']['image_path'] = image_path
    info = root / 'val' / seg / 'info'
    info.mkdir(parents=True, exist_ok=True)
    ann = {'lane_centerline': [{'id': '1', 'points': [[x, 0.0, 0.0] for x in np.linspace(2, 30, 201)],
                                'is_intersection_or_connector': False}],
           'traffic_element': [], 'topology_lclc': [[0]], 'topology_lcte': [[]]}
    meta = {'segment_id': seg, 'timestamp': TS, 'sensor': sensor,
            'pose': {'rotation': np.eye(3).tolist(), 'translation': [0, 0, 0]}, 'annotation': ann}
    (info / f'{TS}.json').write_text(json.dumps(meta, default=lambda a: np.asarray(a).tolist()))
    (root / 'data_dict_subset_B.json').write_text(json.dumps({'val': {seg: [f'{TS}.json']}}))
    return root


def test_a_traversing_segment_id_is_refused(tmp_path):
    root = write_frame(tmp_path / 'data')
    (root / 'data_dict_subset_B.json').write_text(json.dumps({'val': {'../../elsewhere': [f'{TS}.json']}}))
    with pytest.raises(UnsafePathError, match=r"data_dict_subset_B\.json: segment id '../../elsewhere'"):
        OpenLaneDataset(root, 'val')
    (root / 'data_dict_subset_B.json').write_text(json.dumps({'val': {'00000': ['../../x.json']}}))
    with pytest.raises(UnsafePathError, match="frame name in segment 00000 '../../x'"):
        OpenLaneDataset(root, 'val')


@pytest.mark.parametrize('image_path', ['../outside.jpg', '/etc/passwd'])
def test_a_traversing_image_path_is_refused(tmp_path, image_path):
    root = write_frame(tmp_path / 'data', image_path=image_path)
    cfg = Config.load(TINY).data
    ds = OpenLaneDataset(root, 'val', cfg)
    with pytest.raises(UnsafePathError, match=f"sensor.CAM_FRONT.image_path '{image_path}' leaves the dataset root"):
        ds[0]


def test_hgeo_eval_refuses_a_traversing_image_path(tmp_path, capsys):
    """Through the real CLI with a real (untrained) model: one line, exit 2, no metrics written."""
    root = write_frame(tmp_path / 'data', image_path='../outside.jpg')
    cv2.imwrite(str(tmp_path / 'outside.jpg'), np.zeros((90, 160, 3), np.uint8))  # would be read otherwise
    cfg = Config.load(TINY)
    model, _, _ = build_model(cfg.model)
    ckpt = tmp_path / 'last.pt'
    save_checkpoint(ckpt, model=model, optimizer=None, scheduler=None, step=0, config_flat=cfg.flat(), revision='t')
    out = tmp_path / 'm.json'
    rc = main(['eval', '--ckpt', str(ckpt), '--data', str(root), '--split', 'val', '--out', str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count('\n') == 1 and 'Traceback' not in err, err
    assert "sensor.CAM_FRONT.image_path '../outside.jpg' leaves the dataset root" in err
    assert not out.exists() and not out.with_suffix('.pkl').exists()
