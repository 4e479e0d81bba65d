"""Studies: every seed x scenario x parameter value, on ``dask.distributed``.

A *study file* (TOML, documented in ``docs/studies.md``) names scenarios, seeds
and, per method, parameter values::

    [study]
    scenarios = ["room", "scenes/hall.toml"]   # built-in names or scenario files
    seeds = "0:20"                             # lo:hi (hi excluded) or a list [0, 3, 7]
    [methods.dm]
    threshold = [2, 4, 6]                      # a list, or "lo:hi[:step]" (hi included)
    [methods.pm]                               # a method with its (scenario's) defaults

:func:`load_study` validates all of it -- every scenario is parsed, every
parameter value goes through :func:`~sonarmap.methods.configure` -- before any
worker starts. One *task* is one (scenario, seed): :func:`run_task` simulates
the run once and builds and scores every (method, parameters) *variant* on it,
returning one row per variant with the columns of ``compare --json``
(:data:`METRIC_COLUMNS`). :func:`run_study` submits the tasks to a Dask
cluster, writes rows as tasks finish (:class:`ResultsFile`) and skips rows a
previous run of the study already wrote: every row carries a ``row_id``, a
content hash of the scenario file, the seed, the method, its parameters and the
sonarmap version.

The engine is the ``dask`` extra (``pip install 'sonarmap[dask]'``); loading
and validating a study, and :func:`run_task`, need only the core.
"""

from __future__ import annotations

import csv
import hashlib
import importlib
import importlib.util
import io
import itertools
import json
import logging
import os
import re
import sys
import tomllib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

from sonarmap._version import __version__
from sonarmap.arcs import arcs_from_readings
from sonarmap.errors import SonarmapError
from sonarmap.methods import ConfigError, MapMethod, configure, parameter_name
from sonarmap.registry import MethodRegistry

__all__ = [
    "METRIC_COLUMNS",
    "ResultsFile",
    "Study",
    "StudyError",
    "StudyRef",
    "StudySummary",
    "Task",
    "Variant",
    "load_study",
    "missing_extra",
    "parse_study",
    "pending_tasks",
    "read_rows",
    "result_row",
    "row_id",
    "run_study",
    "run_task",
    "score_variants",
]

#: The metric columns of a result row: the keys of ``compare --json`` (docs/glossary.md).
METRIC_COLUMNS = ("mae_m", "cdr_o", "cdr_f", "cdr_e", "cpu_s", "n_points")

#: Columns before the parameter columns, and after the metrics.
_LEAD = ("scenario", "seed", "method")
_TAIL = ("params", "row_id")

#: Fewest tasks kept in flight on the cluster (at least 4 per worker are).
_MIN_WINDOW = 8

_RANGE = re.compile(r"^\s*-?[\d.eE+-]+\s*:\s*-?[\d.eE+-]+\s*(:\s*[\d.eE+-]+\s*)?$")


class StudyError(SonarmapError, ValueError):
    """A study file is invalid (the message names the file and the key), or a study failed."""


@dataclass(frozen=True, slots=True, kw_only=True)
class StudyRef:
    """One scenario of a study.

    Attributes
    ----------
    label : str
        The scenario as the study file names it (the ``scenario`` column).
    scenario : Scenario
        The parsed scenario (:class:`sonarmap.sim.Scenario`).
    digest : str
        SHA-256 of the scenario file's bytes (of its name when it has no file).
    """

    label: str
    scenario: Any = field(repr=False)
    digest: str


@dataclass(frozen=True, slots=True, kw_only=True)
class Variant:
    """One method with one set of parameters, as the study file gives them.

    Attributes
    ----------
    method : str
    given : mapping
        Parameter keys as typed (unit suffix included) and their values, applied
        over the scenario's own ``[methods.NAME]`` choices.
    """

    method: str
    given: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True, kw_only=True)
