"""Mitsuba scene entries of the render world: a mesh part's PLY file and BSDF, the sky and the sun.

A ``MeshPart`` is two-sided diffuse with its ``colour`` unless it carries a ``texture`` (a linear
RGB reflectance image over the part's ``uv``, nearest texel, repeating) or a ``gloss`` (a GGX
``roughplastic`` coat of that roughness over the diffuse base: the wet road). A plain part gives
exactly the original dictionaries (same scene, same bytes).
"""

from __future__ import annotations

import math

import numpy as np


def write_ply(path: str, vertices: np.ndarray, faces: np.ndarray, uv: np.ndarray | None = None) -> None:
    """A binary little-endian PLY of a triangle mesh, with per-vertex ``u, v`` when given.

    Args:
        vertices: (V, 3) positions.
        faces: (F, 3) vertex indices.
        uv: (V, 2) texture coordinates, or None.
    """
    if uv is not None and len(uv) != len(vertices):
        raise ValueError(f"uv must be (V, 2) with V = {len(vertices)}, got {np.shape(uv)}")
    props = "property float x\nproperty float y\nproperty float z\n" + (
        "property float u\nproperty float v\n" if uv is not None else "")
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(vertices)}\n{props}"
              f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n")
    rec = np.zeros(len(faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rec["n"], rec["i"] = 3, faces
    data = vertices if uv is None else np.hstack([vertices, uv])
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(np.ascontiguousarray(data, dtype="<f4").tobytes())
        f.write(rec.tobytes())


def reflectance(mi, part) -> dict:
    """The part's reflectance: a bitmap texture when it has one, else its RGB colour."""
    if part.texture is None:
        return {"type": "rgb", "value": list(part.colour)}
    return {"type": "bitmap", "bitmap": mi.Bitmap(np.ascontiguousarray(part.texture, dtype=np.float32)),
            "raw": True, "filter_type": "nearest", "wrap_mode": "repeat"}  # nearest: ~5 % cheaper per frame


def bsdf(mi, part) -> dict:
    """Two-sided diffuse, or two-sided GGX ``roughplastic`` when the part has a ``gloss``."""
    if part.gloss > 0:
        inner = {"type": "roughplastic", "distribution": "ggx", "alpha": float(part.gloss),
                 "int_ior": 1.33, "diffuse_reflectance": reflectance(mi, part)}
    else:
        inner = {"type": "diffuse", "reflectance": reflectance(mi, part)}
    return {"type": "twosided", "bsdf": inner}


def shape(mi, part, path: str) -> dict:
    """Write the part's PLY to ``path`` and return its Mitsuba shape (without an emitter)."""
    write_ply(path, part.vertices, part.faces, part.uv if part.texture is not None else None)
    return {"type": "ply", "filename": path, "face_normals": True, "bsdf": bsdf(mi, part)}


def emitters(look) -> dict:
    """``{"sky": constant environment, "sun": directional}`` of an ``Appearance``; no sun when its
    irradiance is zero (the varied look's overcast sky: diffuse light only, no hard shadows)."""
    el, az = math.radians(look.sun_elevation_deg), math.radians(look.sun_azimuth_deg)
    sun_dir = [-math.cos(el) * math.cos(az), -math.cos(el) * math.sin(az), -math.sin(el)]
    out = {"sky": {"type": "constant", "radiance": {"type": "rgb", "value": list(look.sky_radiance)}}}
    if any(v > 0 for v in look.sun_irradiance):
        out["sun"] = {"type": "directional", "direction": sun_dir,
                      "irradiance": {"type": "rgb", "value": list(look.sun_irradiance)}}
    return out


__all__ = ["bsdf", "emitters", "reflectance", "shape", "write_ply"]
