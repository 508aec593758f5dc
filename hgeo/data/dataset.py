"""``OpenLaneDataset``: OpenLane-V2 frames as torch samples, from a dataset ``simdata generate``
wrote or from the official release (``info/*.json``, images and the ``data_dict_*`` files only).

The frames come from the ``data_dict_{subset}`` index present (``hgeo.dataformat.read_index``;
``cfg.subset`` picks one where several are), the N cameras from ``cfg.cameras`` or else the first
frame JSON's ``sensor`` table, front camera first (``hgeo.dataformat.frame_cameras``): six for
subset_B, seven for subset_A. A sample is a dict (``hgeo.data.collate`` turns a list of them into a
``Batch``):

- ``images (N, 3, H, W)`` float32, resized to ``cfg.image_size``, ImageNet-normalised;
  ``intrinsics (N, 3, 3)`` scaled to that size; ``ego_SE3_cam (N, 4, 4)``;
- ``prior_cams (N, C, Hb, Wb)``: the perspective road maps (``cfg.prior.source``) of the semantic
  images at their on-disk resolution, warped by ``hgeo.data.ipm.ipm`` with the on-disk K, one warp per
  camera (masked beyond the IPM range), and ``prior_bev (C, Hb, Wb)`` their sum over the cameras
  (``hgeo.data.ipm.fuse_cameras``): a dropped view (``hgeo.data.batch.drop_views``) takes its share of
  the prior with it. Cached in ``{split}/{seg}/prior/{ts}.npz`` by ``hgeo prior`` and read back when
  the cache key matches (``prior/{key}/{ts}.npz``, which ``hgeo experiment prepare`` writes per prior
  config, before ``prior/{ts}.npz``). ``cfg.prior.control`` replaces them (``zero``) or takes another frame's
  (``shuffle``: a seeded derangement of the split's frames) for the prior-control ablation;
- ``lanes (n, 11, 3)`` (201-point JSON centerlines ``[::20]``), ``te_boxes (t, 4)`` normalised
  cxcywh of the original CAM_FRONT image, ``te_labels (t,)`` attributes, ``topology_ll (n, n)``,
  ``topology_lt (n, t)``; ``token (split, segment, timestamp)``; ``image_hw`` of the original CAM_FRONT.

"CAM_FRONT" is the front camera (``ring_front_center`` in subset_A, which is portrait). The ``gt``
and ``noisy`` priors read ``semantic/`` and ``manifest.json``'s class table, which only a rendered
dataset has; ``learned`` and ``none`` need neither.
"""

from __future__ import annotations

import hashlib
import json
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from hgeo.data.config import DataConfig
from hgeo.data.ipm import foot_channels, fuse_cameras, ipm
from hgeo.data.priors import perspective_maps
from hgeo.dataformat import DatasetError, frame_cameras, prior_path, read_index, segment_dir, semantic_classes
from hgeo.segmenter.checkpoint import SegCheckpointError, checkpoint_sha256
from hgeo.segmenter.prior import learned_perspective
from simdata.safe_paths import inside

IMAGENET_MEAN = np.array([0.485, 0.456, 0.406], np.float32)
IMAGENET_STD = np.array([0.229, 0.224, 0.225], np.float32)
LANE_STRIDE = 20  # 201 points -> 11


@lru_cache(maxsize=8)
def _manifest_classes(root: str) -> dict[str, int] | None:
    return semantic_classes(root)


def with_dataset_cameras(cfg, root: str | Path, split: str = "train"):
    """The run config ``cfg`` (``hgeo.train.config.Config``) with ``data.cameras`` set to the cameras of
    ``split``'s first frame JSON when it lists none, and ``model.num_cams`` to their number, so that a
    run's stored config says which cameras it was trained on, in which order.

    Raises:
        DatasetError: the dataset cannot be read, or ``model.num_cams`` is set to another count
            than the frames have; one line naming the file and the key.
    """
    from dataclasses import replace

    if cfg.data.cameras:
        return cfg
    ds = OpenLaneDataset(root, split, cfg.data, with_images=False)
    if not ds.cameras:
        return cfg
    if cfg.model.num_cams is not None and cfg.model.num_cams != len(ds.cameras):
        raise DatasetError(f"model.num_cams = {cfg.model.num_cams} in {cfg.source}, but the frames of {root} have "
                           f"{len(ds.cameras)} cameras ({', '.join(ds.cameras)}; {ds.info_path(0)}): remove "
                           "model.num_cams, or list the cameras to use in data.cameras")
    data = replace(cfg.data, cameras=ds.cameras)
    return replace(cfg, data=data, model=replace(cfg.model, num_cams=None).resolved(data))


