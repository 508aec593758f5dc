"""The perspective maps of ``prior.source = "learned"``: a segmenter run on a frame's camera images.

Where the ``gt`` / ``noisy`` priors read ``semantic/``, this reads only what a real release has:
the frame JSON (camera list, calibration, ``image_path``) and the images. The maps come at the
segmenter's input size, and K is scaled from each image's size on disk to it, so
``hgeo.data.ipm.ipm`` warps them exactly as it warps the rendered labels.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hgeo.segmenter.data import read_image
from hgeo.segmenter.predict import Segmenter


def learned_perspective(root: Path, token: tuple[str, str, str], meta: dict, cams, segmenter: str,
                        classes: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Segmenter maps of one frame.

    Args:
        root: dataset folder.
        token: ``(split, segment, timestamp)`` of the frame.
        meta: its frame JSON.
        cams: camera names, in the order wanted.
        segmenter: path of the segmenter checkpoint (``prior.segmenter``).
        classes: the prior categories wanted, in channel order (``prior.classes``).

    Returns:
        ``(maps, K, ego_SE3_cam)``: maps (N, C, h, w) float32 one-hot, ``(w, h)`` the segmenter's
        input size; K (N, 3, 3) scaled to that size; ego_SE3_cam (N, 4, 4).
    """
    seg = Segmenter.load(segmenter)
    source = Path(root) / token[0] / token[1] / "info" / f"{token[2]}.json"
    images, Ks, Ts = [], [], []
    w, h = seg.size
    for cam in cams:
        c = meta["sensor"][cam]
        img = read_image(root, meta, cam, source)
        h0, w0 = img.shape[:2]
        images.append(img)
        Ks.append(np.diag([w / w0, h / h0, 1.0]) @ np.asarray(c["intrinsic"]["K"], np.float64))
        T = np.eye(4)
        T[:3, :3] = np.asarray(c["extrinsic"]["rotation"], np.float64)
        T[:3, 3] = np.asarray(c["extrinsic"]["translation"], np.float64)
        Ts.append(T)
    return seg.prior_maps(images, classes), np.stack(Ks), np.stack(Ts)


__all__ = ["learned_perspective"]
