"""The prefilter's bounds are true lower bounds, so the masked matrix equals the unfiltered one."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hgeo.metrics.distances import chamfer_from_distances, coord_major, pack_polylines, point_distances
from hgeo.metrics.prefilter import chamfer_lower_bound


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 12), st.integers(2, 12))
def test_chamfer_lower_bound_never_exceeds_chamfer(seed, n, m):
    rng = np.random.default_rng(seed)
    gts = [rng.normal(0, 5, (n, 3)) + rng.uniform(-20, 20, 3) for _ in range(6)]
    preds = [rng.normal(0, 5, (m, 3)) + rng.uniform(-20, 20, 3) for _ in range(7)]
    a, la = pack_polylines(gts)
    b, lb = pack_polylines(preds)
    gi, pj = (x.ravel() for x in np.meshgrid(np.arange(len(gts)), np.arange(len(preds)), indexing="ij"))
    ag, bp = coord_major(a)[:, :, gi], coord_major(b)[:, :, pj]
    exact = chamfer_from_distances(point_distances(ag, bp), la[gi], lb[pj])
    bound = chamfer_lower_bound(ag, la[gi], bp, lb[pj])
    assert np.all(bound <= exact + 1e-12)


def test_chamfer_lower_bound_is_exact_for_separated_points():
    """Single-point 'polylines' (padded to 2): the box is the point, so the bound is the distance."""
    a, la = pack_polylines([np.array([[0.0, 0, 0], [0, 0, 0]])])
    b, lb = pack_polylines([np.array([[3.0, 4, 0], [3, 4, 0]])])
    bound = chamfer_lower_bound(coord_major(a), la, coord_major(b), lb)
    assert bound == np.array([5.0])
