"""``manifest.json``: how a dataset was made, and which segments are done (with every file's sha256).

The manifest holds nothing run-dependent (no times, no host names). Per split it records the
inputs (preset, seed, resolved config, frames per segment, rendered or not) and, per finished
segment, its record: inputs, frame count and ``{file: sha256}``. A segment counts as *done* only
once it is recorded here; ``--resume`` keeps the recorded segments whose files still match their
checksums (`still_valid`), and the data_dict and collections are built from the records only
(`simdata.collect`).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import platform
import shutil
from importlib import metadata
from pathlib import Path

from simdata import layout
from simdata.files import atomic_write_json, read_json, sha256_file, to_jsonable
from simdata.job import GenerateJob, segment_id
from simdata.safe_paths import check_name

#: the parts of a split's manifest entry that make it "the same run" for ``--resume``
RESUME_KEYS = ("scene", "seed", "frames_per_segment", "rendered", "config")

log = logging.getLogger("simdata.generate")


def file_checksums(seg_dir: Path) -> dict[str, str]:
    """{path relative to the segment folder: sha256} of every (non-hidden) file, sorted, streamed.

    The prior cache (``layout.PRIOR_DIR``, which hgeo writes beside the frames) is not the segment's:
    it is left out, so caching priors keeps a finished segment valid for ``--resume``."""
    out = {}
    for path in sorted(Path(seg_dir).rglob("*")):
        rel = path.relative_to(seg_dir)
        if rel.parts[0] == layout.PRIOR_DIR:
            continue
        if path.is_file() and not any(part.startswith(".") for part in rel.parts):
            out[rel.as_posix()] = sha256_file(path)
    return out


def frame_names(record: dict) -> list[str]:
    """The data_dict entry of a manifest segment record: its ``info/<ts>.json`` file names, sorted."""
    return sorted(name[len("info/"):] for name in record["files"]
                  if name.startswith("info/") and name[len("info/"):-len(".json")].isdigit())


def still_valid(final: Path, record: dict, expected: dict) -> bool:
    """A recorded segment made from the same inputs whose files on disk all match their checksums."""
    if {k: record.get(k) for k in expected} != expected or not isinstance(record.get("files"), dict):
        return False
    try:
        return file_checksums(final) == record["files"]
    except OSError:
        return False


def versions() -> dict[str, str]:
    """The Python version and the versions of the packages that shape the output."""
    out = {"python": platform.python_version()}
    for dist in ("hgeo-sim", "eclipse-sumo", "sumolib", "libsumo", "numpy", "shapely", "mitsuba", "drjit"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    return out


def load_manifest(root: Path) -> dict:
    """``root/manifest.json``, its structure checked: a ValueError naming the file and the key otherwise."""
    path = layout.manifest_path(root)
    if not path.exists():
        raise ValueError(f"{path}: no manifest.json (is this a `simdata generate` folder?)")
    manifest = read_json(path)
    if not isinstance(manifest, dict) or not isinstance(manifest.get("splits"), dict):
        raise ValueError(f"{path}: expected {{\"splits\": {{split: {{\"segments\": [...]}}}}}}")  # noqa: TRY004
    for split, run in manifest["splits"].items():
        if not isinstance(run, dict) or not isinstance(run.get("segments", []), list):
            raise ValueError(f"{path}: splits.{split}: expected {{\"segments\": [segment records]}}")  # noqa: TRY004
        for k, record in enumerate(run.get("segments", [])):
            if (not isinstance(record, dict) or not isinstance(record.get("segment_id"), str)
                    or not isinstance(record.get("files"), dict)):
                msg = "expected a segment record with a \"segment_id\" string and a \"files\" table"
                raise ValueError(f"{path}: splits.{split}.segments[{k}]: {msg}")  # noqa: TRY004
    return manifest


def split_segments(manifest: dict, split: str) -> dict[str, list[str]]:
    """{segment_id: [frame file names]} of one split, from the manifest's segment records.

    Raises:
        UnsafePathError: the split name or a segment id is not a plain name (frame names are
            ``<digits>.json`` by construction).
    """
    check_name(split, "split name", "manifest.json")
    records = manifest["splits"].get(split, {}).get("segments", [])
    for r in records:
        check_name(r["segment_id"], "segment id", "manifest.json")
    return {r["segment_id"]: frame_names(r) for r in sorted(records, key=lambda r: r["segment_id"])}


def _same_file(a, b) -> bool:
    """Whether two preset paths (absolute, or relative to the working folder) name one file."""
    if not isinstance(a, str) or not isinstance(b, str):
        return False
    try:
        return a == b or Path(a).resolve() == Path(b).resolve()
    except OSError:
        return False


def _first_difference(old, new, key: str) -> tuple[str, object, object] | None:
    """(dotted key, old value, new value) of the first leaf where two JSON values differ."""
    if isinstance(old, dict) and isinstance(new, dict):
        for k in sorted(set(old) | set(new), key=str):
            found = _first_difference(old.get(k), new.get(k), f"{key}.{k}")
            if found:
                return found
        return None
    return None if old == new else (key, old, new)


def _read_for_update(path: Path, overwrite: bool) -> dict:
    """The manifest of an output folder ({} when there is none; unreadable: refused unless ``overwrite``)."""
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        return {}
    except (OSError, ValueError) as exc:
        if overwrite:
            return {}
        raise ValueError(f"{path}: cannot be read ({exc}); the folder's records are lost: remove it, "
                         "or pass --overwrite to start the folder again") from None
    if not isinstance(data, dict) or not isinstance(data.get("splits", {}), dict):
        if overwrite:
            return {}
        raise ValueError(f"{path}: expected {{\"splits\": {{split: {{...}}}}}} (a `simdata generate` manifest); "
                         "remove it, or pass --overwrite to start the folder again")
    return data


class Manifest:
    """``manifest.json``, owned by the parent process; rewritten atomically after every segment.

    Segment records are kept sorted by id, so the file does not depend on the completion order.
    A split the manifest records as made from another preset or seed is refused (``--overwrite``
    replaces it), and so is ``--resume`` when any of ``RESUME_KEYS`` differs, and any run of another
    subset than the one the folder holds.
    """

    def __init__(self, job: GenerateJob, cfg, json_version: str):
        self.job = job
        self.path = layout.manifest_path(job.out)
        self.json_version = json_version
        self.data = _read_for_update(self.path, job.overwrite)
        self._check_same_subset()
        self.rendered = bool(job.render and cfg.render.enabled)
        self.head = {
            "versions": versions(),
            "scene": job.scene,
            "config": json.loads(json.dumps(to_jsonable({**dataclasses.asdict(cfg), "render": cfg.render.record()}))),
            "seed": job.seed,
            "frames_per_segment": job.frames,
            "rendered": self.rendered,
        }
        old = self.data.get("splits", {}).get(job.split, {})
        old = old if isinstance(old, dict) and not job.overwrite else {}
        if _same_file(old.get("scene"), job.scene):  # one preset, spelt another way: keep the recorded spelling
            self.head["scene"] = old["scene"]
            old_source = (old.get("config") or {}).get("source")
            if _same_file(old_source, self.head["config"].get("source")):
                self.head["config"]["source"] = old_source
        if old.get("segments"):
            self._check_same_inputs(old)
        same_run = all(old.get(k) == v for k, v in self.head.items())
        self.previous = {r["segment_id"]: r for r in old.get("segments", [])} if same_run else {}
        self.records: dict[str, dict] = {}

    def _check_same_subset(self) -> None:
        """Refuse a run of another subset into a folder that holds one: its ``data_dict_*`` would sit
        beside the other subset's, and a reader could not tell which of them a split belongs to."""
        have = self.data.get("subset", layout.DEFAULT_SUBSET) if self.data.get("splits") else None
        if have is not None and have != self.job.subset:
            raise ValueError(f"{self.path}: the folder holds {have} data, this run makes {self.job.subset} "
                             "(--subset or the preset's rig.cameras): choose another --out; one folder holds "
                             "one subset")

    def _check_same_inputs(self, old: dict) -> None:
        """Refuse to mix two runs in one split: another preset or seed, or ``--resume`` of other inputs."""
        job, where = self.job, f"{self.path}: split {self.job.split!r}"
        if job.resume:
            for key in RESUME_KEYS:
                diff = _first_difference(old.get(key), self.head[key], key)
                if diff:
                    raise ValueError(f"--resume: {where} was made with {diff[0]} = {json.dumps(diff[1])}, this run "
                                     f"has {json.dumps(diff[2])}; rerun with the same inputs, or without --resume "
                                     "to rebuild the split")
        for key, flag in (("scene", "preset"), ("seed", "--seed")):
            if old.get(key) != self.head[key]:
                raise ValueError(f"{where} was made from preset {old.get('scene')!r} with seed {old.get('seed')}, "
                                 f"this run is {job.scene!r} with seed {job.seed} (another {flag}): pass --overwrite "
                                 "to replace the split, or choose another --out")

    def _clear_stale(self, keep: set[str]) -> None:
        """Entries of the split folder that are not segments of this run: refused, or removed with
        ``--overwrite`` (hidden temporary folders of killed runs are always removed later)."""
        split_dir = self.job.out / self.job.split
        stale = sorted(p for p in split_dir.iterdir() if p.name not in keep
                       and (self.job.overwrite or not p.name.startswith("."))) if split_dir.is_dir() else []
        if not stale:
            return
        if not self.job.overwrite:
            names = ", ".join(p.name for p in stale[:5]) + (", ..." if len(stale) > 5 else "")
            raise ValueError(f"{split_dir}: holds {len(stale)} entries this run does not make ({names}): "
                             "pass --overwrite to remove them, or choose another --out")
        for path in stale:
            log.info("--overwrite: removing %s", path)
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            else:
                path.unlink()

    def start(self) -> dict[int, dict | None]:
        """Records to keep, and the work: {index: previous record to check (resume) or None}."""
        job = self.job
        if job.only_segment is not None:  # one segment again; the others stay as they are
            self.records = {k: v for k, v in self.previous.items() if k != segment_id(job.only_segment)}
        self._clear_stale(set(self.records) | {segment_id(i) for i in job.indices})
        work = {}
        for i in job.indices:
            prev = self.previous.get(segment_id(i)) if job.resume else None
            work[i] = prev
            if prev is not None:  # still counted as done until it is checked (or rebuilt)
                self.records[prev["segment_id"]] = prev
        self.write()
        return work

    def done(self, record: dict) -> None:
        self.records[record["segment_id"]] = record
        self.write()

    def drop(self, seg_id: str) -> None:
        if self.records.pop(seg_id, None) is not None:
            self.write()

    def write(self) -> None:
        m = self.data
        m["format"] = "OpenLane-V2 " + self.json_version
        m["subset"] = self.job.subset
        m.setdefault("splits", {})[self.job.split] = {
            **self.head, "segments": [self.records[k] for k in sorted(self.records)]}
        if self.rendered:
            from simdata.render.overlay import semantic_palette, write_palette
            from simdata.semantics import semantic_classes

            m["semantic_classes"] = semantic_classes()
            m["semantic_palette"] = semantic_palette()
            if not (self.job.out / "palette.json").exists():
                write_palette(self.job.out)  # palette.json + palette.png legend, for viewing semantic/
        atomic_write_json(self.path, m, indent=1)
