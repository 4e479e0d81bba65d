"""Triangulation-based fusion (paper section 3.7, research/algorithms.md section 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from sonarmap_plugins import tbf

import sonarmap as sm
from sonarmap.arcs import ArcSet
from sonarmap.grid import GridSpec
from sonarmap.methods import ConfigError, MethodContext, configure
from sonarmap.triangulation import (
    TriangulationFailure,
    fuse_by_reading,
    scan_index,
    triangulate_arcs,
    window_pairs,
)

HALF_BEAM = math.radians(12.5)
WORLD = GridSpec(origin=(-3.0, -1.0), resolution=0.01, shape=(300, 700))
F = TriangulationFailure


def seen_from(target, tx, *, offsets=None, half=HALF_BEAM):
    """Circular arcs of a point target seen from transmitters ``tx``, each beam pointing
    ``offset`` (radians) away from the target."""
    target = np.asarray(target, dtype=float)
    tx = np.asarray(tx, dtype=float).reshape(-1, 2)
    d = target - tx
    bearing = np.arctan2(d[:, 1], d[:, 0])
    heading = bearing + (0.0 if offsets is None else np.asarray(offsets))
    return ArcSet.from_arrays(
        tx_xy=tx,
        path=2.0 * np.hypot(d[:, 0], d[:, 1]),
        phi_lo=heading - half,
        phi_hi=heading + half,
        tx_heading=heading,
        rx_heading=heading,
    )


# ------------------------------------------------------------------ pair triangulation
def test_point_target_from_two_poses_triangulates_within_1e_9():
    target = (0.37, 1.21)
    arcs = seen_from(target, [[0.0, 0.0], [0.3, 0.05]], offsets=[0.1, -0.15])
    tri = triangulate_arcs(arcs, [[0, 1], [1, 0]])
    assert tri.ok.all()
    assert np.abs(tri.points - target).max() < 1e-9


@settings(max_examples=80, deadline=None)
@given(
    x=st.floats(-1.0, 1.0),
    y=st.floats(0.4, 2.5),
    b=st.floats(0.1, 0.6),
    direction=st.floats(-math.pi, math.pi),
    o1=st.floats(-0.2, 0.2),
    o2=st.floats(-0.2, 0.2),
)
# Found by the explore profile (seed 725164888): a 0.6 m baseline (the limit) along 1.484375 rad
# lies one ulp beyond 0.6 m once the second sensor's position is rounded, so C2 rejects it.
@example(x=0.0, y=0.5, b=0.6, direction=1.484375, o1=0.0, o2=0.0)
def test_triangulation_recovers_any_well_conditioned_point_target(x, y, b, direction, o1, o2):
    t0 = np.array([0.0, 0.0])
    t1 = t0 + b * np.array([math.cos(direction), math.sin(direction)])
    target = np.array([x, y])
    ti, tj = target - t0, target - t1
    gamma = abs(sm.wrap_angle(math.atan2(ti[1], ti[0]) - math.atan2(tj[1], tj[0])))
    assume(gamma > math.radians(10.0))
    arcs = seen_from(target, [t0, t1], offsets=[o1, o2])
    tri = triangulate_arcs(arcs, [[0, 1]], min_baseline=0.05, max_sigma=1.0)
    # The mirror candidate lies behind one of the sensors unless both see it: then the
    # pair is ambiguous, never wrong.
    if tri.ok[0]:
        assert np.abs(tri.points[0] - target).max() < 1e-9
        assert tri.gamma[0] == pytest.approx(gamma, abs=1e-9)
    elif float(np.hypot(*(t1 - t0))) > 0.6:  # the rounded positions: beyond the limit
        assert tri.reason[0] == F.BASELINE
    else:
        assert tri.reason[0] == F.AMBIGUOUS


def test_each_validity_test_rejects_its_case():
    target = np.array([0.0, 1.0])
    cases = {
        F.BASELINE: seen_from(target, [[0.0, 0.0], [0.05, 0.0]]),  # C2, too short
        F.TRIANGLE: ArcSet.from_arrays(  # C3: |r_i - r_j| > b + 3 sigma
            tx_xy=[[0.0, 0.0], [0.3, 0.0]], path=[2.0, 2.8], phi_lo=[1.3, 1.3], phi_hi=[1.8, 1.8]
        ),
        F.BEAM: seen_from(target, [[0.0, 0.0], [0.3, 0.0]], offsets=[0.0, 0.5]),  # C4
        F.CONDITIONING: seen_from([0.0, 4.0], [[0.0, 0.0], [0.2, 0.0]]),  # C5, gamma ~ 3 deg
    }
    # C4 ambiguous: both sensors look along their baseline, so both mirror candidates
    # lie inside both beams.
    cases[F.AMBIGUOUS] = seen_from([1.0, 0.02], [[0.0, 0.0], [0.3, 0.0]])
    long_base = seen_from(target, [[-0.4, 0.0], [0.4, 0.0]])  # C2, too long (0.8 m)
    for reason, arcs in [*cases.items(), (F.BASELINE, long_base)]:
        tri = triangulate_arcs(arcs, [[0, 1]])
        assert not tri.ok[0]
        assert tri.reason[0] == reason, reason.name
    bistatic = ArcSet.from_arrays(
        tx_xy=[[0.0, 0.0], [0.3, 0.0]],
        rx_xy=[[0.09, 0.0], [0.3, 0.0]],
        path=[2.0, 2.0],
        phi_lo=[1.3, 1.3],
        phi_hi=[1.8, 1.8],
    )
    assert triangulate_arcs(bistatic, [[0, 1]]).reason[0] == F.NOT_CIRCULAR


def test_triangulation_covariance_follows_the_angle_at_the_target():
    arcs = seen_from([0.0, 1.0], [[-0.15, 0.0], [0.15, 0.0]])
    tri = triangulate_arcs(arcs, [[0, 1]], range_sigma=0.01)
    gamma = 2.0 * math.atan(0.15)
    # trace Sigma_P = 2 sigma^2 / sin^2 gamma, and the range error is mostly along y.
    assert np.trace(tri.cov[0]) == pytest.approx(2e-4 / math.sin(gamma) ** 2, rel=1e-9)
    assert tri.cov[0, 0, 0] > tri.cov[0, 1, 1]


def test_circles_that_just_miss_pass_the_triangle_test_within_3_sigma():
    # Transmitters one behind the other on the line of sight; the ranges differ by the
    # baseline plus 1 mm (inside 3 sigma = 6 mm) or plus 1 cm (outside).
    def pair(r2):
        return ArcSet.from_arrays(
            tx_xy=[[0.0, 0.0], [0.0, 0.3]],
            path=[2.0, 2.0 * r2],
            phi_lo=[math.pi / 2 - HALF_BEAM] * 2,
            phi_hi=[math.pi / 2 + HALF_BEAM] * 2,
        )

    near = triangulate_arcs(pair(0.699), [[0, 1]], range_sigma=0.002)
    # Clamped onto the line of centres, the point is ill-conditioned (gamma = 0): C5 fails.
    assert near.reason[0] == F.CONDITIONING
    assert np.allclose(near.points[0], [0.0, 1.0], atol=0.003)
    assert triangulate_arcs(pair(0.69), [[0, 1]], range_sigma=0.002).reason[0] == F.TRIANGLE


# ------------------------------------------------------------------ scans, windows, fusion
def test_scan_index_groups_firings_into_sweeps():
    sensors = sm.SensorArray.preset("nomad200-front3")
    # Two sweeps at one pose; the second firing of a sweep is heard twice (bistatic).
    t = [0.0, 0.1, 0.1, 0.2, 0.3, 0.4, 0.5]
    tx = [0, 1, 1, 2, 0, 1, 2]
    rx = [0, 1, 2, 2, 0, 1, 2]
    r = sm.Readings.from_robot(
        sensors=sensors, t=t, tx=tx, rx=rx, pose=np.zeros((7, 3)), path=np.ones(7)
    )
    assert scan_index(r).tolist() == [0, 0, 0, 0, 1, 1, 1]
    shuffled = r.take([4, 0, 6, 1, 2, 5, 3])
    assert scan_index(shuffled).tolist() == [1, 0, 1, 0, 0, 1, 0]


@settings(max_examples=60, deadline=None)
@given(scan=st.lists(st.integers(0, 12), max_size=40), columns=st.integers(1, 6))
def test_window_pairs_are_exactly_the_pairs_within_a_window(scan, columns):
    s = np.asarray(scan, dtype=np.int64)
    pairs = window_pairs(s, columns)
    got = {tuple(sorted(p)) for p in pairs.tolist()}
    assert len(got) == len(pairs)  # no pair twice
    want = {
        (p, q)
        for p in range(len(s))
        for q in range(p + 1, len(s))
        if abs(int(s[p]) - int(s[q])) <= columns - 1
    }
    assert got == want
    assert np.all(s[pairs[:, 0]] <= s[pairs[:, 1]]) if len(pairs) else True


@settings(max_examples=60, deadline=None)
@given(
    pairs=st.lists(
        st.tuples(st.integers(0, 7), st.integers(0, 7)).filter(lambda p: p[0] != p[1]),
        max_size=30,
    ),
    data=st.data(),
)
def test_fuse_by_reading_counts_and_spreads(pairs, data):
    pr = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    pts = data.draw(hnp.arrays(np.float64, (len(pr), 2), elements=st.floats(-3.0, 3.0)))
    scale = data.draw(hnp.arrays(np.float64, (len(pr), 1, 1), elements=st.floats(1.0, 2.0)))
    cov = np.broadcast_to(np.eye(2), (len(pr), 2, 2)) * scale
    fused = fuse_by_reading(pr, pts, cov, 8)
    for k in range(8):
        mine = pts[(pr[:, 0] == k) | (pr[:, 1] == k)]
        assert fused.n_t[k] == len(mine)
        if len(mine) == 0:
            assert np.isnan(fused.deviation[k]) and np.isnan(fused.diameter[k])
            continue
        mean = mine.mean(axis=0)
        assert np.allclose(fused.points[k], mean)
        assert fused.deviation[k] == pytest.approx(np.hypot(*(mine - mean).T).max())
        diam = max(np.hypot(*(a - b)) for a in mine for b in mine)
        assert fused.diameter[k] == pytest.approx(diam)


# ------------------------------------------------------------------ a pass along a wall and a pole
# (gm.wall_pole_pass, tests/plugins/conftest.py)
def test_tbf_classifies_pole_readings_edge_like_and_wall_readings_not(gm):
    readings, label = gm.wall_pole_pass()
    arcs = sm.arcs_from_readings(readings)
    result = tbf.analyse(arcs, tbf.TBFConfig(), readings=readings)
    lab = label[arcs.source[result.arc]]
    wall, pole = lab == 1, lab == 2
    assert wall.sum() >= 50 and pole.sum() >= 20
    assert np.all(result.fused.n_t[pole] >= 2) and np.all(result.fused.n_t[wall] >= 2)
    assert result.edge[pole].all()
    assert not result.edge[wall].any()
    # Noise-free, the pole readings triangulate onto the pole itself.
    assert np.abs(result.fused.points[pole] - gm.POLE).max() < 1e-9
    # The mean-based spread of research/algorithms.md is weaker at the ends of the wall,
    # where a reading has partners on one side only.
    weaker = tbf.analyse(arcs, tbf.TBFConfig(deviation="mean"), readings=readings)
    assert weaker.edge[pole].all() and 0 < weaker.edge[wall].sum() < wall.sum() / 4


def test_tbf_maps_all_triangulation_points_or_only_edges(gm):
    readings, _ = gm.wall_pole_pass()
    arcs = sm.arcs_from_readings(readings)
    method = tbf.TBF()
    ctx = MethodContext(spec=WORLD, readings=readings)
    every = method.build(arcs, method.default_config(), context=ctx)
    edges = method.build(arcs, tbf.TBFConfig(edges_only=True), context=ctx)
    assert len(edges.coords) < len(every.coords)
    assert np.abs(edges.coords - gm.POLE).max() < 1e-9
    # Wall points sit at most the sagitta of the widest baseline in front of the wall.
    wall_points = every.coords[np.abs(every.coords - gm.POLE).max(axis=1) > 1e-6]
    assert len(wall_points) >= 50
    assert np.all(np.abs(wall_points[:, 1] - 1.0) < 0.02)
    assert every.landmarks is None
    strict = method.build(arcs, tbf.TBFConfig(min_triangulations=15), context=ctx)
    assert len(strict.coords) < len(every.coords)


def test_tbf_uses_only_the_sliding_window(gm):
    readings, _ = gm.wall_pole_pass()
    arcs = sm.arcs_from_readings(readings)
    narrow = tbf.analyse(arcs, tbf.TBFConfig(columns=4), readings=readings)
    wide = tbf.analyse(arcs, tbf.TBFConfig(columns=20), readings=readings)
    for res, cols in ((narrow, 4), (wide, 20)):
        scan = dict(zip(res.arc.tolist(), res.scan.tolist(), strict=True))
        gap = [abs(scan[i] - scan[j]) for i, j in res.triangulation.pairs.tolist()]
        assert max(gap) == cols - 1
    assert narrow.fused.n_t.sum() < wide.fused.n_t.sum()


def test_tbf_without_readings_groups_the_arcs_in_their_own_order(gm):
    readings, label = gm.wall_pole_pass()
    arcs = sm.arcs_from_readings(readings)
    result = tbf.analyse(arcs, tbf.TBFConfig(), readings=None)
    # Each scan is a run of arcs with increasing transmitter index.
    tx = arcs.tx[result.arc]
    same = result.scan[1:] == result.scan[:-1]
    assert np.all(tx[1:][same] > tx[:-1][same])
    assert np.all(np.diff(result.scan) >= 0)
    lab = label[arcs.source[result.arc]]
    assert result.edge[lab == 2].all() and not result.edge[lab == 1].any()


def test_tbf_tracker_landmarks_beat_the_raw_edge_points_on_a_noisy_run(gm):
    poles = [(-1.0, 0.8), (-0.2, 0.55), (0.6, 0.9), (1.5, 0.7)]
    truth = np.asarray(poles)
    raw_sq, lm_sq = [], []
    for seed in range(3):
        readings, _ = gm.wall_pole_pass(sigma=0.005, seed=seed, poles=poles, wall=False)
        arcs = sm.arcs_from_readings(readings)
        config = tbf.TBFConfig(range_sigma=0.005, edges_only=True, track=True)
        m = tbf.TBF().build(arcs, config, context=MethodContext(spec=WORLD, readings=readings))
        assert m.landmarks is not None and len(m.landmarks) == len(poles)
        raw = np.min(np.hypot(*(m.coords[:, None, :] - truth[None]).transpose(2, 0, 1)), axis=1)
        lm = np.min(
            np.hypot(*(m.landmarks.xy[:, None, :] - truth[None]).transpose(2, 0, 1)), axis=1
        )
        raw_sq.append(raw**2)
        lm_sq.append(lm**2)
        assert np.all(m.landmarks.hits >= config.track_confirm)
        assert np.all(np.linalg.eigvalsh(m.landmarks.cov) > 0)
    rms_raw = float(np.sqrt(np.mean(np.concatenate(raw_sq))))
    rms_lm = float(np.sqrt(np.mean(np.concatenate(lm_sq))))
    print(
        f"RMS to the true edges: raw TBF edge points {rms_raw * 1000:.2f} mm, "
        f"tracked landmarks {rms_lm * 1000:.2f} mm"
    )
    assert rms_lm < rms_raw


# ------------------------------------------------------------------ plugin contract
def test_tbf_config_defaults_and_validation():
    method = tbf.TBF()
    c = method.default_config()
    assert (c.columns, c.min_triangulations, c.edges_only, c.track) == (20, 2, False, False)
    assert configure(method, {"min_angle_deg": 10}).min_angle == pytest.approx(math.radians(10))
    assert configure(method, {"min_triangulations": "4"}).min_triangulations == 4
    for bad in (
        {"columns": 0},
        {"min_triangulations": 0},
        {"max_deviation": -1.0},
        {"min_baseline": 0.7},
        {"deviation": "median"},
    ):
        with pytest.raises(ConfigError):
            configure(method, bad)


def test_sonarmap_register_methods_registers_tbf():
    pm = sm.plugin_manager(entry_points=False, plugins=[tbf])
    methods = sm.load_registries(pm).methods
    assert methods.names() == ["tbf"]
    assert isinstance(methods["tbf"], sm.MapMethod)
    assert methods["tbf"].kind == "vector"


def test_tbf_is_installed_through_the_entry_point():
    assert sm.load_registries().methods.provider("tbf") == "plugin 'tbf'"


# ------------------------------------------------------------------ the paper's finding


#: Since the rough facets' echoes are as loud as their size allows (docs/simulator.md, How
#: loud a facet is), the curved surface has the paper's arc count but fewer elliptical arcs,
#: and ATM-mod's medians cover fewer rays than TBF's points.
ATM_MOD_SPARSER = (
    "measured with the facets' physical-optics amplitude (seed 1): curved-surface CDR_O "
    "ATM-mod 0.507 below TBF 0.540 (319 arcs, 118 elliptical; before 535, 314: ATM-mod 0.617, "
    "TBF 0.543); seed 0: 0.523 against 0.527 (docs/reproduction.md, F5)"
)


@pytest.mark.slow
@pytest.mark.parametrize(
    "name",
    [
        pytest.param(
            "curved-surface", marks=pytest.mark.xfail(strict=True, reason=ATM_MOD_SPARSER)
        ),
        "room",
        "room-cylinder",
    ],
)
def test_tbf_has_the_lowest_overall_cdr_of_all_methods(gm, name):
    """Paper Tables 1, 7 and 8: TBF's sparse map gives the lowest CDR_O."""
    from sonarmap.compare import compare

    arcs, run = gm.scenario(name)
    methods = sm.load_registries().methods
    results = compare(run, methods, arcs=arcs, repeats=1)
    cdr = {r.method: r.scores.cdr_o for r in results}
    print(name, {k: round(v, 3) for k, v in cdr.items()})
    others = [v for k, v in cdr.items() if k != "tbf"]
    assert {"pm", "atm_org", "atm_mod", "tbf"} <= set(cdr)
    assert cdr["tbf"] < min(others)


