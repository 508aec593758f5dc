"""Files on disk: the one atomic write, JSON in and out, checksums.

Every file `simdata` and `hgeo` write goes through `atomic_write`: the bytes go to a new
temporary name in the target's folder and are renamed into place, so a reader (or a crash) never
sees half a file. Temporary files and folders get the umask's usual mode (0644 / 0755 under umask
022), unlike ``tempfile.mkstemp`` / ``mkdtemp`` (0600 / 0700), so what is renamed into place is
readable by whoever may read its folder.

This module needs nothing beyond the standard library and numpy, so `hgeo` imports it too (it is
the one `simdata` module `hgeo` writes through).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import pickle
import secrets
import signal
import threading
from pathlib import Path
from typing import Any

import numpy as np

#: tries at a free temporary name before giving up (names are random: a clash is rare)
_TEMP_TRIES = 100


@contextlib.contextmanager
def signals_held(signums=(signal.SIGINT, signal.SIGTERM)):
    """Hold ``signums`` back inside the block and let them in at its end: a temporary created inside
    is bound to its name before an interrupt's handler runs, so the handler's cleanup finds it.

    Python runs signal handlers in the main thread only, whichever thread the signal reached, so the
    block swaps the main thread's Python handlers for a recorder and, at its end, puts them back and
    hands each recorded signal to its handler (a default action is taken by sending the signal
    again). Off the main thread no handler can interrupt the block, and nothing is changed.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {}
    for signum in signums:
        if signal.getsignal(signum) is not None:  # None: a handler not set from Python, left alone
            previous[signum] = signal.signal(signum, lambda n, _frame: caught.append(n))
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        for signum in caught:
            handler = previous[signum]
            if callable(handler):
                handler(signum, None)
            elif handler == signal.SIG_DFL:
                os.kill(os.getpid(), signum)


def make_temp_file(folder: Path, prefix: str, suffix: str = "") -> tuple[int, str]:
    """Create a new, unique file in ``folder`` and open it for writing; returns (fd, path).

    Unlike ``tempfile.mkstemp`` (mode 0600) the file gets the umask's normal mode (0644 under
    umask 022), so a dataset is readable by whoever may read its folder once renamed into place.
    """
    for _ in range(_TEMP_TRIES):
        path = os.path.join(folder, f"{prefix}{secrets.token_hex(6)}{suffix}")
        try:
            return os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666), path
        except FileExistsError:
            continue
    raise FileExistsError(f"{folder}: no free temporary name {prefix}*{suffix} after {_TEMP_TRIES} tries")


def make_temp_dir(folder: Path, prefix: str) -> Path:
    """Create a new, unique folder in ``folder``; like ``tempfile.mkdtemp`` but with the umask's
    normal mode (0755 under umask 022) instead of 0700."""
    for _ in range(_TEMP_TRIES):
        path = Path(folder) / f"{prefix}{secrets.token_hex(6)}"
        try:
            path.mkdir(0o777)
            return path
        except FileExistsError:
            continue
    raise FileExistsError(f"{folder}: no free temporary folder name {prefix}* after {_TEMP_TRIES} tries")


def atomic_write(path: Path | str, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename.

    The parent folders are created; the temporary file ``.<name>.<random>.tmp`` is removed when
    the write fails or is interrupted.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = None
    try:
        with signals_held():  # an interrupt right after the file is made still finds it to remove
            fd, tmp = make_temp_file(path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_figure(path: Path | str, fig: Any, **savefig: Any) -> Path:
    """Render the matplotlib figure ``fig`` and write it to ``path`` atomically (``atomic_write``).

    The format follows the file's suffix (PNG when it has none); ``savefig`` goes to
    ``Figure.savefig`` (``dpi``, ``metadata``). The figure is closed, also when rendering fails.
    """
    import io

    import matplotlib.pyplot as plt

    path = Path(path)
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format=path.suffix.lstrip(".").lower() or "png", **savefig)
    finally:
        plt.close(fig)
    atomic_write(path, buf.getvalue())
    return path


def to_jsonable(obj: Any, decimals: int | None = None) -> Any:
    """numpy arrays and scalars -> lists and Python numbers (floats rounded to ``decimals``)."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v, decimals) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v, decimals) for v in obj]
    if isinstance(obj, np.ndarray):
        if np.issubdtype(obj.dtype, np.floating):
            arr = obj.astype(np.float64)
            return (arr if decimals is None else np.round(arr, decimals)).tolist()
        return obj.tolist()
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        return float(obj) if decimals is None else round(float(obj), decimals)
    return obj


def atomic_write_json(path: Path | str, obj: Any, indent: int | None = None, *, allow_nan: bool = False,
                      sort_keys: bool = False) -> None:
    """Serialise ``obj`` (numpy allowed, see `to_jsonable`) as UTF-8 JSON and `atomic_write` it.

    ``allow_nan=False`` (the dataset) refuses NaN and infinities, which are not JSON; metrics
    files pass ``allow_nan=True`` (an undefined score is written as ``NaN``, as Python's json does).
    """
    text = json.dumps(to_jsonable(obj), indent=indent, allow_nan=allow_nan, sort_keys=sort_keys)
    atomic_write(path, text.encode("utf-8"))


def atomic_write_pickle(path: Path | str, obj: Any, protocol: int = 4) -> None:
    """Pickle ``obj`` (protocol 4, which Python 3.8 readers such as the devkit understand) atomically."""
    atomic_write(path, pickle.dumps(obj, protocol=protocol))


def read_json(path: Path | str) -> Any:
    """Parse a JSON file; a missing, unreadable or truncated file is a ValueError naming it."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{path}: file is missing") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not valid JSON ({exc}): truncated or corrupted? "
                         "(`simdata validate` lists every such file)") from None


def sha256_file(path: Path | str, chunk: int = 1 << 20) -> str:
    """Hex sha256 of a file, read in chunks (memory does not grow with the file)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()
