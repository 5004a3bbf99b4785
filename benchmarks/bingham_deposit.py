"""The exact Bingham law's deposits on the mini and the Taylor-Hood element (decision 0014).

    python benchmarks/bingham_deposit.py [--frozen] [--released] [--slump]
        [--elements mini,taylor_hood] [--sizes 0.01,0.005] [--end 10]

The slump of tests/test_propagation_rheology.py (tau_y 20 Pa, mu_B 5 Pa s, rho 1000 kg/m3, a no-slip
floor, a frictionless symmetry wall) and its shallow-limit deposit h = f sqrt(2 tau_y (x_f - x) /
(rho g)), f = 1 the critical one. Three studies, one run at a time in a temporary folder:
  --frozen    deposits of f = 0.95, 1.05, 1.09, 1.2 held still for one steady solve of the exact
              law: the median horizontal node speed and the surface speed at x / x_f = 0.5,
              beside lubrication theory's plug speed rho g |h_x| Y^2 / (2 mu_B) there
              (Y = h - tau_y / (rho g |h_x|)); also at tau_y = 2 Pa (H / L = 0.02) with --thin;
  --released  the f = 1.2 deposit released at rest, run to --end s: where it stalls (the heights
              over the closed form's, the front over x_f, the median node speed), after the
              same release in lubrication theory (a 1D solve) at 1, 3, --end and 3 --end s;
  --slump     the half column 0.1 x 0.2 m released at rest, run to --end s: the same figures.
Prints one line per run with its wall time.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from propagation_fixtures import (deposit_height_ratios, read_csv, run_propagation,  # noqa: E402
                                  settling_box)

RHO, G, MU = 1000.0, 9.81, 5.0
ELEMENTS = {"mini": 1, "taylor_hood": 2}


def deposit_polygon(width: float, factor: float, tau: float, length: float) -> tuple[list, list]:
    """The deposit's outline against the wall at x = width, denser towards its front."""
    scale = math.sqrt(2 * tau / (RHO * G))
    q = np.linspace(0.0, 1.0, 60)
    s = length * (1 - (1 - q) ** 2)
    h = factor * scale * np.sqrt(length - s)
    return ([width] + [float(width - v) for v in s[:-1]] + [width - length],
            [0.0] + [float(v) for v in h[:-1]] + [0.0])


def exact_law(element: str, tau: float, **over) -> dict:
    law = dict(propRheology=1, propYieldStress=tau, propConsistency=MU, propRegTime=100.0,
               propVtkEvery=0, propAlg=1, propAlgR=2 * MU + tau * 1.0, propAlgElement=ELEMENTS[element])
    law.update(over)
    return law


def frozen(work: Path, element: str, factor: float, tau: float, length: float, h: float) -> str:
    width = length + 0.5
    params = settling_box(width=width, col_width=0.1, col_height=0.2, h=h, mu=MU, rho=RHO,
                          propSteady=True, **exact_law(element, tau, propAlgMax=5000, propPicardTol=1e-3))
    params["propMassX"], params["propMassY"] = deposit_polygon(width, factor, tau, length)
    folder = work / f"frozen-{element}-{factor}-{tau}-{h}"
    result = run_propagation(folder, params, timeout=7200)
    nodes = read_csv(folder / "nodes_final.csv")
    x, y, vx = np.array(nodes["x_m"]), np.array(nodes["y_m"]), np.abs(np.array(nodes["vx_m_per_s"]))
    scale = math.sqrt(2 * tau / (RHO * G))
    hs = factor * scale * math.sqrt(0.5 * length)
    surface = (np.abs(width - x - 0.5 * length) < 2 * h) & (y > hs - 0.5 * h)
    hx = factor ** 2 * (scale ** 2 / 2) / hs
    yield_height = max(0.0, hs - scale ** 2 / 2 / hx)
    lubrication = RHO * G * hx * yield_height ** 2 / (2 * MU)
    return (f"frozen   {element:11} f {factor:4.2f} tau_y {tau:4.1f} Pa  H/L {factor * scale * math.sqrt(length) / length:5.3f}"
            f"  h {h:6.4f} m  median {1e3 * np.median(vx):8.5f} mm/s  surface {1e3 * np.mean(vx[surface]):8.5f} mm/s"
            f"  lubrication {1e3 * lubrication:7.4f} mm/s  iterations {result['rheology']['iterations_max']}")


def deposit_figures(folder: Path, result: dict, tau: float) -> str:
    nodes = read_csv(folder / "nodes_final.csv")
    distance, height = 1.0 - np.array(nodes["x_m"]), np.array(nodes["y_m"])
    scale = math.sqrt(2 * tau / (RHO * G))
    runout = (1.5 * result["area_final"] / scale) ** (2 / 3)
    ratios = deposit_height_ratios(distance, height, (0.0, 0.2, 0.4, 0.6, 0.8), runout, scale)
    speed = np.hypot(np.array(nodes["vx_m_per_s"]), np.array(nodes["vy_m_per_s"]))
    return (f"front {distance.max() / runout:5.3f} x_f  height/closed form at x/x_f 0-0.8 "
            + " ".join(f"{r:5.3f}" for r in ratios)
            + f"  median speed {1e3 * np.median(speed):7.4f} mm/s  volume correction"
              f" {100 * result['volume_correction_total']:+5.2f} %")


