"""Comparing methods on one run: the paper's Tables 1, 7, 8 and parameter sweeps (Tables 2-6).

:func:`compare` runs every requested method on a run with its default
parameters or those the run's scenario names, scores each map
(:func:`sonarmap.metrics.evaluate`) and times its ``build``.
:func:`sweep` does the same for one method over a range of one parameter.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from sonarmap.arcs import ArcSet, arcs_from_readings
from sonarmap.errors import SonarmapError
from sonarmap.maps import Map
from sonarmap.methods import (
    ConfigError,
    MapMethod,
    MethodContext,
    configure,
    parameter_units,
    params_in_units,
)
from sonarmap.metrics import Reference, Scores, evaluate, reference_of, time_build
from sonarmap.registry import MethodRegistry
from sonarmap.run import Run
from sonarmap.shared import SharedCache

__all__ = [
    "GLOSSARY",
    "LEGEND",
    "Result",
    "balanced",
    "check_sweep_values",
    "compare",
    "default_order",
    "format_legend",
    "format_notes",
    "format_table",
    "json_row",
    "parse_range",
    "results_to_json",
    "score_one",
    "sweep",
]


@dataclass(frozen=True, slots=True, kw_only=True)
class Result:
    """One method's map of a run, its scores and its CPU time.

    Attributes
    ----------
    method : str
        Method name.
    params : dict
        The method's full parameters (JSON-compatible), in the config's units (radians, metres).
    overrides : dict
        The parameters that differ from the method's defaults, as given.
    scores : Scores
    cpu_s : float
        Median process time of ``build``, in seconds, *cold*: each timed build
        computes its own vote grid, ray cells and arc intersections
        (:meth:`MethodContext.cold`), as the paper's programs did. This is the
        time the tables show.
    map : Map
    units : dict
        The declared unit of each parameter that has one
        (:func:`sonarmap.methods.parameter_units`).
    cpu_warm_s : float
        Median process time of ``build`` with the run's shared structures warm
        (:mod:`sonarmap.shared`), in seconds: what the method adds to a
        ``compare`` once another method (or an earlier build) made them.
    """

    method: str
    params: Mapping[str, Any]
    overrides: Mapping[str, Any]
    scores: Scores
    cpu_s: float
    map: Map = field(repr=False)
    cpu_warm_s: float = math.nan
    units: Mapping[str, str] = field(default_factory=dict)

    def label(self, key: str | None = None) -> str:
        """The parameters as the table shows them (``threshold=4``; only ``key`` when given)."""
        return _label(self, key)

    def shown_params(self) -> dict[str, Any]:
        """Every parameter in force, keyed with its unit suffix (``min_angle_deg`` in degrees)."""
        return params_in_units(self.params, self.units)

    def to_json(self) -> dict[str, Any]:
        """The row of the JSON contract (docs/reference.md, "Command line")."""
        return json_row(self.map, self.scores, self.cpu_s, units=self.units)


def json_row(
    map_: Map, scores: Scores, cpu_s: float | None, *, units: Mapping[str, str] | None = None
) -> dict[str, Any]:
    """One row of the ``--json`` contract of ``compare``, ``sweep`` and ``evaluate``.

    Undefined values (NaN, or no CPU time measured) are ``None``. ``params`` are
    the parameters in force; with ``units`` (the method's
    :func:`~sonarmap.methods.parameter_units`) their keys carry the unit suffix
    and angles are in degrees (``min_angle_deg``), like the other keys.
    """

    def num(v: float | None) -> float | None:
        return None if v is None or not math.isfinite(v) else float(v)

    return {
        "method": map_.method,
        "params": params_in_units(map_.provenance.params, units or {}),
        "mae_m": num(scores.mae),
        "cdr_o": num(scores.cdr_o),
        "cdr_f": num(scores.cdr_f),
        "cdr_e": num(scores.cdr_e),
        "cpu_s": num(cpu_s),
        "n_points": int(scores.n_points),
    }


#: The paper's order of methods (Tables 1, 7, 8); other installed methods follow by name.
PAPER_ORDER = ("pm", "vt", "dm", "mp", "bu", "atm_org", "atm_mod", "tbf")


def default_order(names: Iterable[str]) -> list[str]:
    """``names`` in the paper's order, then any others alphabetically."""
    known = [n for n in PAPER_ORDER if n in set(names)]
    return known + sorted(set(names) - set(known))


