import itertools
import math

import pytest
import torch

from hgeo.train.schedule import lr_factor, warmup_cosine


def test_warmup_then_cosine_values():
    total, warm, floor = 110, 10, 0.1
    assert lr_factor(0, total, warm, floor) == pytest.approx(0.1)
    assert lr_factor(4, total, warm, floor) == pytest.approx(0.5)
    assert lr_factor(9, total, warm, floor) == pytest.approx(1.0)
    assert lr_factor(10, total, warm, floor) == pytest.approx(1.0)
    mid = 10 + (total - 1 - 10) / 2
    assert lr_factor(mid, total, warm, floor) == pytest.approx(floor + (1 - floor) * 0.5)
    assert lr_factor(total - 1, total, warm, floor) == pytest.approx(floor)
    assert lr_factor(total + 50, total, warm, floor) == pytest.approx(floor)
    q = 10 + (total - 1 - 10) / 4
    assert lr_factor(q, total, warm, floor) == pytest.approx(floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi / 4)))


def test_no_warmup_starts_at_peak():
    assert lr_factor(0, 50, 0) == pytest.approx(1.0)
    assert lr_factor(49, 50, 0) == pytest.approx(0.0, abs=1e-12)


def test_scheduler_drives_optimizer_lr():
    p = torch.nn.Parameter(torch.zeros(1))
    opt = torch.optim.AdamW([p], lr=1.0)
    sched = warmup_cosine(opt, total_steps=20, warmup_steps=4, min_ratio=0.0)
    seen = []
    for _ in range(20):
        seen.append(opt.param_groups[0]['lr'])
        opt.step()
        sched.step()
    assert seen[:4] == pytest.approx([0.25, 0.5, 0.75, 1.0])
    assert seen[4] == pytest.approx(1.0)
    assert seen[-1] == pytest.approx(0.0, abs=1e-12)
    assert all(a >= b for a, b in itertools.pairwise(seen[4:]))
