"""Writing rendered images into a segment folder, each file atomically (temp file + rename).

Layout (next to ``info/``), for a frame ``ts`` and camera ``CAM``:

* ``image/{CAM}/{ts}.jpg``: RGB, JPEG quality ``CameraImages.jpeg_quality`` (default ``JPEG_QUALITY``; OpenCV).
* ``semantic/{CAM}/{ts}.png``: uint8 PNG of ``SemanticClass`` ids (exact).
* ``depth/{CAM}/{ts}.png``: uint16 PNG, camera z in **millimetres** (rounded), ``0`` = no hit
  (sky); depths beyond 65.534 m saturate at ``65535``.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from simdata.files import atomic_write
from simdata.layout import camera_paths, depth_to_png16

JPEG_QUALITY = 90


def encode_image(ext: str, image: np.ndarray, params=()) -> bytes:
    """``image`` encoded by OpenCV as ``ext`` (``.jpg``, ``.png``), the bytes of the file."""
    ok, buf = cv2.imencode(ext, image, list(params))
    if not ok:
        raise RuntimeError(f"OpenCV could not encode a {ext} image of shape {image.shape}")
    return buf.tobytes()


def camera_image_paths(seg_dir: Path, timestamp: int, cam: str) -> dict[str, Path]:
    """{"rgb" | "semantic" | "depth": path} of one camera's images (`simdata.layout.camera_paths`)."""
    return camera_paths(seg_dir, timestamp, cam)


def write_camera_images(seg_dir, timestamp: int, images: dict) -> list[Path]:
    """Write every camera's RGB, semantic and depth image of one frame.

    Args:
        seg_dir: the segment folder (``.../{split}/{segment_id}``).
        timestamp: frame timestamp (microseconds), used as the file stem.
        images: ``{CAM: CameraImages}`` from :meth:`Renderer.render`.

    Returns:
        the files written.
    """
    written = []
    for cam, im in images.items():
        paths = camera_image_paths(seg_dir, timestamp, cam)
        atomic_write(paths["rgb"], encode_image(".jpg", np.ascontiguousarray(im.rgb[..., ::-1]),
                                            (cv2.IMWRITE_JPEG_QUALITY, int(getattr(im, "jpeg_quality", JPEG_QUALITY)))))
        atomic_write(paths["semantic"], encode_image(".png", np.ascontiguousarray(im.semantic, dtype=np.uint8)))
        atomic_write(paths["depth"], encode_image(".png", depth_to_png16(im.depth)))
        written += list(paths.values())
    return written
