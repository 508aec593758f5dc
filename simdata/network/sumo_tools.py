"""Locating and running SUMO's command-line tools (netconvert, netgenerate)."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path


class NetworkBuildError(RuntimeError):
    """A SUMO tool failed; the message holds the command and the tool's stderr."""


def tool_path(name: str) -> Path:
    """Path of SUMO binary ``name``: next to the running python, in ``sumo.SUMO_HOME/bin``, or on PATH."""
    candidates = [Path(sys.executable).parent / name]
    try:
        import sumo

        candidates.append(Path(sumo.SUMO_HOME) / "bin" / name)
    except ImportError:
        pass
    for path in candidates:
        if path.is_file():
            return path
    found = shutil.which(name)
    if found:
        return Path(found)
    raise NetworkBuildError(f"SUMO tool {name!r} not found (looked in {', '.join(map(str, candidates))} "
                            f"and PATH); install eclipse-sumo")


def run_tool(name: str, args: list[str], cwd: Path) -> None:
    """Run SUMO tool ``name`` with ``args`` in ``cwd``; raise :class:`NetworkBuildError` on failure."""
    cmd = [str(tool_path(name)), *args]
    proc = subprocess.run(cmd, check=False, cwd=cwd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise NetworkBuildError(f"{name} failed (exit {proc.returncode}) in {cwd}\n"
                                f"command: {' '.join(cmd)}\n{proc.stderr.strip() or proc.stdout.strip()}")


_HEADER = re.compile(r"<!-- generated on .*?-->\n*", re.DOTALL)


def strip_generated_header(path: Path) -> None:
    """Drop the ``<!-- generated on <date> ... -->`` comment SUMO writes (no option disables it).

    It carries a timestamp and the command's file names, which would make equal networks differ.
    """
    text = path.read_text(encoding="utf-8")
    path.write_text(_HEADER.sub("", text, count=1), encoding="utf-8")
