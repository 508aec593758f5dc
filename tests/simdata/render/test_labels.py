"""Coverage-aware semantic labels (``[render] label_supersample``): thin classes gain pixels, RGB and
depth stay the pixel-centre / path-traced ones, the same frame gives the same bytes."""

import numpy as np
import pytest

from simdata.config import RenderConfig, load_scene
from simdata.render.renderer import LabelSampling, Renderer
from simdata.render.segment_renderer import label_sampling
from simdata.rig import Rig
from simdata.semantics import SemanticClass
from simdata.tomlconfig import ConfigError

THIN = (SemanticClass.LANE_DIVIDER_DASHED, SemanticClass.LANE_DIVIDER_SOLID, SemanticClass.PED_CROSSING,
        SemanticClass.STOP_LINE)


@pytest.fixture(scope="module")
def renders(tiny_scene):
    """Frame 0 of the tiny crossroad at 128x72, exact labels and 4x4 coverage-aware labels."""
    ego = tiny_scene.frames[0]
    exact = Renderer(tiny_scene.world, Rig.nuscenes(128, 72), spp=1, max_depth=2, threads=2)
    cover = Renderer(tiny_scene.world, Rig.nuscenes(128, 72), spp=1, max_depth=2, threads=2,
                     labels=LabelSampling(samples=4, coverage=0.25, thin=tuple(int(c) for c in THIN)))
    return exact.render(ego), cover.render(ego), cover.render(ego)


def test_thin_classes_only_gain_pixels_and_rgb_depth_are_unchanged(renders):
    exact, cover, _ = renders
    gained = 0
    for cam in exact:
        a, b = exact[cam], cover[cam]
        assert a.rgb.tobytes() == b.rgb.tobytes(), cam
        assert a.depth.tobytes() == b.depth.tobytes(), cam
        for c in THIN:
            # a pixel-centre hit of a thin class is kept: the coverage labels hold every exact one
            assert (b.semantic[a.semantic == c] == c).all(), (cam, c.name)
        changed = a.semantic != b.semantic
        assert np.isin(b.semantic[changed], [int(c) for c in THIN]).all(), cam  # only thin classes win pixels
        gained += int(changed.sum())
    stop_exact = sum(int((im.semantic == SemanticClass.STOP_LINE).sum()) for im in exact.values())
    stop_cover = sum(int((im.semantic == SemanticClass.STOP_LINE).sum()) for im in cover.values())
    assert stop_cover >= stop_exact
    assert gained > 0  # at 128x72 the markings are thinner than a pixel in places


def test_coverage_labels_same_frame_same_bytes(renders):
    _, first, again = renders
    for cam in first:
        assert first[cam].semantic.tobytes() == again[cam].semantic.tobytes(), cam


def test_render_keys_default_to_exact_labels_and_are_recorded_only_when_on(tmp_path):
    cfg = load_scene("tiny").render
    assert cfg.label_supersample == 1 and label_sampling(cfg).exact
    assert "label_supersample" not in cfg.record() and cfg.record()["spp"] == cfg.spp
    on = load_scene("tiny", {"render.label_supersample": 3, "render.label_thin_classes": ["stop_line"]}).render
    assert on.record()["label_supersample"] == 3 and on.record()["label_thin_classes"] == ("stop_line",)
    s = label_sampling(on)
    assert (s.samples, s.thin, s.exact) == (3, (int(SemanticClass.STOP_LINE),), False)
    with pytest.raises(ConfigError, match="render.label_thin_classes"):
        load_scene("tiny", {"render.label_thin_classes": ["zebra"]})
    with pytest.raises(ConfigError, match="render.label_supersample"):
        load_scene("tiny", {"render.label_supersample": 0})
    assert RenderConfig().label_thin_classes == tuple(c.name.lower() for c in THIN)
