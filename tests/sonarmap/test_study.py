"""`sonarmap study` and `study-report`: studies on dask.distributed, resumable, with confidence."""

from __future__ import annotations

import csv
import functools
import io
import json
import math
from contextlib import redirect_stdout
from pathlib import Path

import pytest

import sonarmap as sm
import sonarmap.sim as sim
from sonarmap import study as st
from sonarmap.cli import main
from sonarmap.compare import compare
from sonarmap.findings import (
    FINDINGS,
    FURTHER_FINDINGS,
    SCENARIOS,
    Entry,
    RunScores,
    needed_maps,
    wilson,
)
from sonarmap.maps import Provenance
from sonarmap.methods import configure
from sonarmap.study_report import finding_counts

SMALL = """\
[study]
scenarios = ["corner-90", "corner-60"]
seeds = "0:3"
[methods.pm]
[methods.dm]
threshold = [20, 25]
"""
METRICS = ("mae_m", "cdr_o", "cdr_f", "cdr_e", "n_points")  # cpu_s is a timing


def _rows(path: Path) -> list[dict[str, object]]:
    return st.read_rows(path)


def _key(row: dict[str, object]) -> tuple[object, ...]:
    return (row["scenario"], row["seed"], row["method"], row.get("threshold"))


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """The small study run on a local cluster of 1 and of 2 workers."""
    d = tmp_path_factory.mktemp("small")
    (d / "small.toml").write_text(SMALL)
    out = {}
    for n in (1, 2):
        path = d / f"w{n}.csv"
        assert main(["study", str(d / "small.toml"), "--workers", str(n), "-o", str(path)]) == 0
        out[n] = path
    return out


def test_small_study_has_one_row_per_scenario_seed_method_parameters(small):
    rows = _rows(small[1])
    assert len(rows) == 2 * 3 * 3
    assert len({_key(r) for r in rows}) == len(rows)
    assert list(rows[0])[:4] == ["scenario", "seed", "method", "threshold"]
    assert {*METRICS, "cpu_s", "params", "row_id"} <= set(rows[0])
    assert all(r["threshold"] is None for r in rows if r["method"] == "pm")


def test_small_study_gives_the_same_numbers_on_one_and_two_workers(small):
    one = {_key(r): r for r in _rows(small[1])}
    two = {_key(r): r for r in _rows(small[2])}
    assert one.keys() == two.keys()
    for k, r in one.items():
        assert {m: r[m] for m in (*METRICS, "params", "row_id")} == {
            m: two[k][m] for m in (*METRICS, "params", "row_id")
        }, k


def _compare_rows(scenario: str, seed: int) -> list[dict[str, object]]:
    buf = io.StringIO()
    argv = ["compare", scenario, "--seed", str(seed), "--json", "--methods", "pm,dm"]
    with redirect_stdout(buf):
        assert main([*argv, "--repeats", "1"]) == 0
    return json.loads(buf.getvalue())


@pytest.mark.parametrize("scenario", ["corner-90", "corner-60"])
def test_a_seeds_rows_equal_what_compare_reports(small, scenario):
    rows = [r for r in _rows(small[2]) if r["scenario"] == scenario]
    methods = sm.load_registries().methods
    default_dm = sm.simulate(scenario).methods["dm"]["threshold"]
    for seed in range(3):
        ours = {(r["method"], r["threshold"]): r for r in rows if r["seed"] == seed}
        # pm and dm at the scenario's own threshold: exactly `compare SCENARIO --seed S --json`
        for theirs in _compare_rows(scenario, seed):
            mine = ours[(theirs["method"], default_dm if theirs["method"] == "dm" else None)]
            assert json.loads(mine["params"]) == theirs["params"]
            for m in METRICS:
                assert mine[m] == theirs[m], (seed, theirs["method"], m)
        # dm at another threshold: compare() with that override
        run = sm.simulate(scenario, seed=seed)
        [r] = compare(run, methods, names=["dm"], overrides={"dm": {"threshold": 20}}, seed=seed)
        row = r.to_json()
        for m in METRICS:
            assert ours[("dm", 20)][m] == row[m]


