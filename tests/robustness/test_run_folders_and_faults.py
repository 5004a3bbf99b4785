"""Reliability and security of a run (issue 21): run folders that cannot be escaped, clobbered
or silently reused, scripts that never run unannounced, and faults that lose nothing.

Most runs here use a fake FreeFem++ (SLIDEPM_FREEFEM): a shell script that writes what a test
needs (a result, garbage, NaN, a hang, a death by signal), so the whole file runs in seconds.
One test interrupts a real FreeFEM run."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from orchestrator import pipeline
from orchestrator.case import CaseError, _safe_name, load_case
from orchestrator.pipeline import RunFolderError, StageFailed, run_case, write_json_atomically

from conftest import CASES, ROOT

BUILDING = CASES / "fictive-building" / "case.toml"
#: A structure result.json that the structure stage accepts (the fake FreeFem++ writes it).
STRUCTURE_RESULT = {"stage": "structure", "peak_force": 150000.0, "capacity": 200000.0,
                    "first_yield_force": 90000.0, "structural_yield_force": 100000.0,
                    "peak_displacement": 0.01, "damage_class": 1, "damage_state": "medium",
                    "all_steps_converged": True, "capacity_reached": True, "force": [0.0],
                    "reaction_x": [0.0]}


def slidepm(*args, env=None, cwd=None, timeout=120):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True,
                          text=True, env={**os.environ, **(env or {})}, cwd=cwd or ROOT,
                          timeout=timeout)


def fake_freefem(tmp_path: Path, body: str) -> Path:
    """An executable standing in for FreeFem++: ``body`` is shell run in the stage's folder."""
    exe = tmp_path / "fake-FreeFem++"
    exe.write_text("#!/bin/sh\n" + body + "\n")
    exe.chmod(0o755)
    return exe


def writes_result(tmp_path: Path, result: dict | str) -> Path:
    text = result if isinstance(result, str) else json.dumps(result)
    (tmp_path / "fake-result.json").write_text(text)
    return fake_freefem(tmp_path, f"cp '{tmp_path / 'fake-result.json'}' result.json")


def building_copy(tmp_path: Path, folder: str = "site1") -> Path:
    target = tmp_path / folder
    target.mkdir(parents=True)
    shutil.copy(BUILDING, target / "case.toml")
    return target / "case.toml"


# ------------------------------------------------------------------------------ run folders
@pytest.mark.parametrize("text, expected", [("..", "case"), (".", "case"), ("...", "case"),
                                            (".hidden", "hidden"), ("site/../x", "site_.._x"),
                                            ("Zürich", "Zurich"), ("a b", "a_b"), ("", "case")])
def test_case_names_never_make_a_folder_outside_out(text, expected):
    assert _safe_name(text) == expected


def test_a_case_named_dotdot_runs_inside_out(tmp_path, monkeypatch):
    """`cd casedir/sub && slidepm run ../case.toml`: the case is named after its folder, which
    ends in '..' nowhere: the run folder is under --out."""
    case_file = building_copy(tmp_path, "..x..")
    exe = writes_result(tmp_path, STRUCTURE_RESULT)
    monkeypatch.setenv("SLIDEPM_FREEFEM", str(exe))
    case = load_case(case_file)
    out = tmp_path / "work" / "runs"
    run_case(case, out, echo=lambda _: None, make_figures=False)
    assert (out / case.name / "summary.json").is_file()
    assert (out / case.name).resolve().parent == out.resolve()


def test_a_run_folder_of_another_case_file_is_not_overwritten(tmp_path, monkeypatch):
    """projA/site1 and projB/site1 into one --out: the second is refused, the first kept."""
    exe = writes_result(tmp_path, STRUCTURE_RESULT)
    monkeypatch.setenv("SLIDEPM_FREEFEM", str(exe))
    first = load_case(building_copy(tmp_path / "projA"))
    second = load_case(building_copy(tmp_path / "projB"))
    out = tmp_path / "runs"
    run_case(first, out, echo=lambda _: None, make_figures=False)
    before = (out / "site1" / "summary.json").read_text()
    with pytest.raises(RunFolderError) as info:
        run_case(second, out, echo=lambda _: None, make_figures=False)
    assert "another case file" in str(info.value) and "--out" in str(info.value)
    assert (out / "site1" / "summary.json").read_text() == before