def prior_cache_key(cfg: DataConfig) -> str:
    """A short hash of everything the cached ``prior_bev`` depends on."""
    p = cfg.prior
    blob = json.dumps([p.source, list(p.classes), p.target_miou, p.seed, list(cfg.bev_size),
                       list(cfg.bev_range), list(cfg.ipm_range), cfg.z0, cfg.ipm_supersample, list(cfg.ipm_foot_classes),
                       cfg.ipm_foot_radius, 3] + (_segmenter_hash(p) if p.source == "learned" else []),
                      sort_keys=True)
    return hashlib.sha1(blob.encode()).hexdigest()[:16]


def _segmenter_hash(prior) -> list[str]:
    """``[sha256]`` of the learned prior's segmenter checkpoint (part of the cache key)."""
    try:
        return [checkpoint_sha256(prior.segmenter)]
    except OSError:
        raise SegCheckpointError(f"prior.segmenter: no segmenter checkpoint at {prior.segmenter}") from None


def _common_size(sems: list[np.ndarray], Ks: list[np.ndarray]) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Label images of one size (the most common one; nearest-neighbour), each K scaled with its image:
    subset_A's portrait front camera beside landscape ones."""
    from collections import Counter

    shapes = Counter(s.shape for s in sems)
    if len(shapes) <= 1:
        return sems, Ks
    h, w = shapes.most_common(1)[0][0]
    out_s, out_k = [], []
    for sem, K in zip(sems, Ks):
        if sem.shape != (h, w):
            K = np.diag([w / sem.shape[1], h / sem.shape[0], 1.0]) @ K
            sem = cv2.resize(sem, (w, h), interpolation=cv2.INTER_NEAREST)
        out_s.append(sem)
        out_k.append(K)
    return out_s, out_k


def prior_cache_path(root: Path, split: str, seg: str, ts: str, key: str = "") -> Path:
    """``{split}/{seg}/prior/{ts}.npz`` (``hgeo prior``'s one file per frame) or, with ``key``
    (``prior_cache_key``), ``{split}/{seg}/prior/{key}/{ts}.npz`` (``hgeo experiment prepare``: one file
    per frame and prior config, so that the priors of several configs coexist)."""
    return prior_path(segment_dir(root, split, seg), ts, key)


def _from_cache(path: Path, key: str, read):
    """``read(npz)`` of the cache file ``path`` when it exists, reads and was written for ``key``; else None."""
    if not path.exists():
        return None
    try:
        with np.load(path) as z:
            return read(z) if str(z["key"]) == key and "prior_cams" in z else None
    except (OSError, KeyError, ValueError, EOFError):
        return None


def read_prior_cache(path: Path, key: str) -> np.ndarray | None:
    """``prior_cams`` (float32) of the cache file ``path`` when it exists, reads and holds ``key``; else None."""
    return _from_cache(path, key, lambda z: z["prior_cams"].astype(np.float32))


def prior_cache_valid(path: Path, key: str) -> bool:
    """Whether the cache file ``path`` exists, reads and was written for the cache key ``key``
    (without decompressing the maps)."""
    return _from_cache(path, key, lambda z: True) is not None


def ego_SE3_cam_of(cam: dict) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.asarray(cam["extrinsic"]["rotation"], np.float64)
    T[:3, 3] = np.asarray(cam["extrinsic"]["translation"], np.float64)
    return T


