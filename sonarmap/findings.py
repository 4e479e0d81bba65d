"""The paper's numbers and findings, as data and predicates any set of runs can be checked with.

Barshan (2007) reports one run per experiment: Tables 1, 7 and 8 compare the
methods on the curved surface, the room and the room with a cylinder; Tables
2-6 sweep one parameter. :data:`FINDINGS` are the statements the paper makes
from them (section cited in each), written as predicates over the scores of
*one* run (:class:`RunScores`), so that ``docs/make_reproduction.py`` checks them
on the replicas' default seed and ``sonarmap study-report`` counts in how many
seeds of a study each one holds.

The tables are transcribed from the paper (MAE in cm, t_CPU in s, measured on
a real Nomad 200 and a 3 GHz Pentium 4).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from sonarmap.maps import Provenance
from sonarmap.methods import configure, parameter_name
from sonarmap.registry import MethodRegistry

__all__ = [
    "FINDINGS",
    "PAPER_ARCS",
    "PAPER_TABLES",
    "TABLE1",
    "TABLE2",
    "TABLE3",
    "TABLE4",
    "TABLE5",
    "TABLE6",
    "TABLE7",
    "TABLE8",
    "Check",
    "Entry",
    "Finding",
    "PaperRow",
    "PaperTable",
    "RunScores",
    "wilson",
]

#: (method, params as typed, MAE cm, CDR_O, CDR_F, CDR_E, t_CPU s)
MethodRow = tuple[str, dict[str, Any], float, float, float, float, float]
#: (parameter value, MAE cm, CDR_O, CDR_F, CDR_E)
SweepRow = tuple[float, float, float, float, float]

# (method label, params, MAE cm, CDR_O, CDR_F, CDR_E, t_CPU s)
TABLE1: list[MethodRow] = [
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
TABLE7: list[MethodRow] = [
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
TABLE8: list[MethodRow] = [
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
TABLE2: list[tuple[int, float, float, float, float, float]] = [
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
TABLE3: list[SweepRow] = [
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
TABLE4: list[SweepRow] = [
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
TABLE5: list[SweepRow] = [
    (1, 6.63, 0.517, 0.443, 0.957),
    (2, 2.82, 0.427, 0.334, 0.981),
    (3, 2.44, 0.395, 0.296, 0.981),
    (4, 2.34, 0.368, 0.262, 0.994),
    (5, 2.29, 0.329, 0.216, 0.994),
    (6, 2.36, 0.297, 0.179, 0.994),
    (7, 2.46, 0.272, 0.149, 1.000),
    (8, 1.77, 0.244, 0.117, 1.000),
]
TABLE6: list[SweepRow] = [
    (1, 9.68, 0.382, 0.283, 0.963),
    (2, 1.59, 0.261, 0.139, 0.988),
    (3, 1.02, 0.238, 0.111, 0.988),
    (4, 1.09, 0.219, 0.088, 0.994),
    (5, 1.04, 0.191, 0.056, 0.994),
    (6, 1.06, 0.176, 0.038, 0.994),
    (7, 1.00, 0.161, 0.019, 1.000),
    (8, 0.73, 0.155, 0.013, 1.000),
]
PAPER_ARCS: dict[str, int] = {"curved-surface": 350, "room": 738, "room-cylinder": 702}
#: Which table compares the methods on which replica.
METHOD_TABLES: dict[str, list[MethodRow]] = {
    "curved-surface": TABLE1,
    "room": TABLE7,
    "room-cylinder": TABLE8,
}


@dataclass(frozen=True, slots=True, kw_only=True)
class Entry:
    """One method's scores on one run (a row of ``compare --json``; NaN where undefined).

    Attributes
    ----------
    method : str
    params : mapping
        The method's full parameters, in the units of its config (the ``params`` object).
    mae_m, cdr_o, cdr_f, cdr_e, cpu_s : float
    n_points : int
    """

    method: str
    params: Mapping[str, Any]
    mae_m: float
    cdr_o: float
    cdr_f: float
    cdr_e: float
    cpu_s: float
    n_points: int = 0

    @classmethod
    def from_row(cls, row: Mapping[str, Any]) -> Entry:
        """From a ``compare --json`` or study row (``params`` a mapping or JSON text)."""
        import json

        params = row.get("params") or {}
        if isinstance(params, str):
            params = json.loads(params)

        def num(key: str) -> float:
            v = row.get(key)
            return math.nan if v is None else float(v)

        return cls(
            method=str(row["method"]),
            params=dict(params),
            mae_m=num("mae_m"),
            cdr_o=num("cdr_o"),
            cdr_f=num("cdr_f"),
            cdr_e=num("cdr_e"),
            cpu_s=num("cpu_s"),
            n_points=int(row.get("n_points") or 0),
        )


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, int | float) and isinstance(b, int | float):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
    return bool(a == b)


@dataclass(frozen=True, slots=True, kw_only=True)
class RunScores:
    """The scores of every map made of one run, looked up by method and parameters.

    Attributes
    ----------
    scenario : str
        The scenario's name (findings apply to the paper's replicas by name).
    entries : sequence of Entry
    methods : MethodRegistry
        To turn parameters as typed (``min_angle_deg``) into config values.
    defaults : mapping
        The scenario's own ``[methods.NAME]`` choices, under the parameters asked for.
    """

    scenario: str
    entries: Sequence[Entry]
    methods: MethodRegistry = field(repr=False)
    defaults: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    def get(self, method: str, params: Mapping[str, Any] | None = None) -> Entry | None:
        """The first entry of ``method`` with the scenario's choices, ``params`` over them."""
        if method not in self.methods:
            return None
        m = self.methods[method]
        given = dict(params or {})
        fields = {parameter_name(m, k) for k in given}
        merged = {
            k: v
            for k, v in self.defaults.get(method, {}).items()
            if parameter_name(m, k) not in fields
        }
        merged.update(given)
        want = Provenance.of(method, configure(m, merged)).params
        for e in self.entries:
            if e.method == method and all(
                _same(e.params.get(k), v) for k, v in want.items() if k in e.params
            ):
                return e
        return None

    def table(self) -> dict[str, Entry]:
        """Each method of the paper's table for this scenario, with the table's first parameters."""
        out: dict[str, Entry] = {}
        for name, params, *_ in METHOD_TABLES.get(self.scenario, []):
            if name not in out and (e := self.get(name, params)) is not None:
                out[name] = e
        return out


