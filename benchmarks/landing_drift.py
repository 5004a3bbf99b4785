"""The volume drift of a yield-stress mass that lands on its bed, with and without area-neutral snaps.

    python benchmarks/landing_drift.py [--case flume-65] [--sizes 0.03,0.02,0.015] [--end 3]
        [--beds no-slip,coulomb-35] [--set KEY=VALUE ...]

The flume's sand as a Bingham material with Table 1's parameters (as benchmarks/flume_rheology.py)
on each bed, run with the volume-correction limit lifted, once with the snaps that move a node
along the line's normal only (`propagation.advanced.area_neutral_snaps = false`, the
old path) and once with the area-neutral ones (decision 0015). Prints, per run and as percentages
of the initial area: the area the snaps added, the area the rest of the boundary procedure added
(the moves, the projections of crossed nodes and the remeshing together: a projection that
inverts an element falls back to the hull of the cloud, which the remeshing then undoes, so that
those two terms alone can read +-300 %), the net volume correction that took both back, and the
arrival at the wall. One run at a time, in a temporary folder.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from flume_rheology import bed, run  # noqa: E402

from orchestrator.freefem import FreeFemError  # noqa: E402

BEDS = {"no-slip": lambda: bed("frictional"), "coulomb-25": lambda: bed("coulomb", 25.0),
        "coulomb-35": lambda: bed("coulomb", 35.0)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", default="flume-65")
    parser.add_argument("--sizes", default="0.03,0.02,0.015", help="mesh sizes [m]")
    parser.add_argument("--end", type=float, default=3.0, help="end time [s]")
    parser.add_argument("--beds", default="no-slip,coulomb-35", help=",".join(BEDS))
    parser.add_argument("--set", action="append", default=[], help="a case key for every run")
    args = parser.parse_args()
    print("bed         h_m    snaps         snap_%  other_%  correction_%  arrival_s  steps")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for bed_name in args.beds.split(","):
            for size in (float(s) for s in args.sizes.split(",")):
                for neutral in (False, True):
                    sets = (['propagation.rheology.model="bingham"', "propagation.correction_limit=0.5",
                             f"propagation.mesh_size={size}", f"propagation.end_time={args.end}",
                             f"propagation.advanced.area_neutral_snaps={str(neutral).lower()}"]
                            + BEDS[bed_name]() + args.set)
                    label = "area-neutral" if neutral else "normal only"
                    try:
                        r = run(args.case, sets, work)
                    except FreeFemError as exc:
                        print(f"{bed_name:11} {size:5.3f}  {label:12} stopped: "
                              f"{str(exc).split(': ', 2)[-1][:120]}", flush=True)
                        continue
                    snap = 100 * r["area_budget"]["snap"] / r["area_initial"]
                    correction = 100 * r["volume_correction_total"]
                    print(f"{bed_name:11} {size:5.3f}  {label:12} {snap:+7.2f}  {-correction - snap:+7.2f}"
                          f"  {correction:+12.2f}  {r['arrival_time']:9.3f}  {r['steps']:5d}", flush=True)


if __name__ == "__main__":
    main()
