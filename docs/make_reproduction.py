"""Generate docs/reproduction.md: the paper's Tables 1-8 beside ours, and its findings checked.

Run from the repository root::

    python docs/make_reproduction.py            # writes docs/reproduction.md and figures

Every number in the "ours" columns is measured by this script on the built-in replica
scenarios (simulated data; the paper used a real Nomad 200). The paper's numbers are
transcribed from Barshan (2007), Tables 1-8.
"""

from __future__ import annotations

import itertools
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
from sonarmap.plot import save_compare_figure, save_sweep_figure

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
# empty DOIs of the paper's reference: at m = 0 (Table 3) MP marks every arc cell, CDR_F = 1,
# CDR_E = 0.01, CDR_O = 0.671, so 1 - e (1 - 0.01) = 0.671; rooms from Table 2 at threshold 1
PAPER_EMPTY = {
    "curved-surface": "≈ 33 % (Table 3, m = 0)",
    "room": "≈ 14 % (Table 2, threshold 1)",
    "room-cylinder": "not derivable (no sweep)",
}
ARC_REASONS = [
    "Why the counts differ by more than 15 % (measured in docs/simulator.md):",
    "",
    "- **curved-surface**: elliptical arcs now take the amplitude-dependent effective common",
    "  beam (docs/simulator.md, *Elliptical arcs*), so almost every bistatic echo of an adjacent",
    "  pair at 1 m keeps an arc; the paper's 350 of 305 firings (≥ 45 elliptical) says it kept",
    "  some but not as many — its sensors heard fewer cross echoes than the replica's.",
    "- **room**, **room-cylinder**: the same, and the replica fires every 2.5 cm along the whole",
    "  lap (the paper gives the step for the curved surface only), so arcs per firing are the",
    "  comparable number; the paper's room count would need about one arc per firing at a 5 cm",
    "  step. The cylinder room now has fewer arcs than the room, as in the paper, because the",
    "  robot turns at the cylinder and skips the right wall behind it (a shorter lap).",
]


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
        "| scenario | paper arcs | our arcs (circ./ell.) | ours − paper | arcs per firing "
        "| readings | grid | DOI rays | empty DOIs: ours | paper (estimate) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, run in runs.items():
        g = run.grid
        full = truth_full_rays(run.truth, g, run.doi)
        a = arcs[name]
        n_ell = int((a.kind == 1).sum())
        lines.append(
            f"| {name} | {PAPER_ARCS[name]} | {len(a)} ({len(a) - n_ell}/{n_ell}) "
            f"| {100 * (len(a) / PAPER_ARCS[name] - 1):+.0f} % "
            f"| {len(a) / run.meta['firings']:.2f} | {len(run.readings)} "
            f"| {g.shape[1]}×{g.shape[0]} of {g.resolution * 100:g} cm | "
            f"{len(run.doi)} ({run.doi.kind}) "
            f"| {int((~full).sum())} ({100 * (~full).mean():.1f} %) "
            f"| {PAPER_EMPTY[name]} |"
        )
    lines += ["", *ARC_REASONS, ""]

    t1 = _run_paper_rows(runs["curved-surface"], methods, TABLE1)
    t7 = _run_paper_rows(runs["room"], methods, TABLE7)
    t8 = _run_paper_rows(runs["room-cylinder"], methods, TABLE8)
    lines += ["## Method comparisons (Tables 1, 7, 8)", ""]
    lines += _method_table("Table 1 — curved surface", TABLE1, t1)
    lines += _method_table("Table 7 — room", TABLE7, t7)
    lines += _method_table("Table 8 — room with cylinder", TABLE8, t8)
    lines += [
        "### PM's and DM's MAE against the paper's (goal: within a factor 2)",
        "",
        "| scenario | PM paper | ours | ratio | DM paper | ours | ratio |",
        "|---|---|---|---|---|---|---|",
    ]
    for scen, paper, rows in (
        ("curved-surface", TABLE1, t1),
        ("room", TABLE7, t7),
        ("room-cylinder", TABLE8, t8),
    ):
        cells = []
        for meth in ("pm", "dm"):
            p_mae = next(row[2] for row in paper if row[0] == meth)
            ours = next(r for n, _, r in rows if n == meth).scores.mae * 100
            cells += [f"{p_mae:.2f}", f"{ours:.2f}", f"{ours / p_mae:.2f}"]
        lines.append(f"| {scen} | " + " | ".join(cells) + " |")
    lines.append("")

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

    angles = list(range(1, 31, 2))
    atm_o = _sweep_rows(curved, methods, "atm_org", "min_angle_deg", angles)
    atm_m = _sweep_rows(curved, methods, "atm_mod", "min_angle_deg", angles)
    for tag, res in (("org", atm_o), ("mod", atm_m)):
        save_sweep_figure(
            FIGURES / f"sweep-atm_{tag}-curved-surface.png",
            key="θ_t (deg)",
            values=angles,
            mae_m=[r.scores.mae for r in res],
            cdr_o=[r.scores.cdr_o for r in res],
            title=f"ATM-{tag} on curved-surface (cf. paper Fig. 13)",
        )
    lines += [
        "### Figure 13 — ATM against θ_t on the curved surface",
        "",
        "![ATM-org](figures/sweep-atm_org-curved-surface.png)",
        "![ATM-mod](figures/sweep-atm_mod-curved-surface.png)",
        "",
    ]

    # ---------------------------------------------------------- findings
    lines += ["## The paper's eleven findings, checked", ""]
    seeds = _seeds_arg()
    per_seed = _findings_over_seeds(seeds, runs, methods)
    main_f = per_seed[runs["room"].meta["seed"]]
    lines += [
        f"On the replicas as generated above (seed {runs['room'].meta['seed']}, the built-in one):",
        "",
        "| # | finding | ours | holds |",
        "|---|---|---|---|",
    ]
    for key, text in FINDINGS.items():
        ok, nums = main_f[key]
        lines.append(f"| {key} | {text} | {nums} | {'yes' if ok else f'**no** — {MISSING[key]}'} |")
    held = sum(main_f[key][0] for key in FINDINGS)
    lines += [
        "",
        f"{held} of {len(FINDINGS)} hold on this seed.",
        "",
        f"### Over {len(seeds)} seeds",
        "",
        f"Each finding checked on the three replicas simulated with seeds {seeds[0]}–{seeds[-1]} "
        "(every random draw of the simulator, the wall follower included, changes with it):",
        "",
        "| # | holds in | of |",
        "|---|---|---|",
    ]
    for key in FINDINGS:
        lines.append(f"| {key} | {sum(per_seed[s][key][0] for s in seeds)} | {len(seeds)} |")
    drops = sum(per_seed[s]["arcs"][0] for s in seeds)
    counts = ", ".join(per_seed[s]["arcs"][1] for s in seeds[:6])
    lines += [
        "",
        f"The paper's arc count drops from the room to the room with the cylinder (738 → 702); "
        f"ours drops in {drops} of {len(seeds)} seeds (room → room-cylinder, seeds "
        f"{seeds[0]}–{min(seeds[-1], seeds[0] + 5)}: {counts}).",
    ]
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


