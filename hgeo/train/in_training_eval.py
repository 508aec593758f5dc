"""`train.eval_interval`: scoring the model being trained on `train.eval_split`, from memory.

The GT collection, the split's frames and their loader are read at the first evaluation and kept;
each evaluation runs the model in memory, the one whose state the checkpoint just written holds, so
the numbers are those `hgeo eval` gives for that checkpoint. The training RNG is put back afterwards:
evaluating does not change what the run draws next, so a run resumed at an evaluated step continues
exactly.
"""

from __future__ import annotations

from hgeo.train.checkpoint import rng_state, set_rng_state
from hgeo.train.memory_cache import MemoryCache


class InTrainingEval:
    """Scores a run's model on `cfg.train.eval_split` of `data_root` (OpenLane-V2 centerline metrics).

    Args:
        cfg: the run's `hgeo.train.config.Config`; with `train.cache_in_memory` the eval frames are kept too.
        data_root: the dataset root.
        ckpt_path: the run's checkpoint, named in the metrics and the messages.
    """

    def __init__(self, cfg, data_root, ckpt_path):
        self.cfg, self.data_root, self.ckpt_path = cfg, data_root, ckpt_path
        self._frames = None  # (GT, dataset, loader) once read, or the EvaluationError message

    def _open(self):
        from hgeo.train.evaluate import EvaluationError, frame_loader, open_frames
        try:
            gt, ds = open_frames(self.cfg, self.data_root, self.cfg.train.eval_split, source=self.ckpt_path)
        except EvaluationError as e:
            return str(e)
        return gt, ds, frame_loader(MemoryCache(ds) if self.cfg.train.cache_in_memory else ds)

    def __call__(self, model, step: int, device, revision: str) -> dict:
        """The metrics of `model` at `step` (`hgeo.train.evaluate.evaluate`'s keys), or `{'error': line}`
        when the split cannot be scored. `model` is left in the mode it was in."""
        from hgeo.train.evaluate import EvaluationError, score

        if self._frames is None:
            self._frames = self._open()
        if isinstance(self._frames, str):
            return {'error': self._frames}
        gt, ds, loader = self._frames
        split, rng, training = self.cfg.train.eval_split, rng_state(), model.training
        model.eval()
        try:
            metrics, _ = score(model, gt, loader, device, split, progress=False, cameras=ds.cameras)
        except EvaluationError as e:
            return {'error': str(e)}
        finally:
            model.train(training)
            set_rng_state(rng)
        metrics.update(step=step, split=split, drop_cams=[], checkpoint=str(self.ckpt_path), git_revision=revision)
        return metrics