def context_for(run: Run, *, seed: int = 0, arcs: ArcSet | None = None) -> MethodContext:
    """The method context of a run (its grid, DOI rays and readings, a fresh
    :class:`~sonarmap.shared.SharedCache`; with ``arcs``, their shared
    :class:`~sonarmap.graph.ArcGraph`)."""
    graph = None
    if arcs is not None:
        from sonarmap.graph import ArcGraph

        graph = ArcGraph.of(arcs)
    return MethodContext(
        spec=run.grid,
        rays=run.doi,
        readings=run.readings,
        seed=seed,
        graph=graph,
        shared=SharedCache(),
    )


def compare(
    run: Run,
    methods: MethodRegistry,
    *,
    names: Sequence[str] | None = None,
    overrides: Mapping[str, Mapping[str, Any]] | None = None,
    arcs: ArcSet | None = None,
    repeats: int = 3,
    seed: int = 0,
    progress: Callable[[Iterable[str]], Iterable[str]] | None = None,
) -> list[Result]:
    """Run methods on ``run`` and score them.

    A run without truth (recorded readings, :meth:`Run.from_readings`) still gets
    every map and its CPU time; its MAE and CDRs are NaN.

    Parameters
    ----------
    run : Run
    methods : MethodRegistry
        Installed methods (``load_registries().methods``).
    names : sequence of str, optional
        Methods to run, in order; all installed methods when omitted.
    overrides : mapping, optional
        Per-method parameters; ``run.methods`` (the scenario's choices) when omitted.
    arcs : ArcSet, optional
        The run's arcs (computed from ``run.readings`` when omitted).
    repeats : int
        Builds per method for the CPU-time median.
    seed : int
        Seed for methods that break ties at random.
    progress : callable, optional
        Wraps the iterable of names (e.g. ``tqdm``).
    """
    chosen = list(names) if names is not None else default_order(methods.names())
    params = run.methods if overrides is None else overrides
    arcs = arcs_from_readings(run.readings) if arcs is None else arcs
    context = context_for(run, seed=seed, arcs=arcs)
    reference = reference_of(run, shared=context.shared) if run.truth is not None else None
    iterator: Iterable[str] = progress(chosen) if progress is not None else chosen
    results = []
    for name in iterator:
        method = methods[name]
        given = dict(params.get(name, {}))
        config = configure(method, given)
        results.append(_score(method, config, given, arcs, run, context, reference, repeats))
    return results


def _score(
    method: MapMethod,
    config: Any,
    given: Mapping[str, Any],
    arcs: ArcSet,
    run: Run,
    context: MethodContext,
    reference: Reference | None,
    repeats: int,
) -> Result:
    try:
        built, cpu = time_build(method, arcs, config, context=context, repeats=repeats, cold=True)
        _, warm = time_build(method, arcs, config, context=context, repeats=repeats)
    except SonarmapError:
        raise
    except Exception as exc:
        raise SonarmapError(f"method {method.name!r} failed: {type(exc).__name__}: {exc}") from exc
    if reference is not None:
        scores = evaluate(built, run, reference=reference)
    else:  # recorded data without a reference: maps and CPU times, no scores
        nan = math.nan
        n = int(built.points().shape[0])
        scores = Scores(mae=nan, cdr_o=nan, cdr_f=nan, cdr_e=nan, n_points=n, n_full=0, n_empty=0)
    return Result(
        method=method.name,
        params=dict(built.provenance.params),
        overrides=dict(given),
        scores=scores,
        cpu_s=cpu,
        map=built,
        units=parameter_units(method),
        cpu_warm_s=warm,
    )


