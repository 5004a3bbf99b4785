"""The compiled boundary-line kernels (freefem_scripts/plugins/slidepm_lines.cpp) against their
FreeFEM definitions in lib/propagation_lines.idp (propLinesKernel = 0), and the plugin's build
and hand-over to a run folder. See docs/propagation-solver.md, "Compiled kernels"."""
from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from pathlib import Path

import pytest

import numpy as np

from orchestrator import freefem
from propagation_fixtures import (FRICTIONAL, FRICTIONLESS, REMESH_CODES, collapsing_column,
                                  flume, read_csv, run_propagation, sliding_block,
                                  with_new_parameters)

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
import propagation_flume as bench  # noqa: E402

COMPARED_FILES = ("force.csv", "area_log.csv", "remesh.csv", "nodes_final.csv")


DEMO_FLOW = Path(__file__).resolve().parent / "data" / "demo_scene_flow" / "params.json"


def demo_flow(t_end: float) -> dict:
    """The demo scene's flow (its triggered mass, ground and shed; 0.5 m mesh, 0.18 m at the
    wall) up to t_end (s)."""
    params = with_new_parameters(json.loads(DEMO_FLOW.read_text())["params"])
    params.update(propTEnd=t_end, propVtkEvery=0)
    return params


def _unsigned_zeros(path: Path) -> list[list[str]]:
    """A CSV file's fields with -0 written as 0: a FreeFEM expression evaluates a P1 field at a
    vertex as a sum over the element's basis functions, which can turn a stopped node's -0 into
    0 where the compiled kernel keeps it; no other value can differ by it."""
    return [["0" if field == "-0" else field for field in line.split(",")]
            for line in path.read_text().splitlines()]


@pytest.mark.slow
def test_kernels_give_the_same_bits_as_the_freefem_loops(tmp_path):
    """The demo scene's flow up to 1.9 s (the impact on the shed at 0.92 s, the first boundary
    edge cutting the ground at 1.84 s) with each implementation: every history, the final node
    cloud and every counter are identical to the last bit (a zero's sign aside). The run
    exercises each kernel:
    crossed nodes projected (also at a corner and beyond a segment's end), approaching nodes
    snapped, nodes assigned to lines, a boundary edge cutting an obstacle, the constraint fields
    of the solve with a held corner (corner_hold on), the releases and the projection onto the
    lines, a re-triangulation's merge and alpha test, and the volume correction's guard (a
    correction was applied)."""
    runs = {}
    for kernel in (0, 1):
        params = demo_flow(1.9)
        params["propCornerHoldAngle"] = 20.0  # corner_hold = true: the held-corner kernel too
        params["propLinesKernel"] = kernel
        folder = tmp_path / f"kernel{kernel}"
        runs[kernel] = (folder, run_propagation(folder, params, timeout=900))
    (f0, r0), (f1, r1) = runs[0], runs[1]
    for name in COMPARED_FILES:
        assert _unsigned_zeros(f0 / name) == _unsigned_zeros(f1 / name), name
    drop = {"run_time", "wall_clock_time", "time_split", "wall_time", "folder"}
    assert {k: v for k, v in r0.items() if k not in drop} == \
        {k: v for k, v in r1.items() if k not in drop}
    corrections = r1["boundary_corrections"]
    assert corrections["crossed"] > 0 and corrections["snapped"] > 0
    assert corrections["corner"] > 0 and corrections["slip_caught"] > 0
    assert corrections["edge_cuts"] > 0 and corrections["released"] > 0
    assert r1["n_retriangulations"] > 0
    assert abs(r1["area_budget"]["correction_abs"]) > 0
    assert r1["checks"]["ok"]
    # the point of the kernels: the boundary corrections cost a fraction of the loops' time
    assert r1["time_split"]["boundary_corrections"] < 0.5 * r0["time_split"]["boundary_corrections"]


@pytest.mark.parametrize("name", ["column", "column without the carried bubble",
                                  "block on a slip bed", "flume with held corners"])
