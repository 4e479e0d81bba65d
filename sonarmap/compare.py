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
from sonarmap.methods import ConfigError, MapMethod, MethodContext, configure, parameter_name
from sonarmap.metrics import Reference, Scores, evaluate, reference_of, time_build
from sonarmap.registry import MethodRegistry
from sonarmap.run import Run
from sonarmap.shared import SharedCache

__all__ = [
    "Result",
    "balanced",
    "check_sweep_values",
    "compare",
    "default_order",
    "format_table",
    "json_row",
    "parse_range",
    "results_to_json",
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
        The method's full parameters (JSON-compatible).
    overrides : dict
        The parameters that differ from the method's defaults, as given.
    scores : Scores
    cpu_s : float
        Median process time of ``build``, in seconds, *cold*: each timed build
        computes its own vote grid, ray cells and arc intersections
        (:meth:`MethodContext.cold`), as the paper's programs did. This is the
        time the tables show.
    map : Map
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

    def to_json(self) -> dict[str, Any]:
        """The row of the JSON contract (design.md section 6.2)."""
        return json_row(self.map, self.scores, self.cpu_s)


def json_row(map_: Map, scores: Scores, cpu_s: float | None) -> dict[str, Any]:
    """One row of the ``--json`` contract of ``compare``, ``sweep`` and ``evaluate``.

    Undefined values (NaN, or no CPU time measured) are ``None``.
    """

    def num(v: float | None) -> float | None:
        return None if v is None or not math.isfinite(v) else float(v)

    return {
        "method": map_.method,
        "params": dict(map_.provenance.params),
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
        cpu_warm_s=warm,
    )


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
    arcs = arcs_from_readings(run.readings) if arcs is None else arcs
    context = context_for(run, seed=seed, arcs=arcs)
    reference = reference_of(run, shared=context.shared) if run.truth is not None else None
    fixed = dict(run.methods.get(method.name, {}) if base is None else base)
    # drop a base entry for the same field under another unit suffix
    swept = parameter_name(method, key)
    fixed = {k: v for k, v in fixed.items() if parameter_name(method, k) != swept}
    iterator: Iterable[float] = progress(values) if progress is not None else values
    results = []
    for value in iterator:
        given = {**fixed, key: value}
        config = configure(method, given)
        results.append(_score(method, config, given, arcs, run, context, reference, repeats))
    return results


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
    shown = {key: result.overrides[key]} if key else dict(result.overrides)
    if not shown:
        return ""
    return ", ".join(f"{k}={_fmt_value(v)}" for k, v in shown.items())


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
    """The ``--json`` list of design.md section 6.2."""
    return [r.to_json() for r in results]
