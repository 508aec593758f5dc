"""BEV figure: predicted and GT centerlines and lane-lane topology, one PNG per frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hgeo.dataformat import BEV_RANGE
from simdata.files import atomic_write_figure


def _mid(points: np.ndarray) -> np.ndarray:
    return points[len(points) // 2, :2]


def plot_bev(path, pred: dict, gt: dict | None = None, *, score_threshold: float = 0.3,
             topo_threshold: float = 0.5, bev_range=BEV_RANGE, title: str | None = None) -> Path:
    """Write a BEV PNG: x forward (up), y left (left).

    Args:
        pred: one frame's `predictions` (submission format).
        gt: the frame's `annotation` (GT format: `lane_centerline` with `points`, `topology_lclc`).
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4, 7), dpi=100)

    def draw(lanes, topo, color, style, label, conf=None):
        shown = []
        for i, lane in enumerate(lanes):
            if conf is not None and conf[i] < score_threshold:
                continue
            p = np.asarray(lane['points'], dtype=float)
            ax.plot(-p[:, 1], p[:, 0], style, color=color, lw=1.5, label=label if not shown else None)
            ax.annotate('', xy=(-p[-1, 1], p[-1, 0]), xytext=(-p[-2, 1], p[-2, 0]),
                        arrowprops={'arrowstyle': '->', 'color': color, 'lw': 1})
            shown.append(i)
        if topo is not None:
            topo = np.asarray(topo)
            for i in shown:
                for j in shown:
                    if i != j and topo[i, j] >= topo_threshold:
                        a = np.asarray(lanes[i]['points'])[-1]
                        b = np.asarray(lanes[j]['points'])[0]
                        ax.plot([-a[1], -b[1]], [a[0], b[0]], ':', color=color, lw=0.8, alpha=0.7)

    if gt is not None:
        draw(gt.get('lane_centerline', []), gt.get('topology_lclc'), 'tab:green', '-', 'GT')
    lanes = pred.get('lane_centerline', [])
    draw(lanes, pred.get('topology_lclc'), 'tab:red', '--', 'pred', [lane['confidence'] for lane in lanes])
    ax.plot([0], [0], marker='^', color='k', ms=8)
    ax.set_xlim(-bev_range[1], bev_range[1])
    ax.set_ylim(-bev_range[0], bev_range[0])
    ax.set_aspect('equal')
    ax.set_xlabel('-y (m, right)')
    ax.set_ylabel('x (m, forward)')
    if title:
        ax.set_title(title, fontsize=8)
    ax.legend(loc='upper right', fontsize=7)
    fig.tight_layout()
    path = Path(path)
    atomic_write_figure(path, fig)
    return path


def plot_submission(out_dir, submission: dict, gt: dict, limit: int = 8, **kw) -> list[Path]:
    """One PNG per frame (at most `limit`) of a submission against the GT collection."""
    paths = []
    for token, entry in list(submission['results'].items())[:limit]:
        ann = gt[token]['annotation'] if token in gt else None
        name = '_'.join(map(str, token)) + '.png'
        paths.append(plot_bev(Path(out_dir) / name, entry['predictions'], ann, title=str(token), **kw))
    return paths
