"""simdata.collect: the data_dict and collections come from the manifest's records alone, in segment
order, and rebuilding them gives the same bytes."""

import json
import pickle
import shutil

from simdata import layout
from simdata.collect import collect


def _bytes(root):
    return {p.name: p.read_bytes() for p in (layout.data_dict_path(root), layout.collection_path(root, "val"),
                                             layout.collection_path(root, "val", lanesegment=True))}


def test_collect_rebuilds_the_same_bytes_from_the_manifest(tiny_dataset, tmp_path):
    root = tmp_path / "d"
    shutil.copytree(tiny_dataset, root)
    before = _bytes(root)
    layout.data_dict_path(root).write_text('{"val": {"000')  # truncated: rebuilt whole
    layout.collection_path(root, "val").unlink()
    assert collect(root) == {"val": json.loads(before["data_dict_subset_B.json"])["val"]}
    assert _bytes(root) == before


def test_only_recorded_segments_are_collected(tiny_dataset, tmp_path):
    root = tmp_path / "d"
    shutil.copytree(tiny_dataset, root)
    manifest = json.loads(layout.manifest_path(root).read_text())
    manifest["splits"]["val"]["segments"] = [s for s in manifest["splits"]["val"]["segments"]
                                             if s["segment_id"] != "00000"]
    layout.manifest_path(root).write_text(json.dumps(manifest))  # 00000 stays on disk, unrecorded
    assert list(collect(root)["val"]) == ["00001"]
    assert list(json.loads(layout.data_dict_path(root).read_text())["val"]) == ["00001"]
    with open(layout.collection_path(root, "val"), "rb") as f:
        assert {seg for _, seg, _ in pickle.load(f)} == {"00001"}
