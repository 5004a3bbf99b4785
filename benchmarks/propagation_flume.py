"""Flume benchmark of the stage-2 propagation solver (paper Sect. 3, Figs. 5-7, Table 1).

Five inclinations (45-65 deg). The front of a 0.3 x 0.1 m block travels 1.80 m (Eq. 10): along
the incline, then a horizontal runout (default 0.3 m) to a vertical obstacle 0.3 m high.
Sand: rho = 1379 kg/m3, Table 1 Bingham eta_B = 1 Pa s, phi = 41 deg, c = 0.

Bed (third round, docs/propagation-solver.md): the channel bed (incline and runout) is a
frictionless line with a Navier slip coefficient beta (tangential traction -beta v.t); the
obstacle face and top are frictional, the back of the obstacle frictionless (paper). Both
coefficients are Eq. 11-type linearisations of the Mohr-Coulomb/Bingham material at a design
point, per inclination a, with the initial block (thickness H0 = 0.1 m):
  mu_N = (p tan(phi) + c) / gamma* + eta_B, p = 0.5 rho g cos(a) H0 (mean pressure of the block),
  gamma* = 1.80 / (0.3 t_arrival)                                   (Eqs. 10, 11);
  beta = (p_b tan(phi) + c) / v*,  p_b = rho g cos(a) H0 (basal pressure), v* = 1.80 / t_arrival
with t_arrival = 1 s. --bed frictional gives the paper's no-slip bed, with the area predictor
(it runs, but the mass creeps as a viscous current and does not reach the wall in a few seconds;
docs/propagation-solver.md, "No-slip bed"); --mu / --beta override.

    python benchmarks/propagation_flume.py out.png [--h 0.03] [--dt 0.005] [--t-end 3.0]
        [--angles 45 50 55 60 65] [--runout 0.3] [--mu MU] [--beta BETA] [--workdir DIR]

Prints per angle: peak force (raw and 0.05 s windowed), peak time, arrival time, residual
(mean over the last 0.05 s), hydrostatic estimate of the deposit at rest (level surface in the
corner of incline, runout and wall: R d + d^2 / (2 tan a) = A, F = rho g d^2 / 2), mass error,
volume correction total, nodes inside an obstacle, run time and the result.json checks; saves
the five force histories in one figure (like Fig. 7). A failed angle is reported, not hidden;
the exit code is 1 when any run failed a check.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from orchestrator.freefem import FreeFemError  # noqa: E402
from orchestrator.rheology import design_shear_rate, equivalent_viscosity  # noqa: E402
from propagation_fixtures import (FRICTIONAL, FRICTIONLESS, flume, hydrostatic_deposit,  # noqa: E402
                                  read_csv, run_propagation)

RHO, ETA_B, PHI, COH, G = 1379.0, 1.0, 41.0, 0.0, 9.81
PATH, MASS_LEN, MASS_H = 1.80, 0.3, 0.1
T_ARRIVAL = 1.0


def calibrated_viscosity(angle: float, arrival_time: float = T_ARRIVAL):
    """Eq. 11 with p = mean pressure of the initial block on the incline."""
    p = 0.5 * RHO * G * math.cos(math.radians(angle)) * MASS_H
    return equivalent_viscosity(ETA_B, PHI, COH, p, design_shear_rate(PATH, MASS_LEN, arrival_time))


def calibrated_slip(angle: float, arrival_time: float = T_ARRIVAL) -> float:
    """Navier slip beta [Pa s/m]: the Mohr-Coulomb basal stress of the initial block divided by
    the design velocity 1.80 m / t_arrival (the bed analogue of Eq. 11)."""
    pb = RHO * G * math.cos(math.radians(angle)) * MASS_H
    return (pb * math.tan(math.radians(PHI)) + COH) / (PATH / arrival_time)


def flume_case(angle: float, h: float = 0.03, dt: float = 0.005, t_end: float = 3.0,
               runout: float = 0.3, mu: float | None = None, beta: float | None = None,
               bed: str = "slip", **over) -> dict:
    """Parameters of one flume run (see the module docstring)."""
    mu = calibrated_viscosity(angle).equivalent_viscosity if mu is None else mu
    beta = calibrated_slip(angle) if beta is None else beta
    kw = dict(bed=FRICTIONLESS, runout_bed=FRICTIONLESS, bed_slip=beta) if bed == "slip" else \
        dict(bed=FRICTIONAL, runout_bed=FRICTIONAL, bed_slip=0.0, propAreaPredictor=True)
    # the node move per step is capped at 0.15 h (propMoveFraction; default 0.3): at 0.3 the
    # impact at 60-65 deg needed a volume correction above the 2 % limit (measured 2.4 %)
    kw.setdefault("propMoveFraction", 0.15)
    kw.update(over)
    return flume(angle_deg=angle, travel=PATH - runout, runout=runout, h=h, dt=dt, t_end=t_end,
                 mu=mu, rho=RHO, propProgressEvery=100000, **kw)


def run_sweep(work: Path, angles, timeout: float = 300.0, **case) -> list:
    """Run every angle; returns [(angle, result or None, params)]. Each result gets
    'hydrostatic' (the deposit estimate) and 'history' (t, force)."""
    rows = []
    for ang in angles:
        folder = Path(work) / f"angle_{ang:g}"
        params = flume_case(ang, **case)
        try:
            r = run_propagation(folder, params, timeout=timeout, allow_error=True)
        except FreeFemError as e:
            print(f"{ang:5.0f} deg: FAILED: {e}")
            rows.append((ang, None, params))
            continue
        r["hydrostatic"] = hydrostatic_deposit(ang, case.get("runout", 0.3), r["area_initial"])
        f = read_csv(folder / "force.csv")
        r["history"] = (f["t_s"], f["force_N_per_m"])
        r["mu"], r["beta"] = params["propMuS"], max(params["propLineSlip"])
        rows.append((ang, r, params))
    return rows


def checks_text(r: dict) -> str:
    """'ok', or the names of the run checks that failed."""
    bad = [k for k, v in r["checks"].items() if not v]
    return "ok" if not bad else "FAILED " + ",".join(bad)


def print_table(rows) -> None:
    print(f"{'angle':>5} {'mu':>5} {'beta':>5} {'peak':>7} {'peak_w':>7} {'t_peak':>6} {'arrive':>6} "
          f"{'resid':>6} {'hydro':>6} {'mass err':>9} {'vol corr':>9} {'in':>3} {'run s':>6} checks")
    for ang, r, _ in rows:
        if r is None:
            print(f"{ang:5.0f}   failed")
            continue
        print(f"{ang:5.0f} {r['mu']:5.1f} {r['beta']:5.0f} {r['peak_impact_force']:7.1f} "
              f"{r['peak_impact_force_windowed']:7.1f} {r['peak_time']:6.3f} {r['arrival_time']:6.3f} "
              f"{r['residual_force']:6.1f} {r['hydrostatic']:6.1f} {r['mass_error']:+9.2e} "
              f"{r['volume_correction_total']:+9.2e} {r['nodes_inside_max']:3d} {r['wall_time']:6.1f} "
              f"{checks_text(r)}"
              + (f" ({r['error']})" if r.get("error") else ""))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("figure")
    ap.add_argument("--angles", type=float, nargs="+", default=[45, 50, 55, 60, 65])
    ap.add_argument("--h", type=float, default=0.03)
    ap.add_argument("--dt", type=float, default=0.005)
    ap.add_argument("--t-end", type=float, default=3.0)
    ap.add_argument("--runout", type=float, default=0.3)
    ap.add_argument("--mu", type=float, default=None)
    ap.add_argument("--beta", type=float, default=None)
    ap.add_argument("--bed", choices=["slip", "frictional"], default="slip")
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument("--workdir", type=Path, default=None)
    a = ap.parse_args(argv)
    work = a.workdir or Path(tempfile.mkdtemp(prefix="flume_"))
    t0 = time.monotonic()
    rows = run_sweep(work, a.angles, timeout=a.timeout, h=a.h, dt=a.dt, t_end=a.t_end,
                     runout=a.runout, mu=a.mu, beta=a.beta, bed=a.bed)
    print(f"h = {a.h} m, dt <= {a.dt} s, t_end = {a.t_end} s, runout = {a.runout} m, bed = {a.bed}; "
          f"sweep {time.monotonic() - t0:.0f} s")
    print_table(rows)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4))
    for ang, r, _ in rows:
        if r is not None:
            ax.plot(*r["history"], label=f"{ang:g} deg")
    ax.set_xlabel("time [s]"); ax.set_ylabel("impact force [N/m]")
    ax.set_title(f"Flume (bed: {a.bed}), h = {a.h} m, dt <= {a.dt} s")
    ax.legend(); fig.tight_layout(); fig.savefig(a.figure, dpi=120)
    print(f"figure: {a.figure}; run folders: {work}")
    return 0 if all(r is not None and r["checks"]["ok"] for _, r, _ in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