def test_edge_like_is_a_spread_at_most_the_limit():
    # item 0 triangulated twice, 0.5 m apart (diameter 0.5, largest distance from the mean
    # 0.25); item 1 once (spread 0); item 2 never: never edge-like
    pairs = np.array([[0, 1], [0, 3]])
    points = np.array([[0.0, 0.0], [0.5, 0.0]])
    fused = fuse_by_reading(pairs, points, np.broadcast_to(np.eye(2), (2, 2, 2)), 4)
    assert fused.n_t.tolist() == [2, 1, 0, 1]
    assert fused.edge_like(0.5).tolist() == [True, True, False, True]  # "at most": inclusive
    assert fused.edge_like(0.4999).tolist() == [False, True, False, True]
    assert fused.edge_like(0.25, measure="mean").tolist() == [True, True, False, True]
    assert fused.edge_like(0.2499, measure="mean").tolist() == [False, True, False, True]


def test_fused_covariance_is_the_mean_of_the_triangulations():
    pairs = np.array([[0, 1], [0, 2]])
    cov = np.array([[[1.0, 0.0], [0.0, 2.0]], [[3.0, 0.5], [0.5, 4.0]]])
    fused = fuse_by_reading(pairs, np.array([[0.0, 0.0], [1.0, 1.0]]), cov, 3)
    np.testing.assert_allclose(fused.cov[0], [[2.0, 0.25], [0.25, 3.0]])  # two, averaged
    np.testing.assert_allclose(fused.cov[1], cov[0])
    np.testing.assert_allclose(fused.cov[2], cov[1])
    np.testing.assert_allclose(fused.points[0], [0.5, 0.5])


