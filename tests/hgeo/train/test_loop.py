"""Loop tests with the stand-in model (tests/hgeo/train/standin.py): exact resume, NaN stop."""


import pytest
import torch

from hgeo.train.checkpoint import load_checkpoint
from hgeo.train.config import Config, TrainConfig
from hgeo.train.errors import NonFiniteLoss, TrainingError
from hgeo.train.loop import Harness, train_with

from .standin import StandInCriterion, StandInModel, SyntheticDataset, standin_factory


def _cfg(**train):
    base = Config.from_dict({})
    kw = {'steps': 7, 'batch_size': 2, 'lr': 1e-2, 'warmup_steps': 2, 'log_interval': 1, 'ckpt_interval': 100, 'seed': 3}
    kw.update(train)
    return base.replace_train(**kw)


def _train(cfg, out, *, dataset, stop_after=None, model_factory=standin_factory, **kw):
    """`train_with` on the stand-ins: `dataset` and `model_factory` in place of a data folder and the model."""
    return train_with(Harness(stop_after, model_factory, dataset), cfg, None, out, **kw)


def _losses(run):
    from hgeo.train.run_log import training_rows

    return {r['step']: r['loss'] for r in training_rows(run)}


def test_resume_continues_exactly(tmp_path):
    cfg = _cfg()
    ds = SyntheticDataset(5)  # 3 batches per epoch: the stop falls mid-epoch
    full = tmp_path / 'full'
    _train(cfg, full, dataset=ds, progress=False)
    part = tmp_path / 'part'
    r = _train(cfg, part, stop_after=4, dataset=ds, progress=False)
    assert r['step'] == 4 and load_checkpoint(part / 'last.pt')['step'] == 4
    _train(cfg, part, resume=True, dataset=ds, progress=False)
    a, b = _losses(full), _losses(part)
    assert sorted(b) == list(range(1, 8))
    for step in range(1, 8):
        assert a[step] == b[step], step  # bit-identical, including the next step after the resume
    sa, sb = load_checkpoint(full / 'last.pt'), load_checkpoint(part / 'last.pt')
    for k in sa['model']:
        assert torch.equal(sa['model'][k], sb['model'][k])
    assert sa['config'] == cfg.flat() and sa['git_revision']


def test_a_new_run_into_an_old_run_folder_starts_its_log_afresh(tmp_path):
    """metrics.jsonl holds this run's steps only: a fresh run into the folder of an older (longer) run
    replaces its log; --resume appends to it."""
    ds = SyntheticDataset(4)
    _train(_cfg(steps=5, seed=1), tmp_path, dataset=ds, progress=False)
    _train(_cfg(steps=3), tmp_path, dataset=ds, progress=False)
    assert sorted(_losses(tmp_path)) == [1, 2, 3]
    fresh = _losses(tmp_path)
    _train(_cfg(steps=3), tmp_path / 'alone', dataset=ds, progress=False)
    assert _losses(tmp_path / 'alone') == fresh  # the old run's lines are gone, not merely outnumbered
    _train(_cfg(steps=5), tmp_path / 'alone', stop_after=3, dataset=ds, progress=False)
    _train(_cfg(steps=5), tmp_path / 'alone', resume=True, dataset=ds, progress=False)
    assert sorted(_losses(tmp_path / 'alone')) == [1, 2, 3, 4, 5]


def test_resume_refuses_a_different_config(tmp_path):
    ds = SyntheticDataset(4)
    _train(_cfg(steps=2), tmp_path, dataset=ds, progress=False)
    with pytest.raises(TrainingError, match='train.lr'):
        _train(_cfg(steps=2, lr=5e-3), tmp_path, resume=True, dataset=ds, progress=False)
    with pytest.raises(TrainingError, match='no checkpoint'):
        _train(_cfg(), tmp_path / 'none', resume=True, dataset=ds)


class _NanAfter(StandInCriterion):
    def __init__(self, good_steps):
        super().__init__()
        self.calls, self.good = 0, good_steps

    def forward(self, outputs, batch):
        self.calls += 1
        losses = super().forward(outputs, batch)
        if self.calls > self.good:
            losses['lane_pts'] = losses['lane_pts'] * float('nan')
        return losses


