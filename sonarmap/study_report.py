"""The report of a study: the paper's findings with confidence, tables across seeds, bands.

:func:`write_report` reads the rows of a study (:func:`sonarmap.study.read_rows`)
and writes a Markdown report beside its figures:

- for each of the paper's findings F1-F11 (:data:`sonarmap.findings.FINDINGS`,
  then :data:`~sonarmap.findings.FURTHER_FINDINGS`) the study ran every map of
  on some seed, in how many such seeds it holds and the 95 % Wilson score
  interval of that proportion;
- the paper's tables (:data:`sonarmap.findings.PAPER_TABLES`) beside the mean ±
  sample standard deviation across seeds of the matching rows;
- every (scenario, method, parameters) group's mean ± std;
- per method and swept parameter, MAE and CDR_O against the parameter, the
  mean with a ±1 std band across seeds (matplotlib).
"""

from __future__ import annotations

import json
import math
import os
import statistics
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from sonarmap.errors import SonarmapError
from sonarmap.findings import (
    FINDINGS,
    FURTHER_FINDINGS,
    PAPER_TABLES,
    SCENARIOS,
    Entry,
    RunScores,
    wilson,
)
from sonarmap.registry import MethodRegistry

__all__ = ["finding_counts", "mean_std", "paper_tables", "write_report"]

_FIXED = {"scenario", "seed", "method", "params", "row_id"}
_METRICS = ("mae_m", "cdr_o", "cdr_f", "cdr_e", "cpu_s", "n_points")


def mean_std(values: Sequence[float | None]) -> tuple[float, float, int]:
    """Mean, sample standard deviation (0 for one value) and count of the finite values.

    >>> mean_std([1.0, 3.0, float("nan")])
    (2.0, 1.4142135623730951, 2)
    """
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    if not v:
        return (math.nan, math.nan, 0)
    return (statistics.fmean(v), statistics.stdev(v) if len(v) > 1 else 0.0, len(v))


