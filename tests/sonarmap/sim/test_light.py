"""What the reference structured light sees: the [truth] table, invisible surfaces, slats."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely

import sonarmap
from sonarmap.errors import ScenarioError
from sonarmap.sim import Environment, Slats, StructuredLight, load_scenario, reference_profile

# a wall in front of the path on the left, a second one (a window, say) a little further on the
# right; the front five sensors face +y; range jitter and drop-outs draw from the seed
SCENE = """
name = "two-walls"
seed = 3
[array]
preset = "nomad200-front5"
[environment]
surfaces = ["LINESTRING (-1.5 1, 0 1)", "LINESTRING (0 1.3, 1.5 1.3)"]
[motion]
kind = "straight"
start = [-0.5, 0.0]
end = [0.5, 0.0]
step_m = 0.05
heading_deg = 90.0
[noise]
range_sigma_m = 0.002
dropout_rate = 0.05
"""

SHADE = """
name = "shade"
[environment]
surfaces = ["LINESTRING (-1.5 1, 1.5 1)"]
[motion]
kind = "straight"
start = [-0.5, 0.0]
end = [0.5, 0.0]
step_m = 0.1
heading_deg = 90.0
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def on(geom: shapely.geometry.base.BaseGeometry, line: shapely.LineString) -> float:
    """Length of ``geom`` lying on ``line`` (within 1 mm), in metres."""
    return float(geom.intersection(line.buffer(0.001)).length)


# ------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    ("table", "key", "what"),
    [
        ("bogus = 1", "truth.bogus", "unknown key"),
        ("invisible = 1", "truth.invisible", "expected a list of surface indices"),
        ("invisible = [true]", "truth.invisible[0]", "expected a surface index"),
        ("invisible = [0, 2]", "truth.invisible[1]", "out of range"),
        ("invisible = [-1]", "truth.invisible[0]", "out of range"),
        ("slats = {surface = 0}", "truth.slats", "expected a list"),
        ("slats = [3]", "truth.slats[0]", "expected a table"),
        ("slats = [{period_m = 0.1, gap_m = 0.05}]", "truth.slats[0].surface", "is required"),
        (
            "slats = [{surface = 0.0, period_m = 0.1, gap_m = 0.05}]",
            "truth.slats[0].surface",
            "expected a surface index",
        ),
        (
            "slats = [{surface = 0, period_m = 'wide', gap_m = 0.05}]",
            "truth.slats[0].period_m",
            "expected a number",
        ),
        ("slats = [{surface = 0, period_m = 0.1}]", "truth.slats[0].gap_m", "is required"),
        (
            "slats = [{surface = 0, period_m = 0.1, gap_m = 0.1}]",
            "truth.slats[0].gap_m",
            "must be < period_m",
        ),
        (
            "slats = [{surface = 0, period_m = 0.1, gap_m = 0.05, width_m = 0.1}]",
            "truth.slats[0].width_m",
            "unknown key",
        ),
    ],
)
def test_bad_truth_keys_name_the_file_and_the_key(tmp_path, table, key, what):
    path = write(tmp_path, SHADE + "[truth]\n" + table + "\n")
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    message = str(err.value)
    assert message.startswith(f"{path}: {key}: "), message
    assert what in message


def test_truth_must_be_a_table(tmp_path):
    path = write(tmp_path, "truth = 3\n" + SHADE)
    with pytest.raises(ScenarioError, match=r"s\.toml: truth: expected a table"):
        load_scenario(path)


def test_truth_keys_load(tmp_path):
    path = write(
        tmp_path,
        SCENE
        + "[truth]\ninvisible = [1]\n"
        + "slats = [{surface = 0, period_m = 0.15, gap_m = 0.05, offset_m = -0.02}]\n",
    )
    light = load_scenario(path).truth
    assert light == StructuredLight(
        invisible=(1,), slats=(Slats(surface=0, period=0.15, gap=0.05, offset=-0.02),)
    )
    assert load_scenario(write(tmp_path, SCENE, "plain.toml")).truth.sees_everything


def test_slats_and_light_check_their_values():
    with pytest.raises(ValueError, match="period"):
        Slats(surface=0, period=0.0, gap=0.0)
    with pytest.raises(ValueError, match="gap"):
        Slats(surface=0, period=0.1, gap=0.1)
    env = Environment.from_wkt(["LINESTRING (0 0, 1 0)"])
    part, param = np.zeros(3, dtype=np.int64), np.array([0.0, 0.5, 1.0])
    with pytest.raises(ValueError, match="surface index 1 out of range"):
        StructuredLight(invisible=(1,)).visible(env, part, param)


