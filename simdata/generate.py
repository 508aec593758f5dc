"""`simdata generate`: scene preset -> SUMO network -> drive -> OpenLane-V2 frames on disk.

One segment is one drive through one freshly built network. Segments are independent: each has
its own seed, derived from (run seed, split, segment index) and nothing else, so the bytes written
do not depend on the number of workers or on the order in which segments finish.

A segment is assembled in a hidden temporary folder next to its final place and renamed into
place when it is complete, so an error or an interrupt never leaves a half-written segment; with
``resume`` a rerun keeps the segments that were finished (same inputs, same bytes).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import platform
import shutil
import tempfile
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from importlib import metadata
from multiprocessing import get_context
from pathlib import Path

import numpy as np
from tqdm import tqdm

from simdata import config as scene_config
from simdata import writer
from simdata.drive import drive
from simdata.frame import annotate
from simdata.network import build_network
from simdata.rig import Rig
from simdata.roadmap import extract_roadmap

SPLITS = ("train", "val", "test")
BACKENDS = ("process", "ray")
#: first timestamp of segment 0, microseconds (2020-09-13); segments are 1000 s apart
BASE_TIMESTAMP_US = 1_600_000_000_000_000
SEGMENT_SPACING_US = 1_000_000_000
#: per-segment record (inputs and frame count), written last before the segment is renamed into place
SEGMENT_RECORD = "segment.json"


class GenerateError(RuntimeError):
    """A segment could not be generated; the message names the segment and the cause."""


@dataclass(frozen=True)
class GenerateJob:
    """One `simdata generate` run.

    Attributes:
        scene: a preset name (``scenes/<name>.toml``) or the path of a preset file.
        out: output root (OpenLane-V2 ``DATA`` folder).
        split: train, val or test.
        frames: frames per segment; ``None`` takes the preset's ``frames.count``.
        segments: number of segments.
        seed: run seed.
        workers: worker processes (1 = one worker process; the result does not depend on it).
        render: render camera images when the preset's ``render.enabled`` is on (``--no-render``
            turns it off).
        subset: subset name in the data_dict / collection file names.
        resume: keep segments already on disk that were made from the same inputs (after an
            interrupt or crash) instead of generating them again.
        backend: ``process`` (``workers`` local processes) or ``ray`` (one Ray task per segment).
        ray_address: Ray cluster to join (``auto``, ``ray://host:port``); None starts a local Ray.
    """

    scene: str
    out: Path
    split: str
    frames: int | None
    segments: int
    seed: int
    workers: int = 1
    render: bool = True
    subset: str = writer.DEFAULT_SUBSET
    resume: bool = False
    backend: str = "process"
    ray_address: str | None = None

    @property
    def render_threads(self) -> int:
        """drjit threads per worker: the machine's cores shared among the workers (1 per Ray task)."""
        return 1 if self.backend == "ray" else max(1, (os.cpu_count() or 1) // self.workers)

    def __post_init__(self):
        if self.backend not in BACKENDS:
            raise ValueError(f"--backend: expected one of {BACKENDS}, got {self.backend!r}")
        if self.split not in SPLITS:
            raise ValueError(f"--split: expected one of {SPLITS}, got {self.split!r}")
        for name in ("frames", "segments", "workers"):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise ValueError(f"--{name}: expected an integer >= 1, got {getattr(self, name)}")


def segment_seed(seed: int, split: str, index: int) -> int:
    """A 32-bit seed for one segment, from the run seed, the split and the index only."""
    digest = hashlib.sha256(f"{seed}/{split}/{index}".encode()).digest()
    return int.from_bytes(digest[:4], "little") & 0x7FFFFFFF


def segment_id(index: int) -> str:
    return f"{index:05d}"


def _build_segment(job: GenerateJob, index: int) -> tuple[str, list[str], dict]:
    """Build segment ``index`` into ``out/split/<id>`` (atomically). Runs in a worker process.

    Returns:
        (segment id, frame file names, segment record for the manifest)
    """
    cfg = scene_config.load_scene(job.scene)
    seg_id = segment_id(index)
    seed = segment_seed(job.seed, job.split, index)
    rng = np.random.default_rng(seed)
    params = scene_config.sample_segment(cfg, rng)
    split_dir = job.out / job.split
    final = split_dir / seg_id
    expected = json.loads(json.dumps(writer.to_jsonable({
        "segment_id": seg_id, "seed": seed, "frames_requested": job.frames, "params": params.to_dict(),
        "rendered": bool(job.render and cfg.render.enabled), "render": dataclasses.asdict(cfg.render),
        "generator": _versions().get("hgeo-sim", "")})))
    if job.resume:
        done = _finished_segment(final, expected)
        if done is not None:
            return done
    split_dir.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=split_dir, prefix=f".{seg_id}."))
    try:
        sumo_dir = tmp / "sumo"
        sumo_dir.mkdir()
        net_path = build_network(params, sumo_dir)
        roadmap = extract_roadmap(net_path)
        ego_frames = drive(
            net_path, seed=seed, n_frames=job.frames, hz=cfg.frames.hz,
            n_vehicles=params.traffic.vehicles, ego_speed_factor=params.traffic.ego_speed_factor,
            base_timestamp_us=BASE_TIMESTAMP_US + index * SEGMENT_SPACING_US, workdir=sumo_dir,
        )
        if not ego_frames:
            raise GenerateError(f"segment {seg_id}: the ego drive produced no frames ({net_path.name})")
        width, height = cfg.rig.image_size
        rig = Rig.nuscenes(width=width, height=height)
        renderer = None
        if job.render and cfg.render.enabled:
            from simdata.render.segment import SegmentRenderer  # mitsuba only when rendering

            renderer = SegmentRenderer(net_path, roadmap, rig, cfg.render, threads=job.render_threads)
            rig = renderer.rig  # the rig at the rendered size: boxes and K must match the images
        names = []
        for ego in ego_frames:
            ann = annotate(roadmap, ego, rig)
            sensor = rig.sensor_block(
                lambda cam, ts=ego.timestamp: f"{job.split}/{seg_id}/image/{cam}/{ts}.jpg")
            if renderer is not None:
                renderer.write(tmp, ego.timestamp, renderer.render_frame(ego))
            cl_path, ls_path = writer.info_paths(tmp, ego.timestamp)
            for path, block in ((cl_path, ann.centerline), (ls_path, ann.lanesegment)):
                record = writer.frame_record(segment_id=seg_id, timestamp=ego.timestamp, sensor=sensor,
                                             world_SE3_ego=ego.world_SE3_ego, annotation=block)
                writer.atomic_write_json(path, record)
            names.append(cl_path.name)
        record = {**expected, "frames": len(names)}
        writer.atomic_write_json(tmp / SEGMENT_RECORD, record, indent=1)
        if final.exists():
            shutil.rmtree(final)
        tmp.rename(final)
    except Exception as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise GenerateError(f"segment {seg_id} ({params.family}, seed {seed}): {exc}") from exc
    except BaseException:  # an interrupt: clean up, let it through unchanged
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return seg_id, names, record


