"""simdata.roadmap.extract_roadmap: deterministic output."""

from __future__ import annotations

import numpy as np

from simdata.roadmap import extract_roadmap


def test_extraction_is_deterministic(nets, maps):
    again = extract_roadmap(nets["grid"])
    first = maps["grid"]
    assert [lane.id for lane in again.lanes] == [lane.id for lane in first.lanes]
    assert again.lane_edges == first.lane_edges
    for a, b in zip(again.lanes, first.lanes, strict=True):
        np.testing.assert_array_equal(a.left_laneline, b.left_laneline)
        assert (a.left_type, a.right_type, a.is_intersection_or_connector) == (
            b.left_type, b.right_type, b.is_intersection_or_connector)
    assert [(a.id, a.points.tobytes()) for a in again.areas] == [(a.id, a.points.tobytes()) for a in first.areas]
    assert [(t.id, t.center.tobytes(), t.lane_ids, t.link_indices) for t in again.traffic_elements] == [
        (t.id, t.center.tobytes(), t.lane_ids, t.link_indices) for t in first.traffic_elements]
    assert [s.id for s in again.stop_lines] == [s.id for s in first.stop_lines]
    ids = [te.id for te in first.traffic_elements]
    assert ids == sorted(ids) and len(set(ids)) == len(ids)


def test_preset_crossroad_extraction_is_deterministic(nets, maps):
    again = extract_roadmap(nets["preset_crossroad"])
    first = maps["preset_crossroad"]
    assert [(t.id, t.center.tobytes(), t.lane_ids, t.link_indices) for t in again.traffic_elements] == [
        (t.id, t.center.tobytes(), t.lane_ids, t.link_indices) for t in first.traffic_elements]