@dataclass(frozen=True, slots=True, kw_only=True)
class Check:
    """A finding checked on one run: whether it holds, and the numbers that decide it.

    ``why`` says what happened on this run when it does not hold (``None``: the
    finding's general reason).
    """

    holds: bool
    ours: str
    why: str | None = None


@dataclass(frozen=True, slots=True, kw_only=True)
class Finding:
    """One of the paper's findings, for one scenario.

    Attributes
    ----------
    text : str
        The finding and the paper section.
    scenario : str
    why : str
        What it means on the replica when it does not hold.
    check : callable
        ``RunScores -> Check``, or ``None`` when the run lacks the maps it needs.
    """

    text: str
    scenario: str
    why: str
    check: Callable[[RunScores], Check | None] = field(repr=False)


def _cm(v: float) -> str:
    return f"{v * 100:.2f}" if math.isfinite(v) else "–"


def _r(v: float) -> str:
    return f"{v:.3f}" if math.isfinite(v) else "–"


def _cdr_dm_vt(s: RunScores) -> Check | None:
    t = s.table()
    if not {"vt", "dm"} <= set(t):
        return None
    v, d = t["vt"], t["dm"]
    same = (v.cdr_o, v.cdr_f, v.cdr_e) == (d.cdr_o, d.cdr_f, d.cdr_e)
    return Check(holds=same, ours=f"VT {_r(v.cdr_o)}, DM {_r(d.cdr_o)}")


def _mae_dm_vt(s: RunScores) -> Check | None:
    t = s.table()
    if not {"vt", "dm"} <= set(t):
        return None
    v, d = t["vt"], t["dm"]
    return Check(holds=d.mae_m <= v.mae_m, ours=f"VT {_cm(v.mae_m)} cm, DM {_cm(d.mae_m)} cm")


def _finite(entries: Mapping[str, Entry], attr: str) -> dict[str, float]:
    return {n: getattr(e, attr) for n, e in entries.items() if math.isfinite(getattr(e, attr))}


def _pm_worst(s: RunScores) -> Check | None:
    maes = _finite(s.table(), "mae_m")
    if not {"pm", "vt", "dm"} <= set(maes):
        return None
    worst = max(("pm", "vt", "dm"), key=lambda n: maes[n])
    ours = f"PM {_cm(maes['pm'])}, VT {_cm(maes['vt'])}, DM {_cm(maes['dm'])} cm"
    return Check(holds=worst == "pm", ours=ours, why=f"{worst} is worst on the replica")


def _atm_mod(s: RunScores) -> Check | None:
    maes = _finite(s.table(), "mae_m")
    if not {"atm_org", "atm_mod"} <= set(maes):
        return None
    ours = f"org {_cm(maes['atm_org'])}, mod {_cm(maes['atm_mod'])} cm"
    return Check(holds=maes["atm_mod"] < maes["atm_org"], ours=ours)


def _tbf_lowest(s: RunScores) -> Check | None:
    cdro = _finite(s.table(), "cdr_o")
    if "tbf" not in cdro or len(cdro) < 2:
        return None
    low = min(cdro, key=lambda n: cdro[n])
    ours = f"lowest: {low} ({_r(cdro[low])}); TBF {_r(cdro['tbf'])}"
    return Check(holds=low == "tbf", ours=ours, why=f"{low} is sparser on the replica")


