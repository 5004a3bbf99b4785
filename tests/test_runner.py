"""The FreeFEM runner: params.idp, environment, error mapping, time limit, missing FreeFEM."""
from __future__ import annotations

import json
import math
import shlex

import pytest

from orchestrator import freefem as ff

from conftest import DATA

BROKEN = DATA / "broken"


def test_params_are_numbers_only():
    text = ff.format_params({"meshSize": 0.5, "nLayers": 3, "kSat": [1e-5, 2.0], "flagOn": True,
                             "labelsInt": [1, 2]})
    assert "real meshSize = 0.5;" in text
    assert "int nLayers = 3;" in text
    assert "real[int] kSat = [1e-05, 2.0];" in text
    assert "bool flagOn = true;" in text
    assert "int[int] labelsInt = [1, 2];" in text


@pytest.mark.parametrize("name, value", [
    ("x", 1.0),                 # one-letter names are ignored by FreeFEM
    ("bad name", 1.0),
    ("exec(\"rm\")", 1.0),
    ("ok2", "text"),            # no user text ever reaches a script
    ("ok3", math.nan),
    ("ok4", [1.0, math.inf]),
])
def test_params_reject_text_bad_names_and_non_finite(name, value):
    with pytest.raises((ValueError, TypeError)):
        ff.format_params({name: value})


def test_happy_path_reads_params_and_writes_json(tmp_path):
    ff.write_params(tmp_path / "params.idp", {"inputValue": 21.5, "inputArray": [1.0, 2.5],
                                              "inputCount": 4})
    info = ff.run_script("with_params.edp", tmp_path, timeout=60, override_dirs=[BROKEN])
    result = json.loads((tmp_path / "result.json").read_text())
    assert result == {"twice": 43.0, "values": [1.0, 2.5], "count": 4, "stage": "test"}
    assert info.returncode == 0 and info.elapsed > 0
    log = (tmp_path / "freefem.log").read_text()
    assert f"script with_params.edp from {BROKEN / 'with_params.edp'}" in log
    assert (tmp_path / "rerun.sh").is_file() and (tmp_path / "lib" / "json.idp").is_file()


def test_an_array_longer_than_a_freefem_literal_arrives_whole(tmp_path):
    """FreeFEM's array literal takes at most 1024 numbers: a longer array is declared and filled
    by parts, and the script reads every value (2,500 reals: their count and sum)."""
    values = [0.25 * k - 3.0 for k in range(2500)]
    ff.write_params(tmp_path / "params.idp", {"inputValue": 1.0, "inputArray": values,
                                              "inputCount": 2500})
    text = (tmp_path / "params.idp").read_text()
    assert "real[int] inputArray(2500);" in text and "inputArray(2000:2499) = [" in text
    ff.run_script("with_params.edp", tmp_path, timeout=60, override_dirs=[BROKEN])
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["values"] == values


@pytest.mark.parametrize("script, error, code, quoted", [
    ("compile_error.edp", ff.FreeFemCompileError, 1, "Error line number 3"),
    ("load_error.edp", ff.FreeFemLoadError, 2, "no_such_plugin_slidepm"),
    ("runtime_error.edp", ff.FreeFemRuntimeError, 8, "Out of bound"),
])
def test_errors_map_to_exceptions_quoting_freefem(tmp_path, script, error, code, quoted):
    with pytest.raises(error) as info:
        ff.run_script(script, tmp_path, timeout=60, override_dirs=[BROKEN])
    assert info.value.returncode == code
    assert quoted in str(info.value)
    assert str(tmp_path / "freefem.log") in str(info.value)


def test_time_limit_stops_the_run(tmp_path):
    with pytest.raises(ff.FreeFemTimeout) as info:
        ff.run_script("endless.edp", tmp_path, timeout=1.5, override_dirs=[BROKEN])
    assert "time limit" in str(info.value)


def test_missing_freefem_says_how_to_install(monkeypatch, tmp_path):
    monkeypatch.setenv("SLIDEPM_FREEFEM", str(tmp_path / "nowhere" / "FreeFem++"))
    with pytest.raises(ff.FreeFemNotFound) as info:
        ff.find_freefem()
    assert "apt-get install freefem++ libfreefem++ libfreefem++-dev" in str(info.value)


def test_environment_fixes_debian_paths():
    env = ff.freefem_environment()
    assert "/usr/lib/freefem++" in env["FF_LOADPATH"].split(";")
    assert str(ff.LIB_DIR) in env["FF_INCLUDEPATH"].split(";")


def test_rerun_sh_quotes_the_freefem_path(tmp_path):
    """A FreeFem++ installed under a path with a space or a quote still reruns by hand."""
    ff._write_rerun(tmp_path, "slope.edp", "/opt/Free Fem's/FreeFem++")
    command = (tmp_path / "rerun.sh").read_text().splitlines()[-1]
    words = shlex.split(command)
    assert words[2:] == ["/opt/Free Fem's/FreeFem++", "-nw", "-v", "0", "slope.edp"]
    assert words[0].startswith("FF_LOADPATH=lib;")


def test_runtime_tuning_respects_the_user_and_can_be_turned_off(monkeypatch, tmp_path):
    """The tunables and the preloaded clock are added unless the user set GLIBC_TUNABLES or
    LD_PRELOAD (theirs are kept) or SLIDEPM_RUNTIME_TUNING=0; without a C compiler FreeFEM runs
    without the clock."""
    monkeypatch.delenv("GLIBC_TUNABLES", raising=False)
    monkeypatch.delenv("LD_PRELOAD", raising=False)
    monkeypatch.delenv("SLIDEPM_RUNTIME_TUNING", raising=False)
    tuning = ff.runtime_tuning()
    assert tuning["GLIBC_TUNABLES"] == ff.MALLOC_TUNABLES and tuning["LD_PRELOAD"].endswith(".so")
    monkeypatch.setenv("GLIBC_TUNABLES", "glibc.malloc.arena_max=1")
    monkeypatch.setenv("LD_PRELOAD", "/usr/lib/mine.so")
    assert ff.runtime_tuning() == {}
    monkeypatch.delenv("GLIBC_TUNABLES")
    monkeypatch.delenv("LD_PRELOAD")
    monkeypatch.setenv("SLIDEPM_RUNTIME_TUNING", "0")
    assert ff.runtime_tuning() == {}
    monkeypatch.setenv("SLIDEPM_RUNTIME_TUNING", "1")
    monkeypatch.setattr(ff, "PLUGIN_BUILD_DIR", tmp_path / "build")
    monkeypatch.setattr(ff.shutil, "which", lambda name: None)
    assert ff.runtime_tuning() == {"GLIBC_TUNABLES": ff.MALLOC_TUNABLES}
