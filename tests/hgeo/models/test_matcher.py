import torch

from hgeo.models import HungarianMatcher, tiny_config


def test_batched_equals_per_sample_lanes_and_tes():
    torch.manual_seed(0)
    cfg = tiny_config()
    m = HungarianMatcher(cfg)
    B, Q, N, Qt, T = 4, 8, 5, 4, 3
    logits = torch.randn(B, Q)
    points = torch.randn(B, Q, 11, 3) * 20
    gt = torch.randn(B, N, 11, 3) * 20
    valid = torch.tensor([[1, 1, 0, 1, 0], [0, 0, 0, 0, 0], [1, 1, 1, 1, 1], [0, 1, 0, 0, 0]], dtype=torch.bool)
    batched = m.match_lanes(logits, points, gt, valid)
    for b in range(B):
        cols = valid[b].nonzero().flatten()
        pi, gi = m.match_lane_single(logits[b], points[b], gt[b, cols])
        assert torch.equal(batched[b][0], pi) and torch.equal(batched[b][1], cols[gi])
        assert len(pi) == min(Q, len(cols))
    assert batched[1][0].numel() == 0 and batched[1][1].numel() == 0
    te_logits = torch.randn(B, Qt, 14)
    boxes = torch.rand(B, Qt, 4) * 0.5 + 0.1
    gt_boxes = torch.rand(B, T, 4) * 0.5 + 0.1
    labels = torch.randint(0, 13, (B, T))
    tvalid = torch.tensor([[1, 0, 1], [0, 0, 0], [1, 1, 1], [1, 1, 1]], dtype=torch.bool)
    tb = m.match_tes(te_logits, boxes, gt_boxes, labels, tvalid)
    for b in range(B):
        cols = tvalid[b].nonzero().flatten()
        pi, gi = m.match_te_single(te_logits[b], boxes[b], gt_boxes[b, cols], labels[b, cols])
        assert torch.equal(tb[b][0], pi) and torch.equal(tb[b][1], cols[gi])


def test_perfect_predictions_match_identity_and_empty_gt(batch):
    cfg = tiny_config()
    m = HungarianMatcher(cfg)
    B, N = batch.lanes.shape[:2]
    points = torch.zeros(B, 8, 11, 3)
    points[:, 5:5 + N] = batch.lanes  # queries 5.. hold the GT
    out = m.match_lanes(torch.zeros(B, 8), points, batch.lanes, batch.lane_valid)
    for b in range(B):
        n = int(batch.lane_valid[b].sum())
        assert out[b][0].tolist() == list(range(5, 5 + n)) and out[b][1].tolist() == list(range(n))
    empty = m.match_lanes(torch.zeros(B, 8), points, batch.lanes[:, :0], batch.lane_valid[:, :0])
    assert all(p.numel() == 0 and g.numel() == 0 for p, g in empty)
    te_empty = m.match_tes(torch.zeros(B, 4, 14), torch.rand(B, 4, 4), torch.zeros(B, 0, 4),
                           torch.zeros(B, 0, dtype=torch.long), torch.zeros(B, 0, dtype=torch.bool))
    assert all(p.numel() == 0 for p, _ in te_empty)