def test_scan_index_starts_a_sweep_when_the_transmitter_index_does_not_grow():
    # firings by transmitter 0, 1, 2, then 1, 2 (a sweep that restarts at 1), then 2, then 2
    tx = [0, 1, 2, 1, 2, 2, 2]
    readings = sm.Readings.from_robot(
        sensors=sm.SensorArray.preset("nomad200-front3"),
        t=np.arange(7.0),
        tx=tx,
        rx=tx,
        pose=np.zeros((7, 3)),
        path=np.ones(7),
    )
    assert scan_index(readings).tolist() == [0, 0, 0, 1, 1, 2, 3]


def test_a_good_pair_reports_failure_code_0_ok():
    # "TriangulationFailure code of the first failed test (0 where ok)"
    arcs = sm.ArcSet.from_arrays(
        tx_xy=[[-0.1, 0.0], [0.1, 0.0]],
        path=[2 * math.hypot(0.1, 1.0)] * 2,
        phi_lo=[1.2, 1.2],
        phi_hi=[1.95, 1.95],
    )
    result = triangulate_arcs(arcs, [[0, 1]])
    assert result.ok.tolist() == [True]
    assert result.reason.tolist() == [0] and result.reason[0] == TriangulationFailure.OK


def test_tbf_scans_of_hand_made_arcs_are_numbered_from_0():
    arcs = sm.ArcSet.from_arrays(
        tx_xy=[[-0.1, 0.0], [0.1, 0.0], [0.3, 0.0]],
        path=[2.0, 2.0, 2.0],
        phi_lo=[1.3, 1.3, 1.3],
        phi_hi=[1.8, 1.8, 1.8],
    )
    result = tbf.analyse(arcs, tbf.TBFConfig())
    # tx is -1 for every hand-made arc: a new scan each, numbered 0, 1, 2
    assert result.scan.tolist() == list(range(len(result.scan)))


