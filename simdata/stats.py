"""`simdata stats DIR`: what a dataset holds, printed and plotted.

Counts segments and frames per split (from ``manifest.json``), and per frame the lanes, the
topology edges (lane-lane and lane-traffic element) and the traffic elements by attribute; for
rendered splits, the fraction of pixels of every semantic class (``semantic/{CAM}/*.png``, class
names from the manifest's ``semantic_classes``). Frames are read one at a time: memory does not
grow with the dataset beyond the per-frame counts.

Lane instances: the centerline length distribution, and the 1-to-1 cuts inside the crop
(``simdata.validate.one_to_one_cuts``: lane i's only successor is j, j's only predecessor is i,
neither is a connector), as a share of the centerlines. OpenLane-V2 ends a centerline only at a
fork, a merge, an intersection border or the crop (docs/roadmap.md, "Lane instances"), so its
share is 0; it publishes no per-frame lane count or length distribution to set beside ours
(its ``docs/statistics.md`` reads "coming soon").
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from simdata.files import atomic_write_figure, read_json
from simdata.layout import info_paths
from simdata.manifest import load_manifest, split_segments
from simdata.records import TEAttribute
from simdata.validate import one_to_one_cuts


@dataclass
class DatasetStats:
    segments: dict[str, int] = field(default_factory=dict)  # split -> segments
    frames: dict[str, int] = field(default_factory=dict)  # split -> frames
    lanes_per_frame: list[int] = field(default_factory=list)
    lane_segments_per_frame: list[int] = field(default_factory=list)
    lclc_edges_per_frame: list[int] = field(default_factory=list)
    lcte_edges_per_frame: list[int] = field(default_factory=list)
    traffic_elements_per_frame: list[int] = field(default_factory=list)
    connector_frames: int = 0  # frames with at least one junction connector lane
    centerline_lengths: list[float] = field(default_factory=list)  # metres, every centerline of every frame
    one_to_one_cuts: int = 0  # 1-to-1 continuation cuts inside the crop (centerline block)
    te_attributes: Counter = field(default_factory=Counter)  # attribute name -> count
    class_pixels: Counter = field(default_factory=Counter)  # semantic class name -> pixels

    @property
    def class_fractions(self) -> dict[str, float]:
        total = sum(self.class_pixels.values())
        return {k: v / total for k, v in sorted(self.class_pixels.items(), key=lambda kv: -kv[1])} if total else {}


def _attribute_name(value) -> str:
    try:
        return TEAttribute(value).name.lower()
    except ValueError:
        return str(value)


#: the annotation lists a centerline frame must hold for the counts
CENTERLINE_KEYS = ("lane_centerline", "traffic_element", "topology_lclc", "topology_lcte")


def _annotation(path: Path, keys: tuple[str, ...]) -> dict:
    """A frame file's ``annotation`` with the lists ``keys``, checked: a ValueError naming the file
    and the key otherwise (a truncated or hand-edited file is one line, not a traceback)."""
    meta = read_json(path)
    ann = meta.get("annotation") if isinstance(meta, dict) else None
    if not isinstance(ann, dict):
        raise ValueError(f"{path}: annotation: expected a table (the OpenLane-V2 frame layout)")  # noqa: TRY004
    for key in keys:
        if not isinstance(ann.get(key), list):
            raise ValueError(f"{path}: annotation.{key}: expected a list, got {type(ann.get(key)).__name__}")  # noqa: TRY004
    for k, item in enumerate(ann.get("lane_centerline", []) + ann.get("traffic_element", [])):
        if not isinstance(item, dict) or not ("points" in item or "attribute" in item):
            raise ValueError(f"{path}: annotation: entry {k} of lane_centerline / traffic_element: expected a table "
                             "with \"points\" (lanes) or \"attribute\" (traffic elements)")
    return ann


def dataset_stats(root: Path) -> DatasetStats:
    """Read every frame the manifest records (and its semantic images when rendered)."""
    import cv2

    root = Path(root)
    manifest = load_manifest(root)
    names = {int(v): k for k, v in manifest.get("semantic_classes", {}).items()}
    st = DatasetStats()
    for split, run in manifest["splits"].items():
        segments = split_segments(manifest, split)
        st.segments[split] = len(segments)
        st.frames[split] = sum(len(v) for v in segments.values())
        for seg, frames in segments.items():
            seg_dir = root / split / seg
            for name in frames:
                ts = name[: -len(".json")]
                cl_path, ls_path = info_paths(seg_dir, ts)
                ann = _annotation(cl_path, CENTERLINE_KEYS)
                n, k = len(ann["lane_centerline"]), len(ann["traffic_element"])
                st.lanes_per_frame.append(n)
                st.traffic_elements_per_frame.append(k)
                st.connector_frames += any(lane.get("is_intersection_or_connector")
                                           for lane in ann["lane_centerline"])
                st.lclc_edges_per_frame.append(int(np.asarray(ann["topology_lclc"]).sum()))
                _lane_instances(st, ann)
                st.lcte_edges_per_frame.append(int(np.asarray(ann["topology_lcte"]).sum()))
                st.te_attributes.update(_attribute_name(te["attribute"]) for te in ann["traffic_element"])
                ls = _annotation(ls_path, ("lane_segment",))
                st.lane_segments_per_frame.append(len(ls["lane_segment"]))
                if run.get("rendered"):
                    for png in sorted((seg_dir / "semantic").glob(f"*/{ts}.png")):
                        sem = cv2.imread(str(png), cv2.IMREAD_UNCHANGED)
                        if sem is None:
                            continue
                        ids, counts = np.unique(sem, return_counts=True)
                        st.class_pixels.update({names.get(int(i), str(int(i))): int(c) for i, c in zip(ids, counts)})
    return st


def _lane_instances(st: DatasetStats, ann: dict) -> None:
    """Adds one frame's centerline lengths and 1-to-1 cuts."""
    lines = [np.asarray(lane["points"], dtype=np.float64) for lane in ann["lane_centerline"]]
    st.centerline_lengths += [float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) for p in lines]
    flags = [bool(lane.get("is_intersection_or_connector")) for lane in ann["lane_centerline"]]
    st.one_to_one_cuts += len(one_to_one_cuts(lines, flags, ann["topology_lclc"]))