# ---------------------------------------------------------------- the eleven findings
SCENARIOS = ("curved-surface", "room", "room-cylinder")
ROOMS = ("room", "room-cylinder")
PAPER_PARAMS = {"curved-surface": TABLE1, "room": TABLE7, "room-cylinder": TABLE8}
FINDINGS = {
    "F1": "MAE(DM) ≤ MAE(VT) at thresholds 1–4 (room, Table 2)",
    "F2": "CDR(DM) = CDR(VT) at equal thresholds (all replicas, §4.3)",
    "F3": "PM has the largest MAE of PM, VT, DM (all replicas, Tables 1, 7, 8)",
    "F4": "ATM-mod has the lowest MAE and one of the two lowest CDR_O (all replicas, §4.3)",
    "F5": "TBF has the lowest CDR_O (all replicas, §4.3)",
    "F6": "MP: CDR_F ≥ 0.99 for m ≤ 7 and CDR_E rising with m (curved surface, Table 3)",
    "F7": "BU and ATM are the three slowest, PM and TBF the two fastest (all replicas, §4.4)",
    "F8": "VT and DM: MAE and CDR_F fall as the threshold rises 1–10 (room, Table 2)",
    "F9": "TBF edge-only: lower MAE and lower CDR_O than all points, n_t = 2–8 (room, Tables 5–6)",
    "F10": "ATM-org's CDR_O below PM's by at most 0.1 (all replicas, Tables 1, 7, 8)",
    "F11": "DM or VT has the highest CDR_O (rooms, §4.2)",
}
Finding = tuple[bool, str]
# where a finding fails, the mechanism the replicas lack (or the measured cause)
MISSING = {
    "F1": "DM keeps off-surface maxima where VT's extra cells lie nearer (density, design.md §8)",
    "F2": "a cell DM keeps lies on another DOI ray",
    "F3": "PM's MAE is a quarter to a half of the paper's: its error comes from echoes heard off "
    "the line of sight, and the replica's side sensors rarely hear a wall off axis (the piston "
    "pattern's second null at 22.8°, beside the Nomad's 22.5° spacing); VT meanwhile keeps "
    "off-surface cells of the extra elliptical arcs",
    "F4": "TBF is the most accurate on the replicas (1.1–1.3 cm, the paper's 2.7–4.3 cm): the "
    "replicas lack the range errors that move triangulation points (ripples, misaligned "
    "sensors, timing beyond the 2 mm jitter)",
    "F5": "TBF has the lowest CDR_O (all replicas, §4.3)",
    "F6": "MP: CDR_F ≥ 0.99 for m ≤ 7 and CDR_E rising with m (curved surface, Table 3)",
    "F7": "BU and ATM are the three slowest, PM and TBF the two fastest (all replicas, §4.4)",
    "F8": "VT and DM: MAE and CDR_F fall as the threshold rises 1–10 (room, Table 2)",
    "F9": "TBF edge-only: lower MAE and lower CDR_O than all points, n_t = 2–8 (room, Tables 5–6)",
    "F10": "ATM-org's CDR_O below PM's by at most 0.1 (all replicas, Tables 1, 7, 8)",
    "F11": "DM or VT has the highest CDR_O (rooms, §4.2)",
}
Finding = tuple[bool, str]
# where a finding fails, the mechanism the replicas lack (or the measured cause)
MISSING = {
    "F1": "DM keeps off-surface maxima where VT's extra cells lie nearer (density, design.md §8)",
    "F2": "a cell DM keeps lies on another DOI ray",
    "F3": "PM's error comes from off-axis echoes, which the piston pattern (second null at "
    "22.8°, beside the Nomad's 22.5° spacing) rarely lets the side sensors hear",
    "F4": "on the curved surface TBF's points are as accurate as ATM-mod's: the replica's "
    "cardboard has no range errors that move triangulation points (ripples, misaligned sensors)",
    "F5": "ATM-mod keeps fewer rays than TBF on the replica",
    "F6": "MP at m ≤ 7 leaves full rays without a cell: the replica's UAM has thin stretches "
    "along the profile",
    "F7": "our TBF's sliding-window triangulation costs more than numpy voting (implementation "
    "speed, not physics)",
    "F8": "with few cells left per ray at high thresholds DM's maximum moves between surfaces",
    "F9": "the replica's edge points are not more accurate than its wall points",
    "F10": "the replica's arcs have fewer intersections per arc, so ATM-org keeps fewer rays",
    "F11": "BU or MP covers rays that VT and DM at the paper's thresholds leave below threshold "
    "(the replicas' arc density is not the paper's, docs/simulator.md)",
}


