"""The ``sonarmap`` command line.

Data goes to stdout (or ``-o``), messages and progress bars to stderr. Exit
status: 0 success, 1 bad data or a failed run, 2 usage error. Errors are one
line, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Sequence
from typing import Any

from sonarmap._version import __version__
from sonarmap.errors import SonarmapError
from sonarmap.registry import Registries, load_registries, plugin_manager

__all__ = ["main"]

EPILOG = """\
examples:
  sonarmap compare                       every method on the built-in 'room' replica
  sonarmap compare curved-surface --json
  sonarmap simulate room -o room.run.npz
  sonarmap map room.run.npz --method dm --set threshold=5 -o dm.map.npz
  sonarmap evaluate dm.map.npz --run room.run.npz
  sonarmap convert room.run.npz readings.csv
  sonarmap methods --json
"""


class _Parser(argparse.ArgumentParser):
    """argparse, but usage errors are one line plus a hint, exit 2."""

    def error(self, message: str) -> Any:  # argparse's signature returns NoReturn
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _registries() -> Registries:
    blocked = [b.strip() for b in os.environ.get("SONARMAP_DISABLE_PLUGINS", "").split(",")]
    return load_registries(plugin_manager(blocked=[b for b in blocked if b]))


def _print_json(obj: Any) -> None:
    json.dump(obj, sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write("\n")


def _listing(kind: str) -> Callable[[argparse.Namespace], int]:
    def run(args: argparse.Namespace) -> int:
        reg = _registries()
        registry = getattr(reg, kind)
        rows = []
        for name in registry.names():
            item = registry[name]
            row: dict[str, Any] = {"name": name, "provider": registry.provider(name)}
            doc = (getattr(item, "description", None) or (type(item).__doc__ or "")).strip()
            row["description"] = doc.splitlines()[0] if doc else ""
            if kind == "methods":
                row["kind"] = item.kind
            if kind == "formats":
                row["suffixes"] = list(item.suffixes)
                row["kinds"] = list(item.kinds)
                row["read"] = hasattr(item, "read")
                row["write"] = hasattr(item, "write")
            rows.append(row)
        if args.json:
            _print_json(rows)
        else:
            width = max([len(r["name"]) for r in rows] + [4])
            for r in rows:
                extra = f"[{r['kind']}] " if kind == "methods" else ""
                if kind == "formats":
                    extra = f"[{' '.join(r['suffixes'])}] "
                print(f"{r['name']:<{width}}  {extra}{r['description']}")
        return 0

    return run


def _progress(desc: str) -> Callable[[Any], Any]:
    """A tqdm wrapper on stderr (silent when stderr is not a terminal)."""
    from tqdm import tqdm

    def wrap(items: Any) -> Any:
        return tqdm(items, desc=desc, file=sys.stderr, disable=None, leave=False)

    return wrap


def _load_run(source: str, *, seed: int | None = None) -> Any:
    """A Run from a built-in scenario name, a scenario TOML file, or a run file."""
    from pathlib import Path

    from sonarmap.errors import FormatError
    from sonarmap.io import read
    from sonarmap.readings import Readings
    from sonarmap.run import Run

    path = Path(source)
    if path.suffix.lower() == ".toml" or not path.exists():
        if not path.exists() and (os.sep in source or path.suffix):
            raise FormatError(f"{source}: no such file or directory")
        from sonarmap.sim import simulate

        return simulate(source, seed=seed)
    obj = read(path)
    if isinstance(obj, Readings):
        return Run.from_readings(obj, name=path.name)
    if not isinstance(obj, Run):
        raise FormatError(f"{source}: holds {type(obj).__name__}, not a run or readings")
    return obj


def _write_json_or_table(args: argparse.Namespace, results: Any, *, key: str | None = None) -> None:
    from sonarmap.compare import format_table, results_to_json

    if args.json:
        _print_json(results_to_json(results))
    else:
        print(format_table(results, key=key))


def _cmd_compare(args: argparse.Namespace) -> int:
    from sonarmap.arcs import arcs_from_readings
    from sonarmap.compare import compare, default_order

    reg = _registries()
    run = _load_run(args.scenario, seed=args.seed)
    names = args.methods or default_order(reg.methods.names())
    arcs = arcs_from_readings(run.readings)
    results = compare(
        run,
        reg.methods,
        names=names,
        arcs=arcs,
        repeats=args.repeats,
        seed=0 if args.seed is None else args.seed,
        progress=_progress("compare"),
    )
    print(
        f"{run.name}: {len(run.readings)} readings, {len(arcs)} arcs, "
        f"grid {run.grid.shape[0]}x{run.grid.shape[1]} of {run.grid.resolution * 100:g} cm, "
        f"{len(run.doi)} {run.doi.kind} DOI rays",
        file=sys.stderr,
    )
    _write_json_or_table(args, results)
    if args.figure:
        from sonarmap.plot import save_compare_figure

        maps = [(f"{r.method} {_short(r.overrides)}".strip(), r.map) for r in results]
        save_compare_figure(args.figure, spec=run.grid, arcs=arcs, truth=run.truth, maps=maps)
        print(f"wrote {args.figure}", file=sys.stderr)
    return 0


def _short(overrides: Any) -> str:
    return " ".join(
        f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in overrides.items()
    )


def _add_compare(sub: Any) -> None:
    p = sub.add_parser(
        "compare",
        help="run every method on one run and score it (the paper's tables)",
        description="Run every installed method (or --methods) on a run and print MAE, CDR and "
        "CPU time as in the paper's Tables 1, 7 and 8.",
    )
    p.add_argument(
        "scenario",
        nargs="?",
        default="room",
        help="built-in scenario name, scenario TOML file or run file (default: room)",
    )
    p.add_argument("--methods", nargs="+", metavar="NAME", help="methods to run (default: all)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--figure", metavar="PATH", help="write the UAM and every map to an image")
    p.add_argument("--seed", type=int, help="simulation seed (overrides the scenario's)")
    p.add_argument("--repeats", type=int, default=3, help="builds per method for the CPU time")
    p.set_defaults(func=_cmd_compare)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from sonarmap.compare import balanced, parse_range, sweep

    reg = _registries()
    key, values = parse_range(args.param)
    method = reg.methods[args.method]
    run = _load_run(args.scenario, seed=args.seed)
    results = sweep(run, method, key, values, repeats=args.repeats, progress=_progress("sweep"))
    if args.figure:  # the whole curve, also when only the balanced value is reported
        from sonarmap.plot import save_sweep_figure

        save_sweep_figure(
            args.figure,
            key=key,
            values=values,
            mae_m=[r.scores.mae for r in results],
            cdr_o=[r.scores.cdr_o for r in results],
            title=f"{method.name} on {run.name}",
        )
    shown = [balanced(results)] if args.select == "balanced" else results
    _write_json_or_table(args, shown, key=key)
    return 0


def _add_sweep(sub: Any) -> None:
    p = sub.add_parser(
        "sweep",
        help="score one method over a range of one parameter (Tables 2-6)",
        description="Score one method over a parameter range; --select balanced reports the "
        "value whose CDR_F and CDR_E are closest (the paper's rule, section 4.2).",
    )
    p.add_argument("scenario", help="built-in scenario name, scenario TOML file or run file")
    p.add_argument("--method", required=True, help="method name")
    p.add_argument("--param", required=True, metavar="KEY=LO:HI[:STEP]", help="parameter range")
    p.add_argument("--select", choices=["balanced"], help="report only the chosen value")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--figure", metavar="PATH", help="plot MAE and CDR_O against the parameter")
    p.add_argument("--seed", type=int, help="simulation seed (overrides the scenario's)")
    p.add_argument("--repeats", type=int, default=1, help="builds per value for the CPU time")
    p.set_defaults(func=_cmd_sweep)


def _cmd_map(args: argparse.Namespace) -> int:
    from sonarmap.arcs import arcs_from_readings
    from sonarmap.compare import context_for
    from sonarmap.io import write
    from sonarmap.methods import build_map, configure, parse_assignments

    reg = _registries()
    method = reg.methods[args.method]
    run = _load_run(args.run)
    given = {**run.methods.get(method.name, {}), **parse_assignments(args.set)}
    config = configure(method, given)
    arcs = arcs_from_readings(run.readings)
    built = build_map(method, arcs, context=context_for(run), config=config)
    write(built, args.output)
    print(f"{method.name}: {len(built.points())} occupied points -> {args.output}", file=sys.stderr)
    return 0


def _add_map(sub: Any) -> None:
    p = sub.add_parser(
        "map",
        help="build one method's map of a run",
        description="Build one method's map of a run and write it.",
    )
    p.add_argument("run", help="run file, scenario TOML file or built-in scenario name")
    p.add_argument("--method", required=True, help="method name (see 'sonarmap methods')")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="method parameter")
    p.add_argument("-o", "--output", required=True, help="output map file")
    p.set_defaults(func=_cmd_map)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from sonarmap.compare import json_row
    from sonarmap.errors import FormatError
    from sonarmap.io import read
    from sonarmap.maps import Map
    from sonarmap.metrics import evaluate

    map_ = read(args.map)
    if not isinstance(map_, Map):
        raise FormatError(f"{args.map}: holds {type(map_).__name__}, not a map")
    run = _load_run(args.run)
    scores = evaluate(map_, run)
    row = json_row(map_, scores, None)  # no build was timed
    if args.json:
        _print_json([row])
    else:
        mae = "-" if row["mae_m"] is None else f"{row['mae_m'] * 100:.2f} cm"
        print(
            f"{map_.method}: MAE {mae}, CDR_O {scores.cdr_o:.3f}, CDR_F {scores.cdr_f:.3f}, "
            f"CDR_E {scores.cdr_e:.3f}, {scores.n_points} points"
        )
    return 0


def _add_evaluate(sub: Any) -> None:
    p = sub.add_parser(
        "evaluate",
        help="score a map against a run's truth",
        description="Score a map (MAE, CDR_O, CDR_F, CDR_E) against a run.",
    )
    p.add_argument("map", help="map file")
    p.add_argument("--run", required=True, help="run file, scenario TOML file or scenario name")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=_cmd_evaluate)


def _cmd_plot(args: argparse.Namespace) -> int:
    from sonarmap.arcs import arcs_from_readings
    from sonarmap.errors import FormatError
    from sonarmap.io import read
    from sonarmap.maps import Map
    from sonarmap.plot import save_map_figure, save_run_figure
    from sonarmap.run import Run

    obj = read(args.input)
    if isinstance(obj, Run):
        save_run_figure(
            args.output,
            spec=obj.grid,
            arcs=arcs_from_readings(obj.readings),
            truth=obj.truth,
            environment=obj.environment,
            poses=obj.readings.pose,
            title=obj.name,
        )
    elif isinstance(obj, Map):
        run = _load_run(args.run) if args.run else None
        spec = obj.spec if obj.spec is not None else (run.grid if run else None)
        if spec is None:
            raise FormatError(f"{args.input}: a point map needs --run to know its grid")
        save_map_figure(args.output, map_=obj, spec=spec, truth=run.truth if run else None)
    else:
        raise FormatError(f"{args.input}: holds {type(obj).__name__}; plot takes a run or a map")
    print(f"wrote {args.output}", file=sys.stderr)
    return 0


def _add_plot(sub: Any) -> None:
    p = sub.add_parser(
        "plot",
        help="draw a run (environment, path, UAM) or a map",
        description="Draw a run or a map to an image file.",
    )
    p.add_argument("input", help="run or map file")
    p.add_argument("--run", help="run for a map's truth and grid")
    p.add_argument("-o", "--output", required=True, help="image file (.png, .svg, .pdf)")
    p.set_defaults(func=_cmd_plot)


def _cmd_convert(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sonarmap.errors import FormatError
    from sonarmap.io import convert, find_format, kind_of

    src, dst = Path(args.input), Path(args.output)
    find_format(dst, mode="write", name=args.to_format)  # fail before reading a big input
    try:
        obj = convert(src, dst, from_format=args.from_format, to_format=args.to_format)
    except (SonarmapError, OSError):
        raise
    except Exception as exc:  # a plugin's reader or writer failed unexpectedly: one line, exit 1
        raise FormatError(f"{dst}: conversion failed: {type(exc).__name__}: {exc}") from exc
    kind = kind_of(obj)
    to = args.to_format or find_format(dst, mode="write").name
    size = f"{len(obj)} " if kind in ("readings", "arcs") else ""
    if kind == "run":
        size = f"{len(obj.readings)} readings of "
    print(f"{src} -> {dst} ({to}): {size}{kind}", file=sys.stderr)
    return 0


def _add_convert(sub: Any) -> None:
    p = sub.add_parser(
        "convert",
        help="convert a run, readings, arcs or map between file formats",
        description="Convert a file between formats, chosen by suffix unless named "
        "(see 'sonarmap formats'). The output is written to a temporary file and renamed, "
        "so a failed conversion leaves no partial output; the input is never modified.",
        epilog="examples:\n  sonarmap convert room.run.npz readings.csv\n"
        "  sonarmap convert robot.bag robot.run.npz\n"
        "  sonarmap convert ros2_bag_dir readings.csv --from rosbag\n"
        "  sonarmap convert bu.map.npz bu.yaml            (ROS map_server YAML + PGM)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("input", help="input file (a ROS 2 bag directory needs --from rosbag)")
    p.add_argument("output", help="output file")
    p.add_argument("--from", dest="from_format", metavar="FORMAT", help="input format name")
    p.add_argument("--to", dest="to_format", metavar="FORMAT", help="output format name")
    p.set_defaults(func=_cmd_convert)


def _cmd_simulate(args: argparse.Namespace) -> int:
    from sonarmap.io import write
    from sonarmap.sim import simulate

    run = simulate(args.scenario, seed=args.seed)
    write(run, args.output, format=args.format)
    m = run.meta
    per_m = f", {m['arcs_per_m']:.1f} arcs per metre of surface" if m.get("arcs_per_m") else ""
    print(
        f"{run.name} (seed {m['seed']}): {m['poses']} poses, {m['readings']} readings, "
        f"{m['arcs']} arcs ({m['arcs_circular']} circular, {m['arcs_elliptical']} elliptical, "
        f"{m['arcs_in_grid']} in the grid){per_m} -> {args.output}",
        file=sys.stderr,
    )
    return 0


def _add_simulate(sub: Any) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate a scenario and write the run",
        description="Simulate a built-in scenario (see 'sonarmap scenarios') or a scenario TOML "
        "file, write the run (readings, truth, grid, DOIs) and print a one-line summary to stderr.",
    )
    p.add_argument("scenario", metavar="SCENARIO", help="built-in scenario name or TOML file")
    p.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="RUN",
        help="run file to write (native format: .run.npz)",
    )
    p.add_argument("--seed", type=int, help="simulation seed (overrides the scenario's)")
    p.add_argument("--format", help="output format name (default: by suffix)")
    p.set_defaults(func=_cmd_simulate)


def _cmd_study(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sonarmap import study as st

    if Path(args.output).suffix.lower() not in (".csv", ".parquet"):
        print(
            f"sonarmap study: error: -o {args.output}: must end in .csv or .parquet",
            file=sys.stderr,
        )
        return 2
    if args.workers is not None and args.workers < 1:
        print("sonarmap study: error: --workers must be >= 1", file=sys.stderr)
        return 2
    missing = st.missing_extra()
    if missing:
        print(f"sonarmap study: error: {missing}", file=sys.stderr)
        return 2
    study = st.load_study(args.study, methods=_registries().methods)

    def started(s: st.StudySummary) -> None:
        where = f", dashboard {s.dashboard}" if s.dashboard else ""
        dropped = (
            f", {s.dropped_rows} rows no longer in the study dropped" if s.dropped_rows else ""
        )
        print(
            f"{args.study}: {s.tasks} task{'s' if s.tasks != 1 else ''} to run on {s.workers} "
            f"worker{'s' if s.workers != 1 else ''} ({s.skipped_rows} rows already in "
            f"{args.output}{dropped}){where}",
            file=sys.stderr,
        )

    summary = st.run_study(
        study, args.output, scheduler=args.scheduler, workers=args.workers, on_start=started
    )
    print(
        f"{args.output}: {summary.rows} rows written, {summary.skipped_rows} already there",
        file=sys.stderr,
    )
    if args.report:
        return _report(args.output, args.report)
    return 0


def _report(results: str, report: str) -> int:
    from sonarmap.study import read_rows
    from sonarmap.study_report import write_report

    rows = read_rows(results)
    path = write_report(rows, report, methods=_registries().methods, source=results)
    print(f"wrote {path}", file=sys.stderr)
    return 0


def _add_study(sub: Any) -> None:
    p = sub.add_parser(
        "study",
        help="run a study (seeds x scenarios x parameters) on a Dask cluster",
        description="Run every (scenario, seed) of a study file as one Dask task and write one "
        "row per (scenario, seed, method, parameters) as tasks finish; rows already in the "
        "output are not recomputed (see docs/studies.md). Needs the dask extra.",
    )
    p.add_argument("study", metavar="STUDY.toml", help="study file")
    p.add_argument("-o", "--output", required=True, help="results table (.csv or .parquet)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler's address")
    p.add_argument("--workers", type=int, help="local worker processes (default: CPU count)")
    p.add_argument("--report", metavar="REPORT.md", help="also write the report (study-report)")
    p.set_defaults(func=_cmd_study)


def _cmd_study_report(args: argparse.Namespace) -> int:
    from pathlib import Path

    if not Path(args.results).is_file():
        raise SonarmapError(f"{args.results}: no such file")
    return _report(args.results, args.output)


def _add_study_report(sub: Any) -> None:
    p = sub.add_parser(
        "study-report",
        help="the paper's findings with confidence, from a study's results",
        description="Write a Markdown report of a study's results: in how many seeds each of "
        "the paper's findings holds (95 % Wilson interval), the paper's tables as mean ± std "
        "across seeds, and metric-against-parameter plots with bands.",
    )
    p.add_argument("results", help="results table written by 'sonarmap study'")
    p.add_argument("-o", "--output", required=True, metavar="REPORT.md", help="report file")
    p.set_defaults(func=_cmd_study_report)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for documentation and tests)."""
    parser = _Parser(
        prog="sonarmap",
        description="Build and compare 2-D maps from ultrasonic (sonar) arc maps.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"sonarmap {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for kind, help_ in (
        ("methods", "list installed map-building methods"),
        ("formats", "list installed file formats"),
        ("scenarios", "list built-in and plugin scenarios"),
    ):
        p = sub.add_parser(kind, help=help_, description=help_)
        p.add_argument("--json", action="store_true", help="print JSON to stdout")
        p.set_defaults(func=_listing(kind))
    # --- further commands register here (one _add_<name>(sub) call each) ---
    _add_simulate(sub)
    _add_convert(sub)
    _add_compare(sub)
    _add_sweep(sub)
    _add_map(sub)
    _add_evaluate(sub)
    _add_plot(sub)
    _add_study(sub)
    _add_study_report(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except SonarmapError as exc:
        print(f"sonarmap: error: {exc}", file=sys.stderr)
        return 1
    except BrokenPipeError:
        # the reader of stdout went away (e.g. `| head`): stop quietly, as click does
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
    except OSError as exc:
        print(f"sonarmap: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("sonarmap: interrupted", file=sys.stderr)
        return 130
