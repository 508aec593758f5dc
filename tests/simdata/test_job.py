"""simdata.job: a run's inputs are checked up front, each error naming its flag; segment identities."""

import pytest

from simdata.job import GenerateJob, segment_id, segment_seed


def _job(tmp_path, **kw):
    base = {"scene": "tiny", "out": tmp_path, "split": "train", "frames": 2, "segments": 3, "seed": 0}
    return GenerateJob(**{**base, **kw})


@pytest.mark.parametrize("kw, flag", [
    ({"split": "dev"}, "--split"), ({"backend": "dask"}, "--backend"), ({"frames": 0}, "--frames"),
    ({"segments": 0}, "--segments"), ({"workers": 0}, "--workers"), ({"only_segment": 3}, "--only-segment"),
    ({"overwrite": True, "resume": True}, "--overwrite"), ({"subset": "../x"}, "--subset"),
])
def test_bad_inputs_name_the_flag(tmp_path, kw, flag):
    with pytest.raises(ValueError, match=flag):
        _job(tmp_path, **kw)


def test_indices_and_render_threads(tmp_path):
    import os

    assert _job(tmp_path).indices == [0, 1, 2]
    assert _job(tmp_path, only_segment=1).indices == [1]
    assert _job(tmp_path, backend="ray").render_threads == 1
    assert _job(tmp_path, workers=1).render_threads == max(1, os.cpu_count() or 1)
    assert _job(tmp_path, workers=10_000).render_threads == 1


def test_segment_identity():
    assert [segment_id(i) for i in (0, 7, 12345)] == ["00000", "00007", "12345"]
    seeds = {segment_seed(s, split, i) for s in (0, 1) for split in ("train", "val") for i in range(20)}
    assert len(seeds) == 80 and all(0 <= x < 2**31 for x in seeds)
    assert segment_seed(3, "val", 4) == segment_seed(3, "val", 4)