def _dm_vt_highest(s: RunScores) -> Check | None:
    cdro = _finite(s.table(), "cdr_o")
    if not {"dm", "vt"} <= set(cdro) or len(cdro) < 3:
        return None
    best = max(cdro, key=lambda n: cdro[n])
    holds = best in ("dm", "vt") or math.isclose(cdro[best], cdro["dm"])
    ours = f"highest: {best} ({_r(cdro[best])})"
    return Check(holds=holds, ours=ours, why=f"{best} detects more rays")


def _cpu_order(s: RunScores) -> Check | None:
    cpu = _finite(s.table(), "cpu_s")
    if not {"pm", "bu", "vt"} <= set(cpu):
        return None
    ours = f"PM {cpu['pm']:.4f}, VT {cpu['vt']:.4f}, BU {cpu['bu']:.4f} s"
    return Check(holds=cpu["pm"] < cpu["vt"] < cpu["bu"], ours=ours)


def _series(s: RunScores, method: str, key: str, values: Iterable[Any], **base: Any) -> list[Entry]:
    out = [s.get(method, {**base, key: v}) for v in values]
    return [e for e in out if e is not None] if all(e is not None for e in out) else []


def _dm_vt_low_thresholds(s: RunScores) -> Check | None:
    vt, dm = _series(s, "vt", "threshold", range(1, 5)), _series(s, "dm", "threshold", range(1, 5))
    if not vt or not dm:
        return None
    ok = all(d.mae_m <= v.mae_m for v, d in zip(vt, dm, strict=True))
    ours = ", ".join(
        f"{k + 1}: {_cm(v.mae_m)}/{_cm(d.mae_m)}"
        for k, (v, d) in enumerate(zip(vt, dm, strict=True))
    )
    return Check(holds=ok, ours=ours)


def _cdr_f_falls(s: RunScores) -> Check | None:
    vt = _series(s, "vt", "threshold", range(1, 11))
    if not vt:
        return None
    dec = all(vt[k + 1].cdr_f <= vt[k].cdr_f for k in range(len(vt) - 1))
    return Check(holds=dec, ours=" → ".join(_r(e.cdr_f) for e in vt))


def _mp_m(s: RunScores) -> Check | None:
    m0, m8 = s.get("mp", {"m": 0}), s.get("mp", {"m": 8})
    if m0 is None or m8 is None:
        return None
    ours = f"m=0: {_cm(m0.mae_m)} cm, CDR_E {_r(m0.cdr_e)}; m=8: {_cm(m8.mae_m)} cm"
    return Check(holds=m8.mae_m < m0.mae_m and m0.cdr_f >= m0.cdr_e, ours=ours)


def _tbf_edges(s: RunScores) -> Check | None:
    a2 = s.get("tbf", {"min_triangulations": 2, "edges_only": False})
    e2 = s.get("tbf", {"min_triangulations": 2, "edges_only": True})
    if a2 is None or e2 is None:
        return None
    holds = (e2.mae_m <= a2.mae_m or not math.isfinite(e2.mae_m)) and e2.cdr_o <= a2.cdr_o
    ours = f"all {_cm(a2.mae_m)} cm / {_r(a2.cdr_o)}; edges {_cm(e2.mae_m)} cm / {_r(e2.cdr_o)}"
    return Check(holds=holds, ours=ours)


def _per_scenario() -> list[Finding]:
    out = []
    for scen in METHOD_TABLES:
        out += [
            Finding(
                text="CDR(DM) = CDR(VT) at equal thresholds (§4.3)",
                scenario=scen,
                why="a kept cell lies on another ray",
                check=_cdr_dm_vt,
            ),
            Finding(
                text="MAE(DM) ≤ MAE(VT) (§3.8, §4.3)",
                scenario=scen,
                why="DM kept off-surface maxima on rays where VT's extra cells were closer",
                check=_mae_dm_vt,
            ),
            Finding(
                text="PM has the largest MAE of PM, VT, DM (§3.1, Tables 1, 7, 8)",
                scenario=scen,
                why="another of the three is worst on the replica",
                check=_pm_worst,
            ),
            Finding(
                text="ATM-mod is more accurate than ATM-org (§3.6, §4.3)",
                scenario=scen,
                why="arcs without intersections were accurate here",
                check=_atm_mod,
            ),
            Finding(
                text="TBF has the lowest CDR_O (§4.3)",
                scenario=scen,
                why="another method is sparser on the replica",
                check=_tbf_lowest,
            ),
        ]
        if scen != "curved-surface":
            out.append(
                Finding(
                    text="DM and VT have the highest CDR_O in the rooms (§4.2)",
                    scenario=scen,
                    why="another method detects more rays",
                    check=_dm_vt_highest,
                )
            )
        out.append(
            Finding(
                text="PM is faster than VT, and BU slower than VT (§4.4)",
                scenario=scen,
                why="vectorised BU is as cheap as voting here",
                check=_cpu_order,
            )
        )
    return out


