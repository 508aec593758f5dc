"""`hgeo sweep prepare` and `run` on tiny sweeps (real SUMO): the same segment seeds at every value,
the same bytes when prepared twice, the oracle at 1.0 on every value of a factor that changes the
images and of one that changes the scene itself, its known step under `eval.oracle_noise`, and
finished scores reused."""

from __future__ import annotations

import json

import pytest

from hgeo.cli import main
from hgeo.sweep.prepare import prepare
from hgeo.sweep.run import predictors, run_sweep
from hgeo.sweep.sweepfile import SweepError, load_sweep

from .conftest import HEAD, ROOT, write_sweep

FACTORS = {
    'traffic': 'key = "traffic.vehicles"\nvalues = [0, 12]\n',  # the images (occlusion), not the road
    'lanes': 'key = "road.lanes"\nvalues = [1, 2]\n',            # the scene itself: other networks, other GT
}


def _files(folder):
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob('*')) if p.is_file()}


@pytest.fixture(scope='module')
def prepared(sweep_dir):
    """`{factor: (sweep, data folder, sweep.json)}`."""
    out = {}
    for name, factor in FACTORS.items():
        sweep = load_sweep(write_sweep(sweep_dir, name, factor))
        data = sweep_dir / name / 'data'
        out[name] = (sweep, data, prepare(sweep, data, echo=lambda line: None))
    return out


def test_the_same_segment_seeds_at_every_value(prepared):
    for _sweep, data, summary in prepared.values():
        seeds = [s['segment_seeds'] for s in summary['sets'].values()]
        assert len(seeds) == 2 and seeds[0] == seeds[1] and len(seeds[0]) == 2
        assert json.loads((data / 'sweep.json').read_text()) == summary
    assert prepared['traffic'][2]['same_networks']          # only the traffic changed
    assert not prepared['lanes'][2]['same_networks']        # one lane more: another road


def test_the_factor_reaches_the_data(prepared):
    sweep, data, _ = prepared['lanes']
    lanes = [json.loads((data / v / 'val' / '00000' / 'segment.json').read_text())['params']['road']['lanes']
             for v in sweep.set_names]
    assert lanes == [1, 2]
    gt_counts = [len(json.loads(next((data / v / 'val' / '00000' / 'info').glob('*[0-9].json')).read_text())
                     ['annotation']['lane_centerline']) for v in sweep.set_names]
    assert gt_counts[1] > gt_counts[0]


def test_preparing_twice_gives_the_same_bytes(prepared, sweep_dir):
    sweep, data, _ = prepared['traffic']
    again = sweep_dir / 'traffic_again'
    prepare(sweep, again, echo=lambda line: None)
    first, second = _files(data), _files(again)
    assert first.keys() == second.keys() and len(first) > 20
    assert [k for k in first if first[k] != second[k]] == []


def test_oracle_is_one_at_every_value(prepared, sweep_dir):
    for name, (sweep, data, _) in prepared.items():
        rep = run_sweep(sweep, data, sweep_dir / name / 'results', predictors([], oracle=True),
                        echo=lambda line: None)
        points = rep['predictors']['oracle']['points']
        assert len(points) == 2
        for p in points:
            for metric in ('DET_l', 'TOP_ll', 'DET_t', 'OLS'):
                assert p['pooled'][metric] == pytest.approx(1.0), (name, p['value'], metric)
                assert p[metric]['mean'] == pytest.approx(1.0) and p[metric]['n'] == 2
        assert (sweep_dir / name / 'results' / f'{name}.png').stat().st_size > 1000


def test_resume_reuses_finished_scores(prepared, sweep_dir):
    sweep, data, _ = prepared['traffic']
    out = sweep_dir / 'traffic_resume'
    first = run_sweep(sweep, data, out, predictors([], oracle=True), echo=lambda line: None)
    assert first['counts'] == {'scored': 2, 'reused': 0}
    scores = out / 'scores' / 'oracle'
    kept = (scores / 'v0.json').stat().st_mtime_ns
    (scores / 'v1.json').unlink()  # as if the run had been killed before the last value
    second = run_sweep(sweep, data, out, predictors([], oracle=True), echo=lambda line: None)
    assert second['counts'] == {'scored': 1, 'reused': 1}
    assert (scores / 'v0.json').stat().st_mtime_ns == kept
    assert second['predictors'] == first['predictors']
    record = json.loads((scores / 'v0.json').read_text())  # a score made under another key is made again
    record['key'] = 'stale'
    (scores / 'v0.json').write_text(json.dumps(record))
    third = run_sweep(sweep, data, out, predictors([], oracle=True), echo=lambda line: None)
    assert third['counts'] == {'scored': 1, 'reused': 1}


