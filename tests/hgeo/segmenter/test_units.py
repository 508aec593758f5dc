"""Segmenter pieces that need no dataset: the network's shapes, IoU, labels, config, augmentation."""

from pathlib import Path

import numpy as np
import pytest
import torch

from hgeo.config import ConfigError
from hgeo.data.config import PriorConfig
from hgeo.segmenter.augment import Photometric
from hgeo.segmenter.config import SEG_CLASSES, SegmenterConfig, SegModelConfig
from hgeo.segmenter.data import label_lut
from hgeo.segmenter.evaluate import confusion, iou_from_confusion
from hgeo.segmenter.model import UNet
from hgeo.segmenter.train import class_weights

ROOT = Path(__file__).resolve().parents[3]


def test_unet_keeps_any_input_size():
    net = UNet(SegModelConfig(channels=(4, 8, 8), blocks=1)).eval()
    with torch.no_grad():
        for h, w in ((37, 61), (32, 64), (9, 9)):
            assert net(torch.rand(2, 3, h, w)).shape == (2, len(SEG_CLASSES), h, w)
    with pytest.raises(ValueError, match=r"\(B, 3, h, w\)"):
        net(torch.rand(3, 8, 8))


def test_iou_of_a_perfect_prediction_is_one_and_of_a_known_mistake_exact():
    rng = np.random.default_rng(0)
    label = rng.integers(0, len(SEG_CLASSES), size=(3, 20, 30))
    assert all(v == 1.0 for v in iou_from_confusion(confusion(label, label)).values())
    road, div = SEG_CLASSES.index("road"), SEG_CLASSES.index("divider")
    label = np.full((1, 4, 4), road)
    label[0, 0, :2] = div  # two divider pixels
    pred = label.copy()
    pred[0, 0, 0] = road  # one missed
    iou = iou_from_confusion(confusion(pred, label))
    assert iou["divider"] == 0.5 and iou["road"] == 14 / 15 and iou["stop_line"] is None
    with pytest.raises(ValueError, match="same shape"):
        confusion(pred, label[:, :2])


def test_label_lut_maps_semantic_names_and_leaves_the_rest_background():
    names = {"sky": 0, "road": 1, "lane_divider_dashed": 2, "lane_divider_solid": 3, "road_boundary": 4,
             "ped_crossing": 5, "stop_line": 6, "sidewalk": 7, "vehicle": 9}
    lut = label_lut(names)
    want = {0: "background", 1: "road", 2: "divider", 3: "divider", 4: "road_boundary", 5: "ped_crossing",
            6: "stop_line", 7: "background", 9: "background", 200: "background"}
    assert {k: SEG_CLASSES[lut[k]] for k in want} == want


def test_class_weights_favour_thin_classes():
    cfg = SegmenterConfig()
    freq = np.array([0.01, 0.005, 0.01, 0.0, 0.3, 0.675])
    w = class_weights(freq, cfg)
    assert w[SEG_CLASSES.index("divider")] > 5 * w[SEG_CLASSES.index("road")] > 0
    assert w.max() == cfg.train.max_class_weight  # absent stop_line capped
    fixed = cfg.replace_train(class_weights=(1.0,) * 6)
    assert class_weights(freq, fixed).tolist() == [1.0] * 6


def test_config_errors_name_the_file_and_key(tmp_path):
    bad = tmp_path / "seg.toml"
    bad.write_text("[model]\nchannels = [8, 16]\nbogus = 1\n")
    with pytest.raises(ConfigError, match=r"seg\.toml: unknown key model\.bogus"):
        SegmenterConfig.load(bad)
    bad.write_text("[train]\nsteps = \"ten\"\n")
    with pytest.raises(ConfigError, match=r"seg\.toml: train\.steps: expected an integer"):
        SegmenterConfig.load(bad)
    bad.write_text("[train]\nclass_weights = [1.0, 2.0]\n")
    with pytest.raises(ConfigError, match="6 values"):
        SegmenterConfig.load(bad)
    cfg = SegmenterConfig.load(ROOT / "configs" / "segmenter.toml")
    assert SegmenterConfig.from_flat(cfg.flat()) == cfg


def test_learned_prior_config_needs_a_segmenter_and_its_classes():
    with pytest.raises(ValueError, match="prior.segmenter"):
        PriorConfig(source="learned")
    with pytest.raises(ValueError, match="divider_dashed"):
        PriorConfig(source="learned", segmenter="x.pt", classes=("divider_dashed",))
    assert PriorConfig(source="learned", segmenter="x.pt").segmenter == "x.pt"


def test_augmentation_changes_pixels_not_labels_and_is_seeded():
    x = torch.rand(4, 3, 16, 24)
    y = torch.randint(0, 6, (4, 16, 24))
    aug = Photometric(SegmenterConfig().augment)
    torch.manual_seed(1)
    a, la = aug(x, y)
    torch.manual_seed(1)
    b, lb = aug(x, y)
    assert torch.equal(a, b) and torch.equal(la, lb)
    assert a.shape == x.shape and a.min() >= 0 and a.max() <= 1 and not torch.allclose(a, x)
    for i in range(4):  # a label is either unchanged or mirrored, as its image
        assert torch.equal(la[i], y[i]) or torch.equal(la[i], y[i].flip(-1))
    with pytest.raises(ValueError, match="labels"):
        aug(x, y[:, :8])