def _param_columns(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    seen: dict[str, None] = {}
    for r in rows:
        seen.update(dict.fromkeys(k for k in r if k not in _FIXED and k not in _METRICS))
    return list(seen)


def _scenario_info(label: str) -> tuple[str, Mapping[str, Mapping[str, Any]]]:
    """The scenario's name and its ``[methods.NAME]`` choices (label itself if unresolvable)."""
    from sonarmap.sim import resolve_scenario

    try:
        sc = resolve_scenario(label)
    except (SonarmapError, OSError):
        return label, {}
    return sc.name, sc.methods


def _views(
    rows: Sequence[Mapping[str, Any]], methods: MethodRegistry
) -> dict[tuple[str, int], RunScores]:
    info: dict[str, tuple[str, Mapping[str, Mapping[str, Any]]]] = {}
    grouped: dict[tuple[str, int], list[Entry]] = {}
    for r in rows:
        grouped.setdefault((r["scenario"], int(r["seed"])), []).append(Entry.from_row(r))
    out = {}
    for (label, seed), entries in grouped.items():
        if label not in info:
            info[label] = _scenario_info(label)
        name, defaults = info[label]
        out[(label, seed)] = RunScores(
            scenario=name, entries=entries, methods=methods, defaults=defaults
        )
    return out


def _per_seed(views: Mapping[tuple[str, int], RunScores]) -> dict[int, dict[str, RunScores]]:
    """Each seed's runs of the paper's replicas by name; two labels naming one are an error."""
    out: dict[int, dict[str, RunScores]] = {}
    label_of: dict[str, str] = {}
    for (label, seed), view in sorted(views.items(), key=lambda kv: kv[0][1]):
        if view.scenario not in SCENARIOS:
            continue
        other = label_of.setdefault(view.scenario, label)
        if other != label:
            raise SonarmapError(
                f"scenarios {other!r} and {label!r} are both named {view.scenario!r}: the "
                "findings need one run of each replica per seed"
            )
        out.setdefault(seed, {})[view.scenario] = view
    return out


def finding_counts(
    rows: Sequence[Mapping[str, Any]], methods: MethodRegistry
) -> list[dict[str, Any]]:
    """Per finding the study can check: seeds where it holds, seeds checked, interval.

    A finding is checked on a seed when the study ran, on that seed, every map it
    needs (:attr:`~sonarmap.findings.Finding.needs`). Each item has ``key``,
    ``text``, ``holds``, ``n``, ``low``, ``high`` (95 % Wilson interval of
    ``holds / n``) and ``failing`` (the seeds where it does not hold), for
    :data:`~sonarmap.findings.FINDINGS` then
    :data:`~sonarmap.findings.FURTHER_FINDINGS`.
    """
    seeds = _per_seed(_views(rows, methods))
    out = []
    for finding in (*FINDINGS, *FURTHER_FINDINGS):
        checks = [
            (seed, check.holds)
            for seed, scores in sorted(seeds.items())
            if (check := finding.check(scores)) is not None
        ]
        if not checks:
            continue
        k = sum(1 for _, h in checks if h)
        lo, hi = wilson(k, len(checks))
        out.append(
            {
                "key": finding.key,
                "text": finding.text,
                "holds": k,
                "n": len(checks),
                "low": lo,
                "high": hi,
                "failing": [s for s, h in checks if not h],
            }
        )
    return out


def _fmt(metric: str, m: float, s: float) -> str:
    if not math.isfinite(m):
        return "–"
    if metric == "mae_m":
        return f"{m * 100:.2f} ± {s * 100:.2f}"
    if metric == "cpu_s":
        return f"{m:.4f} ± {s:.4f}"
    if metric == "n_points":
        return f"{m:.0f} ± {s:.0f}"
    return f"{m:.3f} ± {s:.3f}"


def _paper(metric: str, v: float | None) -> str:
    if v is None:
        return ""
    return f"{v * 100:.2f}" if metric == "mae_m" else f"{v:.3f}"


def _label(method: str, params: Mapping[str, Any]) -> str:
    if not params:
        return method
    return f"{method} ({', '.join(f'{k}={v}' for k, v in params.items())})"


def paper_tables(rows: Sequence[Mapping[str, Any]], methods: MethodRegistry) -> list[str]:
    """Markdown lines: each paper table the rows cover, paper beside mean ± std across seeds."""
    views = _views(rows, methods)
    out: list[str] = []
    for table in PAPER_TABLES:
        runs = [v for v in views.values() if v.scenario == table.scenario]
        if not runs:
            continue
        body = []
        for prow in table.rows:
            found = [e for v in runs if (e := v.get(prow.method, prow.params)) is not None]
            if not found:
                continue
            cells = [_label(prow.method, prow.params), str(len(found))]
            for metric in ("mae_m", "cdr_o", "cdr_f", "cdr_e", "cpu_s"):
                if metric == "cpu_s" and metric not in prow.paper:
                    continue
                m, s, _ = mean_std([getattr(e, metric) for e in found])
                cells += [_paper(metric, prow.paper.get(metric)), _fmt(metric, m, s)]
            body.append("| " + " | ".join(cells) + " |")
        if not body:
            continue
        cpu = "cpu_s" in table.rows[0].paper
        head = "| method | seeds | paper MAE (cm) | ours | paper CDR_O | ours | paper CDR_F | ours "
        head += "| paper CDR_E | ours |" + (" paper t_CPU (s) | ours |" if cpu else "")
        n_cols = 12 if cpu else 10
        out += [f"### {table.title}", "", head, "|" + "---|" * n_cols, *body, ""]
    return out


def _groups(
    rows: Sequence[Mapping[str, Any]], params: Sequence[str]
) -> dict[tuple[Any, ...], list[Mapping[str, Any]]]:
    groups: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for r in rows:
        key = (r["scenario"], r["method"], *(json.dumps(r.get(p)) for p in params))
        groups.setdefault(key, []).append(r)
    return groups


def _plots(
    rows: Sequence[Mapping[str, Any]], params: Sequence[str], figures: Path, rel: str
) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    out: list[str] = []
    by_method: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for r in rows:
        by_method.setdefault((r["scenario"], r["method"]), []).append(r)
    for (scen, method), mrows in by_method.items():
        for p in params:
            xs = sorted(
                {
                    r[p]
                    for r in mrows
                    if isinstance(r.get(p), int | float) and not isinstance(r.get(p), bool)
                }
            )
            if len(xs) < 2:
                continue
            others = [q for q in params if q != p]
            lines: dict[str, dict[float, list[Mapping[str, Any]]]] = {}
            for r in mrows:
                if r.get(p) not in xs:
                    continue
                tag = ", ".join(f"{q}={r[q]}" for q in others if r.get(q) is not None)
                lines.setdefault(tag, {}).setdefault(r[p], []).append(r)
            fig, axes = plt.subplots(1, 2, figsize=(9, 3.4), constrained_layout=True)
            for tag, pts in lines.items():
                x = np.array(sorted(pts))
                for ax, metric, scale in ((axes[0], "mae_m", 100.0), (axes[1], "cdr_o", 1.0)):
                    stats = [mean_std([q[metric] for q in pts[v]]) for v in x]
                    m = np.array([s[0] for s in stats]) * scale
                    sd = np.array([s[1] for s in stats]) * scale
                    (line,) = ax.plot(x, m, marker="o", ms=3, label=tag or method)
                    ax.fill_between(x, m - sd, m + sd, alpha=0.25, color=line.get_color())
            axes[0].set_ylabel("MAE (cm)")
            axes[1].set_ylabel("CDR_O")
            for ax in axes:
                ax.set_xlabel(p)
                ax.grid(alpha=0.3)
            if len(lines) > 1 or next(iter(lines)):
                axes[1].legend(fontsize=7)
            n_seeds = len({r["seed"] for r in mrows})
            fig.suptitle(f"{method} on {scen}: mean ± 1 std over {n_seeds} seeds", fontsize=10)
            name = f"{_slug(scen)}-{method}-{_slug(p)}.png"
            fig.savefig(figures / name, dpi=110)
            plt.close(fig)
            out += [f"![{method} {p} on {scen}]({rel}/{name})", ""]
    return out


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in Path(text).stem or text)