def test_oracle_noise_gives_the_frechet_step(prepared, sweep_dir):
    """Every lane moved M metres: DET_l is the share of the 1, 2, 3 m Fréchet thresholds above M (one lane
    each way: no moved lane meets another lane of its direction)."""
    head = HEAD.replace('base = "tiny"', f'base = "{ROOT / "configs/sweeps/scenes/straight_one_lane.toml"}"')
    path = write_sweep(sweep_dir, 'noise', 'key = "eval.oracle_noise"\nvalues = [0.0, 0.5, 1.5, 2.5, 3.5]\n', head)
    sweep = load_sweep(path)
    assert sweep.set_names == ('base',) * 5
    data = sweep_dir / 'noise' / 'data'
    prepare(sweep, data, echo=lambda line: None)
    rep = run_sweep(sweep, data, sweep_dir / 'noise' / 'results', predictors([], oracle=True), echo=lambda line: None)
    det = [p['DET_l']['mean'] for p in rep['predictors']['oracle']['points']]
    assert det == pytest.approx([1.0, 1.0, 2 / 3, 1 / 3, 0.0], abs=1e-6)
    pooled = [p['pooled']['DET_l'] for p in rep['predictors']['oracle']['points']]
    assert pooled == pytest.approx(det, abs=1e-6)
    for p in rep['predictors']['oracle']['points']:  # a straight road has no traffic element: no DET_t per segment
        assert p['DET_t']['n'] == 0 and p['pooled']['DET_t'] == 1.0
        pooled = p['pooled']  # OLS = (DET_l + DET_t + sqrt(TOP_ll) + sqrt(TOP_lt)) / 4, with TOP_lt = 0
        assert p['OLS']['n'] == 0 and pooled['TOP_lt'] == 0.0
        assert pooled['OLS'] == pytest.approx((pooled['DET_l'] + 1 + pooled['TOP_ll'] ** 0.5) / 4)
    ckpt = sweep_dir / 'fake.pt'
    ckpt.write_bytes(b'not used')
    with pytest.raises(SweepError, match=r'eval\.oracle_noise .* scores only --oracle'):
        run_sweep(sweep, data, sweep_dir / 'noise' / 'results', predictors([f'm={ckpt}'], oracle=False))


def test_a_bad_scene_value_is_simdata_s_one_line_error(sweep_dir, capsys):
    path = write_sweep(sweep_dir, 'bad_value', 'key = "traffic.vehicles"\nvalues = [2, -1]\n')
    rc = main(['sweep', 'prepare', '--sweep', str(path), '--out', str(sweep_dir / 'bad_value' / 'data')])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and '\n' not in err
    assert err == (f'hgeo sweep prepare: {path}: sweep.factor.values[1]: v1/scene.toml: traffic.vehicles: '
                   'expected an integer or [min, max] in [0, 1000], got -1')
    assert not (sweep_dir / 'bad_value' / 'data' / 'v0' / 'val').exists()  # checked before any generation


def test_cli_run_needs_prepared_data_and_something_to_score(prepared, sweep_dir, capsys):
    sweep, data, _ = prepared['traffic']
    assert main(['sweep', 'run', '--sweep', str(sweep.path), '--data', str(data)]) == 2
    assert 'nothing to score' in capsys.readouterr().err
    assert main(['sweep', 'run', '--sweep', str(sweep.path), '--data', str(sweep_dir / 'none'), '--oracle']) == 2
    assert 'has no set v0' in capsys.readouterr().err
    out = sweep_dir / 'traffic_cli'
    assert main(['sweep', 'run', '--sweep', str(sweep.path), '--data', str(data), '--out', str(out), '--oracle']) == 0
    assert '2 scored, 0 reused' in capsys.readouterr().out
    assert main(['sweep', 'plot', '--sweep', str(sweep.path), '--out', str(out)]) == 0
    ckpt = sweep_dir / 'any.pt'
    ckpt.write_bytes(b'unused')
    assert main(['sweep', 'run', '--sweep', str(sweep.path), '--data', str(data), '--out', str(out),
                 '--ckpt', str(ckpt)]) == 2
    assert 'has no rendered images' in capsys.readouterr().err
