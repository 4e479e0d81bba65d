"""The ``sonarmap`` command line.

Data goes to stdout (or ``-o``), messages and progress bars to stderr. Exit
status: 0 success, 1 bad data or a failed run, 2 usage error. Errors are one
line, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Callable, Sequence
from typing import Any

from sonarmap._version import __version__
from sonarmap.errors import SonarmapError, UsageError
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

what the numbers mean: 'sonarmap compare --explain' and docs/glossary.md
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
            if kind == "extractors":
                row["input"] = item.input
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


#: How much the command says on stderr: 0 ``--quiet`` (errors only), 1 default, 2 ``--verbose``.
_VERBOSITY = 1

#: Seconds between the one-line progress reports on a stderr that is not a terminal.
PROGRESS_EVERY_S = 5.0


def _progress(desc: str) -> Callable[[Any], Any]:
    """Progress over items on stderr: a tqdm bar on a terminal, else one-line reports.

    Off a terminal (a log file, CI) a line ``desc: k/n item (t s)`` is printed
    at the first item, then at most every :data:`PROGRESS_EVERY_S` seconds
    (every item with ``--verbose``), and at the end. ``--quiet`` shows nothing.
    """

    def wrap(items: Any) -> Any:
        if _VERBOSITY == 0:
            return items
        if sys.stderr.isatty() and _VERBOSITY < 2:
            from tqdm import tqdm

            return tqdm(items, desc=desc, file=sys.stderr, leave=False)
        return _report_lines(desc, items)

    return wrap


def _report_lines(desc: str, items: Any) -> Any:
    """Yield ``items``, printing periodic one-line progress to stderr (see :func:`_progress`)."""
    import time

    items = list(items)
    start = last = time.monotonic()
    for k, item in enumerate(items):
        now = time.monotonic()
        if k == 0 or _VERBOSITY >= 2 or now - last >= PROGRESS_EVERY_S:
            shown = f"{item:g}" if isinstance(item, float) else str(item)
            print(f"{desc}: {k + 1}/{len(items)} {shown} ({now - start:.1f} s)", file=sys.stderr)
            last = now
        yield item
    print(
        f"{desc}: {len(items)}/{len(items)} done ({time.monotonic() - start:.1f} s)",
        file=sys.stderr,
    )


def _add_verbosity(p: argparse.ArgumentParser) -> None:
    """``--quiet`` and ``--verbose`` (``-q``/``-v``) on a command."""
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "-q",
        "--quiet",
        action="store_const",
        dest="verbosity",
        const=0,
        default=argparse.SUPPRESS,
        help="print nothing on stderr but errors (no progress, no summaries)",
    )
    g.add_argument(
        "-v",
        "--verbose",
        action="store_const",
        dest="verbosity",
        const=2,
        default=argparse.SUPPRESS,
        help="print more on stderr: progress at every step, each method's parameters in force",
    )


def _count(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer of at least ``minimum`` (a usage error otherwise)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text[:40]!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {value}")
        return value

    return parse


def _data_output(path: str, *, format: str | None = None, inputs: Sequence[str] = ()) -> None:
    """Check, before any work, that ``path`` can be written and clobbers no input."""
    from sonarmap.io import check_distinct, check_writable, files_of, find_format

    fmt = find_format(path, mode="write", name=format)
    outputs = files_of(fmt, path, mode="write")
    for out in outputs:
        check_writable(out, directory=not out.suffix)  # a bag may be a directory
    check_distinct([i for i in inputs if os.path.exists(i)], outputs)


def _image_output(path: str | None, *, inputs: Sequence[str] = ()) -> None:
    """Check, before any work, that the figure ``path`` (if any) can be written."""
    if path is None:
        return
    from sonarmap.io import check_distinct
    from sonarmap.plot import check_image_path

    check_image_path(path)
    check_distinct([i for i in inputs if os.path.exists(i)], [path])


def _names_type(text: str) -> list[str]:
    """An argparse type: a comma-separated list of names (``dm,pm``), none empty."""
    names = [t.strip() for t in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"expected NAME[,NAME...], got {text[:60]!r}")
    return names


def _add_dpi(p: argparse.ArgumentParser) -> None:
    """``--dpi``: the resolution of raster figures (PNG)."""
    p.add_argument(
        "--dpi",
        type=_count(10),
        default=200,
        help="dots per inch of a raster figure such as .png (default 200)",
    )


#: Seconds of work after which :func:`_while` says what is going on (a quick failure stays
#: one line on stderr); ``$SONARMAP_STATUS_AFTER_S`` overrides it (``inf``: never).
STATUS_AFTER_S = 1.0


def _status_after_s() -> float:
    text = os.environ.get("SONARMAP_STATUS_AFTER_S")
    if text is None:
        return STATUS_AFTER_S
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not value >= 0:
        raise UsageError(f"SONARMAP_STATUS_AFTER_S={text[:40]!r} is not a number of seconds >= 0")
    return value


def _simulate(source: str, *, seed: int | None) -> Any:
    """Simulate a scenario, saying so on stderr once it takes a while (it can take seconds)."""
    import time

    from sonarmap.sim import simulate

    start = time.monotonic()
    with _while(f"{source}: simulating{'' if seed is None else f' (seed {seed})'} ..."):
        run = simulate(source, seed=seed)
    if _VERBOSITY >= 2:
        print(f"{source}: simulated in {time.monotonic() - start:.1f} s", file=sys.stderr)
    return run


class _while:
    """A context printing ``message`` on stderr if the work inside lasts :data:`STATUS_AFTER_S`.

    ``--verbose`` prints it at once; ``--quiet`` never.
    """

    def __init__(self, message: str) -> None:
        import threading

        self.message = message
        self.stream = sys.stderr
        after = _status_after_s()
        self.timer = threading.Timer(0.0 if _VERBOSITY >= 2 else min(after, 1e6), self._say)
        self.timer.daemon = True
        self.silent = math.isinf(after) and _VERBOSITY < 2

    def _say(self) -> None:
        print(self.message, file=self.stream, flush=True)

    def __enter__(self) -> _while:
        if _VERBOSITY >= 2:
            self._say()
        elif _VERBOSITY == 1 and not self.silent:
            self.timer.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.timer.cancel()


def _check_methods(reg: Registries, names: Sequence[str]) -> None:
    """Every name is an installed method (an unknown one is a usage error)."""
    for name in names:
        reg.methods[name]


def _load_run(
    source: str, *, seed: int | None = None, args: argparse.Namespace | None = None
) -> Any:
    """A Run from a built-in scenario name, a scenario TOML file, or a run file.

    ``args`` carries the read options of :func:`_add_read_options` (recorded data only).
    """
    from pathlib import Path

    from sonarmap.errors import FormatError
    from sonarmap.io import read
    from sonarmap.readings import Readings
    from sonarmap.run import Run

    options = _read_options(args)
    path = Path(source)
    if path.suffix.lower() == ".toml" or not path.exists():
        if not path.exists() and (os.sep in source or path.suffix):
            raise FormatError(f"{source}: no such file or directory")
        if options or _grid_options(args):
            raise FormatError(f"{source}: read and grid options apply to recorded data only")
        return _simulate(source, seed=seed)
    obj = read(path, options=options)
    if isinstance(obj, Readings):
        resolution, bounds = _grid_options(args) or (None, None)
        run = Run.from_readings(
            obj,
            name=path.name,
            resolution=0.01 if resolution is None else resolution,
            bounds="path" if bounds is None else (None if bounds == "arcs" else bounds),
        )
        nx, ny = run.grid.shape
        print(
            f"{path.name}: {len(obj)} readings {obj.status_counts()}; grid {nx}x{ny} cells of "
            f"{run.grid.resolution * 100:g} cm over {run.meta['grid']} "
            "(--bounds/--resolution to choose)",
            file=sys.stderr,
        )
        return run
    if options or _grid_options(args):
        raise FormatError(f"{source}: holds a run: read and grid options apply to recorded data")
    if not isinstance(obj, Run):
        raise FormatError(f"{source}: holds {type(obj).__name__}, not a run or readings")
    return obj


# ---------------------------------------------------------------------------- read options
def _topics_type(text: str) -> list[str] | dict[str, int | tuple[int, int]]:
    """``--topics``: globs ``a,b`` or a mapping ``topic=k,topic=tx:rx``."""
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise argparse.ArgumentTypeError("give topics or globs, separated by commas")
    if not any("=" in t for t in items):
        return items
    mapping: dict[str, int | tuple[int, int]] = {}
    for item in items:
        name, sep, value = item.rpartition("=")
        parts = value.split(":")
        if not sep or not name or len(parts) > 2 or not all(v.isdigit() for v in parts):
            raise argparse.ArgumentTypeError(f"{item!r} is not TOPIC=K or TOPIC=TX:RX")
        mapping[name] = int(parts[0]) if len(parts) == 1 else (int(parts[0]), int(parts[1]))
    return mapping


def _outside_type(text: str) -> tuple[str, float | None]:
    """``--outside``: ``drop``, ``nearest`` or ``extrapolate[=S]``."""
    how, sep, limit = text.partition("=")
    if how not in ("drop", "nearest", "extrapolate") or (sep and how != "extrapolate"):
        raise argparse.ArgumentTypeError(f"{text!r} is not drop, nearest or extrapolate[=S]")
    if not sep:
        return how, None
    try:
        seconds = float(limit)
    except ValueError:
        seconds = math.nan
    if not (seconds >= 0 and math.isfinite(seconds)):
        raise argparse.ArgumentTypeError(f"{limit!r} is not a number of seconds >= 0")
    return how, seconds


def _bounds_type(text: str) -> tuple[float, float, float, float] | str:
    """``--bounds``: ``XMIN,YMIN,XMAX,YMAX`` (metres), ``path`` or ``arcs``."""
    if text in ("path", "arcs"):
        return text
    try:
        v = tuple(float(x) for x in text.split(","))
    except ValueError:
        v = ()
    if len(v) != 4 or not all(map(math.isfinite, v)) or not (v[0] < v[2] and v[1] < v[3]):
        raise argparse.ArgumentTypeError(f"{text!r} is not XMIN,YMIN,XMAX,YMAX, path or arcs")
    return (v[0], v[1], v[2], v[3])


def _resolution_type(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (0 < value < 1e3):
        raise argparse.ArgumentTypeError(f"{text!r} is not a cell size in metres")
    return value


def _sensors_type(text: str) -> str:
    """``--sensors``: an array preset's name or an existing file (read later)."""
    from pathlib import Path

    from sonarmap.readings import ARRAY_PRESETS

    if text not in ARRAY_PRESETS and not Path(text).is_file():
        known = ", ".join(sorted(ARRAY_PRESETS))
        raise argparse.ArgumentTypeError(f"{text!r} is no preset ({known}) and no file")
    return text


