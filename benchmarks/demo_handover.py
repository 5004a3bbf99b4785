"""The demo scene's verdict against the flow's time step and mesh: does the hand-over settle?

    python benchmarks/demo_handover.py [--out DIR] [--steps 0.02 0.01 0.005] [--meshes 0.18 0.15]
        [--set KEY=VALUE ...]

Runs cases/demo-scene once per setting under one output root (the slope stage runs once and is
copied to the others), with the shipped time step on every mesh and the shipped mesh at every
time step. Prints per run: the flow's steps and CPU time, the windowed peak, both load cases
handed to the shed (the windowed peak's and the largest moment's: window end, resultant height,
capacity/demand, damage class), the governing verdict, and its change against the shipped
setting. --set applies a case key to every run (e.g. an old path of the solver).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestrator.case import load_case  # noqa: E402
from orchestrator.pipeline import run_case  # noqa: E402

CASE = ROOT / "cases" / "demo-scene" / "case.toml"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--steps", nargs="+", type=float, default=[0.02, 0.01, 0.005])
    ap.add_argument("--meshes", nargs="+", type=float, default=[0.18, 0.15])
    ap.add_argument("--set", action="append", default=[], help="a case key for every run")
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="slidepm-demo-"))
    shipped = load_case(CASE).section("propagation")
    settings = [(dt, shipped["mesh_size"]) for dt in args.steps]
    settings += [(shipped["time_step"], h) for h in args.meshes if h != shipped["mesh_size"]]
    rows = []
    for dt, h in settings:
        case = load_case(CASE, [f"propagation.time_step={dt}", f"propagation.mesh_size={h}"] + args.set)
        case.name = f"demo-scene-dt{dt:g}-h{h:g}"
        summary = run_case(case, out, echo=lambda _: None, make_figures=False)
        prop = summary["stages"]["propagation"]["values"]
        st = summary["stages"]["structure"]["values"]
        rows.append((dt, h, prop, st))
        print(f"dt {dt:g} s, h {h:g} m: {prop['steps']} steps, {prop['run_time']:.0f} s CPU, "
              f"windowed peak {prop['peak_impact_force_windowed'] / 1e3:.1f} kN/m; governing "
              f"{st['governing_load']}: capacity/demand {st['capacity_demand_ratio']:.3f}, class "
              f"{st['damage_class']}", flush=True)
        for c in st["load_cases"]:
            print(f"    {c['name']:15s} window to {c['window_end']:.2f} s, resultant "
                  f"{c['resultant_height']:.3f} m, capacity/demand {c['capacity_demand_ratio']:.3f}, "
                  f"class {c['damage_class']}")
    base = next(r for r in rows if r[0] == shipped["time_step"] and r[1] == shipped["mesh_size"])
    ref = base[3]["capacity_demand_ratio"]
    print("\n| time step [s] | mesh [m] | steps | flow CPU [s] | windowed peak [kN/m] | governing load | "
          "resultant [m] | capacity/demand | change | class |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for dt, h, prop, st in rows:
        ratio = st["capacity_demand_ratio"]
        print(f"| {dt:g} | {h:g} | {prop['steps']} | {prop['run_time']:.0f} | "
              f"{prop['peak_impact_force_windowed'] / 1e3:.1f} | {st['governing_load']} | "
              f"{st['governing_load_resultant_height']:.3f} | {ratio:.3f} | "
              f"{100 * (ratio / ref - 1):+.1f} % | {st['damage_class']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
