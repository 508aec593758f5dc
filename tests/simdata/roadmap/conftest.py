"""Real SUMO networks for the simdata.roadmap tests: small hand-made ones (netconvert /
netgenerate) and the preset networks the generator builds (no mocks)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from simdata.config import load_scene, sample_segment
from simdata.generate import segment_seed
from simdata.network import build_network
from simdata.roadmap import extract_roadmap, read_net

BIN = Path(sys.executable).parent

CROSSROAD_NODES = """<nodes>
  <node id="C" x="0" y="0" type="traffic_light"/>
  <node id="N" x="0" y="100"/> <node id="S" x="0" y="-100"/>
  <node id="E" x="100" y="0"/> <node id="W" x="-100" y="0"/>
</nodes>"""
CROSSROAD_EDGES = "<edges>" + "".join(
    f'<edge id="{a}{b}" from="{a}" to="{b}" numLanes="2" speed="13.9"/>'
    for leg in "NSEW" for a, b in ((leg, "C"), ("C", leg))) + "</edges>"
# West approach loses its left turn (W -> C -> N): it must get a NO_LEFT_TURN sign.
CROSSROAD_CONNECTIONS = '<connections><delete from="WC" to="CN"/></connections>'

STRAIGHT_NODES = """<nodes>
  <node id="A" x="0" y="0"/> <node id="B" x="100" y="0" type="priority"/> <node id="C" x="200" y="0"/>
</nodes>"""
STRAIGHT_EDGES = """<edges>
  <edge id="AB" from="A" to="B" numLanes="2"/> <edge id="BC" from="B" to="C" numLanes="2"/>
</edges>"""

# a constant 4 % climb: SUMO gives each straight lane just its two end points
GRADED_NODES = """<nodes>
  <node id="A" x="0" y="0" z="0"/> <node id="B" x="200" y="0" z="8"/>
</nodes>"""
GRADED_EDGES = """<edges>
  <edge id="AB" from="A" to="B" numLanes="2"/> <edge id="BA" from="B" to="A" numLanes="2"/>
</edges>"""
T_NODES = """<nodes>
  <node id="C" x="0" y="0" type="priority"/> <node id="W" x="-100" y="0"/> <node id="E" x="100" y="0"/>
  <node id="S" x="0" y="-100"/>
</nodes>"""
T_EDGES = "<edges>" + "".join(
    f'<edge id="{a}{b}" from="{a}" to="{b}" numLanes="2" priority="{p}"/>'
    for leg, p in (("W", 2), ("E", 2), ("S", 1)) for a, b in ((leg, "C"), ("C", leg))) + "</edges>"

#: preset networks: the generator's own network of segment 00000 of ``--seed 3 --split val``
PRESETS = ("straight", "highway_merge", "fork", "crossroad", "grid", "roundabout")


def _run(tool: str, *args: str, cwd: Path) -> None:
    subprocess.run([str(BIN / tool), *args], cwd=cwd, check=True, capture_output=True)


def _netconvert(workdir: Path, nodes: str, edges: str, connections: str | None = None) -> Path:
    workdir.mkdir(parents=True, exist_ok=True)
    (workdir / "n.nod.xml").write_text(nodes)
    (workdir / "e.edg.xml").write_text(edges)
    args = ["-n", "n.nod.xml", "-e", "e.edg.xml", "-o", "net.net.xml", "--seed", "1", "--no-turnarounds"]
    if connections:
        (workdir / "c.con.xml").write_text(connections)
        args += ["-x", "c.con.xml"]
    _run("netconvert", *args, cwd=workdir)
    return workdir / "net.net.xml"


def preset_network(name: str, workdir: Path, seed: int = 3, index: int = 0) -> Path:
    """The network ``simdata generate <name> --seed <seed> --split val`` builds for segment ``index``."""
    rng = np.random.default_rng(segment_seed(seed, "val", index))
    return build_network(sample_segment(load_scene(name), rng), workdir)


@pytest.fixture(scope="package")
def nets(tmp_path_factory) -> dict[str, Path]:
    """Hand-made networks (``grid``, ``crossroad``, ``straight``, ``straight_graded``, ``t_priority``) and
    presets (``preset_<name>``)."""
    root = tmp_path_factory.mktemp("roadmap_nets")
    (root / "grid").mkdir()
    _run("netgenerate", "--grid", "--grid.number", "3", "--grid.length", "100", "--default.lanenumber", "2",
         "--tls.guess", "--crossings.guess", "--sidewalks.guess", "--no-turnarounds", "--seed", "1",
         "-o", "net.net.xml", cwd=root / "grid")
    out = {
        "grid": root / "grid" / "net.net.xml",
        "crossroad": _netconvert(root / "crossroad", CROSSROAD_NODES, CROSSROAD_EDGES, CROSSROAD_CONNECTIONS),
        "straight": _netconvert(root / "straight", STRAIGHT_NODES, STRAIGHT_EDGES),
        "straight_graded": _netconvert(root / "straight_graded", GRADED_NODES, GRADED_EDGES),
        "t_priority": _netconvert(root / "t_priority", T_NODES, T_EDGES),
    }
    for name in PRESETS:
        out[f"preset_{name}"] = preset_network(name, root / f"preset_{name}")
    return out


@pytest.fixture(scope="package")
def maps(nets):
    return {name: extract_roadmap(path) for name, path in nets.items()}


@pytest.fixture(scope="package")
def sumo_nets(nets):
    """The same networks read with ``read_net`` (internal lanes, TLS programmes)."""
    return {name: read_net(path) for name, path in nets.items()}