def _add_read_options(p: argparse.ArgumentParser) -> None:
    """The options for reading recorded data (ROS bags, CSV) and gridding it."""
    g = p.add_argument_group("recorded data (ROS bags, CSV)")
    g.add_argument(
        "--topics",
        type=_topics_type,
        metavar="SPEC",
        help="topics to read: globs ('/sonar/*,/ir/*') or a mapping "
        "('/front=0,/left=1,/x=0:1' for a cross echo)",
    )
    g.add_argument(
        "--sensors",
        type=_sensors_type,
        metavar="PRESET|FILE",
        help="sensor array: a preset (nomad200-ring16, pioneer-p3dx, ...) or a JSON file",
    )
    g.add_argument(
        "--pose-source", metavar="odom|tf|TOPIC", help="robot poses: odometry, tf, or a topic"
    )
    g.add_argument("--base-frame", metavar="FRAME", help="the robot's frame (default base_link)")
    g.add_argument(
        "--outside",
        type=_outside_type,
        metavar="drop|nearest|extrapolate[=S]",
        help="readings stamped outside the pose record: drop them (default), give them the "
        "nearest pose, or extrapolate up to S seconds (default 0.1)",
    )
    g.add_argument(
        "--resolution", type=_resolution_type, metavar="M", help="grid cell size in metres"
    )
    g.add_argument(
        "--bounds",
        type=_bounds_type,
        metavar="XMIN,YMIN,XMAX,YMAX|path|arcs",
        help="grid extent: metres (write --bounds=-3,-2,3,2), 'path' (sensor path + a range "
        "limit, the default for recorded data) or 'arcs' (every arc)",
    )