def test_the_compiled_step_solves_the_scripts_weak_form(tmp_path, name):
    """plugins/slidepm_stokes.cpp (propStokesKernel = 1) assembles the one-phase step with the
    bubbles condensed; over three steps it gives the velocities, pressures and energy terms of
    the script's own `solve stokes` (propStokesKernel = 0) to 1e-8: the same weak form, the
    same quadrature, penalties at the lines, a Navier slip bed, the carried bubble or not."""
    params = {
        "column": collapsing_column(h=0.1, propCarryBubble=True),
        "column without the carried bubble": collapsing_column(h=0.1, propCarryBubble=False),
        "block on a slip bed": sliding_block(propCarryBubble=True),
        "flume with held corners": flume(h=0.03, mu=100.0, propCarryBubble=True, bed=1,
                                         runout_bed=1, bed_slip=400.0),
    }[name]
    params.update(propTEnd=0.03, propDt=0.01)
    runs = {}
    for kernel in (0, 1):
        folder = tmp_path / str(kernel)
        res = run_propagation(folder, dict(params, propStokesKernel=kernel))
        nodes = read_csv(folder / "nodes_final.csv")
        runs[kernel] = (res, np.array([nodes["vx_m_per_s"], nodes["vy_m_per_s"], nodes["p_Pa"]]))
    (r0, a0), (r1, a1) = runs[0], runs[1]
    assert r0["steps"] == r1["steps"] == 3
    scale = np.abs(a0).max(axis=1)
    assert np.all(np.abs(a1 - a0).max(axis=1) <= 1e-8 * scale)
    for key in ("kinetic", "viscous_dissipation", "boundary_work", "time_stepping_dissipation",
                "correction_work", "residual"):
        assert r1["energy"][key] == pytest.approx(r0["energy"][key], rel=1e-8,
                                                  abs=1e-10 * r0["energy"]["potential_released"])
    # the wall's loads: the pressure's and the viscous traction's integrals (slpmWallForces)
    for key in ("peak_impact_force", "peak_viscous_force", "final_force", "final_contact_length"):
        assert r1[key] == pytest.approx(r0[key], rel=1e-8, abs=1e-9), key


@pytest.mark.parametrize("bed", ["frictional", "navier slip"])
def test_a_release_corrects_the_factorisation_instead_of_factorising_again(tmp_path, bed):
    """propReleaseUpdate = 1: the re-solve after nodes leave their lines is the kept
    factorisation's solution corrected by the removed penalties (lib/propagation_release.idp),
    with two columns a node on a frictional bed and one on a slip bed. Over 0.5 s of a flume
    run without remeshing (a remesh's triangulation turns the last bit into another mesh), it
    gives the positions, velocities and pressures of factorising again to 1e-8,
    with one factorisation a step. A correction with the wrong sign, scale or direction is off
    by the order of the released node's velocity."""
    over = dict(bed=FRICTIONLESS, runout_bed=FRICTIONLESS, bed_slip=400.0) \
        if bed == "navier slip" else {}
    runs = {}
    for update in (0, 1):
        params = flume(h=0.03, mu=100.0, t_end=0.5, propReleaseUpdate=update,
                       propRemeshMode=REMESH_CODES["none"], **over)
        folder = tmp_path / str(update)
        res = run_propagation(folder, params)
        nodes = read_csv(folder / "nodes_final.csv")
        runs[update] = (res, np.array([nodes[k] for k in ("x_m", "y_m", "vx_m_per_s",
                                                          "vy_m_per_s", "p_Pa")]))
    (r0, a0), (r1, a1) = runs[0], runs[1]
    assert r0["steps"] == r1["steps"]
    assert r0["n_release_solves"] == r1["n_release_solves"] > 0
    assert r0["n_release_updates"] == 0 and r0["n_factorisations"] == r0["n_solves"]
    assert r1["n_release_updates"] == r1["n_release_solves"]
    assert r1["n_factorisations"] == r1["steps"] == r1["n_solves"] - r1["n_release_updates"]
    assert a0.shape == a1.shape
    scale = np.abs(a0).max(axis=1)
    assert np.all(np.abs(a1 - a0) <= 1e-8 * scale[:, None])
    assert r1["energy"]["residual"] == pytest.approx(r0["energy"]["residual"], rel=1e-6,
                                                     abs=1e-9 * r0["energy"]["potential_released"])


