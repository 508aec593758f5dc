"""simdata.network.plainxml: what netconvert reads: numbers, shapes, and road-lane indices shifted past
a sidewalk (SUMO's lane 0)."""

import xml.etree.ElementTree as ET

from simdata.network.plainxml import Connection, Crossing, Edge, Node, PlainNetwork, num, write_plain


def test_numbers_are_short_and_never_negative_zero():
    assert [num(v) for v in (1.0, 2.5, -0.0001, 3.14159, -7.25, 100.0)] == ["1", "2.5", "0", "3.142", "-7.25", "100"]


def test_write_plain_shifts_lanes_past_the_sidewalk(tmp_path):
    net = PlainNetwork(
        nodes=(Node("a", 0.0, 0.0), Node("b", 50.0, 0.0, 1.0, "traffic_light"), Node("c", 100.0, 0.0)),
        edges=(Edge("ab", "a", "b", 2, 13.9, 3.5, sidewalk=2.0),
               Edge("bc", "b", "c", 1, 13.9, 3.25, shape=((50.0, 0.0, 1.0), (75.0, 2.5, 1.5), (100.0, 0.0, 2.0)))),
        connections=(Connection("ab", "bc", 1, 0),), crossings=(Crossing("b", ("ab",), 3.0),))
    paths = write_plain(net, tmp_path, "seg")
    assert sorted(p.name for p in paths.values()) == ["seg.con.xml", "seg.edg.xml", "seg.nod.xml"]
    nodes = ET.parse(paths["nod"]).getroot()
    assert [(n.get("id"), n.get("z"), n.get("type")) for n in nodes] == [
        ("a", "0", "priority"), ("b", "1", "traffic_light"), ("c", "0", "priority")]
    edges = {e.get("id"): e for e in ET.parse(paths["edg"]).getroot()}
    assert edges["ab"].get("numLanes") == "3" and edges["bc"].get("numLanes") == "1"
    lanes = edges["ab"].findall("lane")
    assert [(lane.get("index"), lane.get("allow"), lane.get("disallow")) for lane in lanes] == [
        ("0", "pedestrian", None), ("1", None, "pedestrian"), ("2", None, "pedestrian")]
    assert edges["bc"].get("shape") == "50,0,1 75,2.5,1.5 100,0,2" and edges["bc"].get("width") == "3.25"
    cons = ET.parse(paths["con"]).getroot()
    con, crossing = cons.find("connection"), cons.find("crossing")
    assert (con.get("fromLane"), con.get("toLane")) == ("2", "0")  # road lane 1 of ab is SUMO lane 2
    assert (crossing.get("node"), crossing.get("edges"), crossing.get("width")) == ("b", "ab", "3")
