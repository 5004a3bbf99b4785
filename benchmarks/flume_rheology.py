"""The flume cases with the sand's own parameters instead of a calibrated Newtonian slip bed.

    python benchmarks/flume_rheology.py [--cases flume-45,flume-65] [--deltas 25,35]
        [--set propagation.move_fraction=0.075 ...]

For each case: as shipped (Newtonian, Eq. 11's equivalent viscosity, a Navier slip bed), then the
sand as a Bingham material with Table 1's parameters used directly (plastic viscosity 1 Pa s,
yield stress c + p tan(phi) with Eq. 11's mean pressure: 416 Pa at 45 deg, 248 Pa at 65 deg) on
a no-slip bed and on Coulomb beds of the friction angles given (the flume's bed friction is not in the paper), and as a
granular material (the yield stress p tan(phi) with the local pressure) on the first of them. Prints, per
run: the arrival at the wall, the windowed peak and the residual force, the time steps, the
linear solves per step, the run's CPU time per step and its net volume correction (a run the
solver stops is printed with its reason). --set applies a case key to every run. One run at a
time, in a temporary folder.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from orchestrator.case import CaseError, load_case  # noqa: E402
from orchestrator.freefem import FreeFemError  # noqa: E402
from orchestrator.stages import propagation  # noqa: E402

CASES = Path(__file__).resolve().parent.parent / "cases"
BED_LINES = (1, 2)   # the incline and the runout of the shipped flume cases


def bed(condition: str, delta: float = 0.0) -> list[str]:
    sets = []
    for k in BED_LINES:
        sets += [f'propagation.lines[{k}].condition="{condition}"', f"propagation.lines[{k}].slip=0"]
        if condition == "coulomb":
            sets.append(f"propagation.lines[{k}].friction_angle={delta}")
    return sets


def run(name: str, sets: list[str], work: Path) -> dict:
    case = load_case(CASES / name / "case.toml", sets)
    folder = work / f"{name}-{len(list(work.iterdir()))}"
    start = time.monotonic()
    propagation.run(case, folder)
    raw = json.loads((folder / "result.json").read_text())
    raw["wall"] = time.monotonic() - start
    return raw


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default="flume-45")
    parser.add_argument("--deltas", default="25,35", help="Coulomb bed friction angles [deg]")
    parser.add_argument("--set", action="append", default=[], help="a case key for every run")
    args = parser.parse_args()
    bingham = ['propagation.rheology.model="bingham"']
    print("case       material / bed              arrival_s  peak_w_N_per_m  residual_N_per_m"
          "  steps  solves_per_step  cpu_ms_per_step  volume_correction")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for name in args.cases.split(","):
            variants = [("Newtonian / slip (shipped)", []),
                        ("Bingham / no-slip", bingham + bed("frictional"))]
            variants += [(f"Bingham / Coulomb {float(d):g} deg", bingham + bed("coulomb", float(d)))
                         for d in args.deltas.split(",")]
            first = float(args.deltas.split(",")[0])
            variants.append((f"granular / Coulomb {first:g} deg",
                             bingham + ["propagation.rheology.pressure_dependent=true"]
                             + bed("coulomb", first)))
            for label, sets in variants:
                try:
                    r = run(name, sets + args.set, work)
                except FreeFemError as exc:
                    print(f"{name:10} {label:27} stopped: {str(exc).split(': ', 2)[-1][:150]}", flush=True)
                    continue
                except CaseError as exc:
                    print(f"{name:10} {label:27} refused: {str(exc).split(': ', 1)[-1][:150]}", flush=True)
                    continue
                rheo = r.get("rheology") or {}
                iterations = rheo.get("picard_iterations_mean") or rheo.get("iterations_mean") or 1.0
                per_step = r["n_solves"] * iterations / max(r["steps"], 1)
                print(f"{name:10} {label:27} {r['arrival_time']:9.3f}  {r['peak_impact_force_windowed']:14.1f}"
                      f"  {r['residual_force']:16.1f}  {r['steps']:5d}  {per_step:15.2f}"
                      f"  {1e3 * r['run_time'] / max(r['steps'], 1):15.1f}"
                      f"  {100 * r['volume_correction_total']:+16.1f} %", flush=True)


if __name__ == "__main__":
    main()