class Study:
    """A validated study file.

    Attributes
    ----------
    source : str
        The study file.
    scenarios : tuple of StudyRef
    seeds : tuple of int
    variants : tuple of Variant
        Every (method, parameters) combination, in file order.
    repeats : int
        Builds per variant for the CPU-time median (``compare`` uses 3).
    """

    source: str
    scenarios: tuple[StudyRef, ...]
    seeds: tuple[int, ...]
    variants: tuple[Variant, ...]
    repeats: int = 1

    @property
    def param_columns(self) -> tuple[str, ...]:
        """Parameter columns of the result table, in order of first appearance."""
        seen: dict[str, None] = {}
        for v in self.variants:
            seen.update(dict.fromkeys(v.given))
        return tuple(seen)

    @property
    def columns(self) -> tuple[str, ...]:
        """Every column of the result table."""
        return (*_LEAD, *self.param_columns, *METRIC_COLUMNS, *_TAIL)

    def tasks(self) -> list[Task]:
        """Every task of the study: one per (scenario, seed), all variants."""
        return pending_tasks(self, set())


@dataclass(frozen=True, slots=True, kw_only=True)
class Task:
    """One (scenario, seed) and the variants still to score on its run.

    Attributes
    ----------
    ref : StudyRef
    seed : int
    variants : tuple of Variant
    row_ids : tuple of str
        The ``row_id`` of each variant's row.
    repeats : int
    """

    ref: StudyRef
    seed: int
    variants: tuple[Variant, ...]
    row_ids: tuple[str, ...]
    repeats: int = 1


# ------------------------------------------------------------------ parsing


