import math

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


def test_occupied_cells_cap_order_and_positions():
    prior = torch.zeros(1, 3, 8, 4)
    prior[0, 0, 1, 2] = 0.9
    prior[0, 2, 5, 0] = 0.7
    prior[0, 1, 7, 3] = 0.6
    m_o, m_p, valid = occupied_cells(prior, num_occupied=2, threshold=0.5)
    assert m_o.shape == (1, 2, 3) and m_p.shape == (1, 2, 2) and valid.all()
    torch.testing.assert_close(m_o[0], torch.tensor([[1.0, 0, 0], [0, 0, 1.0]]))
    # cell (i, j) -> u = 1 - (i + 0.5) / H, v = 1 - (j + 0.5) / W
    torch.testing.assert_close(m_p[0], torch.tensor([[1 - 1.5 / 8, 1 - 2.5 / 4], [1 - 5.5 / 8, 1 - 0.5 / 4]]))
    m_o, m_p, valid = occupied_cells(prior, num_occupied=5, threshold=0.5)
    assert valid[0].tolist() == [True, True, True, False, False] and (m_o[0, 3:] == 0).all()


def test_gal_bias_prefers_near_cells():
    """With k small, the attention output is the value of the nearest occupied cell."""
    torch.manual_seed(0)
    cfg = tiny_config(gal=GALConfig(num_occupied=8, k=1e-3), prior_channels=2)
    gal = GAL(cfg).eval()
    prior = torch.zeros(1, 2, 10, 10)
    prior[0, 0, 0, 0] = 1.0  # front-left corner, u = 0.95, v = 0.95
    prior[0, 1, 9, 9] = 0.9  # back-right corner, u = 0.05, v = 0.05
    q = torch.randn(1, 2, cfg.embed_dim)
    pts = torch.tensor([[0.9, 0.9, 0.5], [0.1, 0.1, 0.5]])[:, None].expand(2, 3, 3)[None]
    captured = {}
    gal.attn.register_forward_hook(lambda m, i, o: captured.setdefault("out", o[0]))
    gal(q, torch.zeros_like(q), pts, prior)
    m_o, m_p, _ = occupied_cells(prior, 8, 0.5)
    kv = gal.mce(m_o) + gal.pos(m_p)
    v = torch.nn.functional.linear(kv, gal.attn.in_proj_weight[2 * cfg.embed_dim:], gal.attn.in_proj_bias[2 * cfg.embed_dim:])
    expect = gal.attn.out_proj(v[0, :2])  # query 0 -> cell 0, query 1 -> cell 1
    torch.testing.assert_close(captured["out"][0], expect, atol=1e-4, rtol=1e-4)


def test_gal_gradcheck_float64():
    torch.manual_seed(0)
    cfg = tiny_config(embed_dim=8, num_heads=2, ffn_dim=8, prior_channels=2,
                      gal=GALConfig(num_occupied=4, detach_points=False))
    gal = GAL(cfg).double()
    prior = torch.zeros(1, 2, 6, 4, dtype=torch.float64)
    prior[0, 0, 1, 1] = prior[0, 1, 4, 2] = prior[0, 0, 5, 3] = 1.0
    q = torch.randn(1, 3, 8, dtype=torch.float64, requires_grad=True)
    pts = torch.rand(1, 3, 2, 3, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda q, p: gal(q, torch.zeros_like(q), p, prior), (q, pts))


def test_gal_no_occupied_cells_is_finite():
    cfg = tiny_config()
    gal = GAL(cfg)
    q = torch.randn(2, 3, cfg.embed_dim, requires_grad=True)
    out = gal(q, torch.zeros_like(q), torch.rand(2, 3, 11, 3), torch.zeros(2, cfg.prior_channels, 20, 10))
    out.sum().backward()
    assert torch.isfinite(out).all() and torch.isfinite(q.grad).all()


def test_cell_positions_agree_with_ipm_grid():
    """GAL's M_p of the prior grid are hgeo.ipm.bev_cell_centers in normalised coordinates."""
    from hgeo.ipm import bev_cell_centers
    from hgeo.models.coords import bev_cell_uv, to_normalized

    cfg = tiny_config()
    xy = bev_cell_centers()
    torch.testing.assert_close(bev_cell_uv(*xy.shape[:2]), to_normalized(xy, cfg))