def _read_options(args: argparse.Namespace | None) -> dict[str, Any]:
    """The reader keyword options the read flags ask for (only those given)."""
    if args is None:
        return {}
    out: dict[str, Any] = {}
    if getattr(args, "topics", None):
        out["topics"] = args.topics
    if getattr(args, "sensors", None):
        out["sensors"] = _sensors_option(args.sensors)
    if getattr(args, "pose_source", None):
        out["pose_source"] = args.pose_source
    if getattr(args, "base_frame", None):
        out["base_frame"] = args.base_frame
    if getattr(args, "outside", None):
        out["outside"], seconds = args.outside
        if seconds is not None:
            out["extrapolate_s"] = seconds
    return out


def _sensors_option(value: str) -> Any:
    """A SensorArray from a preset name or a JSON file of ``SensorArray.to_dict()``."""
    from pathlib import Path

    from sonarmap.errors import FormatError, ReadingsError
    from sonarmap.readings import ARRAY_PRESETS, SensorArray

    if value in ARRAY_PRESETS:
        return SensorArray.preset(value)
    path = Path(value)
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise FormatError(f"{path}: not a JSON sensor array ({exc})") from None
    if not isinstance(d, dict):
        raise FormatError(f"{path}: not a JSON sensor array (expected an object)")
    try:
        return SensorArray.from_dict(d)
    except ReadingsError as exc:
        raise FormatError(f"{path}: {exc}") from None


def _grid_options(
    args: argparse.Namespace | None,
) -> tuple[float | None, tuple[float, float, float, float] | str | None] | None:
    """(resolution, bounds) from --resolution/--bounds, or None if neither was given."""
    if args is None:
        return None
    res, bounds = getattr(args, "resolution", None), getattr(args, "bounds", None)
    if res is None and bounds is None:
        return None
    return res, bounds


