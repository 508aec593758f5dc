"""The `simdata` command line: exit codes, clear errors, preview PNG."""

import json
import shutil
import subprocess
import sys

from simdata.cli import main


def test_validate_ok(tiny_dataset, capsys):
    assert main(["validate", str(tiny_dataset)]) == 0
    assert "no problems" in capsys.readouterr().out


def test_validate_corrupt_exits_1(tiny_dataset, tmp_path, capsys):
    root = tmp_path / "d"
    shutil.copytree(tiny_dataset, root)
    next((root / "val").glob("*/info/[0-9]*[0-9].json")).write_text("{")
    assert main(["validate", str(root)]) == 1
    assert "not valid JSON" in capsys.readouterr().out


def test_preview_writes_png(tiny_dataset, tmp_path):
    out = tmp_path / "p.png"
    assert main(["preview", str(tiny_dataset), "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    dd = json.loads((tiny_dataset / "data_dict_subset_B.json").read_text())
    ts = dd["val"]["00001"][-1][:-5]
    assert main(["preview", str(tiny_dataset), "--frame", f"val/00001/{ts}", "--out", str(out)]) == 0


def test_preview_unknown_frame(tiny_dataset, tmp_path, capsys):
    assert main(["preview", str(tiny_dataset), "--frame", "123", "--out", str(tmp_path / "p.png")]) == 2
    assert "no frame '123'" in capsys.readouterr().err


def test_generate_bad_preset_is_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[scene]\nname = "x"\nfamily = "crossroad"\n[road]\nlanes = "many"\n')
    proc = subprocess.run([sys.executable, "-m", "simdata.cli", "generate", str(bad), "--out", str(tmp_path / "o"),
                           "--no-render"], capture_output=True, text=True, check=False)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert str(bad) in proc.stderr and "road.lanes" in proc.stderr


def test_interrupt_leaves_only_complete_segments(tmp_path):
    """Ctrl-C mid-run: a clear message, exit 130, and no half-written segment or temp file."""
    import os
    import signal
    import time

    out = tmp_path / "o"
    proc = subprocess.Popen([sys.executable, "-m", "simdata.cli", "generate", "crossroad", "--out", str(out),
                             "--segments", "40", "--frames", "6", "--no-render", "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.time() + 60
    while not any((out / "train").glob("0*")) and time.time() < deadline:
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert not [p for p in out.rglob(".*")], "temporary files left behind"
    segments = sorted((out / "train").iterdir())
    assert 1 <= len(segments) < 40
    for seg in segments:
        assert len(list((seg / "info").glob("*[0-9].json"))) == 6
        assert len(list((seg / "info").glob("*-ls.json"))) == 6
