"""hgeo.models.positional: the DETR sine encoding, by its definition."""

import math

import pytest
import torch

from hgeo.models.positional import SinePosEmbed, grid_sine_2d, sine_embed


def test_sine_embed_interleaves_sin_and_cos_per_coordinate():
    pos = torch.tensor([[0.0, 0.25]])
    emb = sine_embed(pos, 4, temperature=100.0)
    assert emb.shape == (1, 8)
    # coordinate 0.0: sin 0 = 0, cos 0 = 1 at both frequencies
    torch.testing.assert_close(emb[0, :4], torch.tensor([0.0, 1.0, 0.0, 1.0]))
    # coordinate 0.25: angles 2 pi 0.25 / 100^(0/4) and 2 pi 0.25 / 100^(2/4)
    a0, a1 = 2 * math.pi * 0.25, 2 * math.pi * 0.25 / 10.0
    torch.testing.assert_close(emb[0, 4:], torch.tensor([math.sin(a0), math.cos(a0), math.sin(a1), math.cos(a1)]))
    with pytest.raises(ValueError, match="even"):
        sine_embed(pos, 3)


def test_grid_encoding_is_row_major_and_distinct():
    h, w, dim = 3, 5, 8
    grid = grid_sine_2d(h, w, dim)
    assert grid.shape == (h * w, dim)
    assert torch.cdist(grid, grid).add(torch.eye(h * w)).min() > 0  # every cell has its own code
    # the first half encodes the row (y): equal along a row, different between rows
    rows = grid[:, : dim // 2].view(h, w, dim // 2)
    assert torch.equal(rows[:, :1].expand_as(rows), rows) and not torch.equal(rows[0], rows[1])
    with pytest.raises(ValueError, match="divisible by 4"):
        grid_sine_2d(2, 2, 6)


def test_sine_pos_embed_maps_k_coordinates_to_dim():
    torch.manual_seed(0)
    mod = SinePosEmbed(in_dims=3, dim=16, num_feats=8)
    pts = torch.rand(2, 5, 3)
    out = mod(pts)
    assert out.shape == (2, 5, 16)
    torch.testing.assert_close(out[1, 2], mod(pts[1:2, 2:3])[0, 0])  # point by point