def _first_rows(
    run: sm.Run, methods: sm.MethodRegistry, scen: str, repeats: int
) -> dict[str, Result]:
    """Each method once, with the first parameters the paper's table lists for it."""
    arcs = sm.arcs_from_readings(run.readings)
    out: dict[str, Result] = {}
    for name, params, *_ in PAPER_PARAMS[scen]:
        if name in out or name not in methods:
            continue
        base = dict(run.methods.get(name, {}))
        base.update(params)
        [out[name]] = compare(
            run, methods, names=[name], overrides={name: base}, arcs=arcs, repeats=repeats
        )
    return out


def measure_findings(
    runs: dict[str, sm.Run], methods: sm.MethodRegistry, *, repeats: int = 1
) -> dict[str, Finding]:
    """Whether each of F1–F11 holds on one set of replica runs, with the numbers."""
    rows = {s: _first_rows(runs[s], methods, s, repeats) for s in SCENARIOS}
    room, curved = runs["room"], runs["curved-surface"]
    thr = list(range(1, 11))
    vt = _sweep_rows(room, methods, "vt", "threshold", thr)
    dm = _sweep_rows(room, methods, "dm", "threshold", thr)
    mp = _sweep_rows(curved, methods, "mp", "m", list(range(0, 9)))
    nts = list(range(2, 9))
    tbf_a = _sweep_rows(room, methods, "tbf", "min_triangulations", nts, {"edges_only": False})
    tbf_e = _sweep_rows(room, methods, "tbf", "min_triangulations", nts, {"edges_only": True})
    out: dict[str, Finding] = {}

    def mae(r: Result) -> float:
        return r.scores.mae if math.isfinite(r.scores.mae) else math.inf

    k4 = range(4)
    out["F1"] = (
        all(dm[k].scores.mae <= vt[k].scores.mae for k in k4),
        ", ".join(f"{k + 1}: {_cm(vt[k].scores.mae)}/{_cm(dm[k].scores.mae)}" for k in k4)
        + " cm (VT/DM)",
    )
    ok, txt = True, []
    for s in SCENARIOS:
        v, d = rows[s]["vt"].scores, rows[s]["dm"].scores
        ok &= (v.cdr_o, v.cdr_f, v.cdr_e) == (d.cdr_o, d.cdr_f, d.cdr_e)
        txt.append(f"{s}: {_r(v.cdr_o)}/{_r(d.cdr_o)}")
    out["F2"] = (bool(ok), "; ".join(txt))
    ok, txt = True, []
    for s in SCENARIOS:
        m = {n: mae(rows[s][n]) for n in ("pm", "vt", "dm")}
        ok &= max(m, key=lambda n: m[n]) == "pm"
        txt.append(f"{s}: {_cm(m['pm'])}/{_cm(m['vt'])}/{_cm(m['dm'])}")
    out["F3"] = (bool(ok), "PM/VT/DM cm " + "; ".join(txt))
    ok, txt = True, []
    for s in SCENARIOS:
        m = {n: mae(r) for n, r in rows[s].items()}
        c = sorted(rows[s], key=lambda n: rows[s][n].scores.cdr_o)
        best = min(m, key=lambda n: m[n])
        ok &= m["atm_mod"] <= m[best] and "atm_mod" in c[:2]
        txt.append(
            f"{s}: lowest MAE {best} {_cm(m[best])}, ATM-mod CDR_O rank {c.index('atm_mod') + 1}"
        )
    out["F4"] = (bool(ok), "; ".join(txt))
    ok, txt = True, []
    for s in SCENARIOS:
        low = min(rows[s], key=lambda n: rows[s][n].scores.cdr_o)
        ok &= low == "tbf"
        txt.append(
            f"{s}: lowest {low} {_r(rows[s][low].scores.cdr_o)}, "
            f"TBF {_r(rows[s]['tbf'].scores.cdr_o)}"
        )
    out["F5"] = (bool(ok), "; ".join(txt))
    cf = [r.scores.cdr_f for r in mp]
    ce = [r.scores.cdr_e for r in mp]
    out["F6"] = (
        min(cf[:8]) >= 0.99 and all(b >= a for a, b in itertools.pairwise(ce)) and ce[-1] > ce[0],
        f"CDR_F min(m ≤ 7) {_r(min(cf[:8]))}; CDR_E " + " → ".join(_r(v) for v in ce),
    )
    ok, txt = True, []
    for s in SCENARIOS:
        order = sorted(rows[s], key=lambda n: rows[s][n].cpu_s)
        ok &= set(order[:2]) == {"pm", "tbf"} and set(order[-3:]) == {"bu", "atm_org", "atm_mod"}
        txt.append(f"{s}: " + " < ".join(order))
    out["F7"] = (bool(ok), "; ".join(txt))

    def falls(vals: list[float]) -> bool:
        return all(b <= a + 1e-12 for a, b in itertools.pairwise(vals))

    parts = {
        "VT MAE": [r.scores.mae for r in vt],
        "DM MAE": [r.scores.mae for r in dm],
        "CDR_F": [r.scores.cdr_f for r in vt],
    }
    bad = [k for k, v in parts.items() if not falls(v)]
    out["F8"] = (
        not bad,
        "; ".join(
            f"{k} " + " → ".join(_cm(v) if "MAE" in k else _r(v) for v in vals)
            for k, vals in parts.items()
        ),
    )
    good = [mae(e) < mae(a) and e.scores.cdr_o < a.scores.cdr_o for a, e in zip(tbf_a, tbf_e)]
    out["F9"] = (
        all(good),
        ", ".join(
            f"{n}: {_cm(a.scores.mae)}/{_cm(e.scores.mae)} cm "
            f"{_r(a.scores.cdr_o)}/{_r(e.scores.cdr_o)}"
            for n, a, e in zip(nts, tbf_a, tbf_e)
        )
        + " (all/edges)",
    )
    ok, txt = True, []
    for s in SCENARIOS:
        d = rows[s]["pm"].scores.cdr_o - rows[s]["atm_org"].scores.cdr_o
        ok &= 0.0 < d <= 0.1
        txt.append(f"{s}: PM − ATM-org {d:+.3f}")
    out["F10"] = (bool(ok), "; ".join(txt))
    ok, txt = True, []
    for s in ROOMS:
        best = max(rows[s], key=lambda n: rows[s][n].scores.cdr_o)
        top = rows[s][best].scores.cdr_o
        ok &= max(rows[s]["dm"].scores.cdr_o, rows[s]["vt"].scores.cdr_o) >= top
        txt.append(f"{s}: highest {best} {_r(top)}, DM {_r(rows[s]['dm'].scores.cdr_o)}")
    out["F11"] = (bool(ok), "; ".join(txt))
    return out


