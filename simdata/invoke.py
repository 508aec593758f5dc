"""`simdata generate` run as a command: how hgeo and the benchmarks make data.

`generate` runs ``python -m simdata.cli generate`` in a child process with the arguments of the
command line, so the caller goes through simdata's public interface (the one a user types), keeps
no simdata state in its own process, and gets a command it can print to reproduce a failure. With
``resume`` (the default) a split already made from the same inputs is kept as it is (its files
are checked against the manifest's checksums), so calling it again costs little and the bytes stay
the same.

It imports no simdata module but `simdata.tomlconfig`; hgeo may import it (tests/test_import_graph.py,
``SIMDATA_PUBLIC``).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from simdata.tomlconfig import toml_value

SOURCE_ROOT = Path(__file__).resolve().parents[1]  # the folder holding this simdata package


class GenerateCommandError(RuntimeError):
    """``simdata generate`` failed; the message is its last error line and the command to reproduce it.

    Attributes:
        why: simdata's last error line (or the exit status).
        command: the command line, as a user would type it.
    """

    def __init__(self, why: str, command: str):
        super().__init__(f"simdata generate failed: {why} (command: {command})")
        self.why, self.command = why, command


def generate_args(scene, out, *, split: str = "train", segments: int = 1, frames: int | None = None,
                  seed: int = 0, workers: int = 1, render: bool = True, resume: bool = True,
                  sets: dict | None = None, subset: str | None = None) -> list[str]:
    """The ``simdata generate`` arguments of a run (``sets``: ``{dotted scene key: value}``, as
    ``--set KEY=VALUE``, values written as TOML; ``subset``: ``--subset``, e.g. ``subset_A``)."""
    args = ["generate", str(scene), "--out", str(out), "--split", split, "--segments", str(segments),
            "--seed", str(seed), "--workers", str(workers)]
    if frames is not None:
        args += ["--frames", str(frames)]
    if not render:
        args.append("--no-render")
    if resume:
        args.append("--resume")
    if subset:
        args += ["--subset", subset]
    for key, value in (sets or {}).items():
        args += ["--set", f"{key}={toml_value(value)}"]
    return args


def generate(scene, out, *, split: str = "train", segments: int = 1, frames: int | None = None, seed: int = 0,
             workers: int = 1, render: bool = True, resume: bool = True, sets: dict | None = None,
             subset: str | None = None, progress: bool = False, cwd=None) -> Path:
    """``simdata generate SCENE --out OUT ...`` in a child process; returns ``out``.

    Args:
        scene: a preset name or a scene TOML path.
        frames: frames per segment (None: the preset's ``frames.count``).
        resume: keep the finished segments of a run made from the same inputs (``--resume``).
        sets: scene overrides, ``{dotted key: value}`` (``{"road.lanes": 2}``).
        subset: ``--subset`` (None: the preset's rig; ``subset_A``: the seven Argoverse 2 cameras).
        progress: show simdata's progress bar and messages as they come (otherwise its output is
            kept quiet); its last error line is reported either way.
        cwd: simdata's working folder (a relative ``scene`` and ``out`` are taken from there).

    Raises:
        GenerateCommandError: simdata exited with an error (a bad scene, a failed segment).
    """
    args = generate_args(scene, out, split=split, segments=segments, frames=frames, seed=seed, workers=workers,
                         render=render, resume=resume, sets=sets, subset=subset)
    if not progress:
        args.append("--quiet")
    proc = subprocess.Popen([sys.executable, "-m", "simdata.cli", *args], stdout=None if progress else subprocess.DEVNULL,
                            stderr=subprocess.PIPE, cwd=cwd, env=simdata_env())
    tail = b""
    while chunk := proc.stderr.read1(4096):
        if progress:
            sys.stderr.write(chunk.decode(errors="replace"))
            sys.stderr.flush()
        tail = (tail + chunk)[-16384:]
    proc.stderr.close()
    if proc.wait() != 0:
        lines = [line.strip() for line in tail.decode(errors="replace").replace("\r", "\n").splitlines()]
        lines = [line for line in lines if line]
        raise GenerateCommandError(lines[-1] if lines else f"exit status {proc.returncode}", "simdata " + " ".join(args))
    return Path(out)


def simdata_env() -> dict:
    """This process's environment with the simdata it runs first on the path, so that a child process
    (in any folder) runs the same code, a source tree rather than another installed copy."""
    path = os.pathsep.join(p for p in (str(SOURCE_ROOT), os.environ.get("PYTHONPATH", "")) if p)
    return {**os.environ, "PYTHONPATH": path}