def _write_json_or_table(args: argparse.Namespace, results: Any, *, key: str | None = None) -> None:
    from sonarmap.compare import format_table, results_to_json

    if args.json:
        _print_json(results_to_json(results))
    else:
        print(format_table(results, key=key))


def _cmd_compare(args: argparse.Namespace) -> int:
    from sonarmap.arcs import arcs_from_readings
    from sonarmap.compare import compare, default_order

    if args.explain:
        from sonarmap.compare import GLOSSARY

        print(GLOSSARY)
        return 0
    reg = _registries()
    _check_methods(reg, args.methods or [])
    _image_output(args.figure, inputs=[args.scenario])
    run = _load_run(args.scenario, seed=args.seed, args=args)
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
    if getattr(args, "features", False):
        _compare_features(args, reg, run, arcs, results)
    else:
        _write_json_or_table(args, results)
    if not args.json:
        _print_explained(run, results)
    if args.figure:
        from sonarmap.plot import save_compare_figure

        maps = [(f"{r.method} {r.label()}".strip(), r.map) for r in results]
        save_compare_figure(
            args.figure, spec=run.grid, arcs=arcs, truth=run.truth, maps=maps, dpi=args.dpi
        )
        print(f"wrote {args.figure}", file=sys.stderr)
    return 0


def _compare_features(
    args: argparse.Namespace, reg: Registries, run: Any, arcs: Any, results: Any
) -> None:
    """``compare --features``: the maps' table, then one row per extractor and source."""
    import time

    from sonarmap.compare import format_table, results_to_json
    from sonarmap.extractors import ExtractorContext, run_extractor
    from sonarmap.feature_scores import evaluate_features

    context = ExtractorContext.of(arcs=arcs, readings=run.readings, spec=run.grid)
    rows: list[dict[str, Any]] = []
    for name in reg.extractors.names():
        ex = reg.extractors[name]
        sources = [("arcs", arcs)] if ex.input == "arcs" else [(r.method, r.map) for r in results]
        for label, data in sources:
            t0 = time.process_time()
            fs = run_extractor(ex, data, context=context)
            cpu = time.process_time() - t0
            scores = evaluate_features(fs, run) if run.environment is not None else None
            rows.append(
                {
                    "extractor": name,
                    "source": label,
                    "counts": fs.counts(),
                    "cpu_s": cpu,
                    "scores": None if scores is None else scores.to_json(),
                }
            )
    if args.json:
        _print_json({"maps": results_to_json(results), "features": rows})
        return
    print(format_table(results))
    print()

    def f(v: Any, fmt: str) -> str:
        return "-" if v is None else format(v, fmt)

    print(
        f"{'extractor':<10} {'source':<8} {'seg P/R':>9} {'orient':>6} {'offset':>6} "
        f"{'corner P/R':>10} {'edge P/R':>9} {'circle':>6} {'cpu_s':>6}"
    )
    for r in rows:
        k = {row["kind"]: row for row in r["scores"] or []}

        def pr(kind: str, k: dict[str, Any] = k) -> str:
            row = k.get(kind)
            if row is None:
                return "-"
            return f"{f(row['precision'], '.2f')}/{f(row['recall'], '.2f')}"

        seg = k.get("segment", {})
        circ = k.get("circle", {})
        print(
            f"{r['extractor']:<10} {r['source']:<8} {pr('segment'):>9} "
            f"{f(seg.get('orientation_deg'), '.2f'):>6} {f(seg.get('offset_cm'), '.2f'):>6} "
            f"{pr('corner'):>10} {pr('edge'):>9} {f(circ.get('position_cm'), '.1f'):>6} "
            f"{r['cpu_s']:>6.3f}"
        )


def _print_explained(run: Any, results: Any, **balanced: Any) -> None:
    """Under a table on stdout: the run's one-line description, the legend and the notes.

    With ``--verbose``, every parameter in force of each method follows on stderr.
    """
    from sonarmap.compare import format_legend, format_notes

    if _VERBOSITY >= 2:
        for r in results:
            shown = ", ".join(f"{k}={v}" for k, v in r.shown_params().items()) or "none"
            print(f"{r.method}: parameters in force: {shown}", file=sys.stderr)

    description = run.meta.get("description") if isinstance(run.meta, dict) else None
    print(f"\n{run.name}: {description}" if description else f"\n{run.name}")
    print(format_legend())
    for line in format_notes(results, has_truth=run.truth is not None, **balanced):
        print(line)


