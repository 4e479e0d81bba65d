"""Arcs: analytic form, beam limits, sampling (property tests)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import sonarmap as sm
from sonarmap.readings import wrap_angle

HB = math.radians(12.5)
SETTINGS = settings(max_examples=60, deadline=None)


def _in_beam(points, origin, heading, half=HB):
    d = points - origin
    return np.abs(wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - heading)) <= half + 1e-9


@st.composite
def bistatic_readings(draw):
    """One firing of the front-five array at a random pose with random paths."""
    sensors = sm.SensorArray.preset("nomad200-front5")
    x = draw(st.floats(-2, 2))
    y = draw(st.floats(-2, 2))
    th = draw(st.floats(-math.pi, math.pi))
    tx = draw(st.integers(0, 4))
    n = 5
    paths = draw(st.lists(st.floats(0.3, 12.0), min_size=n, max_size=n))
    return sm.Readings.from_robot(
        sensors=sensors,
        t=np.zeros(n),
        tx=np.full(n, tx),
        rx=np.arange(n),
        pose=np.tile([x, y, th], (n, 1)),
        path=paths,
    )


@SETTINGS
@given(bistatic_readings(), st.floats(0.002, 0.05))
def test_sampled_points_lie_on_their_curve_and_inside_both_beams(readings, spacing):
    arcs = sm.arcs_from_readings(readings, bistatic_span="both")
    s = arcs.sample(spacing)
    # |P - T| + |P - R| = path (a circle is the case T = R)
    np.testing.assert_allclose(arcs.path_residual(s.points, s.arc), 0.0, atol=1e-9)
    assert np.all(_in_beam(s.points, arcs.tx_xy[s.arc], arcs.tx_heading[s.arc]))
    assert np.all(_in_beam(s.points, arcs.rx_xy[s.arc], arcs.rx_heading[s.arc], HB + 1e-7))
    # consecutive samples of one arc are at most `spacing` apart
    same = s.arc[1:] == s.arc[:-1]
    gaps = np.linalg.norm(np.diff(s.points, axis=0), axis=1)[same]
    assert np.all(gaps <= spacing * (1 + 1e-9))


@SETTINGS
@given(bistatic_readings())
def test_the_beam_interval_is_maximal(readings):
    """Just outside an arc's interval the curve leaves one of the beams."""
    arcs = sm.arcs_from_readings(readings, bistatic_span="both")
    eps = 1e-6
    for phi in (arcs.phi_lo - eps, arcs.phi_hi + eps):
        p = arcs.points_at(phi)
        inside = _in_beam(p, arcs.tx_xy, arcs.tx_heading, HB - 1e-12) & _in_beam(
            p, arcs.rx_xy, arcs.rx_heading, HB - 1e-12
        )
        assert not np.any(inside)


@SETTINGS
@given(bistatic_readings())
def test_missing_arcs_are_counted_not_raised(readings):
    arcs = sm.arcs_from_readings(readings)
    st_ = arcs.stats
    assert st_.readings == len(readings)
    accounted = (
        st_.arcs
        + st_.no_echo
        + st_.too_close
        + st_.invalid
        + st_.out_of_limits
        + st_.degenerate
        + st_.no_common_beam
    )
    assert accounted == len(readings)
    # a bistatic arc exists where brute-force sampling finds a point inside both beams; with
    # bistatic_span="both" (the arc is the part inside both nominal beams) exactly there: none
    # even in beams widened by 1e-6 rad means no arc
    hb = readings.sensors.half_beamwidth
    made = set(arcs.source.tolist())
    made_both = set(sm.arcs_from_readings(readings, bistatic_span="both").source.tolist())
    for k in np.flatnonzero(readings.valid & ~readings.monostatic):
        t, r = readings.tx_pose[k], readings.rx_pose[k]
        one = (
            sm.ArcSet.from_arrays(
                tx_xy=[t[:2]],
                rx_xy=[r[:2]],
                path=[readings.path[k]],
                phi_lo=[t[2] - hb],
                phi_hi=[t[2] + hb],
            )
            if readings.path[k] > np.hypot(*(r[:2] - t[:2]))
            else None
        )
        if one is None:  # the path is no longer than the transducers' distance: no curve
            assert k not in made and k not in made_both
            continue
        ph = np.linspace(t[2] - hb, t[2] + hb, 20001)
        p = one.points_at(ph, np.zeros(ph.size, int))
        if np.any(_in_beam(p, r[:2], r[2], hb - 1e-6)):
            assert k in made and k in made_both
        elif not np.any(_in_beam(p, r[:2], r[2], hb + 1e-6)):
            assert k not in made_both


