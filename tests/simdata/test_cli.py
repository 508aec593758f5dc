"""The `simdata` command line: exit codes, clear errors, preview PNG."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from simdata.cli import main
from simdata.config import SCENES_DIR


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


def test_generate_set_overrides_the_preset_as_the_file_would(tmp_path, capsys):
    """``--set`` gives the bytes of a preset file that says the same, and is checked like the file."""
    edited = tmp_path / "tiny_sumo.toml"
    text = (SCENES_DIR / "tiny.toml").read_text()
    assert "[annotation]" not in text
    edited.write_text(text + '\n[annotation]\nlane_instances = "sumo"\n')
    common = ["--no-render", "--frames", "2", "--quiet"]
    assert main(["generate", str(edited), "--out", str(tmp_path / "file"), *common]) == 0
    assert main(["generate", str(SCENES_DIR / "tiny.toml"), "--out", str(tmp_path / "set"), *common,
                 "--set", 'annotation.lane_instances="sumo"']) == 0
    files = sorted(p.relative_to(tmp_path / "file" / "train") for p in (tmp_path / "file" / "train").rglob("*")
                   if p.is_file())
    assert files and files == sorted(p.relative_to(tmp_path / "set" / "train")
                                     for p in (tmp_path / "set" / "train").rglob("*") if p.is_file())
    for rel in files:
        assert (tmp_path / "file" / "train" / rel).read_bytes() == (tmp_path / "set" / "train" / rel).read_bytes(), rel
    capsys.readouterr()
    for arg, needle in (("road.lanez=2", "unknown key road.lanez (known: "),
                        ("road.lanes=[1, 9]", "road.lanes[1]: expected an integer or [min, max] in [1, 6], got 9"),
                        ("road.lanes", "--set road.lanes: expected KEY=VALUE")):
        assert main(["generate", "tiny", "--out", str(tmp_path / "bad"), *common, "--set", arg]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("simdata: error: ") and needle in err, err
    assert not (tmp_path / "bad").exists()


#: ``simdata`` with a hook in the parent: once the manifest records its first segment, it touches
#: ``$SIMDATA_TEST_READY`` and blocks there until a signal arrives (the workers go on meanwhile), so a
#: test signals a run that is certainly mid-way, whatever the machine's speed. SIGINT gets the handler an
#: interactive terminal gives (a test run started in the background ignores it, and that is inherited).
_BLOCKING_CLI = (
    "import os, pathlib, runpy, signal, sys, time\n"
    "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
    "from simdata.manifest import Manifest\n"
    "done = Manifest.done\n"
    "def done_then_block(self, record):\n"
    "    done(self, record)\n"
    "    pathlib.Path(os.environ['SIMDATA_TEST_READY']).touch()\n"
    "    while True:\n"
    "        time.sleep(3600)\n"
    "Manifest.done = done_then_block\n"
    "sys.argv[0] = 'simdata'\n"
    "runpy.run_module('simdata.cli', run_name='__main__')\n")


def _start_blocking(tmp_path, *args):
    """The blocking ``simdata`` (``_BLOCKING_CLI``) in its own process group, once it has recorded a segment."""
    import os
    import time

    ready = tmp_path / "ready"
    proc = subprocess.Popen([sys.executable, "-c", _BLOCKING_CLI, *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env={**os.environ, "SIMDATA_TEST_READY": str(ready)})
    deadline = time.time() + 300
    while not ready.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.1)  # waits for the hook; the run cannot finish while the hook blocks
    assert ready.exists(), proc.communicate(timeout=60)[1][-2000:]
    return proc


def _live_in_group(pgid: int) -> list[str]:
    """Processes of process group ``pgid`` that are not zombies (from /proc): "pid name"."""
    import pathlib

    out = []
    for stat in pathlib.Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
        except OSError:
            continue
        name, rest = text[text.index("(") + 1: text.rindex(")")], text[text.rindex(")") + 2:].split()
        if int(rest[2]) == pgid and rest[0] != "Z":
            out.append(f"{stat.parent.name} {name}")
    return out


def _assert_nothing_left(proc, out):
    """After the parent exits: no process of its group lives on (workers, resource tracker) and no
    segment appears after it; no temporary file; every segment folder complete."""
    import time

    after_exit = sorted(p.name for p in (out / "train").iterdir())
    deadline = time.time() + 60
    while _live_in_group(proc.pid) and time.time() < deadline:
        time.sleep(0.2)
    assert not _live_in_group(proc.pid), f"left running: {_live_in_group(proc.pid)}"
    assert sorted(p.name for p in (out / "train").iterdir()) == after_exit, "segments written after the exit"
    assert not [p for p in out.rglob(".*")], "temporary files left behind"
    segments = sorted((out / "train").iterdir())
    assert 1 <= len(segments) < 400
    for seg in segments:
        assert len(list((seg / "info").glob("*[0-9].json"))) == 6
        assert len(list((seg / "info").glob("*-ls.json"))) == 6


_LONG_RUN = ("generate", "crossroad", "--segments", "400", "--frames", "6", "--no-render", "--quiet")


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table from /proc")
def test_interrupt_leaves_only_complete_segments(tmp_path):
    """Ctrl-C mid-run (SIGINT to the process group): a clear message, exit 130, no half-written
    segment or temp file, and no process left."""
    import os
    import signal

    out = tmp_path / "o"
    proc = _start_blocking(tmp_path, *_LONG_RUN, "--out", str(out), "--workers", "2")
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, (proc.returncode, err)
    assert "interrupted" in err and "Traceback" not in err
    _assert_nothing_left(proc, out)


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table from /proc")
@pytest.mark.parametrize("workers", [1, 2])
def test_sigterm_stops_the_workers_as_ctrl_c_does(tmp_path, workers):
    """SIGTERM to the parent alone (what ``timeout`` and schedulers send): exit 143 with one line, the
    workers stop (their segment in progress removed), none outlives the parent, nothing is written after."""
    import signal

    out = tmp_path / "o"
    proc = _start_blocking(tmp_path, *_LONG_RUN, "--out", str(out), "--workers", str(workers))
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, (proc.returncode, err)
    assert "terminated (SIGTERM)" in err and "Traceback" not in err
    _assert_nothing_left(proc, out)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the parent-death signal is Linux's")
def test_sigkill_to_the_parent_alone_stops_its_workers(tmp_path):
    """The parent killed outright (SIGKILL, no chance to clean up): the kernel's parent-death signal
    stops each worker, which removes its segment in progress and writes nothing more."""
    import signal

    out = tmp_path / "o"
    proc = _start_blocking(tmp_path, *_LONG_RUN, "--out", str(out), "--workers", "2")
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    _assert_nothing_left(proc, out)


def _tree_bytes(root, exclude=()):
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.name not in exclude}


def _generate_cmd(out, *extra):
    return [sys.executable, "-m", "simdata.cli", "generate", "tiny", "--out", str(out), "--split", "val",
            "--segments", "4", "--frames", "3", "--seed", "11", "--no-render", "--quiet", *extra]


def test_sigkill_halfway_then_resume_is_byte_identical(tmp_path):
    """SIGKILL to the whole process group once the first segment is recorded in the manifest, then
    --resume: the dataset validates and every byte equals an uninterrupted run's."""
    import os
    import signal

    from simdata.validate import validate

    ref = tmp_path / "ref"
    subprocess.run(_generate_cmd(ref), check=True, capture_output=True)
    out = tmp_path / "killed"
    proc = _start_blocking(tmp_path, *_generate_cmd(out, "--workers", "2")[3:])

    def recorded():
        return len(json.loads((out / "manifest.json").read_text())["splits"]["val"]["segments"])

    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    assert 1 <= recorded() < 4
    assert not (out / "data_dict_subset_B.json").exists()  # collections are built at the end only
    resumed = subprocess.run(_generate_cmd(out, "--resume"), capture_output=True, text=True, check=False)
    assert resumed.returncode == 0, resumed.stderr
    assert validate(out).problems == []
    a, b = _tree_bytes(ref), _tree_bytes(out)
    assert a.keys() == b.keys()
    assert [k for k in a if a[k] != b[k]] == []


