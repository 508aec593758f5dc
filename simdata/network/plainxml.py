"""SUMO plain-XML network descriptions (nodes, edges, connections) and their writer.

A :class:`PlainNetwork` is what each hand-shaped family produces; :func:`write_plain`
writes it as ``<stem>.nod.xml``, ``<stem>.edg.xml`` and ``<stem>.con.xml`` for netconvert.
Lane indices in :class:`Connection` count *road* lanes from the right (0 = rightmost road
lane); the writer shifts them past an edge's sidewalk, which SUMO puts at index 0.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

Point = tuple[float, float, float]


def num(v: float) -> str:
    text = f"{v:.3f}".rstrip("0").rstrip(".")
    return "0" if text == "-0" else text


def _shape(points: tuple[Point, ...]) -> str:
    return " ".join(",".join(num(c) for c in p) for p in points)


@dataclass(frozen=True)
class Node:
    """A junction or road end.

    Attributes:
        id: node id.
        x, y, z: position, m.
        type: SUMO node type (``priority``, ``traffic_light``, ``right_before_left``, ...).
    """

    id: str
    x: float
    y: float
    z: float = 0.0
    type: str = "priority"


@dataclass(frozen=True)
class Edge:
    """A one-way road between two nodes.

    Attributes:
        id: edge id.
        src, dst: node ids.
        lanes: number of road lanes.
        speed: speed limit, m/s.
        width: lane width, m.
        shape: optional 3-D polyline from ``src`` to ``dst`` (curves).
        priority: higher-priority roads win at priority junctions.
        sidewalk: sidewalk width, m (0: none); the sidewalk is the rightmost lane.
    """

    id: str
    src: str
    dst: str
    lanes: int
    speed: float
    width: float
    shape: tuple[Point, ...] = ()
    priority: int = 1
    sidewalk: float = 0.0


@dataclass(frozen=True)
class Connection:
    """A lane-to-lane link across a node (road-lane indices, 0 = rightmost road lane).

    Attributes:
        src, dst: edge ids.
        src_lane, dst_lane: road-lane indices.
    """

    src: str
    dst: str
    src_lane: int
    dst_lane: int


@dataclass(frozen=True)
class Crossing:
    """A pedestrian crossing over the given edges at a node.

    Attributes:
        node: node id.
        edges: the edges it crosses (both directions of one road).
        width: crossing width, m.
    """

    node: str
    edges: tuple[str, ...]
    width: float = 4.0


@dataclass(frozen=True)
class Roundabout:
    """Marks the ring of a roundabout.

    Attributes:
        nodes: ring node ids.
        edges: ring edge ids.
    """

    nodes: tuple[str, ...]
    edges: tuple[str, ...]


@dataclass(frozen=True)
class PlainNetwork:
    """A complete plain-XML network description.

    Attributes:
        nodes, edges, connections, crossings, roundabouts: the elements.
    """

    nodes: tuple[Node, ...]
    edges: tuple[Edge, ...]
    connections: tuple[Connection, ...] = ()
    crossings: tuple[Crossing, ...] = ()
    roundabouts: tuple[Roundabout, ...] = ()


def _write(root: ET.Element, path: Path) -> None:
    ET.indent(root)
    path.write_text('<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n",
                    encoding="utf-8")


def write_plain(net: PlainNetwork, workdir: Path, stem: str) -> dict[str, Path]:
    """Write ``net`` into ``workdir``; returns the file paths keyed ``nod``, ``edg``, ``con``."""
    paths = {k: workdir / f"{stem}.{k}.xml" for k in ("nod", "edg", "con")}

    nodes = ET.Element("nodes")
    for n in net.nodes:
        ET.SubElement(nodes, "node", id=n.id, x=num(n.x), y=num(n.y), z=num(n.z), type=n.type)
    _write(nodes, paths["nod"])

    edges = ET.Element("edges")
    offset = {}
    for e in net.edges:
        attrs = {"id": e.id, "from": e.src, "to": e.dst, "priority": str(e.priority),
                 "numLanes": str(e.lanes + (1 if e.sidewalk else 0)),
                 "speed": num(e.speed), "width": num(e.width)}
        if e.shape:
            attrs["shape"] = _shape(e.shape)
        el = ET.SubElement(edges, "edge", attrs)
        if e.sidewalk:
            ET.SubElement(el, "lane", index="0", allow="pedestrian", width=num(e.sidewalk))
            for i in range(1, e.lanes + 1):
                ET.SubElement(el, "lane", index=str(i), disallow="pedestrian")
        offset[e.id] = 1 if e.sidewalk else 0
    for r in net.roundabouts:
        ET.SubElement(edges, "roundabout", nodes=" ".join(r.nodes), edges=" ".join(r.edges))
    _write(edges, paths["edg"])

    cons = ET.Element("connections")
    for c in net.connections:
        ET.SubElement(cons, "connection", {"from": c.src, "to": c.dst,
                                           "fromLane": str(c.src_lane + offset[c.src]),
                                           "toLane": str(c.dst_lane + offset[c.dst])})
    for x in net.crossings:
        ET.SubElement(cons, "crossing", node=x.node, edges=" ".join(x.edges), width=num(x.width))
    _write(cons, paths["con"])
    return paths
