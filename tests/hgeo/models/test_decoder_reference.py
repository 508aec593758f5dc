"""The centerline model's outputs for fixed seeds, against values recorded from the decoder before
its refinement loop became the shared core (``hgeo.models.decoder_core``): the sum and the absolute
sum of every output tensor, for each reference scheme and query-group option."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from hgeo.models import TopoModel, tiny_config
from hgeo.models.config import DenoiseConfig, GCLConfig, OneToManyConfig
from hgeo.models.denoising import noised_lanes

from .conftest import fake_batch

REFERENCE = json.loads((Path(__file__).parent / "data" / "centerline_decoder_reference.json").read_text())
VARIANTS = {
    "topologic": {},
    "topologic_nogad": {"gcl": GCLConfig(gad=False, proj_dim=16)},
    "refine": {"decoder": "refine"},
    "refine_nogad": {"decoder": "refine", "gcl": GCLConfig(gad=False, proj_dim=16)},
    "refine_o2m_dn": {"decoder": "refine", "one_to_many": OneToManyConfig(queries=4), "denoise": DenoiseConfig(groups=2)},
    "refine_global": {"decoder": "refine", "cross_attention": "global"},
}


def _outputs(kw: dict) -> dict[str, torch.Tensor]:
    torch.manual_seed(0)
    cfg = tiny_config(**kw)
    model = TopoModel(cfg).train()
    batch = fake_batch()
    dn = (noised_lanes(batch.lanes, batch.lane_valid, cfg.denoise, cfg, torch.Generator().manual_seed(1))
          if cfg.denoise.groups else None)
    with torch.no_grad():
        out = model(batch, dn) if dn is not None else model(batch)
    flat = {k: v for k, v in out.items() if torch.is_tensor(v)}
    for i, aux in enumerate(out["aux"]):
        flat |= {f"aux{i}.{k}": v for k, v in aux.items()}
    return flat


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_outputs_match_the_recorded_values(name):
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        got = _outputs(VARIANTS[name])
    finally:
        torch.set_num_threads(threads)
    want = REFERENCE[name]
    assert sorted(got) == sorted(want)
    for key, (total, absolute) in want.items():
        v = got[key].double()
        assert float(v.sum()) == pytest.approx(total, rel=1e-4, abs=1e-4), key
        assert float(v.abs().sum()) == pytest.approx(absolute, rel=1e-4, abs=1e-4), key
