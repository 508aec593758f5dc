"""Segmenter labels (``hgeo.segmenter.data``): semantic ids to the segmenter classes."""

from hgeo.segmenter.config import SEG_CLASSES
from hgeo.segmenter.data import label_lut


def test_label_lut_maps_semantic_names_and_leaves_the_rest_background():
    names = {"sky": 0, "road": 1, "lane_divider_dashed": 2, "lane_divider_solid": 3, "road_boundary": 4,
             "ped_crossing": 5, "stop_line": 6, "sidewalk": 7, "vehicle": 9}
    lut = label_lut(names)
    want = {0: "background", 1: "road", 2: "divider", 3: "divider", 4: "road_boundary", 5: "ped_crossing",
            6: "stop_line", 7: "background", 9: "background", 200: "background"}
    assert {k: SEG_CLASSES[lut[k]] for k in want} == want
