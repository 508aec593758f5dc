"""The segmenter config (``hgeo.segmenter.config``): one-line errors, the flat round trip."""

from pathlib import Path

import pytest

from hgeo.config import ConfigError
from hgeo.segmenter.config import SegmenterConfig

ROOT = Path(__file__).resolve().parents[3]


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


def test_thin_class_keys_are_checked(tmp_path):
    bad = tmp_path / "seg.toml"
    for body, needle in (("rare_classes = [\"zebra\"]", "train.rare_classes"),
                         ("rare_fraction = 1.5", "train.rare_fraction"),
                         ("dice_weight = -1.0", "train.dice_weight")):
        bad.write_text(f"[train]\n{body}\n")
        with pytest.raises(ConfigError, match=needle) as e:
            SegmenterConfig.load(bad)
        assert "seg.toml" in str(e.value) and "\n" not in str(e.value)
    bad.write_text("[train]\ndice_weight = 0.5\nlovasz_weight = 0.25\nrare_fraction = 0.3\n"
                   "rare_classes = [\"stop_line\", \"ped_crossing\"]\n")
    cfg = SegmenterConfig.load(bad)
    assert cfg.train.rare_classes == ("stop_line", "ped_crossing")
    assert SegmenterConfig.from_flat(cfg.flat()) == cfg