COMPARE_EPILOG = """\
examples:
  sonarmap compare room --methods dm,pm       methods are one comma-separated argument
  sonarmap compare --methods dm room          ... so the scenario may come after it
  sonarmap compare curved-surface --json --figure curved.pdf
  sonarmap compare --explain                  what each column means (docs/glossary.md)
"""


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
        epilog=COMPARE_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "scenario",
        nargs="?",
        default="room",
        help="built-in scenario name, scenario TOML file or run file (default: room)",
    )
    p.add_argument(
        "--methods",
        type=_names_type,
        metavar="NAME[,NAME...]",
        help="methods to run, separated by commas: --methods dm,pm (default: all installed)",
    )
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument(
        "--explain",
        action="store_true",
        help="print what each column means (a glossary; docs/glossary.md) and exit",
    )
    p.add_argument(
        "--figure",
        metavar="PATH",
        help="write the UAM and every map to an image (.png; .pdf or .svg for vector output)",
    )
    _add_dpi(p)
    p.add_argument("--seed", type=_count(0), help="simulation seed (overrides the scenario's)")
    p.add_argument(
        "--repeats", type=_count(1), default=3, help="builds per method for the CPU time"
    )
    _add_read_options(p)
    p.add_argument(
        "--features",
        action="store_true",
        help="also run every feature extractor (map extractors on every map) and score them",
    )
    p.set_defaults(func=_cmd_compare)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from sonarmap.compare import balanced, check_sweep_values, parse_range, sweep
    from sonarmap.methods import configure, parameter_name, parse_assignments

    reg = _registries()
    method = reg.methods[args.method]
    key, values = parse_range(args.param)
    overrides = parse_assignments(args.set)
    configure(method, overrides)  # a bad --set is a usage error, before any work
    swept = parameter_name(method, key)
    if any(parameter_name(method, k) == swept for k in overrides):
        raise UsageError(f"--set {swept}: the parameter --param sweeps cannot also be fixed")
    check_sweep_values(method, key, values)
    _image_output(args.figure, inputs=[args.scenario])
    run = _load_run(args.scenario, seed=args.seed)
    base = {**run.methods.get(method.name, {}), **overrides}
    results = sweep(
        run, method, key, values, base=base, repeats=args.repeats, progress=_progress("sweep")
    )
    if args.figure:  # the whole curve, also when only the balanced value is reported
        from sonarmap.plot import save_sweep_figure

        save_sweep_figure(
            args.figure,
            key=key,
            values=values,
            mae_m=[r.scores.mae for r in results],
            cdr_o=[r.scores.cdr_o for r in results],
            title=f"{method.name} on {run.name}",
            dpi=args.dpi,
        )
        print(f"wrote {args.figure}", file=sys.stderr)
    shown = [balanced(results)] if args.select == "balanced" else results
    _write_json_or_table(args, shown, key=key)
    if not args.json:
        chosen = {"selected": shown[0], "key": key, "among": results} if args.select else {}
        _print_explained(run, shown, **chosen)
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
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="fix another parameter of the method (repeatable), e.g. --set fraction=0.6",
    )
    p.add_argument("--select", choices=["balanced"], help="report only the chosen value")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--figure", metavar="PATH", help="plot MAE and CDR_O against the parameter")
    _add_dpi(p)
    p.add_argument("--seed", type=_count(0), help="simulation seed (overrides the scenario's)")
    p.add_argument("--repeats", type=_count(1), default=1, help="builds per value for the CPU time")
    p.set_defaults(func=_cmd_sweep)


def _cmd_map(args: argparse.Namespace) -> int:
    from sonarmap.arcs import arcs_from_readings
    from sonarmap.compare import context_for
    from sonarmap.io import write
    from sonarmap.methods import build_map, configure, parse_assignments

    reg = _registries()
    method = reg.methods[args.method]
    overrides = parse_assignments(args.set)
    configure(method, overrides)  # a bad --set is a usage error, before the run is loaded
    _data_output(args.output, inputs=[args.run])
    run = _load_run(args.run, args=args)
    given = {**run.methods.get(method.name, {}), **overrides}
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
    _add_read_options(p)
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
    from sonarmap.readings import Readings
    from sonarmap.run import Run

    _image_output(args.output, inputs=[args.input, *([args.run] if args.run else [])])
    scenario = not os.path.exists(args.input) or args.input.lower().endswith(".toml")
    obj = _load_run(args.input, args=args) if scenario else read(args.input)  # a name: simulate
    if isinstance(obj, Run) and getattr(args, "features", None):
        raise FormatError(f"{args.input}: --features draws over a map; give a map file")
    if isinstance(obj, Readings):  # recorded readings (a bag, CSV): their UAM and path
        obj = _load_run(args.input, args=args)
    if isinstance(obj, Run):
        save_run_figure(
            args.output,
            spec=obj.grid,
            arcs=arcs_from_readings(obj.readings),
            truth=obj.truth,
            environment=obj.environment,
            poses=obj.readings.pose,
            sensors=obj.readings.tx_pose,
            title=obj.name,
            dpi=args.dpi,
        )
    elif isinstance(obj, Map):
        run = _load_run(args.run) if args.run else None
        spec = obj.spec if obj.spec is not None else (run.grid if run else None)
        if spec is None:
            raise FormatError(f"{args.input}: a point map needs --run to know its grid")
        truth = run.truth if run else None
        features = None
        if getattr(args, "features", None):
            from sonarmap.features import read_features

            features = read_features(args.features)
        save_map_figure(
            args.output, map_=obj, spec=spec, truth=truth, features=features, dpi=args.dpi
        )
    else:
        raise FormatError(f"{args.input}: holds {type(obj).__name__}; plot takes a run or a map")
    print(f"wrote {args.output}", file=sys.stderr)
    return 0