def test_monostatic_arc_is_the_circle_across_the_beam():
    sensors = sm.SensorArray.preset("nomad200-front3")
    r = sm.Readings.from_robot(
        sensors=sensors, t=[0.0], tx=[1], rx=[1], pose=[[0.0, 0.0, math.pi / 2]], path=[2.0]
    )
    arcs = sm.arcs_from_readings(r)
    assert len(arcs) == 1 and arcs[0].kind is sm.ArcKind.CIRCLE
    assert arcs[0].radius == 1.0
    np.testing.assert_allclose(arcs.phi_hi - arcs.phi_lo, 2 * HB)
    np.testing.assert_allclose(arcs.midpoints(), [[0.0, 0.2305 + 1.0]], atol=1e-12)
    np.testing.assert_allclose(arcs.lengths(), [2 * HB * 1.0], rtol=1e-6)


def test_readings_without_a_position_give_no_arc():
    sensors = sm.SensorArray.preset("nomad200-front3")
    paths = [math.inf, -math.inf, math.nan, 40.0, 2.0]
    r = sm.Readings.from_robot(
        sensors=sensors,
        t=np.zeros(5),
        tx=np.ones(5, int),
        rx=np.ones(5, int),
        pose=np.zeros((5, 3)),
        path=paths,
    )
    arcs = sm.arcs_from_readings(r)
    assert arcs.source.tolist() == [4]
    assert (arcs.stats.no_echo, arcs.stats.too_close, arcs.stats.invalid) == (1, 1, 1)
    assert arcs.stats.out_of_limits == 1


def test_degenerate_bistatic_path_is_counted():
    sensors = sm.SensorArray.preset("nomad200-front3")
    focal = np.hypot(*(sensors.mounts[0, :2] - sensors.mounts[1, :2]))
    r = sm.Readings.from_robot(
        sensors=sensors, t=[0.0], tx=[0], rx=[1], pose=[[0.0, 0.0, 0.0]], path=[0.3]
    )
    assert focal < 0.3
    r2 = sm.Readings(
        sensors=sensors,
        t=r.t,
        tx=r.tx,
        rx=r.rx,
        pose=r.pose,
        tx_pose=r.tx_pose,
        rx_pose=np.array([[r.tx_pose[0, 0] + 0.5, r.tx_pose[0, 1], 0.0]]),
        path=r.path,
        doi=r.doi,
    )
    arcs = sm.arcs_from_readings(r2)
    assert len(arcs) == 0 and arcs.stats.degenerate == 1


def test_scalar_views_slices_and_geometry():
    arcs = sm.ArcSet.from_arrays(
        tx_xy=[[0, 0], [1, 0], [2, 0]],
        path=[2.0, 3.0, 4.0],
        phi_lo=[0.0, 0.1, 0.2],
        phi_hi=[0.4, 0.5, 0.6],
    )
    assert arcs[-1].index == 2 and arcs[1].radius == 1.5
    sub = arcs[1:]
    assert len(sub) == 2 and sub[0].path == 3.0
    geoms = arcs.geometry(0.01)
    assert len(geoms) == 3
    assert geoms[0].length == pytest.approx(0.4 * 1.0, rel=1e-3)
    assert arcs.geometry(0.01) is arcs.geometry(0.01)  # cached
    hits = arcs.tree(0.01).query(geoms[0])
    assert 0 in hits.tolist()
    with pytest.raises(IndexError):
        arcs[3]


def test_tangents_are_perpendicular_to_the_radius_on_circles():
    arcs = sm.ArcSet.from_arrays(tx_xy=[[0.5, -1]], path=[3.0], phi_lo=[0.0], phi_hi=[0.4])
    phi = np.linspace(0, 0.4, 7)
    t = arcs.tangents_at(phi, np.zeros(7, int))
    p = arcs.points_at(phi, np.zeros(7, int)) - arcs.tx_xy[0]
    np.testing.assert_allclose(np.sum(t * p, axis=1), 0.0, atol=1e-12)


