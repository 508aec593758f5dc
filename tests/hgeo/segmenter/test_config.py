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
