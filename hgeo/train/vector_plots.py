"""Vector-map figure: one BEV panel per class (divider, road boundary, pedestrian crossing), the
predicted polylines (at or above a confidence) in colour over the GT elements the scorer reads
(``hgeo.metrics.vectormap.gt_vectors``) in grey. Ego at the origin, x (forward) up, y (left) to the
left. One PNG, written atomically.
"""

from __future__ import annotations

import numpy as np

from hgeo.data.vectors import VECTOR_CLASSES
from simdata.files import atomic_write_figure

TITLES = {"ped_crossing": "pedestrian crossing", "divider": "divider", "boundary": "road boundary"}
COLOURS = {"ped_crossing": "tab:orange", "divider": "tab:blue", "boundary": "tab:green"}


def plot_vectors(path, pred: dict, gt: dict, *, score_threshold: float = 0.3, title: str = "",
                 extent: tuple[float, float] = (51.2, 25.6)) -> None:
    """Write the figure (module docstring).

    Args:
        path: the PNG.
        pred: one frame's ``predictions`` of a ``vectors`` submission.
        gt: ``{class: [(n, 2|3) arrays]}`` (``gt_vectors``).
        score_threshold: predictions below it are not drawn.
        title: the figure's title.
        extent: (x, y) half-ranges of the panels, metres.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    X, Y = extent
    fig, axes = plt.subplots(1, len(VECTOR_CLASSES), figsize=(3.0 * len(VECTOR_CLASSES), 5.6), squeeze=False)
    for ax, name in zip(axes[0], VECTOR_CLASSES, strict=True):
        for line in gt.get(name, []):
            xy = np.asarray(line)[:, :2]
            ax.plot(-xy[:, 1], xy[:, 0], "-", color="0.6", lw=3.0, alpha=0.7, solid_capstyle="round")
        kept = [v for v in pred.get("vectors", []) if v["category"] == name and v["confidence"] >= score_threshold]
        for v in kept:
            xy = np.asarray(v["points"])[:, :2]
            ax.plot(-xy[:, 1], xy[:, 0], "-", color=COLOURS[name], lw=1.2, alpha=min(1.0, 0.3 + float(v["confidence"])))
            ax.plot(-xy[:1, 1], xy[:1, 0], "o", color=COLOURS[name], ms=2.5)
        ax.plot([0], [0], marker=(3, 0, 0), color="k", ms=8)
        ax.set_xlim(-Y, Y)
        ax.set_ylim(-X, X)
        ax.set_aspect("equal")
        ax.set_title(f"{TITLES[name]}: {len(kept)} predicted, {len(gt.get(name, []))} GT", fontsize=9)
        ax.set_xlabel("-y (m)")
        ax.tick_params(labelsize=7)
    axes[0][0].set_ylabel("x (m)")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    atomic_write_figure(path, fig, dpi=110)


__all__ = ["plot_vectors"]