@SETTINGS
@given(st.floats(0.05, 1.0), st.floats(1.01, 5.0), st.floats(-math.pi, math.pi))
def test_ellipse_tangent_matches_finite_difference(f, ratio, phi):
    path = 2 * f * ratio
    arcs = sm.ArcSet.from_arrays(
        tx_xy=[[0, 0]], rx_xy=[[2 * f, 0]], path=[path], phi_lo=[phi - 0.3], phi_hi=[phi + 0.3]
    )
    h = 1e-6
    p1 = arcs.points_at([phi + h], [0])
    p0 = arcs.points_at([phi - h], [0])
    fd = (p1 - p0) / np.linalg.norm(p1 - p0)
    np.testing.assert_allclose(arcs.tangents_at([phi], [0]), fd, atol=1e-5)


@SETTINGS
@given(bistatic_readings())
def test_transmitter_span_keeps_every_ellipse_across_the_transmitter_beam(readings):
    both = sm.arcs_from_readings(readings, bistatic_span="both")
    tx_only = sm.arcs_from_readings(readings, bistatic_span="transmitter")
    usable = readings.valid & (
        readings.path > np.linalg.norm(readings.rx_pose[:, :2] - readings.tx_pose[:, :2], axis=1)
    )
    assert tx_only.source.tolist() == np.flatnonzero(usable).tolist()
    np.testing.assert_allclose(tx_only.phi_hi - tx_only.phi_lo, 2 * HB)
    # the common-beam arc is a part of the transmitter-beam arc
    where = {int(s): k for k, s in enumerate(tx_only.source)}
    for k, src in enumerate(both.source):
        j = where[int(src)]
        lo = sm.wrap_angle(both.phi_lo[k] - tx_only.phi_lo[j])
        assert lo >= -1e-9 and lo + (both.phi_hi[k] - both.phi_lo[k]) <= 2 * HB + 1e-9


@SETTINGS
@given(bistatic_readings())
def test_effective_span_is_the_common_beam_of_the_widened_beams(readings):
    """Default rule: both beams widened to the effective half beamwidth; a superset of "both"."""
    from sonarmap.arcs import effective_half_beamwidth

    eff = sm.arcs_from_readings(readings)
    nominal = sm.arcs_from_readings(readings, bistatic_span="both")
    half = np.where(eff.kind == 1, effective_half_beamwidth(eff.path, HB), HB)
    s = eff.sample(0.01)
    h = half[s.arc]
    assert np.all(_in_beam(s.points, eff.tx_xy[s.arc], eff.tx_heading[s.arc], h + 1e-7))
    assert np.all(_in_beam(s.points, eff.rx_xy[s.arc], eff.rx_heading[s.arc], h + 1e-7))
    # maximal: just outside, the curve leaves one of the widened beams
    for phi in (eff.phi_lo - 1e-6, eff.phi_hi + 1e-6):
        p = eff.points_at(phi)
        inside = _in_beam(p, eff.tx_xy, eff.tx_heading, half - 1e-12) & _in_beam(
            p, eff.rx_xy, eff.rx_heading, half - 1e-12
        )
        assert not np.any(inside)
    # every nominal common-beam arc is part of its effective arc
    where = {int(src): k for k, src in enumerate(eff.source)}
    for k, src in enumerate(nominal.source):
        j = where[int(src)]
        lo = sm.wrap_angle(nominal.phi_lo[k] - eff.phi_lo[j])
        assert lo >= -1e-9
        assert lo + nominal.phi_hi[k] - nominal.phi_lo[k] <= eff.phi_hi[j] - eff.phi_lo[j] + 1e-9


@given(st.floats(0.1, 20.0), st.floats(0.1, 20.0), st.floats(1.0, 12.0))
def test_effective_half_beamwidth_widens_for_stronger_echoes(p1, p2, rng):
    """Nominal at least; nearer (stronger) echoes are heard at least as far off axis."""
    from sonarmap.arcs import effective_half_beamwidth

    a, b = effective_half_beamwidth([p1, p2], HB, rng)
    assert a >= HB - 1e-15 and b >= HB - 1e-15
    if p1 < p2:
        assert a >= b - 1e-12
    # where it is wider than nominal, the echo seen equally off both axes is just at the threshold
    if a > HB:

        def s(length: float) -> float:
            return 10 ** (-1.6 * length / 20) / length

        gain = math.exp(-2 * (a / HB) ** 2)
        assert math.isclose(gain * s(p1), s(2 * rng), rel_tol=1e-9)
