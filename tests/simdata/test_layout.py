"""simdata.layout: every file `simdata generate` writes is named by one of its functions, and the
frame JSON's relative image path agrees with the camera file path."""

from pathlib import Path

from simdata import layout
from simdata.files import read_json
from simdata.manifest import split_segments


def test_every_file_of_a_generated_dataset_is_named_by_the_layout(tiny_dataset):
    root = tiny_dataset
    named = {layout.manifest_path(root), layout.data_dict_path(root), layout.collection_path(root, "val"),
             layout.collection_path(root, "val", lanesegment=True)}
    segments = split_segments(read_json(layout.manifest_path(root)), "val")
    assert sorted(segments) == sorted(read_json(layout.data_dict_path(root))["val"])
    sumo = set()
    for seg_id, frames in segments.items():
        seg = layout.segment_dir(root, "val", seg_id)
        named |= {layout.segment_record_path(seg), layout.sdmap_path(seg)}
        for name in frames:
            ts = name[: -len(".json")]
            named |= {*layout.info_paths(seg, ts), layout.bev_path(seg, ts)}
        sumo |= {p for p in layout.sumo_dir(seg).rglob("*") if p.is_file()}
    on_disk = {p for p in root.rglob("*") if p.is_file()}
    assert sumo and on_disk - sumo == named


def test_camera_paths_and_the_frame_json_image_path_agree():
    root = Path("/data")
    seg = layout.segment_dir(root, "train", "00003")
    paths = layout.camera_paths(seg, 1600000000000000, "CAM_FRONT")
    assert set(paths) == set(layout.CAMERA_PRODUCTS)
    rel = paths["rgb"].relative_to(root).as_posix()
    assert rel == layout.image_path("train", "00003", 1600000000000000, "CAM_FRONT")
    assert {p.parent.parent.name for p in paths.values()} == {"image", "semantic", "depth"}
    assert len({p.parent for p in paths.values()}) == 3 and all(p.parent.name == "CAM_FRONT" for p in paths.values())
    assert layout.info_path(seg, 5).parent == layout.ls_info_path(seg, 5).parent
    assert layout.info_path(seg, 5) != layout.ls_info_path(seg, 5)
    assert layout.collection_path(root, "val") != layout.collection_path(root, "val", lanesegment=True)