def score_one(
    method: MapMethod,
    config: Any,
    given: Mapping[str, Any],
    arcs: ArcSet,
    run: Run,
    context: MethodContext,
    reference: Reference | None,
    *,
    repeats: int = 1,
) -> Result:
    """Build one method's map of ``run`` (``repeats`` times, for the CPU time) and score it.

    ``reference`` is the run's :func:`~sonarmap.metrics.reference_of` (``None``
    for a run without truth: the scores are NaN). A method's unexpected
    exception becomes a :class:`SonarmapError` naming the method.
    """
    return _score(method, config, given, arcs, run, context, reference, repeats)


def parse_range(text: str) -> tuple[str, list[float]]:
    """Parse ``key=lo:hi[:step]`` into the key and its values (``hi`` included).

    The bounds and the step must be finite and the number of values at most
    :func:`sonarmap.budget.max_sweep_values` (checked before any is made).

    Raises
    ------
    ConfigError
        For a malformed range, a non-finite bound, a non-positive step, or too many values.
    """
    from sonarmap.budget import max_sweep_values

    shown = text if len(text) <= 60 else text[:57] + "..."
    key, sep, rng = text.partition("=")
    parts = rng.split(":")
    if not sep or not key or len(parts) not in (2, 3):
        raise ConfigError(f"expected key=lo:hi[:step], got {shown!r}")
    try:
        lo, hi = float(parts[0]), float(parts[1])
        step = float(parts[2]) if len(parts) == 3 else 1.0
    except ValueError:
        raise ConfigError(f"expected numbers in {shown!r}") from None
    if not all(math.isfinite(v) for v in (lo, hi, step)):
        raise ConfigError(f"the bounds and step must be finite numbers in {shown!r}")
    if not step > 0 or not hi >= lo:
        raise ConfigError(f"need lo <= hi and step > 0 in {shown!r}")
    count = (hi - lo) / step + 1
    limit = max_sweep_values()
    if not count <= limit:  # also catches an overflow to inf
        raise ConfigError(
            f"{shown!r} gives {count:.3g} values, more than the {limit} a sweep may take "
            "(SONARMAP_MAX_SWEEP_VALUES)"
        )
    n = math.floor((hi - lo) / step + 1e-9)
    values = [round(lo + k * step, 12) for k in range(n + 1)]
    return key.strip(), values


def check_sweep_values(method: MapMethod, key: str, values: Sequence[float]) -> None:
    """Check that ``method`` accepts parameter ``key`` at every value, before any map is built.

    Raises
    ------
    ConfigError
        For an unknown parameter or a value outside its range (naming both).
    """
    for value in values:
        configure(method, {key: value})


def sweep(
    run: Run,
    method: MapMethod,
    key: str,
    values: Sequence[float],
    *,
    base: Mapping[str, Any] | None = None,
    arcs: ArcSet | None = None,
    repeats: int = 1,
    seed: int = 0,
    progress: Callable[[Iterable[float]], Iterable[float]] | None = None,
) -> list[Result]:
    """Score ``method`` on ``run`` for each value of parameter ``key``.

    ``base`` parameters (default: the run's choices for the method) are applied
    first; ``key`` may carry a unit suffix (``min_angle_deg``).
    """
    from sonarmap.study import Variant, score_variants  # a sweep is a one-run study

    fixed = dict(run.methods.get(method.name, {}) if base is None else base)
    variants = [Variant(method=method.name, given={key: value}) for value in values]
    wrap = None
    if progress is not None:
        by_value = progress

        def wrap(items: Iterable[Variant]) -> Iterable[Variant]:
            listed = list(items)  # the bar counts the values; the variants follow in step
            return (listed[k] for k, _ in enumerate(by_value(values)))

    return score_variants(
        run,
        variants,
        methods={method.name: method},
        seed=seed,
        repeats=repeats,
        arcs=arcs,
        base={method.name: fixed},
        progress=wrap,
    )


