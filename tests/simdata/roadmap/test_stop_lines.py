"""simdata.roadmap.stop_lines on real SUMO networks."""

from __future__ import annotations

import numpy as np
import pytest

from simdata.records import TECategory


def test_stop_lines_at_signalised_approaches(maps):
    rm = maps["crossroad"]
    assert sorted(s.lane_id for s in rm.stop_lines) == sorted(f"{leg}C_{k}" for leg in "NSEW" for k in (0, 1))
    for stop in rm.stop_lines:
        lane = rm.lanes[rm.lane_index[stop.lane_id]]
        assert np.linalg.norm(stop.points[0] - stop.points[1]) == pytest.approx(lane.width, abs=1e-6)
        np.testing.assert_allclose(stop.points.mean(axis=0), lane.centerline[-1], atol=1e-6)
    assert not maps["straight"].stop_lines
    grid_stop_lanes = {s.lane_id for s in maps["grid"].stop_lines}
    grid_lights = [te for te in maps["grid"].traffic_elements if te.category == TECategory.TRAFFIC_LIGHT]
    assert grid_stop_lanes == {i for te in grid_lights for i in te.lane_ids if ":" not in i}


def test_stop_lines_only_on_the_yielding_approach(maps):
    """At a priority T-junction the minor stem stops; the major road (even its left-turn lane) does not."""
    rm = maps["t_priority"]
    assert sorted(s.lane_id for s in rm.stop_lines) == ["SC_0", "SC_1"]
    assert not [te for te in rm.traffic_elements if te.category == TECategory.TRAFFIC_LIGHT]


@pytest.mark.parametrize("name", ["preset_straight", "preset_highway_merge", "preset_fork"])
def test_no_stop_lines_on_plain_roads(maps, name):
    assert not maps[name].stop_lines