def _flume_nodes(folder: Path, params: dict) -> tuple[dict, np.ndarray]:
    res = run_propagation(folder, params)
    nodes = read_csv(folder / "nodes_final.csv")
    return res, np.array([nodes[k] for k in ("x_m", "y_m", "vx_m_per_s", "vy_m_per_s", "p_Pa")])


@pytest.mark.skipif(not freefem.plugin_build_arguments("slidepm_mumps"),
                    reason="MUMPS's header is not installed (libmumps-seq-dev): the fallback "
                           "is tested below")
def test_the_kept_analysis_solves_like_freefems_solver(tmp_path):
    """propKeptAnalysis = 1 (plugins/slidepm_mumps.cpp): the step's system factorised with the
    first step's MUMPS analysis kept, in symmetric LDL^T, gives the positions, velocities and
    pressures of FreeFEM's solver (analysed again and factorised in LU every step) to 1e-8 over
    0.5 s of a flume with releases and without remeshing: one analysis for the whole run."""
    runs = {}
    for kept in (0, 1):
        params = flume(h=0.03, mu=100.0, t_end=0.5, propKeptAnalysis=kept,
                       propRemeshMode=REMESH_CODES["none"])
        runs[kept] = _flume_nodes(tmp_path / str(kept), params)
    (r0, a0), (r1, a1) = runs[0], runs[1]
    assert r0["steps"] == r1["steps"] and r0["n_release_solves"] == r1["n_release_solves"] > 0
    assert r0["n_analyses"] == r0["n_factorisations"] and r0["n_symmetric_factorisations"] == 0
    assert r1["n_analyses"] == 1
    assert r1["n_symmetric_factorisations"] == r1["n_factorisations"] == r1["steps"]
    scale = np.abs(a0).max(axis=1)
    assert np.all(np.abs(a1 - a0) <= 1e-8 * scale[:, None])


def test_without_mumps_headers_the_flow_uses_freefems_solver(tmp_path, monkeypatch):
    """A machine without libmumps-seq-dev builds plugins/slidepm_mumps.cpp as its fallback: the
    flow runs, analysing and factorising in LU every step as FreeFEM does."""
    build = tmp_path / "build"
    build.mkdir()
    for path in freefem.PLUGIN_BUILD_DIR.glob("*"):
        if path.suffix in (".so", ".sha256"):
            (build / path.name).write_bytes(path.read_bytes())
    monkeypatch.setattr(freefem, "PLUGIN_BUILD_DIR", build)
    needed, arguments = freefem.PLUGIN_OPTIONAL_LIBRARIES["slidepm_mumps"]
    monkeypatch.setitem(freefem.PLUGIN_OPTIONAL_LIBRARIES, "slidepm_mumps",
                        ((str(tmp_path / "no" / "dmumps_c.h"),), arguments))
    assert freefem.plugin_build_arguments("slidepm_mumps") == []
    params = collapsing_column(h=0.1, propCarryBubble=True)
    params.update(propTEnd=0.03, propDt=0.01)
    res = run_propagation(tmp_path / "run", params)
    assert res["steps"] == 3 and res["n_factorisations"] == 3
    assert res["n_analyses"] == 3 and res["n_symmetric_factorisations"] == 0
    assert "SLPM_WITH_MUMPS" not in (build / "slidepm_mumps.log").read_text()


def test_a_run_folder_carries_the_plugin_and_reruns_by_hand(tmp_path):
    """run_script copies the built plugin into the folder's lib/ and rerun.sh loads it from there,
    so a run folder repeats its run without the checkout's build directory."""
    params = bench.flume_case(65.0, t_end=0.05)
    folder = tmp_path / "short"
    run_propagation(folder, params)
    assert (folder / "lib" / "slidepm_lines.so").is_file()
    rerun = (folder / "rerun.sh").read_text()
    assert "FF_LOADPATH='lib;" in rerun


