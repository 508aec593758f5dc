"""Protocol files: the shipped ones load, rows are checked configs, errors name the file and key."""

from pathlib import Path

import pytest

from hgeo.experiment.protocol import ProtocolError, config_hash, flatten, load_protocol, resolve

ROOT = Path(__file__).resolve().parents[3]
SPLITS = """
[experiment.splits.train]
scene = "tiny"
segments = 1
frames = 2
seed = 1
[experiment.splits.val]
scene = "tiny"
segments = 1
frames = 2
seed = 2
[experiment.splits.ood]
scene = "roundabout"
segments = 1
frames = 2
seed = 3
"""


def _write(tmp_path, text):
    p = tmp_path / 'p.toml'
    p.write_text(text)
    return p


@pytest.mark.parametrize('name', ['smoke', 'cpu', 'cpu960', 'gpu'])
def test_shipped_protocols_load(name):
    p = load_protocol(name)
    assert p.path == ROOT / 'configs' / 'experiments' / f'{name}.toml' and len(p.hash) == 64
    assert set(p.splits) == {'train', 'val', 'ood'}
    assert len({s.seed for s in p.splits.values()}) == 3
    for table in p.tables.values():
        assert table.baseline in table.rows
        hashes = [config_hash({**r.config, 'u': r.untrained}) for r in table.rows.values()]
        assert len(set(hashes)) == len(hashes), f'{name} {table.name}: two rows are the same run'


def test_smoke_rows_are_overrides_of_the_baseline():
    p = load_protocol('smoke')
    core = p.table('core')
    assert list(core.rows) == ['baseline', 'gal'] and p.seeds == 2
    base, gal = core.rows['baseline'].config, core.rows['gal'].config
    assert not base['model.gal.enabled'] and gal['model.gal.enabled']
    assert {k for k in base if base[k] != gal[k]} == {'model.gal.enabled'}
    assert 'train.seed' not in base  # the seed is the run's, not the row's


def test_flatten_and_resolve():
    assert flatten({'model': {'gal': {'enabled': True}}, 'train.lr': 1e-3}) == {'model.gal.enabled': True,
                                                                                 'train.lr': 1e-3}
    assert resolve('cpu') == ROOT / 'configs' / 'experiments' / 'cpu.toml'


@pytest.mark.parametrize('table, match', [
    ('[experiment.tables.t.rows]\na = { "model.nope" = 1 }\n', r"experiment.tables.t.rows.a: unknown key model.nope \(known: "),
    ('[experiment.tables.t.rows]\na = { "model.num_heads" = 3 }\n', 'num_heads'),
    ('[experiment.tables.t.rows]\na = { untrained = 1 }\n', 'experiment.tables.t.rows.a.untrained'),
    ('[experiment.tables.t]\nbaseline = "b"\n[experiment.tables.t.rows]\na = {}\n', 'experiment.tables.t.baseline'),
    ('[experiment.tables.t]\ncolour = 1\n[experiment.tables.t.rows]\na = {}\n', 'unknown key experiment.tables.t.colour'),
])
def test_row_errors_name_the_file_and_key(tmp_path, table, match):
    p = _write(tmp_path, '[experiment]\n' + SPLITS + table)
    with pytest.raises(ProtocolError, match=match) as e:
        load_protocol(p)
    assert str(p) in str(e.value) and '\n' not in str(e.value)


@pytest.mark.parametrize('text, match', [
    ('[experiment]\nevry = 100\n' + SPLITS, r'unknown key experiment\.evry \(known: const_frames, every, name, presets, '),
    ('[experiment]\nevery = 0\n' + SPLITS, r'experiment\.every: expected an integer >= 1, got 0$'),
    ('[experiment]\nname = 3\n' + SPLITS, r'experiment\.name: expected a string, got 3$'),
    ('[experiment.presets.a]\nscene = "x"\ntrain_segments = 1\nframes = 1\n' + SPLITS,
     r'experiment\.presets\.a\.val_segments: missing \(expected an integer >= 1\)$'),
    ('[experiment]\n' + SPLITS.replace('[experiment.splits.train]\n', '[experiment.splits.train]\nsceen = "x"\n'),
     r'unknown key experiment\.splits\.train\.sceen'),
])
def test_experiment_table_errors_are_one_line_naming_the_file_and_key(tmp_path, text, match):
    p = _write(tmp_path, text)
    with pytest.raises(ProtocolError, match=match) as e:
        load_protocol(p)
    assert str(e.value).startswith(f'{p}: ') and '\n' not in str(e.value)


def test_learning_curve_presets_and_settings_are_read_with_the_protocol():
    p = load_protocol('cpu')
    assert {'straight', 't_junction', 'crossroad'} <= set(p.presets) and p.every == 100 and p.const_frames == 8
    assert p.presets['crossroad'].train_segments == 10 and p.presets['crossroad'].scene.endswith('cpu_crossroad.toml')
    gal = p.config({'model.gal.enabled': True, 'train.lr': 1e-3}, 'a row')
    assert gal.model.gal.enabled and gal.train.lr == 1e-3 and not p.config().model.gal.enabled
    with pytest.raises(ProtocolError, match=r'cpu\.toml a row: unknown key model\.nope \(known: '):
        p.config({'model.nope': 1}, 'a row')


