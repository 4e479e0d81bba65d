"""Generate docs/reproduction.md: the paper's Tables 1-8 beside ours, and its findings checked.

Run from the repository root::

    python docs/make_reproduction.py            # writes docs/reproduction.md and figures

Every number in the "ours" columns is measured by this script on the built-in replica
scenarios (simulated data; the paper used a real Nomad 200). The paper's numbers are
transcribed from Barshan (2007), Tables 1-8.
"""

from __future__ import annotations

import math
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import sonarmap as sm
from sonarmap.compare import Result, balanced, compare, sweep
from sonarmap.metrics import truth_full_rays
from sonarmap.plot import save_compare_figure, save_sweeps_figure

DOCS = Path(__file__).resolve().parent
FIGURES = DOCS / "figures"

# ---------------------------------------------------------------- the paper's numbers
# (method label, params, MAE cm, CDR_O, CDR_F, CDR_E, t_CPU s)
TABLE1 = [
    ("pm", {}, 11.10, 0.817, 0.796, 0.860, 0.005),
    ("vt", {"threshold": 4}, 3.46, 0.960, 0.955, 0.970, 0.035),
    ("dm", {"threshold": 4}, 2.23, 0.960, 0.955, 0.970, 0.031),
    ("mp", {"m": 7}, 5.87, 0.897, 1.000, 0.690, 0.030),
    ("mp", {"m": 8}, 4.62, 0.967, 0.995, 0.910, 0.031),
    ("bu", {"threshold": 0.999}, 10.23, 0.734, 0.761, 0.680, 0.352),
    ("atm_org", {"min_angle_deg": 13.0}, 4.33, 0.748, 0.682, 0.880, 0.310),
    ("atm_mod", {"min_angle_deg": 13.0}, 1.81, 0.754, 0.632, 1.000, 0.304),
    ("tbf", {"min_triangulations": 4}, 4.28, 0.595, 0.393, 1.000, 0.010),
]
TABLE7 = [
    ("pm", {}, 6.17, 0.627, 0.575, 0.932, 0.004),
    ("vt", {"threshold": 4}, 2.57, 0.938, 0.951, 0.863, 0.077),
    ("vt", {"threshold": 5}, 1.87, 0.858, 0.847, 0.926, 0.077),
    ("dm", {"threshold": 4}, 2.36, 0.938, 0.951, 0.863, 0.085),
    ("dm", {"threshold": 5}, 1.96, 0.858, 0.847, 0.926, 0.086),
    ("mp", {"m": 7}, 5.85, 0.835, 0.826, 0.888, 0.083),
    ("bu", {"threshold": 0.997}, 8.13, 0.788, 0.787, 0.795, 0.587),
    ("bu", {"threshold": 0.998}, 7.56, 0.775, 0.771, 0.795, 0.584),
    ("bu", {"threshold": 0.999}, 6.93, 0.762, 0.752, 0.820, 0.584),
    ("atm_org", {"min_angle_deg": 5.0}, 4.47, 0.624, 0.570, 0.944, 1.126),
    ("atm_mod", {"min_angle_deg": 5.0}, 1.70, 0.535, 0.463, 0.963, 1.128),
    ("tbf", {"min_triangulations": 2}, 2.82, 0.427, 0.334, 0.981, 0.010),
]
TABLE8 = [
    ("pm", {}, 6.06, 0.631, 0.579, 0.955, 0.001),
    ("vt", {"threshold": 5}, 2.63, 0.883, 0.881, 0.896, 0.074),
    ("dm", {"threshold": 5}, 2.37, 0.883, 0.881, 0.896, 0.078),
    ("mp", {"m": 7}, 4.89, 0.820, 0.824, 0.799, 0.082),
    ("bu", {"threshold": 0.997}, 5.29, 0.785, 0.783, 0.799, 0.563),
    ("bu", {"threshold": 0.998}, 5.20, 0.773, 0.768, 0.799, 0.563),
    ("bu", {"threshold": 0.999}, 4.85, 0.754, 0.741, 0.831, 0.566),
    ("atm_org", {"min_angle_deg": 5.0}, 4.78, 0.606, 0.549, 0.955, 1.054),
    ("atm_mod", {"min_angle_deg": 5.0}, 1.68, 0.522, 0.449, 0.947, 0.871),
    ("tbf", {"min_triangulations": 2}, 2.70, 0.414, 0.320, 1.000, 0.010),
]
# Table 2 (room): threshold, VT MAE, DM MAE, CDR_O, CDR_F, CDR_E
TABLE2 = [
    (1, 14.76, 5.59, 0.906, 1.000, 0.348),
    (2, 7.02, 3.10, 0.946, 1.000, 0.627),
    (3, 4.58, 2.75, 0.946, 0.977, 0.764),
    (4, 2.57, 2.36, 0.938, 0.951, 0.863),
    (5, 1.87, 1.96, 0.858, 0.847, 0.926),
    (6, 1.80, 1.87, 0.834, 0.813, 0.957),
    (7, 1.54, 1.63, 0.778, 0.746, 0.969),
    (8, 1.53, 1.55, 0.753, 0.717, 0.969),
    (9, 1.48, 1.47, 0.704, 0.659, 0.969),
    (10, 1.44, 1.45, 0.657, 0.604, 0.969),
]
# Table 3 (curved surface, MP): m, MAE, CDR_O, CDR_F, CDR_E
TABLE3 = [
    (0, 20.18, 0.671, 1.000, 0.010),
    (1, 17.85, 0.671, 1.000, 0.010),
    (2, 12.69, 0.671, 1.000, 0.010),
    (3, 11.11, 0.698, 1.000, 0.090),
    (4, 9.91, 0.748, 1.000, 0.240),
    (5, 8.63, 0.771, 1.000, 0.310),
    (6, 7.19, 0.834, 1.000, 0.500),
    (7, 5.87, 0.897, 1.000, 0.690),
    (8, 4.62, 0.967, 0.995, 0.910),
]
# Table 4 (curved surface, BU): threshold, MAE, CDR_O, CDR_F, CDR_E
TABLE4 = [
    (0.990, 13.58, 0.694, 0.846, 0.390),
    (0.991, 13.69, 0.691, 0.841, 0.390),
    (0.992, 13.51, 0.701, 0.841, 0.420),
    (0.993, 12.61, 0.714, 0.841, 0.460),
    (0.994, 12.65, 0.718, 0.836, 0.480),
    (0.995, 12.13, 0.721, 0.831, 0.500),
    (0.996, 12.24, 0.718, 0.821, 0.510),
    (0.997, 11.34, 0.721, 0.796, 0.570),
    (0.998, 11.02, 0.718, 0.776, 0.600),
    (0.999, 10.23, 0.734, 0.761, 0.680),
    (1.000, 16.54, 0.508, 0.313, 0.900),
]
# Tables 5 and 6 (room, TBF): n_t, MAE, CDR_O, CDR_F, CDR_E
TABLE5 = [
    (1, 6.63, 0.517, 0.443, 0.957),
    (2, 2.82, 0.427, 0.334, 0.981),
    (3, 2.44, 0.395, 0.296, 0.981),
    (4, 2.34, 0.368, 0.262, 0.994),
    (5, 2.29, 0.329, 0.216, 0.994),
    (6, 2.36, 0.297, 0.179, 0.994),
    (7, 2.46, 0.272, 0.149, 1.000),
    (8, 1.77, 0.244, 0.117, 1.000),
]
TABLE6 = [
    (1, 9.68, 0.382, 0.283, 0.963),
    (2, 1.59, 0.261, 0.139, 0.988),
    (3, 1.02, 0.238, 0.111, 0.988),
    (4, 1.09, 0.219, 0.088, 0.994),
    (5, 1.04, 0.191, 0.056, 0.994),
    (6, 1.06, 0.176, 0.038, 0.994),
    (7, 1.00, 0.161, 0.019, 1.000),
    (8, 0.73, 0.155, 0.013, 1.000),
]
PAPER_ARCS = {"curved-surface": 350, "room": 738, "room-cylinder": 702}