def _one_seed(seed: int) -> tuple[int, dict[str, Finding]]:
    methods = sm.load_registries().methods
    runs = {name: sm.simulate(name, seed=seed) for name in SCENARIOS}
    found = measure_findings(runs, methods)
    arcs = {name: int(run.meta["arcs"]) for name, run in runs.items()}
    drop = arcs["room-cylinder"] < arcs["room"]
    found["arcs"] = (drop, f"{arcs['room']} → {arcs['room-cylinder']}")
    return seed, found


def _seeds_arg() -> list[int]:
    n = 20
    if "--seeds" in sys.argv:
        n = int(sys.argv[sys.argv.index("--seeds") + 1])
    return list(range(n))


def _findings_over_seeds(
    seeds: list[int], runs: dict[str, sm.Run], methods: sm.MethodRegistry
) -> dict[int, dict[str, Finding]]:
    """F1-F11 per seed (two processes); the generated runs' own seed included."""
    from concurrent.futures import ProcessPoolExecutor

    main_seed = int(runs["room"].meta["seed"])
    todo = sorted(set(seeds) | {main_seed})
    with ProcessPoolExecutor(max_workers=2) as pool:
        return dict(pool.map(_one_seed, todo))


if __name__ == "__main__":
    raise SystemExit(main())
