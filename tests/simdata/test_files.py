"""simdata.files: the one atomic write (nothing half-written, nothing left behind), JSON in and out, checksums."""

import hashlib
import json
import math

import numpy as np
import pytest

from simdata.files import (
    atomic_write,
    atomic_write_figure,
    atomic_write_json,
    atomic_write_pickle,
    make_temp_file,
    read_json,
    sha256_file,
    to_jsonable,
)


def test_atomic_write_creates_folders_and_replaces(tmp_path):
    path = tmp_path / "a" / "b" / "f.bin"
    atomic_write(path, b"one")
    atomic_write(path, b"two")
    assert path.read_bytes() == b"two"
    assert sorted(p.name for p in path.parent.iterdir()) == ["f.bin"]


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "f.json"
    atomic_write(path, b"old")
    with pytest.raises(TypeError):
        atomic_write(path, "not bytes")  # fails inside the write, after the temporary file exists
    with pytest.raises(ValueError, match="Out of range float values are not JSON compliant"):
        atomic_write_json(path, {"x": float("nan")})  # the dataset refuses NaN: before anything is written
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["f.json"]


def test_a_figure_is_written_in_its_suffix_format_and_closed_even_when_rendering_fails(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(2, 1))
    ax.plot([0, 1], [0, 1])
    png = atomic_write_figure(tmp_path / "sub" / "f.png", fig, dpi=50, metadata={"Software": None})
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not plt.fignum_exists(fig.number)
    fig, ax = plt.subplots(figsize=(2, 1))
    assert atomic_write_figure(tmp_path / "f.svg", fig).read_text().lstrip().startswith("<?xml")
    fig, _ = plt.subplots()
    with pytest.raises(ValueError, match="not supported"):
        atomic_write_figure(tmp_path / "f.nosuchformat", fig)
    assert not plt.fignum_exists(fig.number)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.svg", "sub"]


def test_json_helpers_convert_numpy_and_round_only_when_asked(tmp_path):
    obj = {1: np.arange(3, dtype=np.int16), "f": np.float32(0.1), "a": np.array([[1 / 3]]), "b": np.bool_(True),
           "t": (np.int64(2), 2.123456)}
    plain = to_jsonable(obj)
    assert plain == {"1": [0, 1, 2], "f": float(np.float32(0.1)), "a": [[1 / 3]], "b": True, "t": [2, 2.123456]}
    assert type(plain["b"]) is bool and type(plain["t"][0]) is int
    assert to_jsonable(obj, decimals=2)["a"] == [[0.33]] and to_jsonable(obj, decimals=2)["t"][1] == 2.12
    atomic_write_json(tmp_path / "m.json", {"score": float("nan")}, allow_nan=True, sort_keys=True)
    assert math.isnan(read_json(tmp_path / "m.json")["score"])
    atomic_write_pickle(tmp_path / "p.pkl", {"k": 1})
    assert (tmp_path / "p.pkl").read_bytes()[:2] == b"\x80\x04"  # protocol 4: the devkit's Python reads it


def test_read_json_errors_name_the_file(tmp_path):
    with pytest.raises(ValueError, match=r"missing\.json: file is missing"):
        read_json(tmp_path / "missing.json")
    (tmp_path / "cut.json").write_text('{"a": [1, 2')
    with pytest.raises(ValueError, match=r"cut\.json: not valid JSON .*truncated or corrupted"):
        read_json(tmp_path / "cut.json")
    (tmp_path / "ok.json").write_text(json.dumps({"a": [1, 2]}))
    assert read_json(tmp_path / "ok.json") == {"a": [1, 2]}


def test_sha256_streams_in_chunks(tmp_path):
    data = bytes(range(256)) * 41  # not a multiple of the chunk
    (tmp_path / "f").write_bytes(data)
    assert sha256_file(tmp_path / "f", chunk=100) == sha256_file(tmp_path / "f") == hashlib.sha256(data).hexdigest()


def test_temporary_names_are_new_files(tmp_path):
    import os

    names = set()
    for _ in range(20):
        fd, path = make_temp_file(tmp_path, ".x.", ".tmp")
        os.close(fd)
        names.add(path)
    assert len(names) == 20 and all(p.endswith(".tmp") and "/.x." in p for p in names)


def test_an_interrupt_right_after_the_temporary_is_made_leaves_nothing(tmp_path, monkeypatch):
    """SIGINT arriving between the temporary's creation and the write: the write is interrupted
    (KeyboardInterrupt) and the temporary is removed, not left behind under its random name."""
    import os
    import signal

    from simdata import files

    real = files.make_temp_file

    def made_then_interrupted(*args, **kwargs):
        out = real(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGINT)  # its handler would run at the next bytecode
        return out

    monkeypatch.setattr(files, "make_temp_file", made_then_interrupted)
    # Python's own SIGINT handler, whatever the process inherited: a shell that starts a job in the
    # background hands it SIGINT ignored, and Python then keeps it ignored
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            atomic_write(tmp_path / "f.bin", b"data")
    finally:
        signal.signal(signal.SIGINT, previous)
    assert list(tmp_path.iterdir()) == []


def test_signals_held_delivers_a_held_signal_to_its_handler_at_the_end():
    import os
    import signal

    from simdata.files import signals_held

    seen = []

    def handler(n, _frame):
        seen.append(n)

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        with signals_held():
            os.kill(os.getpid(), signal.SIGTERM)
            assert seen == []
        assert seen == [signal.SIGTERM]
        assert signal.getsignal(signal.SIGTERM) is handler  # the block put the handler back
    finally:
        signal.signal(signal.SIGTERM, previous)