def test_the_plugin_source_is_part_of_the_stages_fingerprints():
    """The C++ a stage loads is an input of its fingerprint: the propagation's plugins, the
    slope's kernels and kept factorisation; the seepage and the structure load none."""
    script = (freefem.SCRIPTS_DIR / "propagation.edp").read_text()
    assert {"slidepm_lines", "slidepm_stokes", "slidepm_mumps"} <= set(freefem.loaded_plugins(script))
    slope_plugins = freefem.loaded_plugins((freefem.SCRIPTS_DIR / "slope.edp").read_text())
    assert set(slope_plugins) == {"slidepm_slope", "slidepm_mumps"}
    assert "slpmMohrCoulombReturn" in slope_plugins["slidepm_slope"]
    for name in ("seepage.edp", "structure.edp"):
        assert freefem.loaded_plugins((freefem.SCRIPTS_DIR / name).read_text()) == {}


def test_a_missing_compiler_is_a_clear_error(tmp_path, monkeypatch):
    """Without ff-c++ (libfreefem++-dev) the build fails with a message naming the package and
    `make setup`, not a traceback from deep inside the runner."""
    monkeypatch.setattr(freefem, "PLUGIN_BUILD_DIR", tmp_path / "build")
    monkeypatch.setattr(freefem.shutil, "which", lambda name: None)
    with pytest.raises(freefem.PluginBuildError) as info:
        freefem.build_plugin("slidepm_lines")
    message = str(info.value)
    assert "libfreefem++-dev" in message and "make setup" in message
    assert isinstance(info.value, freefem.FreeFemNotFound)  # the CLI's install hint path


def test_a_stale_build_is_rebuilt(tmp_path, monkeypatch):
    """The stamp holds the source's hash: an edited source is compiled again, a fresh build is
    kept. A stand-in ff-c++ counts the compilations (every propagation run exercises the real
    one)."""
    build = tmp_path / "build"
    count = tmp_path / "compilations"
    compiler = tmp_path / "ff-c++"
    compiler.write_text(f"#!/bin/sh\necho x >> '{count}'\necho built > \"${{1%.cpp}}.so\"\n")
    compiler.chmod(0o755)
    monkeypatch.setattr(freefem, "PLUGIN_BUILD_DIR", build)
    monkeypatch.setenv("PATH", f"{tmp_path}:{os.environ['PATH']}")

    def compilations() -> int:
        return len(count.read_text().split()) if count.is_file() else 0

    library = freefem.build_plugin("slidepm_lines")
    assert library.read_text() == "built\n" and compilations() == 1
    assert freefem.build_plugin("slidepm_lines") == library and compilations() == 1  # kept
    (build / "slidepm_lines.sha256").write_text("0" * 64 + "\n")     # as after an edit
    freefem.build_plugin("slidepm_lines")
    assert compilations() == 2
    digest = hashlib.sha256((freefem.PLUGIN_DIR / "slidepm_lines.cpp").read_bytes()).hexdigest()
    assert (build / "slidepm_lines.sha256").read_text().strip() == digest


TIMING_FIELDS = {"run_time", "wall_clock_time", "time_split", "wall_time", "folder"}


def test_the_runtime_tuning_changes_no_number(tmp_path, monkeypatch):
    """FreeFem++ with the allocator's tunables and the preloaded clock (freefem.runtime_tuning)
    gives the same bits as without: a short 65 deg flume run, every history and result."""
    params = bench.flume_case(65.0, t_end=0.1)
    runs = {}
    for setting in ("0", "1"):
        monkeypatch.setenv("SLIDEPM_RUNTIME_TUNING", setting)
        folder = tmp_path / f"tuning-{setting}"
        result = run_propagation(folder, params)
        runs[setting] = ({k: v for k, v in result.items() if k not in TIMING_FIELDS},
                         {name: (folder / name).read_bytes() for name in COMPARED_FILES})
    rerun = (tmp_path / "tuning-1" / "rerun.sh").read_text()
    assert "GLIBC_TUNABLES=glibc.malloc" in rerun and 'LD_PRELOAD="$(pwd)/lib/slidepm_preload.so"' in rerun
    assert (tmp_path / "tuning-1" / "lib" / "slidepm_preload.so").is_file()
    assert "LD_PRELOAD" not in (tmp_path / "tuning-0" / "rerun.sh").read_text()
    assert runs["1"][0]["steps"] > 5
    assert runs["0"] == runs["1"]