def test_tbf_max_baseline_limit_is_inclusive():
    assert tbf.TBFConfig(max_baseline=100.0).max_baseline == 100.0
    with pytest.raises(ConfigError, match="max_baseline"):
        tbf.TBFConfig(max_baseline=100.5)


@pytest.mark.parametrize(
    ("name", "top", "beyond"),
    [
        ("min_baseline", 100.0, 100.5),
        ("min_triangulations", 10_000, 10_001),
        ("max_deviation", 100.0, 100.5),
        ("max_sigma", 100.0, 100.5),
    ],
)
def test_tbf_upper_limits_are_inclusive(name, top, beyond):
    # the documented ranges: min_baseline [0, 100] m (and at most max_baseline, so that is
    # raised to its own top here), min_triangulations 1-10000,
    # max_deviation and max_sigma (0, 100] m
    room = {"max_baseline": 100.0} if name == "min_baseline" else {}
    assert getattr(tbf.TBFConfig(**room, **{name: top}), name) == top
    with pytest.raises(ConfigError, match=name):
        tbf.TBFConfig(**room, **{name: beyond})


def test_tbf_defaults_gate_at_99_percent_and_allow_equal_baseline_limits():
    # the tracker's gate is the chi-square 99 % quantile with 2 degrees of freedom,
    # -2 ln(0.01); min_baseline may equal max_baseline (need min <= max)
    assert tbf.TBFConfig().track_gate == pytest.approx(-2.0 * math.log(0.01), rel=1e-12)
    assert tbf.TBFConfig(min_baseline=0.6, max_baseline=0.6).min_baseline == 0.6


