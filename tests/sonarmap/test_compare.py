"""`sonarmap compare`, `sweep`, `evaluate` and `map`: the paper's tables, end to end."""

from __future__ import annotations

import json
import math

import pytest
from simulated import serve_simulated

from sonarmap.cli import main
from sonarmap.compare import parse_range
from sonarmap.methods import ConfigError

PAPER_METHODS = {"pm", "vt", "dm", "mp", "bu", "atm_org", "atm_mod", "tbf"}
KEYS = {"method", "params", "mae_m", "cdr_o", "cdr_f", "cdr_e", "cpu_s", "n_points"}


def test_parse_range_includes_the_end():
    assert parse_range("threshold=1:4") == ("threshold", [1.0, 2.0, 3.0, 4.0])
    key, values = parse_range("threshold=0.990:1.0:0.001")
    assert key == "threshold" and len(values) == 11 and values[-1] == 1.0
    for bad in ("threshold", "threshold=1", "threshold=3:1", "t=1:2:0", "t=a:b"):
        with pytest.raises(ConfigError):
            parse_range(bad)


@pytest.fixture(scope="module")
def curved_rows():
    import io
    from contextlib import redirect_stdout

    buf = io.StringIO()
    with redirect_stdout(buf):
        assert main(["compare", "curved-surface", "--json", "--repeats", "1"]) == 0
    return json.loads(buf.getvalue())


def test_compare_curved_surface_json_has_every_paper_method_and_key(curved_rows):
    names = {row["method"] for row in curved_rows}
    assert names >= PAPER_METHODS
    for row in curved_rows:
        assert set(row) == KEYS
        assert isinstance(row["params"], dict)
        for k in ("cdr_o", "cdr_f", "cdr_e"):
            assert row[k] is None or 0.0 <= row[k] <= 1.0
        assert row["cpu_s"] >= 0 and row["n_points"] >= 0


def test_compare_cdr_of_dm_equals_vt(curved_rows):
    by = {row["method"]: row for row in curved_rows}
    assert by["dm"]["params"]["threshold"] == by["vt"]["params"]["threshold"]
    for k in ("cdr_o", "cdr_f", "cdr_e"):
        assert by["dm"][k] == by["vt"][k]
    assert by["dm"]["n_points"] <= by["vt"]["n_points"]


def test_compare_room_with_figure(tmp_path, capsys, monkeypatch):
    # (how long it takes is measured in benchmarks/, not asserted here: a shared machine's
    # timings are not a test; the room is the session's run of it, tests/simulated.py)
    serve_simulated(monkeypatch, "room")
    fig = tmp_path / "room.png"
    assert main(["compare", "room", "--figure", str(fig), "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    assert "MAE (cm)" in out and "dm" in out
    assert fig.stat().st_size > 10_000
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_sweep_balanced_selects_the_closest_cdr_pair(capsys):
    assert (
        main(["sweep", "curved-surface", "--method", "vt", "--param", "threshold=1:6", "--json"])
        == 0
    )
    rows = json.loads(capsys.readouterr().out)
    assert [r["params"]["threshold"] for r in rows] == [1, 2, 3, 4, 5, 6]
    gaps = [abs(r["cdr_f"] - r["cdr_e"]) for r in rows]
    assert (
        main(
            [
                "sweep",
                "curved-surface",
                "--method",
                "vt",
                "--param",
                "threshold=1:6",
                "--select",
                "balanced",
                "--json",
            ]
        )
        == 0
    )
    [chosen] = json.loads(capsys.readouterr().out)
    assert abs(chosen["cdr_f"] - chosen["cdr_e"]) == pytest.approx(min(gaps))


def test_map_then_evaluate_round_trip(tmp_path, capsys):
    run = tmp_path / "c.run.npz"
    out = tmp_path / "dm.map.npz"
    assert main(["simulate", "curved-surface", "-o", str(run)]) == 0
    assert main(["map", str(run), "--method", "dm", "--set", "threshold=3", "-o", str(out)]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(out), "--run", str(run), "--json"]) == 0
    [row] = json.loads(capsys.readouterr().out)
    assert set(row) == KEYS and row["method"] == "dm" and row["params"]["threshold"] == 3
    assert row["mae_m"] is not None and math.isfinite(row["mae_m"])


@pytest.mark.parametrize(
    ("argv", "needle", "code"),
    [
        (["compare", "no-such-scenario"], "no-such-scenario", 2),
        (["compare", "curved-surface", "--methods", "nope"], "no method named 'nope'", 2),
        (
            ["sweep", "curved-surface", "--method", "vt", "--param", "colour=1:2"],
            "unknown parameter",
            2,
        ),
        (["evaluate", "missing.map.npz", "--run", "curved-surface"], "missing.map.npz", 1),
    ],
)
def test_bad_input_is_one_line_and_exit_1_or_2_for_usage(argv, needle, code, capsys):
    assert main(argv) == code
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0] and "Traceback" not in err[0]


def test_sweep_figure_shows_the_whole_curve_even_with_select(tmp_path, capsys):
    fig = tmp_path / "sweep.png"
    argv = ["sweep", "curved-surface", "--method", "dm", "--param", "threshold=1:4",
            "--select", "balanced", "--figure", str(fig), "--json"]  # fmt: skip
    assert main(argv) == 0
    assert len(json.loads(capsys.readouterr().out)) == 1
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_compare_on_recorded_readings_gives_maps_and_times_without_scores(tmp_path, capsys):
    run = tmp_path / "c.run.npz"
    csv = tmp_path / "c.csv"
    assert main(["simulate", "curved-surface", "-o", str(run)]) == 0
    assert main(["convert", str(run), str(csv)]) == 0  # readings only: no truth travels
    capsys.readouterr()
    assert main(["compare", str(csv), "--methods", "pm,dm", "--json", "--repeats", "1"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["method"] for r in rows] == ["pm", "dm"]
    for r in rows:
        assert r["mae_m"] is None and r["cdr_o"] is None and r["n_points"] > 0
        assert r["cpu_s"] >= 0


def test_params_in_units_round_trips_through_configure():
    """Shown keys (``min_angle_deg``, ``max_baseline_m``) set the same config again."""
    from sonarmap.methods import configure, parameter_units, params_in_units
    from sonarmap.registry import load_registries

    reg = load_registries()
    for name in reg.methods.names():
        method = reg.methods[name]
        default = configure(method)
        import dataclasses

        shown = params_in_units(dataclasses.asdict(default), parameter_units(method))
        again = configure(method, {k: v for k, v in shown.items() if v is not None})
        for f in dataclasses.fields(default):
            a, b = getattr(default, f.name), getattr(again, f.name)
            assert a == pytest.approx(b, rel=1e-9, abs=1e-12) if isinstance(a, float) else a == b


def test_every_documented_unit_is_declared():
    """A float parameter documented 'in radians' or 'in metres' declares that unit."""
    import dataclasses
    import re

    from sonarmap.methods import parameter_units
    from sonarmap.registry import load_registries

    reg = load_registries()
    checked = 0
    for name in reg.methods.names():
        method = reg.methods[name]
        config = method.default_config()
        doc = " ".join((type(config).__doc__ or "").split())
        units = parameter_units(method)
        for f in dataclasses.fields(config):
            said = re.search(rf"(^| ){f.name} : [^:]*? in (radians|square metres|metres)\b", doc)
            if said:
                expected = {"radians": "rad", "metres": "m", "square metres": "m2"}[said.group(2)]
                assert units.get(f.name) == expected, (name, f.name)
                checked += 1
    assert checked >= 10  # the built-in methods document at least this many unit fields
