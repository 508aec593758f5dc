"""The data config (``hgeo.data.config``)."""

import pytest

from hgeo.data.config import PriorConfig


def test_learned_prior_config_needs_a_segmenter_and_its_classes():
    with pytest.raises(ValueError, match="prior.segmenter"):
        PriorConfig(source="learned")
    with pytest.raises(ValueError, match="divider_dashed"):
        PriorConfig(source="learned", segmenter="x.pt", classes=("divider_dashed",))
    assert PriorConfig(source="learned", segmenter="x.pt").segmenter == "x.pt"