def test_tbf_max_sigma_must_be_positive():
    assert tbf.TBFConfig(max_sigma=1e-6).max_sigma == 1e-6
    with pytest.raises(ConfigError, match="max_sigma"):
        tbf.TBFConfig(max_sigma=0.0)


def test_tbf_range_sigma_must_be_positive():
    assert tbf.TBFConfig(range_sigma=1e-6).range_sigma == 1e-6
    for bad in (0.0, -0.001):
        with pytest.raises(ConfigError, match="range_sigma"):
            tbf.TBFConfig(range_sigma=bad)


def test_internally_tangent_circles_meet_at_an_angle_of_zero():
    """Circles of radii 1 and 0.7 m whose centres lie 0.3 m apart along a direction u touch at
    T_i + u, where both sight lines run along u: the angle there is ~0 (never NaN from a cosine
    rounded above 1), and the pair fails the conditioning test (C5)."""
    from sonarmap.triangulation import TriangulationFailure, triangulate_arcs

    for th in np.linspace(0.01, 1.5, 40):
        u = np.array([math.cos(th), math.sin(th)])
        arcs = ArcSet.from_arrays(tx_xy=[[0.0, 0.0], 0.3 * u], path=[2.0, 1.4],
                                  phi_lo=[th - 0.2] * 2, phi_hi=[th + 0.2] * 2)  # fmt: skip
        t = triangulate_arcs(arcs, [[0, 1]], min_angle=0.0)
        assert 0.0 <= t.gamma[0] < 1e-6, th  # 0 but for the rounding of h = sqrt(~0)
        assert t.reason[0] == TriangulationFailure.CONDITIONING


