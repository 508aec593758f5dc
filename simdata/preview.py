"""`simdata preview DIR [--frame TOKEN] --out PNG`: look at one frame's ground truth.

Left: bird's-eye view in the ego frame — centerlines with arrows for direction (connectors
dashed), lclc topology edges, lanelines by type, pedestrian crossings, road boundaries, stop lines,
and the lanes each traffic element is linked to (lcte), in that element's colour; beneath them the
segment's SD map (``sdmap.json``, brought into the ego frame as the devkit does): roads wide and
pale, cross walks and side walks thin.
Right: the front camera (the sensor block's first: CAM_FRONT, or subset_A's portrait
ring_front_center) — the rendered image when there is one — with the traffic-element boxes and the
centerlines projected through the written calibration (a visual check of the calibration).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from simdata.files import atomic_write, atomic_write_figure, read_json
from simdata.layout import camera_path, info_paths, sdmap_path
from simdata.records import AreaCategory, LanelineType, TEAttribute
from simdata.safe_paths import check_name, inside

TE_COLOURS = {
    TEAttribute.RED: "#e41a1c", TEAttribute.GREEN: "#2ca02c", TEAttribute.YELLOW: "#ffbf00",
    TEAttribute.UNKNOWN: "#7f7f7f",
}
SIGN_COLOUR = "#1f77b4"
#: SD map layer: category -> (colour, line width)
SDMAP_STYLE = {"road": ("#ced4da", 7.0), "cross_walk": ("#f08c00", 1.2), "side_walk": ("#a9e34b", 1.0)}
#: metres: an lclc edge is drawn as an arc from this far before the end of lane i to this far into lane j
EDGE_ARROW_M = 4.0


class PreviewError(ValueError):
    """The frame asked for is not in the folder."""


def find_frame(root: Path, token: str | None = None) -> tuple[str, str, str]:
    """(split, segment_id, timestamp) for ``token`` — a timestamp or ``split/segment/timestamp``;
    the first frame of the folder when ``token`` is None."""
    root = Path(root)
    dicts = sorted(root.glob("data_dict_*.json"))
    if not dicts:
        raise PreviewError(f"{root}: no data_dict_*.json found")
    for dd in dicts:
        data = read_json(dd)
        if not isinstance(data, dict) or not all(
                isinstance(segs, dict) and all(isinstance(f, list) for f in segs.values()) for segs in data.values()):
            raise PreviewError(f"{dd}: expected {{split: {{segment_id: [\"<ts>.json\", ...]}}}}")
        for split, segments in data.items():
            for seg, frames in segments.items():
                for name in frames:
                    ts = name[: -len(".json")]
                    if token is None or token in (ts, f"{split}/{seg}/{ts}"):
                        return (check_name(split, "split name", dd), check_name(seg, "segment id", dd),
                                check_name(ts, "frame name", dd))
    raise PreviewError(f"{root}: no frame {token!r} (give a timestamp or split/segment/timestamp)")


def _project(points_ego: np.ndarray, cam: dict) -> tuple[np.ndarray, np.ndarray]:
    R = np.asarray(cam["extrinsic"]["rotation"])
    t = np.asarray(cam["extrinsic"]["translation"])
    K = np.asarray(cam["intrinsic"]["K"])
    p_cam = (points_ego - t) @ R  # R^-1 (p - t) for row vectors
    z = p_cam[:, 2]
    uv = (p_cam @ K.T)[:, :2] / np.where(np.abs(z) < 1e-9, 1e-9, z)[:, None]
    return uv, z


def _point_along(points: np.ndarray, distance: float) -> np.ndarray:
    """The 2-D point ``distance`` metres along a polyline (at most a third of its length)."""
    steps = np.linalg.norm(np.diff(points[:, :2], axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(steps)])
    d = min(distance, s[-1] / 3.0)
    return np.array([np.interp(d, s, points[:, 0]), np.interp(d, s, points[:, 1])])


def _te_colour(te: dict) -> str:
    return TE_COLOURS.get(TEAttribute(te["attribute"]), SIGN_COLOUR) if te["category"] == 1 else SIGN_COLOUR


def _draw_sdmap(ax, sdmap: dict[str, list[np.ndarray]]) -> None:
    """The SD map layer (``simdata.sdmap.ego_sdmap`` output), beneath everything else."""
    for category, lines in sdmap.items():
        colour, lw = SDMAP_STYLE[category]
        for k, pts in enumerate(lines):
            ax.plot(pts[:, 0], pts[:, 1], color=colour, lw=lw, zorder=0.5 if category == "road" else 0.8,
                    solid_capstyle="round", label=f"SD {category}" if k == 0 else None)


def frame_sdmap(seg_dir: Path, cl: dict) -> dict[str, list[np.ndarray]] | None:
    """The segment's SD map in this frame's ego frame, or None when the segment has no ``sdmap.json``."""
    from simdata.sdmap import ego_sdmap, read_sdmap

    path = sdmap_path(seg_dir)
    if not path.is_file():
        return None
    pose = np.eye(4)
    pose[:3, :3] = np.asarray(cl["pose"]["rotation"], dtype=float)
    pose[:3, 3] = np.asarray(cl["pose"]["translation"], dtype=float)
    return ego_sdmap(read_sdmap(path), pose)


def _draw_bev(ax, cl: dict, ls: dict, sdmap: dict[str, list[np.ndarray]] | None = None) -> None:
    ann_cl, ann_ls = cl["annotation"], ls["annotation"]
    if sdmap is not None:
        _draw_sdmap(ax, sdmap)
    for area in ann_ls.get("area", []):
        pts = np.asarray(area["points"])
        if area["category"] == AreaCategory.PEDESTRIAN_CROSSING:
            ax.fill(pts[:, 0], pts[:, 1], facecolor="#ffd8a8", edgecolor="#e8590c", lw=0.8, zorder=1)
        else:
            ax.plot(pts[:, 0], pts[:, 1], color="#343a40", lw=1.6, zorder=2)
    for seg in ann_ls.get("lane_segment", []):
        for side in ("left", "right"):
            kind = seg[f"{side}_laneline_type"]
            if kind == LanelineType.NONE:
                continue
            pts = np.asarray(seg[f"{side}_laneline"])
            ax.plot(pts[:, 0], pts[:, 1], color="#868e96", lw=0.8, zorder=2,
                    ls="-" if kind == LanelineType.SOLID else (0, (4, 4)))
    for stop in ann_ls.get("stop_line", []):
        pts = np.asarray(stop["points"])
        ax.plot(pts[:, 0], pts[:, 1], color="#c92a2a", lw=2.5, zorder=4, solid_capstyle="butt")
    lanes = [np.asarray(lane["points"]) for lane in ann_cl["lane_centerline"]]
    for lane, pts in zip(ann_cl["lane_centerline"], lanes):
        conn = lane["is_intersection_or_connector"]
        ax.plot(pts[:, 0], pts[:, 1], color="#4dabf7" if conn else "#1864ab", lw=1.0, zorder=3,
                ls=(0, (3, 2)) if conn else "-")
        mid = len(pts) // 2
        a, b = pts[max(mid - 2, 0), :2], pts[min(mid + 2, len(pts) - 1), :2]
        if np.linalg.norm(b - a) > 1e-6:
            ax.annotate("", xy=b, xytext=a, zorder=5,
                        arrowprops={"arrowstyle": "-|>", "color": "#1864ab", "lw": 0.8, "mutation_scale": 9})
    lclc = np.asarray(ann_cl["topology_lclc"])
    for i, j in zip(*np.nonzero(lclc)) if lclc.size else ():
        ax.plot(*lanes[i][-1, :2], "o", ms=2.5, color="#f76707", zorder=6)
        ax.annotate("", xy=_point_along(lanes[j], EDGE_ARROW_M), xytext=_point_along(lanes[i][::-1], EDGE_ARROW_M),
                    zorder=5, arrowprops={"arrowstyle": "->", "color": "#f76707", "lw": 0.6,
                                              "connectionstyle": "arc3,rad=0.35", "alpha": 0.8})
    lcte = np.asarray(ann_cl["topology_lcte"])
    for k, te in enumerate(ann_cl["traffic_element"]):
        linked = np.nonzero(lcte[:, k])[0] if lcte.size else []
        for i in linked:
            ax.plot(lanes[i][:, 0], lanes[i][:, 1], color=_te_colour(te), lw=4, alpha=0.35, zorder=2)
            m = lanes[i][len(lanes[i]) // 2]
            ax.text(m[0], m[1], f"T{k}", fontsize=6, color=_te_colour(te), zorder=7)
    ax.plot([0], [0], marker=(3, 0, -90), ms=12, color="k", zorder=8)
    if sdmap is not None and any(sdmap.values()):
        ax.legend(loc="lower left", fontsize=6, framealpha=0.7)
    ax.set_xlim(-52, 52)
    ax.set_ylim(-26.5, 26.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x forward (m)")
    ax.set_ylabel("y left (m)")
    ax.grid(alpha=0.2)


def _draw_front(ax, root: Path, cl: dict) -> None:
    name = next(iter(cl["sensor"]))  # the front camera comes first
    cam = cl["sensor"][name]
    K = np.asarray(cam["intrinsic"]["K"])
    width, height = 2 * K[0, 2], 2 * K[1, 2]
    image = inside(root, cam["image_path"], f"sensor.{name}.image_path", root)
    if image.exists():
        ax.imshow(plt.imread(image), extent=(0, width, height, 0))
    else:
        ax.set_facecolor("#f1f3f5")
    for lane in cl["annotation"]["lane_centerline"]:
        uv, z = _project(np.asarray(lane["points"], dtype=float), cam)
        keep = z > 0.5
        if keep.sum() >= 2:
            ax.plot(uv[keep, 0], uv[keep, 1], color="#1864ab", lw=1.0)
    for k, te in enumerate(cl["annotation"]["traffic_element"]):
        (x1, y1), (x2, y2) = np.asarray(te["points"])
        ax.add_patch(plt.Rectangle((x1, y1), x2 - x1, y2 - y1, fill=False, lw=1.5, ec=_te_colour(te)))
        ax.text(x1, y1 - 6, f"T{k} {TEAttribute(te['attribute']).name.lower()}", fontsize=6,
                color=_te_colour(te))
    ax.set_xlim(0, width)
    ax.set_ylim(height, 0)
    ax.set_aspect("equal")
    ax.set_title(f"{name}: traffic elements, projected centerlines", fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])


def draw_frame(root: Path, ax_bev, ax_cam, token: str | None = None, title: str | None = None) -> None:
    """Draw one frame of ``root`` onto two matplotlib axes (BEV with the SD map, front camera)."""
    root = Path(root)
    split, seg, ts = find_frame(root, token)
    cl_path, ls_path = info_paths(root / split / seg, ts)
    cl, ls = read_json(cl_path), read_json(ls_path)
    try:
        sdmap = frame_sdmap(root / split / seg, cl)
    except ValueError as exc:  # a malformed sdmap.json: its reader names the file and the entry
        raise PreviewError(str(exc)) from None
    try:
        _draw_bev(ax_bev, cl, ls, sdmap)
    except (KeyError, TypeError, AttributeError, IndexError, ValueError) as exc:
        raise PreviewError(f"{cl_path}: malformed frame ({type(exc).__name__}: {exc}); expected the OpenLane-V2 "
                           "frame layout (`simdata validate` lists the problems)") from None
    n_l, n_t = len(cl["annotation"]["lane_centerline"]), len(cl["annotation"]["traffic_element"])
    n_e = int(np.asarray(cl["annotation"]["topology_lclc"]).sum())
    ax_bev.set_title(f"{title or f'{split}/{seg}/{ts}'}: {n_l} centerlines, {n_e} lclc edges, "
                     f"{n_t} traffic elements", fontsize=9)
    _draw_front(ax_cam, root, cl)


def preview(root: Path, out: Path, token: str | None = None, title: str | None = None) -> Path:
    """Draw one frame of ``root`` to the PNG ``out`` (written atomically); returns ``out``."""
    out = Path(out)
    fig, (ax_bev, ax_cam) = plt.subplots(1, 2, figsize=(15, 4.6), gridspec_kw={"width_ratios": [1.9, 1]})
    try:
        draw_frame(root, ax_bev, ax_cam, token, title)
        fig.tight_layout()
        atomic_write_figure(out, fig, dpi=110)
    finally:
        plt.close(fig)
    return out


# --------------------------------------------------------------------------- contact sheet

#: camera order on the sheet: front row left to right, then back row left to right
SHEET_ORDER = (("CAM_FRONT_LEFT", "CAM_FRONT", "CAM_FRONT_RIGHT"), ("CAM_BACK_LEFT", "CAM_BACK", "CAM_BACK_RIGHT"))
#: subset_A's sheet: the front three (the portrait centre one letterboxed), then the side and rear four
SHEET_ORDER_AV2 = (("ring_front_left", "ring_front_center", "ring_front_right"),
                   ("ring_side_left", "ring_rear_left", "ring_rear_right", "ring_side_right"))


def sheet_order(sensor: dict) -> tuple[tuple[str, ...], ...]:
    """The sheet's rows of camera names for a frame's sensor block (subset_A's or subset_B's)."""
    return SHEET_ORDER_AV2 if "ring_front_center" in sensor else SHEET_ORDER


def _fit(img: np.ndarray, w: int, h: int) -> np.ndarray:
    """``img`` resized into a ``w`` x ``h`` tile, aspect kept, grey bars (an exact resize when the
    aspect is the tile's)."""
    import cv2

    ih, iw = img.shape[:2]
    if abs(iw * h - ih * w) <= max(iw, ih):
        return cv2.resize(img, (w, h))
    s = min(w / iw, h / ih)
    nw, nh = max(1, round(iw * s)), max(1, round(ih * s))
    tile = np.full((h, w, 3), 90, np.uint8)
    x0, y0 = (w - nw) // 2, (h - nh) // 2
    tile[y0:y0 + nh, x0:x0 + nw] = cv2.resize(img, (nw, nh))
    return tile


def _pad_rows(rows: list[np.ndarray]) -> list[np.ndarray]:
    width = max(r.shape[1] for r in rows)
    return [r if r.shape[1] == width else np.hstack([r, np.full((r.shape[0], width - r.shape[1], 3), 255, np.uint8)])
            for r in rows]


def _bgr(hex_colour: str) -> tuple[int, int, int]:
    h = hex_colour.lstrip("#")
    return int(h[4:6], 16), int(h[2:4], 16), int(h[0:2], 16)


def _draw_gt_cv(img: np.ndarray, cl: dict, cam_name: str) -> np.ndarray:
    """BGR image with the frame's centerlines (projected with the written K / extrinsic) and, on
    CAM_FRONT, the traffic-element boxes."""
    import cv2

    cam = cl["sensor"][cam_name]
    out = np.ascontiguousarray(img.copy())
    h, w = out.shape[:2]
    for lane in cl["annotation"]["lane_centerline"]:
        uv, z = _project(np.asarray(lane["points"], dtype=float), cam)
        ok = (z > 0.5) & (np.abs(uv) < 1e5).all(axis=1)
        for a in range(len(uv) - 1):
            if ok[a] and ok[a + 1]:
                cv2.line(out, tuple(np.rint(uv[a] * 4).astype(int)), tuple(np.rint(uv[a + 1] * 4).astype(int)),
                         (255, 255, 0), 1, cv2.LINE_AA, shift=2)
    if cam_name in ("CAM_FRONT", "ring_front_center"):  # traffic elements are boxed in the front camera
        for te in cl["annotation"]["traffic_element"]:
            (x1, y1), (x2, y2) = np.asarray(te["points"], dtype=float)
            cv2.rectangle(out, (round(x1 * 4), round(y1 * 4)), (round(x2 * 4), round(y2 * 4)),
                          _bgr(_te_colour(te)), max(1, w // 320), cv2.LINE_AA, shift=2)
    cv2.putText(out, cam_name, (4, 14 if h > 60 else 9), cv2.FONT_HERSHEY_SIMPLEX, 0.45 if h > 60 else 0.3,
                (255, 255, 255), 1, cv2.LINE_AA)
    return out


def contact_sheet_image(root: Path, token: str | None = None) -> np.ndarray:
    """(H, W, 3) uint8 **BGR** sheet of one frame: two rows of the six RGB images with projected
    centerlines (cyan) and TE boxes, two rows of their colourised semantic images, and the BEV
    road-structure raster of the frame (``simdata.bev_raster.rasterize`` of its ``-ls.json``) on
    the right. Missing images are drawn grey."""
    import cv2

    from simdata.bev_raster import colourise_bev, rasterize
    from simdata.render.overlay import colourise

    root = Path(root)
    split, seg, ts = find_frame(root, token)
    seg_dir = root / split / seg
    cl_path, ls_path = info_paths(seg_dir, ts)
    cl, ls = read_json(cl_path), read_json(ls_path)
    order = sheet_order(cl.get("sensor", {}))
    try:
        paths = [inside(root, cl["sensor"][cam]["image_path"], f"sensor.{cam}.image_path", cl_path)
                 for row in order for cam in row]
    except (KeyError, TypeError) as exc:
        raise PreviewError(f"{cl_path}: sensor: no image_path for {exc} (expected the six subset_B cameras "
                           "or the seven subset_A ones)") from None
    if not any(p.exists() for p in paths):
        raise PreviewError(f"{root}: {split}/{seg} has no rendered images (generated with --no-render or "
                           "render.enabled = false); `simdata preview` without --sheet draws its ground truth")
    K = np.asarray(cl["sensor"][order[0][0]]["intrinsic"]["K"])  # the tile: a landscape camera's size
    w, h = round(2 * K[0, 2]), round(2 * K[1, 2])
    rgb_rows, sem_rows = [], []
    for row in order:
        rgbs, sems = [], []
        for cam in row:
            img = cv2.imread(str(inside(root, cl["sensor"][cam]["image_path"], f"sensor.{cam}.image_path", cl_path)))
            rgbs.append(np.full((h, w, 3), 90, np.uint8) if img is None else _fit(_draw_gt_cv(img, cl, cam), w, h))
            sem = cv2.imread(str(camera_path(seg_dir, "semantic", ts, cam)), cv2.IMREAD_UNCHANGED)
            sems.append(np.full((h, w, 3), 90, np.uint8) if sem is None
                        else _fit(_draw_gt_cv(np.ascontiguousarray(colourise(sem)[..., ::-1]), cl, cam), w, h))
        rgb_rows.append(np.hstack(rgbs))
        sem_rows.append(np.hstack(sems))
    grid = np.vstack(_pad_rows(rgb_rows + sem_rows))
    bev = colourise_bev(rasterize(ls["annotation"]))[..., ::-1]
    bev = cv2.resize(bev, (max(1, round(bev.shape[1] * grid.shape[0] / bev.shape[0])), grid.shape[0]),
                     interpolation=cv2.INTER_NEAREST)
    bev = np.ascontiguousarray(bev)
    cv2.putText(bev, "BEV (front up)", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return np.hstack([grid, np.full((grid.shape[0], 4, 3), 255, np.uint8), bev])


def contact_sheet(root: Path, out: Path, token: str | None = None) -> Path:
    """Write :func:`contact_sheet_image` of one frame of ``root`` as the PNG ``out`` (atomically)."""
    from simdata.render.io import encode_image

    out = Path(out)
    atomic_write(out, encode_image(".png", contact_sheet_image(root, token)))
    return out