def balanced(results: Sequence[Result]) -> Result:
    """The result whose CDR_F and CDR_E are closest (the paper's rule, section 4.2).

    Ties go to the higher CDR_O, then to the earlier result.
    """
    if not results:
        raise ValueError("no results to choose from")

    def key(item: tuple[int, Result]) -> tuple[float, float, int]:
        k, r = item
        f, e, o = r.scores.cdr_f, r.scores.cdr_e, r.scores.cdr_o
        gap = abs(f - e) if math.isfinite(f) and math.isfinite(e) else math.inf
        return (gap, -(o if math.isfinite(o) else -1.0), k)

    return min(enumerate(results), key=key)[1]


def _label(result: Result, key: str | None = None) -> str:
    """The table's parameters: the swept one, else the method's first (main) parameter and
    every one the run or the user set, as in force and in the table's units."""
    fields = list(result.params)
    if key is not None:
        names = [n for n in fields if n == key or n == _field_name(result, key)]
    else:
        given = {_field_name(result, k) for k in result.overrides}
        names = [n for k, n in enumerate(fields) if k == 0 or n in given]
    shown = params_in_units({n: result.params[n] for n in names}, result.units)
    return ", ".join(f"{k}={_fmt_value(v)}" for k, v in shown.items())


def _field_name(result: Result, key: str) -> str:
    """The field a (possibly unit-suffixed) parameter key names."""
    if key in result.params:
        return key
    for suffix in ("_deg", "_m2", "_m", "_cm"):
        if key.endswith(suffix) and key[: -len(suffix)] in result.params:
            return key[: -len(suffix)]
    return key


def _fmt_value(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def format_table(results: Sequence[Result], *, key: str | None = None) -> str:
    """A plain-text table like the paper's (MAE in cm, CDRs, t_CPU in s)."""
    header = ("method", "parameters", "MAE (cm)", "CDR_O", "CDR_F", "CDR_E", "t_CPU (s)", "points")
    rows = []
    for r in results:
        s = r.scores

        def f3(v: float) -> str:
            return f"{v:.3f}" if math.isfinite(v) else "-"

        rows.append(
            (
                r.method,
                _label(r, key),
                f"{s.mae * 100:.2f}" if math.isfinite(s.mae) else "-",
                f3(s.cdr_o),
                f3(s.cdr_f),
                f3(s.cdr_e),
                f"{r.cpu_s:.4f}",
                str(s.n_points),
            )
        )
    widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(header)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True))]
    lines.append("  ".join("-" * w for w in widths))
    for row in rows:
        cells = [
            c.ljust(w) if i < 2 else c.rjust(w)
            for i, (c, w) in enumerate(zip(row, widths, strict=True))
        ]
        lines.append("  ".join(cells))
    return "\n".join(lines)


def results_to_json(results: Sequence[Result]) -> list[dict[str, Any]]:
    """The ``--json`` list (the keys in docs/reference.md, "Command line")."""
    return [r.to_json() for r in results]


#: The legend printed under a table: each column, its unit and which way is better.
LEGEND = """\
MAE (cm)     mean distance from the map's points to the reference profile; lower is better
CDR_F        fraction of full directions of interest (DOIs) the map detects; higher is better
CDR_E        fraction of empty DOIs the map leaves empty; higher is better
CDR_O        fraction of all DOIs the map gets right (paper eqs. 9-11); higher is better
t_CPU (s)    median CPU seconds of one build of the map; lower is better
points       occupied cells (grid methods) or points (vector methods) in the map
parameters   the main parameter and those the scenario or --set chose, as in force
             (angles in degrees, lengths in metres; all of them in --json)"""

#: Below this many rays in a class, its CDR moves in large steps and is noted as uninformative.
FEW_RAYS = 20