def test_failing_segment_exits_1_with_summary_and_repro(tmp_path):
    out = tmp_path / "o"
    (out / "val").mkdir(parents=True)
    (out / "val" / "00002").write_text("blocker: a file where a segment folder goes")
    proc = subprocess.run(_generate_cmd(out), capture_output=True, text=True, check=False)
    assert proc.returncode == 1
    assert "Traceback" not in proc.stderr
    assert "FAILED segment 00002 (crossroad, seed" in proc.stderr
    assert "--only-segment 2" in proc.stderr
    assert "1 segments failed: 00002 (seed" in proc.stderr
    assert "9 frames in" in proc.stdout and "frames/s" in proc.stdout and "1 failures" in proc.stdout
    assert sorted(p.name for p in (out / "val").iterdir()) == ["00000", "00001", "00002", "00003"]
    (out / "val" / "00002").unlink()
    again = subprocess.run(_generate_cmd(out, "--only-segment", "2"), capture_output=True, text=True,
                           check=False)
    assert again.returncode == 0, again.stderr
    dd = json.loads((out / "data_dict_subset_B.json").read_text())
    assert sorted(dd["val"]) == ["00000", "00001", "00002", "00003"]


def test_collect_rebuilds_from_the_manifest(tiny_dataset, tmp_path, capsys):
    root = tmp_path / "d"
    shutil.copytree(tiny_dataset, root)
    before = _tree_bytes(root)
    for p in root.glob("data_dict_*"):
        p.unlink()
    assert main(["collect", str(root)]) == 0
    assert "2 segments, 8 frames collected" in capsys.readouterr().out
    assert _tree_bytes(root) == before