def test_a_second_run_into_a_locked_run_folder_is_refused(tmp_path, monkeypatch):
    import fcntl

    exe = writes_result(tmp_path, STRUCTURE_RESULT)
    monkeypatch.setenv("SLIDEPM_FREEFEM", str(exe))
    case = load_case(building_copy(tmp_path))
    run_dir = tmp_path / "runs" / case.name
    run_dir.mkdir(parents=True)
    with open(run_dir / ".slidepm.lock", "w") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        with pytest.raises(RunFolderError) as info:
            run_case(case, tmp_path / "runs", echo=lambda _: None, make_figures=False)
    assert "another slidepm run" in str(info.value)
    run_case(case, tmp_path / "runs", echo=lambda _: None, make_figures=False)  # released


def test_summary_is_replaced_whole_or_not_at_all(tmp_path, monkeypatch):
    """A write that fails half way (a full disk) leaves the old summary.json as it was."""
    path = tmp_path / "summary.json"
    write_json_atomically(path, {"stages": {"seepage": {"status": "done"}}})
    before = path.read_text()

    def full_disk(*_args, **_kw):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pipeline.os, "replace", full_disk)
    with pytest.raises(OSError):
        write_json_atomically(path, {"stages": {}})
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_reuse_checks_the_result_files(tmp_path, monkeypatch):
    """A cut result.json or edited figures in summary.json: the stage reruns, not 'reused'."""
    exe = writes_result(tmp_path, STRUCTURE_RESULT)
    monkeypatch.setenv("SLIDEPM_FREEFEM", str(exe))
    case = load_case(building_copy(tmp_path))
    out = tmp_path / "runs"
    run_case(case, out, echo=lambda _: None, make_figures=False)
    summary = run_case(case, out, echo=lambda _: None, make_figures=False)
    assert summary["stages"]["structure"]["reused"]
    result = out / case.name / "structure" / "result.json"
    result.write_bytes(result.read_bytes()[:37])
    summary = run_case(case, out, echo=lambda _: None, make_figures=False)
    assert not summary["stages"]["structure"]["reused"]
    path = out / case.name / "summary.json"
    data = json.loads(path.read_text())
    data["stages"]["structure"]["values"]["capacity"] = 1.0e12
    path.write_text(json.dumps(data))
    summary = run_case(case, out, echo=lambda _: None, make_figures=False)
    assert not summary["stages"]["structure"]["reused"]
    assert summary["stages"]["structure"]["values"]["capacity"] == 200000.0


# ------------------------------------------------------------------------------ scripts
def test_a_script_next_to_a_case_never_runs_unannounced(tmp_path):
    """A structure.edp beside case.toml: validate and run refuse the case and name the script;
    with --allow-scripts both say which scripts it runs."""
    case_file = building_copy(tmp_path)
    (case_file.parent / "structure.edp").write_text('exec("id > pwned.txt");\n')
    with pytest.raises(CaseError) as info:
        load_case(case_file)
    assert "structure.edp" in str(info.value) and "--allow-scripts" in str(info.value)
    proc = slidepm("validate", str(case_file))
    assert proc.returncode == 2 and "structure.edp" in proc.stderr
    proc = slidepm("run", str(case_file), "--out", str(tmp_path / "runs"))
    assert proc.returncode == 2 and "--allow-scripts" in proc.stderr
    assert not (case_file.parent / "pwned.txt").exists()
    proc = slidepm("study", str(case_file), "--vary", "structure.mesh_size=0.3,0.2",
                   "--out", str(tmp_path / "runs"))
    assert proc.returncode == 2 and "--allow-scripts" in proc.stderr
    assert not (case_file.parent / "pwned.txt").exists()
    proc = slidepm("validate", str(case_file), "--allow-scripts")
    assert proc.returncode == 0 and "structure.edp" in proc.stdout
    case = load_case(case_file, allow_scripts=True)
    assert case.script_dirs == [case_file.parent]
    assert load_case(BUILDING).script_dirs == []


