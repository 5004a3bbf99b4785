"""Speed of the propagation stage, old path against new, measured in one run.

    python benchmarks/propagation_speed.py [--flows demo flume-45] [--t-end T] [--workdir DIR]

Flows: the demo scene's (benchmarks/data/demo_flow_params.json: its triggered mass, ground and
shed, the shipped uniform 0.18 m mesh at 0.02 s) and cases/flume-45 as shipped. Paths, each
on the same flow:
  old          bubble dropped every step, FreeFEM's `solve` with UMFPACK (the solver before the
               carried bubble)
  carried      the carried bubble, FreeFEM's `solve` with UMFPACK (the new scheme, old solve)
  refactorise  the carried bubble, the compiled condensed step (plugins/slidepm_stokes.cpp) with
               MUMPS, factorised again for each re-solve after releases
  corrected    the same, with a re-solve after releases done by correcting the last
               factorisation (advanced.release_update), FreeFEM's MUMPS solver (analysed and
               factorised in LU every step)
  new          the same, factorised with MUMPS's analysis kept while the mesh is unchanged, in
               LDL^T when symmetric (advanced.kept_analysis, plugins/slidepm_mumps.cpp): the
               shipped default (the same as corrected on a machine without libmumps-seq-dev)
Prints per flow and path: steps, linear solves and factorisations per step, CPU time per solve,
the time split of result.json (s CPU), the total, and the answers (windowed peak force,
arrival) so that a faster path is seen to give the same flow. One FreeFEM run at a time; times are CPU seconds of FreeFEM.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from orchestrator.case import load_case  # noqa: E402
from orchestrator.stages import propagation  # noqa: E402
from propagation_fixtures import run_propagation, with_new_parameters  # noqa: E402

PATHS = {
    "old": {"propCarryBubble": False, "propStokesKernel": 0},
    "carried": {"propCarryBubble": True, "propStokesKernel": 0},
    "refactorise": {"propCarryBubble": True, "propStokesKernel": 1, "propReleaseUpdate": 0},
    "corrected": {"propCarryBubble": True, "propStokesKernel": 1, "propReleaseUpdate": 1,
                  "propKeptAnalysis": 0},
    "new": {"propCarryBubble": True, "propStokesKernel": 1, "propReleaseUpdate": 1,
            "propKeptAnalysis": 1},
}
PARTS = ("setup", "solve", "state", "move", "boundary_corrections", "remeshing",
         "record_and_volume_correction", "history_and_output")


def demo_flow() -> dict:
    """The demo scene's flow as its stage writes it (benchmarks/data/demo_flow_params.json)."""
    recorded = json.loads((ROOT / "benchmarks" / "data" / "demo_flow_params.json").read_text())["params"]
    return with_new_parameters(recorded)


def case_flow(name: str) -> dict:
    case = load_case(ROOT / "cases" / name / "case.toml")
    mu, _ = propagation.viscosity(case, case.section("propagation")["mass"])
    params = propagation.propagation_params(case, case.section("propagation")["mass"],
                                            propagation.case_lines(case), mu)
    params.update(propVtkEvery=0, propWallTimeLimit=0.0)
    return params


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flows", nargs="+", default=["demo", "flume-45"])
    ap.add_argument("--paths", nargs="+", default=list(PATHS), choices=list(PATHS))
    ap.add_argument("--t-end", type=float, default=None, help="end time [s] (default: the case's)")
    ap.add_argument("--workdir", type=Path, default=None)
    args = ap.parse_args()
    work = args.workdir or Path(tempfile.mkdtemp(prefix="slidepm-speed-"))
    rows = []
    for flow in args.flows:
        base = demo_flow() if flow == "demo" else case_flow(flow)
        if args.t_end:
            base["propTEnd"] = args.t_end
        for path in args.paths:
            res = run_propagation(work / flow / path, dict(base, **PATHS[path]), timeout=7200,
                                  allow_error=True)
            split = res["time_split"]
            total = sum(split[p] for p in PARTS)
            solves = res.get("n_solves") or res["steps"]
            factorised = res.get("n_factorisations") or solves
            analysed = res.get("n_analyses") or factorised
            rows.append((flow, path, res["steps"], solves / res["steps"],
                         factorised / res["steps"], analysed, split["solve"] / solves,
                         split, total, res["peak_impact_force_windowed"], res["arrival_time"],
                         res["checks"]["ok"]))
            print(f"{flow:9s} {path:11s} steps {res['steps']:5d}  solves/step {solves / res['steps']:.2f}  "
                  f"factorisations/step {factorised / res['steps']:.2f}  analyses {analysed:4d}  "
                  f"per solve {1e3 * split['solve'] / solves:6.1f} ms  total {total:7.1f} s  "
                  f"windowed peak {res['peak_impact_force_windowed']:.5g} N/m  arrival "
                  f"{res['arrival_time']:.4g} s  checks {'ok' if res['checks']['ok'] else 'FAILED'}",
                  flush=True)
    print("\n| flow | path | steps | solves/step | factorisations/step | analyses | ms/solve | " +
          " | ".join(PARTS) +
          " | total s | windowed peak N/m | arrival s |")
    print("|" + "---|" * (8 + len(PARTS) + 2))
    for flow, path, steps, sps, fps, ana, per, split, total, peak, arrival, _ in rows:
        print(f"| {flow} | {path} | {steps} | {sps:.2f} | {fps:.2f} | {ana} | {1e3 * per:.1f} | " +
              " | ".join(f"{split[p]:.1f}" for p in PARTS) +
              f" | {total:.1f} | {peak:.4g} | {arrival:.3g} |")
    return 0 if all(r[-1] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
