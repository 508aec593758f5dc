"""A real tiny network (SUMO), a short ego drive and one Renderer shared by the render tests."""

from dataclasses import dataclass

import numpy as np
import pytest

from simdata import config
from simdata.drive import drive
from simdata.network import build_network
from simdata.records import EgoFrame, RoadMap
from simdata.rig import Rig
from simdata.roadmap import extract_roadmap

W, H = 320, 180


@dataclass
class Scene:
    net_path: object
    roadmap: RoadMap
    frames: list[EgoFrame]
    world: object
    renderer: object


@pytest.fixture(scope="package")
def tiny_scene(tmp_path_factory) -> Scene:
    from simdata.render.renderer import Renderer
    from simdata.render.world import build_world

    cfg = config.load_scene("tiny")
    params = config.sample_segment(cfg, np.random.default_rng(3))
    work = tmp_path_factory.mktemp("render_net")
    net_path = build_network(params, work)
    roadmap = extract_roadmap(net_path)
    frames = drive(net_path, seed=params.seed, n_frames=12, hz=2.0, n_vehicles=params.traffic.vehicles,
                   workdir=work)
    assert len(frames) >= 3
    world = build_world(net_path, roadmap)
    renderer = Renderer(world, Rig.nuscenes(W, H), spp=4, max_depth=2, threads=2)
    return Scene(net_path, roadmap, frames, world, renderer)

