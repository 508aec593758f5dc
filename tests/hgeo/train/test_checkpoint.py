"""Checkpoints load with weights_only=True: a hostile file runs nothing, other files say how to convert."""

import json
import os
import random
import subprocess
import sys

import numpy as np
import pytest
import torch

from hgeo.cli import main
from hgeo.train.checkpoint import (
    CheckpointError,
    convert_checkpoint,
    load_checkpoint,
    rng_state,
    save_checkpoint,
    set_rng_state,
)
from hgeo.train.config import Config


class RunsCommand:
    def __init__(self, command):
        self.command = command

    def __reduce__(self):
        return os.system, (self.command,)


def _state(**changes):
    model = torch.nn.Linear(3, 2)
    state = {'model': model.state_dict(), 'optimizer': None, 'scheduler': None, 'step': 5, 'rng': rng_state(),
             'config': Config.from_dict({}).flat(), 'git_revision': 'abc', 'extra': {}}
    state.update(changes)
    return state


def _draws():
    return random.random(), float(np.random.random()), float(torch.rand(1))


def test_a_saved_checkpoint_needs_no_allow_list_and_restores_the_rng(tmp_path):
    model = torch.nn.Linear(3, 2)
    opt = torch.optim.SGD(model.parameters(), lr=0.1)
    path = tmp_path / 'last.pt'
    save_checkpoint(path, model=model, optimizer=opt, scheduler=None, step=3, config_flat={'a.b': [1, 2]},
                    revision='r', rng_ranks=[rng_state(), rng_state()])
    expected = _draws()
    raw = torch.load(path, weights_only=True)  # plain torch, no safe globals
    assert raw['step'] == 3 and raw['config'] == {'a.b': [1, 2]}
    set_rng_state(load_checkpoint(path)['rng'])
    assert _draws() == expected


def test_a_numpy_rng_array_gets_the_convert_hint_and_convert_restores_the_rng(tmp_path):
    old = _state()
    old['rng']['numpy'] = np.random.get_state()  # a uint32 array: not allowed by weights_only
    path, new = tmp_path / 'old.pt', tmp_path / 'new.pt'
    torch.save(old, path)
    with pytest.raises(CheckpointError, match=r'if the file is your own, convert it'):
        load_checkpoint(path)
    convert_checkpoint(path, new)
    expected = _draws()
    state = load_checkpoint(new)
    set_rng_state(state['rng'])
    assert _draws() == expected and state['step'] == 5


def test_a_hostile_checkpoint_runs_nothing(tmp_path):
    marker = tmp_path / 'marker'
    path = tmp_path / 'evil.pt'
    torch.save(_state(extra={'x': RunsCommand(f'touch {marker}')}), path)
    with pytest.raises(CheckpointError, match=r"refused to load checkpoint .*evil\.pt: it holds the global "
                                              r"(posix|os)\.system; .* --convert OLD\.pt NEW\.pt") as err:
        load_checkpoint(path)
    assert '\n' not in str(err.value) and not marker.exists()
    torch.load(path, weights_only=False)  # what the loader used to do: the command runs
    assert marker.exists()


def _one_line(argv, capsys, command):
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2 and err.count('\n') == 1 and err.startswith(f'hgeo {command}: ') and 'Traceback' not in err, err
    return err


def _tiny_data(root):
    info = root / 'val' / '00000' / 'info'
    info.mkdir(parents=True)
    (info / '1.json').write_text(json.dumps({'annotation': {
        'lane_centerline': [], 'traffic_element': [], 'topology_lclc': [], 'topology_lcte': []}}))
    (root / 'data_dict_subset_B.json').write_text(json.dumps({'val': {'00000': ['1.json']}}))
    return root


def test_hostile_checkpoints_through_eval_and_resume(tmp_path, capsys):
    marker = tmp_path / 'marker'
    data = _tiny_data(tmp_path / 'data')
    evil = tmp_path / 'evil.pt'
    torch.save(_state(model=RunsCommand(f'touch {marker}')), evil)
    out = tmp_path / 'm.json'
    err = _one_line(['eval', '--ckpt', str(evil), '--data', str(data), '--out', str(out)], capsys, 'eval')
    assert f'refused to load checkpoint {evil}' in err and 'system' in err and '--convert' in err
    run = tmp_path / 'run'
    run.mkdir()
    torch.save(_state(config=RunsCommand(f'touch {marker}')), run / 'last.pt')
    err = _one_line(['train', '--resume', '--out', str(run), '--data', str(data)], capsys, 'train')
    assert f'refused to load checkpoint {run / "last.pt"}' in err
    assert not marker.exists() and not out.exists()


def test_another_old_global_gets_the_convert_hint_and_convert_fixes_it(tmp_path):
    path, new = tmp_path / 'old.pt', tmp_path / 'new.pt'
    flat = Config.from_dict({}).flat()
    flat['train.lr'] = np.float64(flat['train.lr'])  # a numpy scalar: not allowed by weights_only
    torch.save(_state(config=flat), path)
    with pytest.raises(CheckpointError, match=r'multiarray\.scalar; if the file is your own, convert it'):
        load_checkpoint(path)
    proc = subprocess.run([sys.executable, '-m', 'hgeo.train.checkpoint', '--convert', str(path), str(new)],
                          check=False, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    state = load_checkpoint(new)
    assert type(state['config']['train.lr']) is float and state['config']['train.lr'] == float(flat['train.lr'])
    assert torch.equal(state['model']['weight'], torch.load(path, weights_only=False)['model']['weight'])
    convert_checkpoint(new, new)  # converting twice changes nothing
    assert load_checkpoint(new)['config'] == state['config']


def test_unreadable_checkpoints_are_one_line(tmp_path):
    (tmp_path / 'junk.pt').write_bytes(b'not a checkpoint')
    with pytest.raises(CheckpointError, match=r'cannot read checkpoint .*junk\.pt') as err:
        load_checkpoint(tmp_path / 'junk.pt')
    assert '\n' not in str(err.value)
    torch.save([1, 2], tmp_path / 'list.pt')
    with pytest.raises(CheckpointError, match='expected a dict of states, got list'):
        load_checkpoint(tmp_path / 'list.pt')
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / 'missing.pt')
