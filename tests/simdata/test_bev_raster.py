"""BEV road-structure raster: grid convention, widths, file round trip."""

import numpy as np
import pytest

from simdata.bev_raster import (
    CHANNELS,
    grid_shape,
    pixel_centres,
    raster_resolution,
    rasterize,
    read_bev,
    write_bev,
)


def _line(x0, y0, x1, y1, n=10):
    return np.column_stack([np.linspace(x0, x1, n), np.linspace(y0, y1, n), np.zeros(n)]).tolist()


def _ann(**kw):
    ann = {"lane_segment": [], "area": [], "stop_line": []}
    ann.update(kw)
    return ann


R = 0.128  # default m/px


def test_shape_and_empty():
    r = rasterize(_ann())
    assert r.shape == (4, *grid_shape()) == (4, 800, 400) and r.dtype == np.uint8 and not r.any()
    assert CHANNELS == ("divider", "road_boundary", "ped_crossing", "stop_line")
    assert raster_resolution(r.shape) == pytest.approx(R)


def test_straight_divider_covers_exactly_the_pixel_centres_inside_it():
    # a dashed laneline at y = +3.5 m, 0.15 m wide: y in [3.425, 3.575]; pixel centres
    # y = 25.6 - (c + 0.5) * 0.128 inside -> only c = 172 (y = 3.520)
    seg = {"left_laneline": _line(-40, 3.5, 40, 3.5), "left_laneline_type": 2,
           "right_laneline": _line(-40, 0.0, 40, 0.0), "right_laneline_type": 0}
    r = rasterize(_ann(lane_segment=[seg]))
    cols = np.nonzero(r[0].any(axis=0))[0]
    assert cols.tolist() == [172]  # the NONE laneline is not drawn
    rows = np.nonzero(r[0][:, 172])[0]
    # x = 51.2 - (row + 0.5) * 0.128 in [-40, 40] (flat caps: nothing beyond the ends)
    assert rows.min() == round((51.2 - 40) / R) and rows.max() == round((51.2 + 40) / R) - 1
    assert not r[1:].any()


def test_front_is_row_zero_and_left_is_column_zero():
    stop = {"points": _line(30.0, 10.0, 30.0, 12.0, 2)}  # ahead and to the left
    r = rasterize(_ann(stop_line=[stop]))
    rows, cols = np.nonzero(r[3])
    assert rows.mean() == pytest.approx((51.2 - 30.0) / R - 0.5, abs=0.5)
    assert cols.mean() == pytest.approx((25.6 - 11.0) / R - 0.5, abs=0.5)
    assert np.ptp(rows) + 1 == 3  # 0.4 m stop line, 0.128 m pixels -> 3 centres inside


def test_crossing_is_filled_and_boundary_drawn():
    ring = [[10, -2, 0], [14, -2, 0], [14, 2, 0], [10, 2, 0], [10, -2, 0]]
    bound = {"category": 2, "points": _line(-50, -8, 50, -8)}
    r = rasterize(_ann(area=[{"category": 1, "points": ring}, bound]))
    assert (r[2] > 0).sum() == pytest.approx(16 / R**2, rel=0.05)
    cols = np.nonzero(r[1].any(axis=0))[0]
    assert cols.mean() == pytest.approx((25.6 + 8) / R - 0.5, abs=0.5) and len(cols) == 3  # 0.3 m boundary band: 3 centres


def test_resolution_and_range_are_parameters():
    r = rasterize(_ann(), resolution=0.5, x_range=(-10, 30), y_range=(-5, 5))
    assert r.shape == (4, 80, 20)
    with pytest.raises(ValueError, match="one resolution"):
        raster_resolution((4, 800, 300))


def test_pixel_centres_convention():
    xy = pixel_centres()
    assert xy.shape == (800, 400, 2)
    assert np.allclose(xy[0, 0], [51.2 - R / 2, 25.6 - R / 2]) and np.allclose(xy[-1, -1], [-51.2 + R / 2, -25.6 + R / 2])


def test_write_read_roundtrip(tmp_path):
    rng = np.random.default_rng(0)
    r = (rng.random((4, 800, 400)) > 0.7).astype(np.uint8) * 255
    path = write_bev(tmp_path, 123, r)
    assert path == tmp_path / "bev" / "123.png"
    np.testing.assert_array_equal(read_bev(path), r)
    assert not list(tmp_path.rglob(".*"))


def test_world_raster_is_the_rendered_marking_geometry():
    """A dashed-divider mesh and a stop-line mesh land in their channels where they lie in the ego frame."""
    from simdata.bev_raster import rasterize_world, world_footprints
    from simdata.render.world import MeshPart, World
    from simdata.semantics import SemanticClass

    def quad(x0, x1, y0, y1):
        v = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], float)
        return v, np.array([[0, 1, 2], [0, 2, 3]])

    dash_v, dash_f = quad(10.0, 13.0, -0.075, 0.075)  # a 3 m dash on y = 0
    stop_v, stop_f = quad(20.0, 20.4, -2.0, 2.0)
    world = World(parts=[MeshPart("d", SemanticClass.LANE_DIVIDER_DASHED, dash_v, dash_f, (1, 1, 1)),
                         MeshPart("s", SemanticClass.STOP_LINE, stop_v, stop_f, (1, 1, 1)),
                         MeshPart("r", SemanticClass.ROAD, *quad(-50, 50, -5, 5), (0.1, 0.1, 0.1))])
    ras = rasterize_world(world_footprints(world), np.eye(4))
    rows = np.nonzero(ras[0].any(axis=1))[0]
    # x = 51.2 - (row + 0.5) * 0.128 in [10, 13] -> rows 298..321 exactly; y in +-0.075 -> columns 199, 200 (y = +-0.064)
    assert rows.tolist() == list(range(298, 322))
    assert np.nonzero(ras[0].any(axis=0))[0].tolist() == [199, 200]
    assert ras[3].any() and not ras[1].any() and not ras[2].any()
    # the pose moves the grid: 5 m further along x the dash is 5 m closer
    T = np.eye(4)
    T[0, 3] = 5.0
    rows5 = np.nonzero(rasterize_world(world_footprints(world), T)[0].any(axis=1))[0]
    assert abs(rows5.min() - (rows.min() + 5 / 0.128)) <= 1 and abs(len(rows5) - 3 / 0.128) <= 1