def test_nan_loss_stops_and_keeps_last_good_checkpoint(tmp_path):
    factory = lambda mc: (StandInModel(mc), _NanAfter(3), None)
    cfg = _cfg(steps=10, ckpt_interval=2)
    with pytest.raises(NonFiniteLoss) as e:
        _train(cfg, tmp_path, model_factory=factory, dataset=SyntheticDataset(4), progress=False)
    msg = str(e.value)
    assert 'loss is nan at step 4' in msg and 'lane_pts=nan' in msg and 'last.pt (step 2)' in msg
    state = load_checkpoint(tmp_path / 'last.pt')
    assert state['step'] == 2
    assert all(torch.isfinite(v).all() for v in state['model'].values())
    assert max(_losses(tmp_path)) == 3


def test_epochs_set_the_run_length(tmp_path):
    cfg = _cfg(steps=1, epochs=2, batch_size=2)
    r = _train(cfg, tmp_path, dataset=SyntheticDataset(5), progress=False)
    assert r['step'] == 6


def test_train_config_rejects_bad_values():
    with pytest.raises(ValueError, match='train.lr'):
        TrainConfig(lr=0)


class _FailingAt(SyntheticDataset):
    """Frame `bad` cannot be read (as a missing image file) once `after` items were served."""

    def __init__(self, n, bad, after=0):
        super().__init__(n)
        self.bad, self.after, self.served = bad, after, 0

    def __getitem__(self, i):
        self.served += 1
        if i == self.bad and self.served > self.after:
            raise FileNotFoundError(f'frame {i}: image missing')
        return super().__getitem__(i)


def test_start_up_failure_leaves_nothing(tmp_path):
    run = tmp_path / 'run'
    with pytest.raises(TrainingError, match='cannot load the first training frame'):
        _train(_cfg(), run, dataset=_FailingAt(4, bad=0), progress=False)
    assert not run.exists()
    run.mkdir()  # an existing folder is left as it was
    with pytest.raises(TrainingError, match='image missing'):
        _train(_cfg(), run, dataset=_FailingAt(4, bad=0), progress=False)
    assert list(run.iterdir()) == []

    class _Broken(StandInModel):
        def forward(self, batch):
            raise RuntimeError('shape mismatch')

    with pytest.raises(RuntimeError, match='shape mismatch'):  # the first step fails: the step-0 files go too
        _train(_cfg(), tmp_path / 'r2', model_factory=lambda mc: (_Broken(mc), StandInCriterion(), None),
              dataset=SyntheticDataset(4), progress=False)
    assert not (tmp_path / 'r2').exists()


def test_later_failure_keeps_the_last_good_checkpoint(tmp_path):
    cfg = _cfg(steps=10, ckpt_interval=2, batch_size=1)
    ds = _FailingAt(4, bad=2, after=4)  # frames 0-3 load in the first epoch; frame 2 fails in the second
    with pytest.raises(TrainingError) as e:
        _train(cfg, tmp_path, dataset=ds, progress=False)
    msg = str(e.value)
    good = load_checkpoint(tmp_path / 'last.pt')['step']
    assert 'FileNotFoundError: frame 2: image missing' in msg and f'last.pt (step {good})' in msg
    assert 4 <= good < 8 and good % 2 == 0 and '\n' not in msg


@pytest.mark.parametrize('key,bad', [('drop_views', 1.5), ('bev_half_turn', -0.1)])
def test_batch_randomisation_changes_what_the_model_sees_and_resumes_exactly(tmp_path, key, bad):
    """`train.drop_views` zeroes one view of a sample, `train.bev_half_turn` turns its GT lanes: both
    drawn per step, so that a resumed run repeats the losses of an uninterrupted one."""
    ds = SyntheticDataset(5)
    runs = {}
    for name, p in (('none', 0.0), ('all', 1.0), ('half', 0.5)):
        _train(_cfg(steps=6, **{key: p}), tmp_path / name, dataset=ds, progress=False)
        runs[name] = _losses(tmp_path / name)
    assert runs['none'][1] != runs['all'][1]  # every sample changed from the first step
    if key == 'bev_half_turn':
        assert runs['half'] != runs['none'] and runs['half'] != runs['all']
    part = tmp_path / 'part'
    _train(_cfg(steps=6, **{key: 0.5}), part, stop_after=3, dataset=ds, progress=False)
    _train(_cfg(steps=6, **{key: 0.5}), part, resume=True, dataset=ds, progress=False)
    assert _losses(part) == runs['half']
    with pytest.raises(ValueError, match=f'train.{key}'):
        TrainConfig(**{key: bad})


