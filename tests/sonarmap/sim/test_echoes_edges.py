"""Echo-model edge cases the mutation run of sonarmap/sim/echoes.py found untested.

Each test derives its expectation independently of the implementation: a parameter's
documented domain, a rotation of a scene checked elsewhere, or a brute-force minimum.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonarmap.readings import TransducerModel
from sonarmap.sim import EchoKind, EchoModel, Environment, trace
from sonarmap.sim.echoes import beam_pattern

POLAROID = TransducerModel.preset("polaroid-6500")
THETA0 = POLAROID.half_beamwidth


def _first(env: Environment, tx: list[float], rx: list[float], model: EchoModel) -> tuple:
    res = trace(env, model, POLAROID, np.atleast_2d(tx), np.atleast_2d(rx))[0]
    return float(res.path[0]), int(res.kind[0])


@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_detect_range_must_be_positive_zero_included(bad: float) -> None:
    # "detect_range must be > 0": a plane heard at 0 m has no meaning
    with pytest.raises(ValueError, match="detect_range"):
        EchoModel(detect_range=bad)
    assert EchoModel(detect_range=1e-3).detect_range == 1e-3


def test_a_burst_of_one_cycle_is_allowed_and_none_is_refused() -> None:
    # "pulse_cycles must be >= 1": a single-cycle burst is the shortest one that exists
    assert EchoModel(pulse_cycles=1).pulse_cycles == 1
    with pytest.raises(ValueError, match="pulse_cycles"):
        EchoModel(pulse_cycles=0)


@pytest.mark.parametrize("db", [-120.0, 120.0])
def test_receiver_margin_takes_its_whole_range_ends_included(db: float) -> None:
    # "margin_db must be in [-120, 120]": both ends are allowed, just beyond is refused
    assert EchoModel(margin_db=db).margin_db == db
    with pytest.raises(ValueError, match="margin_db"):
        EchoModel(margin_db=float(np.nextafter(db, 2 * db)))


@pytest.mark.parametrize("name", ["tvg_exponent", "blanking", "rise_time"])
def test_receiver_parameters_refuse_a_negative_value(name: str) -> None:
    EchoModel(**{name: 0.0})  # zero is allowed: no gain ramp, no blanking, instant rise
    with pytest.raises(ValueError, match=name):
        EchoModel(**{name: -1e-6})


def test_rough_wall_is_heard_the_same_when_the_scene_is_turned_a_quarter_turn() -> None:
    # The oblique rough wall of test_echoes.test_roughness_lets_an_oblique_wall_be_heard
    # (y = 0, sensor 1 m below it, 17.5 degrees off the normal), and the same scene turned
    # by -90 degrees, (x, y) -> (y, -x): the wall is x = 0, the normal is along x, and the
    # facets' normals have no y component. The physics does not depend on the frame.
    rough = EchoModel(mode="amplitude", detect_range=6.5, roughness=math.radians(6))
    off = 1.4 * THETA0
    flat = Environment.from_wkt(["LINESTRING (-20 0, 20 0)"])
    upright = Environment.from_wkt(["LINESTRING (0 20, 0 -20)"])
    tx_flat = [0.0, -1.0, math.pi / 2 + off]
    tx_upright = [-1.0, 0.0, off]
    path_flat, kind_flat = _first(flat, tx_flat, tx_flat, rough)
    path_up, kind_up = _first(upright, tx_upright, tx_upright, rough)
    assert kind_flat == kind_up == EchoKind.ROUGH
    # a facet nearer the normal than the beam's edge, so shorter than the edge ray's path
    assert 2.0 < path_up < 2.0 / math.cos(off)
    assert path_up == pytest.approx(path_flat, rel=1e-9)


@pytest.mark.parametrize("n_cylinders", [1, 2])
def test_cylinder_bistatic_pair_one_above_the_other_is_not_taken_for_monostatic(
    n_cylinders: int,
) -> None:
    # T and R share their x (a vertical baseline): the pair is bistatic all the same, and
    # the echo is the shortest path T -> surface -> R, found by brute force on the circle.
    # R is 0.3 m farther from the cylinder than T, so the monostatic path from T,
    # 2 (|TC| - rho), would be shorter than the true one.
    c, rho = np.array([1.0, 3.0]), 0.5
    cyls = [(*c, rho)] + [(-6.0, -6.0, 0.2)] * (n_cylinders - 1)  # a second one far behind
    env = Environment.from_wkt([], cyls)
    t, r = np.array([0.0, 0.0]), np.array([0.0, -0.3])
    tx = [*t, math.atan2(*(c - t)[::-1])]
    rx = [*r, math.atan2(*(c - r)[::-1])]
    path, kind = _first(env, tx, rx, EchoModel())
    g = np.linspace(0, 2 * np.pi, 400_001)
    q = c + rho * np.column_stack([np.cos(g), np.sin(g)])
    brute = float(np.min(np.hypot(*(q - t).T) + np.hypot(*(q - r).T)))
    assert kind == EchoKind.CYLINDER
    assert path == pytest.approx(brute, abs=1e-8)
    assert path > 2 * (math.hypot(*c) - rho) + 0.2


@pytest.mark.parametrize("order", [1, 2, 3])
def test_no_multipath_echo_runs_straight_through_a_corner_vertex(order: int) -> None:
    # An L-shaped wall with its 90 degree corner X at the origin, and a wall x = -3 behind
    # it. T = (1, 0.5) aims at X; R = (0, -3) aims at B = (-3, -1.5) = X - 3 (T - X), on the
    # straight line T -> X -> B. Images of T: in y = 0, (1, -0.5); then in x = 0,
    # (-1, -0.5); then in x = -3, (-5, -0.5). Back from R, that last image gives B on
    # x = -3; from B, the line to (-1, -0.5) meets x = 0 at X only beyond the image (at
    # 1.5 times its distance), and X lies on y = 0 too: the image method's "path"
    # T -> X -> X -> B -> R of length |R - (-5, -0.5)| = hypot(5, 2.5). It is no
    # reflection: T -> X -> B is one straight leg through the corner vertex, which blocks it
    # (sonarmap.sim.occluded). No other path leaves T's beam (around X) and reaches R's
    # (around B), so the pair hears nothing at any multipath order.
    env = Environment.from_wkt(["LINESTRING (2 0, 0 0, 0 2)", "LINESTRING (-3 -4, -3 1)"])
    tx = [1.0, 0.5, math.atan2(-0.5, -1.0)]
    rx = [0.0, -3.0, math.atan2(1.5, -3.0)]
    path, _ = _first(env, tx, rx, EchoModel(multipath_order=order))
    assert math.isinf(path)


#: A room with a wall, a bent wall and a triangle inside (WKT).
_CLUTTERED = (
    "POLYGON ((0 0, 4 0, 4 3, 0 3, 0 0))",
    "LINESTRING (1 1, 2 1.5)",
    "LINESTRING (3 0.5, 3.5 1.0, 3.0 1.5)",
    "POLYGON ((2 2, 2.5 2, 2.5 2.5, 2 2))",
)


def test_third_order_paths_parallel_to_a_wall_raise_no_overflow() -> None:
    # 40 random monostatic sensors: some candidate legs run parallel to a wall (u = inf);
    # they are dropped, and computing their bounce point must not overflow (the suite turns
    # a RuntimeWarning into an error; seed 0 raised one before session 5's fix)
    import shapely

    rng = np.random.default_rng(0)
    env = Environment.from_wkt(list(_CLUTTERED), [])
    m = 40
    tx = np.column_stack(
        [rng.uniform(0.1, 3.9, m), rng.uniform(0.1, 2.9, m), rng.uniform(-3.2, 3.2, m)]
    )
    res = trace(env, EchoModel(multipath_order=3), POLAROID, tx, tx.copy())[0]
    heard = np.isfinite(res.path)
    assert heard.any()
    # a heard echo is at least twice the sensor's distance to the nearest surface
    shapes = [shapely.from_wkt(w) for w in _CLUTTERED]
    walls = shapely.union_all([g.boundary if g.geom_type == "Polygon" else g for g in shapes])
    nearest = shapely.distance(shapely.points(tx[heard, :2]), walls)
    assert np.all(res.path[heard] >= 2.0 * nearest - 1e-9)


def _j1_series(x: float) -> float:
    """Bessel J1 by its power series, sum of (-1)^m (x/2)^(2m+1) / (m! (m+1)!)."""
    return math.fsum(
        (-1) ** m * (x / 2) ** (2 * m + 1) / (math.factorial(m) * math.factorial(m + 1))
        for m in range(80)
    )


def test_piston_beam_pattern_is_the_bessel_formula():
    """|2 J1(k a sin t) / (k a sin t)| (the docstring's formula), J1 from its power series,
    at angles off the table's nodes; 1 on the axis and 0 behind."""
    from sonarmap.sim.echoes import SPEED_OF_SOUND, beam_pattern

    tr = TransducerModel(half_beamwidth=0.2, min_range=0.1, max_range=5.0)
    ka = 2 * math.pi * tr.frequency / SPEED_OF_SOUND * tr.aperture_radius
    theta = np.array([0.013, 0.05, 0.11, 0.2, 0.33, 0.5, 0.8, 1.2])
    got = beam_pattern(np.cos(theta), tr, "piston")
    want = [abs(2 * _j1_series(ka * math.sin(t)) / (ka * math.sin(t))) for t in theta]
    np.testing.assert_allclose(got, want, rtol=0, atol=2e-5)
    assert beam_pattern(1.0, tr, "piston") == 1.0
    assert beam_pattern(-0.3, tr, "piston") == 0.0


def test_two_bounce_sequences_leave_out_a_nearly_collinear_pair_apart_along_x():
    """Two parallel walls 5 cm apart across, 1.5 m along x: nearly collinear (no turn, an offset
    of 0.05 m <= sin(20 deg) x 1.5 m between their middles), so no two-bounce sequence pairs
    them; 1 m across instead, they face each other and are paired both ways."""
    from sonarmap.sim.echoes import _sequences

    def pairs(env):
        seqs = dict(_sequences(env, 2))
        return sorted(map(tuple, seqs.get(2, np.zeros((0, 2), dtype=int)).tolist()))

    near = Environment.from_wkt(["LINESTRING (0 0, 1 0)", "LINESTRING (1.5 0.05, 2.5 0.05)"])
    assert pairs(near) == []
    apart = Environment.from_wkt(["LINESTRING (0 0, 1 0)", "LINESTRING (1.5 1, 2.5 1)"])
    assert pairs(apart) == [(0, 1), (1, 0)]


@pytest.mark.parametrize("side", [-1.0, 1.0], ids=["below", "above"])
def test_rough_wall_in_the_cone_model_is_heard_only_from_facets_within_the_roughness(side):
    """Cone model: the wall y = 0 seen from 1 m below (or above, mirrored: either side of
    the wall's normal), aimed 1.4 half beamwidths off its
    normal, so the specular foot is outside the cone and the facets in it lie 0.4 to 2.4 half
    beamwidths off the normal (a monostatic facet's tilt to the bisector is its angle off the
    normal). With a roughness of 0.6 half beamwidths the first facet in the cone is heard, at a
    path between 2 / cos(0.4 theta0) and 2 / cos(0.6 theta0); with 0.3, none is."""
    flat = Environment.from_wkt(["LINESTRING (-20 0, 20 0)"])
    tx = [0.0, side, -side * (math.pi / 2 + 1.4 * THETA0)]
    heard = EchoModel(roughness=0.6 * THETA0, facet_spacing=0.002)
    path, kind = _first(flat, tx, tx, heard)
    assert kind == EchoKind.ROUGH
    assert 2.0 / math.cos(0.4 * THETA0) - 0.005 < path < 2.0 / math.cos(0.6 * THETA0)
    path, kind = _first(flat, tx, tx, EchoModel(roughness=0.3 * THETA0, facet_spacing=0.002))
    assert kind != EchoKind.ROUGH


def test_cone_beam_pattern_includes_its_half_beamwidth() -> None:
    # "1 inside the half beamwidth": the edge itself is inside, as for the detector's cut-off
    edge = math.cos(THETA0)
    got = beam_pattern(np.array([edge, np.nextafter(edge, 0.0), 1.0, 0.0]), POLAROID, "cone")
    assert got.tolist() == [1.0, 0.0, 1.0, 0.0]


@pytest.mark.parametrize(
    "model",
    [
        EchoModel(roughness=0.2, facet_spacing=0.02),
        EchoModel(mode="amplitude", roughness=0.2, facet_spacing=0.02, facet_echo="strip"),
    ],
    ids=["cone", "amplitude-strip"],
)
def test_rough_wall_echo_is_reciprocal_when_transmitter_and_receiver_swap(model) -> None:
    # Helmholtz reciprocity: a facet's specular deviation (the bisector of the directions to
    # T and R), its strip fraction (1/l_T + 1/l_R) and the two beam patterns' product are
    # symmetric in T and R, so swapping them must give every reading again, bit for bit
    env = Environment.from_wkt(["LINESTRING (-3 0, 3 0)"])
    rng = np.random.default_rng(3)
    m = 120
    t = np.column_stack([rng.uniform(-1, 1, m), rng.uniform(0.5, 2.0, m)])
    ang = rng.uniform(0, 2 * np.pi, m)
    r = t + rng.uniform(0.2, 0.8, m)[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
    r[:, 1] = np.abs(r[:, 1]) + 0.3  # both above the wall, facing down within 35 degrees
    tp = np.column_stack([t, -np.pi / 2 + rng.uniform(-0.6, 0.6, m)])
    rp = np.column_stack([r, -np.pi / 2 + rng.uniform(-0.6, 0.6, m)])
    forth = trace(env, model, POLAROID, tp, rp)[0]
    back = trace(env, model, POLAROID, rp, tp)[0]
    heard = np.isfinite(forth.path)
    assert 0.2 * m < heard.sum() < m  # some pairs hear the wall, not every one
    assert np.array_equal(forth.path, back.path)
    assert np.array_equal(forth.kind, back.kind)
    assert (forth.kind == EchoKind.ROUGH).sum() > 0.1 * m  # many are facet echoes
