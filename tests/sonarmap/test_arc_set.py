"""ArcSet built from arrays: what it holds, what it refuses, and its per-arc queries."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarmap.arcs import ArcSet, ArcStats
from sonarmap.errors import ReadingsError
from sonarmap.readings import MAX_POSITION


def _arcs(n: int = 3) -> ArcSet:
    return ArcSet.from_arrays(
        tx_xy=[[0.0, 0.0], [1.0, 0.5], [-1.0, 2.0]][:n],
        path=[2.0, 1.0, 3.0][:n],
        phi_lo=[0.2, -3.0, 2.9][:n],
        phi_hi=[0.8, -2.5, 3.3][:n],  # the third crosses +-pi
    )


def test_from_arrays_counts_every_arc_made_and_nothing_dropped():
    arcs = _arcs()
    assert dataclasses.astuple(arcs.stats) == (3, 3, 0, 0, 0, 0, 0, 0)
    # a fresh counter counts nothing
    assert dataclasses.astuple(ArcStats()) == (0,) * 8
    # no readings behind these arcs: their reading indices are -1
    assert arcs.tx.tolist() == arcs.rx.tolist() == arcs.source.tolist() == [-1, -1, -1]


def test_from_arrays_faces_the_middle_of_each_interval():
    arcs = _arcs()
    np.testing.assert_allclose(arcs.tx_heading, [0.5, -2.75, 3.1], atol=1e-12)
    np.testing.assert_allclose(arcs.rx_heading, arcs.tx_heading)
    np.testing.assert_allclose(arcs.phi_hi - arcs.phi_lo, [0.6, 0.5, 0.4], atol=1e-12)


def test_contains_angle_inside_outside_and_across_pi():
    arcs = _arcs()
    idx = [0, 0, 0, 0, 0, 2, 2, 2, 2]
    phi = [0.2, 0.5, 0.8, 0.81, 1.7, 3.0, -3.1, 2.8, -2.9]
    got = arcs.contains_angle(phi, idx).tolist()
    assert got == [True, True, True, False, False, True, True, False, False]


def test_angle_of_and_path_residual_by_hand():
    arcs = _arcs()
    pts = [[0.0, 1.0], [1.0, -0.5], [1.0, 1.0]]
    want = [math.pi / 2, -math.pi / 2, math.pi / 4]
    np.testing.assert_allclose(arcs.angle_of(pts, [0, 1, 0]), want)
    # circle 0 has radius 1 about the origin: (0, 1) lies on it, (1, 1) sqrt(2) - 1 beyond
    np.testing.assert_allclose(
        arcs.path_residual([[0.0, 1.0], [1.0, 1.0]], [0, 0]), [0.0, 2 * (math.sqrt(2) - 1)]
    )


def test_path_limit_is_inclusive():
    ok = ArcSet.from_arrays(tx_xy=[[0.0, 0.0]], path=[2 * MAX_POSITION], phi_lo=[0.0], phi_hi=[0.1])
    assert ok.path[0] == 2 * MAX_POSITION
    with pytest.raises(ReadingsError, match=r"path must be at most 2e\+07 m"):
        ArcSet.from_arrays(
            tx_xy=[[0.0, 0.0]], path=[2 * MAX_POSITION * (1 + 1e-12)], phi_lo=[0.0], phi_hi=[0.1]
        )


def test_sample_spacing_must_be_positive():
    for bad in (0.0, -0.1, math.nan):
        with pytest.raises(ValueError, match="spacing"):
            _arcs().sample(bad)


@settings(max_examples=40, deadline=None)
@given(
    lo=st.floats(-math.pi, math.pi),
    span=st.one_of(st.just(0.0), st.floats(0.0, 3.0)),
    r=st.floats(0.05, 5.0),
    spacing=st.floats(0.001, 1.0),
)
def test_samples_run_from_end_to_end_at_most_spacing_apart(lo, span, r, spacing):
    """Every arc, a zero-span one included, is sampled from phi_lo to phi_hi, finite points on
    its circle no further apart than ``spacing``."""
    arcs = ArcSet.from_arrays(tx_xy=[[0.3, -0.2]], path=[2 * r], phi_lo=[lo], phi_hi=[lo + span])
    s = arcs.sample(spacing)
    assert s.points.shape[0] >= 2 and np.all(np.isfinite(s.points))
    assert s.phi[0] == arcs.phi_lo[0] and s.phi[-1] == pytest.approx(arcs.phi_hi[0], abs=1e-12)
    np.testing.assert_allclose(np.hypot(*(s.points - [0.3, -0.2]).T), r, rtol=1e-12)
    gaps = np.linalg.norm(np.diff(s.points, axis=0), axis=1)
    assert np.all(gaps <= spacing * (1 + 1e-9))


def test_derived_geometry_is_read_only_so_the_cache_cannot_be_corrupted() -> None:
    arcs = ArcSet.from_arrays(
        tx_xy=[[0.0, 0.0]], rx_xy=[[0.2, 0.0]], path=[1.0], phi_lo=[-0.1], phi_hi=[0.1]
    )
    for name in ("semi_major", "focal_half", "semi_minor_sq", "axis_angle"):
        arr = getattr(arcs, name)
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 7.0
    # a = 0.5, f = 0.1, b**2 = 0.24 (by hand), unchanged by the attempts
    np.testing.assert_allclose([arcs.semi_major[0], arcs.focal_half[0]], [0.5, 0.1])
    np.testing.assert_allclose(arcs.semi_minor_sq[0], 0.24)


def test_bounds_of_an_arc_and_of_no_arcs() -> None:
    """A unit circle arc from -0.1 to 0.1 rad spans x in [cos 0.1, 1], y in [-sin 0.1, sin 0.1];
    an empty set has NaN bounds."""
    arcs = ArcSet.from_arrays(tx_xy=[[0.0, 0.0]], path=[2.0], phi_lo=[-0.1], phi_hi=[0.1])
    want = (math.cos(0.1), -math.sin(0.1), 1.0, math.sin(0.1))
    np.testing.assert_allclose(arcs.bounds, want, atol=1e-12)
    empty = ArcSet.from_arrays(tx_xy=np.zeros((0, 2)), path=[], phi_lo=[], phi_hi=[])
    assert all(math.isnan(v) for v in empty.bounds)


@pytest.mark.parametrize("e", [0.3, 0.5, 0.7])
@pytest.mark.parametrize("div", [100.5, 200.5])
def test_an_ellipse_is_sampled_at_most_spacing_apart_where_it_is_fastest(e, div) -> None:
    """One degree of an ellipse (eccentricity e, a = 1 m) starting square to its axis, where
    the speed |dP/dphi| = rho sqrt(1 + (rho f sin / b^2)^2) meets its bound: samples are still
    at most ``spacing`` apart (spacing = the arc's length, from 20000 chords, / div)."""
    lo, hi = math.radians(90.0), math.radians(91.0)
    arcs = ArcSet.from_arrays(tx_xy=[[0.0, 0.0]], rx_xy=[[2 * e, 0.0]], path=[2.0],
                              phi_lo=[lo], phi_hi=[hi])  # fmt: skip
    fine = arcs.points_at(np.linspace(lo, hi, 20001), np.zeros(20001, dtype=np.int64))
    spacing = np.linalg.norm(np.diff(fine, axis=0), axis=1).sum() / div
    s = arcs.sample(spacing)
    gaps = np.linalg.norm(np.diff(s.points, axis=0), axis=1)
    assert gaps.max() <= spacing * (1 + 1e-9)


def test_arc_sets_refuse_non_finite_geometry_and_each_bad_interval() -> None:
    good = {"tx_xy": [[0.0, 0.0]], "rx_xy": [[0.1, 0.0]], "path": [1.0],
            "phi_lo": [0.0], "phi_hi": [0.2]}  # fmt: skip
    arcs = ArcSet.from_arrays(**good)
    for name in ("tx_xy", "rx_xy", "path", "phi_lo", "phi_hi"):
        for bad in (math.nan, math.inf):
            value = np.array(good[name], dtype=np.float64)
            value.reshape(-1)[0] = bad
            with pytest.raises(ReadingsError, match=f"ArcSet.{name} must be finite"):
                dataclasses.replace(arcs, **{name: value})
    with pytest.raises(ReadingsError, match="phi_lo <= phi_hi"):
        ArcSet.from_arrays(**{**good, "phi_hi": [-0.1]})  # reversed, span well below pi
    with pytest.raises(ReadingsError, match="phi_lo <= phi_hi"):
        ArcSet.from_arrays(**{**good, "phi_hi": [math.pi]})  # ordered, span pi


@pytest.mark.parametrize("e", [0.0, 0.3, 0.8])
def test_ellipse_lengths_are_the_length_of_the_curve(e) -> None:
    """lengths() against the sum of 200000 chords, for a 25 degree arc of an ellipse whose
    axis is tilted 0.4 rad, starting 10 degrees off its axis."""
    tilt = 0.4
    rx = [2 * e * math.cos(tilt), 2 * e * math.sin(tilt)]
    lo = tilt + math.radians(10.0)
    hi = lo + math.radians(25.0)
    arcs = ArcSet.from_arrays(tx_xy=[[0.0, 0.0]], rx_xy=[rx], path=[2.2], phi_lo=[lo],
                              phi_hi=[hi])  # fmt: skip
    n = 200001
    fine = arcs.points_at(np.linspace(lo, hi, n), np.zeros(n, dtype=np.int64))
    chords = np.linalg.norm(np.diff(fine, axis=0), axis=1).sum()
    np.testing.assert_allclose(arcs.lengths(), [chords], rtol=1e-8)


def test_positions_given_as_lists_become_read_only_arrays_of_the_right_shape() -> None:
    arcs = ArcSet.from_arrays(tx_xy=[[0.0, 0.0]], path=[1.0], phi_lo=[0.0], phi_hi=[0.2])
    again = dataclasses.replace(arcs, tx_xy=[[0.1, 0.0]], rx_xy=[[0.1, 0.0]])
    for name in ("tx_xy", "rx_xy"):
        arr = getattr(again, name)
        assert isinstance(arr, np.ndarray) and arr.dtype == np.float64 and arr.shape == (1, 2)
        assert not arr.flags.writeable
    for name in ("tx_xy", "rx_xy"):
        with pytest.raises(ReadingsError, match=name):
            dataclasses.replace(arcs, **{name: [[0.0, 0.0], [0.0, 0.0]]})  # two rows, one arc


@pytest.mark.parametrize("rx", [(0.5, 0.0), (0.0, 0.0)])
def test_a_path_equal_to_its_focal_distance_is_refused(rx):
    """The ellipse |P - T| + |P - R| = path needs path > |R - T|; at path == |R - T| it is the
    focal segment itself (0.5 m and 0 are exact in binary, so the two are equal to the bit)."""
    focal = math.hypot(*rx)
    with pytest.raises(ReadingsError, match="must exceed the focal distance"):
        ArcSet.from_arrays(tx_xy=[(0.0, 0.0)], rx_xy=[rx], path=[focal], phi_lo=[0.0],
                           phi_hi=[0.5])  # fmt: skip
    ok = ArcSet.from_arrays(tx_xy=[(0.0, 0.0)], rx_xy=[rx], path=[focal + 1e-9], phi_lo=[0.0],
                            phi_hi=[0.5])  # fmt: skip
    assert len(ok) == 1


def _circle_arcs(n, span):
    """``n`` arcs of the circle of radius 0.5 m about the origin, each ``span`` rad long."""
    return ArcSet.from_arrays(tx_xy=np.zeros((n, 2)), path=np.ones(n), phi_lo=np.zeros(n),
                              phi_hi=np.full(n, span))  # fmt: skip


def test_sample_asks_the_memory_budget_only_above_a_million_samples(monkeypatch):
    """Sampling makes about length / spacing + 1 points an arc, its two ends at least. Up to a
    million in all it asks no budget (even a 1-byte one); above, it asks for at least what the
    samples hold (two float64 coordinates, the int64 arc, the float64 phi: 32 bytes each), and
    refuses naming the arc with the most."""
    from sonarmap import arcs as arcs_module
    from sonarmap.budget import BudgetError, set_limits

    one = _circle_arcs(1, 0.5)  # 0.25 m of circle
    below, above = 0.25 / 990_000, 0.25 / 1_010_000  # spacings: 0.99 and 1.01 million steps
    three = ArcSet.from_arrays(tx_xy=np.zeros((3, 2)), path=[1.0, 1.0, 1.0], phi_lo=[0.0] * 3,
                               phi_hi=[0.5, 0.01, 0.02])  # fmt: skip
    previous = set_limits(memory=1.0)
    try:
        assert 990_001 <= len(one.sample(below).arc) <= 990_002  # (the ceil of ~990000 steps)
        with pytest.raises(BudgetError, match="along arc 0: an ellipse"):
            one.sample(above)
        with pytest.raises(BudgetError, match=r"sampling 3 arcs .* along arc 0: an ellipse"):
            three.sample(above, index=[2, 0, 1])  # the longest arc, by its number
        set_limits(memory=32.0 * 1_010_001)  # the samples' own bytes
        with pytest.raises(BudgetError):
            one.sample(above)
        # zero-length arcs: two end points each; asked only above the free count, 1000 here
        set_limits(memory=1.0)
        monkeypatch.setattr(arcs_module, "_SAMPLE_MEMORY_FREE", 1000)
        assert len(_circle_arcs(500, 0.0).sample(1.0).arc) == 1000
        with pytest.raises(BudgetError, match="sampling 501 arcs"):
            _circle_arcs(501, 0.0).sample(1.0)
    finally:
        set_limits(**previous)


def test_an_empty_arc_set_has_no_outlines_and_no_lengths():
    empty = ArcSet.from_arrays(tx_xy=np.zeros((0, 2)), path=[], phi_lo=[], phi_hi=[])
    outlines = empty.geometry()
    assert outlines.shape == (0,) and outlines.dtype == object
    assert len(empty.tree().geometries) == 0
    assert empty.lengths().shape == (0,)


def test_from_arrays_makes_circles_where_the_receiver_is_the_transmitter():
    from sonarmap.arcs import ArcKind

    arcs = ArcSet.from_arrays(
        tx_xy=[(0.0, 0.0), (1.0, 1.0), (2.0, 0.0)],
        rx_xy=[(0.0, 0.0), (1.0, 1.0 + 1e-12), (2.0, 0.0)],
        path=[1.0, 1.0, 1.0], phi_lo=[0.0] * 3, phi_hi=[0.5] * 3,
    )  # fmt: skip
    assert arcs.kind.tolist() == [ArcKind.CIRCLE, ArcKind.ELLIPSE, ArcKind.CIRCLE]
    omitted = ArcSet.from_arrays(tx_xy=[(0.0, 0.0)], path=[1.0], phi_lo=[0.0], phi_hi=[0.5])
    assert omitted.kind.tolist() == [ArcKind.CIRCLE]