def test_a_failing_task_keeps_the_others_and_a_rerun_completes_only_it(
    tmp_path, monkeypatch, capsys
):
    study = tmp_path / "s.toml"
    study.write_text(SMALL)
    out = tmp_path / "r.csv"
    real = sim.simulate

    def flaky(scenario, *, seed=None):
        if scenario.name == "corner-60" and seed == 1:
            raise RuntimeError("sensor cable unplugged")
        return real(scenario, seed=seed)

    monkeypatch.setattr(sim, "simulate", flaky)  # the one in-process worker sees it
    monkeypatch.setattr(st, "_MIN_WINDOW", 1)  # 4 tasks in flight of 6: the window refills
    assert main(["study", str(study), "--workers", "1", "-o", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "1 of 6 tasks failed" in err[-1]
    assert "corner-60 seed 1" in err[-1] and "sensor cable unplugged" in err[-1]
    first = _rows(out)
    assert len(first) == 15 and not any(
        r["scenario"] == "corner-60" and r["seed"] == 1 for r in first
    )

    monkeypatch.setattr(sim, "simulate", real)  # fixed
    assert main(["study", str(study), "--workers", "1", "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "1 task to run" in err and "15 rows already" in err
    second = _rows(out)
    assert len(second) == 18
    # the finished rows were not recomputed: even their CPU times are the same
    assert second[:15] == first
    assert {(r["scenario"], r["seed"]) for r in second[15:]} == {("corner-60", 1)}


def test_a_write_cut_short_is_dropped_and_only_its_row_recomputed(tmp_path, capsys):
    study = tmp_path / "s.toml"
    study.write_text(SMALL.replace('"0:3"', "[4]").replace('"corner-60"', '"corner-30"'))
    out = tmp_path / "r.csv"
    assert main(["study", str(study), "--workers", "1", "-o", str(out)]) == 0
    full = out.read_text()
    out.write_text(full[: full.rfind("\n", 0, len(full) - 1) + 20])  # a crash mid-line
    capsys.readouterr()
    assert main(["study", str(study), "--workers", "1", "-o", str(out)]) == 0
    assert "1 task to run" in capsys.readouterr().err
    rows = _rows(out)
    assert len(rows) == 6 and len({r["row_id"] for r in rows}) == 6


def test_changing_a_scenario_file_reruns_only_its_tasks(tmp_path, capsys):
    scene = tmp_path / "scene.toml"
    text = (Path(sim.__file__).parent / "scenarios" / "corner-90.toml").read_text()
    scene.write_text(text)
    study = tmp_path / "s.toml"
    study.write_text(
        '[study]\nscenarios = ["corner-30", "scene.toml"]\nseeds = [0]\n[methods.pm]\n'
    )
    out = tmp_path / "r.csv"
    assert main(["study", str(study), "--workers", "1", "-o", str(out)]) == 0
    scene.write_text(text.replace("step_deg = 1.0", "step_deg = 2.0"))
    capsys.readouterr()
    assert main(["study", str(study), "--workers", "1", "-o", str(out)]) == 0
    assert "1 task to run" in capsys.readouterr().err
    rows = _rows(out)
    assert [r["scenario"] for r in rows] == ["corner-30", "scene.toml"]
    # another study's results are refused, not overwritten
    before = out.read_text()
    other = tmp_path / "other.toml"
    other.write_text('[study]\nscenarios = ["corner-60"]\n[methods.pm]\n')
    assert main(["study", str(other), "--workers", "1", "-o", str(out)]) == 1
    assert "another study" in capsys.readouterr().err
    assert out.read_text() == before


def test_parquet_output_holds_the_same_rows_and_leaves_no_journal(tmp_path):
    study = tmp_path / "s.toml"
    study.write_text(SMALL.replace('"0:3"', "[2]"))
    csv_out, pq_out = tmp_path / "r.csv", tmp_path / "r.parquet"
    assert main(["study", str(study), "--workers", "1", "-o", str(pq_out)]) == 0
    assert not (tmp_path / "r.parquet.partial.csv").exists()
    assert main(["study", str(study), "--workers", "1", "-o", str(csv_out)]) == 0
    a = {r["row_id"]: r for r in _rows(pq_out)}
    b = {r["row_id"]: r for r in _rows(csv_out)}
    assert a.keys() == b.keys() and len(a) == 6
    for k in a:
        assert [a[k][m] for m in METRICS] == [b[k][m] for m in METRICS]
        assert a[k]["threshold"] == b[k]["threshold"]


BAD = [
    ("[study]\nscenarios = ['corner-90']\n[methods.nope]\n", "methods.nope"),
    ("[study]\nscenarios = ['corner-90']\n[methods.dm]\ncolour = 3\n", "methods.dm.colour"),
    (
        "[study]\nscenarios = ['corner-90']\n[methods.dm]\nthreshold = 'x:y'\n",
        "methods.dm.threshold",
    ),
    (
        "[study]\nscenarios = ['corner-90']\n[methods.dm]\nthreshold = '5:1'\n",
        "methods.dm.threshold",
    ),
    (
        "[study]\nscenarios = ['corner-90']\n[methods.dm]\nthreshold = [1.5]\n",
        "methods.dm.threshold",
    ),
    ("[study]\nscenarios = ['corner-90']\nseeds = '3:1'\n[methods.pm]\n", "study.seeds"),
    ("[study]\nscenarios = ['corner-90']\nseeds = [-1]\n[methods.pm]\n", "study.seeds"),
    ("[study]\nscenarios = ['missing.toml']\n[methods.pm]\n", "study.scenarios[0]"),
    ("[study]\nscenarios = ['no-such-replica']\n[methods.pm]\n", "study.scenarios[0]"),
    ("[study]\nscenarios = ['corner-90']\nseed = 1\n[methods.pm]\n", "study.seed"),
    ("[study]\nscenarios = ['corner-90', 'corner-90']\n[methods.pm]\n", "study.scenarios[1]"),
    ("[study]\nscenarios = ['corner-90']\n", "methods"),
    ("[study\nscenarios = 1\n", "line 1"),
]


@pytest.mark.parametrize(("text", "key"), BAD)
def test_a_bad_study_file_gets_one_line_naming_the_key_before_any_worker(
    tmp_path, monkeypatch, capsys, text, key
):
    def no_workers(*args, **kwargs):
        raise AssertionError("a worker started")

    monkeypatch.setattr(st, "run_study", no_workers)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    out = tmp_path / "r.csv"
    assert main(["study", str(path), "-o", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert str(path) in err[0] and key in err[0]
    assert not out.exists()


def test_usage_errors_exit_2(tmp_path, monkeypatch, capsys):
    import importlib.util

    study = tmp_path / "s.toml"
    study.write_text(SMALL)
    assert main(["study", str(study), "-o", str(tmp_path / "r.txt")]) == 2
    assert ".csv or .parquet" in capsys.readouterr().err
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda n, *a: None if n == "distributed" else real(n, *a)
    )
    assert main(["study", str(study), "-o", str(tmp_path / "r.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'sonarmap[dask]'" in err[0]
    assert not (tmp_path / "r.csv").exists()


def test_parameter_ranges_keep_units_and_integers(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(
        "[study]\nscenarios = ['corner-90']\nseeds = [0, 5]\n"
        "[methods.atm_mod]\nmin_angle_deg = '2:4:1'\n"
        "[methods.tbf]\nmin_triangulations = '1:2'\nedges_only = [false, true]\n"
    )
    study = st.load_study(path)
    assert study.seeds == (0, 5)
    assert study.param_columns == ("min_angle_deg", "min_triangulations", "edges_only")
    given = [dict(v.given) for v in study.variants]
    assert given[:3] == [{"min_angle_deg": k} for k in (2, 3, 4)]
    assert all(isinstance(g["min_angle_deg"], int) for g in given[:3])
    assert given[3:] == [
        {"min_triangulations": n, "edges_only": e} for n in (1, 2) for e in (False, True)
    ]
    # the unit suffix resolves as in `sweep` and `configure`: degrees to the radian field
    [row] = st.run_task(
        st.Task(
            ref=study.scenarios[0],
            seed=0,
            variants=(study.variants[0],),
            row_ids=(st.row_id(study.scenarios[0], 0, study.variants[0]),),
        )
    )
    # params as compare --json shows them: in force, with unit keys, angles in degrees
    assert math.isclose(json.loads(row["params"])["min_angle_deg"], 2.0)
    assert row["min_angle_deg"] == 2


def _row(scenario, seed, method, params, **metrics):
    methods = sm.load_registries().methods
    given = {**sim.resolve_scenario(scenario).methods.get(method, {}), **params}
    full = Provenance.of(method, configure(methods[method], given)).params
    row = {"scenario": scenario, "seed": seed, "method": method, "params": json.dumps(full)}
    row.update(dict.fromkeys(st.METRIC_COLUMNS, 0.5), n_points=10)
    row.update(metrics)
    return row


def _write_rows(path, rows):
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=[*rows[0], "row_id"], restval="x")
        w.writeheader()
        w.writerows(rows)
    return path


def test_findings_are_counted_per_seed_with_a_wilson_interval(tmp_path):
    # hand-made rows of the room: F1 reads VT and DM at thresholds 1-4, nothing else
    rows = []
    for seed, dm in enumerate([0.02, 0.09, 0.01]):  # VT is 0.05 throughout
        for t in range(1, 5):
            rows.append(_row("room", seed, "vt", {"threshold": t}, mae_m=0.05))
            rows.append(_row("room", seed, "dm", {"threshold": t}, mae_m=dm))
    rows.append(_row("room", 9, "dm", {"threshold": 7}, mae_m=0.0))  # seed 9 lacks F1's maps
    counts = {c["key"]: c for c in finding_counts(rows, sm.load_registries().methods)}
    assert set(counts) == {"F1"}  # the others need maps (or replicas) the rows lack
    f1 = counts["F1"]
    assert (f1["holds"], f1["n"], f1["failing"]) == (2, 3, [1])
    assert (f1["low"], f1["high"]) == wilson(2, 3)

    results = _write_rows(tmp_path / "r.csv", rows)
    assert main(["study-report", str(results), "-o", str(tmp_path / "rep.md")]) == 0
    text = (tmp_path / "rep.md").read_text()
    lo, hi = wilson(2, 3)
    assert f"| F1 | {FINDINGS[0].text} | 2 / 3 | {lo:.2f}–{hi:.2f} | 1 |" in text
    assert "Table 2 — VT and DM on the room" in text and "| dm (threshold=4) | 3 | 2.36 |" in text


def test_two_runs_of_one_replica_in_a_seed_are_an_error(tmp_path, capsys):
    scene = tmp_path / "my-room.toml"
    scene.write_text((Path(sim.__file__).parent / "scenarios" / "room.toml").read_text())
    rows = [_row("room", 0, "pm", {}), {**_row("room", 0, "pm", {}), "scenario": str(scene)}]
    results = _write_rows(tmp_path / "r.csv", rows)
    assert main(["study-report", str(results), "-o", str(tmp_path / "rep.md")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "both named 'room'" in err[0], err
    assert not (tmp_path / "rep.md").exists()


def test_a_results_file_with_a_bad_value_is_one_line(tmp_path, capsys):
    bad = tmp_path / "r.csv"
    bad.write_text("scenario,seed,method,mae_m,row_id\nroom,zero,pm,0.1,abc\n")
    assert main(["study-report", str(bad), "-o", str(tmp_path / "rep.md")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{bad}:2: column seed" in err[0]
    assert not (tmp_path / "rep.md").exists()


def test_wilson_interval_contains_the_proportion_and_narrows_with_n():
    for k, n in [(0, 5), (3, 5), (5, 5), (30, 50)]:
        lo, hi = wilson(k, n)
        assert 0 <= lo <= k / n <= hi <= 1
    assert wilson(40, 80)[1] - wilson(40, 80)[0] < wilson(4, 8)[1] - wilson(4, 8)[0]


def test_the_findings_are_f1_to_f11_on_the_papers_replicas():
    assert [f.key for f in FINDINGS] == [f"F{k}" for k in range(1, 12)]
    assert [f.key for f in FURTHER_FINDINGS] == ["S1", "S2"]
    assert all(f.needs and f.why and f.text for f in (*FINDINGS, *FURTHER_FINDINGS))
    assert set(needed_maps()) == set(SCENARIOS) == {"curved-surface", "room", "room-cylinder"}


@functools.cache
def _methods():
    return sm.load_registries().methods


@functools.cache
def _defaults(scenario):
    return sim.resolve_scenario(scenario).methods


def _full(scenario, method, given):
    methods = _methods()
    merged = {**_defaults(scenario).get(method, {}), **given}
    return Provenance.of(method, configure(methods[method], merged)).params


def test_paper_study_requests_every_map_the_findings_need():
    path = Path(__file__).parents[2] / "docs" / "studies" / "paper.toml"
    study = st.load_study(path)
    methods = sm.load_registries().methods
    for ref in study.scenarios:
        entries = [
            Entry(
                method=v.method,
                params=_full(ref.label, v.method, v.given),
                mae_m=0.0,
                cdr_o=0.0,
                cdr_f=0.0,
                cdr_e=0.0,
                cpu_s=0.0,
            )
            for v in study.variants
        ]
        run = RunScores(
            scenario=ref.label,
            entries=entries,
            methods=methods,
            defaults=sim.resolve_scenario(ref.label).methods,
        )
        for need in needed_maps()[ref.label]:
            assert run.get(need.method, need.params) is not None, need
    assert {r.label for r in study.scenarios} == set(SCENARIOS)


# hand-made scores under which every finding holds; each metric a rule of the full parameters
_CPU = {"pm": 0.001, "tbf": 0.002, "mp": 0.04, "vt": 0.05, "dm": 0.06}
_CPU.update({"atm_org": 0.3, "atm_mod": 0.31, "bu": 0.5})


def _good(method, p):
    cdr_o, cdr_f, cdr_e, mae = 0.5, 0.5, 0.5, 0.05
    if method == "pm":
        mae, cdr_o = 0.12, 0.70
    elif method in ("vt", "dm"):
        t = p["threshold"]
        mae = (0.02 + 0.004 * (10 - t)) if method == "vt" else (0.01 + 0.002 * (10 - t))
        cdr_o = cdr_f = 0.99 - 0.01 * t
    elif method == "mp":
        mae, cdr_o = 0.2 - 0.015 * p["m"], 0.85
        cdr_f, cdr_e = (1.0 if p["m"] <= 7 else 0.995), 0.01 + 0.1 * p["m"]
    elif method == "tbf":
        n, edges = p["min_triangulations"], p["edges_only"]
        mae, cdr_o = (0.02, 0.20 - 0.01 * n) if edges else (0.03, 0.40 - 0.01 * n)
    elif method == "bu":
        cdr_o = 0.80
    elif method == "atm_org":
        mae, cdr_o = 0.04, 0.65
    elif method == "atm_mod":
        mae, cdr_o = 0.005, 0.39
    return {"mae_m": mae, "cdr_o": cdr_o, "cdr_f": cdr_f, "cdr_e": cdr_e, "cpu_s": _CPU[method]}


def _scores(changes=(), drop=()):
    """SeedScores of every needed map; ``changes``: (scenario, method, params, metric, value)."""
    methods = _methods()
    out = {}
    for scen, needs in needed_maps().items():
        entries = {}
        for n in needs:
            if (scen, n.method) in drop:
                continue
            full = _full(scen, n.method, n.params)
            entries.setdefault((n.method, json.dumps(full, sort_keys=True)), (n.method, full))
        made = []
        for method, full in entries.values():
            metrics = _good(method, full)
            for c_scen, c_method, c_params, metric, value in changes:
                if (c_scen, c_method) == (scen, method) and _full(scen, method, c_params) == full:
                    metrics[metric] = value
            made.append(Entry(method=method, params=full, **metrics))
        out[scen] = RunScores(
            scenario=scen, entries=made, methods=methods, defaults=_defaults(scen)
        )
    return out


def _failing(scores):
    checks = {f.key: f.check(scores) for f in (*FINDINGS, *FURTHER_FINDINGS)}
    assert all(c is not None for c in checks.values())
    return {k for k, c in checks.items() if not c.holds}


BREAKS = [  # (finding, change) -> the findings that then fail
    ("room", "dm", {"threshold": 2}, "mae_m", 0.5, {"F1", "F8"}),
    ("curved-surface", "vt", {}, "cdr_e", 0.1, {"F2"}),
    ("curved-surface", "pm", {}, "mae_m", 0.01, {"F3"}),
    ("room-cylinder", "atm_mod", {}, "mae_m", 0.06, {"F4"}),
    ("room", "tbf", {"min_triangulations": 2, "edges_only": False}, "cdr_o", 0.9, {"F5"}),
    ("curved-surface", "mp", {"m": 3}, "cdr_e", 0.0, {"F6"}),
    ("curved-surface", "mp", {"m": 5}, "cdr_f", 0.98, {"F6"}),
    ("curved-surface", "tbf", {}, "cpu_s", 1.0, {"F7"}),
    ("room", "vt", {"threshold": 7}, "cdr_f", 0.99, {"F8"}),
    ("room", "tbf", {"min_triangulations": 5, "edges_only": True}, "mae_m", 0.05, {"F9"}),
    ("curved-surface", "atm_org", {}, "cdr_o", 0.75, {"F10"}),
    ("room", "bu", {"threshold": 0.997}, "cdr_o", 0.97, {"F11"}),  # Table 7's first BU
    ("room-cylinder", "dm", {}, "mae_m", 0.05, {"S1"}),
    ("curved-surface", "mp", {"m": 8}, "mae_m", 0.3, {"S2"}),
]


def test_every_finding_holds_on_scores_made_to_fit_the_paper():
    scores = _scores()
    assert _failing(scores) == set()
    f1 = FINDINGS[0].check(scores)
    assert f1 is not None and f1.ours.startswith("1: 5.60/2.80, 2: 5.20/2.60")


@pytest.mark.parametrize("change", BREAKS, ids=lambda c: "-".join(sorted(c[-1])))
def test_each_finding_fails_when_its_numbers_go_against_the_paper(change):
    *edit, expected = change
    assert _failing(_scores(changes=[tuple(edit)])) == expected


def test_a_finding_without_its_maps_is_not_checked():
    scores = _scores(drop={("room", "bu")})
    checks = {f.key: f.check(scores) for f in FINDINGS}
    assert {k for k, c in checks.items() if c is None} == {"F4", "F5", "F7", "F11"}
    assert checks["F1"] is not None and checks["F1"].holds


def test_report_plots_metrics_against_parameters_with_bands(small, tmp_path):
    assert main(["study-report", str(small[1]), "-o", str(tmp_path / "rep.md")]) == 0
    text = (tmp_path / "rep.md").read_text()
    assert "No finding applies" in text
    assert "| corner-90 | dm | 20 | 3 |" in text
    figs = sorted(p.name for p in (tmp_path / "rep-figures").iterdir())
    assert figs == ["corner-60-dm-threshold.png", "corner-90-dm-threshold.png"]


def test_sweep_is_a_one_run_study(small):
    rows = {
        r["threshold"]: r
        for r in _rows(small[1])
        if r["scenario"] == "corner-90" and r["seed"] == 2 and r["method"] == "dm"
    }
    run = sim.simulate("corner-90", seed=2)
    dm = sm.load_registries().methods["dm"]
    from sonarmap.compare import sweep

    for r in sweep(run, dm, "threshold", [20, 25], seed=2):
        row = r.to_json()
        assert [row[m] for m in METRICS] == [rows[r.overrides["threshold"]][m] for m in METRICS]


def test_a_running_scheduler_is_used_by_address(tmp_path, capsys):
    from distributed import LocalCluster

    study = tmp_path / "s.toml"
    study.write_text('[study]\nscenarios = ["corner-90"]\nseeds = [0, 1]\n[methods.pm]\n')
    out = tmp_path / "r.csv"
    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        argv = ["study", str(study), "--scheduler", cluster.scheduler_address, "-o", str(out)]
        assert main(argv) == 0
        assert len(cluster.scheduler.workers) == 1  # the cluster outlives the study
    assert "2 tasks to run on 1 worker" in capsys.readouterr().err
    assert [r["seed"] for r in _rows(out)] == [0, 1]


def test_killing_the_study_midway_keeps_finished_rows_and_a_rerun_does_the_rest(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    study = tmp_path / "s.toml"
    study.write_text(SMALL)
    out = tmp_path / "r.csv"
    argv = [sys.executable, "-m", "sonarmap", "study", str(study), "--workers", "1"]
    proc = subprocess.Popen([*argv, "-o", str(out)], stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if out.exists() and len(out.read_text().splitlines()) > 1:  # a task's rows are in
            break
        time.sleep(0.02)
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    proc.stderr.close()
    kept = _rows(out)
    tasks_done = {(r["scenario"], r["seed"]) for r in kept}
    assert kept and all(
        sum(1 for r in kept if (r["scenario"], r["seed"]) == t) == 3 for t in tasks_done
    )
    again = subprocess.run([*argv, "-o", str(out)], capture_output=True, text=True, check=True)
    missing = 6 - len(tasks_done)
    assert f"{missing} task{'s' if missing != 1 else ''} to run" in again.stderr or missing == 0
    rows = _rows(out)
    assert len(rows) == 18 and rows[: len(kept)] == kept


def test_an_unreachable_scheduler_is_one_line_and_leaves_no_output(tmp_path, capsys):
    import dask

    study = tmp_path / "s.toml"
    study.write_text(SMALL)
    out = tmp_path / "r.csv"
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        assert main(["study", str(study), "--scheduler", "tcp://127.0.0.1:9", "-o", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("sonarmap: error:"), err
    assert not out.exists()
