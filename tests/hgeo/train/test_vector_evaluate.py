"""`hgeo.train.vector_evaluate`: the checks before any frame is read."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]


def test_a_checkpoint_of_another_task_or_none_is_refused_in_one_line(tmp_path):
    from hgeo.experiment.references import untrained_checkpoint
    from hgeo.train.config import Config
    from hgeo.train.evaluate import EvaluationError
    from hgeo.train.vector_evaluate import evaluate_vectors

    ckpt = untrained_checkpoint(Config.load(ROOT / 'configs' / 'lanesegment_tiny.toml'), tmp_path / 'ls.pt')
    with pytest.raises(EvaluationError, match="model.task is 'lanesegment'; the vector-map benchmark"):
        evaluate_vectors(ckpt, tmp_path, split='val')
    with pytest.raises(EvaluationError, match='no checkpoint at'):
        evaluate_vectors(tmp_path / 'missing.pt', tmp_path)
