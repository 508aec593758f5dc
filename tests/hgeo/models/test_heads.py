"""hgeo.models.heads: the traffic-element head's outputs (no-object class last, boxes in the unit
square) and each frame decoded from its own front-camera features."""

import torch

from hgeo.models import tiny_config
from hgeo.models.heads import TEHead


def test_te_head_outputs_and_batch_independence():
    torch.manual_seed(0)
    cfg = tiny_config()
    head = TEHead(cfg).eval()
    front = torch.randn(3, cfg.embed_dim, 5, 9)
    logits, boxes, q = head(front)
    Qt = cfg.num_te_queries
    assert logits.shape == (3, Qt, cfg.num_te_classes + 1) and boxes.shape == (3, Qt, 4)
    assert q.shape == (3, Qt, cfg.embed_dim)
    assert ((boxes > 0) & (boxes < 1)).all()  # normalised cxcywh
    one = head(front[2:3])
    torch.testing.assert_close(logits[2:3], one[0])
    torch.testing.assert_close(boxes[2:3], one[1])
    moved = head(front.roll(1, dims=-1))[0]  # the memory carries its position: moving the image moves the answer
    assert not torch.allclose(moved, logits)
