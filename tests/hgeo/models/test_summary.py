"""hgeo.models.summary: parameter counts per module add up to the model's, at either depth."""

from torch import nn

from hgeo.models import GALConfig, TopoModel, parameter_counts, tiny_config


def test_counts_of_a_small_module_by_hand():
    model = nn.Sequential(nn.Linear(3, 4), nn.Sequential(nn.Linear(4, 2), nn.LayerNorm(2)))
    model.register_parameter("scale", nn.Parameter(nn.init.ones_(nn.Linear(1, 5).weight)))  # 5 own parameters
    lin1, lin2, norm = 3 * 4 + 4, 4 * 2 + 2, 2 + 2
    assert parameter_counts(model) == {"0": lin1, "1": lin2 + norm, "(own)": 5, "total": lin1 + lin2 + norm + 5}
    deep = parameter_counts(model, depth=2)
    assert deep["1.0"] == lin2 and deep["1.1"] == norm and deep["total"] == lin1 + lin2 + norm + 5


def test_topo_model_parts_add_up_and_follow_the_config():
    counts = parameter_counts(TopoModel(tiny_config()))
    assert counts["total"] == sum(v for k, v in counts.items() if k != "total")
    assert {"backbone", "bev_encoder", "decoder", "te_head", "projection"} <= set(counts)
    no_gal = parameter_counts(TopoModel(tiny_config(gal=GALConfig(enabled=False))), depth=2)
    with_gal = parameter_counts(TopoModel(tiny_config()), depth=2)
    assert with_gal["decoder.gal"] > 0 and no_gal.get("decoder.gal", 0) == 0
    assert with_gal["total"] - no_gal["total"] == with_gal["decoder.gal"]  # GAL's parameters, nothing else