def write_report(
    rows: Sequence[Mapping[str, Any]],
    path: str | os.PathLike[str],
    *,
    methods: MethodRegistry,
    source: str = "",
) -> Path:
    """Write the Markdown report of a study's rows to ``path`` (figures in ``PATH-figures/``).

    Returns the report's path. The report is written to a temporary file and renamed.
    """
    target = Path(path)
    figures = target.with_name(target.stem + "-figures")
    params = _param_columns(rows)
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    seeds = sorted({int(r["seed"]) for r in rows})
    lines = [
        "# Study report",
        "",
        f"{len(rows)} rows{f' from `{source}`' if source else ''}: "
        f"{len(scenarios)} scenarios ({', '.join(scenarios)}), {len(seeds)} seeds, "
        f"methods {', '.join(dict.fromkeys(r['method'] for r in rows))}.",
        "Means ± sample standard deviations are across seeds; MAE in cm, CPU time in s.",
        "",
        "## The paper's findings, per seed",
        "",
    ]
    counts = finding_counts(rows, methods)
    if counts:
        lines += [
            "F1–F11 are the paper's findings as docs/reproduction.md checks them, each on one",
            "seed's runs of the three replicas; S1–S2 are two more statements of its tables.",
            "The 95 % interval is the Wilson score interval of the proportion of seeds.",
            "",
            "| # | finding | holds in | 95 % interval | seeds where not |",
            "|---|---|---|---|---|",
        ]
        for c in counts:
            failing = ", ".join(map(str, c["failing"][:8])) + (
                " …" if len(c["failing"]) > 8 else ""
            )
            lines.append(
                f"| {c['key']} | {c['text']} | {c['holds']} / {c['n']} "
                f"| {c['low']:.2f}–{c['high']:.2f} | {failing or '–'} |"
            )
        lines.append("")
    else:
        lines += [
            "No finding applies: each needs, on one seed, the paper's replicas (curved-surface,",
            "room, room-cylinder) with the maps it reads (docs/studies/paper.toml has them all).",
            "",
        ]
    tables = paper_tables(rows, methods)
    if tables:
        lines += ["## The paper's tables, across seeds", "", *tables]
    lines += ["## Every variant", ""]
    head = ["scenario", "method", *params, "seeds", "MAE (cm)", "CDR_O", "CDR_F", "CDR_E"]
    lines += ["| " + " | ".join(head) + " | t_CPU (s) | points |", "|" + "---|" * (len(head) + 2)]
    for key, grp in _groups(rows, params).items():
        cells = [str(key[0]), str(key[1])]
        cells += ["" if grp[0].get(p) is None else str(grp[0].get(p)) for p in params]
        cells.append(str(len(grp)))
        for metric in _METRICS:
            m, s, _ = mean_std([r.get(metric) for r in grp])
            cells.append(_fmt(metric, m, s))
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    plots = []
    if params:
        figures.mkdir(parents=True, exist_ok=True)
        plots = _plots(rows, params, figures, figures.name)
    if plots:
        lines += ["## Metrics against parameters", "", *plots]
    tmp = target.with_name(f".{target.name}.tmp")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    os.replace(tmp, target)
    return target