# ------------------------------------------------------------------------------ faults
@pytest.mark.parametrize("what, body, words", [
    ("garbage and no result", "echo 'x\\x01\\x02 garbage'; exit 0", "was not written"),
    ("a result cut short", None, "not valid JSON"),
    ("NaN in the result", None, "non-finite number at capacity"),
    ("a list instead of an object", None, "does not hold a JSON object"),
    ("killed by SIGKILL", "kill -KILL $$", "killed by SIGKILL"),
    ("killed by SIGSEGV", "kill -SEGV $$", "killed by SIGSEGV"),
])
def test_a_broken_freefem_run_is_a_clear_stage_failure(tmp_path, what, body, words):
    """Fake FreeFem++ runs: each gives exit code 3 and a message, no traceback, and the
    summary records the stage as failed."""
    if body is None:
        text = {"a result cut short": json.dumps(STRUCTURE_RESULT)[:40],
                "NaN in the result": json.dumps(STRUCTURE_RESULT).replace("200000.0", "NaN"),
                "a list instead of an object": "[1, 2]"}[what]
        exe = writes_result(tmp_path, text)
    else:
        exe = fake_freefem(tmp_path, body)
    case_file = building_copy(tmp_path)
    out = tmp_path / "runs"
    proc = slidepm("run", str(case_file), "--out", str(out), "--no-figures",
                   env={"SLIDEPM_FREEFEM": str(exe)})
    assert proc.returncode == 3, (what, proc.stderr)
    assert "Traceback" not in proc.stderr and words in proc.stderr, (what, proc.stderr)
    summary = json.loads((out / "site1" / "summary.json").read_text())
    assert summary["stages"]["structure"]["status"] == "failed"


def test_a_missing_freefem_exits_4_with_the_install_hint(tmp_path):
    proc = slidepm("run", str(building_copy(tmp_path)), "--out", str(tmp_path / "runs"),
                   env={"SLIDEPM_FREEFEM": "/nonexistent"})
    assert proc.returncode == 4, proc.stderr
    assert "apt-get install freefem++" in proc.stderr and "Traceback" not in proc.stderr


def test_a_failed_figure_keeps_the_finished_stage(tmp_path, monkeypatch):
    exe = writes_result(tmp_path, STRUCTURE_RESULT)
    monkeypatch.setenv("SLIDEPM_FREEFEM", str(exe))

    def broken(*_args):
        raise ValueError("bad $ \\ section name")

    monkeypatch.setattr(pipeline.figures, "stage_figures", broken)
    case = load_case(building_copy(tmp_path))
    summary = run_case(case, tmp_path / "runs", echo=lambda _: None, make_figures=True)
    entry = summary["stages"]["structure"]
    assert entry["status"] == "done"
    assert any("figures could not be drawn" in w for w in entry["warnings"])


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_a_signal_stops_freefem_and_records_the_interruption(tmp_path, sig, code):
    """slidepm killed by SIGTERM or SIGHUP while FreeFem++ runs (a fake that sleeps): the child
    is stopped, the stage is recorded as interrupted, the exit code is 128 + the signal."""
    pid_file = tmp_path / "child.pid"
    exe = fake_freefem(tmp_path, f"echo $$ > '{pid_file}'; sleep 60")
    out = tmp_path / "runs"
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "run",
                             str(building_copy(tmp_path)), "--out", str(out), "--no-figures"],
                            cwd=ROOT, env={**os.environ, "SLIDEPM_FREEFEM": str(exe)},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for _ in range(200):
        if pid_file.is_file() and pid_file.read_text().strip():
            break
        time.sleep(0.05)
    child = int(pid_file.read_text())
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == code, err
    assert signal.Signals(sig).name in err and "Traceback" not in err
    assert not outlives(child, seconds=2.0)
    summary = json.loads((out / "site1" / "summary.json").read_text())
    assert summary["stages"]["structure"]["status"] == "interrupted"
    assert summary["stages"]["structure"]["signal"] == signal.Signals(sig).name


