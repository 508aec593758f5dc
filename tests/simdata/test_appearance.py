"""The look of a segment (``simdata.appearance``): seeded per segment and camera, the sun by the hour.
No renderer needed."""

import pytest

from simdata import config
from simdata.appearance import appearance, sample_look, sun_position
from simdata.rig import Rig

CAMS = tuple(c.name for c in Rig.nuscenes(64, 36).cameras)


def test_appearance_is_seeded():
    assert appearance(7) == appearance(7)
    looks = [appearance(s) for s in range(40)]
    assert len({a.asphalt for a in looks}) == 40 and len({a.sun_azimuth_deg for a in looks}) == 40
    assert any(a.overcast for a in looks) and not all(a.overcast for a in looks)
    assert len(set(looks[0].vehicle_colours)) == len(looks[0].vehicle_colours)


def test_sample_look_is_seeded_per_segment_and_camera():
    rand = config.load_look("randomised")
    a, b = sample_look(rand, 11, CAMS), sample_look(rand, 11, CAMS)
    assert a == b and a.varied and a.look == "randomised"
    assert sample_look(rand, 12, CAMS) != a
    assert sample_look(config.load_look("plain"), 11, CAMS) == appearance(11)
    fx = [a.camera(c) for c in CAMS]
    assert len({f.exposure_ev for f in fx}) == len(CAMS)  # each camera its own draw
    # a camera's effects do not depend on the other cameras of the rig
    assert sample_look(rand, 11, CAMS[::-1]).camera(CAMS[2]) == a.camera(CAMS[2])
    looks = [sample_look(rand, s, CAMS) for s in range(40)]
    assert any(lk.overcast for lk in looks) and not all(lk.overcast for lk in looks)
    assert all(lk.sun_irradiance == (0.0, 0.0, 0.0) for lk in looks if lk.overcast)
    for lk in looks:
        assert rand.hour.low <= lk.hour <= rand.hour.high
        for f in dict(lk.cameras).values():
            assert rand.jpeg_quality.low <= f.jpeg_quality <= rand.jpeg_quality.high


def test_sun_follows_the_hour():
    el = [sun_position(h, 0.0)[0] for h in (7.0, 9.0, 12.5, 16.0, 18.5)]
    assert el[2] == pytest.approx(60.0) and el[0] < el[1] < el[2] > el[3] > el[4]
    assert el[4] < 10.0  # dusk
    assert sun_position(12.5, 90.0)[1] != sun_position(12.5, 0.0)[1]