def test_a_window_holds_at_least_one_scan():
    assert window_pairs([0, 0, 1], 1).tolist() == [[0, 1]]  # one scan: its own pairs only
    for bad in (0, -1):
        with pytest.raises(ValueError, match="columns must be >= 1"):
            window_pairs([0, 0, 1], bad)


@pytest.mark.parametrize("margin", [0.0, 0.8, 1.2])
def test_beams_hold_the_directions_within_their_widened_half_width(margin):
    """C4's beam test without trigonometry against its angle form, for beams narrower and
    wider than a half turn (a 2 rad arc widened by 0.8 or 1.2 rad each side), directions all
    round at 0.5 to 3 m."""
    from sonarmap.triangulation import _Beams

    arcs = ArcSet.from_arrays(tx_xy=[[0.0, 0.0]], path=[2.0], phi_lo=[0.3], phi_hi=[2.3])
    ang = np.linspace(-math.pi, math.pi, 721)[:-1] + 1e-3
    length = np.tile([0.5, 1.0, 3.0], 240)
    vx, vy = length * np.cos(ang), length * np.sin(ang)
    beam = _Beams.of(arcs, margin).take(np.zeros(ang.shape[0], dtype=np.int64))
    want = np.abs(sm.wrap_angle(ang - 1.3)) <= 1.0 + margin
    np.testing.assert_array_equal(beam.holds(vx, vy), want)