def test_the_preloaded_clock_is_monotone_and_keeps_up_with_the_cpu(tmp_path):
    """FreeFEM's clock() under the preload: never goes back, moves at least every 2 ms of a busy
    loop, and its span agrees with the process's CPU time from the kernel (os.wait4)."""
    import subprocess

    (tmp_path / "clock.edp").write_text(
        "real t0 = clock(), last = t0; int back = 0, moves = 0;\n"
        "for (int i = 0; i < 300000; i++) { real c = clock(); if (c < last) back++;"
        " if (c > last) moves++; last = c; }\n"
        'cout << "CLOCK " << t0 << " " << last << " " << back << " " << moves << endl;\n')
    env = freefem.freefem_environment()
    env.update(freefem.runtime_tuning())
    assert env["LD_PRELOAD"].endswith("slidepm_preload.so")
    with open(tmp_path / "out.txt", "w") as out:
        proc = subprocess.Popen([freefem.find_freefem(), "-nw", "-v", "0", "clock.edp"],
                                cwd=tmp_path, env=env, stdout=out)
        _, status, usage = os.wait4(proc.pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
    line = next(ln for ln in (tmp_path / "out.txt").read_text().splitlines()
                if ln.startswith("CLOCK"))
    t0, last, back, moves = (float(v) for v in line.split()[1:])
    cpu = usage.ru_utime + usage.ru_stime
    span = last - t0
    assert back == 0
    assert span > 0.05 and moves >= span / 0.002, (span, moves)
    # the loop is most of the run: its span is within the start-up (parsing, < 0.3 s) of the
    # kernel's count, and never above it
    assert cpu - 0.3 <= span <= cpu + 0.002, (span, cpu)


def test_progress_lines_reach_the_runner_while_freefem_runs(tmp_path):
    """FreeFEM's endl does not flush C stdio, so into a pipe its progress lines came only at the
    end; the preloaded library makes stdout line-buffered: three lines 0.4 s of CPU apart
    arrive spread over the run, each through run_script's progress callback."""
    (tmp_path / "params.idp").write_text("")
    script = tmp_path / "scripts" / "ticks.edp"
    script.parent.mkdir()
    script.write_text("for (int k = 0; k < 3; k++) {\n"
                      "  real t0 = clock(); while (clock() - t0 < 0.4) { real a = 1; }\n"
                      '  cout << "slidepm-progress: " << k << " 3 tick" << endl;\n}\n')
    seen = []
    freefem.run_script("ticks.edp", tmp_path / "run", override_dirs=[script.parent],
                       progress=lambda done, total, text: seen.append((time.monotonic(), done)))
    assert [d for _, d in seen] == [0, 1, 2]
    assert seen[2][0] - seen[0][0] > 0.5, seen


def test_the_attach_kernel_gives_the_same_bits_as_its_freefem_loop(tmp_path):
    """propagation.advanced.attach_on_lines (slpmAttachNodes against propAttachApproaching): the
    65 deg flume's sand as a Bingham material on a Coulomb bed, to 0.9 s (the impact). Free
    nodes are put back on the bed and the wall, and both implementations give the same run to
    the last bit (a zero's sign aside)."""
    from orchestrator.case import load_case
    from orchestrator.stages import propagation

    sets = ['propagation.rheology.model="bingham"', "propagation.end_time=0.9",
            "propagation.advanced.attach_on_lines=true"]
    for k in (1, 2):
        sets += [f'propagation.lines[{k}].condition="coulomb"', f"propagation.lines[{k}].slip=0",
                 f"propagation.lines[{k}].friction_angle=25"]
    case = load_case(Path(__file__).resolve().parent.parent / "cases" / "flume-65" / "case.toml",
                     sets)
    prop = case.section("propagation")
    mu, _ = propagation.viscosity(case, prop["mass"])
    base = propagation.propagation_params(case, prop["mass"], propagation.case_lines(case), mu)
    base.update(propVtkEvery=0, propWallTimeLimit=0.0)
    runs = {}
    for kernel in (0, 1):
        folder = tmp_path / f"kernel{kernel}"
        runs[kernel] = (folder, run_propagation(folder, dict(base, propLinesKernel=kernel),
                                                timeout=600))
    (f0, r0), (f1, r1) = runs[0], runs[1]
    assert r1["boundary_corrections"]["attached"] > 0
    for name in COMPARED_FILES:
        assert _unsigned_zeros(f0 / name) == _unsigned_zeros(f1 / name), name
    drop = {"run_time", "wall_clock_time", "time_split", "wall_time", "folder"}
    assert {k: v for k, v in r0.items() if k not in drop} == \
        {k: v for k, v in r1.items() if k not in drop}


def test_an_area_neutral_snap_keeps_the_area(tmp_path):
    """tests/data/area_neutral_snap.edp on hand-made polygons over the line y = 0 (decision 0015).
    slpmAreaNeutralShift: a front node 0.01 m above the line, ahead of its contact node (0, 0),
    with its other neighbour at (0.4, 0.5), lands at x = 0.5 - 0.01 x 0.4 / 0.5 = 0.492 (where the
    polygon's area is unchanged) and nothing else moves; a node 0.01 m above the line between two
    line nodes 1 m apart (a notch of 0.005 m2, which the normal snap alone adds) lands straight down,
    and the free corner (1, 0.5) takes the area back, moved 0.005 / (|(-0.5, 0.5) - (1, 0)| / 2)
    m along its area gradient, to (0.998, 0.494)."""
    freefem.run_script("area_neutral_snap.edp", tmp_path, timeout=60,
                       override_dirs=[Path(__file__).resolve().parent / "data"])
    values = dict(line.split() for line in (tmp_path / "area_neutral_snap.txt").read_text().splitlines())
    got = {key: float(value) for key, value in values.items()}
    assert abs(got["front_area_change"]) < 1e-12
    assert got["front_x"] == pytest.approx(0.492, abs=1e-12) and abs(got["front_y"]) < 1e-15
    assert got["front_other_move"] == 0 and got["front_shifted"] == 1
    assert abs(got["notch_area_change"]) < 1e-9          # the normal snap alone: +0.005 m2
    assert got["notch_x"] == pytest.approx(0.5, abs=1e-15) and abs(got["notch_y"]) < 1e-15
    assert got["notch_other_move"] == pytest.approx(0.005 / (0.5 * np.hypot(1.5, 0.5)), rel=1e-9)
    # the corner's area gradient is (R - D) turned, (0.25, 0.75): it moves by -0.008 x that
    assert got["notch_corner_x"] == pytest.approx(0.998, abs=1e-12)
    assert got["notch_corner_y"] == pytest.approx(0.494, abs=1e-12)


def test_a_move_that_movemesh_would_refuse_is_seen(tmp_path):
    """tests/data/move_validity.edp: the corner (0, 0) of the unit square's two triangles moves to
    (1 - 2e-8, 1e-8), next to the diagonal, which leaves its triangle 5e-9 m2 of its 0.5 m2.
    checkmovemesh's smallest area passes the moves' absolute bound (1e-8 h^2 m2 for h < 0.7 m),
    but FreeFEM's movemesh stops the run on it (an element under 1e-6 of its own area);
    slpmMoveAreaRatio gives the share kept, 1e-8, which slpmMoveKeepsElements (propMoveValid)
    refuses (<= 1e-5). Moved to (1 - 6e-5, 2e-5) the triangle keeps 4e-5, accepted. An
    inverting move gives a negative share, no move 1."""
    freefem.run_script("move_validity.edp", tmp_path, timeout=60,
                       override_dirs=[Path(__file__).resolve().parent / "data"])
    values = dict(line.split() for line in (tmp_path / "move_validity.txt").read_text().splitlines())
    got = {key: float(value) for key, value in values.items()}
    kept = 0.5 * (2.0e-8 * (1 - 1.0e-8) - 1.0e-8 * (1 - 2.0e-8))   # (B - A) x (D - A) / 2, A moved
    assert got["checkmovemesh_min_area"] == pytest.approx(kept, rel=1e-6)
    assert got["area_ratio"] == pytest.approx(kept / 0.5, rel=1e-6)
    assert got["movemesh_refused"] == 1
    assert got["sliver_kept"] == 0
    assert got["small_ratio"] == pytest.approx(4.0e-5, rel=1e-6) and got["small_kept"] == 1
    assert got["inverted_ratio"] == pytest.approx(-0.5, rel=1e-12) and got["inverted_kept"] == 0
    assert got["unmoved_ratio"] == 1 and got["unmoved_kept"] == 1