def test_split_errors(tmp_path):
    with pytest.raises(ProtocolError, match='experiment.splits.val.seed: 1 with the scene of train'):
        load_protocol(_write(tmp_path, '[experiment]\n' + SPLITS.replace('seed = 2', 'seed = 1')))
    with pytest.raises(ProtocolError, match='experiment.splits.ood.segments: expected an integer >= 1'):
        load_protocol(_write(tmp_path, '[experiment]\n' + SPLITS.replace('segments = 1\nframes = 2\nseed = 3',
                                                                         'segments = 0\nframes = 2\nseed = 3')))
    with pytest.raises(ProtocolError, match='experiment.splits: expected the tables'):
        load_protocol(_write(tmp_path, '[experiment]\nseeds = 2\n'))
    with pytest.raises(ProtocolError, match='no such config file'):
        load_protocol(tmp_path / 'missing.toml')
    p = load_protocol(_write(tmp_path, '[experiment]\n' + SPLITS))
    with pytest.raises(ProtocolError, match='no table experiment.tables.core'):
        p.table('core')


@pytest.mark.parametrize('name', ['smoke', 'cpu', 'gpu'])
def test_splits_are_held_out_and_rendered_at_the_model_size(name):
    from simdata.config import load_scene

    p = load_protocol(name)
    scenes = {k: load_scene(s.scene_path) for k, s in p.splits.items()}
    assert p.splits['train'].scene == p.splits['val'].scene  # the same mixture, another seed
    assert not set(scenes['ood'].families.options) & set(scenes['train'].families.options)  # a family train never saw
    image_size = tuple(p.run['data']['image_size'])
    assert all(tuple(c.rig.image_size) == image_size for c in scenes.values())


def test_cpu_tables_are_the_papers():
    p = load_protocol('cpu')
    assert set(p.tables) == {'core', 'gal_position', 'loss_weights', 'gad_cl', 'controls', 'missing_views', 'decoder',
                             'ls_core', 'ls_gal_position', 'vm_core'}
    decoder = p.tables['decoder'].rows
    assert decoder['refine'].config['model.decoder'] == 'refine' and decoder['untrained'].untrained
    assert p.seeds >= 3 and p.tables['missing_views'].missing_views
    core = p.tables['core'].rows
    assert core['untrained'].untrained and core['gal_gcl'].config['model.gcl.contrastive']
    betas = sorted(r.config['model.loss_weights.beta'] for n, r in p.tables['loss_weights'].rows.items()
                   if n.startswith('beta'))
    assert betas == [0.001, 0.01, 0.1, 1.0]
    assert [r.config['model.gal.layers'] for n, r in p.tables['gal_position'].rows.items() if n != 'baseline'] \
        == [[1], [3], [5], [1, 3, 5]]


def test_cpu_vector_map_table_builds_vector_map_models():
    """vm_core: every row a valid vector-map run config; GAL and streaming each on and off, the learned prior."""
    from hgeo.experiment.tasks import METRICS, task_of
    from hgeo.train.config import Config

    p = load_protocol('cpu')
    rows = p.tables['vm_core'].rows
    for name, row in rows.items():
        cfg = Config.from_flat(row.config)
        assert cfg.model.task == 'vectormap' and cfg.model.decoder == 'refine' and task_of(row.config) == 'vectormap', name
    on = {n: (r.config['model.gal.enabled'], r.config['model.vectormap.streaming']) for n, r in rows.items()}
    assert {on['vm_baseline'], on['vm_gal'], on['vm_stream'], on['vm_gal_stream']} == {
        (False, False), (True, False), (False, True), (True, True)}
    assert rows['vm_gal_learned'].config['data.prior.source'] == 'learned' and rows['vm_untrained'].untrained
    assert METRICS['vectormap'] == ('AP_ped', 'AP_div', 'AP_boun', 'mAP')


def test_cpu_lane_segment_tables_build_lane_segment_models():
    """ls_core and ls_gal_position: every row a valid lane-segment run config; the GAL / GCL switches."""
    from hgeo.train.config import Config

    p = load_protocol('cpu')
    for table in ('ls_core', 'ls_gal_position'):
        for name, row in p.tables[table].rows.items():
            cfg = Config.from_flat(row.config)
            assert cfg.model.task == 'lanesegment' and cfg.model.decoder == 'refine', (table, name)
    core = p.tables['ls_core'].rows
    assert not core['ls_baseline'].config['model.gal.enabled'] and not core['ls_baseline'].config['model.gcl.gad']
    assert core['ls_gal_gcl'].config['model.gal.enabled'] and core['ls_gal_gcl'].config['model.gcl.contrastive']
    assert core['ls_untrained'].untrained
    assert [r.config['model.gal.layers'] for n, r in p.tables['ls_gal_position'].rows.items() if n != 'ls_baseline'] \
        == [[1], [3], [5], [1, 3, 5]]


class TestConfigHash:
    def test_a_key_at_its_default_leaves_the_hash_alone(self):
        """A new switch whose default keeps the old behaviour must not invalidate finished runs."""
        from hgeo.train.config import Config

        flat = Config().flat()
        old = {k: v for k, v in flat.items() if k != 'model.bev_input'}
        assert config_hash({**old, 'model.bev_input': flat['model.bev_input']}) == config_hash(old)

    def test_a_changed_value_changes_the_hash(self):
        base = {'model.gal.enabled': False, 'data': 'abc'}
        assert config_hash(base) != config_hash({**base, 'model.gal.enabled': True})
        assert config_hash(base) != config_hash({**base, 'model.bev_input': 'prior'})
        assert config_hash(base) != config_hash({**base, 'data': 'abd'})

    def test_tuples_and_lists_hash_alike(self):
        assert config_hash({'model.gal.layers': (1, 3)}) == config_hash({'model.gal.layers': [1, 3]})
