"""Regenerate the README figure: one BEV preview per road family, from freshly generated data.

    .venv/bin/python docs/make_figures.py [--out docs/figures/families.png]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from simdata.config import SCENES_DIR
from simdata.generate import GenerateJob, generate
from simdata.preview import draw_frame

RENDER = "\n[render]\nenabled = true\nspp = 16\nresolution_scale = 0.4\n"
#: (preset, seed, frame index shown)
PANELS = (("crossroad", 1, 9), ("roundabout", 2, 6), ("highway_merge", 1, 8))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="docs/figures/families.png")
    args = parser.parse_args()
    fig, axes = plt.subplots(len(PANELS), 2, figsize=(15, 4.4 * len(PANELS)),
                             gridspec_kw={"width_ratios": [1.9, 1]})
    with tempfile.TemporaryDirectory() as tmp:
        for row, (preset, seed, index) in zip(axes, PANELS):
            root = Path(tmp) / preset
            scene = Path(tmp) / f"{preset}.toml"  # the family preset, rendered at 640x360
            scene.write_text((SCENES_DIR / f"{preset}.toml").read_text() + RENDER)
            generate(GenerateJob(scene=str(scene), out=root, split="val", frames=index + 1, segments=1,
                                 seed=seed), progress=False)
            frames = json.loads((root / "data_dict_subset_B.json").read_text())["val"]["00000"]
            draw_frame(root, row[0], row[1], token=frames[-1][: -len(".json")], title=preset)
    fig.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=90)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