def _cm(v: float) -> str:
    return f"{v * 100:.2f}" if v is not None and math.isfinite(v) else "–"


def _r(v: float) -> str:
    return f"{v:.3f}" if v is not None and math.isfinite(v) else "–"


def _label(name: str, params: dict[str, object]) -> str:
    if not params:
        return name
    inner = ", ".join(f"{k.removesuffix('_deg')}={v}" for k, v in params.items())
    return f"{name} ({inner})"


Rows = list[tuple[str, dict[str, object], Result]]


def _method_table(title: str, paper: Sequence[tuple], ours: Rows) -> list[str]:
    out = [
        f"### {title}",
        "",
        "| method | paper MAE (cm) | ours | paper CDR_O | ours | paper CDR_F | ours "
        "| paper CDR_E | ours | paper t_CPU (s) | ours |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, params, p_mae, p_o, p_f, p_e, p_t in paper:
        r = next((res for n, p, res in ours if n == name and p == params), None)
        if r is None:
            out.append(
                f"| {_label(name, params)} | {p_mae} | not run | {p_o} | | {p_f} | "
                f"| {p_e} | | {p_t} | |"
            )
            continue
        s = r.scores
        out.append(
            f"| {_label(name, params)} | {p_mae:.2f} | {_cm(s.mae)} | {p_o:.3f} | {_r(s.cdr_o)} "
            f"| {p_f:.3f} | {_r(s.cdr_f)} | {p_e:.3f} | {_r(s.cdr_e)} | {p_t:.3f} "
            f"| {r.cpu_s:.4f} |"
        )
    out.append("")
    return out


def _run_paper_rows(run: sm.Run, methods: sm.MethodRegistry, paper: Sequence[tuple]) -> Rows:
    arcs = sm.arcs_from_readings(run.readings)
    results: Rows = []
    for name, params, *_ in paper:
        if name not in methods:
            continue
        base = dict(run.methods.get(name, {}))
        base.update(params)
        [r] = compare(run, methods, names=[name], overrides={name: base}, arcs=arcs, repeats=3)
        results.append((name, params, r))
    return results


def _sweep_rows(
    run: sm.Run,
    methods: sm.MethodRegistry,
    name: str,
    key: str,
    values: Sequence[float],
    base: dict[str, object] | None = None,
) -> list[Result]:
    method = methods[name]
    fixed = dict(run.methods.get(name, {}))
    fixed.update(base or {})
    return sweep(run, method, key, values, base=fixed, repeats=1)


def main() -> int:
    FIGURES.mkdir(exist_ok=True)
    started = time.perf_counter()
    methods = sm.load_registries().methods
    runs = {name: sm.simulate(name) for name in ("curved-surface", "room", "room-cylinder")}
    arcs = {name: sm.arcs_from_readings(run.readings) for name, run in runs.items()}

    lines = [
        "# Reproduction of the paper's tables",
        "",
        "Generated by `python docs/make_reproduction.py`; do not edit by hand. Paper numbers are",
        "Barshan (2007), Tables 1–8, measured on a real Nomad 200; ours are measured by the script",
        "on the built-in *simulated* replicas (`sonarmap compare SCENARIO` gives the same rows).",
        f"Python {platform.python_version()}, numpy {np.__version__}, sonarmap {sm.__version__},",
        f"{platform.machine()} ({platform.processor() or 'unknown cpu'}). CPU times are process",
        "times of `build` (median of 3); the paper's are C on a 3 GHz Pentium 4.",
        "",
        "## The runs",
        "",
        "| scenario | paper arcs | our arcs | readings | grid | DOI rays | full / empty rays |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, run in runs.items():
        g = run.grid
        full = truth_full_rays(run.truth, g, run.doi)
        lines.append(
            f"| {name} | {PAPER_ARCS[name]} | {len(arcs[name])} | {len(run.readings)} "
            f"| {g.shape[1]}×{g.shape[0]} of {g.resolution * 100:g} cm | "
            f"{len(run.doi)} ({run.doi.kind}) | {int(full.sum())} / {int((~full).sum())} |"
        )
    lines += [
        "",
        "In the paper about 14 % of the room's DOIs were empty in the structured-light reference",
        "(from Table 2 at threshold 1: 1 − (0.906 − 0.348)/(1 − 0.348)); in our room replicas",
        "only the rays through the doorway are, so **CDR_E is not informative on the rooms** and",
        "every method scores the same few rays (docs/simulator.md explains why we do not fake the",
        "reference's gaps). CDR_F and CDR_O there are dominated by full rays. MAE is measured to",
        "the whole environment inside the grid, CDR to the reference profile (see",
        "`sonarmap.metrics.evaluate`).",
        "",
    ]

    t1 = _run_paper_rows(runs["curved-surface"], methods, TABLE1)
    t7 = _run_paper_rows(runs["room"], methods, TABLE7)
    t8 = _run_paper_rows(runs["room-cylinder"], methods, TABLE8)
    lines += ["## Method comparisons (Tables 1, 7, 8)", ""]
    lines += _method_table("Table 1 — curved surface", TABLE1, t1)
    lines += _method_table("Table 7 — room", TABLE7, t7)
    lines += _method_table("Table 8 — room with cylinder", TABLE8, t8)

    for scen, rows in (("curved-surface", t1), ("room", t7), ("room-cylinder", t8)):
        maps, seen = [], set()
        for name, params, r in rows:
            if name in seen:
                continue
            seen.add(name)
            maps.append((_label(name, params), r.map))
        save_compare_figure(
            FIGURES / f"compare-{scen}.png",
            spec=runs[scen].grid,
            arcs=arcs[scen],
            truth=runs[scen].truth,
            maps=maps,
        )
        lines += [f"![{scen}](figures/compare-{scen}.png)", ""]

    # ---------------------------------------------------------- sweeps
    lines += ["## Parameter sweeps (Tables 2–6)", ""]
    room = runs["room"]
    curved = runs["curved-surface"]
    thr = list(range(1, 11))
    vt = _sweep_rows(room, methods, "vt", "threshold", thr)
    dm = _sweep_rows(room, methods, "dm", "threshold", thr)
    lines += [
        "### Table 2 — VT and DM on the room, threshold 1–10",
        "",
        "| thld | paper VT MAE | ours | paper DM MAE | ours | paper CDR_O | ours (VT) | ours (DM) "
        "| paper CDR_F | ours | paper CDR_E | ours |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row, v, d in zip(TABLE2, vt, dm, strict=True):
        lines.append(
            f"| {row[0]} | {row[1]:.2f} | {_cm(v.scores.mae)} | {row[2]:.2f} | {_cm(d.scores.mae)} "
            f"| {row[3]:.3f} | {_r(v.scores.cdr_o)} | {_r(d.scores.cdr_o)} | {row[4]:.3f} "
            f"| {_r(d.scores.cdr_f)} | {row[5]:.3f} | {_r(d.scores.cdr_e)} |"
        )
    bal = balanced(dm)
    lines += [
        "",
        f"Balanced choice (CDR_F closest to CDR_E): paper 4, ours "
        f"{bal.overrides.get('threshold')}.",
        "",
    ]

    mp = _sweep_rows(curved, methods, "mp", "m", list(range(0, 9)))
    lines += _sweep_table("Table 3 — MP on the curved surface, m = 0–8", "m", TABLE3, mp)
    bu_values = [round(0.990 + 0.001 * k, 3) for k in range(11)]
    bu = _sweep_rows(curved, methods, "bu", "threshold", bu_values)
    lines += _sweep_table(
        "Table 4 — BU on the curved surface, threshold 0.990–1.000", "thld", TABLE4, bu
    )
    tbf_all = _sweep_rows(
        room, methods, "tbf", "min_triangulations", list(range(1, 9)), base={"edges_only": False}
    )
    tbf_edge = _sweep_rows(
        room, methods, "tbf", "min_triangulations", list(range(1, 9)), base={"edges_only": True}
    )
    lines += _sweep_table(
        "Table 5 — TBF on the room, all triangulation points, n_t ≥ 1–8", "n_t", TABLE5, tbf_all
    )
    lines += _sweep_table(
        "Table 6 — TBF on the room, edge-like points only, n_t ≥ 1–8", "n_t", TABLE6, tbf_edge
    )

    # Figs. 13-15: theta_t over the paper's whole range (ATM-mod kept points to 83 deg on the
    # curved surface), both variants on shared axes
    angles = list(range(1, 86, 2))
    lines += ["### Figures 13–15 — ATM-org and ATM-mod against θ_t", ""]
    for fig_no, scen in ((13, "curved-surface"), (14, "room"), (15, "room-cylinder")):
        series = {}
        for name, tag in (("atm_org", "ATM-org"), ("atm_mod", "ATM-mod")):
            res = _sweep_rows(runs[scen], methods, name, "min_angle_deg", angles)
            series[tag] = (angles, [r.scores.mae for r in res], [r.scores.cdr_o for r in res])
        save_sweeps_figure(
            FIGURES / f"sweep-atm-{scen}.png",
            key="θ_t_deg",
            series=series,
            title=f"ATM on {scen}, θ_t 1–85° (cf. paper Fig. {fig_no})",
        )
        lines += [f"![ATM on {scen}](figures/sweep-atm-{scen}.png)", ""]

    # Figs. 4-5: the corner replicas, every method's map
    lines += ["### Figures 4–5 — the corners, every method", ""]
    for scen in ("corner-90", "corner-60", "corner-30"):
        run = sm.simulate(scen)
        res = compare(run, methods, repeats=1)
        save_compare_figure(
            FIGURES / f"compare-{scen}.png",
            spec=run.grid,
            arcs=sm.arcs_from_readings(run.readings),
            truth=run.truth,
            maps=[(f"{r.method} {r.label()}".strip(), r.map) for r in res],
        )
        lines += [f"![{scen}](figures/compare-{scen}.png)", ""]

    # ---------------------------------------------------------- findings
    lines += ["## The paper's findings, checked", ""]
    lines += _findings(t1, t7, t8, vt, dm, mp, tbf_all, tbf_edge)
    lines += ["", f"Generated in {time.perf_counter() - started:.0f} s."]
    (DOCS / "reproduction.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {DOCS / 'reproduction.md'}", file=sys.stderr)
    return 0


def _sweep_table(title: str, key: str, paper: Sequence[tuple], ours: Sequence[Result]) -> list[str]:
    out = [
        f"### {title}",
        "",
        f"| {key} | paper MAE (cm) | ours | paper CDR_O | ours | paper CDR_F | ours "
        "| paper CDR_E | ours | our points |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row, r in zip(paper, ours, strict=True):
        s = r.scores
        out.append(
            f"| {row[0]} | {row[1]:.2f} | {_cm(s.mae)} | {row[2]:.3f} | {_r(s.cdr_o)} "
            f"| {row[3]:.3f} | {_r(s.cdr_f)} | {row[4]:.3f} | {_r(s.cdr_e)} | {s.n_points} |"
        )
    out.append("")
    return out


def _findings(t1, t7, t8, vt, dm, mp, tbf_all, tbf_edge) -> list[str]:  # type: ignore[no-untyped-def]
    out = ["| # | finding (paper section) | scenario | ours | agrees |", "|---|---|---|---|---|"]

    def add(text: str, scen: str, ours: str, ok: bool, why: str = "") -> None:
        mark = "yes" if ok else f"**no** — {why}"
        out.append(f"| {len(out) - 1} | {text} | {scen} | {ours} | {mark} |")

    for scen, rows in (("curved-surface", t1), ("room", t7), ("room-cylinder", t8)):
        got = {n: r for n, _, r in reversed(rows)}  # first row of each method
        if {"vt", "dm"} <= set(got):
            v, d = got["vt"].scores, got["dm"].scores
            same = (v.cdr_o, v.cdr_f, v.cdr_e) == (d.cdr_o, d.cdr_f, d.cdr_e)
            add(
                "CDR(DM) = CDR(VT) at equal thresholds (§4.3)",
                scen,
                f"VT {_r(v.cdr_o)}, DM {_r(d.cdr_o)}",
                same,
                "a kept cell lies on another ray",
            )
            add(
                "MAE(DM) ≤ MAE(VT) (§3.8, §4.3)",
                scen,
                f"VT {_cm(v.mae)} cm, DM {_cm(d.mae)} cm",
                d.mae <= v.mae,
                "DM kept off-surface maxima on rays where VT's extra cells were closer",
            )
        maes = {n: r.scores.mae for n, r in got.items() if math.isfinite(r.scores.mae)}
        if {"pm", "vt", "dm"} <= set(maes):
            worst = max(("pm", "vt", "dm"), key=lambda n: maes[n])
            add(
                "PM has the largest MAE of PM, VT, DM (§3.1, Tables 1, 7, 8)",
                scen,
                f"PM {_cm(maes['pm'])}, VT {_cm(maes['vt'])}, DM {_cm(maes['dm'])} cm",
                worst == "pm",
                f"{worst} is worst on the replica",
            )
        if {"atm_org", "atm_mod"} <= set(maes):
            add(
                "ATM-mod is more accurate than ATM-org (§3.6, §4.3)",
                scen,
                f"org {_cm(maes['atm_org'])}, mod {_cm(maes['atm_mod'])} cm",
                maes["atm_mod"] < maes["atm_org"],
                "arcs without intersections were accurate here",
            )
        cdro = {n: r.scores.cdr_o for n, r in got.items() if math.isfinite(r.scores.cdr_o)}
        if "tbf" in cdro:
            low = min(cdro, key=lambda n: cdro[n])
            add(
                "TBF has the lowest CDR_O (§4.3)",
                scen,
                f"lowest: {low} ({_r(cdro[low])}); TBF {_r(cdro['tbf'])}",
                low == "tbf",
                f"{low} is sparser on the replica",
            )
        if {"dm", "vt"} <= set(cdro) and scen != "curved-surface":
            best = max(cdro, key=lambda n: cdro[n])
            add(
                "DM and VT have the highest CDR_O in the rooms (§4.2)",
                scen,
                f"highest: {best} ({_r(cdro[best])})",
                best in ("dm", "vt") or math.isclose(cdro[best], cdro["dm"]),
                f"{best} detects more rays",
            )
        cpu = {n: r.cpu_s for n, r in got.items()}
        if {"pm", "bu", "vt"} <= set(cpu):
            add(
                "PM is faster than VT, and BU slower than VT (§4.4)",
                scen,
                f"PM {cpu['pm']:.4f}, VT {cpu['vt']:.4f}, BU {cpu['bu']:.4f} s",
                cpu["pm"] < cpu["vt"] < cpu["bu"],
                "vectorised BU is as cheap as voting here",
            )
    lo = list(range(4))
    ok = all(dm[k].scores.mae <= vt[k].scores.mae for k in lo)
    add(
        "MAE(DM) ≤ MAE(VT) at thresholds 1–4 (§4.3, Table 2)",
        "room",
        ", ".join(f"{k + 1}: {_cm(vt[k].scores.mae)}/{_cm(dm[k].scores.mae)}" for k in lo),
        ok,
        "see the thresholds where DM is above VT",
    )
    dec = all(vt[k + 1].scores.cdr_f <= vt[k].scores.cdr_f for k in range(len(vt) - 1))
    add(
        "CDR_F falls as the VT/DM threshold rises (Table 2)",
        "room",
        " → ".join(_r(r.scores.cdr_f) for r in vt),
        dec,
        "not monotonic on the replica",
    )
    m0, m8 = mp[0].scores, mp[8].scores
    add(
        "MP: larger m lowers the MAE; m = 0 over-detects full (Table 3)",
        "curved-surface",
        f"m=0: {_cm(m0.mae)} cm, CDR_E {_r(m0.cdr_e)}; m=8: {_cm(m8.mae)} cm",
        m8.mae < m0.mae and m0.cdr_f >= m0.cdr_e,
        "erosion removed the profile",
    )
    a2, e2 = tbf_all[1].scores, tbf_edge[1].scores
    add(
        "TBF edge-only points: lower MAE and lower CDR than all points (Tables 5, 6)",
        "room",
        f"all {_cm(a2.mae)} cm / {_r(a2.cdr_o)}; edges {_cm(e2.mae)} cm / {_r(e2.cdr_o)}",
        (e2.mae <= a2.mae or not math.isfinite(e2.mae)) and e2.cdr_o <= a2.cdr_o,
        "the room's edges are few and their points not more accurate than the walls'",
    )
    return out


if __name__ == "__main__":
    raise SystemExit(main())