def _add_plot(sub: Any) -> None:
    p = sub.add_parser(
        "plot",
        help="draw a run (environment, path, UAM) or a map",
        description="Draw a run or a map to an image file: a run file, a scenario (built-in "
        "name or TOML file, simulated first), recorded readings (a ROS bag, CSV) or a map file.",
        epilog="examples:\n  sonarmap plot room -o room.pdf\n"
        "  sonarmap plot room.run.npz -o room.png --dpi 300\n"
        "  sonarmap plot robot.bag -o robot.svg --sensors pioneer-p3dx\n"
        "  sonarmap plot dm.map.npz --run room.run.npz -o dm.png",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "input",
        help="run file, built-in scenario name or TOML file, readings (e.g. a ROS bag) or map file",
    )
    p.add_argument("--run", help="run for a map's truth and grid")
    p.add_argument("--features", metavar="FILE", help="features to draw over a map (.geojson)")
    p.add_argument(
        "-o", "--output", required=True, help="image file (.png; .pdf or .svg for vector output)"
    )
    _add_dpi(p)
    _add_read_options(p)
    p.set_defaults(func=_cmd_plot)


def _cmd_convert(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sonarmap.errors import FormatError
    from sonarmap.io import convert, find_format, kind_of

    src, dst = Path(args.input), Path(args.output)
    if not src.exists():
        raise FormatError(f"{src}: no such file or directory")
    find_format(src, mode="read", name=args.from_format)  # fail before reading a big input
    _data_output(args.output, format=args.to_format)
    if _grid_options(args):
        raise FormatError("convert writes readings, not a grid: --resolution/--bounds do not apply")
    options = _read_options(args)
    try:
        with _while(f"{src}: reading ..."):
            obj = convert(
                src, dst, from_format=args.from_format, to_format=args.to_format, options=options
            )
    except (SonarmapError, OSError):
        raise
    except Exception as exc:  # a plugin's reader or writer failed unexpectedly: one line, exit 1
        detail = " ".join(str(exc).split())[:120] or "no detail"
        raise FormatError(f"{dst}: conversion failed: {type(exc).__name__}: {detail}") from exc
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
        "  sonarmap convert ros2_bag_dir readings.csv\n"
        "  sonarmap convert rosaria.bag readings.csv --sensors pioneer-p3dx\n"
        "  sonarmap convert bu.map.npz bu.yaml            (ROS map_server YAML + PGM)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("input", help="input file or ROS 2 bag directory")
    p.add_argument("output", help="output file")
    p.add_argument("--from", dest="from_format", metavar="FORMAT", help="input format name")
    p.add_argument("--to", dest="to_format", metavar="FORMAT", help="output format name")
    _add_read_options(p)
    p.set_defaults(func=_cmd_convert)


def _cmd_replay(args: argparse.Namespace) -> int:
    import math
    from pathlib import Path

    from tqdm import tqdm

    from sonarmap.compare import context_for
    from sonarmap.errors import FormatError
    from sonarmap.mapper import online, snapshots
    from sonarmap.methods import configure, parse_assignments

    if not (math.isfinite(args.every) and args.every > 0):
        print(f"sonarmap replay: error: --every must be a positive number of seconds, got "
              f"{args.every!r} (see 'sonarmap replay --help')", file=sys.stderr)  # fmt: skip
        return 2
    out = Path(args.output)
    if out.suffix.lower() not in (".bag", ".db3", ".mcap"):
        raise FormatError(f"{out}: replay writes .bag, .db3 or .mcap bags, not {out.suffix!r}")
    reg = _registries()
    method = reg.methods[args.method]
    writer = reg.formats["rosbag-replay"]
    run = _load_run(args.run, args=args)
    if Path(args.run).exists() and out.exists() and os.path.samefile(args.run, out):
        raise FormatError(f"{out}: refusing to overwrite the input file")
    config = configure(method, {**run.methods.get(method.name, {}), **parse_assignments(args.set)})
    seed = context_for(run).seed
    mapper = online(method, sensors=run.readings.sensors, grid=run.grid, rays=run.doi,
                    seed=seed, config=config)  # fmt: skip
    with tqdm(total=len(run.readings), desc=f"replay {method.name}", unit=" readings",
              file=sys.stderr, disable=None, leave=False) as bar:  # fmt: skip
        maps = snapshots(mapper, run.readings, every=args.every, progress=bar.update)
        count = writer.write_stream(run.readings, maps, out, encoding=args.encoding, spec=run.grid)
    form = "on-line" if not mapper.regional else "regional"
    print(f"{method.name} ({form}): {len(run.readings)} readings, {count} maps every "
          f"{args.every:g} s -> {out}", file=sys.stderr)  # fmt: skip
    return 0


def _add_replay(sub: Any) -> None:
    p = sub.add_parser(
        "replay",
        help="map a run on-line and write the growing map to a ROS bag",
        description="Feed a run's (or a bag's) readings to a method's on-line form in time order "
        "and write a ROS bag with the readings, poses and the map as nav_msgs/OccupancyGrid on "
        "/map every --every seconds (the last one holds every reading), for Foxglove or RViz.",
    )
    p.add_argument("run", help="run file, bag, scenario TOML file or built-in scenario name")
    p.add_argument("--method", required=True, help="method name (see 'sonarmap methods')")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="method parameter")
    p.add_argument("--every", type=float, default=1.0, metavar="SECONDS",
                   help="period of the map messages (default 1 s)")  # fmt: skip
    p.add_argument("--encoding", choices=["auto", "trinary", "probability"], default="auto",
                   help="cell values: trinary (100/0/-1), probability (BU's 0-100); auto picks "
                   "probability when the method gives one")  # fmt: skip
    p.add_argument("-o", "--output", required=True, help="output bag: .bag, .db3 or .mcap")
    _add_read_options(p)
    p.set_defaults(func=_cmd_replay)