# ------------------------------------------------------------------ positions along surfaces
def test_segments_know_their_surface_and_distance_along_it():
    env = Environment.from_wkt(
        ["LINESTRING (0 0, 1 0, 1 2)", "POLYGON ((3 0, 4 0, 4 1, 3 1, 3 0))"], [(5.0, 5.0, 0.2)]
    )
    np.testing.assert_array_equal(env.seg_surface, [0, 0, 1, 1, 1, 1])
    np.testing.assert_allclose(env.seg_offset, [0.0, 1.0, 0.0, 1.0, 2.0, 3.0])


def test_slat_faces_start_every_period_from_the_offset():
    s = Slats(surface=0, period=0.2, gap=0.05, offset=0.03)
    along = np.array([0.0, 0.029, 0.03, 0.179, 0.181, 0.23, 0.38, 0.41, -0.02, -0.03])
    np.testing.assert_array_equal(
        s.seen(along), [False, False, True, True, False, True, True, False, False, True]
    )


# ------------------------------------------------------------------ the reference profile
def test_an_invisible_surface_is_missing_from_the_truth_but_not_from_the_sonar(tmp_path):
    plain = sonarmap.simulate(load_scenario(write(tmp_path, SCENE, "plain.toml")))
    glass = sonarmap.simulate(
        load_scenario(write(tmp_path, SCENE + "[truth]\ninvisible = [1]\n", "glass.toml"))
    )
    wall, window = (shapely.LineString(c) for c in ([(-1.5, 1), (0, 1)], [(0, 1.3), (1.5, 1.3)]))
    # the truth: the window is gone, the wall is untouched
    assert on(plain.truth, window) > 0.5
    assert on(glass.truth, window) == 0.0
    assert on(glass.truth, wall) == pytest.approx(on(plain.truth, wall), abs=1e-9)
    # the environment still has it
    assert shapely.equals(glass.environment, plain.environment)
    assert on(glass.environment, window) == pytest.approx(window.length)
    # the readings are the same bytes, and the window echoes: monostatic readings of the
    # sensor facing it square on are twice its distance
    a, b = plain.readings, glass.readings
    for name in ("path", "pose", "tx_pose", "rx_pose", "doi", "t"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    tx = b.tx_pose
    square = (b.tx == b.rx) & (np.abs(tx[:, 2] - math.pi / 2) < 1e-9) & (tx[:, 0] > 0.2)
    square &= np.isfinite(b.path)
    assert square.sum() >= 5
    np.testing.assert_allclose(b.path[square], 2 * (1.3 - tx[square, 1]), atol=0.02)


def test_unseen_surfaces_still_block_the_view():
    # a dark screen in front of a wall: the light sees neither
    env = Environment.from_wkt(["LINESTRING (-0.5 1, 0.5 1)", "LINESTRING (-0.2 2, 0.2 2)"])
    poses = np.array([[0.0, 0.0, math.pi / 2]])
    back = shapely.LineString([(-0.2, 2), (0.2, 2)])
    assert on(reference_profile(env, poses), back) == 0.0
    hidden = reference_profile(env, poses, light=StructuredLight(invisible=(0,)))
    assert hidden.is_empty


def test_slat_gaps_have_the_given_period(tmp_path):
    period, gap, offset = 0.2, 0.05, 0.03
    table = f"[truth]\nslats = [{{surface = 0, period_m = {period}, gap_m = {gap}, "
    table += f"offset_m = {offset}}}]\n"
    plain = sonarmap.simulate(load_scenario(write(tmp_path, SHADE, "plain.toml")))
    run = sonarmap.simulate(load_scenario(write(tmp_path, SHADE + table, "slats.toml")))
    parts = sorted(run.truth.geoms, key=lambda g: g.bounds[0])
    assert len(parts) >= 8
    start = np.array([g.bounds[0] for g in parts])
    # slat faces begin at x = -1.5 + offset + k * period (the wall starts at x = -1.5)
    k = np.round((start[1:] + 1.5 - offset) / period)
    np.testing.assert_allclose(start[1:], -1.5 + offset + k * period, atol=0.006)
    np.testing.assert_allclose(np.diff(start[1:]), period, atol=0.006)
    # faces and gaps are resolved to the 5 mm sampling: a face ends at its last sample
    inner = parts[1:-1]  # the end ones are cut by the field of view
    np.testing.assert_allclose([g.length for g in inner], period - gap, atol=0.011)
    gaps = start[2:-1] - np.array([g.bounds[2] for g in parts[1:-2]])
    np.testing.assert_allclose(gaps, gap, atol=0.011)
    # the slats cut the view of the shade, nothing else
    assert run.truth.length == pytest.approx(
        plain.truth.length * (1 - gap / period), abs=2 * period
    )
    np.testing.assert_array_equal(run.readings.path, plain.readings.path)


# ------------------------------------------------------------------ scoring against the reference
# the light misses 0.4 m in the middle of the wall (x in [-0.2, 0.2)): a slat "period" longer
# than the wall puts one gap there, s = 1.3-1.7 m along the wall from x = -1.5
GAP = "slats = [{surface = 0, period_m = 3.0, gap_m = 0.4, offset_m = 1.7}]\n"


def test_mae_and_cdr_are_scored_against_a_reference_with_a_gap(tmp_path):
    seen = sonarmap.simulate(load_scenario(write(tmp_path, SHADE + "[truth]\n" + GAP, "a.toml")))
    gap = shapely.LineString([(-0.19, 1.0), (0.19, 1.0)])
    assert on(seen.truth, gap) == 0.0
    assert on(seen.environment, gap) == pytest.approx(0.38, abs=0.003)
    spec = seen.grid
    # A perfect map of the whole wall in view, and a single point in the middle of the gap.
    xs = np.arange(-1.0, 1.0, spec.resolution) + spec.resolution / 2
    wall = sonarmap.Map(coords=np.column_stack([xs, np.ones_like(xs)]),
                        provenance=sonarmap.Provenance(method="hand"))  # fmt: skip
    point = sonarmap.Map(coords=[(0.0, 1.0)], provenance=sonarmap.Provenance(method="hand"))
    # MAE: by default to run.truth (0.2 m to the gap's edge), to the environment on request.
    assert sonarmap.evaluate(point, seen).mae == pytest.approx(0.2, abs=0.006)
    assert sonarmap.evaluate(point, seen, mae_reference="environment").mae == pytest.approx(0.0)
    # CDR against the same reference: the 40 DOIs (+y, one per 1 cm column) through the gap
    # are empty, so a map that fills them gets those 40 wrong.
    s_seen = sonarmap.evaluate(wall, seen)
    # "span": the reference bridges the gap, as the paper's fitted curved-surface profile.
    table = "[truth]\n" + GAP + 'reference = "span"\n'
    span = sonarmap.simulate(load_scenario(write(tmp_path, SHADE + table, "b.toml")))
    assert on(span.truth, gap) == pytest.approx(0.38, abs=0.003)
    assert span.truth.length == pytest.approx(seen.truth.length + 0.4, abs=0.011)
    assert sonarmap.evaluate(point, span).mae == pytest.approx(0.0, abs=1e-9)
    s_span = sonarmap.evaluate(wall, span)
    assert len(span.doi) == len(seen.doi)

    def right(sc: sonarmap.Scores) -> tuple[int, int]:
        return round(sc.cdr_f * sc.n_full), round(sc.cdr_e * sc.n_empty)

    assert s_seen.n_empty - s_span.n_empty == pytest.approx(40, abs=1)
    assert right(s_span)[0] - right(s_seen)[0] == pytest.approx(40, abs=1)  # now right
    assert right(s_span)[1] == right(s_seen)[1]  # the other empty DOIs as before
    # the readings are the same: only the reference changed
    np.testing.assert_array_equal(seen.readings.path, span.readings.path)


def test_truth_reference_key(tmp_path):
    light = load_scenario(write(tmp_path, SHADE + '[truth]\nreference = "span"\n')).truth
    assert light.reference == "span"
    assert load_scenario(write(tmp_path, SHADE, "p.toml")).truth.reference == "seen"
    path = write(tmp_path, SHADE + '[truth]\nreference = "fitted"\n', "bad.toml")
    with pytest.raises(ScenarioError, match=r"bad\.toml: truth\.reference: expected 'seen'"):
        load_scenario(path)
    with pytest.raises(ValueError, match="reference"):
        StructuredLight(reference="fitted")  # type: ignore[arg-type]


def test_builtin_scenarios_say_what_their_reference_is():
    from sonarmap.sim import resolve_scenario

    assert resolve_scenario("curved-surface").truth.reference == "span"
    for name in ("room", "room-cylinder", "corner-90"):
        assert resolve_scenario(name).truth.reference == "seen"


def test_doi_reach_key(tmp_path):
    def run(doi: str) -> sonarmap.Run:
        return sonarmap.simulate(load_scenario(write(tmp_path, SHADE + "[doi]\n" + doi)))

    assert np.all(np.isinf(run('kind = "fixed"\n').doi.reach))  # fixed: across the grid
    assert np.all(run('kind = "fixed"\nreach_m = 2.0\n').doi.reach == 2.0)
    assert np.all(run('kind = "los"\n').doi.reach == 3.05)  # from a sensor: the light's range
    assert np.all(np.isinf(run('kind = "los"\nreach_m = "grid"\n').doi.reach))
    for bad, what in (("reach_m = 0", "must be > 0"), ('reach_m = "far"', "expected a number")):
        path = write(tmp_path, SHADE + "[doi]\n" + bad + "\n", "bad.toml")
        with pytest.raises(ScenarioError, match=rf"bad\.toml: doi\.reach_m: {what}"):
            load_scenario(path)
