"""``build_network``: one segment's parameters -> a deterministic SUMO ``.net.xml``."""

from __future__ import annotations

from pathlib import Path

from simdata.config import SegmentParams
from simdata.network import junctions, ramps, roads
from simdata.network.generated import generate_plain
from simdata.network.plainxml import PlainNetwork, write_plain
from simdata.network.sumo_tools import run_tool, strip_generated_header

HAND_SHAPED = {
    "straight": roads.straight, "curve": roads.curve,
    "t_junction": junctions.t_junction, "crossroad": junctions.crossroad, "roundabout": junctions.roundabout,
    "highway_merge": ramps.highway_merge, "fork": ramps.fork,
}
GENERATED = ("grid", "random")


def plain_network(params: SegmentParams) -> PlainNetwork:
    """The plain-XML description of a hand-shaped family."""
    return HAND_SHAPED[params.family](params)


def build_network(params: SegmentParams, workdir: Path, stem: str = "segment") -> Path:
    """Build the network of ``params`` in ``workdir``; returns ``<workdir>/<stem>.net.xml``.

    Same params give a byte-identical file (fixed ``--seed``, relative paths, SUMO's dated
    header comment removed). Junction-internal lanes are kept; turnarounds are not built;
    traffic lights get ``traffic.tls_cycle`` as their cycle time (``--tls.cycle.time``; SUMO
    stretches a cycle too short for the phases and pedestrian crossings).

    Raises:
        ValueError: unknown family.
        NetworkBuildError: netgenerate / netconvert failed.
    """
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    if params.family in HAND_SHAPED:
        files = write_plain(plain_network(params), workdir, stem)
    elif params.family in GENERATED:
        files = generate_plain(params, workdir, stem)
    else:
        raise ValueError(f"unknown road family {params.family!r}")
    out = workdir / f"{stem}.net.xml"
    args = ["--node-files", files["nod"].name, "--edge-files", files["edg"].name,
            "--connection-files", files["con"].name]
    if "tll" in files:
        args += ["--tllogic-files", files["tll"].name]
    args += ["--output-file", out.name, "--no-turnarounds", "--seed", str(params.seed),
             "--tls.cycle.time", str(round(params.traffic.tls_cycle)), "--no-warnings"]
    run_tool("netconvert", args, workdir)
    strip_generated_header(out)
    return out
