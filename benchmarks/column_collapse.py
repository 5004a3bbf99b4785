"""The collapse of a liquid column (Martin & Moyce 1952, n^2 = 2) as a test of a fast,
low-viscosity flow: mesh study, viscosity, the old and new inertia, the remeshing modes.

    python benchmarks/column_collapse.py [--sizes 0.05 0.025 0.0125] [--workdir DIR] [--quick]

A column 0.5 m wide and 1 m high at rest on a frictionless floor against a frictionless wall
(tests/propagation_fixtures.collapsing_column), run to T = t sqrt(2 g / a) = 3.5, when its front
has run more than three column widths. Prints per run: the front Z = x / a at T = 2 and 3, the
energy budget up to the instant the front has run three widths (Z = 4) as fractions of the
potential energy released by then (kinetic, numerical = remeshing and transfer, time stepping,
residual), the number of remeshes and the CPU time. Runs:
  - the mesh study at 0.01 Pa s with the carried bubble (the default) and without it (the
    inertia before), on every --sizes;
  - 0.001 and 1 Pa s on the two coarsest sizes (the front should hardly depend on it);
  - the five remeshing modes at 0.05 m.
Martin & Moyce's front (their Fig. 3, a = 2.25 in) is printed beside: experiments lag every
simulation early on (the gate) and the floor was not frictionless, so it is context, not the
reference; the reference is the finest mesh.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from propagation_fixtures import (collapsing_column, column_front, energy_history,  # noqa: E402
                                  run_propagation)

WIDTH = 0.5
#: Martin & Moyce (1952) Fig. 3, n^2 = 2, a = 2.25 in: (T, Z) read from the figure.
MARTIN_MOYCE = np.array([[0.832, 1.217], [1.219, 1.474], [1.997, 2.292], [2.547, 2.995],
                         [3.345, 4.134], [4.034, 4.944]])
REMESH_MODES = {"none": 0, "adapt": 1, "retriangulate": 2, "hybrid": 3, "boundary": 4}


def budget_until_front(folder: Path, z_front: float = 4.0) -> dict:
    """Energy terms at the first step the front reaches Z = z_front, over the released energy."""
    import math
    from propagation_fixtures import read_csv

    hist = energy_history(folder)
    force = read_csv(folder / "force.csv")
    z = np.array(force["front_m"]) / WIDTH
    k = int(np.argmax(z >= z_front)) if (z >= z_front).any() else len(z) - 1
    released = hist["potential_released_J_per_m"][k]
    return {"T": hist["t_s"][k] * math.sqrt(2 * 9.81 / WIDTH),
            **{key: hist[key + "_J_per_m"][k] / released for key in
               ("kinetic", "numerical_dissipation", "time_stepping_dissipation", "residual",
                "viscous_dissipation", "correction_work")}}


def run(work: Path, label: str, **over) -> dict:
    folder = work / label
    res = run_propagation(folder, collapsing_column(width=WIDTH, end_T=3.5, **over),
                          timeout=7200, allow_error=True)
    z2, z3 = column_front(folder, WIDTH, (2.0, 3.0))
    b = budget_until_front(folder)
    row = {"label": label, "Z2": z2, "Z3": z3, "remeshes": res["n_remeshings"],
           "cpu": res["run_time"], "ok": res["checks"]["ok"], **b}
    print(f"{label:32s} Z(2) {z2:.3f}  Z(3) {z3:.3f}  until Z=4 (T {b['T']:.2f}): kinetic "
          f"{100 * b['kinetic']:5.1f} %  numerical {100 * b['numerical_dissipation']:5.2f} %  "
          f"time stepping {100 * b['time_stepping_dissipation']:5.2f} %  residual "
          f"{100 * b['residual']:+6.2f} %  remeshes {res['n_remeshings']:4d}  cpu "
          f"{res['run_time']:7.1f} s  {'ok' if res['checks']['ok'] else 'CHECKS FAILED'}",
          flush=True)
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", type=float, default=[0.05, 0.025, 0.0125])
    ap.add_argument("--workdir", type=Path, default=None)
    ap.add_argument("--quick", action="store_true", help="the two coarsest sizes, no modes")
    args = ap.parse_args()
    work = args.workdir or Path(tempfile.mkdtemp(prefix="slidepm-column-"))
    sizes = sorted(args.sizes, reverse=True)[:2] if args.quick else sorted(args.sizes, reverse=True)
    mm = np.interp([2.0, 3.0], MARTIN_MOYCE[:, 0], MARTIN_MOYCE[:, 1])
    print(f"Martin & Moyce (1952): Z(2) {mm[0]:.3f}  Z(3) {mm[1]:.3f}")
    rows = []
    for carry in (True, False):
        for h in sizes:
            rows.append(run(work, f"mu 0.01 h {h} {'carried' if carry else 'dropped'} bubble",
                            h=h, mu=0.01, propCarryBubble=carry))
    for mu in (0.001, 1.0):
        for h in sizes[:2]:
            rows.append(run(work, f"mu {mu} h {h} carried bubble", h=h, mu=mu))
    if not args.quick:
        for mode, code in REMESH_MODES.items():
            rows.append(run(work, f"remesh {mode} h 0.05", h=0.05, mu=0.01, propRemeshMode=code))
    print("\n| run | Z(T=2) | Z(T=3) | kinetic | numerical | time stepping | residual | remeshes | CPU s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['label']} | {r['Z2']:.3f} | {r['Z3']:.3f} | {100 * r['kinetic']:.1f} % | "
              f"{100 * r['numerical_dissipation']:.2f} % | {100 * r['time_stepping_dissipation']:.2f} % | "
              f"{100 * r['residual']:+.2f} % | {r['remeshes']} | {r['cpu']:.0f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
