"""libLLVM selection: a working library is found by probing in a subprocess; bad ones are rejected."""

import json
import os
import subprocess
import sys
import warnings

from simdata.render import llvm


def test_probe_rejects_missing_and_bogus_libraries(tmp_path):
    bogus = tmp_path / "libLLVM-99.so"
    bogus.write_bytes(b"not a shared library")
    assert llvm.probe(str(tmp_path / "nope.so")) is False
    assert llvm.probe(str(bogus)) is False  # the subprocess fails, we do not


def test_select_variant_skips_a_bogus_env_path_and_caches(tmp_path):
    bogus = tmp_path / "libLLVM-99.so"
    bogus.write_bytes(b"garbage")
    env = dict(os.environ, DRJIT_LIBLLVM_PATH=str(bogus), HGEO_SIM_CACHE_DIR=str(tmp_path / "cache"))
    code = ("import os, warnings; warnings.simplefilter('error');"
            "from simdata.render import llvm; v = llvm.select_variant();"
            "print(v, os.environ['DRJIT_LIBLLVM_PATH'])")
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300,
                         check=False)
    assert res.returncode == 0, res.stderr
    variant, path = res.stdout.split()
    assert variant == "llvm_ad_rgb"
    assert path != str(bogus) and llvm.probe(path)
    cache = json.loads((tmp_path / "cache" / "llvm.json").read_text())
    verdicts = {key.split("|")[1]: ok for key, ok in cache.items()}
    assert verdicts[str(bogus)] is False
    assert verdicts[os.path.realpath(path)] is True


def test_scalar_fallback_warns_exactly_once(tmp_path, monkeypatch):
    bogus = tmp_path / "libLLVM-98.so"
    bogus.write_bytes(b"garbage")
    monkeypatch.setenv("HGEO_SIM_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(llvm, "candidates", lambda: [str(bogus)])
    monkeypatch.delitem(sys.modules, "mitsuba", raising=False)  # pretend it is not imported yet
    llvm._reset_for_tests()
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            assert llvm.select_variant() == "scalar_rgb"
            assert llvm.select_variant() == "scalar_rgb"
        assert len(caught) == 1
        assert str(bogus) in str(caught[0].message) and "scalar_rgb" in str(caught[0].message)
    finally:
        llvm._reset_for_tests()


def test_candidates_newest_first_without_duplicates():
    found = llvm.candidates()
    assert len({os.path.realpath(p) for p in found}) == len(found)
    versions = [llvm._version_key(p) for p in found if p != os.environ.get("DRJIT_LIBLLVM_PATH")]
    assert versions == sorted(versions, reverse=True)


def test_candidates_skip_llvm_older_than_16(monkeypatch):
    monkeypatch.delenv("DRJIT_LIBLLVM_PATH", raising=False)
    found = llvm.candidates()
    assert all(llvm._version_key(p)[0] >= llvm.MIN_LLVM_MAJOR for p in found)
    assert not any("LLVM-14" in p or "LLVM-15" in p for p in found)
