"""`simdata validate DIR`: check a generated (or any) OpenLane-V2 folder and list what is wrong.

Checks, per frame: the JSON schema, shapes and finite values; ids unique across lanes and traffic
elements; topology-matrix shapes against the lists; for every lclc edge, that the end of lane i
lies within ``CONNECT_TOL`` of the start of lane j; lane ends that touch a lane start in the same
direction without an edge (a connection the matrix misses); traffic-element boxes inside the image
(its size from the front camera's K). The sensor block holds the subset's cameras (subset_B: the six
nuScenes ones, subset_A: the seven Argoverse 2 ring cameras), the front camera first. For splits the manifest marks as rendered: every camera's JPEG,
semantic and depth PNG exist and decode (OpenCV; a JPEG must end with its EOI marker and a PNG with
its IEND chunk, so truncated files are found), and the first frame of each segment has images of
the size K implies. Per split: that the collected .pkl files hold exactly the frames of the
data_dict. Per segment recorded in ``manifest.json``: every file is there and matches its sha256.
Per segment with an ``sdmap.json``: the release's layout (``simdata.sdmap.read_sdmap``), and every
frame's ego position within ``SDMAP_EGO_TOL`` of an SD road (the SD map is in the global frame).
For splits generated with ``annotation.lane_instances = "merged"`` (the manifest's config): no
1-to-1 cut inside the crop (``one_to_one_cuts``) in the centerline block, and in the lane-segment
block none where both laneline types stay the same and the two segments, the first wholly in the
crop, would have fitted in one 10-point segment (``simdata.roadmap.instances.fit_parts``).

Names read from the files (split names, segment ids and frame names in a data_dict, segment ids
and file names in ``manifest.json``) must be plain names, and every ``image_path`` a relative path
that stays inside the folder (``simdata.safe_paths``); the collections are unpickled with
``simdata.safe_pickle``, which refuses anything but data.

Every problem is one line that names the file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from simdata import safe_pickle
from simdata.bev_raster import X_RANGE, Y_RANGE
from simdata.files import sha256_file
from simdata.geometry import distance_to_polyline
from simdata.layout import camera_path, collection_path, info_paths, sdmap_path
from simdata.records import AreaCategory, LanelineType, TEAttribute, TECategory
from simdata.rig import Rig
from simdata.safe_paths import UnsafePathError, check_name, check_relative, inside
from simdata.sdmap import read_sdmap

CAMERAS = Rig.nuscenes().names  # subset_B's six, CAM_FRONT first
#: the cameras each subset's sensor block holds, the front camera first
SUBSET_CAMERAS = {"subset_B": CAMERAS, "subset_A": Rig.argoverse2().names}
#: metres: every frame's ego lies this close to some SD road (lanes run beside the road's line)
SDMAP_EGO_TOL = 25.0
#: metres: an lclc edge must join the end of lane i to the start of lane j within this distance
CONNECT_TOL = 0.5
#: metres: an end and a start this close, heading the same way, should be connected
MISSED_TOL = 0.05
#: the split folders a dataset may hold
SPLIT_NAMES = ("train", "val", "test")
#: metres: the generator's crop (x, y); every annotated point lies inside it
BEV_RANGE = (X_RANGE, Y_RANGE)
#: metres: slack for the rounding of written coordinates
RANGE_TOL = 1e-3
#: radians: "heading the same way" for the missed-connection check
MISSED_ANGLE = np.deg2rad(30.0)
#: metres: a 1-to-1 cut this close to the crop edge is not counted (the generator drops lane pieces
#: under 1 m cut by the crop, so a fork there can look like a 1-to-1 continuation)
CUT_EDGE_MARGIN = 1.0


@dataclass
class Report:
    """Problems found, one line each."""

    problems: list[str] = field(default_factory=list)
    frames: int = 0

    def add(self, where: Path | str, what: str) -> None:
        self.problems.append(f"{where}: {what}")

    @property
    def ok(self) -> bool:
        return not self.problems


def _points(value, shape_tail: tuple[int, ...], min_rows: int = 2) -> np.ndarray | None:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail or arr.shape[0] < min_rows:
        return None
    return arr


def _check_matrix(rep: Report, where, ann: dict, key: str, shape: tuple[int, int]) -> np.ndarray | None:
    if key not in ann:
        rep.add(where, f"annotation.{key} is missing")
        return None
    mat = np.asarray(ann[key])
    if mat.size == 0:
        mat = mat.reshape(shape) if int(np.prod(shape)) == 0 else mat
    if mat.shape != shape:
        rep.add(where, f"annotation.{key} has shape {mat.shape}, expected {shape} from the lists")
        return None
    if not np.isin(mat, (0, 1)).all():
        rep.add(where, f"annotation.{key} holds values other than 0 and 1")
    return mat


def _check_sensor_pose(rep: Report, where, meta: dict, cameras=CAMERAS) -> dict[str, tuple[float, float]]:
    """Sensor block and pose; returns CAM -> (width, height) guessed from the principal point."""
    sizes = {}
    sensor = meta.get("sensor")
    if not isinstance(sensor, dict):
        rep.add(where, "sensor block is missing")
        return sizes
    missing = [c for c in cameras if c not in sensor]
    if missing:
        rep.add(where, f"sensor is missing cameras {missing}")
    elif cameras and next(iter(sensor)) != cameras[0]:
        rep.add(where, f"sensor: the front camera {cameras[0]} must come first, got {next(iter(sensor))}")
    for cam, block in sensor.items():
        try:
            rot = np.asarray(block["extrinsic"]["rotation"], dtype=float)
            trans = np.asarray(block["extrinsic"]["translation"], dtype=float)
            K = np.asarray(block["intrinsic"]["K"], dtype=float)
        except (KeyError, TypeError, ValueError):
            rep.add(where, f"sensor.{cam}: expected extrinsic.rotation, extrinsic.translation and intrinsic.K")
            continue
        try:
            check_relative(block.get("image_path"), f"sensor.{cam}.image_path", where)
        except UnsafePathError as exc:
            rep.add(where, str(exc).removeprefix(f"{where}: "))
        if rot.shape != (3, 3) or trans.shape != (3,) or K.shape != (3, 3):
            rep.add(where, f"sensor.{cam}: shapes rotation {rot.shape}, translation {trans.shape}, K {K.shape}; "
                           "expected (3, 3), (3,), (3, 3)")
            continue
        if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-5) or np.linalg.det(rot) < 0:
            rep.add(where, f"sensor.{cam}.extrinsic.rotation is not a rotation")
        sizes[cam] = (2.0 * K[0, 2], 2.0 * K[1, 2])
    pose = meta.get("pose", {})
    rot = np.asarray(pose.get("rotation", np.zeros((0,))), dtype=float)
    trans = np.asarray(pose.get("translation", np.zeros((0,))), dtype=float)
    if rot.shape != (3, 3) or trans.shape != (3,) or not np.all(np.isfinite(trans)):
        rep.add(where, f"pose: expected rotation (3, 3) and finite translation (3,), got {rot.shape}, {trans.shape}")
    elif not np.allclose(rot @ rot.T, np.eye(3), atol=1e-5):
        rep.add(where, "pose.rotation is not a rotation")
    return sizes


def _check_traffic_elements(rep: Report, where, ann: dict, image_size) -> list:
    tes = ann.get("traffic_element")
    if not isinstance(tes, list):
        rep.add(where, "annotation.traffic_element is missing")
        return []
    for k, te in enumerate(tes):
        box = _points(te.get("points"), (2,), min_rows=2)
        if box is None or box.shape != (2, 2) or not np.all(np.isfinite(box)):
            rep.add(where, f"traffic_element[{k}] (id {te.get('id')}): points must be finite (2, 2)")
            continue
        if te.get("category") not in {c.value for c in TECategory}:
            rep.add(where, f"traffic_element[{k}]: category {te.get('category')!r} not in {[c.value for c in TECategory]}")
        if te.get("attribute") not in {a.value for a in TEAttribute}:
            rep.add(where, f"traffic_element[{k}]: attribute {te.get('attribute')!r} not in 0..12")
        (x1, y1), (x2, y2) = box
        if not (x1 < x2 and y1 < y2):
            rep.add(where, f"traffic_element[{k}] (id {te['id']}): box corners not ordered top-left, bottom-right")
        if image_size is not None:
            w, h = image_size
            if x1 < -0.5 or y1 < -0.5 or x2 > w + 0.5 or y2 > h + 0.5:
                rep.add(where, f"traffic_element[{k}] (id {te['id']}): box {box.tolist()} outside the "
                               f"{w:.0f}x{h:.0f} image")
    return tes


def _check_in_range(rep: Report, where, what: str, pts: np.ndarray) -> None:
    (x0, x1), (y0, y1) = BEV_RANGE
    x, y = pts[:, 0], pts[:, 1]
    out = np.maximum.reduce([x0 - x, x - x1, y0 - y, y - y1])
    if out.max() > RANGE_TOL:
        rep.add(where, f"{what}: a point lies {out.max():.3f} m outside the crop [{x0}, {x1}] x [{y0}, {y1}]")


def _check_ids(rep: Report, where, lanes: list, tes: list) -> None:
    ids = [x.get("id") for x in lanes] + [x.get("id") for x in tes]
    if any(i is None for i in ids):
        rep.add(where, "an element has no id")
    dup = sorted({str(i) for i in ids if ids.count(i) > 1})
    if dup:
        rep.add(where, f"ids not unique across lanes and traffic elements: {dup[:5]}")


def _check_connectivity(rep: Report, where, lines: list[np.ndarray], lclc: np.ndarray, what: str) -> None:
    if not lines:
        return
    starts = np.stack([p[0] for p in lines])
    ends = np.stack([p[-1] for p in lines])
    bad = ~np.isfinite(starts).all(axis=1)  # lines already reported as malformed
    for i, j in zip(*np.nonzero(lclc)):
        if bad[i] or bad[j]:
            continue
        gap = float(np.linalg.norm(ends[i] - starts[j]))
        if gap > CONNECT_TOL:
            rep.add(where, f"topology edge {what}[{i}] -> [{j}]: end and start are {gap:.2f} m apart "
                           f"(> {CONNECT_TOL} m)")
    d_in = np.stack([p[-1] - p[-2] for p in lines])[:, None, :2]
    d_out = np.stack([p[1] - p[0] for p in lines])[None, :, :2]
    cos = (d_in * d_out).sum(-1) / (np.linalg.norm(d_in, axis=-1) * np.linalg.norm(d_out, axis=-1) + 1e-12)
    near = np.linalg.norm(ends[:, None, :] - starts[None, :, :], axis=-1) < MISSED_TOL
    missed = near & (cos > np.cos(MISSED_ANGLE)) & (lclc == 0) & ~bad[:, None] & ~bad[None, :]
    np.fill_diagonal(missed, False)
    for i, j in zip(*np.nonzero(missed)):
        rep.add(where, f"{what}[{i}] ends where {what}[{j}] starts, same heading, but topology has no edge")


def one_to_one_cuts(lines: list[np.ndarray], connector: list[bool], topology) -> list[tuple[int, int]]:
    """The (i, j) edges of a frame where lane i's only successor is j, j's only predecessor is i,
    neither is a connector, and the cut lies inside the crop, more than ``CUT_EDGE_MARGIN`` from its edge.

    Args:
        lines: per lane, its (N, 3) points in driving order (ego frame).
        connector: per lane, ``is_intersection_or_connector``.
        topology: the (n, n) lane-lane matrix.

    Returns:
        the cut edges, sorted.

    Shape:
        - topology: :math:`(n, n)`
    """
    topo = np.asarray(topology, dtype=np.int64).reshape(len(lines), len(lines))
    (x0, x1), (y0, y1) = BEV_RANGE
    out_deg, in_deg = topo.sum(axis=1), topo.sum(axis=0)
    cuts = []
    for i, j in zip(*np.nonzero(topo)):
        if i == j or out_deg[i] != 1 or in_deg[j] != 1 or connector[i] or connector[j]:
            continue
        x, y = np.asarray(lines[i], dtype=np.float64)[-1, :2]
        if min(x - x0, x1 - x, y - y0, y1 - y) > CUT_EDGE_MARGIN:
            cuts.append((int(i), int(j)))
    return sorted(cuts)


def _needless_cut(a: dict, b: dict) -> bool:
    """Whether lane segment ``a``, starting inside the crop (so whole), and its continuation ``b``
    joined would have stayed within ``SEGMENT_FIT_TOL`` of their 10-point resampling: a cut that
    neither a laneline type nor the 10-point fit explains."""
    from simdata.roadmap.instances import SEGMENT_FIT_TOL, fit_error, join_polylines

    (x0, x1), (y0, y1) = BEV_RANGE
    x, y = np.asarray(a["centerline"], dtype=np.float64)[0, :2]
    if min(x - x0, x1 - x, y - y0, y1 - y) <= CUT_EDGE_MARGIN:
        return False
    return all(fit_error(join_polylines([np.asarray(a[k], dtype=np.float64), np.asarray(b[k], dtype=np.float64)]))
               <= SEGMENT_FIT_TOL for k in ("centerline", "left_laneline", "right_laneline"))


def check_centerline_frame(rep: Report, path: Path, meta: dict, merged: bool = False, cameras=CAMERAS) -> None:
    """Check one ``info/{ts}.json`` dict (``merged``: also that no 1-to-1 cut lies inside the crop;
    ``cameras``: the subset's, front camera first)."""
    sizes = _check_sensor_pose(rep, path, meta, cameras)
    ann = meta.get("annotation")
    if not isinstance(ann, dict):
        rep.add(path, "annotation block is missing")
        return
    lanes = ann.get("lane_centerline")
    if not isinstance(lanes, list):
        rep.add(path, "annotation.lane_centerline is missing")
        return
    lines = []
    for k, lane in enumerate(lanes):
        pts = _points(lane.get("points"), (3,))
        if pts is None or not np.all(np.isfinite(pts)):
            rep.add(path, f"lane_centerline[{k}] (id {lane.get('id')}): points must be finite (n>=2, 3)")
            pts = np.full((2, 3), np.nan)  # reported once; left out of the connectivity checks
        else:
            _check_in_range(rep, path, f"lane_centerline[{k}]", pts)
        if not isinstance(lane.get("is_intersection_or_connector"), bool):
            rep.add(path, f"lane_centerline[{k}]: is_intersection_or_connector must be true or false")
        lines.append(pts)
    tes = _check_traffic_elements(rep, path, ann, sizes.get(cameras[0] if cameras else "CAM_FRONT"))
    _check_ids(rep, path, lanes, tes)
    lclc = _check_matrix(rep, path, ann, "topology_lclc", (len(lanes), len(lanes)))
    _check_matrix(rep, path, ann, "topology_lcte", (len(lanes), len(tes)))
    if lclc is not None:
        _check_connectivity(rep, path, lines, lclc, "lane_centerline")
        if merged:
            flags = [bool(lane.get("is_intersection_or_connector")) for lane in lanes]
            for i, j in one_to_one_cuts(lines, flags, lclc):
                rep.add(path, f"lane_centerline[{i}] -> [{j}]: a 1-to-1 continuation cut inside the crop "
                              "(lane_instances = \"merged\" draws it as one lane)")


def check_lanesegment_frame(rep: Report, path: Path, meta: dict, merged: bool = False, cameras=CAMERAS) -> None:
    """Check one ``info/{ts}-ls.json`` dict (``merged``: also that no 1-to-1 cut inside the crop keeps
    both laneline types)."""
    sizes = _check_sensor_pose(rep, path, meta, cameras)
    ann = meta.get("annotation")
    if not isinstance(ann, dict) or not isinstance(ann.get("lane_segment"), list):
        rep.add(path, "annotation.lane_segment is missing")
        return
    segs = ann["lane_segment"]
    lines = []
    for k, seg in enumerate(segs):
        for key in ("centerline", "left_laneline", "right_laneline"):
            pts = _points(seg.get(key), (3,))
            if pts is None or pts.shape[0] != 10 or not np.all(np.isfinite(pts)):
                rep.add(path, f"lane_segment[{k}].{key}: expected finite (10, 3)")
                pts = np.full((10, 3), np.nan)
            else:
                _check_in_range(rep, path, f"lane_segment[{k}].{key}", pts)
            if key == "centerline":
                lines.append(pts)
        for key in ("left_laneline_type", "right_laneline_type"):
            if seg.get(key) not in {t.value for t in LanelineType}:
                rep.add(path, f"lane_segment[{k}].{key}: expected 0, 1 or 2, got {seg.get(key)!r}")
    for k, area in enumerate(ann.get("area", [])):
        pts = _points(area.get("points"), (3,))
        if pts is None or pts.shape[0] != 20 or not np.all(np.isfinite(pts)):
            rep.add(path, f"area[{k}].points: expected finite (20, 3)")
        else:
            _check_in_range(rep, path, f"area[{k}]", pts)
        if area.get("category") not in {c.value for c in AreaCategory}:
            rep.add(path, f"area[{k}].category: expected 1 or 2, got {area.get('category')!r}")
    tes = _check_traffic_elements(rep, path, ann, sizes.get(cameras[0] if cameras else "CAM_FRONT"))
    _check_ids(rep, path, segs, tes)
    lsls = _check_matrix(rep, path, ann, "topology_lsls", (len(segs), len(segs)))
    _check_matrix(rep, path, ann, "topology_lste", (len(segs), len(tes)))
    if lsls is not None:
        _check_connectivity(rep, path, lines, lsls, "lane_segment")
        if merged:
            flags = [bool(seg.get("is_intersection_or_connector")) for seg in segs]
            types = [(seg.get("left_laneline_type"), seg.get("right_laneline_type")) for seg in segs]
            for i, j in one_to_one_cuts(lines, flags, lsls):
                if types[i] == types[j] and _needless_cut(segs[i], segs[j]):
                    rep.add(path, f"lane_segment[{i}] -> [{j}]: a 1-to-1 continuation cut inside the crop with "
                                  "the same laneline types (lane_instances = \"merged\" draws it as one segment)")


#: how an intact file of each kind ends: JPEG's EOI marker, PNG's IEND chunk (type + CRC)
_IMAGE_TAILS = {".jpg": b"\xff\xd9", ".jpeg": b"\xff\xd9", ".png": b"IEND\xaeB`\x82"}


def decode_image(rep: Report, path: Path):
    """The decoded pixels of a JPEG or PNG, or None (reported) when it is truncated or corrupted."""
    import cv2

    data = path.read_bytes()
    tail = _IMAGE_TAILS.get(path.suffix.lower())
    if tail is not None and not data.rstrip(b"\0").endswith(tail):
        rep.add(path, f"image is truncated (no {path.suffix[1:].upper()} end marker)")
        return None
    pixels = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if pixels is None:
        rep.add(path, "image is corrupted (OpenCV cannot decode it)")
    return pixels


def check_images(rep: Report, root: Path, meta: dict, seg_dir: Path, read_pixels: bool) -> None:
    """A rendered frame has, per camera, its JPEG (at the size K implies), semantic and depth PNGs,
    all of which decode; ``read_pixels`` also checks the JPEG's size against K."""
    ts = meta.get("timestamp")
    for cam, block in meta.get("sensor", {}).items():
        try:
            image = inside(root, block.get("image_path"), f"sensor.{cam}.image_path", root)
        except UnsafePathError:
            continue  # reported by the sensor check
        others = (camera_path(seg_dir, "semantic", ts, cam), camera_path(seg_dir, "depth", ts, cam))
        for path in (image, *others):
            if not path.is_file():
                rep.add(path, "rendered image is missing")
                continue
            pixels = decode_image(rep, path)
            if read_pixels and path == image and pixels is not None:
                K = np.asarray(block["intrinsic"]["K"], dtype=float)
                expected = (round(2 * K[1, 2]), round(2 * K[0, 2]))
                if pixels.shape[:2] != expected:
                    rep.add(image, f"image is {pixels.shape[:2]} (h, w), the intrinsics say {expected}")


def check_sdmap(rep: Report, seg_dir: Path, poses: list) -> None:
    """A segment's ``sdmap.json``, when there is one: the release's layout, and each frame's ego
    position (``poses``: the frames' ``pose`` dicts) within `SDMAP_EGO_TOL` of some SD road."""
    path = sdmap_path(seg_dir)
    if not path.is_file():
        return
    try:
        elements = read_sdmap(path)
    except ValueError as exc:
        rep.add(path, str(exc).removeprefix(f"{path}: "))
        return
    roads = [e["points"] for e in elements if e["category"] == "road"]
    if not roads:
        rep.add(path, "no road polyline")
        return
    for k, pose in enumerate(poses):
        try:
            xy = np.asarray(pose["translation"], dtype=float)[None, :2]
        except (KeyError, TypeError, ValueError, IndexError):
            continue  # reported by the frame check
        gap = min(float(distance_to_polyline(xy, np.asarray(r, dtype=float)[:, :2])[0]) for r in roads)
        if gap > SDMAP_EGO_TOL:
            rep.add(path, f"frame {k} of the segment: the ego is {gap:.1f} m from every SD road (more than "
                          f"{SDMAP_EGO_TOL} m; the SD map must be in the global frame of the poses)")
            return


def check_checksums(rep: Report, root: Path) -> int:
    """Every file of every segment recorded in ``manifest.json`` exists and matches its sha256.

    Returns:
        the number of files checked
    """
    try:
        manifest = json.loads((root / "manifest.json").read_text())
    except FileNotFoundError:
        return 0  # not made by `simdata generate`; nothing to compare with
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        rep.add(root / "manifest.json", f"not valid JSON ({exc})")
        return 0
    checked = 0
    splits = manifest.get("splits", {}) if isinstance(manifest, dict) else {}
    for split, run in splits.items():
        for record in run.get("segments", []) if isinstance(run, dict) else []:
            try:
                seg_dir = root / check_name(split, "split name", "manifest.json") / check_name(
                    record.get("segment_id"), "segment id", "manifest.json")
            except UnsafePathError as exc:
                rep.add(root / "manifest.json", str(exc).removeprefix("manifest.json: "))
                continue
            files = record.get("files")
            if not isinstance(files, dict):
                rep.add(seg_dir, "manifest.json records this segment without file checksums")
                continue
            for rel, digest in files.items():
                try:
                    path = inside(seg_dir, rel, "file name", root / "manifest.json")
                except UnsafePathError as exc:
                    rep.add(root / "manifest.json", str(exc).removeprefix(f"{root / 'manifest.json'}: "))
                    continue
                checked += 1
                if not path.is_file():
                    rep.add(path, "file is missing (recorded in manifest.json)")
                elif sha256_file(path) != digest:
                    rep.add(path, "checksum mismatch: the file changed after generation (truncated or corrupted?)")
    return checked


def check_unknown_segments(rep: Report, root: Path) -> None:
    """Segment folders under ``root/{split}/`` that ``manifest.json`` does not record (left by another
    run into the same folder, or copied in): the data_dict ignores them, so they are reported."""
    try:
        manifest = json.loads((root / "manifest.json").read_text())
        splits = manifest["splits"]
        known = {split: {r["segment_id"] for r in run.get("segments", [])} for split, run in splits.items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return  # no (readable) manifest: check_checksums reports a broken one
    for split in sorted(set(known) | {p.name for p in root.iterdir() if p.is_dir() and p.name in SPLIT_NAMES}):
        split_dir = root / split
        if not split_dir.is_dir():
            continue
        for path in sorted(split_dir.iterdir()):
            if path.name.startswith("."):
                continue
            if path.name not in known.get(split, set()):
                rep.add(path, "segment folder that manifest.json does not record (left by another run?): "
                              "remove it, or regenerate the split with --overwrite")


def _check_images_at(rep: Report, path: Path, meta: dict, root: Path, seg_dir: Path, first: bool) -> None:
    """`check_images` in the (report, path, meta, ...) form `_guarded` calls."""
    check_images(rep, root, meta, seg_dir, read_pixels=first)


def _guarded(check, rep: Report, path: Path, *args) -> None:
    """Run one frame check; a file whose structure is not the expected one is a finding, not a crash."""
    try:
        check(rep, path, *args)
    except (AttributeError, TypeError, KeyError, IndexError, ValueError) as exc:
        rep.add(path, f"malformed frame: {type(exc).__name__}: {exc} (expected the OpenLane-V2 frame layout)")


def _load_frame(rep: Report, path: Path) -> dict | None:
    meta = _load_json(rep, path)
    if meta is not None and not isinstance(meta, dict):
        rep.add(path, f"expected a JSON object at the top level, got {type(meta).__name__}")
        return None
    return meta


def _frames_of(rep: Report, dd_path: Path, data_dict) -> list[tuple[str, str, str, bool]]:
    """(split, segment, timestamp, first of its segment) of a data_dict, checking its structure."""
    if not isinstance(data_dict, dict):
        rep.add(dd_path, "expected {split: {segment_id: [\"<ts>.json\", ...]}}")
        return []
    out = []
    for split, segments in data_dict.items():
        if not isinstance(segments, dict):
            rep.add(dd_path, f"{split}: expected {{segment_id: [frame files]}}, got {type(segments).__name__}")
            continue
        for seg, frames in segments.items():
            if not isinstance(frames, list) or not all(isinstance(n, str) and n.endswith(".json") for n in frames):
                rep.add(dd_path, f"{split}.{seg}: expected a list of \"<timestamp>.json\" names")
                continue
            try:
                check_name(split, "split name", dd_path)
                check_name(seg, "segment id", dd_path)
                for n in frames:
                    check_name(n[: -len(".json")], "frame name", dd_path)
            except UnsafePathError as exc:
                rep.add(dd_path, str(exc).removeprefix(f"{dd_path}: "))
                continue
            out += [(split, seg, n[: -len(".json")], k == 0) for k, n in enumerate(frames)]
    return out


def _load_json(rep: Report, path: Path):
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        rep.add(path, "file is missing")
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        rep.add(path, f"not valid JSON ({exc})")
    return None


def _merged_splits(root: Path) -> set[str]:
    """Splits whose manifest config has ``annotation.lane_instances = "merged"``."""
    try:
        manifest = json.loads((root / "manifest.json").read_text())
        return {name for name, run in manifest.get("splits", {}).items()
                if run.get("config", {}).get("annotation", {}).get("lane_instances") == "merged"}
    except (OSError, ValueError, AttributeError):
        return set()


def _rendered_splits(root: Path) -> set[str]:
    try:
        manifest = json.loads((root / "manifest.json").read_text())
        return {name for name, run in manifest.get("splits", {}).items() if run.get("rendered")}
    except (OSError, ValueError, AttributeError):
        return set()


def validate(root: Path) -> Report:
    """Validate every frame listed by the data_dict files under ``root``."""
    root = Path(root)
    rep = Report()
    dicts = sorted(root.glob("data_dict_*.json"))
    if not dicts:
        rep.add(root, "no data_dict_*.json found (is this an OpenLane-V2 folder?)")
        return rep
    rendered = _rendered_splits(root)
    merged = _merged_splits(root)
    check_checksums(rep, root)
    check_unknown_segments(rep, root)
    for dd_path in dicts:
        subset = dd_path.stem[len("data_dict_"):]
        cameras = SUBSET_CAMERAS.get(subset, ())
        listed = _frames_of(rep, dd_path, _load_json(rep, dd_path))
        poses: dict[tuple[str, str], list] = {}
        for split, seg, ts, first in listed:
            cl_path, ls_path = info_paths(root / split / seg, ts)
            meta = _load_frame(rep, cl_path)
            if meta is not None:
                _guarded(check_centerline_frame, rep, cl_path, meta, split in merged, cameras)
                if split in rendered:
                    _guarded(_check_images_at, rep, cl_path, meta, root, root / split / seg, first)
                poses.setdefault((split, seg), []).append(meta.get("pose"))
            meta = _load_frame(rep, ls_path)
            if meta is not None:
                _guarded(check_lanesegment_frame, rep, ls_path, meta, split in merged, cameras)
            rep.frames += 1
        for (split, seg), seg_poses in poses.items():
            check_sdmap(rep, root / split / seg, seg_poses)
        for split in dict.fromkeys(split for split, *_ in listed):
            keys = {(sp, seg, ts) for sp, seg, ts, _ in listed if sp == split}
            for ls in (False, True):
                pkl = collection_path(root, split, subset, lanesegment=ls)
                try:
                    got = safe_pickle.load(pkl, "collection")
                except FileNotFoundError:
                    rep.add(pkl, "collection file is missing")
                    continue
                except (OSError, ValueError) as exc:  # refused, or not a pickle: a finding, not a crash
                    rep.add(pkl, str(exc).replace(f" {pkl}", ""))
                    continue
                if not isinstance(got, dict):
                    rep.add(pkl, f"expected a dict of frames, got {type(got).__name__}")
                    continue
                got = set(got)
                if got != keys:
                    rep.add(pkl, f"holds {len(got)} frames, the data_dict lists {len(keys)}; "
                                 f"{len(got ^ keys)} differ")
    return rep
