"""`train.frames`: a run trains on the first N frames of its split, and asks for no more than it has."""

from __future__ import annotations

import pytest

from hgeo.train.config import Config
from hgeo.train.errors import TrainingError
from hgeo.train.startup import FirstFrames, training_set


class Frames:
    """A stand-in training split: frame i is {'index': i}."""

    cameras = ('CAM_FRONT',)

    def __init__(self, n: int):
        self.n = n

    def __len__(self):
        return self.n

    def __getitem__(self, i):
        if not 0 <= i < self.n:
            raise IndexError(i)
        return {'index': i}


def _cfg(frames: int) -> Config:
    cfg = Config.from_dict({'model': {'gcl': {'contrastive': False}},
                            'train': {'frames': frames, 'cache_in_memory': False}}, 'test')
    return cfg


def test_the_first_frames_are_kept():
    ds = training_set(_cfg(3), 'DATA', Frames(10))
    assert len(ds) == 3 and [ds[i]['index'] for i in range(3)] == [0, 1, 2]
    assert ds.cameras == ('CAM_FRONT',)  # the split's attributes pass through
    with pytest.raises(IndexError):
        ds[3]
    assert len(training_set(_cfg(0), 'DATA', Frames(10))) == 10  # 0: every frame


def test_more_frames_than_the_split_has_is_refused():
    with pytest.raises(TrainingError, match=r'train\.frames = 11.*has 10 frames; expected at most 10'):
        training_set(_cfg(11), 'DATA', Frames(10))


def test_first_frames_survive_pickling():
    import pickle

    ds = pickle.loads(pickle.dumps(FirstFrames(Frames(5), 2)))
    assert len(ds) == 2 and ds[1] == {'index': 1}


def test_frames_and_freeze_are_checked():
    from hgeo.train.config import TrainConfig

    with pytest.raises(ValueError, match='train.frames'):
        TrainConfig(frames=-1)
    with pytest.raises(ValueError, match='train.freeze'):
        TrainConfig(freeze=('backbone', 'backbone'))
