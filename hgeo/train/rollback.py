"""Taking back what a new run added to its folder when it fails at start-up."""

from __future__ import annotations

import shutil
from pathlib import Path


class Rollback:
    """Remembers what the folder `out` holds before a new run writes into it, so that a run failing
    at start-up can remove what it added: the whole folder when it made it, else only the new entries."""

    def __init__(self, out: Path):
        self.out, self.existed = out, out.exists()
        self.before = set(out.iterdir()) if self.existed and out.is_dir() else set()

    def remove_new(self) -> None:
        if not self.out.is_dir():
            return
        if not self.existed:
            shutil.rmtree(self.out, ignore_errors=True)
            return
        for p in set(self.out.iterdir()) - self.before:
            if p.is_dir():
                shutil.rmtree(p, ignore_errors=True)
            else:
                p.unlink(missing_ok=True)