class OpenLaneDataset(Dataset):
    """Frames of one split of an OpenLane-V2 layout dataset.

    Args:
        root: dataset folder (holds ``data_dict_{subset}.json`` or ``data_dict_{subset}_{split}.pkl``).
        split: ``train`` / ``val`` / ``test``.
        cfg: what to produce (``DataConfig``).
        subset: data_dict subset name; None: ``cfg.subset`` (``""``: the one subset present).
        with_images: False skips image decoding (``images`` becomes an empty (N, 3, 0, 0) tensor;
            used by ``hgeo prior``).

    Attributes:
        subset: the subset read.  cameras: the N camera names, in sample order, front camera first.

    Raises:
        DatasetError: (a ``ValueError``) no index, the split missing, a first frame without cameras;
            one line naming the file.
    """

    def __init__(self, root: str | Path, split: str, cfg: DataConfig | None = None, subset: str | None = None,
                 with_images: bool = True):
        self.root, self.split, self.cfg = Path(root), split, cfg or DataConfig()
        index = read_index(self.root, self.cfg.subset if subset is None else subset)
        self.subset = index.subset
        self.tokens: list[tuple[str, str, str]] = [
            (split, seg, Path(str(f)).stem) for seg, frames in sorted(index.split(split).items())
            for f in sorted(frames)]
        self.with_images = with_images
        self.semantic_classes = _manifest_classes(str(self.root))
        self._strengths: dict = {}  # the noisy prior's strength per frame (hgeo.data.priors.perspective_maps)
        self.cameras: tuple[str, ...] = self.cfg.cameras or (
            frame_cameras(self.info(0), self.info_path(0)) if self.tokens else ())

    def __len__(self) -> int:
        return len(self.tokens)

    def info_path(self, idx: int) -> Path:
        split, seg, ts = self.tokens[idx]
        return self.root / split / seg / "info" / f"{ts}.json"

    def info(self, idx: int) -> dict:
        path = self.info_path(idx)
        try:
            return json.loads(path.read_text())
        except ValueError as e:
            raise DatasetError(f"cannot read {path}: {' '.join(str(e).split())}") from None

    def sensor(self, idx: int, meta: dict, cam: str) -> dict:
        """``meta["sensor"][cam]``; ``DatasetError`` naming the frame JSON when the camera is not there."""
        try:
            return meta["sensor"][cam]
        except (KeyError, TypeError):
            have = ", ".join(meta.get("sensor") or ()) if isinstance(meta, dict) else ""
            raise DatasetError(f"{self.info_path(idx)}: key sensor.{cam} missing (the cameras are "
                               f"{', '.join(self.cameras)}: data.cameras or the first frame's; this frame has "
                               f"{have or 'none'})") from None

    # ------------------------------------------------------------------ prior
    def perspective(self, idx: int, meta: dict | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(maps (N, C, h, w) float32, K (N, 3, 3), ego_SE3_cam (N, 4, 4)) at the semantic images' resolution
        (``learned``: the segmenter's maps of the camera images, at its input size)."""
        meta = meta or self.info(idx)
        if self.cfg.prior.source == "learned":  # a segmenter on the camera images: no semantic/ needed
            for cam in self.cameras:
                self.sensor(idx, meta, cam)
            return learned_perspective(self.root, self.tokens[idx], meta, self.cameras, self.cfg.prior.segmenter,
                                       self.cfg.prior.classes)
        split, seg, ts = self.tokens[idx]
        sems, Ks, Ts = [], [], []
        for cam in self.cameras:
            c = self.sensor(idx, meta, cam)
            img_rel = Path(c["image_path"])
            sem_path = self.root / split / seg / "semantic" / cam / f"{ts}.png"
            sem = cv2.imread(str(sem_path), cv2.IMREAD_UNCHANGED)
            if sem is None:
                raise FileNotFoundError(f"{sem_path} missing: prior.source={self.cfg.prior.source!r} needs the "
                                        f"rendered semantic images (or set prior.source = 'none'); image {img_rel}")
            if sem.ndim == 3:
                sem = sem[..., 0]
            K = np.asarray(c["intrinsic"]["K"], np.float64)
            h0 = 2.0 * K[1, 2]  # image on disk; the semantic PNG may differ in size
            if abs(sem.shape[0] - h0) > 1.5:
                s = sem.shape[0] / h0
                K = np.diag([s, s, 1.0]) @ K
            sems.append(sem)
            Ks.append(K)
            Ts.append(ego_SE3_cam_of(c))
        sems, Ks = _common_size(sems, Ks)
        if self.semantic_classes is None:
            raise DatasetError(f"{self.root / 'manifest.json'}: no semantic_classes table (or no manifest at all): "
                               f"prior.source = {self.cfg.prior.source!r} needs it and the rendered semantic/ "
                               "images, which only a dataset `simdata generate` rendered has (use "
                               "prior.source = 'learned' or 'none')")
        maps = perspective_maps(sems, self.cfg.prior, self.semantic_classes, (split, seg, ts), self._strengths)
        return maps, np.stack(Ks), np.stack(Ts)

    def compute_prior_cams(self, idx: int, meta: dict | None = None) -> torch.Tensor:
        """``prior_cams (N, C, Hb, Wb)``: one IPM warp per camera, computed from the semantic images (no cache)."""
        C = len(self.cfg.prior.classes)
        if self.cfg.prior.source == "none":
            return torch.zeros(len(self.cameras), C, *self.cfg.bev_size)
        maps, K, T = self.perspective(idx, meta)
        return ipm(torch.from_numpy(maps), torch.from_numpy(K).float(), torch.from_numpy(T).float(), self.cfg,
                   fuse=False, foot=foot_channels(self.cfg, maps.shape[1]))

    def compute_prior(self, idx: int, meta: dict | None = None) -> torch.Tensor:
        """``prior_bev (C, Hb, Wb)`` computed from the semantic images (no cache): the per-camera warps summed."""
        return fuse_cameras(self.compute_prior_cams(idx, meta))

    def prior_views(self, idx: int, meta: dict | None = None) -> torch.Tensor:
        """``prior_cams (N, C, Hb, Wb)``, from the cache when it exists and its key matches (the keyed file
        ``prior/{key}/{ts}.npz`` first, then ``prior/{ts}.npz``), else computed."""
        if self.cfg.prior.cache and self.cfg.prior.source != "none":
            key = prior_cache_key(self.cfg)
            token = self.tokens[idx]
            for p in (prior_cache_path(self.root, *token, key), prior_cache_path(self.root, *token)):
                cams = read_prior_cache(p, key)
                if cams is not None:
                    return torch.from_numpy(cams)
        return self.compute_prior_cams(idx, meta)

    def uncached_priors(self) -> int:
        """How many frames compute their prior on every load: all of them when ``prior.cache`` is off,
        else those without a cache file for this config (``prior_views``); 0 for ``prior.source = "none"``."""
        if self.cfg.prior.source == "none":
            return 0
        if not self.cfg.prior.cache:
            return len(self.tokens)
        key = prior_cache_key(self.cfg)
        return sum(not any(prior_cache_valid(p, key) for p in (prior_cache_path(self.root, *t, key),
                                                                 prior_cache_path(self.root, *t)))
                   for t in self.tokens)

    def prior(self, idx: int, meta: dict | None = None) -> torch.Tensor:
        """``prior_bev (C, Hb, Wb)``: ``prior_views`` summed over the cameras."""
        return fuse_cameras(self.prior_views(idx, meta))

    def control_index(self, idx: int) -> int:
        """The frame whose prior sample ``idx`` carries under ``prior.control = "shuffle"``: a seeded
        derangement of the split (never ``idx`` itself when the split has two frames or more)."""
        n = len(self.tokens)
        perm = torch.randperm(n, generator=torch.Generator().manual_seed(self.cfg.prior.seed)).tolist()
        return perm[(perm.index(idx) + 1) % n]

    def _controlled_prior(self, idx: int, meta: dict) -> torch.Tensor:
        control = self.cfg.prior.control
        if control == "zero":
            return torch.zeros(len(self.cameras), len(self.cfg.prior.classes), *self.cfg.bev_size)
        if control == "shuffle":
            j = self.control_index(idx)
            return self.prior_views(j, None if j != idx else meta)
        return self.prior_views(idx, meta)

    # ------------------------------------------------------------------ sample
    def __getitem__(self, idx: int) -> dict:
        split, seg, ts = self.tokens[idx]
        meta = self.info(idx)
        W, H = self.cfg.image_size
        images, Ks, Ts = [], [], []
        hw0 = None
        for cam in self.cameras:
            c = self.sensor(idx, meta, cam)
            K = np.asarray(c["intrinsic"]["K"], np.float64)
            if self.with_images:
                path = inside(self.root, c["image_path"], f"sensor.{cam}.image_path",
                              self.root / split / seg / "info" / f"{ts}.json")
                img = cv2.imread(str(path), cv2.IMREAD_COLOR)
                if img is None:
                    raise FileNotFoundError(f"{path} missing or unreadable")
                h0, w0 = img.shape[:2]
                img = cv2.cvtColor(cv2.resize(img, (W, H), interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB)
                img = img.astype(np.float32) / 255.0
                if self.cfg.normalize:
                    img = (img - IMAGENET_MEAN) / IMAGENET_STD
                images.append(img.transpose(2, 0, 1))
            else:
                h0, w0 = round(2 * K[1, 2]), round(2 * K[0, 2])
            if cam == self.cameras[0]:  # the front camera: traffic-element boxes are in its pixels
                hw0 = (h0, w0)
            S = np.diag([W / w0, H / h0, 1.0])
            Ks.append(S @ K)
            Ts.append(ego_SE3_cam_of(c))
        ann = meta.get("annotation") or {}
        lanes = [np.asarray(l["points"], np.float32)[::LANE_STRIDE] for l in ann.get("lane_centerline", [])]
        lanes = lanes[: self.cfg.max_lanes]
        n = len(lanes)
        tes = ann.get("traffic_element", [])[: self.cfg.max_te]
        t = len(tes)
        boxes = np.zeros((t, 4), np.float32)
        for k, te in enumerate(tes):
            (x1, y1), (x2, y2) = np.asarray(te["points"], np.float32)
            boxes[k] = [(x1 + x2) / 2 / hw0[1], (y1 + y2) / 2 / hw0[0], abs(x2 - x1) / hw0[1], abs(y2 - y1) / hw0[0]]
        boxes = np.clip(boxes, 0.0, 1.0)
        ll = np.asarray(ann.get("topology_lclc", []), np.float32).reshape(-1, len(ann.get("lane_centerline", [])) or 0)
        lt = np.asarray(ann.get("topology_lcte", []), np.float32).reshape(len(ann.get("lane_centerline", [])), -1) \
            if ann.get("lane_centerline") else np.zeros((0, 0), np.float32)
        ll = ll[:n, :n] if ll.size else np.zeros((n, n), np.float32)
        lt = lt[:n, :t] if lt.size else np.zeros((n, t), np.float32)
        cams = self._controlled_prior(idx, meta)
        return {
            "images": torch.from_numpy(np.stack(images)) if images else torch.zeros(len(self.cameras), 3, 0, 0),
            "intrinsics": torch.from_numpy(np.stack(Ks)).float(),
            "ego_SE3_cam": torch.from_numpy(np.stack(Ts)).float(),
            "prior_cams": cams,
            "prior_bev": cams.sum(0),
            "lanes": torch.from_numpy(np.stack(lanes)) if lanes else torch.zeros(0, 11, 3),
            "te_boxes": torch.from_numpy(boxes),
            "te_labels": torch.tensor([int(te["attribute"]) for te in tes], dtype=torch.int64),
            "topology_ll": torch.from_numpy(np.ascontiguousarray(ll)),
            "topology_lt": torch.from_numpy(np.ascontiguousarray(lt)),
            "token": (split, seg, ts),
            "image_hw": hw0,
        }


__all__ = ["IMAGENET_MEAN", "IMAGENET_STD", "OpenLaneDataset", "prior_cache_key", "prior_cache_path",
           "prior_cache_valid", "read_prior_cache", "with_dataset_cameras"]
