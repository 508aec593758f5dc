"""The lane-segment prediction figure of a checkpoint (`hgeo.train.segment_plots.plot_checkpoint_frame`).

    python benchmarks/lanesegment_figure.py --ckpt RUN/last.pt --data DATA --split train --index 0 \
        --out docs/figures/lanesegment_prediction.png
"""

from __future__ import annotations

import argparse

from hgeo.train.segment_plots import plot_checkpoint_frame


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--ckpt", required=True)
    p.add_argument("--data", required=True)
    p.add_argument("--split", default="train")
    p.add_argument("--index", type=int, default=0)
    p.add_argument("--score-threshold", type=float, default=0.3)
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    print(plot_checkpoint_frame(a.ckpt, a.data, a.out, split=a.split, index=a.index, score_threshold=a.score_threshold))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
