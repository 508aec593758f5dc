"""configs/experiments/*.toml: the learning curves' presets and run configs, read by the protocol
reader of `hgeo experiment` (`hgeo.experiment.protocol`), which benchmarks/learning_curve.py uses."""

from pathlib import Path

import pytest

from hgeo.experiment.protocol import ProtocolError, load_protocol, scene_path

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize('name', ['cpu', 'gpu'])
def test_protocols_load(name):
    from simdata.config import load_scene

    proto = load_protocol(ROOT / 'configs' / 'experiments' / f'{name}.toml')
    assert {'straight', 't_junction', 'crossroad'} <= set(proto.presets)
    run = proto.config()
    assert not run.model.gal.enabled and not run.model.gcl.gad and not run.model.gcl.contrastive  # the baseline
    assert run.model.num_queries >= run.data.max_lanes
    for preset in proto.presets.values():
        if preset.scene.endswith('.toml'):
            assert (ROOT / preset.scene).is_file()
            assert tuple(load_scene(scene_path(preset.scene)).rig.image_size) == tuple(run.data.image_size)


def test_overrides_and_errors(tmp_path):
    proto = load_protocol(ROOT / 'configs' / 'experiments' / 'cpu.toml')
    cfg = proto.config({'model.cross_attention': 'global', 'train.lr': 1e-3, 'train.steps': 7}, '--set')
    assert cfg.model.cross_attention == 'global' and cfg.train.lr == 1e-3 and cfg.train.steps == 7
    with pytest.raises(ProtocolError, match=r'cpu\.toml --set: unknown key model\.nope'):
        proto.config({'model.nope': 1}, '--set')
    text = (ROOT / 'configs' / 'experiments' / 'smoke.toml').read_text()
    bad = tmp_path / 'bad.toml'
    bad.write_text(text.replace('[experiment]\n', '[experiment]\nevery = 0\n', 1))
    with pytest.raises(ProtocolError, match=r'bad\.toml: experiment\.every: expected an integer >= 1, got 0$'):
        load_protocol(bad)
    bad.write_text(text.replace('[experiment]\n', '[experiment]\nconst_frame = 8\n', 1))
    with pytest.raises(ProtocolError, match=r'bad\.toml: unknown key experiment\.const_frame \(known: '):
        load_protocol(bad)


def test_cpu960_protocol():
    """The 960-network protocol: its baseline is the refined decoder from the cameras, GAL and GCL off,
    and its val split is the cpu protocol's, so the two protocols' scores compare."""
    cpu = load_protocol(ROOT / 'configs' / 'experiments' / 'cpu.toml')
    proto = load_protocol(ROOT / 'configs' / 'experiments' / 'cpu960.toml')
    run = proto.config()
    assert not run.model.gal.enabled and not run.model.gcl.gad and not run.model.gcl.contrastive
    assert run.model.bev_input == 'cameras' and run.model.decoder == 'refine'
    assert run.model.bev_neck == 4 and run.model.bev_seg
    assert run.model.loss_weights.lane_pts == run.model.matcher.lane_pts == 50.0
    assert run.model.num_queries >= run.data.max_lanes
    assert run.data == cpu.config().data
    train = proto.splits['train']
    assert (train.segments, train.frames) == (960, 1) and train.seed != cpu.splits['val'].seed
    assert proto.splits['val'] == cpu.splits['val']
    assert proto.seeds == 5 and {'core', 'loss_weights', 'decoder'} <= set(proto.tables)
    topologic = proto.tables['decoder'].rows['topologic'].config
    assert topologic['model.decoder'] == 'topologic' and topologic['model.bev_neck'] == 0
    assert not topologic['model.bev_seg'] and topologic['model.loss_weights.lane_pts'] == 10.0