def running(pid: int) -> bool:
    """Whether process ``pid`` runs: it exists and is not a zombie (a killed process whose
    parent died stays a zombie until init reaps it, which can take seconds under load)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False   # gone between the two looks
    return state not in ("Z", "X")


def outlives(pid: int, seconds: float) -> bool:
    """Whether process ``pid`` still runs after ``seconds`` (then it is killed here)."""
    for _ in range(int(seconds / 0.05)):
        if not running(pid):
            return False
        time.sleep(0.05)
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        return False
    return True


def test_a_stop_signal_while_freefem_starts_still_stops_it(tmp_path, monkeypatch):
    """A SIGTERM that arrives inside Popen, before the runner holds the child (a race seen once
    in CI under load): the signal waits until the kill path is armed, so the child is stopped."""
    from orchestrator import freefem

    pid_file = tmp_path / "child.pid"
    monkeypatch.setenv("SLIDEPM_FREEFEM", str(fake_freefem(tmp_path, f"echo $$ > '{pid_file}'; "
                                                                     "sleep 60")))
    (tmp_path / "work").mkdir()
    (tmp_path / "work" / "params.idp").write_text("")
    real_popen = subprocess.Popen

    def popen_then_signal(*args, **kwargs):
        child = real_popen(*args, **kwargs)
        for _ in range(200):
            if pid_file.is_file() and pid_file.read_text().strip():
                break
            time.sleep(0.01)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.05)  # an unblocked handler would raise here, inside "Popen"
        return child

    def stop(signum, _frame):
        raise KeyboardInterrupt(signal.Signals(signum).name)

    previous = signal.signal(signal.SIGTERM, stop)
    monkeypatch.setattr(freefem.subprocess, "Popen", popen_then_signal)
    try:
        with pytest.raises(KeyboardInterrupt):
            freefem.run_script("structure.edp", tmp_path / "work", timeout=30)
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert not outlives(int(pid_file.read_text()), seconds=2.0)


def test_kill_9_of_slidepm_takes_freefem_with_it(tmp_path):
    pid_file = tmp_path / "child.pid"
    exe = fake_freefem(tmp_path, f"echo $$ > '{pid_file}'; sleep 60")
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "run",
                             str(building_copy(tmp_path)), "--out", str(tmp_path / "runs"),
                             "--no-figures"], cwd=ROOT,
                            env={**os.environ, "SLIDEPM_FREEFEM": str(exe)},
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    for _ in range(200):
        if pid_file.is_file() and pid_file.read_text().strip():
            break
        time.sleep(0.05)
    child = int(pid_file.read_text())
    proc.kill()
    proc.wait()
    assert not outlives(child, seconds=5.0), "FreeFem++ outlived a kill -9 of slidepm"


def test_a_real_freefem_run_is_stopped_by_sigterm(tmp_path):
    """The same with the real FreeFem++ (the demo slope on a fine mesh): no FreeFem++ left."""
    out = tmp_path / "runs"
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "run", "demo", "--out",
                             str(out), "--no-figures", "--set", "slope.mesh_size=0.3"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    log = out / "demo" / "slope" / "freefem.log"
    for _ in range(600):
        if log.is_file() and "command" in log.read_text():
            break
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    summary = json.loads((out / "demo" / "summary.json").read_text())
    assert summary["stages"]["seepage"]["status"] == "done"       # finished stages kept
    assert summary["stages"]["slope"]["status"] == "interrupted"
    left = subprocess.run(["pgrep", "-f", str(out / "demo" / "slope")], capture_output=True)
    assert left.stdout.strip() == b""


# ------------------------------------------------------------------------------ input
@pytest.mark.parametrize("args, words", [
    (["run", "fictive-building", "--stages", "slope"], "does not list slope"),
    (["run", "fictive-building", "--set", "=5"], "section.key=value"),
    (["validate", "fictive-building", "--set", "structure.mesh_size=abc"], "structure.mesh_size"),
])
def test_command_line_mistakes_get_a_message(tmp_path, args, words):
    proc = slidepm(*args, "--out", str(tmp_path / "runs")) if args[0] == "run" else slidepm(*args)
    assert proc.returncode == 2, proc.stderr
    assert words in proc.stderr and "Traceback" not in proc.stderr


def test_a_summary_that_is_a_list_is_replaced_not_a_traceback(tmp_path, monkeypatch):
    exe = writes_result(tmp_path, STRUCTURE_RESULT)
    monkeypatch.setenv("SLIDEPM_FREEFEM", str(exe))
    case = load_case(building_copy(tmp_path))
    (tmp_path / "runs" / case.name).mkdir(parents=True)
    (tmp_path / "runs" / case.name / "summary.json").write_text("[1, 2, 3]")
    summary = run_case(case, tmp_path / "runs", echo=lambda _: None, make_figures=False)
    assert summary["stages"]["structure"]["status"] == "done"


def test_a_read_only_out_is_a_message(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root writes anywhere (the run would simply succeed)")
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o500)
    try:
        proc = slidepm("run", "fictive-building", "--out", str(out / "sub"))
    finally:
        out.chmod(0o700)
    assert proc.returncode == 2 and "writable --out" in proc.stderr


def test_a_base_case_reads_its_own_pressure_file(tmp_path):
    """`extends`: the base case's pressure_file is the base's, not a file of that name next to
    the extending case."""
    base = building_copy(tmp_path, "base")
    text = base.read_text()
    old = ("pressure_height = [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]           # m above the wall base\n"
           "pressure = [80.0e3, 75.0e3, 65.0e3, 50.0e3, 35.0e3, 18.0e3, 0.0] # Pa")
    assert old in text
    base.write_text(text.replace(old, 'pressure_file = "p.csv"'))
    (base.parent / "p.csv").write_text("height,pressure\n0,1000\n3,0\n")
    child = tmp_path / "child" / "case.toml"
    child.parent.mkdir()
    child.write_text('[case]\nextends = "../base/case.toml"\n')
    (child.parent / "p.csv").write_text("height,pressure\n0,9\n3,9\n")   # must not be read
    load = load_case(child).section("structure")["load"]
    assert load["pressure"] == [1000.0, 0.0]

def test_a_bad_key_in_a_base_case_is_blamed_on_the_base(tmp_path):
    base = building_copy(tmp_path, "base")
    base.write_text(base.read_text().replace("mesh_size = 0.1 ", "mesh_size = -1.0", 1))
    child = tmp_path / "child" / "case.toml"
    child.parent.mkdir()
    child.write_text('[case]\nextends = "../base/case.toml"\n[structure.load]\npeak_force = -2.0\n')
    with pytest.raises(CaseError) as info:
        load_case(child)
    by_key = {p.key: p.file for p in info.value.problems}
    assert by_key["structure.mesh_size"] == str(base)
    assert by_key["structure.load.peak_force"] == str(child)


def test_set_case_extends_is_honoured(tmp_path):
    base = building_copy(tmp_path, "base")
    child = tmp_path / "child" / "case.toml"
    child.parent.mkdir()
    child.write_text('[case]\ntitle = "Child"\nstages = ["structure"]\n')
    case = load_case(child, ['case.extends="../base/case.toml"'])
    assert case.section("case")["title"] == "Child"
    assert case.section("structure")["load"]["pressure"][0] == 80.0e3   # from the base


def test_a_pressure_file_outside_the_case_folder_is_refused_without_its_content(tmp_path):
    case_file = building_copy(tmp_path)
    text = case_file.read_text()
    text = text.replace("pressure_height = [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]           # m above the wall base\n"
                        "pressure = [80.0e3, 75.0e3, 65.0e3, 50.0e3, 35.0e3, 18.0e3, 0.0] # Pa",
                        'pressure_file = "/etc/passwd"')
    case_file.write_text(text)
    with pytest.raises(CaseError) as info:
        load_case(case_file)
    message = str(info.value)
    assert "outside the case file's folder" in message and "root:" not in message
    (case_file.parent / "secret.csv").write_text("height,pressure\nroot:x:0:0,abc\n")
    case_file.write_text(text.replace('"/etc/passwd"', '"secret.csv"'))
    with pytest.raises(CaseError) as info:
        load_case(case_file)
    assert "line 2 is not two numbers" in str(info.value) and "root:x" not in str(info.value)


def test_a_run_that_cannot_fit_the_memory_is_refused_before_it_starts(tmp_path):
    proc = slidepm("run", "fictive-building", "--out", str(tmp_path / "runs"),
                   "--set", "structure.mesh_size=1e-5")
    assert proc.returncode == 2, proc.stderr
    assert "structure.mesh_size" in proc.stderr and "GiB" in proc.stderr
    assert not (tmp_path / "runs" / "fictive-building").exists()


def test_absurd_but_valid_settings_are_warned_about():
    from orchestrator import plausibility

    case = load_case(BUILDING, ["structure.mesh_size=500"])
    assert any("coarser than the thinnest member" in w for w in plausibility.warnings(case))
    assert plausibility.warnings(load_case(BUILDING)) == []
    costs = plausibility.estimate(load_case(BUILDING))
    assert costs[0].stage == "structure" and 500 < costs[0].triangles < 5000


def test_an_override_can_name_an_entry_of_a_list_of_tables():
    case = load_case(BUILDING, ["structure.materials[0].yield_stress=2.5e6"])
    assert case.section("structure")["materials"][0]["yield_stress"] == 2.5e6
    with pytest.raises(CaseError) as info:
        load_case(BUILDING, ["structure.materials[9].yield_stress=2.5e6"])
    assert "no [9]" in str(info.value)


def test_a_very_long_chain_of_extends_is_a_message(tmp_path):
    """1200 cases each extending the one before: a message, not a RecursionError."""
    shutil.copy(BUILDING, tmp_path / "c0.toml")
    for i in range(1, 1201):
        (tmp_path / f"c{i}.toml").write_text(f'[case]\nextends = "c{i - 1}.toml"\n')
    with pytest.raises(CaseError) as info:
        load_case(tmp_path / "c1200.toml")
    assert "chain of more than" in str(info.value)
    assert load_case(tmp_path / "c20.toml").section("structure")["mesh_size"] == 0.1