def released(work: Path, element: str, h: float, end: float) -> str:
    params = settling_box(width=1.0, col_width=0.1, col_height=0.2, h=h, mu=MU, rho=RHO, t_end=end,
                          dt=0.01, **exact_law(element, 20.0, propAlgR=30.0, propAlgMax=200))
    params["propMassX"], params["propMassY"] = deposit_polygon(1.0, 1.2, 20.0, 0.604)
    folder = work / f"released-{element}-{h}"
    result = run_propagation(folder, params, timeout=7200)
    return f"released {element:11} h {h:6.4f} m  {end:g} s  " + deposit_figures(folder, result, 20.0)


def slump(work: Path, element: str, h: float, end: float) -> str:
    params = settling_box(width=1.0, col_width=0.1, col_height=0.2, h=h, mu=MU, rho=RHO, t_end=end,
                          dt=0.01, **exact_law(element, 20.0, propAlgR=30.0, propAlgMax=200))
    folder = work / f"slump-{element}-{h}"
    result = run_propagation(folder, params, timeout=7200)
    return f"slump    {element:11} h {h:6.4f} m  {end:g} s  " + deposit_figures(folder, result, 20.0)


def lubrication_release(times: list[float]) -> list[str]:
    """The --released deposit in lubrication theory: h_t + q_x = 0 with the Bingham flux
    q = -sign(h_x) rho g |h_x| Y^2 (3 h - Y) / (6 mu_B), Y = max(0, h - tau_y / (rho g |h_x|)),
    on 600 cells over 1 m from the wall (no flux there), by scipy's BDF."""
    from scipy.integrate import solve_ivp
    from scipy.sparse import diags

    tau, length, cells = 20.0, 0.604, 600
    b = tau / (RHO * G)
    dx = 1.0 / cells
    s = (np.arange(cells) + 0.5) * dx
    h0 = np.where(s < length, 1.2 * np.sqrt(2 * b * np.maximum(length - s, 0.0)), 0.0)

    def rate(_t, h):
        h = np.maximum(h, 0.0)
        face = 0.5 * (h[1:] + h[:-1])
        slope = (h[1:] - h[:-1]) / dx
        steep = np.abs(slope) + 1e-14
        y = np.clip(face - b / steep, 0.0, None)
        q = np.concatenate([[0.0], -np.sign(slope) * RHO * G * steep / MU * y ** 2 * (3 * face - y) / 6, [0.0]])
        return -(q[1:] - q[:-1]) / dx

    sol = solve_ivp(rate, (0.0, max(times)), h0, method="BDF", t_eval=times, rtol=1e-6, atol=1e-9,
                    jac_sparsity=diags([1.0, 1.0, 1.0], [-1, 0, 1], shape=(cells, cells)))
    scale = math.sqrt(2 * b)
    runout = (1.5 * h0.sum() * dx / scale) ** (2 / 3)
    lines = []
    for k, t in enumerate(sol.t):
        h = sol.y[:, k]
        ratios = [h[np.argmin(np.abs(s - share * runout))] / (scale * math.sqrt(runout * (1 - share)))
                  for share in (0.0, 0.2, 0.4, 0.6, 0.8)]
        lines.append(f"released lubrication      {t:g} s  front {s[h > 1e-4].max() / runout:5.3f} x_f"
                     "  height/closed form at x/x_f 0-0.8 " + " ".join(f"{r:5.3f}" for r in ratios))
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frozen", action="store_true")
    parser.add_argument("--thin", action="store_true", help="with --frozen: also tau_y = 2 Pa")
    parser.add_argument("--released", action="store_true")
    parser.add_argument("--slump", action="store_true")
    parser.add_argument("--elements", default="mini,taylor_hood")
    parser.add_argument("--sizes", default="0.01,0.005", help="mesh sizes [m]")
    parser.add_argument("--end", type=float, default=10.0, help="end time of the runs [s]")
    args = parser.parse_args()
    if not (args.frozen or args.released or args.slump):
        args.frozen = True
    elements = args.elements.split(",")
    sizes = [float(v) for v in args.sizes.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        jobs = []
        if args.frozen:
            for element in elements:
                for h in sizes:
                    jobs += [lambda e=element, f=f, h=h: frozen(work, e, f, 20.0, 0.604, h)
                             for f in (0.95, 1.05, 1.09, 1.2)]
                    if args.thin:
                        jobs += [lambda e=element, f=f, h=h: frozen(work, e, f, 2.0, 1.3, 0.4 * h)
                                 for f in (1.05, 1.1, 1.2)]
        if args.released:
            for line in lubrication_release([1.0, 3.0, args.end, 3 * args.end]):
                print(line, flush=True)
            jobs += [lambda e=e, h=h: released(work, e, h, args.end) for e in elements for h in sizes]
        if args.slump:
            jobs += [lambda e=e, h=h: slump(work, e, h, args.end) for e in elements for h in sizes]
        for job in jobs:
            start = time.monotonic()
            line = job()
            print(f"{line}  wall {time.monotonic() - start:.0f} s", flush=True)


if __name__ == "__main__":
    main()
