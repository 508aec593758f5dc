"""The entry point the pipeline calls once per segment: world + scene built once, then per frame."""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

from simdata.appearance import sample_look
from simdata.config import AppearanceConfig, RenderConfig
from simdata.records import EgoFrame, RoadMap
from simdata.render.io import write_camera_images
from simdata.render.overlay import semantic_palette, write_palette
from simdata.render.renderer import CameraImages, LabelSampling, Renderer
from simdata.render.world import build_world
from simdata.rig import Rig
from simdata.semantics import semantic_classes


def label_sampling(render_cfg: RenderConfig) -> LabelSampling:
    """The renderer's ``LabelSampling`` of ``[render]``'s ``label_*`` keys (class names to ids)."""
    ids = semantic_classes()
    return LabelSampling(samples=render_cfg.label_supersample, coverage=render_cfg.label_coverage,
                         thin=tuple(ids[n] for n in render_cfg.label_thin_classes))


class SegmentRenderer:
    """Renders one segment.

    Args:
        net_path: the segment's SUMO ``.net.xml``.
        roadmap: ``extract_roadmap(net_path)``.
        rig: the full-size rig (``Rig.nuscenes(*cfg.rig.image_size)``).
        render_cfg: ``[render]`` (``spp``, ``max_depth``, ``resolution_scale``, the ``label_*`` keys).
        threads: drjit worker threads (None: drjit's default, all cores).
        seed: the segment seed: appearance (asphalt, marking wear, car paints, sun / sky /
            overcast) and the buildings and trees derive from it alone. None: a fixed default look.
        appearance: the preset's ``[appearance]`` (None or ``look = "plain"``: the plain seeded
            look); sampled with ``seed`` and the rig's camera names (``simdata.appearance.sample_look``).

    Attributes:
        rig: the rig **at the rendered size** (K scaled by ``resolution_scale``). The ``sensor``
            block written next to the images must come from this rig so that K matches them.
        world: the segment's seeded `World` (meshes, lamps, the look).
        renderer: the `Renderer` (the loaded Mitsuba scene).
        variant: the Mitsuba variant in use (``llvm_ad_rgb`` or the ``scalar_rgb`` fallback).
    """

    def __init__(self, net_path, roadmap: RoadMap, rig: Rig, render_cfg: RenderConfig, *,
                 threads: int | None = None, seed: int | None = None, appearance: AppearanceConfig | None = None,
                 variant: str | None = None):
        self.roadmap = roadmap
        look = None
        if appearance is not None and not appearance.plain:
            look = sample_look(appearance, 0 if seed is None else seed, tuple(c.name for c in rig.cameras))
        self.world = build_world(Path(net_path), roadmap, seed=seed, look=look)
        self.renderer = Renderer(self.world, rig, spp=render_cfg.spp, max_depth=render_cfg.max_depth,
                                 resolution_scale=render_cfg.resolution_scale, threads=threads, variant=variant,
                                 labels=label_sampling(render_cfg))
        self.rig = self.renderer.rig
        self.variant = self.renderer.variant
        self._pool: ThreadPoolExecutor | None = None
        self._pending: list[Future] = []

    def camera_metadata(self) -> dict[str, dict]:
        """``{CAM: camera effects}`` of a varied look, for the frame's ``sensor`` block
        (``sensor.CAM.camera_effects``); empty for the plain look (nothing is added)."""
        look = self.world.appearance
        if not look.varied:
            return {}
        return {cam.name: {**look.camera(cam.name).to_dict(), "auto_exposure": round(look.auto_exposure, 4)}
                for cam in self.rig.cameras}

    def render_frame(self, ego: EgoFrame) -> dict[str, CameraImages]:
        """``{CAM: CameraImages}`` of one frame, in rig order."""
        return self.renderer.render(ego)

    def write(self, seg_dir, timestamp: int, images: dict[str, CameraImages]) -> list[Path]:
        """Write ``image/``, ``semantic/`` and ``depth/`` files of one frame into ``seg_dir``."""
        return write_camera_images(seg_dir, timestamp, images)

    def write_async(self, seg_dir, timestamp: int, images: dict[str, CameraImages]) -> Future:
        """Like :meth:`write`, on one background thread (encoding overlaps the next frame's
        render; the bytes are the same). Call :meth:`flush` before the segment folder is renamed
        into place; a write error is raised there."""
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="hgeo-render-write")
        fut = self._pool.submit(write_camera_images, seg_dir, timestamp, images)
        self._pending.append(fut)
        return fut

    def flush(self) -> list[Path]:
        """Wait for every :meth:`write_async` so far; returns the files written (re-raises errors)."""
        pending, self._pending = self._pending, []
        return [p for fut in pending for p in fut.result()]

    def close(self) -> None:
        """:meth:`flush`, then stop the writer thread."""
        try:
            self.flush()
        finally:
            if self._pool is not None:
                self._pool.shutdown(wait=True)
                self._pool = None

    def te_visibility(self, ego: EgoFrame, cam: str = "CAM_FRONT") -> dict[str, float]:
        """``{TrafficElement.id: visible fraction}`` of every world traffic element whose panel
        covers a pixel centre of ``cam`` in this frame (see :meth:`Renderer.te_visibility`);
        elements missing from the dict are not in view. Drop those below ~0.2."""
        return self.renderer.te_visibility(ego, self.roadmap.traffic_elements, cam)

    @staticmethod
    def semantic_classes() -> dict[str, int]:
        """``{name: id}`` for ``manifest.json`` ``semantic_classes``."""
        return semantic_classes()

    @staticmethod
    def semantic_palette() -> dict[str, list[int]]:
        """``{name: [r, g, b]}`` viewing colours (``manifest.json`` may carry it too)."""
        return semantic_palette()

    @staticmethod
    def write_palette(root) -> list[Path]:
        """Write ``palette.json`` and ``palette.png`` (a legend) into ``root``."""
        return write_palette(root)
