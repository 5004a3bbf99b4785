"""The Wenjia event's flow with the paper's Bingham parameters (Table 2) instead of mu_N.

    python benchmarks/wenjia_rheology.py [--out DIR] [--correction-limit 0.05]
        [--mesh-sizes 2] [--runs shipped,slip,coulomb34,coulomb20] [--set KEY=VALUE ...]

Runs cases/wenjia-event's seepage, slope and flow (the structure is left out) as shipped
(Newtonian, mu_N = 1e6 Pa s, the Navier slip bed calibrated on the 100 s arrival), then with
Table 2 (Dai et al. 2017: eta_B 136 Pa s, phi 34 deg, c 0.8 kPa) as a Bingham law used
directly (yield stress c + p tan(phi), p the 12 m thick mass's mean pressure), on the same slip
bed and on Coulomb beds of 34 and 20 deg. The Bingham runs allow a volume correction of
--correction-limit (the default 2 % stops them before the impact). Prints per run: the arrival
at the building, the windowed peak (2 s) and its time, the force at the end and where the run
stopped, and the net volume correction. With several --mesh-sizes [m] the flow runs on each (the
slope keeps its own mesh), to measure the volume drift against the mesh. --set applies a case
key to every run. One run at a time; the slope runs once (same output root, same fingerprint).
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from orchestrator.case import CaseError, load_case  # noqa: E402
from orchestrator.pipeline import StageFailed, run_case  # noqa: E402

BINGHAM = ['propagation.rheology.model="bingham"', "propagation.bingham.viscosity=136",
           "propagation.bingham.friction_angle=34", "propagation.bingham.cohesion=800",
           "propagation.bingham.mass_length=163"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--correction-limit", type=float, default=0.05)
    ap.add_argument("--mesh-sizes", default="2", help="flow mesh sizes [m], comma-separated")
    ap.add_argument("--runs", default="shipped,slip,coulomb34,coulomb20")
    ap.add_argument("--set", action="append", default=[], help="a case key for every run")
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="slidepm-wenjia-"))
    base = ['case.stages=["seepage", "slope", "propagation"]'] + args.set
    limit = [f"propagation.correction_limit={args.correction_limit}"]
    runs = {"shipped": ("Newtonian mu_N / slip (shipped)", []),
            "slip": ("Bingham Table 2 / slip", BINGHAM + limit)}
    runs.update({f"coulomb{d}": (f"Bingham Table 2 / Coulomb {d} deg", BINGHAM + limit + [
        'propagation.ground_condition="coulomb"', f"propagation.ground_friction_angle={d}",
        "propagation.ground_slip=0"]) for d in (34, 20)})
    variants = [(f"{runs[name][0]}, {h:g} m", runs[name][1] + [f"propagation.mesh_size={h:g}"])
                for h in (float(v) for v in args.mesh_sizes.split(","))
                for name in args.runs.split(",")]
    print("| law / bed, flow mesh | arrival [s] | windowed peak [MN/m] (time [s]) | force at the end [MN/m] | end [s] | volume correction | steps / solves | solves at the iteration cap (misfit up to) | stopped |")
    print("|---|---|---|---|---|---|---|---|---|")
    for k, (label, sets) in enumerate(variants):
        bingham = any("rheology" in s for s in sets)
        try:
            case = load_case(_case_file(out, bingham), base + sets)
        except CaseError as exc:
            print(f"| {label} | refused: {str(exc).split(': ', 1)[-1][:150]} | | | | | | | |", flush=True)
            continue
        case.name = f"wenjia-{k}"
        try:
            run_case(case, out, echo=lambda _: None, make_figures=False)
            stopped = "no"
        except StageFailed as exc:
            stopped = str(exc).split("stopped: ")[-1].split(" (")[0][:90]
        rows = _force_rows(out / case.name / "propagation" / "force.csv")
        arrival = next((t for t, f in rows if f > 0), float("nan"))
        peak, peak_t = _windowed_peak(rows, 2.0)
        end_t, end_f = rows[-1]
        result = json.loads((out / case.name / "propagation" / "result.json").read_text())
        correction = 100 * result.get("volume_correction_total", float("nan"))
        law = result.get("rheology", {})
        capped = (f"{law['picard_capped_solves']} ({law['picard_capped_misfit_max']:.2f})"
                  if "picard_capped_solves" in law else "")
        print(f"| {label} | {arrival:.1f} | {peak / 1e6:.2f} ({peak_t:.1f}) | {end_f / 1e6:.2f} | "
              f"{end_t:.1f} | {correction:+.1f} % | {result.get('steps')} / {result.get('n_solves')} "
              f"| {capped} | {stopped} |", flush=True)
    return 0


def _case_file(out: Path, bingham: bool) -> Path:
    """The shipped case, or for a Bingham law the same without its Newtonian mu_N (a case may not
    give both), written next to the runs."""
    path = ROOT / "cases" / "wenjia-event" / "case.toml"
    if not bingham:
        return path
    text = path.read_text().replace(
        'extends = ["../wenjia-slope/case.toml", "../fictive-building/case.toml"]',
        f'extends = ["{ROOT}/cases/wenjia-slope/case.toml", "{ROOT}/cases/fictive-building/case.toml"]')
    text = "\n".join(line for line in text.splitlines() if not line.startswith("viscosity = 1.0e6"))
    target = out / "wenjia-bingham.toml"
    out.mkdir(parents=True, exist_ok=True)
    target.write_text(text + "\n")
    return target


def _force_rows(path: Path) -> list[tuple[float, float]]:
    import csv
    with open(path) as fh:
        return [(float(r["t_s"]), float(r["force_N_per_m"])) for r in csv.DictReader(fh)]


def _windowed_peak(rows, window: float) -> tuple[float, float]:
    """The largest mean force over a trailing window [s], weighted by the steps' durations."""
    best, best_t = 0.0, 0.0
    for i, (t, _) in enumerate(rows):
        total = span = 0.0
        for j in range(i, 0, -1):
            t1, f1 = rows[j]
            t0 = rows[j - 1][0]
            if t1 <= t - window:
                break
            dt = t1 - max(t0, t - window)
            total += f1 * dt
            span += dt
        if span > 0 and total / span > best:
            best, best_t = total / span, t
    return best, best_t


if __name__ == "__main__":
    sys.exit(main())
