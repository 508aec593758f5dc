"""Lane topology as TopoLogic: geometry in metres on detached points, similarity supervised at every
layer, fused adjacency for the next layer's directed GCN, lane-TE message passing."""

import math

import torch

from hgeo.models import Criterion, HungarianMatcher, TopoModel, tiny_config
from hgeo.models.criterion import total_loss
from hgeo.models.topology import LaneGCN, TopologyFusion

from .conftest import fake_batch


def _lanes(starts, ends):
    """(1, Q, 11, 3) metres, straight from start to end."""
    t = torch.linspace(0, 1, 11)[:, None]
    return torch.stack([torch.tensor(s) + t * (torch.tensor(e) - torch.tensor(s)) for s, e in zip(starts, ends)])[None]


def test_geometric_topology_in_metres_p2_w10_diagonal_masked_detached():
    fusion = TopologyFusion()
    # lane 0 ends where lane 1 starts; lane 2 starts 3 m from lane 0's end
    pts = _lanes([(0.0, 0.0, 0.0), (10.0, 0.0, 0.0), (10.0, 3.0, 0.0)],
                 [(10.0, 0.0, 0.0), (20.0, 0.0, 0.0), (20.0, 3.0, 0.0)]).requires_grad_(True)
    T = fusion.geometric(pts)
    assert math.isclose(T[0, 0, 1].item(), 1.0, rel_tol=1e-4)
    assert math.isclose(T[0, 0, 2].item(), math.exp(-9.0 / 10.0), rel_tol=1e-4)  # exp(-d^2 / 10), d = 3 m
    assert torch.all(torch.diagonal(T[0]) == 0)
    sim = torch.zeros(1, 3, 3, requires_grad=True)
    _, A = fusion(sim, pts)
    A.sum().backward()
    assert pts.grad is None and sim.grad is None  # geometry and similarity are detached in the adjacency
    assert fusion._p.grad is not None and fusion._l1.grad is not None


def test_gcn_has_separate_successor_and_predecessor_weights():
    torch.manual_seed(0)
    gcn = LaneGCN(8)
    q = torch.randn(1, 3, 8)
    A = torch.zeros(1, 3, 3)
    A[0, 0, 1] = 1.0  # 0 -> 1
    out, out_t = gcn(q, A), gcn(q, A.transpose(1, 2))
    assert not torch.allclose(out, out_t)  # direction matters (a symmetrised adjacency would not see it)
    assert gcn.fwd.weight.shape == gcn.bwd.weight.shape == (8, 8)


def test_similarity_is_supervised_at_every_layer_and_lanes_hear_the_traffic_elements():
    torch.manual_seed(0)
    cfg = tiny_config(decoder_layers=2)
    model = TopoModel(cfg)
    batch = fake_batch()
    out = model(batch)
    losses = Criterion(HungarianMatcher(cfg), cfg)(out, batch)
    assert losses["aux0_topo_ll"].item() > 0 and losses["aux0_topo_lt"].item() > 0
    losses["aux0_topo_ll"].backward(retain_graph=True)
    assert model.decoder.similarity[0].pair.out.weight.grad.abs().sum() > 0  # layer 1's similarity head
    model.zero_grad()
    total_loss(losses, cfg.loss_weights).backward()
    assert model.decoder.te_gcn[0].proj.weight.grad.abs().sum() > 0  # lane-TE messages take part
    # the traffic-element queries reach the second layer's lane predictions (and not the first's)
    D, Qt = cfg.embed_dim, cfg.num_te_queries
    bev = torch.randn(2, cfg.bev_h * cfg.bev_w, D)
    args = (bev, model.bev_encoder.pos[None], batch.prior_bev)
    a, _ = model.decoder(*args, torch.randn(2, Qt, D))
    b, _ = model.decoder(*args, torch.randn(2, Qt, D))
    assert torch.equal(a[0]["logits"], b[0]["logits"]) and not torch.allclose(a[1]["logits"], b[1]["logits"])