def _cmd_simulate(args: argparse.Namespace) -> int:
    from sonarmap.io import write

    _data_output(args.output, format=args.format, inputs=[args.scenario])
    run = _simulate(args.scenario, seed=args.seed)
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
    p.add_argument("--seed", type=_count(0), help="simulation seed (overrides the scenario's)")
    p.add_argument("--format", help="output format name (default: by suffix)")
    p.set_defaults(func=_cmd_simulate)


def _cmd_features(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sonarmap.extractors import extract
    from sonarmap.feature_scores import evaluate_features
    from sonarmap.features import features_to_geojson, write_features
    from sonarmap.methods import ConfigError, parse_assignments

    reg = _registries()
    extractor = reg.extractors[args.extractor]
    if args.output:
        from sonarmap.features import feature_format

        feature_format(Path(args.output))  # an unknown suffix fails before any work
    if extractor.input == "map" and not args.from_map:
        raise ConfigError(
            f"extractor {extractor.name!r} works on a map: give --from-map METHOD "
            "(see 'sonarmap methods')"
        )
    if extractor.input == "arcs" and args.from_map:
        raise ConfigError(f"extractor {extractor.name!r} works on arcs; drop --from-map")
    if args.from_map:
        reg.methods[args.from_map]
    params: dict[str, Any] = dict(parse_assignments(args.set))
    run = _load_run(args.run)
    fs = extract(run, extractor, from_map=args.from_map, registries=reg, **params)
    scores = None
    if run.environment is not None:
        scores = evaluate_features(fs, run)
    if args.output:
        write_features(fs, args.output)
    counts = ", ".join(f"{v} {k}s" for k, v in fs.counts().items())
    print(
        f"{run.name}: {extractor.name}: {counts}" + (f" -> {args.output}" if args.output else ""),
        file=sys.stderr,
    )
    if args.json:
        _print_json(
            {
                "features": features_to_geojson(fs),
                "scores": None if scores is None else scores.to_json(),
                "ray_error": None if scores is None else _finite(scores.ray_error),
            }
        )
    elif scores is not None:
        print(_features_table(scores))
        if scores.ray_error:
            r = scores.ray_error
            print(
                f"along the DOI rays: ray error {r['ray_error_m'] * 100:.2f} cm "
                f"(MAE {r['mae_m'] * 100:.2f} cm, CDR_O {r['cdr_o']:.3f})"
            )
    return 0


def _finite(values: Any) -> dict[str, float | None]:
    import math

    return {k: (float(v) if math.isfinite(v) else None) for k, v in values.items()}


def _features_table(scores: Any) -> str:
    def f(v: Any, fmt: str) -> str:
        return "-" if v is None else format(v, fmt)

    lines = [
        f"{'kind':<8} {'true':>4} {'found':>5} {'prec':>5} {'recall':>6} {'orient':>7} "
        f"{'offset':>7} {'endpt':>7} {'pos':>7} {'radius':>7} {'NEES':>8}",
        f"{'':<8} {'':>4} {'':>5} {'':>5} {'':>6} {'deg':>7} {'cm':>7} {'cm':>7} {'cm':>7} "
        f"{'cm':>7} {'':>8}",
    ]
    for row in scores.to_json():
        lines.append(
            f"{row['kind']:<8} {row['n_true']:>4} {row['n_found']:>5} "
            f"{f(row['precision'], '.2f'):>5} {f(row['recall'], '.2f'):>6} "
            f"{f(row.get('orientation_deg'), '.2f'):>7} {f(row.get('offset_cm'), '.2f'):>7} "
            f"{f(row.get('endpoint_cm'), '.1f'):>7} {f(row.get('position_cm'), '.2f'):>7} "
            f"{f(row.get('radius_cm'), '.2f'):>7} {f(row['nees'], '.2f'):>8}"
        )
    return "\n".join(lines)


def _add_features(sub: Any) -> None:
    p = sub.add_parser(
        "features",
        help="extract walls, corners, edges and cylinders from a run",
        description="Extract geometric features (segments, points, circles) from a run with a "
        "registered extractor and, when the run has an environment, score them against it.",
        epilog="examples:\n  sonarmap features room\n"
        "  sonarmap features room-cylinder -o features.geojson --json\n"
        "  sonarmap features room --extractor fit --from-map dm -o walls.csv",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("run", metavar="RUN|SCENARIO", help="run file, scenario TOML or scenario name")
    p.add_argument("--extractor", default="hough", help="extractor name (default: hough)")
    p.add_argument("--from-map", metavar="METHOD", help="method whose map a map extractor uses")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="extractor parameter")
    p.add_argument(
        "-o",
        "--output",
        help="write the features (.geojson, .csv, native .features.npz, or a ROS .bag/.mcap "
        "of visualization_msgs/MarkerArray)",
    )
    p.add_argument("--json", action="store_true", help="print features and scores as JSON")
    p.set_defaults(func=_cmd_features)


def _cmd_study(args: argparse.Namespace) -> int:
    from pathlib import Path

    from sonarmap import study as st

    if Path(args.output).suffix.lower() not in (".csv", ".parquet"):
        raise UsageError(f"-o {args.output}: must end in .csv or .parquet")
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
    p.add_argument("--workers", type=_count(1), help="local worker processes (default: CPU count)")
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
    parser.add_argument(
        "--memory-budget",
        metavar="SIZE",
        help="largest memory a run, grid or method may plan to use, e.g. 4G "
        "(default: $SONARMAP_MEMORY_BUDGET, else half the physical memory)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for kind, help_ in (
        ("methods", "list installed map-building methods"),
        ("formats", "list installed file formats"),
        ("scenarios", "list built-in and plugin scenarios"),
        ("extractors", "list installed feature extractors"),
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
    _add_features(sub)
    _add_replay(sub)
    _add_study(sub)
    _add_study_report(sub)
    for command in sub.choices.values():  # every command, also those registered above
        _add_verbosity(command)
    return parser


def _log_notes() -> None:
    """Readers' notes (``logging`` under ``sonarmap``) go to stderr as ``sonarmap: ...`` lines."""
    import logging

    class ToStderr(logging.Handler):
        """Writes to the current ``sys.stderr`` at each message."""

        def emit(self, record: logging.LogRecord) -> None:
            sys.stderr.write(f"sonarmap: {record.getMessage()}\n")

    logger = logging.getLogger("sonarmap")
    if not any(type(h).__name__ == "ToStderr" for h in logger.handlers):
        logger.addHandler(ToStderr())  # found first, so Python's last-resort handler is not
        logger.setLevel(logging.INFO)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    global _VERBOSITY
    parser = build_parser()
    args = parser.parse_args(argv)
    _VERBOSITY = getattr(args, "verbosity", 1)
    _log_notes()
    from sonarmap.budget import parse_size, set_limits

    previous = None
    try:
        if args.memory_budget is not None:
            previous = set_limits(memory=parse_size(args.memory_budget, "--memory-budget"))
        if _VERBOSITY == 0:  # messages and notes off; errors are printed below, after it
            import contextlib

            with open(os.devnull, "w") as null, contextlib.redirect_stderr(null):
                return int(args.func(args))
        return int(args.func(args))
    except UsageError as exc:
        print(f"sonarmap: error: {exc}", file=sys.stderr)
        return 2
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
    finally:
        if previous is not None:
            set_limits(**previous)
