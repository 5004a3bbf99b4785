"""Speed of the slope stage's compiled kernels and solver, old paths against new, in one run.

    python benchmarks/slope_speed.py [--case demo-scene] [--repeat 2] [--paths ...] [--workdir DIR]

Runs the case's seepage and slope stages once, then reruns each FreeFem++ run of the slope
stage (the coarse pass in pass-0/ and the refined pass) from its folder along each path, in
turn, so that all see the same machine:
  script    the stress update and Newton matrix in the script (lib/mohr_coulomb.idp's vectorised
            mcReturnVec, the varf vTan), FreeFEM's MUMPS solver
  compiled  both compiled (plugins/slidepm_slope.cpp), FreeFEM's MUMPS solver (a new analysis
            and LU every Newton iteration)
  kept      compiled, the Newton matrix factorised with MUMPS's analysis kept
            (plugins/slidepm_mumps.cpp, decision 0009): the shipped default
Prints per pass and path the CPU seconds of FreeFem++ (os.wait4), the Newton iterations and the
critical value, which must not move.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestrator import freefem  # noqa: E402
from orchestrator.case import load_case  # noqa: E402
from orchestrator.pipeline import run_case  # noqa: E402

PATHS = {
    "script": {"slopeStressKernel": 0, "slopeTangentKernel": 0, "slopeKeptAnalysis": 0},
    "compiled": {"slopeStressKernel": 1, "slopeTangentKernel": 1, "slopeKeptAnalysis": 0},
    "kept": {"slopeStressKernel": 1, "slopeTangentKernel": 1, "slopeKeptAnalysis": 1},
}


def with_path(folder: Path, path: str) -> None:
    """Set the switches of ``path`` in the folder's params.idp."""
    params = folder / "params.idp"
    text = params.read_text()
    for name, value in PATHS[path].items():
        text = re.sub(rf"(int {name} = )\d+;", rf"\g<1>{value};", text)
    params.write_text(text)


def rerun(folder: Path) -> dict:
    """One FreeFem++ run of the stage in ``folder`` as slidepm starts it: its CPU time and its
    answer."""
    env = freefem.freefem_environment(extra_include=[folder / "lib"], extra_load=[folder / "lib"])
    env.update(freefem._tuning_in_folder(folder))
    proc = subprocess.Popen([freefem.find_freefem(), "-nw", "-v", "0", "slope.edp"], cwd=folder,
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{folder}: FreeFem++ failed")
    res = json.loads((folder / "result.json").read_text())
    value = res.get("critical_water_depth", res.get("factor_of_safety"))
    return {"cpu_s": usage.ru_utime + usage.ru_stime, "iterations": sum(res["step_iterations"]),
            "value": value}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="demo-scene")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--paths", nargs="+", default=list(PATHS), choices=list(PATHS))
    ap.add_argument("--workdir", type=Path, default=None)
    args = ap.parse_args()
    work = args.workdir or Path(tempfile.mkdtemp(prefix="slidepm-slope-speed-"))
    case = load_case(ROOT / "cases" / args.case / "case.toml")
    run_case(case, work, ["seepage", "slope"], echo=lambda _: None, make_figures=False, force=True)
    stage = work / case.name / "slope"
    passes = [p for p in sorted(stage.glob("pass-*")) if (p / "slope.edp").is_file()] + [stage]
    rows = []
    for _ in range(args.repeat):
        for folder in passes:
            for path in args.paths:
                with_path(folder, path)
                rows.append((folder.name if folder != stage else "refined", path, rerun(folder)))
    for folder in passes:
        with_path(folder, "kept")
    print("| pass | path | CPU [s] | Newton iterations | critical value |")
    print("|---|---|---|---|---|")
    for name, path, row in rows:
        print(f"| {name} | {path} | {row['cpu_s']:.1f} | {row['iterations']} | "
              f"{row['value']:.6g} |")
    print(f"\nrun folder: {work / case.name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
