import math

import pytest
import torch

from hgeo.models import GALConfig, tiny_config
from hgeo.models.gal import GAL, distance_mask, occupied_cells


def test_distance_mask_hand_computed():
    points = torch.tensor([[[[0.1, 0.1, 0.5], [0.5, 0.5, 0.5]]]])  # (B=1, Q=1, K=2, 3)
    cells = torch.tensor([[[0.1, 0.4], [0.9, 0.5]]])  # (B=1, N_o=2, 2)
    d = distance_mask(points, cells)
    # cell 0: |p0 - c| = 0.3, |p1 - c| = sqrt(0.4^2 + 0.1^2); cell 1: |p0 - c| = sqrt(0.8^2+0.4^2), |p1 - c| = 0.4
    assert d.shape == (1, 1, 2)
    torch.testing.assert_close(d, torch.tensor([[[0.3, 0.4]]]))
    dm = distance_mask(points, cells, torch.tensor([102.4, 51.2]))
    torch.testing.assert_close(dm, torch.tensor([[[0.3 * 51.2, min(math.hypot(0.8 * 102.4, 0.4 * 51.2), 0.4 * 102.4)]]]))


def test_occupied_cells_keeps_every_cell_in_cell_order_padded():
    prior = torch.zeros(2, 3, 8, 4)
    prior[0, 0, 1, 2] = 0.9
    prior[0, 2, 5, 0] = 0.7
    prior[0, 1, 7, 3] = 1.6  # the fused prior is a sum over cameras: > 1 where views overlap
    prior[1, 0, 0, 0] = 0.6
    m_o, m_p, valid, dropped = occupied_cells(prior, threshold=0.5)
    assert m_o.shape == (2, 3, 3) and m_p.shape == (2, 3, 2) and dropped == 0.0
    assert valid.tolist() == [[True, True, True], [True, False, False]]
    torch.testing.assert_close(m_o[0], torch.tensor([[0.9, 0, 0], [0, 0, 0.7], [0, 1.6, 0]]))  # the evidence
    assert (m_o[1, 1:] == 0).all()
    # cell (i, j) -> u = 1 - (i + 0.5) / H, v = 1 - (j + 0.5) / W
    torch.testing.assert_close(m_p[0, :2], torch.tensor([[1 - 1.5 / 8, 1 - 2.5 / 4], [1 - 5.5 / 8, 1 - 0.5 / 4]]))


def test_no_cap_on_the_occupied_cells_a_long_divider_needs():
    """A 60 m divider is ~117 cells of 0.512 m; three of them and a stop line: every cell is kept."""
    prior = torch.zeros(1, 4, 200, 100)
    for col in (40, 50, 60):
        prior[0, 0, 41:159, col] = 1.0
    prior[0, 3, 60, 20:80] = 1.0
    _, _, valid, dropped = occupied_cells(prior, 0.5)
    assert int(valid.sum()) == 3 * 118 + 60 - 3 and dropped == 0.0


def test_a_binding_cap_warns_with_the_fraction_dropped():
    cfg = tiny_config(gal=GALConfig(max_occupied=10))
    gal = GAL(cfg)
    prior = torch.zeros(1, 4, 20, 10)
    prior[0, 0, :, 3] = 1.0  # 20 cells
    q = torch.randn(1, 3, cfg.embed_dim)
    with pytest.warns(UserWarning, match="50.0%"):
        gal(q, torch.zeros_like(q), torch.rand(1, 3, 11, 3), prior)
    assert gal.last_dropped_fraction == 0.5
    _, _, valid, dropped = occupied_cells(prior, 0.5, max_cells=10)
    assert int(valid.sum()) == 10 and dropped == 0.5