def test_stats_prints_and_plots(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "stats.png"
    assert main(["stats", str(tiny_dataset), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "segments: 2 (val 2)" in text and "frames: 8 (val 8)" in text
    assert "lanes per frame: mean" in text and "traffic-element attributes" in text
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_ray_flag_on_a_local_instance(tmp_path):
    """`--ray` with no address starts a local Ray; the bytes are those of the local-process run."""
    import pytest

    pytest.importorskip("ray")
    ref, out = tmp_path / "ref", tmp_path / "ray"
    cmd = [sys.executable, "-m", "simdata.cli", "generate", "tiny", "--split", "val", "--segments", "2",
           "--frames", "2", "--seed", "3", "--no-render", "--quiet"]
    subprocess.run([*cmd, "--out", str(ref)], check=True, capture_output=True)
    proc = subprocess.run([*cmd, "--out", str(out), "--ray"], capture_output=True, text=True, check=False,
                          env={**os_environ(), "RAY_ADDRESS": ""})
    assert proc.returncode == 0, proc.stderr
    assert _tree_bytes(out) == _tree_bytes(ref)


def os_environ():
    import os

    return dict(os.environ)


def _one_line_error(capsys, argv, *expected):
    """``simdata argv`` exits 2 with one line on stderr naming every ``expected`` part, no traceback."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse usage errors
        code = exc.code
    err = capsys.readouterr().err.strip()
    assert code == 2, (argv, err)
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for part in expected:
        assert str(part) in err, (part, err)
    return err


def test_every_command_fails_in_one_line_naming_the_file_or_key(tiny_dataset, tmp_path, capsys):
    root = tmp_path / "d"
    shutil.copytree(tiny_dataset, root)
    frame = next((root / "val" / "00000" / "info").glob("*[0-9].json"))
    manifest, data_dict = root / "manifest.json", root / "data_dict_subset_B.json"
    png = str(tmp_path / "p.png")

    # a truncated frame: stats, preview and collect name it
    text = frame.read_text()
    frame.write_text(text[: len(text) // 2])
    _one_line_error(capsys, ["stats", str(root), "--out", png], frame, "not valid JSON")
    _one_line_error(capsys, ["preview", str(root), "--frame", frame.stem, "--out", png], frame, "not valid JSON")
    _one_line_error(capsys, ["collect", str(root)], frame, "not valid JSON")
    frame.write_text(json.dumps({**json.loads(text), "annotation": {"lane_centerline": 3}}))  # malformed
    _one_line_error(capsys, ["stats", str(root), "--out", png], frame, "annotation.lane_centerline")
    frame.write_text(text)

    # GT-only data has no contact sheet
    _one_line_error(capsys, ["preview", str(root), "--sheet", "--out", png], "no rendered images", "--no-render")

    # a truncated data_dict (preview) and manifest (stats, collect, generate)
    dd_text = data_dict.read_text()
    data_dict.write_text(dd_text[:10])
    _one_line_error(capsys, ["preview", str(root), "--out", png], data_dict, "not valid JSON")
    data_dict.write_text(dd_text)
    m_text = manifest.read_text()
    manifest.write_text(m_text[:40])
    for argv in (["stats", str(root)], ["collect", str(root)]):
        _one_line_error(capsys, argv, manifest, "not valid JSON")
    _one_line_error(capsys, ["generate", "tiny", "--out", str(root), "--split", "val", "--no-render", "--quiet"],
                    manifest, "--overwrite")
    manifest.write_text(json.dumps({"splits": {"val": {"segments": [{"segment_id": 3}]}}}))
    _one_line_error(capsys, ["stats", str(root)], manifest, "splits.val.segments[0]")
    manifest.write_text(m_text)

    # generate: arguments and used folders
    gen = ["generate", "tiny", "--out", str(root), "--split", "val", "--no-render", "--quiet"]
    _one_line_error(capsys, [*gen, "--segments", "1", "--only-segment", "5"], "--only-segment", "[0, 0]")
    _one_line_error(capsys, [*gen, "--seed", "8"], "seed 7", "seed 8", "--overwrite")
    _one_line_error(capsys, [*gen, "--seed", "8", "--resume"], "--resume", "seed = 7, this run has 8")
    _one_line_error(capsys, [*gen, "--resume", "--overwrite"], "--overwrite", "--resume")
    _one_line_error(capsys, [*gen[:1], "no_such_preset", *gen[2:]], "no_such_preset.toml", "no such scene file")
    _one_line_error(capsys, [*gen, "--frames", "0"], "--frames", ">= 1")
    _one_line_error(capsys, ["generate", "tiny"], "--out", "--help")  # usage errors are one line too
    _one_line_error(capsys, ["stats", str(tmp_path / "nowhere")], "manifest.json")
    _one_line_error(capsys, ["collect", str(tmp_path / "nowhere")], "manifest.json")
    _one_line_error(capsys, ["preview", str(tmp_path / "nowhere"), "--out", png], "no data_dict")
    assert main(["validate", str(root)]) == 0  # every file restored


def test_check_reads_scenes_with_the_scene_reader(tmp_path, capsys):
    assert main(["check", "tiny", "crossroad"]) == 0
    assert "tiny: ok (tiny, crossroad)" in capsys.readouterr().out
    bad = tmp_path / "bad.toml"
    bad.write_text("[traffic]\nvehicles = -1\n")
    assert main(["check", "tiny", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"simdata: error: {bad}: traffic.vehicles: expected an integer or [min, max] in [0, 1000], got -1"