def _finished_segment(final: Path, expected: dict) -> tuple[str, list[str], dict] | None:
    """A complete segment already on disk made with the same inputs, or None (for ``--resume``)."""
    try:
        record = json.loads((final / SEGMENT_RECORD).read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if {k: record.get(k) for k in expected} != expected:
        return None
    names = sorted(p.name for p in (final / "info").glob("*[0-9].json"))
    if len(names) != record.get("frames") or any(not writer.info_paths(final, n[:-5])[1].exists() for n in names):
        return None
    return record["segment_id"], names, record


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for dist in ("hgeo-sim", "eclipse-sumo", "sumolib", "libsumo", "numpy", "shapely", "mitsuba", "drjit"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    return out


def _write_manifest(job: GenerateJob, cfg, segments: list[dict]) -> None:
    path = job.out / "manifest.json"
    rendered = bool(job.render and cfg.render.enabled)
    manifest = json.loads(path.read_text()) if path.exists() else {}
    manifest["format"] = "OpenLane-V2 " + writer.JSON_VERSION
    manifest["subset"] = job.subset
    manifest.setdefault("splits", {})[job.split] = {
        "versions": _versions(),
        "scene": job.scene,
        "config": dataclasses.asdict(cfg),
        "seed": job.seed,
        "frames_per_segment": job.frames,
        "rendered": rendered,
        "segments": segments,
    }
    if rendered:
        from simdata.render.world import semantic_classes

        manifest["semantic_classes"] = semantic_classes()
    writer.atomic_write_json(path, manifest, indent=1)


def _run_processes(job: GenerateJob, bar) -> dict[int, tuple]:
    """Segments in ``job.workers`` local processes (spawned: one libsumo and one Mitsuba each)."""
    results = {}
    with ProcessPoolExecutor(max_workers=job.workers, mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(_build_segment, job, i): i for i in range(job.segments)}
        try:
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                bar.update(1)
        except BaseException:
            for f in futures:
                f.cancel()
            raise
    return results


def _run_ray(job: GenerateJob, bar) -> dict[int, tuple]:
    """Segments as Ray tasks (one CPU each), locally or on the cluster at ``job.ray_address``.

    Every node writes into ``job.out``, so on a cluster it must be a shared file system.
    """
    import ray

    if not ray.is_initialized():
        ray.init(address=job.ray_address, include_dashboard=False, log_to_driver=False)
    task = ray.remote(num_cpus=1, max_retries=0)(_build_segment)
    pending = {task.remote(job, i): i for i in range(job.segments)}
    results = {}
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            index = pending.pop(done[0])
            try:
                results[index] = ray.get(done[0])
            except ray.exceptions.RayTaskError as exc:
                raise GenerateError(str(exc.cause) if exc.cause is not None else str(exc)) from None
            bar.update(1)
    except BaseException:
        for ref in pending:
            ray.cancel(ref)
        raise
    return results


def generate(job: GenerateJob, progress: bool = True) -> dict:
    """Run a whole job; returns the split's data_dict entry ``{segment_id: [frame files]}``."""
    cfg = scene_config.load_scene(job.scene)  # fail fast on a bad preset, before any work
    if job.frames is None:
        job = dataclasses.replace(job, frames=cfg.frames.count)
    created = [p for p in (job.out, job.out / job.split) if not p.exists()]
    job.out.mkdir(parents=True, exist_ok=True)
    bar = tqdm(total=job.segments, desc=f"{job.split} segments", unit="seg", disable=not progress)
    try:
        results = _run_ray(job, bar) if job.backend == "ray" else _run_processes(job, bar)
    except BaseException:
        for folder in reversed(created):  # a run that wrote nothing leaves no empty folders behind
            if folder.is_dir() and not any(folder.iterdir()):
                folder.rmdir()
        raise
    finally:
        bar.close()
    ordered = [results[i] for i in range(job.segments)]
    segments = {seg: names for seg, names, _ in ordered}
    writer.update_data_dict(job.out, job.split, segments, job.subset)
    writer.collect(job.out, job.split, job.subset)
    _write_manifest(job, cfg, [rec for _, _, rec in ordered])
    return segments
