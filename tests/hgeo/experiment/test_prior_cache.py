"""`hgeo experiment prepare` caches the IPM prior of every frame once per distinct prior config the
runs read, the dataset reads that cache, and preparing again keeps it (and simdata's segments)."""

from __future__ import annotations

import dataclasses
import io

import numpy as np
import pytest
import torch

from hgeo.data import OpenLaneDataset
from hgeo.data.dataset import prior_cache_key, prior_cache_path
from hgeo.experiment.prepare import prepare, prior_configs
from hgeo.experiment.protocol import load_protocol


def _configs(protocol, data) -> dict:
    return {cfg.prior.source: cfg for _, cfg in prior_configs(load_protocol(protocol), data)}


def test_prepare_writes_one_cache_per_prior_config(tiny_protocol, prepared, tiny_frames):
    configs = _configs(tiny_protocol, prepared)
    assert set(configs) == {'gt', 'noisy'}  # gal shares the baseline's key; none and zeroed read no prior
    keys = {s: prior_cache_key(c) for s, c in configs.items()}
    files = sorted(prepared.glob('*/*/prior/*/*.npz'))
    assert len(files) == len(keys) * sum(tiny_frames.values())
    assert {f.parent.name for f in files} == set(keys.values())
    for split, n in tiny_frames.items():
        assert len(list((prepared / split).glob(f'*/prior/{keys["gt"]}/*.npz'))) == n


@pytest.mark.parametrize('source', ['gt', 'noisy'])
def test_the_dataset_reads_the_cache_it_matches(tiny_protocol, prepared, tiny_frames, source):
    cfg = _configs(tiny_protocol, prepared)[source]
    key = prior_cache_key(cfg)
    fresh_cfg = dataclasses.replace(cfg, prior=dataclasses.replace(cfg.prior, cache=False))
    for split in tiny_frames:
        ds = OpenLaneDataset(prepared, split, cfg, with_images=False)
        fresh = OpenLaneDataset(prepared, split, fresh_cfg, with_images=False)
        for i, token in enumerate(ds.tokens):
            with np.load(prior_cache_path(prepared, *token, key)) as z:
                assert str(z['key']) == key
                stored = torch.from_numpy(z['prior_cams'].astype(np.float32))
            cached, computed = ds[i]['prior_bev'], fresh[i]['prior_bev']
            assert cached.abs().sum() > 0
            assert torch.equal(cached, stored.sum(0))  # the file's float16 maps
            assert torch.allclose(cached, computed, atol=2e-3)  # ... of the prior a fresh computation gives

    # a cache file is what the dataset returns: one holding other maps under the right key is read as it is
    path = prior_cache_path(prepared, *ds.tokens[0], key)
    original = path.read_bytes()
    try:
        cams = np.full(tuple(ds[0]['prior_cams'].shape), 0.25, np.float16)
        buf = io.BytesIO()
        np.savez(buf, prior_cams=cams, prior_bev=cams.sum(0), key=np.array(key))
        path.write_bytes(buf.getvalue())
        assert torch.equal(ds[0]['prior_bev'], torch.full_like(ds[0]['prior_bev'], 0.25 * cams.shape[0]))
        np.savez(buf := io.BytesIO(), prior_cams=cams, prior_bev=cams.sum(0), key=np.array('stale'))
        path.write_bytes(buf.getvalue())
        assert torch.allclose(ds[0]['prior_bev'], fresh[0]['prior_bev'])  # a stale key: computed again
    finally:
        path.write_bytes(original)


def test_preparing_again_keeps_the_cache_and_the_segments(tiny_protocol, prepared, tiny_frames):
    files = sorted(prepared.glob('*/*/prior/*/*.npz'))
    before = {f: (f.stat().st_mtime_ns, f.read_bytes()) for f in files}
    segments = {p: p.stat().st_mtime_ns for p in prepared.glob('*/*/segment.json')}
    lines = []
    prepare(load_protocol(tiny_protocol), prepared, echo=lines.append)
    assert sorted(prepared.glob('*/*/prior/*/*.npz')) == files
    assert {f: (f.stat().st_mtime_ns, f.read_bytes()) for f in files} == before
    assert {p: p.stat().st_mtime_ns for p in prepared.glob('*/*/segment.json')} == segments  # not rebuilt
    cache_lines = [line for line in lines if line.startswith('prior cache')]
    assert len(cache_lines) == 2 and all(f'0 frames written, {sum(tiny_frames.values())} kept' in line
                                         for line in cache_lines), cache_lines
