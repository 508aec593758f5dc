"""The run folder (`--out RUN`) and what goes into it:

    RUN/last.pt        latest good checkpoint (model/optimizer/scheduler/step/RNG, flat config, git rev)
    RUN/config.json    the flat config of the run
    RUN/metrics.jsonl  one JSON object per logged step (and per in-training evaluation); a new run
                       into a folder of an old one starts it afresh, --resume appends
    RUN/tb/            TensorBoard events, when tensorboard is installed
"""

from __future__ import annotations

import json
from pathlib import Path

from hgeo.train.checkpoint import save_checkpoint
from hgeo.train.distributed import Dist, gather_rng
from hgeo.train.errors import TrainingError
from hgeo.train.rollback import Rollback
from hgeo.train.run_log import RunLog
from simdata.files import atomic_write


class RunFolder:
    """The run folder `out` of a run with the flat config `flat`; rank 0 writes, every rank calls.

    Attributes:
        out: the folder.
        flat: the run's flat config (`Config.flat()`), stored in `config.json` and every checkpoint.
        dist: this process's place in the DDP group.
        revision: the git revision stored with the config and the checkpoints.
        saved_step: the step of the last checkpoint written or continued (None: none yet).
        new: a new run (not a resumed one), set by `open`.
        rollback: what a new run added, taken back when it fails at start-up (rank 0 of a new run).
        log: the metrics log (rank 0, between `open` and `close`).
    """

    def __init__(self, out: Path, flat: dict, dist: Dist, revision: str = 'unknown'):
        self.out, self.flat, self.dist, self.revision = Path(out), flat, dist, revision
        self.saved_step: int | None = None
        self.new = False
        self.rollback: Rollback | None = None
        self.log: RunLog | None = None

    @property
    def ckpt_path(self) -> Path:
        return self.out / 'last.pt'

    def save(self, state, at: int) -> None:
        """Write last.pt of `state` (a `TrainState`) at step `at` (rank 0). Under DDP every rank calls
        it at the same step: each rank's RNG state is gathered into the checkpoint, so that --resume
        continues every rank exactly."""
        extra_rng = gather_rng(self.dist)
        if self.dist.main:
            save_checkpoint(self.ckpt_path, model=state.model, optimizer=state.optimizer, scheduler=state.scheduler,
                            step=at, config_flat=self.flat, revision=self.revision, rng_ranks=extra_rng)
        self.saved_step = at

    def open(self, state, new: bool) -> None:
        """config.json, the step-0 checkpoint of a new run, and the log (rank 0).

        Raises:
            TrainingError: the folder cannot be written (what a new run added is taken away).
        """
        self.new = new
        self.saved_step = None if new else state.step  # a resumed run continues its checkpoint
        self.rollback = Rollback(self.out) if self.dist.main and new else None
        try:
            if self.dist.main:
                self.out.mkdir(parents=True, exist_ok=True)
                text = json.dumps({'config': self.flat, 'git_revision': self.revision}, indent=2)
                atomic_write(self.out / 'config.json', text.encode())
            if new:
                self.save(state, 0)  # a good checkpoint exists from the start
            self.log = RunLog(self.out, new) if self.dist.main else None
        except OSError as e:
            self.take_back()
            raise TrainingError(f'cannot write the run folder {self.out}: {e}') from None

    def take_back(self) -> None:
        """Close the log and remove what a new run added to the folder (nothing for a resumed run)."""
        self.close()
        if self.rollback:
            self.rollback.remove_new()
        if self.new:
            self.saved_step = None

    def close(self) -> None:
        if self.log:
            self.log.close()
            self.log = None