def test_bev_half_turn_is_refused_for_other_tasks():
    with pytest.raises(ValueError, match="train.bev_half_turn.*lanesegment"):
        Config.from_dict({'model': {'task': 'lanesegment', 'decoder': 'refine', 'num_points': 10},
                          'train': {'bev_half_turn': 0.5}})


def test_backbone_lr_multiplier():
    from hgeo.train.param_groups import param_groups

    class Net(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.backbone = torch.nn.Linear(2, 2)
            self.head = torch.nn.Linear(2, 2)

    groups = param_groups(Net(), TrainConfig(lr=1e-3, backbone_lr_mult=0.1, weight_decay=0.5))
    by_lr = {}
    for g in groups:
        by_lr.setdefault(g['lr'], []).extend(g['params'])
    net_params = sum(len(g['params']) for g in groups)
    assert net_params == 4 and len(by_lr[1e-3]) == 2 and abs(min(by_lr) - 1e-4) < 1e-12
    assert {g['weight_decay'] for g in groups} == {0.0, 0.5}


def _batch(ds, idx):
    from hgeo.data import collate
    return collate([ds[i] for i in idx])


def test_step_updates_the_state_once_and_a_bad_step_changes_nothing(tmp_path):
    from hgeo.train.distributed import Dist
    from hgeo.train.loop import _wrap, start, step

    cfg = _cfg()
    ds = SyntheticDataset(4)
    torch.manual_seed(0)
    state = start(cfg, Dist(), torch.device('cpu'), total=7, model_factory=standin_factory)
    _wrap(state, cfg.train)  # no DDP, no compile, no AMP on CPU: the bare model
    before = {k: v.clone() for k, v in state.model.state_dict().items()}
    done = step(state, _batch(ds, [0, 1]), cfg.train)
    assert state.step == 1 and set(done.losses) == {'lane_cls', 'lane_pts'}
    assert float(done.loss.detach()) == pytest.approx(sum(float(v.detach()) for v in done.losses.values()))
    assert 0 < done.lr < cfg.train.lr  # the first step of the warmup
    assert any(not torch.equal(before[k], v) for k, v in state.model.state_dict().items())
    state.criterion = _NanAfter(0)
    kept = {k: v.clone() for k, v in state.model.state_dict().items()}
    with pytest.raises(NonFiniteLoss, match=r'loss is nan at step 2 .*; stopped, no checkpoint written'):
        step(state, _batch(ds, [2, 3]), cfg.train)
    assert state.step == 1 and all(torch.equal(kept[k], v) for k, v in state.model.state_dict().items())


def test_start_continues_a_checkpoint(tmp_path):
    from hgeo.train.distributed import Dist
    from hgeo.train.loop import start

    cfg = _cfg(steps=4)
    _train(cfg, tmp_path, dataset=SyntheticDataset(4), progress=False)
    saved = load_checkpoint(tmp_path / 'last.pt')
    state = start(cfg, Dist(), torch.device('cpu'), total=4, saved=saved, model_factory=standin_factory)
    assert state.step == 4 and state.scheduler.last_epoch == 4
    assert all(torch.equal(saved['model'][k], v) for k, v in state.model.state_dict().items())


class _Uncached(SyntheticDataset):
    """Frames whose prior is computed at every load (as `OpenLaneDataset.uncached_priors` reports)."""

    root = 'DATA'

    def uncached_priors(self):
        return len(self)


def test_training_without_a_prior_cache_warns_once(tmp_path, capsys):
    _train(_cfg(steps=3), tmp_path / 'a', dataset=_Uncached(4), progress=False)
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith('warning:')]
    assert len(err) == 1 and '4 of 4 training frames' in err[0] and 'hgeo prior DATA' in err[0]
    _train(_cfg(steps=3), tmp_path / 'b', dataset=SyntheticDataset(4), progress=False)
    _train(_cfg(steps=3, cache_in_memory=True), tmp_path / 'c', dataset=_Uncached(4), progress=False)
    assert 'warning:' not in capsys.readouterr().err  # a cached prior, or the frames kept in memory
