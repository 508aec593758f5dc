"""SUMO road networks for every scene family: :func:`build_network` (params -> ``.net.xml``)."""

from simdata.network.build import build_network
from simdata.network.sumo_tools import NetworkBuildError

__all__ = ["NetworkBuildError", "build_network"]
