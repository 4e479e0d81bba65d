"""Closed-form checks of the echo physics (research/algorithms.md section 2.3)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarmap.readings import TransducerModel
from sonarmap.sim import SPEED_OF_SOUND, EchoKind, EchoModel, Environment, beam_pattern, trace
from sonarmap.sim.echoes import strip_fraction

POLAROID = TransducerModel.preset("polaroid-6500")
CONE = EchoModel()  # ideal cone, perfect mirrors, direct echoes and corners only
THETA0 = POLAROID.half_beamwidth


def first(env: Environment, tx, rx=None, model: EchoModel = CONE, transducer=POLAROID):
    tx = np.atleast_2d(np.asarray(tx, dtype=float))
    rx = tx if rx is None else np.atleast_2d(np.asarray(rx, dtype=float))
    return trace(env, model, transducer, tx, rx)[0]


WALL = Environment.from_wkt(["LINESTRING (-20 0, 20 0)"])


@settings(max_examples=60, deadline=None)
@given(
    d=st.floats(0.2, 9.0),
    x=st.floats(-3.0, 3.0),
    off=st.floats(-0.98, 0.98),
)
def test_wall_monostatic_path_is_twice_the_perpendicular_distance(d, x, off):
    # transducer below the wall y = 0 facing it, less than the half beamwidth off the normal
    res = first(WALL, [x, -d, math.pi / 2 + off * THETA0])
    assert res.path[0] == pytest.approx(2 * d, abs=1e-9)
    assert res.kind[0] == EchoKind.PLANE
    assert res.point[0] == pytest.approx([x, 0.0], abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    d=st.floats(0.5, 5.0),
    sep=st.floats(0.01, 0.4),
    x=st.floats(-2, 2),
    aim_t=st.floats(-0.9, 0.9),
    aim_r=st.floats(-0.9, 0.9),
)
def test_wall_bistatic_path_is_the_image_method_path(d, sep, x, aim_t, aim_r):
    t = np.array([x, -d])
    r = np.array([x + sep, -d - 0.3 * sep])
    image = np.array([t[0], -t[1]])  # T mirrored in y = 0
    q = r + (image - r) * (-r[1] / (image[1] - r[1]))  # where R -> T' crosses the wall
    ht = math.atan2(*(q - t)[::-1]) + aim_t * THETA0
    hr = math.atan2(*(q - r)[::-1]) + aim_r * THETA0
    res = first(WALL, [*t, ht], [*r, hr])
    assert res.path[0] == pytest.approx(float(np.hypot(*(image - r))), abs=1e-9)
    assert res.point[0] == pytest.approx(q, abs=1e-9)


@pytest.mark.parametrize("extra", [1.001, 1.2, 2.0])
def test_off_normal_beyond_half_beamwidth_hears_nothing(extra):
    res = first(WALL, [0.0, -1.0, math.pi / 2 + extra * THETA0])
    assert np.isinf(res.path[0]) and res.kind[0] == EchoKind.NONE


@settings(max_examples=50, deadline=None)
@given(x=st.floats(-0.3, 0.3), y=st.floats(-0.2, 0.3), aim=st.floats(-0.9, 0.9))
def test_ninety_degree_corner_returns_twice_the_vertex_distance(x, y, aim):
    v = np.array([0.0, 1.5])
    corner = Environment.from_wkt(["LINESTRING (-1.5 0, 0 1.5, 1.5 0)"])
    t = np.array([x, y])
    to_v = math.atan2(*(v - t)[::-1])
    res = first(corner, [*t, to_v + aim * THETA0])
    assert res.path[0] == pytest.approx(2 * float(np.hypot(*(v - t))), abs=1e-9)
    assert res.kind[0] == EchoKind.MULTIPATH  # the retro-reflection, not the weak tip


def test_corner_echo_needs_the_vertex_in_the_beam():
    corner = Environment.from_wkt(["LINESTRING (-1.5 0, 0 1.5, 1.5 0)"])
    # looking 30 degrees to the side of the vertex: no wall normal, no vertex in the beam
    res = first(corner, [0.0, 0.0, math.pi / 2 + math.radians(30)])
    assert np.isinf(res.path[0])


@settings(max_examples=50, deadline=None)
@given(
    cx=st.floats(-1, 1), cy=st.floats(1.0, 4.0), rho=st.floats(0.05, 0.5), aim=st.floats(-0.9, 0.9)
)
def test_cylinder_monostatic_path(cx, cy, rho, aim):
    env = Environment.from_wkt([], [(cx, cy, rho)])
    bearing = math.atan2(cy, cx)
    res = first(env, [0.0, 0.0, bearing + aim * THETA0])
    assert res.path[0] == pytest.approx(2 * (math.hypot(cx, cy) - rho), abs=1e-9)
    assert res.kind[0] == EchoKind.CYLINDER


@pytest.mark.parametrize("side", [-1.71, 1.87, 0.3, 3.0])
def test_cylinder_bistatic_path_is_the_shortest_path_via_the_surface(side):
    # the pair of sensors 1.6 m from the cylinder's axis, in direction `side`
    c, rho = np.array([0.2, 1.6]), 0.3
    env = Environment.from_wkt([], [(*c, rho)])
    centre = c + 1.6 * np.array([math.cos(side), math.sin(side)])
    half = np.array([0.075, 0.01])  # half the baseline between T and R
    t, r = centre - half, centre + half
    h = math.atan2(*(c - (t + r) / 2)[::-1])
    res = first(env, [*t, h], [*r, h])
    g = np.linspace(0, 2 * np.pi, 400_001)
    q = c + rho * np.column_stack([np.cos(g), np.sin(g)])
    brute = np.min(np.hypot(*(q - t).T) + np.hypot(*(q - r).T))
    assert res.path[0] == pytest.approx(brute, abs=1e-9)


def test_occluded_surface_is_not_seen():
    far = "LINESTRING (-3 2, 3 2)"
    # a tilted screen: its normal and its ends are outside the beam, so it is silent itself
    screen = "LINESTRING (-0.3 1.0, 0.3 1.3)"
    tx = [0.0, 0.0, math.pi / 2]
    assert first(Environment.from_wkt([far]), tx).path[0] == pytest.approx(4.0)
    assert np.isinf(first(Environment.from_wkt([far, screen]), tx).path[0])
    # a cylinder in the way: its own echo comes back instead of the wall's
    with_cyl = Environment.from_wkt([far], [(0.0, 1.0, 0.1)])
    res = first(with_cyl, tx)
    assert res.path[0] == pytest.approx(1.8) and res.kind[0] == EchoKind.CYLINDER


def test_echo_nearer_than_min_range_is_blanked():
    near = Environment.from_wkt(["LINESTRING (-1 0.1, 1 0.1)"])
    assert POLAROID.min_range > 0.1
    assert np.isinf(first(near, [0.0, 0.0, math.pi / 2]).path[0])
    ok = Environment.from_wkt(["LINESTRING (-1 0.2, 1 0.2)"])
    assert first(ok, [0.0, 0.0, math.pi / 2]).path[0] == pytest.approx(0.4)


def test_nothing_within_max_range_is_no_echo():
    far = Environment.from_wkt(["LINESTRING (-5 11, 5 11)"])
    assert np.isinf(first(far, [0.0, 0.0, math.pi / 2]).path[0])


def test_edge_diffraction_is_weak_and_narrow():
    free_end = Environment.from_wkt(["LINESTRING (0 1, 3 1.5)"])  # (0, 1) is a free end
    seen = first(free_end, [0.0, 0.0, math.pi / 2 + 0.5 * 0.6 * THETA0])
    assert seen.path[0] == pytest.approx(2.0) and seen.kind[0] == EchoKind.EDGE
    # outside the edge visibility (0.6 theta0) though inside the nominal cone: silent
    assert np.isinf(first(free_end, [0.0, 0.0, math.pi / 2 + 0.8 * THETA0]).path[0])


def test_smooth_polyline_behaves_like_the_curve():
    # a circle of radius 2 about the origin approximated by a 1-degree polyline: seen from
    # the centre, every direction is a normal, so the echo is 2 r whatever the heading
    g = np.radians(np.arange(30, 151, 1.0))
    wkt = "LINESTRING (" + ", ".join(f"{2 * math.cos(a)} {2 * math.sin(a)}" for a in g) + ")"
    arc = Environment.from_wkt([wkt])
    assert not np.any(~arc.vert_smooth[1:-1])
    heads = np.radians(np.linspace(45, 135, 37))
    res = first(arc, np.column_stack([np.zeros((37, 2)), heads]))
    assert np.all(np.abs(res.path - 4.0) < 2 * 2 * (1 - math.cos(math.radians(0.5))) + 1e-9)


@pytest.mark.parametrize("reverse", [False, True])
def test_smooth_vertices_echo_whichever_way_the_polyline_runs(reverse):
    # The 1-degree polyline of radius 2 seen from its centre with a 0.2-degree beam aimed at
    # its vertices: no segment's foot (at the half degrees) is in the beam, so each echo is a
    # smooth vertex's, at exactly 2 r, for either order of the points (normals either way).
    g = np.radians(np.arange(30, 151, 1.0))
    g = g[::-1] if reverse else g
    wkt = "LINESTRING (" + ", ".join(f"{2 * math.cos(a)} {2 * math.sin(a)}" for a in g) + ")"
    arc = Environment.from_wkt([wkt])
    narrow = dataclasses.replace(POLAROID, half_beamwidth=math.radians(0.2))
    heads = np.radians(np.arange(40, 141, 5.0))
    res = first(arc, np.column_stack([np.zeros((heads.size, 2)), heads]), transducer=narrow)
    assert np.all(res.kind == EchoKind.SMOOTH)
    np.testing.assert_allclose(res.path, 4.0, rtol=0, atol=1e-9)


def test_amplitude_model_widens_the_cone_for_near_echoes():
    model = EchoModel(mode="amplitude", beam="gaussian", detect_range=6.5, absorption=1.6)

    def spread(path: float) -> float:
        return 10 ** (-1.6 * path / 20) / path

    for d in (0.5, 3.0):
        theta_eff = THETA0 * math.sqrt(math.log(spread(2 * d) / spread(13.0)) / 2)
        inside = first(WALL, [0.0, -d, math.pi / 2 + theta_eff - 0.005], model=model)
        outside = first(WALL, [0.0, -d, math.pi / 2 + theta_eff + 0.005], model=model)
        assert inside.path[0] == pytest.approx(2 * d) and np.isinf(outside.path[0])
    assert THETA0 * math.sqrt(math.log(spread(1.0) / spread(13.0)) / 2) > math.radians(18)


def test_piston_pattern_has_its_first_null_at_the_half_beamwidth():
    th = np.radians([0.0, 5.1, 12.23])
    b = beam_pattern(np.cos(th), POLAROID, "piston")
    assert b[0] == pytest.approx(1.0)
    assert b[1] ** 2 == pytest.approx(0.5, abs=0.03)  # pulse-echo -3 dB near 5 degrees
    assert b[2] < 0.01
    assert beam_pattern(np.cos(np.radians(95.0)), POLAROID, "piston") == 0.0


def test_roughness_lets_an_oblique_wall_be_heard():
    tx = [0.0, -1.0, math.pi / 2 + 1.4 * THETA0]  # 17.5 degrees off the normal
    smooth = EchoModel(mode="amplitude", detect_range=6.5)
    rough = EchoModel(mode="amplitude", detect_range=6.5, roughness=math.radians(6))
    assert np.isinf(first(WALL, tx, model=smooth).path[0])
    res = first(WALL, tx, model=rough)
    assert res.kind[0] == EchoKind.ROUGH and 2.0 < res.path[0] < 2.0 / math.cos(1.4 * THETA0)


def test_batch_equals_one_ray_at_a_time():
    env = Environment.from_wkt(
        ["POLYGON ((0 0, 4 0, 4 3, 0 3, 0 0))", "LINESTRING (1 1, 2 1.5)"], [(3, 2, 0.2)]
    )
    model = EchoModel(mode="amplitude", roughness=math.radians(3), multipath_order=2)
    rng = np.random.default_rng(3)
    tx = np.column_stack(
        [rng.uniform(0.3, 3.7, 40), rng.uniform(0.3, 2.7, 40), rng.uniform(-3, 3, 40)]
    )
    rx = tx + np.column_stack([rng.normal(0, 0.05, 40), rng.normal(0, 0.05, 40), np.zeros(40)])
    batch = trace(env, model, POLAROID, tx, rx)[0]
    single = np.array(
        [trace(env, model, POLAROID, tx[i : i + 1], rx[i : i + 1])[0].path[0] for i in range(40)]
    )
    np.testing.assert_array_equal(batch.path, single)
    assert np.isfinite(batch.path).sum() > 10


def test_second_order_path_appears_only_with_multipath():
    # between two parallel walls, T and R aimed so that neither hears a direct echo
    env = Environment.from_wkt(["LINESTRING (-5 1, 5 1)", "LINESTRING (-5 -1, 5 -1)"])
    t, r = np.array([-1.0, 0.0]), np.array([1.0, 0.0])
    q1, q2 = np.array([-0.5, 1.0]), np.array([0.5, -1.0])  # T -> (y = 1) -> (y = -1) -> R
    tx = [*t, math.atan2(*(q1 - t)[::-1])]
    rx = [*r, math.atan2(*(q2 - r)[::-1])]
    assert np.isinf(first(env, tx, rx).path[0])
    res = first(env, tx, rx, model=EchoModel(multipath_order=2))
    assert res.kind[0] == EchoKind.MULTIPATH
    assert res.path[0] == pytest.approx(math.hypot(2.0, 4.0), abs=1e-9)
    assert res.point[0] == pytest.approx(q1, abs=1e-9)


@pytest.mark.parametrize(
    "name", ["absorption", "roughness", "edge_gain", "edge_max_range", "reflectivity"]
)
def test_echo_model_refuses_a_negative_physical_parameter(name):
    EchoModel(**{name: 0.0})  # zero is allowed
    with pytest.raises(ValueError, match=name):
        EchoModel(**{name: -0.1})


def test_default_surfaces_are_perfect_mirrors():
    # reflectivity 1: a default model's second-order echo is as strong as a direct one
    assert EchoModel().reflectivity == 1.0


def test_tvg_steps_are_those_of_a_4_bit_counter():
    for steps in (1, 16):
        assert EchoModel(tvg_steps=steps).tvg_steps == steps
    for bad in (0, 17):
        with pytest.raises(ValueError, match="tvg_steps"):
            EchoModel(tvg_steps=bad)


def _j1(x: float) -> float:
    """Bessel J1 by its power series (exact to ~1e-10 for the x < 20 used here)."""
    return sum(
        (-1) ** m * (x / 2) ** (2 * m + 1) / (math.factorial(m) * math.factorial(m + 1))
        for m in range(60)
    )


@pytest.mark.parametrize("deg", [0.5, 2.0, 5.0, 9.0, 15.0, 30.0, 60.0])
def test_piston_and_gaussian_patterns_match_their_formulas(deg):
    t = TransducerModel.preset("polaroid-6500")
    theta = math.radians(deg)
    ka = 2 * math.pi * t.frequency / SPEED_OF_SOUND * t.aperture_radius
    x = ka * math.sin(theta)
    piston = abs(2 * _j1(x) / x)
    gaussian = math.exp(-((theta / t.half_beamwidth) ** 2))
    c = math.cos(theta)
    assert beam_pattern(c, t, "piston") == pytest.approx(piston, abs=2e-4)
    assert beam_pattern(c, t, "gaussian") == pytest.approx(gaussian, abs=2e-4)
    assert beam_pattern(-c, t, "piston") == 0.0  # behind the transducer


def test_echo_kinds_are_distinct():
    # each kind its own code (an alias would file one kind's echoes under another)
    names = ["NONE", "PLANE", "MULTIPATH", "SMOOTH", "EDGE", "CYLINDER", "ROUGH", "SPURIOUS"]
    assert [k.name for k in EchoKind][: len(names)] == names
    assert len({int(k) for k in EchoKind}) == len(EchoKind.__members__)


@pytest.mark.parametrize(
    ("surface", "aim", "rough_deg"),
    [("wall", 1.1, 4.0), ("wall", 1.4, 6.0), ("wall", 2.0, 12.0), ("pole", 1.4, 10.0)],
)
def test_rough_echo_comes_from_the_nearest_facet_its_gaussian_gain_lets_be_heard(
    surface, aim, rough_deg
):
    # A rough wall (or pole of radius 0.3 m, 0.7 m away) seen obliquely: each facet facing the
    # sensor scatters back with gain exp(-delta^2 / 2 sigma^2), delta its normal's angle to the
    # line of sight, sigma the roughness. With a fixed threshold (the echo of a perfect mirror
    # at 6.5 m) and no rise time, the reading is the path to the nearest facet whose amplitude,
    # gain x beam^2 x spreading, reaches the threshold; the reference computes every facet's
    # amplitude from those formulas, written out here.
    sigma = math.radians(rough_deg)
    model = EchoModel(mode="amplitude", detect_range=6.5, roughness=sigma)
    env = WALL if surface == "wall" else Environment.from_wkt([], [(0.0, 0.0, 0.3)])
    x, y, heading = 0.0, -1.0, math.pi / 2 + aim * THETA0
    res = first(env, [x, y, heading], model=model)
    pts, nrm, two_sided = env.facets(model.facet_spacing)
    dx, dy = pts[:, 0] - x, pts[:, 1] - y
    r = np.hypot(dx, dy)
    cos_t = (dx * math.cos(heading) + dy * math.sin(heading)) / r
    toward = -(dx * nrm[:, 0] + dy * nrm[:, 1])  # (T - P) . n: a pole's facet faces T if > 0
    facing = two_sided | (toward > 0)
    delta = np.arccos(np.abs(toward) / r)

    def spread(path: np.ndarray | float) -> np.ndarray:
        return np.asarray(10 ** (-1.6 * np.asarray(path) / 20) / np.asarray(path))

    amp = np.exp(-0.5 * (delta / sigma) ** 2) * beam_pattern(cos_t, POLAROID) ** 2 * spread(2 * r)
    heard = facing & (amp >= spread(13.0))
    assert 0 < heard.sum() < 0.5 * heard.size
    assert res.kind[0] == EchoKind.ROUGH
    assert res.path[0] == pytest.approx(2 * r[heard].min(), rel=0, abs=1e-9)


def test_strip_fraction_is_the_part_of_the_first_fresnel_zone_a_facet_covers():
    # Kirchhoff: a strip of width w integrates exp(-i k x^2 (1/lT + 1/lR) / 2) over |x| <= w/2;
    # the plane's integral over all x is sqrt(2 pi / (k (1/lT + 1/lR))). Narrow strip: the ratio
    # is w sqrt((1/lT + 1/lR) / lambda); checked against the integral done numerically.
    lam = SPEED_OF_SOUND / POLAROID.frequency
    k = 2 * math.pi / lam
    for w, lt, lr in [(0.02, 1.0, 1.0), (0.015, 0.8, 1.3), (0.01, 2.5, 2.4)]:
        a = 0.5 * k * (1 / lt + 1 / lr)
        x = np.linspace(-w / 2, w / 2, 20001)
        strip = abs(np.trapezoid(np.exp(-1j * a * x**2), x))
        exact = strip / math.sqrt(math.pi / a)
        got = float(strip_fraction(np.array([w]), np.array([lt]), np.array([lr]), lam)[0])
        assert got == pytest.approx(w * math.sqrt((1 / lt + 1 / lr) / lam), rel=1e-12)
        assert got == pytest.approx(exact, rel=0.02)  # the narrow-strip limit
    assert strip_fraction(np.array([0.5]), np.array([0.3]), np.array([0.3]), lam)[0] == 1.0


def test_facet_lengths_tile_every_surface():
    env = Environment.from_wkt(["LINESTRING (0 0, 0.05 0, 0.05 1)"], [(2.0, 2.0, 0.15)])
    pts = env.facets(0.02)[0]
    lengths = env.facet_lengths(0.02)
    assert lengths.shape == (len(pts),)
    assert lengths.max() <= 0.02 + 1e-12
    assert lengths.sum() == pytest.approx(0.05 + 1.0 + 2 * math.pi * 0.15)


@pytest.mark.parametrize(("aim", "rough_deg"), [(1.2, 6.0), (1.4, 8.0)])
def test_strip_facet_echo_is_the_mirror_facets_times_its_fresnel_fraction(aim, rough_deg):
    # As the mirror-facet test above, with each facet's amplitude times the part of the first
    # Fresnel zone its 2 cm cover (facet_echo = "strip"): fewer facets are heard, and the
    # reading is the nearest of them.
    sigma = math.radians(rough_deg)
    model = EchoModel(mode="amplitude", detect_range=6.5, roughness=sigma, facet_echo="strip")
    x, y, heading = 0.0, -1.0, math.pi / 2 + aim * THETA0
    res = first(WALL, [x, y, heading], model=model)
    pts, nrm, _ = WALL.facets(model.facet_spacing)
    dx, dy = pts[:, 0] - x, pts[:, 1] - y
    r = np.hypot(dx, dy)
    cos_t = (dx * math.cos(heading) + dy * math.sin(heading)) / r
    delta = np.arccos(np.abs(dx * nrm[:, 0] + dy * nrm[:, 1]) / r)
    lam = SPEED_OF_SOUND / POLAROID.frequency
    frac = np.minimum(1.0, 0.02 * np.sqrt(2 / r / lam))
    beam = beam_pattern(cos_t, POLAROID) ** 2
    amp = np.exp(-0.5 * (delta / sigma) ** 2) * frac * beam * 10 ** (-1.6 * 2 * r / 20) / (2 * r)
    heard = amp >= 10 ** (-1.6 * 13.0 / 20) / 13.0
    mirror = first(WALL, [x, y, heading], model=dataclasses.replace(model, facet_echo="mirror"))
    assert heard.sum() > 0
    assert res.kind[0] == EchoKind.ROUGH
    assert res.path[0] == pytest.approx(2 * r[heard].min(), rel=0, abs=1e-9)
    assert res.path[0] > mirror.path[0]  # the mirror facets are heard farther off


def test_second_order_path_between_a_slanted_and_an_upright_wall():
    # T -> the wall y = x at (1, 1) -> the wall x = 3 at (3, 2) -> R. The upright wall's
    # midpoint (3, 3) lies on the slanted wall's line, so only the two walls' directions
    # (45 degrees apart, not collinear) keep this pair among the image method's sequences.
    env = Environment.from_wkt(["LINESTRING (0 0, 2 2)", "LINESTRING (3 1, 3 5)"])
    t, q1, q2, r = (
        np.array([0.5, 0.0]),
        np.array([1.0, 1.0]),
        np.array([3.0, 2.0]),
        np.array([2.5, 2.25]),
    )
    tx = [*t, math.atan2(*(q1 - t)[::-1])]
    rx = [*r, math.atan2(*(q2 - r)[::-1])]
    assert np.isinf(first(env, tx, rx).path[0])
    res = first(env, tx, rx, model=EchoModel(multipath_order=2))
    assert res.kind[0] == EchoKind.MULTIPATH
    # legs of sqrt(5) / 2, sqrt(5) and sqrt(5) / 4
    assert res.path[0] == pytest.approx(1.75 * math.sqrt(5.0), abs=1e-9)
    assert res.point[0] == pytest.approx(q1, abs=1e-9)


@pytest.mark.parametrize("order", [1, 2])
def test_a_double_bounce_at_a_shallow_corner_is_heard_at_every_multipath_order(order):
    # Two walls from different line strings meet at (0, 0) turning 15 degrees: a sharp corner
    # (not one polyline), though nearly collinear. Its double bounce is a corner echo: heard
    # with direct echoes only (order 1) and still heard when multipath is on (order 2). A
    # narrow (1 degree) beam keeps the single bounces out; the ray rises at 5 degrees off the
    # first wall and leaves the second at 2 x 15 - 5 = 25 degrees.
    narrow = dataclasses.replace(POLAROID, half_beamwidth=math.radians(1.0))
    tu, al = math.radians(15.0), math.radians(5.0)
    env = Environment.from_wkt(
        ["LINESTRING (-3 0, 0 0)", f"LINESTRING (0 0, {3 * math.cos(tu)!r} {3 * math.sin(tu)!r})"]
    )
    q1 = np.array([-1.0, 0.0])
    # the second bounce: q1 + a (cos al, sin al) on the line at angle tu through the origin
    a = math.sin(tu) / math.sin(tu - al)
    q2 = q1 + a * np.array([math.cos(al), math.sin(al)])
    t = q1 - np.array([math.cos(al), -math.sin(al)])
    out = 2 * tu - al
    r = q2 + np.array([math.cos(out), math.sin(out)])
    res = first(env, [*t, -al], [*r, out + math.pi], EchoModel(multipath_order=order), narrow)
    assert res.kind[0] == EchoKind.MULTIPATH
    assert res.path[0] == pytest.approx(1.0 + a + 1.0, abs=1e-9)
