"""Lane-segment figure: predicted segments over the GT, in BEV and projected into the front camera.

Predicted lane segments are drawn in colour (centerline thin, with an arrow at its end; each
boundary in the style of its predicted line type: none dotted, solid solid, dashed dashed) and
predicted pedestrian crossings as orange rings; the GT (``-ls.json`` annotation) underneath in grey,
its boundaries in the style of their GT types. One PNG, written atomically.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from simdata.files import atomic_write_figure

LINE_STYLES = {0: ":", 1: "-", 2: "--"}  # laneline type -> matplotlib style (none, solid, dashed)


def project(points: np.ndarray, K: np.ndarray, ego_SE3_cam: np.ndarray, min_depth: float = 0.5) -> np.ndarray:
    """Ego points -> pixel (u, v) of a camera, NaN where the point is closer than ``min_depth`` metres
    in front of it (``p_cam = R^-1 (p_ego - t)``, then ``K``).

    Shape:
        - points: :math:`(n, 3)`; K: :math:`(3, 3)`; ego_SE3_cam: :math:`(4, 4)`; output :math:`(n, 2)`.
    """
    points = np.asarray(points, np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must be (n, 3), got {points.shape}")
    R, t = ego_SE3_cam[:3, :3], ego_SE3_cam[:3, 3]
    cam = (points - t) @ R  # R^-1 (p - t) for a rotation R, row-wise
    uvw = cam @ np.asarray(K, np.float64).T
    out = uvw[:, :2] / np.where(cam[:, 2:3] > min_depth, uvw[:, 2:3], np.nan)
    return out


def _segments(frame: dict, pred: bool, score_threshold: float):
    """(lane segments [(centerline, left, right, left type, right type)], crossing rings) of a frame."""
    segs = [s for s in frame.get("lane_segment", []) if not pred or s["confidence"] >= score_threshold]
    rings = [a for a in frame.get("area", []) if int(a["category"]) == 1 and (not pred or a["confidence"] >= score_threshold)]
    return ([(np.asarray(s["centerline"]), np.asarray(s["left_laneline"]), np.asarray(s["right_laneline"]),
              int(s.get("left_laneline_type", 0)), int(s.get("right_laneline_type", 0))) for s in segs],
            [np.asarray(a["points"]) for a in rings])


def _draw(ax, frame: dict, to_xy, *, pred: bool, score_threshold: float) -> None:
    segs, rings = _segments(frame, pred, score_threshold)
    colour, width, alpha = ("tab:blue", 1.4, 0.95) if pred else ("0.55", 2.4, 0.6)
    for c, left, right, lt, rt in segs:
        for line, kind in ((left, lt), (right, rt)):
            xy = to_xy(line)
            ax.plot(xy[:, 0], xy[:, 1], LINE_STYLES.get(kind, "-"), color=colour, lw=width, alpha=alpha)
        xy = to_xy(c)
        ax.plot(xy[:, 0], xy[:, 1], "-", color="tab:red" if pred else "0.35", lw=0.8, alpha=alpha)
        if np.isfinite(xy[-2:]).all():
            ax.annotate("", xy=xy[-1], xytext=xy[-2], arrowprops={"arrowstyle": "->", "color": "tab:red" if pred else "0.35",
                                                                  "lw": 0.8})
    for ring in rings:
        xy = to_xy(np.concatenate([ring, ring[:1]]))
        ax.plot(xy[:, 0], xy[:, 1], "-", color="tab:orange" if pred else "0.45", lw=width, alpha=alpha)


def plot_segments(path, pred: dict, gt: dict, image: np.ndarray | None = None, K: np.ndarray | None = None,
                  ego_SE3_cam: np.ndarray | None = None, *, score_threshold: float = 0.3,
                  bev_range=(51.2, 25.6), title: str | None = None) -> Path:
    """Write the figure (module docstring): BEV on the left (x forward up, y left to the left), the front
    camera on the right when ``image`` (H, W, 3 in [0, 1]) with its ``K`` and ``ego_SE3_cam`` is given.

    Args:
        pred: one frame's lane-segment ``predictions`` (submission format).
        gt: the frame's ``-ls.json`` ``annotation``.
        score_threshold: predictions below this confidence are not drawn.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    cam = image is not None
    fig, axes = plt.subplots(1, 2 if cam else 1, figsize=(11 if cam else 4.5, 7), dpi=110,
                             gridspec_kw={"width_ratios": [1, 2.2]} if cam else None)
    axes = np.atleast_1d(axes)
    bev = axes[0]

    def to_bev(p):
        p = np.asarray(p)
        return np.stack([-p[:, 1], p[:, 0]], 1)

    _draw(bev, gt, to_bev, pred=False, score_threshold=score_threshold)
    _draw(bev, pred, to_bev, pred=True, score_threshold=score_threshold)
    X, Y = bev_range
    bev.set_xlim(-Y, Y)
    bev.set_ylim(-X, X)
    bev.set_aspect("equal")
    bev.set_xlabel("-y (m)")
    bev.set_ylabel("x (m)")
    bev.set_title("BEV")
    if cam:
        ax = axes[1]
        ax.imshow(np.clip(image, 0, 1))
        h, w = image.shape[:2]

        def to_px(p):
            return project(np.asarray(p), K, ego_SE3_cam)

        _draw(ax, gt, to_px, pred=False, score_threshold=score_threshold)
        _draw(ax, pred, to_px, pred=True, score_threshold=score_threshold)
        ax.set_xlim(0, w)
        ax.set_ylim(h, 0)
        ax.set_title("front camera")
        ax.axis("off")
    handles = [Line2D([], [], color="0.55", lw=2.4, label="GT"), Line2D([], [], color="tab:blue", label="predicted boundary"),
               Line2D([], [], color="tab:red", lw=0.8, label="predicted centerline"),
               Line2D([], [], color="tab:orange", label="predicted crossing")]
    handles += [Line2D([], [], color="k", ls=s, label=f"line type {n}") for n, s in
                (("none", ":"), ("solid", "-"), ("dashed", "--"))]
    fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=8, frameon=False)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 0.97))
    return atomic_write_figure(path, fig)


def plot_checkpoint_frame(ckpt, data_root, path, *, split: str = "train", index: int = 0,
                          score_threshold: float = 0.3, device: str = "cpu") -> Path:
    """``plot_segments`` of lane-segment checkpoint ``ckpt`` on frame ``index`` of ``split``: its
    predictions over that frame's GT, and the front camera (the model's input image, denormalised)."""
    import torch

    from hgeo.data.dataset import IMAGENET_MEAN, IMAGENET_STD
    from hgeo.train.checkpoint import load_model
    from hgeo.train.factory import build_dataset, collate_fn
    from hgeo.train.segment_submission import to_segment_submission

    model, cfg, state = load_model(ckpt, device)
    ds = build_dataset(cfg, data_root, split)
    sample = ds[index]
    batch = collate_fn(cfg.model)([sample]).to(device)
    with torch.no_grad():
        pred = to_segment_submission(model(batch), batch)[tuple(sample["token"])]["predictions"]
    ann, _ = ds.annotation(index)
    image = sample["images"][0].permute(1, 2, 0).numpy()
    if cfg.data.normalize:
        image = image * IMAGENET_STD + IMAGENET_MEAN
    return plot_segments(path, pred, ann, image, sample["intrinsics"][0].numpy(), sample["ego_SE3_cam"][0].numpy(),
                         score_threshold=score_threshold,
                         title=f"{'/'.join(sample['token'])}, step {state['step']}: predicted (colour) over GT (grey)")
