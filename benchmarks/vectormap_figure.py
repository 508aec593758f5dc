"""The vector-map BEV figure of one frame of a submission (`hgeo eval --benchmark vectormap --out M.json`
writes it as M.pkl), predicted over GT polylines, per class (`hgeo.train.vector_plots.plot_vectors`).

    python benchmarks/vectormap_figure.py --sub RUN/eval.pkl --data DATA --index 0 \
        --out docs/figures/vectormap_prediction.png
"""

from __future__ import annotations

import argparse
import json
import pickle
from pathlib import Path


def main(argv=None) -> int:
    from hgeo.metrics.io import lanesegment_gt
    from hgeo.metrics.vectormap import gt_vectors
    from hgeo.train.segment_evaluate import segment_gt
    from hgeo.train.vector_plots import plot_vectors

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sub", required=True, help="the submission .pkl")
    p.add_argument("--data", required=True, help="the dataset root (its -ls.json GT)")
    p.add_argument("--index", type=int, default=0, help="the frame, in token order")
    p.add_argument("--score-threshold", type=float, default=0.3)
    p.add_argument("--title", default="")
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    sub = pickle.loads(Path(a.sub).read_bytes())
    tokens = sorted(sub["results"])
    token = tokens[a.index]
    gt = segment_gt(a.data, token[0])
    metrics = Path(a.sub).with_suffix(".json")
    scores = json.loads(metrics.read_text()) if metrics.exists() else {}
    title = a.title or (f"{'/'.join(token)}: " + ", ".join(f"{k} {scores[k]:.2f}" for k in ("AP_ped", "AP_div", "AP_boun", "mAP")
                                                        if k in scores) + f" ({scores.get('split', '')}, step {scores.get('step', '?')})")
    plot_vectors(a.out, sub["results"][token]["predictions"], gt_vectors(lanesegment_gt(gt, token)),
                 score_threshold=a.score_threshold, title=title)
    print(a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