#: The paper's findings, each checkable on one run of its scenario.
FINDINGS: tuple[Finding, ...] = (
    *_per_scenario(),
    Finding(
        text="MAE(DM) ≤ MAE(VT) at thresholds 1–4 (§4.3, Table 2)",
        scenario="room",
        why="see the thresholds where DM is above VT",
        check=_dm_vt_low_thresholds,
    ),
    Finding(
        text="CDR_F falls as the VT/DM threshold rises (Table 2)",
        scenario="room",
        why="not monotonic on the replica",
        check=_cdr_f_falls,
    ),
    Finding(
        text="MP: larger m lowers the MAE; m = 0 over-detects full (Table 3)",
        scenario="curved-surface",
        why="erosion removed the profile",
        check=_mp_m,
    ),
    Finding(
        text="TBF edge-only points: lower MAE and lower CDR than all points (Tables 5, 6)",
        scenario="room",
        why="the room's edges are few and their points not more accurate than the walls'",
        check=_tbf_edges,
    ),
)


@dataclass(frozen=True, slots=True, kw_only=True)
class PaperRow:
    """One row of a paper table: a method, its parameters as typed, the paper's numbers.

    ``paper`` maps metric columns (``mae_m`` in metres, ``cdr_o``, ...) to values.
    """

    method: str
    params: Mapping[str, Any]
    paper: Mapping[str, float]


@dataclass(frozen=True, slots=True, kw_only=True)
class PaperTable:
    """A table of the paper, on one replica."""

    title: str
    scenario: str
    rows: tuple[PaperRow, ...]


def _method_rows(table: Sequence[MethodRow]) -> tuple[PaperRow, ...]:
    return tuple(
        PaperRow(
            method=n,
            params=p,
            paper={"mae_m": mae / 100, "cdr_o": o, "cdr_f": f, "cdr_e": e, "cpu_s": t},
        )
        for n, p, mae, o, f, e, t in table
    )


def _sweep_rows(
    method: str, key: str, table: Sequence[SweepRow], **base: Any
) -> tuple[PaperRow, ...]:
    return tuple(
        PaperRow(
            method=method,
            params={**base, key: v},
            paper={"mae_m": mae / 100, "cdr_o": o, "cdr_f": f, "cdr_e": e},
        )
        for v, mae, o, f, e in table
    )


def _table2() -> tuple[PaperRow, ...]:
    rows = []
    for t, vt, dm, o, f, e in TABLE2:
        for name, mae in (("vt", vt), ("dm", dm)):
            rows.append(
                PaperRow(
                    method=name,
                    params={"threshold": t},
                    paper={"mae_m": mae / 100, "cdr_o": o, "cdr_f": f, "cdr_e": e},
                )
            )
    return tuple(rows)


#: The paper's tables as rows to match against runs of their replicas.
PAPER_TABLES: tuple[PaperTable, ...] = (
    PaperTable(
        title="Table 1 — curved surface", scenario="curved-surface", rows=_method_rows(TABLE1)
    ),
    PaperTable(title="Table 7 — room", scenario="room", rows=_method_rows(TABLE7)),
    PaperTable(
        title="Table 8 — room with cylinder", scenario="room-cylinder", rows=_method_rows(TABLE8)
    ),
    PaperTable(title="Table 2 — VT and DM on the room", scenario="room", rows=_table2()),
    PaperTable(
        title="Table 3 — MP on the curved surface",
        scenario="curved-surface",
        rows=_sweep_rows("mp", "m", TABLE3),
    ),
    PaperTable(
        title="Table 4 — BU on the curved surface",
        scenario="curved-surface",
        rows=_sweep_rows("bu", "threshold", TABLE4),
    ),
    PaperTable(
        title="Table 5 — TBF on the room, all points",
        scenario="room",
        rows=_sweep_rows("tbf", "min_triangulations", TABLE5, edges_only=False),
    ),
    PaperTable(
        title="Table 6 — TBF on the room, edge-like points",
        scenario="room",
        rows=_sweep_rows("tbf", "min_triangulations", TABLE6, edges_only=True),
    ),
)


def wilson(k: int, n: int, *, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a proportion ``k / n`` (95 % by default).

    >>> lo, hi = wilson(10, 10)
    >>> round(lo, 3), hi
    (0.722, 1.0)
    >>> wilson(0, 0)
    (0.0, 1.0)
    """
    if n <= 0:
        return (0.0, 1.0)
    if not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)  # exact ends (rounding would miss them)
    return (lo, hi)