def load_study(path: str | os.PathLike[str], *, methods: MethodRegistry | None = None) -> Study:
    """Read and validate a study file.

    Parameters
    ----------
    path : str or path
        The TOML file; scenario files it names are relative to its directory.
    methods : MethodRegistry, optional
        Installed methods (loaded when omitted).

    Raises
    ------
    StudyError
        One line naming the file and the key.
    """
    text_path = os.fspath(path)
    try:
        data = tomllib.loads(Path(text_path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise StudyError(f"{text_path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise StudyError(f"{text_path}: cannot read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{text_path}: not valid TOML: {exc}") from None
    return parse_study(data, source=text_path, methods=methods)


def parse_study(
    data: Mapping[str, Any],
    *,
    source: str = "<memory>",
    methods: MethodRegistry | None = None,
    base: str | os.PathLike[str] | None = None,
) -> Study:
    """Validate the parsed contents of a study file (see :func:`load_study`).

    ``base`` is the directory relative scenario paths start from (default: the
    directory of ``source``, or the current directory).
    """
    if methods is None:
        from sonarmap.registry import load_registries

        methods = load_registries().methods

    def fail(key: str, what: str) -> StudyError:
        return StudyError(f"{source}: {key}: {what}")

    for key in data:
        if key not in ("study", "methods"):
            raise fail(key, "unknown key (expected [study] and [methods.NAME] tables)")
    study = data.get("study")
    if not isinstance(study, Mapping):
        raise fail("study", "missing [study] table")
    for key in study:
        if key not in ("scenarios", "seeds", "repeats"):
            raise fail(f"study.{key}", "unknown key (expected scenarios, seeds, repeats)")
    root = Path(base) if base is not None else Path(source).parent if source != "<memory>" else None
    refs = _scenarios(study.get("scenarios"), root, fail)
    seeds = _seeds(study.get("seeds", [0]), fail)
    repeats = study.get("repeats", 1)
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise fail("study.repeats", f"must be an integer >= 1, got {repeats!r}")
    table = data.get("methods")
    if not isinstance(table, Mapping) or not table:
        raise fail("methods", "no methods (add a [methods.NAME] table per method)")
    variants: list[Variant] = []
    for name, params in table.items():
        if name not in methods:
            known = ", ".join(methods.names())
            raise fail(f"methods.{name}", f"no such method; installed: {known}")
        if not isinstance(params, Mapping):
            raise fail(f"methods.{name}", "must be a table of parameters")
        variants += _variants(methods[name], name, params, fail)
    return Study(
        source=source,
        scenarios=tuple(refs),
        seeds=tuple(seeds),
        variants=tuple(variants),
        repeats=repeats,
    )


def _scenarios(
    value: Any, root: Path | None, fail: Callable[[str, str], StudyError]
) -> list[StudyRef]:
    from sonarmap.sim import resolve_scenario

    if value is None:
        raise fail("study.scenarios", "missing (a list of scenario names or files)")
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value:
        raise fail("study.scenarios", "must be a non-empty list of scenario names or files")
    refs: list[StudyRef] = []
    for k, item in enumerate(value):
        key = f"study.scenarios[{k}]"
        if not isinstance(item, str) or not item.strip():
            raise fail(key, f"must be a scenario name or file, got {item!r}")
        target = item
        if item.endswith(".toml") and root is not None and not Path(item).is_absolute():
            target = str(root / item)
        try:
            scenario = resolve_scenario(target)
        except SonarmapError as exc:
            raise fail(key, str(exc)) from None
        digest = _digest_of(scenario)
        for r in refs:
            if r.label == item or r.digest == digest:
                raise fail(key, f"{item!r} is the same scenario as {r.label!r}")
        refs.append(StudyRef(label=item, scenario=scenario, digest=digest))
    return refs


def _digest_of(scenario: Any) -> str:
    try:
        content = Path(scenario.source).read_bytes()
    except OSError:
        content = f"scenario:{scenario.name}".encode()
    return hashlib.sha256(content).hexdigest()


def _seeds(value: Any, fail: Callable[[str, str], StudyError]) -> list[int]:
    key = "study.seeds"
    if isinstance(value, str):
        lo, sep, hi = value.partition(":")
        try:
            a, b = int(lo), int(hi)
        except ValueError:
            raise fail(key, f'expected "lo:hi" (integers, hi excluded), got {value!r}') from None
        if not sep or a < 0 or b <= a:
            raise fail(key, f'expected "lo:hi" with 0 <= lo < hi, got {value!r}')
        return list(range(a, b))
    if isinstance(value, int) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, list) or not value:
        raise fail(key, f'expected "lo:hi" or a non-empty list of integers, got {value!r}')
    for s in value:
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise fail(key, f"seeds must be non-negative integers, got {s!r}")
    if len(set(value)) != len(value):
        raise fail(key, "a seed is listed twice")
    return list(value)


def _values(text_key: str, value: Any, fail: Callable[[str, str], StudyError]) -> list[Any]:
    """The values one parameter takes: a list, a ``"lo:hi[:step]"`` range, or one value."""
    from sonarmap.compare import parse_range

    if isinstance(value, list):
        if not value:
            raise fail(text_key, "an empty list of values")
        return list(value)
    if isinstance(value, str) and _RANGE.match(value):
        try:
            _, values = parse_range(f"v={value}")
        except ConfigError as exc:
            raise fail(text_key, str(exc).replace("v=", "")) from None
        if all("." not in p and "e" not in p.lower() for p in value.split(":")):
            return [int(v) for v in values]  # an integer range stays integer in the table
        return list(values)
    if isinstance(value, Mapping):
        raise fail(text_key, "must be a value, a list of values or a range")
    return [value]


def _variants(
    method: Any, name: str, params: Mapping[str, Any], fail: Callable[[str, str], StudyError]
) -> list[Variant]:
    keys = list(params)
    fields: dict[str, str] = {}
    axes = []
    for key in keys:
        text_key = f"methods.{name}.{key}"
        field_ = parameter_name(method, key)
        if field_ in fields:
            raise fail(text_key, f"sets the same parameter as {fields[field_]!r}")
        fields[field_] = key
        values = _values(text_key, params[key], fail)
        for v in values:
            try:
                configure(method, {key: v})
            except ConfigError as exc:
                raise fail(text_key, str(exc)) from None
        axes.append(values)
    return [
        Variant(method=name, given=dict(zip(keys, combo, strict=True)))
        for combo in itertools.product(*axes)
    ]


# ------------------------------------------------------------------ tasks


def row_id(ref: StudyRef, seed: int, variant: Variant) -> str:
    """Content hash of one row: scenario file, seed, method, parameters, sonarmap version."""
    key = json.dumps(
        [ref.digest, int(seed), variant.method, sorted(variant.given.items()), __version__],
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(key.encode()).hexdigest()[:20]


def pending_tasks(study: Study, done: set[str]) -> list[Task]:
    """Tasks with rows not in ``done`` (a set of ``row_id``); each keeps only its missing rows."""
    tasks = []
    for ref in study.scenarios:
        for seed in study.seeds:
            todo = [(v, rid) for v in study.variants if (rid := row_id(ref, seed, v)) not in done]
            if todo:
                tasks.append(
                    Task(
                        ref=ref,
                        seed=seed,
                        variants=tuple(v for v, _ in todo),
                        row_ids=tuple(r for _, r in todo),
                        repeats=study.repeats,
                    )
                )
    return tasks


@cache
def _methods() -> MethodRegistry:
    from sonarmap.registry import load_registries

    return load_registries().methods


def score_variants(
    run: Any,
    variants: Sequence[Variant],
    *,
    methods: MethodRegistry | Mapping[str, MapMethod],
    seed: int = 0,
    repeats: int = 1,
    arcs: Any | None = None,
    base: Mapping[str, Mapping[str, Any]] | None = None,
    progress: Callable[[Iterable[Variant]], Iterable[Variant]] | None = None,
) -> list[Any]:
    """Build and score every variant on one run: one :class:`~sonarmap.compare.Result` each.

    This is the per-run work of a study task, and all of ``sweep``.

    Parameters
    ----------
    run : Run
    variants : sequence of Variant
    methods : MethodRegistry or mapping
        Where the variants' methods are looked up by name.
    seed : int
        Seed of the method context (ties broken at random).
    repeats : int
        Builds per variant for the CPU-time median.
    arcs : ArcSet, optional
        The run's arcs (computed once from ``run.readings`` when omitted).
    base : mapping, optional
        Per-method parameters each variant's apply over (default ``run.methods``,
        the scenario's choices); a base key for the same field under another
        unit suffix gives way, as in ``sweep``.
    progress : callable, optional
        Wraps the iterable of variants (e.g. ``tqdm``).
    """
    from sonarmap.compare import context_for, score_one
    from sonarmap.metrics import reference_of

    arcs = arcs_from_readings(run.readings) if arcs is None else arcs
    context = context_for(run, seed=seed, arcs=arcs)  # shared structures built once per run
    reference = reference_of(run, shared=context.shared) if run.truth is not None else None
    choices = run.methods if base is None else base
    iterator: Iterable[Variant] = progress(variants) if progress is not None else variants
    results = []
    for v in iterator:
        method = methods[v.method]
        swept = {parameter_name(method, k) for k in v.given}
        given = {
            k: x
            for k, x in choices.get(v.method, {}).items()
            if parameter_name(method, k) not in swept
        }
        given.update(v.given)
        config = configure(method, given)
        results.append(
            score_one(method, config, given, arcs, run, context, reference, repeats=repeats)
        )
    return results


def run_task(task: Task) -> list[dict[str, Any]]:
    """Simulate the task's run once and score its variants: one row per variant.

    The metric values are those of ``compare SCENARIO --seed SEED --json``
    (the method context's seed is the simulation seed, as there).
    """
    from sonarmap.sim import simulate

    run = simulate(task.ref.scenario, seed=task.seed)
    results = score_variants(
        run, task.variants, methods=_methods(), seed=task.seed, repeats=task.repeats
    )
    return [
        {**result_row(task.ref.label, task.seed, v, result), "row_id": rid}
        for v, rid, result in zip(task.variants, task.row_ids, results, strict=True)
    ]


def result_row(scenario: str, seed: int, variant: Variant, result: Any) -> dict[str, Any]:
    """A study's result row (without ``row_id``) for one scored variant.

    Parameters
    ----------
    scenario : str
        The scenario's label (a built-in name or the study file's path).
    seed : int
        The simulation seed.
    variant : Variant
        What was built; its parameters become columns named as typed.
    result : Result
        Its :func:`score_variants` result.

    Returns
    -------
    dict
        ``scenario``, ``seed``, ``method``, the variant's parameters, the
        :data:`METRIC_COLUMNS` and ``params`` (JSON of the parameters in force,
        unit keys as ``compare --json`` gives them).
    """
    j = result.to_json()
    row: dict[str, Any] = {"scenario": scenario, "seed": seed, "method": variant.method}
    row.update(variant.given)
    row.update({k: j[k] for k in METRIC_COLUMNS})
    row["params"] = json.dumps(j["params"], sort_keys=True)
    return row


# ------------------------------------------------------------------ output


def _encode(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _decode(column: str, text: str) -> Any:
    if text == "":
        return None
    if column in ("scenario", "method", "params", "row_id"):
        return text
    if column in ("seed", "n_points"):
        return int(text)
    if column in METRIC_COLUMNS:
        return float(text)
    if text in ("true", "false"):
        return text == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def _decodes(column: str, text: Any) -> bool:
    try:
        _decode(column, text)
    except (TypeError, ValueError):
        return False
    return True


def read_rows(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The rows of a results file (``.csv`` or ``.parquet``), values typed.

    A CSV's last line is dropped when it lacks its newline (a write cut short).

    Raises
    ------
    StudyError
        When the file is not a results table.
    """
    p = Path(path)
    if p.suffix.lower() == ".parquet":
        pq = _pyarrow_parquet()
        try:
            table = pq.read_table(p)
        except Exception as exc:  # pyarrow raises several types for a bad file
            raise StudyError(f"{p}: not a Parquet results table: {exc}") from None
        rows: list[dict[str, Any]] = table.to_pylist()
    else:
        text = p.read_text(encoding="utf-8")
        if text and not text.endswith("\n"):
            text = text[: text.rfind("\n") + 1]
        reader = csv.DictReader(io.StringIO(text))
        rows = []
        for r in reader:
            try:
                rows.append({k: _decode(k, v) for k, v in r.items()})
            except (TypeError, ValueError):
                bad = next(k for k, v in r.items() if not _decodes(k, v))
                raise StudyError(
                    f"{p}:{reader.line_num}: column {bad}: cannot read {r[bad]!r}"
                ) from None
    if rows and not {"row_id", "scenario", "seed", "method"} <= set(rows[0]):
        raise StudyError(f"{p}: not a study results table (no row_id, scenario, seed, method)")
    return rows


def _pyarrow_parquet() -> Any:
    try:
        pq = importlib.import_module("pyarrow.parquet")
    except ImportError:
        raise StudyError(
            "Parquet needs pyarrow: pip install 'sonarmap[dask]' (or write .csv)"
        ) from None
    return pq


class ResultsFile:
    """Where a study's rows go, written so that an interrupted study keeps its finished rows.

    CSV (``.csv``): rows of a finished task are appended in one write and
    flushed; on a re-run the file is read back (a last line cut short is
    dropped), rows not of this study are dropped and the file is rewritten under
    the study's columns (to a temporary file, renamed).

    Parquet (``.parquet``): rows are appended to a CSV journal beside it
    (``NAME.parquet.partial.csv``) as tasks finish; :meth:`close` writes the
    Parquet file from the previous one, the journal and the new rows (to a
    temporary file, renamed) and removes the journal. A re-run after a crash
    reads both.

    A file holding rows but none of this study's is refused (:class:`StudyError`),
    not overwritten.

    Parameters
    ----------
    path : str or path
    study : Study
    """

    def __init__(self, path: str | os.PathLike[str], study: Study) -> None:
        self.path = Path(path)
        suffix = self.path.suffix.lower()
        if suffix not in (".csv", ".parquet"):
            raise StudyError(f"{self.path}: output must end in .csv or .parquet")
        self.parquet = suffix == ".parquet"
        if self.parquet:
            _pyarrow_parquet()
        self.columns = list(study.columns)
        expected = {
            row_id(r, s, v) for r in study.scenarios for s in study.seeds for v in study.variants
        }
        self.journal = self.path.with_name(self.path.name + ".partial.csv")
        old: list[dict[str, Any]] = []
        for src in (self.path, self.journal) if self.parquet else (self.path,):
            if src.exists():
                old += read_rows(src)
        self.kept = [r for r in old if r["row_id"] in expected]
        self.dropped = len(old) - len(self.kept)
        if old and not self.kept:
            raise StudyError(
                f"{self.path}: holds {len(old)} rows of another study (or sonarmap version) and "
                "none of this one; write to another file or remove it"
            )
        self.had_journal = self.parquet and self.journal.exists()
        self.done = {r["row_id"] for r in self.kept}
        self.new: list[dict[str, Any]] = []  # Parquet only: the rows of this run
        self._fh: io.TextIOWrapper | None = None
        self._closed = False

    def _open(self) -> io.TextIOWrapper:
        """Rewrite the kept rows under the study's columns, then append (on the first task)."""
        if self._fh is None:
            target = self.journal if self.parquet else self.path
            _atomic_write(target, self._csv(self.kept, header=True))
            self._fh = target.open("a", encoding="utf-8", newline="")
        return self._fh

    def _csv(self, rows: Iterable[Mapping[str, Any]], *, header: bool) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        if header:
            w.writerow(self.columns)
        for r in rows:
            w.writerow([_encode(r.get(c)) for c in self.columns])
        return buf.getvalue()

    def append(self, rows: Sequence[Mapping[str, Any]]) -> None:
        """Write one finished task's rows (one write, flushed to the OS)."""
        fh = self._open()
        fh.write(self._csv(rows, header=False))
        fh.flush()
        if self.parquet:
            self.new += [dict(r) for r in rows]

    def close(self) -> None:
        """Close the file; for Parquet, write it and remove the journal.

        A run that wrote nothing leaves the output as it was, unless rows the
        study no longer has were dropped (the file is then rewritten without them).
        """
        if self._closed:
            return
        self._closed = True
        if self._fh is None and (self.dropped or self.had_journal):
            self._open()
        if self._fh is None:
            return
        self._fh.close()
        if self.parquet:
            _write_parquet(self.path, self.kept + self.new, self.columns)
            self.journal.unlink(missing_ok=True)


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _write_parquet(path: Path, rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> None:
    pq = _pyarrow_parquet()
    pa: Any = importlib.import_module("pyarrow")
    arrays = {}
    for c in columns:
        values = [r.get(c) for r in rows]
        present = [v for v in values if v is not None]
        if c in ("seed", "n_points"):
            kind = pa.int64()
        elif c in METRIC_COLUMNS:
            kind = pa.float64()
        elif present and all(isinstance(v, bool) for v in present):
            kind = pa.bool_()
        elif present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
            kind = pa.int64()
        elif present and all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in present
        ):
            kind = pa.float64()
        else:
            kind = pa.string()
            values = [None if v is None else _encode(v) for v in values]
        arrays[c] = pa.array(values, type=kind)
    tmp = path.with_name(f".{path.name}.tmp")
    pq.write_table(pa.table(arrays), tmp)
    os.replace(tmp, path)


# ------------------------------------------------------------------ running


def missing_extra() -> str | None:
    """``None`` when the ``dask`` extra is installed, else what to install."""
    for module in ("distributed", "pyarrow"):
        if importlib.util.find_spec(module) is None:
            return "sonarmap study needs the dask extra: pip install 'sonarmap[dask]'"
    return None


@dataclass(frozen=True, slots=True, kw_only=True)
class StudySummary:
    """What a call of :func:`run_study` did.

    Attributes
    ----------
    tasks : int
        Tasks run now.
    skipped_rows : int
        Rows already in the output (not recomputed).
    rows : int
        Rows written now.
    failed : tuple of str
        One line per failed task (``scenario seed N: error``).
    dashboard : str or None
        The Dask dashboard address, when there is one.
    workers : int
    dropped_rows : int
        Rows of the output the study no longer has (an edited scenario file, a removed
        seed or value, another sonarmap version), dropped when it was rewritten.
    """

    tasks: int
    skipped_rows: int
    rows: int
    failed: tuple[str, ...] = ()
    dashboard: str | None = None
    workers: int = 0
    dropped_rows: int = 0


def run_study(
    study: Study,
    output: str | os.PathLike[str],
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    client: Any | None = None,
    progress: bool = True,
    on_start: Callable[[StudySummary], None] | None = None,
) -> StudySummary:
    """Run a study's pending tasks on a Dask cluster, writing rows to ``output`` as they finish.

    Parameters
    ----------
    study : Study
    output : str or path
        ``.csv`` or ``.parquet`` (see :class:`ResultsFile`); rows already there
        (same ``row_id``) are not recomputed.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); its workers
        need sonarmap installed. Default: a ``LocalCluster``.
    workers : int, optional
        Local workers (processes of one thread; default: the CPU count, at most
        the number of tasks). A single local worker runs in this process.
    client : distributed.Client, optional
        Use this client (overrides ``scheduler`` and ``workers``).
    progress : bool
        A tqdm bar on stderr (shown only on a terminal).
    on_start : callable, optional
        Called with a summary of the work before the first task runs (the CLI
        prints the dashboard address there).

    Raises
    ------
    StudyError
        When tasks failed (after every other task finished and was written);
        re-running the study retries only the missing rows.
    """
    missing = missing_extra()
    if missing:
        raise StudyError(missing)
    dd: Any = importlib.import_module("distributed")
    Client, LocalCluster, as_completed = dd.Client, dd.LocalCluster, dd.as_completed

    out = ResultsFile(output, study)
    tasks = pending_tasks(study, out.done)
    n_rows = 0
    failed: list[str] = []
    cluster = None
    own_client = None
    try:
        if not tasks:
            return StudySummary(
                tasks=0, skipped_rows=len(out.done), rows=0, dropped_rows=out.dropped
            )
        if client is None:
            if scheduler:
                own_client = client = Client(scheduler)
            else:
                n = max(1, min(workers or os.cpu_count() or 1, len(tasks)))
                cluster = _local_cluster(
                    LocalCluster,
                    n_workers=n,
                    threads_per_worker=1,
                    processes=n > 1,
                    dashboard_address=":0" if _has_bokeh() else None,
                    silence_logs=logging.CRITICAL,
                )
                own_client = client = Client(cluster)
        dashboard = client.dashboard_link if _has_bokeh() else None
        n_workers = len(client.scheduler_info().get("workers", {}))
        if on_start is not None:
            on_start(
                StudySummary(
                    tasks=len(tasks),
                    skipped_rows=len(out.done),
                    rows=0,
                    dashboard=dashboard,
                    workers=n_workers,
                    dropped_rows=out.dropped,
                )
            )
        # a bounded window of tasks in flight keeps the scheduler's memory flat for 1e5 tasks
        window = max(_MIN_WINDOW, 4 * max(n_workers, 1))
        queue = iter(tasks)
        where: dict[Any, Task] = {}
        first = []
        for task in itertools.islice(queue, window):
            fut = client.submit(run_task, task, pure=False)
            where[fut.key] = task
            first.append(fut)
        pending = as_completed(first)
        bar = _bar(len(tasks), progress)
        try:
            for fut in pending:
                task = where.pop(fut.key)
                try:
                    rows = fut.result()
                except Exception as exc:  # a task's failure must not lose the others
                    failed.append(f"{task.ref.label} seed {task.seed}: {type(exc).__name__}: {exc}")
                else:
                    out.append(rows)
                    n_rows += len(rows)
                fut.release()
                bar.update(1)
                nxt = next(queue, None)
                if nxt is not None:
                    new = client.submit(run_task, nxt, pure=False)
                    where[new.key] = nxt
                    pending.add(new)
        finally:
            bar.close()
        summary = StudySummary(
            tasks=len(tasks),
            skipped_rows=len(out.done),
            rows=n_rows,
            failed=tuple(failed),
            dashboard=dashboard,
            workers=n_workers,
            dropped_rows=out.dropped,
        )
    finally:
        out.close()
        if own_client is not None:
            own_client.close()
        if cluster is not None:
            cluster.close()
    if failed:
        more = f" (and {len(failed) - 1} more)" if len(failed) > 1 else ""
        raise StudyError(
            f"{len(failed)} of {len(tasks)} tasks failed; first: {failed[0]}{more}; "
            f"{n_rows} finished rows are in {out.path}; re-run to retry the rest"
        )
    return summary


def _local_cluster(factory: Any, **options: Any) -> Any:
    """A ``LocalCluster`` whose worker processes keep glibc's own ``malloc`` trim threshold.

    Dask's nanny sets ``MALLOC_TRIM_THRESHOLD_=65536`` in every worker process; a task
    here allocates and frees many grid-sized numpy arrays, and with that setting each
    freed array goes back to the OS and the next one page-faults: measured, 9x the page
    faults and about twice the CPU time per task (0.27 s of system time against 0.03 s).
    The workers' statistical profiler (a stack sample every 10 ms, for the dashboard's
    profile page) is off too: about 5 % of a task's CPU time here.
    """
    dask: Any = importlib.import_module("dask")
    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))
    environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    settings = {
        "distributed.nanny.pre-spawn-environ": environ,
        "distributed.worker.profile.enabled": False,
    }
    with dask.config.set(settings):
        return factory(**options)


@cache
def _has_bokeh() -> bool:
    return importlib.util.find_spec("bokeh") is not None


def _bar(total: int, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(
        total=total,
        desc="study",
        unit="task",
        file=sys.stderr,
        disable=None if enabled else True,
        leave=False,
    )
