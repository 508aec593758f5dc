"""Calibration through the written dataset: GT centerlines, projected with ONLY the K and extrinsic
of each frame JSON, land on road-surface pixels of every camera's semantic image (several presets,
and the crossroad under every look).

Counted per pixel (each pixel a projected point falls in, once), over the points the camera sees
(the rendered depth reaches them, and the pixel-centre ray lands near them); >= 95 % must be road,
markings, crossings, stop lines or a vehicle on them."""

import json
import re

import cv2
import numpy as np
import pytest

from simdata.config import SCENES_DIR
from simdata.generate import GenerateJob, generate
from simdata.layout import png16_to_depth

ROAD_NAMES = ("road", "lane_divider_dashed", "lane_divider_solid", "ped_crossing", "stop_line", "vehicle")
W, H = 192, 108


def _rendered_preset(name: str, path, look: str = "plain") -> None:
    """``name``'s preset with ``[rig]`` and ``[render]`` replaced: W x H, 1 spp, rendering on; and
    ``[appearance] look``."""
    text = (SCENES_DIR / f"{name}.toml").read_text()
    text = re.sub(r"(?ms)^\[(rig|render|appearance)\][^\n]*\n.*?(?=^\[|\Z)", "", text)
    text += f"\n[rig]\nimage_size = [{W}, {H}]\n\n[render]\nenabled = true\nspp = 1\nmax_depth = 1\n"
    text += f'\n[appearance]\nlook = "{look}"\n'
    path.write_text(text)


def _project(points, block):
    R = np.asarray(block["extrinsic"]["rotation"], dtype=float)
    t = np.asarray(block["extrinsic"]["translation"], dtype=float)
    K = np.asarray(block["intrinsic"]["K"], dtype=float)
    p = (np.asarray(points, dtype=float) - t) @ R  # R^T (p - t)
    z = p[:, 2]
    uv = (p @ K.T)[:, :2] / np.where(np.abs(z) < 1e-9, 1e-9, z)[:, None]
    return uv, z


@pytest.mark.parametrize(("preset", "look"), [("crossroad", "plain"), ("roundabout", "plain"),
                                             ("highway_merge", "plain"), ("curve", "plain"),
                                             ("crossroad", "randomised"), ("crossroad", "heldout")])
def test_centerlines_land_on_road_in_every_camera(preset, look, tmp_path):
    """Under every look too: parked cars, walls and shaped vehicles hide points (not judged), the
    labels of what is seen stay exact."""
    toml = tmp_path / f"{preset}_r.toml"
    _rendered_preset(preset, toml, look)
    out = tmp_path / "ds"
    generate(GenerateJob(scene=str(toml), out=out, split="train", frames=2, segments=1, seed=7, workers=1),
             progress=False)
    classes = json.loads((out / "manifest.json").read_text())["semantic_classes"]
    good = [classes[n] for n in ROAD_NAMES]
    metas = sorted(p for p in (out / "train").glob("*/info/*.json") if re.fullmatch(r"\d+\.json", p.name))
    assert metas
    total = 0
    for meta_path in metas:
        meta = json.loads(meta_path.read_text())
        seg = meta_path.parent.parent
        # road lanes: a right-turn connector of SUMO may cut the kerb band at a junction corner
        # (its internal-lane shape against the junction outline); the lanes leading in and out may not
        pts = np.concatenate([np.asarray(lane["points"], dtype=float)
                              for lane in meta["annotation"]["lane_centerline"]
                              if not lane["is_intersection_or_connector"]])
        for cam, block in meta["sensor"].items():
            sem = cv2.imread(str(seg / "semantic" / cam / f"{meta['timestamp']}.png"), cv2.IMREAD_UNCHANGED)
            assert sem.shape == (H, W)
            uv, z = _project(pts, block)
            inside = (z > 0.5) & (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
            # points hidden behind something nearer (a raised sidewalk corner, a kerb seen at a grazing
            # angle from before the junction) are not judged: the rendered depth must reach the point
            depth = png16_to_depth(cv2.imread(str(seg / "depth" / cam / f"{meta['timestamp']}.png"),
                                              cv2.IMREAD_UNCHANGED))
            iu = np.clip(uv[:, 0], 0, W - 1).astype(int)
            iv = np.clip(uv[:, 1], 0, H - 1).astype(int)
            # and the pixel-centre ray must land near the point: at a grazing angle far away one
            # pixel row spans metres of road, and its centre ray may meet the kerb beyond a lane
            # that runs across the view while the point itself is on the lane
            d = depth[iv, iu]
            seen = (d > z - (0.3 + 0.03 * z)) & (d < z + 0.3 + 0.02 * z)
            inside &= seen | np.isin(sem[iv, iu], [classes["vehicle"]])  # a vehicle on the lane counts
            if inside.sum() < 20:  # too few points in view to judge
                continue
            # one vote per pixel: near the horizon many points share a row, and a pixel-centre ray
            # may pass beyond the end of the mapped road while the point itself is on it
            px = np.unique(uv[inside].astype(int), axis=0)
            if len(px) < 40:  # a 95 % fraction needs more pixels than that to mean anything
                continue
            cls = sem[px[:, 1], px[:, 0]]
            frac = np.isin(cls, good).mean()
            assert frac >= 0.95, (preset, cam, frac, np.bincount(cls, minlength=len(classes)))
            total += 1
    assert total >= 3