def _lengths(values: list[float]) -> str:
    if not values:
        return "-"
    a = np.asarray(values)
    p10, p50, p90 = np.percentile(a, [10, 50, 90])
    return f"mean {a.mean():.1f} m, p10 {p10:.1f}, median {p50:.1f}, p90 {p90:.1f}, max {a.max():.1f}"


def _summary(values: list[int]) -> str:
    if not values:
        return "-"
    a = np.asarray(values)
    return f"mean {a.mean():.1f}, min {a.min()}, median {np.median(a):.0f}, max {a.max()}"


def _fraction(count: int, total: int) -> str:
    return f"{100.0 * count / total:.0f} % ({count} of {total})" if total else "-"


def _cut_share(st: DatasetStats) -> str:
    n = len(st.centerline_lengths)
    return f"{100.0 * st.one_to_one_cuts / n:.1f} % of centerlines ({st.one_to_one_cuts} of {n})" if n else "-"


def format_stats(st: DatasetStats) -> str:
    lines = [f"segments: {sum(st.segments.values())} ({', '.join(f'{k} {v}' for k, v in st.segments.items())})",
             f"frames: {sum(st.frames.values())} ({', '.join(f'{k} {v}' for k, v in st.frames.items())})",
             f"lanes per frame: {_summary(st.lanes_per_frame)}",
             f"frames with a connector lane: {_fraction(st.connector_frames, len(st.lanes_per_frame))}",
             f"centerline length: {_lengths(st.centerline_lengths)}",
             f"1-to-1 cuts inside the crop: {_cut_share(st)} (OpenLane-V2's rule: 0)",
             f"lane segments per frame: {_summary(st.lane_segments_per_frame)}",
             f"lane-lane topology edges per frame: {_summary(st.lclc_edges_per_frame)}",
             f"lane-traffic element edges per frame: {_summary(st.lcte_edges_per_frame)}",
             f"traffic elements per frame: {_summary(st.traffic_elements_per_frame)}",
             "traffic-element attributes: " + (", ".join(f"{k} {v}" for k, v in st.te_attributes.most_common())
                                               or "-")]
    fr = st.class_fractions
    lines.append("pixel fractions: " + (", ".join(f"{k} {v:.3f}" for k, v in fr.items()) if fr
                                        else "- (not rendered)"))
    return "\n".join(lines)


def plot_stats(st: DatasetStats, out: Path) -> Path:
    """A PNG of the distributions: per-frame counts, attributes and class pixel fractions."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(15, 8))
    hists = (("lanes per frame", st.lanes_per_frame), ("lane-lane edges per frame", st.lclc_edges_per_frame),
             ("traffic elements per frame", st.traffic_elements_per_frame),
             ("lane-TE edges per frame", st.lcte_edges_per_frame))
    for ax, (title, values) in zip(axes.flat, hists):
        if values:
            ax.hist(values, bins=np.arange(min(values), max(values) + 2) - 0.5, color="tab:blue")
        ax.set_title(title)
        ax.set_ylabel("frames")
    ax = axes.flat[4]
    if st.te_attributes:
        keys, counts = zip(*st.te_attributes.most_common())
        ax.bar(range(len(keys)), counts, color="tab:orange")
        ax.set_xticks(range(len(keys)), keys, rotation=60, ha="right", fontsize=7)
    ax.set_title("traffic-element attributes")
    ax = axes.flat[5]
    fr = st.class_fractions
    if fr:
        ax.bar(range(len(fr)), list(fr.values()), color="tab:green")
        ax.set_xticks(range(len(fr)), list(fr), rotation=60, ha="right", fontsize=7)
    else:
        ax.text(0.5, 0.5, "not rendered", ha="center", va="center", transform=ax.transAxes)
    ax.set_title("pixel fraction per semantic class")
    frames = sum(st.frames.values())
    fig.suptitle(f"{sum(st.segments.values())} segments, {frames} frames")
    fig.tight_layout()
    out = Path(out)
    atomic_write_figure(out, fig, dpi=80)
    return out
