"""simdata.manifest: checksums, which segments count as done, one-line errors naming file and key, and
the refusal to mix two runs in one split. No SUMO: the segment folders are written by hand."""

import hashlib
import json

import pytest

from simdata.config import load_scene
from simdata.job import GenerateJob
from simdata.manifest import (
    Manifest,
    file_checksums,
    frame_names,
    load_manifest,
    split_segments,
    still_valid,
)
from simdata.safe_paths import UnsafePathError


def _segment(folder):
    (folder / "info").mkdir(parents=True)
    (folder / "info" / "200.json").write_text("{}")
    (folder / "info" / "100.json").write_text("{}")
    (folder / "info" / "100-ls.json").write_text("{}")
    (folder / "segment.json").write_text('{"seed": 1}')
    (folder / ".partial.tmp").write_text("hidden: not part of the segment")
    return folder


def test_checksums_cover_every_visible_file_sorted(tmp_path):
    seg = _segment(tmp_path / "00000")
    sums = file_checksums(seg)
    assert list(sums) == ["info/100-ls.json", "info/100.json", "info/200.json", "segment.json"]
    assert sums["segment.json"] == hashlib.sha256(b'{"seed": 1}').hexdigest()


def test_the_prior_cache_is_not_part_of_the_segment(tmp_path):
    seg = _segment(tmp_path / "00000")
    record = {"seed": 1, "frames": 2, "files": file_checksums(seg)}
    for path in (seg / "prior" / "100.npz", seg / "prior" / "0123456789abcdef" / "100.npz"):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"hgeo's cache")  # written by hgeo after the segment was recorded
    assert file_checksums(seg) == record["files"]
    assert still_valid(seg, record, {"seed": 1, "frames": 2})  # --resume keeps the segment


def test_frame_names_are_the_centerline_frames_only():
    record = {"files": {"info/200.json": "", "info/100-ls.json": "", "info/100.json": "", "segment.json": "",
                        "bev/100.png": ""}}
    assert frame_names(record) == ["100.json", "200.json"]


def test_a_recorded_segment_is_valid_only_with_the_same_inputs_and_bytes(tmp_path):
    seg = _segment(tmp_path / "00000")
    record = {"seed": 1, "frames": 2, "files": file_checksums(seg)}
    assert still_valid(seg, record, {"seed": 1, "frames": 2})
    assert not still_valid(seg, record, {"seed": 2, "frames": 2})  # other inputs
    assert not still_valid(tmp_path / "gone", record, {"seed": 1})  # folder missing
    (seg / "info" / "200.json").write_text("{ }")  # one byte more
    assert not still_valid(seg, record, {"seed": 1, "frames": 2})


@pytest.mark.parametrize("manifest, key", [
    ([], "splits"), ({"splits": []}, "splits"), ({"splits": {"val": {"segments": {}}}}, "splits.val"),
    ({"splits": {"val": {"segments": [{"segment_id": 3, "files": {}}]}}}, "splits.val.segments[0]"),
    ({"splits": {"val": {"segments": [{"segment_id": "00000"}]}}}, "splits.val.segments[0]"),
])
def test_a_malformed_manifest_is_one_line_naming_file_and_key(tmp_path, manifest, key):
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ValueError) as e:
        load_manifest(tmp_path)
    msg = str(e.value)
    assert msg.startswith(f"{tmp_path / 'manifest.json'}: ") and key in msg and "\n" not in msg
    with pytest.raises(ValueError, match="no manifest.json"):
        load_manifest(tmp_path / "elsewhere")


def test_split_segments_are_sorted_and_checked():
    manifest = {"splits": {"val": {"segments": [{"segment_id": "00001", "files": {"info/5.json": ""}},
                                                {"segment_id": "00000", "files": {"info/3.json": ""}}]}}}
    assert split_segments(manifest, "val") == {"00000": ["3.json"], "00001": ["5.json"]}
    assert split_segments(manifest, "test") == {}
    manifest["splits"]["val"]["segments"][0]["segment_id"] = "../../etc"
    with pytest.raises(UnsafePathError):
        split_segments(manifest, "val")


def _job(out, **kw):
    return GenerateJob(**{"scene": "tiny", "out": out, "split": "val", "frames": 2, "segments": 2, "seed": 4,
                          "render": False, **kw})


def test_the_manifest_refuses_to_mix_runs_and_keeps_records_sorted(tmp_path):
    cfg = load_scene("tiny")
    m = Manifest(_job(tmp_path), cfg, "v2.1.0")
    assert m.start() == {0: None, 1: None}
    m.done({"segment_id": "00001", "files": {}})
    m.done({"segment_id": "00000", "files": {}})
    written = json.loads((tmp_path / "manifest.json").read_text())
    assert [r["segment_id"] for r in written["splits"]["val"]["segments"]] == ["00000", "00001"]
    assert written["format"] == "OpenLane-V2 v2.1.0" and written["splits"]["val"]["seed"] == 4
    with pytest.raises(ValueError, match=r"with seed 4, this run is 'tiny' with seed 5 \(another --seed\)"):
        Manifest(_job(tmp_path, seed=5), cfg, "v2.1.0")
    with pytest.raises(ValueError, match=r"--resume: .* was made with frames_per_segment = 2, this run has 3"):
        Manifest(_job(tmp_path, frames=3, resume=True), cfg, "v2.1.0")
    again = Manifest(_job(tmp_path, resume=True), cfg, "v2.1.0")  # same inputs: the records are offered again
    assert sorted(again.previous) == ["00000", "00001"]
    assert Manifest(_job(tmp_path, seed=5, overwrite=True), cfg, "v2.1.0").previous == {}


def test_the_manifest_refuses_another_subset_in_the_folder(tmp_path):
    """One folder holds one subset: a run of subset_A into a subset_B folder (any split, even with
    --overwrite) is refused in one line before anything is written."""
    cfg = load_scene("tiny")
    Manifest(_job(tmp_path), cfg, "v2.1.0").start()
    before = (tmp_path / "manifest.json").read_bytes()
    for kw in ({}, {"split": "train"}, {"overwrite": True}):
        with pytest.raises(ValueError, match=r"holds subset_B data, this run makes subset_A .*choose another --out"):
            Manifest(_job(tmp_path, subset="subset_A", **kw), cfg, "v2.1.0")
    assert (tmp_path / "manifest.json").read_bytes() == before
    Manifest(_job(tmp_path, split="train"), cfg, "v2.1.0")  # the same subset: another split is fine


def test_resume_takes_a_preset_path_spelt_another_way(tmp_path, monkeypatch):
    """`--resume` of the same preset file, given relative once and absolute once, reuses the records
    and keeps the spelling the manifest recorded; another file is still refused."""
    cfg = load_scene("tiny")
    (tmp_path / "p").mkdir()
    (tmp_path / "p" / "a.toml").write_text("")
    (tmp_path / "p" / "b.toml").write_text("")
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "out"
    m = Manifest(_job(out, scene="p/a.toml"), cfg, "v2.1.0")
    m.start()
    m.done({"segment_id": "00000", "files": {}})
    again = Manifest(_job(out, scene=str(tmp_path / "p" / "a.toml"), resume=True), cfg, "v2.1.0")
    assert sorted(again.previous) == ["00000"] and again.head["scene"] == "p/a.toml"
    with pytest.raises(ValueError, match=r"--resume: .* was made with scene = \"p/a.toml\""):
        Manifest(_job(out, scene="p/b.toml", resume=True), cfg, "v2.1.0")