def format_legend() -> str:
    """The legend of :func:`format_table`'s columns (meaning, unit, better direction)."""
    return LEGEND


def format_notes(
    results: Sequence[Result],
    *,
    has_truth: bool = True,
    selected: Result | None = None,
    key: str | None = None,
    among: Sequence[Result] = (),
) -> list[str]:
    """One-line notes on scores that are undefined or say little, for under the table.

    Parameters
    ----------
    results : sequence of Result
        The rows of the table.
    has_truth : bool
        False for a run without a reference profile (recorded data): no scores.
    selected, key, among : optional
        For ``sweep --select balanced``: the chosen result, the swept parameter
        and every result it was chosen from.
    """
    notes: list[str] = []
    if not has_truth:
        notes.append(
            "no scores ('-'): the run has no reference profile (recorded data), "
            "so only the maps, their points and CPU times are reported"
        )
    if has_truth and results:
        s = results[0].scores
        for label, n in (("CDR_F", s.n_full), ("CDR_E", s.n_empty)):
            which = "full" if label == "CDR_F" else "empty"
            if n == 0:
                notes.append(f"{label} is undefined ('-'): the run has no {which} DOIs")
            elif n < FEW_RAYS:
                notes.append(
                    f"{label} rests on only {n} {which} DOI{'s' if n != 1 else ''} of "
                    f"{s.n_full + s.n_empty}: it moves in steps of {1 / n:.2f} and says little here"
                )
    for r in results:
        if r.scores.n_points == 0:
            why = "its MAE is undefined and CDR_F is 0" if has_truth else "nothing to draw"
            notes.append(f"{r.method} returned 0 points on these arcs: {why}")
    if selected is not None and key is not None and among:
        f, e, o = selected.scores.cdr_f, selected.scores.cdr_e, selected.scores.cdr_o
        if math.isfinite(f) and math.isfinite(e):
            best = max(among, key=lambda r: r.scores.cdr_o if math.isfinite(r.scores.cdr_o) else -1)
            line = (
                f"balanced: {_label(selected, key)} has CDR_F {f:.3f} and CDR_E {e:.3f}, the "
                f"closest of {len(among)} values (the paper's rule, section 4.2), CDR_O {o:.3f}"
            )
            if best is not selected and best.scores.cdr_o > o:
                line += f"; the highest CDR_O is {best.scores.cdr_o:.3f} at {_label(best, key)}"
            notes.append(line)
        else:
            notes.append("balanced: CDR_F or CDR_E is undefined on this run; the first value won")
    return [f"note: {n}" for n in notes]


#: What ``compare --explain`` prints (the full text: docs/glossary.md).
GLOSSARY = """\
What sonarmap compare reports (Barshan 2007, section 3.8; in full: docs/glossary.md)

reference profile  what the paper's structured-light system saw (a scenario's [truth]);
                   recorded data has none, so it gets maps and CPU times but no scores
DOI                direction of interest: a ray from a sensor position; full when the
                   reference crosses it inside the grid, empty otherwise
MAE                mean over the map's points of the distance to the nearest point of the
                   reference profile; table in cm, JSON mae_m in metres; lower is better;
                   undefined for a map with no points
CDR_F              correctly detected full DOIs / full DOIs (eq. 9): completeness, 0..1, higher
CDR_E              correctly detected empty DOIs / empty DOIs (eq. 10): no false detections,
                   0..1, higher; says little when a run has few empty DOIs
CDR_O              correctly detected DOIs / all DOIs (eq. 11), 0..1, higher
CPU time           t_CPU (s), JSON cpu_s: median process time (CPU seconds, not wall time)
                   of the method's build over --repeats builds; lower is better
points             occupied cells or points of the map (JSON n_points)
balanced value     sweep --select balanced: the parameter value whose CDR_F and CDR_E are
                   closest (the paper's rule, section 4.2), not the highest CDR_O
parameters         the values in force; JSON keys carry their unit (min_angle_deg, r_eps_m)"""
