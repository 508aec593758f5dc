"""One segment, end to end: build the network, drive it, then per frame annotate, render and write.

Runs in a worker process or a Ray task (`simdata.executors`). The segment is assembled in a fresh
hidden folder next to its final place and renamed into place when complete, so running it twice
(a retried Ray task) gives the same bytes, and a killed worker leaves only a hidden folder behind.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import sys
from pathlib import Path

import numpy as np

from simdata import config as scene_config
from simdata import layout, writer
from simdata.bev_raster import rasterize, rasterize_world, world_footprints, write_bev
from simdata.drive import drive
from simdata.files import atomic_write_json, make_temp_dir, signals_held, to_jsonable
from simdata.frame import annotate
from simdata.job import (
    BASE_TIMESTAMP_US,
    SEGMENT_SPACING_US,
    GenerateError,
    GenerateJob,
    segment_id,
    segment_seed,
)
from simdata.manifest import file_checksums, still_valid, versions
from simdata.network import build_network
from simdata.rig import subset_rig_name
from simdata.roadmap import extract_roadmap
from simdata.sdmap import write_sdmap

#: the segment seed's sub-stream for the rig jitter (independent of the network, drive and look)
RIG_STREAM = 1
#: the sub-stream of the written calibration's error (``[rig] calibration_*``)
CALIBRATION_STREAM = 2
CALIBRATION_KEYS = ("calibration_yaw_deg", "calibration_pitch_deg", "calibration_lever_arm_m")


def segment_inputs(job: GenerateJob, cfg, index: int):
    """(segment id, seed, sampled parameters, the input part of its record) of segment ``index``."""
    seg_id = segment_id(index)
    seed = segment_seed(job.seed, job.split, index)
    params = scene_config.sample_segment(cfg, np.random.default_rng(seed))
    expected = json.loads(json.dumps(to_jsonable({
        "segment_id": seg_id, "seed": seed, "frames_requested": job.frames, "params": params.to_dict(),
        "rendered": bool(job.render and cfg.render.enabled), "render": cfg.render.record(),
        "generator": versions().get("hgeo-sim", "")})))
    rig = subset_rig_name(job.subset, cfg.rig.cameras)
    if rig != "nuscenes":  # recorded so that --resume under another rig rebuilds the segment
        expected["rig"] = rig
    calibration = {k: getattr(cfg.rig, k) for k in CALIBRATION_KEYS if getattr(cfg.rig, k)}
    if calibration:  # likewise for a written calibration error
        expected["calibration_error"] = calibration
    return seg_id, seed, params, expected


def _peak_rss_mib() -> float:
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux, bytes on macOS
    return peak / (1024 * 1024) if sys.platform == "darwin" else peak / 1024


def _current_rss_mib() -> float | None:
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return pages * os.sysconf("SC_PAGE_SIZE") / (1024 * 1024)


def drive_segment(job: GenerateJob, cfg, params, seed: int, index: int, sumo_dir: Path):
    """The network, road map and ego frames (SUMO) of segment ``index`` (``params``, ``seed``:
    `segment_inputs`), as `simdata generate` builds them: the preset's lane-instance rule, frame rate,
    ego start and speed factor. Also what the render benchmarks drive.

    Returns:
        (the SUMO network file in ``sumo_dir``, the `RoadMap`, the ego frames).
    """
    net_path = build_network(params, sumo_dir)
    roadmap = extract_roadmap(net_path, lane_instances=cfg.annotation.lane_instances)
    ego_frames = drive(
        net_path, seed=seed, n_frames=job.frames, hz=cfg.frames.hz,
        n_vehicles=params.traffic.vehicles, ego_speed_factor=params.traffic.ego_speed_factor,
        ego_start=params.traffic.ego_start,
        base_timestamp_us=BASE_TIMESTAMP_US + index * SEGMENT_SPACING_US, workdir=sumo_dir,
    )
    if not ego_frames:
        raise GenerateError(f"segment {segment_id(index)}: the ego drive produced no frames ({net_path.name})")
    return net_path, roadmap, ego_frames


def segment_rig(job: GenerateJob, cfg, seed: int):
    """The camera rig of a segment (seed ``seed``) at the preset's ``rig.image_size``: the cameras of
    ``job.subset`` (else the preset's), jittered per segment when the preset asks (the seed's
    `RIG_STREAM`)."""
    return cfg.rig.make_rig(np.random.default_rng([seed, RIG_STREAM]),
                            cameras=subset_rig_name(job.subset, cfg.rig.cameras))


def segment_renderer(job: GenerateJob, cfg, net_path: Path, roadmap, rig, seed: int, *, look=None,
                     threads: int | None = None, variant: str | None = None):
    """The seeded world and the renderer of a driven segment (`drive_segment`, `segment_rig`), as
    `simdata generate` renders it: ``cfg.render``'s samples, depth and scale, the preset's look sampled
    with the segment seed. Also what the render benchmarks time. Imports Mitsuba.

    Args:
        look: an ``AppearanceConfig`` in place of the preset's ``[appearance]``
            (``simdata.config.load_look(name)``; ``load_look("plain")`` for the plain look).
        threads: drjit threads (default ``job.render_threads``).
        variant: the Mitsuba variant (default: ``llvm_ad_rgb``, else ``scalar_rgb``).

    Returns:
        a ``SegmentRenderer`` (its ``world``, its ``renderer`` and the rig at the rendered size, ``rig``).
    """
    from simdata.render.segment_renderer import SegmentRenderer

    return SegmentRenderer(net_path, roadmap, rig, cfg.render, seed=seed,
                           threads=job.render_threads if threads is None else threads,
                           appearance=cfg.appearance if look is None else look, variant=variant)


def _start_renderer(job: GenerateJob, cfg, net_path: Path, roadmap, rig, seed: int):
    """(renderer or None, the rig at the rendered size, the BEV raster's marking footprints or None)."""
    if not (job.render and cfg.render.enabled):
        return None, rig, None
    renderer = segment_renderer(job, cfg, net_path, roadmap, rig, seed)
    # the rig at the rendered size: boxes and K must match the images; the footprints are built once
    return renderer, renderer.rig, world_footprints(renderer.world)


def _write_frame(seg_dir: Path, job: GenerateJob, seg_id: str, ego, roadmap, rig, renderer, footprints,
                 written=None) -> None:
    """Render (images written on a background thread), annotate and write one frame.

    ``written``: the rig whose calibration goes into the frame JSON (default ``rig``, the rendered one).
    """
    visibility = None
    if renderer is not None:
        renderer.write_async(seg_dir, ego.timestamp, renderer.render_frame(ego))
        visibility = renderer.te_visibility(ego, rig.front.name)  # occluded traffic elements are dropped
    ann = annotate(roadmap, ego, rig, visibility=visibility)
    sensor = (written or rig).sensor_block(lambda cam, ts=ego.timestamp: layout.image_path(job.split, seg_id, ts, cam))
    for cam, effects in (renderer.camera_metadata() if renderer is not None else {}).items():
        sensor[cam]["camera_effects"] = effects  # a varied look's exposure, white balance, noise, ...
    # the BEV road-structure raster: the rendered marking geometry when rendering, else the annotation
    raster = (rasterize_world(footprints, ego.world_SE3_ego) if renderer is not None
              else rasterize(ann.lanesegment))
    write_bev(seg_dir, ego.timestamp, raster)
    for path, block in zip(layout.info_paths(seg_dir, ego.timestamp), (ann.centerline, ann.lanesegment)):
        record = writer.frame_record(segment_id=seg_id, timestamp=ego.timestamp, sensor=sensor,
                                     world_SE3_ego=ego.world_SE3_ego, annotation=block)
        atomic_write_json(path, record)


def build_segment(job: GenerateJob, index: int, previous: dict | None = None) -> tuple[dict, dict]:
    """Build segment ``index`` into ``out/split/<id>`` (atomically).

    Args:
        previous: the segment's record in the manifest (``--resume``); when its inputs are the
            same and every file still matches its checksum, the segment is reused as it is.

    Returns:
        (manifest record with the checksum of every file, run info: reused, pid, peak RSS in MiB)
    """
    cfg = scene_config.load_scene(job.scene, job.sets)
    seg_id, seed, params, expected = segment_inputs(job, cfg, index)
    split_dir = job.out / job.split
    final = layout.segment_dir(job.out, job.split, seg_id)
    if previous is not None and still_valid(final, previous, expected):
        return previous, {"reused": True, "pid": os.getpid(), "rss_mib": _peak_rss_mib()}
    split_dir.mkdir(parents=True, exist_ok=True)
    tmp = None
    try:
        with signals_held():  # an interrupt right after the folder is made still finds it to remove
            tmp = make_temp_dir(split_dir, prefix=f".{seg_id}.")  # the umask's mode, not mkdtemp's 0700
        sumo_dir = layout.sumo_dir(tmp)
        sumo_dir.mkdir()
        net_path, roadmap, ego_frames = drive_segment(job, cfg, params, seed, index, sumo_dir)
        rig = segment_rig(job, cfg, seed)
        write_sdmap(tmp, net_path)  # the release's sdmap.json, from the SUMO network
        renderer, rig, footprints = _start_renderer(job, cfg, net_path, roadmap, rig, seed)
        written = cfg.rig.written_rig(rig, np.random.default_rng([seed, CALIBRATION_STREAM]))
        rss = []  # RSS after the first and the last frame: the check that memory does not grow with frames
        for frames, ego in enumerate(ego_frames, 1):  # nothing per frame is kept
            _write_frame(tmp, job, seg_id, ego, roadmap, rig, renderer, footprints, written)
            if frames == 1 or frames == len(ego_frames):
                rss.append(_current_rss_mib())
        if renderer is not None:
            renderer.flush()  # every image on disk before the segment is checksummed and renamed
            renderer.close()
        frames = len(ego_frames)
        atomic_write_json(layout.segment_record_path(tmp), {**expected, "frames": frames}, indent=1)
        record = {**expected, "frames": frames, "files": file_checksums(tmp)}
        if final.exists() or final.is_symlink():
            shutil.rmtree(final)
        tmp.rename(final)
    except Exception as exc:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        raise GenerateError(f"segment {seg_id} ({params.family}, seed {seed}): "
                            f"{type(exc).__name__}: {exc}") from exc
    except BaseException:  # an interrupt: clean up, let it through unchanged
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        raise
    return record, {"reused": False, "pid": os.getpid(), "rss_mib": _peak_rss_mib(),
                    "rss_first_last_frame_mib": (rss[0], rss[-1])}
