"""The ``slidepm`` command: argument parsing and printing only."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import __version__
from .case import STAGES, CaseError, Problem, load_case
from .freefem import FreeFemError, FreeFemNotFound
from . import presets
from .pipeline import StageFailed, run_case

CASES_DIR = Path(__file__).resolve().parent.parent / "cases"

EXIT_CASE_ERROR, EXIT_STAGE_FAILED, EXIT_NO_FREEFEM, EXIT_INTERRUPTED = 2, 3, 4, 130


def shipped_cases() -> dict[str, Path]:
    return {p.parent.name: p for p in sorted(CASES_DIR.glob("*/case.toml"))}


def resolve_case_path(text: str) -> Path:
    """A path to a case file or folder, or the name of a shipped case."""
    path = Path(text)
    if path.exists():
        return path
    shipped = shipped_cases()
    if text in shipped:
        return shipped[text]
    return path  # load_case reports it missing, with the fix


def _cmd_validate(args) -> int:
    case = load_case(resolve_case_path(args.case), args.set or [])
    print(f"{case.path}: valid; stages {', '.join(case.stages)}")
    return 0


def _cmd_run(args) -> int:
    case = load_case(resolve_case_path(args.case), args.set or [])
    stages = args.stages or case.stages
    summary = run_case(case, Path(args.out), stages, make_figures=not args.no_figures,
                       force=args.force)
    run_dir = Path(args.out) / case.name
    print(f"summary: {run_dir / 'summary.json'}")
    for stage, entry in summary["stages"].items():
        figs = entry.get("figures", {})
        keys = [k for k, v in figs.items() if isinstance(v, (int, float)) and not isinstance(v, bool)]
        shown = ", ".join(f"{k} = {figs[k]:.4g}" for k in keys[:6])
        status = "reused" if entry.get("reused") else entry.get("status")
        print(f"  {stage}: {status}; {shown}")
    return 0


def _cmd_study(args) -> int:
    from . import figures, study

    vary, fixed, case_name = list(args.vary or []), list(args.set or []), args.case
    if args.preset:
        preset = presets.get(args.preset)
        vary, fixed = presets.vary_texts(preset) + vary, list(preset.fixed) + fixed
        case_name = case_name or preset.case
    if case_name is None or not vary:
        raise CaseError([Problem("slidepm study", "", None, "needs a case and at least one --vary",
                                 "give CASE and --vary KEY=V1,V2,..., or --preset NAME "
                                 f"(one of {', '.join(presets.PRESETS)})")])
    case_path = resolve_case_path(case_name)
    case = load_case(case_path, fixed)
    grid = study.parse_vary(vary, case.path, fixed)
    target = float(args.target.rstrip("%")) / (100.0 if args.target.endswith("%") else 1.0)
    out = Path(args.out) / f"{case.name}-study"
    try:
        runs = study.run_study(case.path, grid, out, workers=args.workers, fixed=fixed,
                               scheduler=args.scheduler)
    except study.SchedulerError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_CASE_ERROR
    errors = study.estimate_errors(runs)
    discretisation = any(study.refines(key) for key in grid)
    best = study.recommend(runs, errors, target) if discretisation else None
    csv_path, json_path = study.write_results(out, runs, errors, best, target)
    picture = figures.plot_study(out, runs, errors, best)
    print(study.format_table(runs, errors))
    if not discretisation:
        print("no discretisation setting was varied: the errors are differences from the "
              "first run, and no setting is recommended")
    elif best is None:
        classes = study.class_spread(runs)
        unsettled = classes is not None and not classes["settled"]
        print(f"no run meets the target error {100 * target:g} %"
              + (" and gives the finest run's damage class" if unsettled else "")
              + ": refine further")
    else:
        print(f"recommended (cheapest within {100 * target:g} %): run {best.index:03d} "
              f"{best.settings}, {best.wall_time:.1f} s")
    print(f"results: {csv_path}, {json_path}, {picture}")
    return 0 if all(r.status == "done" for r in runs) else EXIT_STAGE_FAILED


def _cmd_report(args) -> int:
    from . import report

    try:
        run_dir = report.find_run_dir(args.run_dir)
        path, pictures = report.write_report(run_dir, Path(args.output) if args.output else None)
    except report.ReportError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_CASE_ERROR
    embedded = sum(p.data_uri is not None for p in pictures)
    missing = sum(p.data_uri is None and p.listed for p in pictures)
    print(f"report: {path} ({embedded} figures embedded"
          + (f", {missing} missing from the run folder" if missing else "") + ")")
    return 0


def _cmd_list(args) -> int:
    import tomllib

    for name, path in shipped_cases().items():
        try:
            title = tomllib.loads(path.read_text()).get("case", {}).get("title", "")
        except tomllib.TOMLDecodeError:
            title = "(unreadable)"
        print(f"{name:24s} {title}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="slidepm", description=(
        "SLIDE-PM: how badly would a mud flow from this slope damage this building? "
        "Three FreeFEM models: slope instability, propagation and impact, structure."))
    parser.add_argument("--version", action="version", version=f"slidepm {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p_run = sub.add_parser("run", help="run a case's stages", description=(
        "Run the stages of CASE (a case .toml, its folder, or a shipped case name) and write "
        "runs/<case>/<stage>/ and runs/<case>/summary.json."))
    p_run.add_argument("case")
    p_run.add_argument("--out", default="runs", help="folder for run results (default: runs)")
    p_run.add_argument("--stages", nargs="+", choices=STAGES, help="run only these stages")
    p_run.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                       help="override a case key, e.g. --set seepage.table_depth=3 (repeatable)")
    p_run.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p_run.add_argument("--force", action="store_true", help="rerun every stage, even those whose "
                       "inputs are unchanged since their last run in the run folder")
    p_run.set_defaults(func=_cmd_run)

    p_val = sub.add_parser("validate", help="check a case file without running anything",
                           description="Check CASE: keys, types, units, ranges, geometry.")
    p_val.add_argument("case")
    p_val.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE")
    p_val.set_defaults(func=_cmd_validate)

    p_study = sub.add_parser("study", help="measure speed against accuracy over settings",
                             description=(
        "Run CASE over the grid of --vary settings (several runs at once), estimate each key "
        "figure's error (Richardson extrapolation when one key is refined by a constant ratio, "
        "the finest run otherwise), print the table, plot error against time and recommend the "
        "cheapest setting meeting --target."))
    p_study.add_argument("case", nargs="?", default=None,
                         help="a case file, folder or shipped case name (default: the preset's)")
    p_study.add_argument("--vary", action="append", metavar="KEY=V1,V2,...",
                         help="a case key and its values, e.g. slope.mesh_size=2,1.5,1 (repeatable)")
    p_study.add_argument("--preset", default=None, metavar="NAME",
                         help="an axis of the extremes suite as a study of a shipped case "
                         f"(docs/performance.md): {', '.join(presets.PRESETS)}; --vary and --set add "
                         "to it")
    p_study.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                         help="a key fixed for every run (repeatable)")
    p_study.add_argument("--target", default="5%", help="target relative error (default 5%%)")
    p_study.add_argument("--workers", type=int, default=2, help="runs at once (default 2)")
    p_study.add_argument("--scheduler", default=None, metavar="ADDRESS",
                         help="run on a Dask cluster: 'local' (started here with --workers "
                         "workers) or a scheduler address tcp://host:port whose workers have "
                         "slidepm and FreeFEM and share this file system (default: a local "
                         "process pool, no Dask)")
    p_study.add_argument("--out", default="runs", help="results under OUT/<case>-study/")
    p_study.set_defaults(func=_cmd_study)

    p_report = sub.add_parser("report", help="write one HTML page for a run", description=(
        "Write RUN_DIR/report.html: the case, the verdict (damage class, capacity/demand, "
        "drift, peak impact force...), each stage's key figures, figures, run times and "
        "warnings, and the case file. One self-contained file (figures embedded, no "
        "JavaScript, nothing fetched)."))
    p_report.add_argument("run_dir", metavar="RUN_DIR",
                          help="a run folder (runs/<case>) or a case name (then runs/<name>)")
    p_report.add_argument("--output", metavar="FILE", help="where to write the page "
                          "(default: RUN_DIR/report.html)")
    p_report.set_defaults(func=_cmd_report)

    p_list = sub.add_parser("list", help="list the shipped cases", description="List cases/.")
    p_list.set_defaults(func=_cmd_list)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except CaseError as exc:
        print(f"invalid case ({len(exc.problems)} problem{'s' if len(exc.problems) != 1 else ''}):",
              file=sys.stderr)
        for problem in exc.problems:
            print(f"  - {problem}", file=sys.stderr)
        return EXIT_CASE_ERROR
    except FreeFemNotFound as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_NO_FREEFEM
    except StageFailed as exc:
        print(f"error: {exc}", file=sys.stderr)
        print(f"finished stages are kept; see {exc.summary_path}", file=sys.stderr)
        return EXIT_STAGE_FAILED
    except FreeFemError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_STAGE_FAILED
    except KeyboardInterrupt:
        print("interrupted: finished stages are kept in the run folder", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
