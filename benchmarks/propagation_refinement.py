"""Mesh and time-step refinement of the 45 deg flume (benchmarks/propagation_flume.py setup:
slip bed, Eq. 11 viscosity, runout 0.3 m, wall 0.3 m): three element sizes x two time steps.

    python benchmarks/propagation_refinement.py [--h 0.04 0.03 0.02] [--dt 0.005 0.0025]
        [--angle 45] [--t-end 3.0] [--workdir DIR]

Prints per run: peak force (raw and 0.05 s windowed), arrival, residual, hydrostatic estimate,
mass error, volume correction total, steps, run time, checks. The step actually used is
min(dt, move limit): propMoveFraction 0.15 caps the node move per step at 0.15 h, so at the
impact the move limit, not dt, sets the step (dt_min is printed).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import propagation_flume as bench  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--h", type=float, nargs="+", default=[0.04, 0.03, 0.02])
    ap.add_argument("--dt", type=float, nargs="+", default=[0.005, 0.0025])
    ap.add_argument("--angle", type=float, default=45.0)
    ap.add_argument("--t-end", type=float, default=3.0)
    ap.add_argument("--timeout", type=float, default=600.0)
    ap.add_argument("--workdir", type=Path, default=None)
    a = ap.parse_args(argv)
    work = a.workdir or Path(tempfile.mkdtemp(prefix="flume_ref_"))
    rows = []
    t0 = time.monotonic()
    for h in a.h:
        for dt in a.dt:
            r = bench.run_sweep(work / f"h{h:g}_dt{dt:g}", [a.angle], timeout=a.timeout, h=h, dt=dt,
                                t_end=a.t_end)[0][1]
            rows.append((h, dt, r))
    print(f"angle {a.angle:g} deg, t_end {a.t_end} s; total {time.monotonic() - t0:.0f} s")
    print(f"{'h':>5} {'dt':>7} {'peak':>7} {'peak_w':>7} {'arrive':>6} {'resid':>6} {'hydro':>6} "
          f"{'mass err':>9} {'vol corr':>9} {'steps':>5} {'dt_min':>8} {'run s':>6} checks")
    for h, dt, r in rows:
        if r is None:
            print(f"{h:5.3f} {dt:7.4f} failed")
            continue
        print(f"{h:5.3f} {dt:7.4f} {r['peak_impact_force']:7.1f} {r['peak_impact_force_windowed']:7.1f} "
              f"{r['arrival_time']:6.3f} {r['residual_force']:6.1f} {r['hydrostatic']:6.1f} "
              f"{r['mass_error']:+9.2e} {r['volume_correction_total']:+9.2e} {r['steps']:5d} "
              f"{r['dt_min']:8.2e} {r['wall_time']:6.1f} {bench.checks_text(r)}")
    return 0 if all(r is not None and r["checks"]["ok"] for _, _, r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