def test_d_m_is_in_metres_and_isotropic():
    """GAL's D_m: a cell 5 m ahead and a cell 5 m to the left of a point are both 5 m away."""
    from hgeo.models.coords import to_normalized

    cfg = tiny_config()
    gal = GAL(cfg)
    pts = to_normalized(torch.tensor([[[[0.0, 0.0, 0.0]] * 2]]), cfg)  # (1, 1, 2, 3) at the ego origin
    cells = to_normalized(torch.tensor([[[5.0, 0.0], [0.0, 5.0]]]), cfg)
    torch.testing.assert_close(distance_mask(pts, cells, gal.scale), torch.tensor([[[5.0, 5.0]]]))
    assert cfg.gal.k == 10.24  # metres: the paper's k = 0.1 of the 102.4 m range


def test_gal_bias_prefers_near_cells():
    """With k small, the attention output is the value of the nearest occupied cell."""
    torch.manual_seed(0)
    cfg = tiny_config(gal=GALConfig(k=1e-3), prior_channels=2)
    gal = GAL(cfg).eval()
    prior = torch.zeros(1, 2, 10, 10)
    prior[0, 0, 0, 0] = 1.0  # front-left corner, u = 0.95, v = 0.95
    prior[0, 1, 9, 9] = 0.9  # back-right corner, u = 0.05, v = 0.05
    q = torch.randn(1, 2, cfg.embed_dim)
    pts = torch.tensor([[0.9, 0.9, 0.5], [0.1, 0.1, 0.5]])[:, None].expand(2, 3, 3)[None]
    captured = {}
    gal.attn.register_forward_hook(lambda m, i, o: captured.setdefault("out", o[0]))
    gal(q, torch.zeros_like(q), pts, prior)
    m_o, m_p, _, _ = occupied_cells(prior, 0.5)
    kv = gal.mce(m_o) + gal.pos(m_p)
    v = torch.nn.functional.linear(kv, gal.attn.in_proj_weight[2 * cfg.embed_dim:], gal.attn.in_proj_bias[2 * cfg.embed_dim:])
    expect = gal.attn.out_proj(v[0, :2])  # query 0 -> cell 0, query 1 -> cell 1
    torch.testing.assert_close(captured["out"][0], expect, atol=1e-4, rtol=1e-4)


def test_gal_gradcheck_float64():
    torch.manual_seed(0)
    cfg = tiny_config(embed_dim=8, num_heads=2, ffn_dim=8, prior_channels=2,
                      gal=GALConfig(detach_points=False, k=20.0))
    gal = GAL(cfg).double()
    prior = torch.zeros(1, 2, 6, 4, dtype=torch.float64)
    prior[0, 0, 1, 1] = prior[0, 1, 4, 2] = prior[0, 0, 5, 3] = 1.0
    q = torch.randn(1, 3, 8, dtype=torch.float64, requires_grad=True)
    pts = torch.rand(1, 3, 2, 3, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda q, p: gal(q, torch.zeros_like(q), p, prior), (q, pts))


def test_gal_without_occupied_cells_passes_the_queries_through_norm_and_ffn():
    """An empty prior: every key is padding; the attention then adds exactly nothing (and no NaN from an
    all-padding softmax reaches the output or the gradients)."""
    cfg = tiny_config()
    gal = GAL(cfg)
    q = torch.randn(2, 3, cfg.embed_dim, requires_grad=True)
    out = gal(q, torch.zeros_like(q), torch.rand(2, 3, 11, 3), torch.zeros(2, cfg.num_prior_channels, 20, 10))
    n = gal.norm(q)
    torch.testing.assert_close(out, gal.norm2(n + gal.ffn(n)))
    out.sum().backward()
    assert torch.isfinite(q.grad).all() and q.grad.abs().sum() > 0
    assert not gal.mce[0].weight.grad.any()  # the prior's cells took no part


def test_cell_positions_agree_with_ipm_grid():
    """GAL's M_p of the prior grid are hgeo.data.ipm.bev_cell_centers in normalised coordinates."""
    from hgeo.data.ipm import bev_cell_centers
    from hgeo.models.coords import bev_cell_uv, to_normalized

    cfg = tiny_config()
    xy = bev_cell_centers()
    torch.testing.assert_close(bev_cell_uv(*xy.shape[:2]), to_normalized(xy, cfg))
