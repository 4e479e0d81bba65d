"""Tests for sonarmap.graph: arc intersections and the intersection graph."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from sonarmap.arcs import ArcSet
from sonarmap.budget import BudgetError
from sonarmap.graph import (
    ArcGraph,
    IntersectionTable,
    _intersect,
    _Pairs,
    _refine_roots,
    arc_intersections,
    candidate_pairs,
    intersection_graph,
)

TOL = 1e-4
BRUTE_SPACING = 0.002  # polyline vertex spacing of the brute force, metres
MATCH = 1e-3  # a brute-force crossing and a computed point agree within this, metres
END_MARGIN = 3e-3  # crossings this close to an arc end are not compared, metres
CLEAR_ANGLE = math.radians(2.0)

SETTINGS = settings(max_examples=60, deadline=None)


# ---------------------------------------------------------------------- helpers
def _arcs(rows: list[tuple[float, float, float, float, float, float, float]]) -> ArcSet:
    """Arcs from rows ``(tx, ty, rx, ry, path, phi_lo, phi_hi)``."""
    a = np.array(rows, dtype=float).reshape(-1, 7)
    return ArcSet.from_arrays(
        tx_xy=a[:, 0:2], rx_xy=a[:, 2:4], path=a[:, 4], phi_lo=a[:, 5], phi_hi=a[:, 6]
    )


@st.composite
def arc_near(draw: st.DrawFn, q: tuple[float, float], elliptic: bool) -> tuple[float, ...]:
    """An arc passing within a few centimetres of ``q``, its interval roughly facing ``q``."""
    r = draw(st.floats(0.3, 2.0))
    th = draw(st.floats(-math.pi, math.pi))
    tx, ty = q[0] - r * math.cos(th), q[1] - r * math.sin(th)
    if elliptic:
        e = draw(st.floats(0.02, 0.3))
        psi = draw(st.floats(-math.pi, math.pi))
        rx, ry = tx + e * math.cos(psi), ty + e * math.sin(psi)
    else:
        e, rx, ry = 0.0, tx, ty
    path = math.hypot(q[0] - tx, q[1] - ty) + math.hypot(q[0] - rx, q[1] - ry)
    path = max(path + draw(st.floats(-0.05, 0.05)), e + 0.05)
    centre = th + draw(st.floats(-0.2, 0.2))
    half = draw(st.floats(0.05, 0.26))
    return (tx, ty, rx, ry, path, centre - half, centre + half)


@st.composite
def arc_pair(draw: st.DrawFn, kinds: tuple[bool, bool]) -> ArcSet:
    q = (draw(st.floats(-1.0, 1.0)), draw(st.floats(-1.0, 1.0)))
    return _arcs([draw(arc_near(q, kinds[0])), draw(arc_near(q, kinds[1]))])


def _brute(arcs: ArcSet, i: int, j: int) -> tuple[np.ndarray, np.ndarray]:
    """Crossings of the two arcs' dense polylines (all segment pairs): points and angles."""
    a = arcs.sample(BRUTE_SPACING, index=[i]).points
    b = arcs.sample(BRUTE_SPACING, index=[j]).points
    p, r = a[:-1, None, :], (a[1:] - a[:-1])[:, None, :]
    q, s = b[None, :-1, :], (b[1:] - b[:-1])[None, :, :]

    def cross(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return x[..., 0] * y[..., 1] - x[..., 1] * y[..., 0]

    den = cross(r, s)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = cross(q - p, s) / den
        w = cross(q - p, r) / den
    hit = (den != 0) & (t >= 0) & (t <= 1) & (w >= 0) & (w <= 1)
    ka, kb = np.nonzero(hit)
    pts = a[ka] + t[ka, kb][:, None] * (a[ka + 1] - a[ka])
    ra, sb = r[ka, 0], s[0, kb]
    ang = np.arctan2(np.abs(cross(ra, sb)), np.abs(np.einsum("ij,ij->i", ra, sb)))
    return pts, ang


def _near_end(arcs: ArcSet, pts: np.ndarray, k: int) -> np.ndarray:
    ends = arcs.points_at([arcs.phi_lo[k], arcs.phi_hi[k]], [k, k])
    d = np.linalg.norm(pts[:, None, :] - ends[None, :, :], axis=2)
    return np.asarray(d.min(axis=1) < END_MARGIN)


def _check_on_both(arcs: ArcSet, table: IntersectionTable) -> None:
    assert np.all(np.abs(arcs.path_residual(table.points, table.i)) < TOL)
    assert np.all(np.abs(arcs.path_residual(table.points, table.j)) < TOL)
    assert np.all(arcs.contains_angle(table.phi_i, table.i))
    assert np.all(arcs.contains_angle(table.phi_j, table.j))
    assert np.all((table.phi_i >= arcs.phi_lo[table.i]) & (table.phi_i <= arcs.phi_hi[table.i]))
    assert np.all((table.phi_j >= arcs.phi_lo[table.j]) & (table.phi_j <= arcs.phi_hi[table.j]))
    np.testing.assert_allclose(arcs.points_at(table.phi_i, table.i), table.points, atol=TOL)
    np.testing.assert_allclose(arcs.points_at(table.phi_j, table.j), table.points, atol=TOL)
    assert np.all((table.angles >= 0) & (table.angles <= math.pi / 2))


def _compare_with_brute(arcs: ArcSet) -> IntersectionTable:
    """Every clear brute-force crossing is found and every clear point is a crossing."""
    table = arc_intersections(arcs, [[0, 1]], tol=TOL)
    _check_on_both(arcs, table)
    bpts, bang = _brute(arcs, 0, 1)
    far = ~_near_end(arcs, bpts, 0) & ~_near_end(arcs, bpts, 1)
    want = bpts[far & (bang > CLEAR_ANGLE)]
    for x in want:  # no missed clear crossing
        assert len(table) and np.min(np.linalg.norm(table.points - x, axis=1)) < MATCH, (
            f"missed crossing at {x}; found {table.points}"
        )
    tfar = ~_near_end(arcs, table.points, 0) & ~_near_end(arcs, table.points, 1)
    for x in table.points[tfar & (table.angles > CLEAR_ANGLE)]:  # no spurious point
        assert bpts.size and np.min(np.linalg.norm(bpts - x, axis=1)) < MATCH, (
            f"spurious point {x}; brute force {bpts}"
        )
    return table


def _normal_angles(arcs: ArcSet, table: IntersectionTable) -> np.ndarray:
    """Transversal angles from the curves' normals (gradients of |P-T| + |P-R|)."""

    def normal(k: np.ndarray) -> np.ndarray:
        dt = table.points - arcs.tx_xy[k]
        dr = table.points - arcs.rx_xy[k]
        n = dt / np.linalg.norm(dt, axis=1)[:, None] + dr / np.linalg.norm(dr, axis=1)[:, None]
        return np.asarray(n / np.linalg.norm(n, axis=1)[:, None])

    c = np.abs(np.einsum("ij,ij->i", normal(table.i), normal(table.j)))
    return np.asarray(np.arccos(np.clip(c, 0.0, 1.0)))


def _layout(m: int, seed: int) -> ArcSet:
    """A small simulated-like map: five sensors stepping along a line beside a wall."""
    rng = np.random.default_rng(seed)
    n = m // 6 + 1
    x = np.arange(n) * 0.025
    heads = np.deg2rad([-45.0, -22.5, 0.0, 22.5, 45.0])
    psi = np.pi / 2 + heads[None, :] + np.zeros((n, 1))
    mounts = np.stack([x[:, None] + 0.23 * np.cos(psi), 0.23 * np.sin(psi)], axis=-1)
    ranges = np.clip(1.0 / np.cos(heads) + rng.normal(0, 0.02, (n, 5)), 0.3, 3.0)
    k = rng.integers(0, 4, n)
    rows = np.arange(n)
    tx = np.concatenate([mounts.reshape(-1, 2), mounts[rows, k]])
    rx = np.concatenate([mounts.reshape(-1, 2), mounts[rows, k + 1]])
    path = np.concatenate([2 * ranges.reshape(-1), ranges[rows, k] + ranges[rows, k + 1]])
    mid = np.concatenate([psi.reshape(-1), psi[rows, k] + heads[1] / 2 - heads[0] / 2])
    hb = np.deg2rad(12.5)
    sel = np.sort(rng.permutation(path.shape[0])[:m])
    return ArcSet.from_arrays(
        tx_xy=tx[sel], rx_xy=rx[sel], path=path[sel], phi_lo=mid[sel] - hb, phi_hi=mid[sel] + hb
    )


# ---------------------------------------------------------------------- closed form
def test_arc_intersections_two_quarter_circles_exact() -> None:
    arcs = _arcs([(0, 0, 0, 0, 2, 0, math.pi / 2), (1, 0, 1, 0, 2, math.pi / 2, math.pi)])
    table = arc_intersections(arcs)
    assert len(table) == 1
    np.testing.assert_allclose(table.points[0], [0.5, math.sqrt(3) / 2], atol=1e-12)
    assert table.angles[0] == pytest.approx(math.pi / 3, abs=1e-12)
    assert table.phi_i[0] == pytest.approx(math.pi / 3, abs=1e-12)
    assert table.phi_j[0] == pytest.approx(2 * math.pi / 3, abs=1e-12)


def test_arc_intersections_keeps_both_points_of_a_pair_in_order() -> None:
    arcs = _arcs([(0, 0, 0, 0, 2, -1.2, 1.2), (1.2, 0, 1.2, 0, 2, 1.6, 4.6)])
    table = arc_intersections(arcs)
    assert len(table) == 2
    assert np.all(table.i == 0) and np.all(table.j == 1)
    assert np.all(np.diff(table.phi_i) > 0)
    np.testing.assert_allclose(table.points[:, 0], 0.6, atol=1e-12)
    np.testing.assert_allclose(np.sort(table.points[:, 1]), [-0.8, 0.8], atol=1e-12)


def test_arc_intersections_drops_points_outside_either_interval() -> None:
    # The circles cross at (0.5, +-0.866); arc 1 covers only the lower point.
    arcs = _arcs([(0, 0, 0, 0, 2, -1.2, 1.2), (1, 0, 1, 0, 2, -math.pi, -math.pi / 2)])
    table = arc_intersections(arcs)
    assert len(table) == 1
    assert table.points[0, 1] == pytest.approx(-math.sqrt(3) / 2)


@SETTINGS
@given(arc_pair((False, False)))
def test_circle_circle_closed_form_matches_brute_force(arcs: ArcSet) -> None:
    _compare_with_brute(arcs)


@SETTINGS
@given(arc_pair((False, False)))
def test_numeric_method_agrees_with_closed_form_on_circles(arcs: ArcSet) -> None:
    pairs = np.array([[0, 1]])
    closed = _intersect(arcs, pairs, TOL)
    numeric = _intersect(arcs, pairs, TOL, closed_form=False)
    clear = closed.angles > 1e-3
    assert len(numeric) == len(closed) or not np.all(clear)
    for x in closed.points[clear]:
        assert np.min(np.linalg.norm(numeric.points - x, axis=1)) < 1e-9


# ---------------------------------------------------------------------- numeric method
@SETTINGS
@given(arc_pair((True, False)))
def test_ellipse_circle_matches_brute_force(arcs: ArcSet) -> None:
    table = _compare_with_brute(arcs)
    res = np.abs(arcs.path_residual(table.points, table.i))
    res = np.maximum(res, np.abs(arcs.path_residual(table.points, table.j)))
    assert np.all(res[table.angles > CLEAR_ANGLE] < 1e-9)  # crossings: exact
    assert np.all(res <= TOL / 2)  # touches are reported within tol / 2 (the 0.1 mm contract)


@SETTINGS
@given(arc_pair((False, True)))
def test_circle_ellipse_matches_brute_force(arcs: ArcSet) -> None:
    _compare_with_brute(arcs)


@SETTINGS
@given(arc_pair((True, True)))
def test_ellipse_ellipse_matches_brute_force(arcs: ArcSet) -> None:
    table = _compare_with_brute(arcs)
    res = np.abs(arcs.path_residual(table.points, table.i))
    res = np.maximum(res, np.abs(arcs.path_residual(table.points, table.j)))
    assert np.all(res[table.angles > CLEAR_ANGLE] < 1e-9)


@SETTINGS
@given(st.sampled_from([(False, False), (True, False), (True, True)]).flatmap(arc_pair))
def test_angles_equal_the_angle_between_normals(arcs: ArcSet) -> None:
    table = arc_intersections(arcs, [[0, 1]])
    _check_on_both(arcs, table)
    np.testing.assert_allclose(table.angles, _normal_angles(arcs, table), atol=1e-6)


def _tangent_circle(arcs: ArcSet, k: int, phi: float, radius: float, side: float) -> ArcSet:
    """Arc ``k`` of ``arcs`` and a circular arc of ``radius`` tangent to it at ``phi``."""
    q = arcs.points_at([phi], [k])[0]
    dt, dr = q - arcs.tx_xy[k], q - arcs.rx_xy[k]
    n = dt / np.linalg.norm(dt) + dr / np.linalg.norm(dr)
    n /= np.linalg.norm(n)
    c = q + side * radius * n
    toward = math.atan2(q[1] - c[1], q[0] - c[0])
    row0 = (*arcs.tx_xy[k], *arcs.rx_xy[k], arcs.path[k], arcs.phi_lo[k], arcs.phi_hi[k])
    return _arcs([row0, (c[0], c[1], c[0], c[1], 2 * radius, toward - 0.3, toward + 0.2)])


@pytest.mark.parametrize("side", [1.0, -1.0])
@pytest.mark.parametrize("elliptic", [False, True])
def test_tangent_arcs_touch_in_one_point(elliptic: bool, side: float) -> None:
    base = _arcs([(0, 0, 0.2 if elliptic else 0, 0.05 if elliptic else 0, 3.0, 0.2, 1.0)])
    arcs = _tangent_circle(base, 0, 0.55, 0.4, side)
    table = arc_intersections(arcs, [[0, 1]])
    assert len(table) == 1
    np.testing.assert_allclose(table.points[0], base.points_at([0.55], [0])[0], atol=1e-5)
    assert table.angles[0] < 1e-3


@pytest.mark.parametrize("elliptic", [False, True])
@pytest.mark.parametrize(("depth", "expect"), [(1e-3, 2), (1e-5, 2), (1e-6, 2), (1e-9, 1)])
def test_near_tangent_crossings_give_two_points(elliptic: bool, depth: float, expect: int) -> None:
    base = _arcs([(0, 0, 0.2 if elliptic else 0, 0.05 if elliptic else 0, 3.0, 0.2, 1.0)])
    arcs = _tangent_circle(base, 0, 0.55, 0.4, 1.0)
    # Push the circle's centre towards the arc: it now crosses twice, close together.
    c = arcs.tx_xy[1] + depth * (base.points_at([0.55], [0])[0] - arcs.tx_xy[1]) / 0.4
    moved = _arcs(
        [
            (*arcs.tx_xy[0], *arcs.rx_xy[0], arcs.path[0], arcs.phi_lo[0], arcs.phi_hi[0]),
            (c[0], c[1], c[0], c[1], arcs.path[1], arcs.phi_lo[1], arcs.phi_hi[1]),
        ]
    )
    table = arc_intersections(moved, [[0, 1]])
    # The two crossings are about 2 sqrt(2 depth / (1/1.5 + 1/0.4)) apart: 1.6 mm at
    # depth 1e-6, 0.05 mm (closer than 3 tol, so merged) at 1e-9.
    assert len(table) == expect
    _check_on_both(moved, table)
    assert np.all(np.abs(moved.path_residual(table.points, table.i)) < 1e-9)


@pytest.mark.parametrize("cut", [-1.0, 1.0])
def test_a_near_tangent_crossing_cut_by_an_arc_end_keeps_only_its_inner_root(cut: float) -> None:
    # The near-tangent crossing of depth 1e-6 (roots about 2 mrad either side of the circle's
    # angle `toward`), with the circle's interval ending between one root and the extremum:
    # one root is inside, and the extremum (within tol / 2 of zero but with a root on one
    # side) is not a touch, whichever end cuts it.
    base = _arcs([(0, 0, 0.2, 0.05, 3.0, 0.2, 1.0)])
    arcs = _tangent_circle(base, 0, 0.55, 0.4, 1.0)
    c = arcs.tx_xy[1] + 1e-6 * (base.points_at([0.55], [0])[0] - arcs.tx_xy[1]) / 0.4
    toward = float(arcs.phi_lo[1]) + 0.3
    lo, hi = (toward - 0.001, toward + 0.2) if cut < 0 else (toward - 0.3, toward + 0.001)
    row0 = (*arcs.tx_xy[0], *arcs.rx_xy[0], arcs.path[0], arcs.phi_lo[0], arcs.phi_hi[0])
    full = _arcs([row0, (c[0], c[1], c[0], c[1], arcs.path[1], toward - 0.3, toward + 0.2)])
    both = arc_intersections(full, [[0, 1]])
    assert len(both) == 2
    moved = _arcs([row0, (c[0], c[1], c[0], c[1], arcs.path[1], lo, hi)])
    table = arc_intersections(moved, [[0, 1]])
    inner = both.phi_j > toward if cut < 0 else both.phi_j < toward
    assert len(table) == 1
    np.testing.assert_allclose(table.points, both.points[inner], atol=1e-9)


def test_numeric_method_handles_several_extrema_along_an_arc() -> None:
    # A wide circular arc about the centre of an ellipse (foci (+-0.5, 0), a = 1): along
    # the circle g has a minimum at 0, a maximum at pi/2 and a minimum at pi, with
    # crossings at (+-x0, y0) in between. Only sampling finer than the extrema finds them.
    arcs = _arcs([(0, 0, 0, 0, 2 * 0.93, -0.2, 2.9), (-0.5, 0, 0.5, 0, 2.0, 0.01, 3.1)])
    table = arc_intersections(arcs)
    x0 = math.sqrt((0.93**2 - 0.75) / 0.25)
    expected = [[x0, math.sqrt(0.75 * (1 - x0**2))], [-x0, math.sqrt(0.75 * (1 - x0**2))]]
    np.testing.assert_allclose(table.points, expected, atol=1e-9)


def _dense_crossings(arcs: ArcSet, i: int, j: int, n: int = 200_001) -> np.ndarray:
    """Where arc ``j``'s focal residual changes sign along arc ``i``, sampled at n angles."""
    phi = np.linspace(arcs.phi_lo[i], arcs.phi_hi[i], n)
    pts = arcs.points_at(phi, np.full(n, i))
    g = arcs.path_residual(pts, np.full(n, j))
    k = np.flatnonzero(np.sign(g[1:]) != np.sign(g[:-1]))
    return np.asarray((pts[k] + pts[k + 1]) / 2.0)


def test_a_needle_ellipse_is_sampled_by_its_length_not_its_angle() -> None:
    # A needle-thin ellipse (path 2 mm over its 2.15 m focal distance) crosses a wide ellipse
    # twice, 9 cm apart. Both arcs' intervals straddle the angle 0, so phi_lo + phi_hi is
    # small: only sampling by the arcs' real spans and lengths (hundreds of intervals, not
    # the minimum of four) brackets the two crossings. The reference walks both arcs in
    # 200 001 angle steps and finds the sign changes of the other arc's focal residual.
    def row(tx: float, ty: float, rx: float, ry: float, extra: float, lo: float, hi: float):
        return (tx, ty, rx, ry, math.hypot(rx - tx, ry - ty) + extra, lo, hi)

    arcs = _arcs([row(0, 0, 0, 2.5, 0.4, -1.2, 1.0), row(-0.25, 0.5, 1.9, 0.5, 0.002, -1.3, 1.15)])
    table = arc_intersections(arcs, [[0, 1]])
    for i, j in [(0, 1), (1, 0)]:
        want = _dense_crossings(arcs, i, j)
        assert want.shape == (2, 2)
        assert len(table) == 2
        assert np.all(np.linalg.norm(table.points - want, axis=1) < MATCH)
    _check_on_both(arcs, table)


# ---------------------------------------------------------------------- coincident arcs
@pytest.mark.parametrize(
    "rows",
    [
        [(0, 0, 0, 0, 2, 0, 1), (0, 0, 0, 0, 2, 0, 1)],  # identical circles
        [(0, 0, 0, 0, 2, 0, 1), (0, 0, 0, 0, 2 + 1e-5, 0.5, 1.5)],  # same circle, overlap
        [(0, 0, 0.2, 0, 2, 0, 1), (0, 0, 0.2, 0, 2, 0.2, 1.2)],  # same ellipse
        [(0, 0, 0.2, 0, 2, 0.2, 1.2), (0.2, 0, 0, 0, 2, 0.4, 1.4)],  # foci swapped
    ],
)
def test_coincident_arcs_are_skipped(rows: list[tuple[float, ...]]) -> None:
    arcs = _arcs(rows)
    assert len(arc_intersections(arcs, [[0, 1]])) == 0
    assert len(arc_intersections(arcs)) == 0
    graph = intersection_graph(arcs)
    assert graph.number_of_nodes() == 2 and graph.number_of_edges() == 0


def test_nearly_coincident_circles_still_cross() -> None:
    arcs = _arcs([(0, 0, 0, 0, 2, 1.0, 2.0), (1e-3, 0, 1e-3, 0, 2, 1.0, 2.0)])
    table = arc_intersections(arcs)
    assert len(table) == 1
    np.testing.assert_allclose(table.points[0], [5e-4, math.sqrt(1 - 2.5e-7)], atol=1e-9)
    assert table.angles[0] == pytest.approx(1e-3, rel=1e-3)


# ---------------------------------------------------------------------- candidate pairs
@settings(max_examples=25, deadline=None)
@given(st.data())
def test_candidate_pairs_finds_every_truly_intersecting_pair(data: st.DataObject) -> None:
    m = 14

    def floats(shape: int | tuple[int, int], lo: float, hi: float) -> np.ndarray:
        return data.draw(hnp.arrays(np.float64, shape, elements=st.floats(lo, hi)))

    q = floats((m, 2), -0.5, 0.5)  # a point of each arc (its middle), the range, the heading
    r = floats(m, 0.3, 2.0)
    th = floats(m, -math.pi, math.pi)
    tx = q - r[:, None] * np.column_stack([np.cos(th), np.sin(th)])
    ell = data.draw(hnp.arrays(bool, m))
    # the receiver stays short of the arc's middle (r >= 0.3 > 0.25): the path exceeds the
    # focal distance by 2 (r - off) >= 10 cm (off = r made path == focal, which ArcSet refuses)
    off = floats(m, 0.02, 0.25)[:, None] * np.column_stack([np.cos(th), np.sin(th)])
    sign = np.where(data.draw(hnp.arrays(bool, (m, 1))), 1.0, -1.0)
    rx = np.where(ell[:, None], tx + off * sign, tx)
    path = np.linalg.norm(q - tx, axis=1) + np.linalg.norm(q - rx, axis=1)
    half = floats(m, 0.1, 0.5)
    arcs = ArcSet.from_arrays(tx_xy=tx, rx_xy=rx, path=path, phi_lo=th - half, phi_hi=th + half)
    everything = np.column_stack(np.triu_indices(m, k=1))
    truth = arc_intersections(arcs, everything)
    far = np.ones(len(truth), dtype=bool)
    for k in range(m):
        on = (truth.i == k) | (truth.j == k)
        far[on] &= ~_near_end(arcs, truth.points[on], k)
    clear = truth.take(far & (truth.angles > CLEAR_ANGLE))
    found = {tuple(p) for p in candidate_pairs(arcs).tolist()}
    assert {(int(a), int(b)) for a, b in zip(clear.i, clear.j)} <= found
    assert len(arc_intersections(arcs)) <= len(truth)


def test_candidate_pairs_equal_the_bulk_strtree_query() -> None:
    arcs = _layout(300, seed=3)
    q = arcs.tree().query(arcs.geometry(), predicate="intersects")
    q = q[:, q[0] < q[1]].T
    expected = q[np.lexsort((q[:, 1], q[:, 0]))]
    got = candidate_pairs(arcs)
    assert got.dtype == np.int64 and got.shape[1] == 2
    np.testing.assert_array_equal(got, expected)
    assert np.all(got[:, 0] < got[:, 1])


def test_candidate_pairs_leaves_geometry_unprepared() -> None:
    import shapely

    arcs = _layout(60, seed=1)
    candidate_pairs(arcs)
    assert not np.any(shapely.is_prepared(arcs.geometry()))


def test_candidate_pairs_of_few_arcs() -> None:
    assert candidate_pairs(_arcs([])).shape == (0, 2)
    assert candidate_pairs(_arcs([(0, 0, 0, 0, 2, 0, 1)])).shape == (0, 2)


# ---------------------------------------------------------------------- realistic maps
def test_layout_intersections_are_accurate_and_complete() -> None:
    arcs = _layout(400, seed=7)
    assert np.any(arcs.kind == 1)
    table = arc_intersections(arcs)
    assert len(table) > 400
    _check_on_both(arcs, table)
    assert np.max(np.abs(arcs.path_residual(table.points, table.i))) < 1e-9
    assert np.max(np.abs(arcs.path_residual(table.points, table.j))) < 1e-9
    np.testing.assert_allclose(table.angles, _normal_angles(arcs, table), atol=1e-6)
    key = np.lexsort((table.phi_i, table.j, table.i))
    np.testing.assert_array_equal(key, np.arange(len(table)))
    # The numeric method on every pair, circles included, agrees with the closed form.
    pairs = candidate_pairs(arcs)
    numeric = _intersect(arcs, pairs, TOL, closed_form=False)
    assert len(numeric) == len(table)
    np.testing.assert_allclose(numeric.points, table.points, atol=1e-8)


def test_phi_is_unwrapped_across_pi() -> None:
    p = np.array([math.cos(3.3), math.sin(3.3)])  # on the unit circle, polar angle 3.3 > pi
    t, r = p + np.array([0.8, 0.0]), p + np.array([0.85, 0.05])
    path = float(np.linalg.norm(p - t) + np.linalg.norm(p - r))
    arcs = _arcs([(0, 0, 0, 0, 2, 2.8, 3.6), (*t, *r, path, math.pi - 0.3, math.pi + 0.3)])
    table = arc_intersections(arcs)
    assert len(table) == 1
    np.testing.assert_allclose(table.points[0], p, atol=1e-9)
    assert table.phi_i[0] == pytest.approx(3.3, abs=1e-9)
    assert arcs.phi_lo[1] <= table.phi_j[0] <= arcs.phi_hi[1]
    assert arcs.phi_lo[0] <= table.phi_i[0] <= arcs.phi_hi[0]
    assert table.phi_i[0] > math.pi
    np.testing.assert_allclose(arcs.points_at(table.phi_i, table.i), table.points, atol=1e-9)


# ---------------------------------------------------------------------- table
def test_table_for_arc_and_take() -> None:
    arcs = _arcs(
        [
            (0, 0, 0, 0, 2, 0, math.pi / 2),
            (1, 0, 1, 0, 2, math.pi / 2, math.pi),
            (0.2, 1.5, 0.2, 1.5, 1.6, -2.2, -1.0),
        ]
    )
    table = arc_intersections(arcs)
    assert len(table) >= 2
    hits = table.for_arc(1)
    assert len(hits) == int(np.sum((table.i == 1) | (table.j == 1)))
    assert np.all(np.diff(hits.phi) >= 0)
    np.testing.assert_allclose(arcs.points_at(hits.phi, np.full(len(hits), 1)), hits.points)
    np.testing.assert_allclose(arcs.points_at(hits.phi_other, hits.other), hits.points)
    sub = table.take(table.angles > 1.0)
    assert len(sub) == int(np.sum(table.angles > 1.0))
    with pytest.raises(ValueError):
        table.points[0, 0] = 1.0
    assert len(IntersectionTable.empty()) == 0


def test_table_rejects_bad_rows() -> None:
    with pytest.raises(ValueError, match="i < j"):
        IntersectionTable(i=[1], j=[0], points=[[0, 0]], angles=[0], phi_i=[0], phi_j=[0])
    with pytest.raises(ValueError, match="shape"):
        IntersectionTable(i=[0], j=[1], points=[0, 0], angles=[0], phi_i=[0], phi_j=[0])


def test_arc_intersections_rejects_bad_input() -> None:
    arcs = _arcs([(0, 0, 0, 0, 2, 0, 1.2), (1, 0, 1, 0, 2, 1.5, 3)])
    with pytest.raises(ValueError, match="itself"):
        arc_intersections(arcs, [[1, 1]])
    with pytest.raises(ValueError, match="index arcs"):
        arc_intersections(arcs, [[0, 2]])
    with pytest.raises(ValueError, match="shape"):
        arc_intersections(arcs, [0, 1, 1])
    with pytest.raises(ValueError, match="tol"):
        arc_intersections(arcs, tol=0.0)
    assert len(arc_intersections(arcs, np.zeros((0, 2), dtype=int))) == 0
    both = arc_intersections(arcs, [[1, 0], [0, 1]])
    assert len(both) == len(arc_intersections(arcs, [[0, 1]])) == 1


def test_arc_intersections_of_no_arcs() -> None:
    assert len(arc_intersections(_arcs([]))) == 0
    graph = intersection_graph(_arcs([]))
    assert graph.number_of_nodes() == 0


# ---------------------------------------------------------------------- graph
def test_intersection_graph_has_every_arc_and_edge_attributes() -> None:
    arcs = _layout(200, seed=5)
    table = arc_intersections(arcs)
    graph = intersection_graph(arcs, table=table)
    assert isinstance(graph, nx.Graph)
    assert sorted(graph.nodes) == list(range(len(arcs)))
    pairs = {(int(a), int(b)) for a, b in zip(table.i, table.j)}
    assert {tuple(sorted(e)) for e in graph.edges} == pairs
    n_points = 0
    for a, b, data in graph.edges(data=True):
        i, j = min(a, b), max(a, b)
        k = data["points"].shape[0]
        n_points += k
        assert data["points"].shape == (k, 2) and data["angles"].shape == (k,)
        assert set(data["phi"]) == {i, j}
        np.testing.assert_allclose(arcs.points_at(data["phi"][i], np.full(k, i)), data["points"])
        np.testing.assert_allclose(arcs.points_at(data["phi"][j], np.full(k, j)), data["points"])
    assert n_points == len(table)


def test_intersection_graph_keeps_every_point_of_every_pair_on_its_edge() -> None:
    # Arc 0 crosses arc 1 once; arcs 1 and 2 (a wide circle about the centre of an ellipse,
    # as in test_numeric_method_handles_several_extrema_along_an_arc) cross twice. Each edge
    # holds all of its pair's points, whichever pair comes first in the table.
    arcs = _arcs(
        [
            (1.5, 0, 1.5, 0, 2 * 0.8, 2.3, 2.8),
            (0, 0, 0, 0, 2 * 0.93, -0.2, 2.9),
            (-0.5, 0, 0.5, 0, 2.0, 0.01, 3.1),
        ]
    )
    table = arc_intersections(arcs)
    counts = {(int(a), int(b)): int(np.sum((table.i == a) & (table.j == b))) for a, b in
              zip(table.i, table.j)}  # fmt: skip
    assert counts[(0, 1)] == 1 and counts[(1, 2)] == 2
    graph = intersection_graph(arcs, table=table)
    for (a, b), k in counts.items():
        assert graph.edges[a, b]["points"].shape == (k, 2)


def test_intersection_graph_min_angle_filters_points_not_nodes() -> None:
    arcs = _layout(200, seed=6)
    table = arc_intersections(arcs)
    theta = float(np.median(table.angles))
    graph = intersection_graph(arcs, table=table, min_angle=theta)
    assert graph.number_of_nodes() == len(arcs)
    assert graph.graph["min_angle"] == theta
    kept = table.take(table.angles >= theta)
    assert graph.number_of_edges() == len({(a, b) for a, b in zip(kept.i, kept.j)})
    assert sum(d["angles"].shape[0] for _, _, d in graph.edges(data=True)) == len(kept)
    assert all(np.all(d["angles"] >= theta) for _, _, d in graph.edges(data=True))
    isolated = set(range(len(arcs))) - set(kept.i.tolist()) - set(kept.j.tolist())
    assert all(graph.degree[n] == 0 for n in isolated)
    empty = intersection_graph(arcs, table=table, min_angle=math.pi)
    assert empty.number_of_edges() == 0 and empty.number_of_nodes() == len(arcs)


def test_intersection_graph_computes_the_table_itself() -> None:
    arcs = _arcs([(0, 0, 0, 0, 2, 0, math.pi / 2), (1, 0, 1, 0, 2, math.pi / 2, math.pi)])
    graph = intersection_graph(arcs)
    assert list(graph.edges) == [(0, 1)]
    assert graph.edges[0, 1]["angles"][0] == pytest.approx(math.pi / 3)


def test_intersection_graph_rejects_a_foreign_table() -> None:
    arcs = _arcs([(0, 0, 0, 0, 2, 0, 1)])
    table = IntersectionTable(i=[0], j=[3], points=[[0, 0]], angles=[0], phi_i=[0], phi_j=[0])
    with pytest.raises(ValueError, match="only 1 arcs"):
        intersection_graph(arcs, table=table)
    with pytest.raises(ValueError, match="min_angle"):
        intersection_graph(arcs, min_angle=math.nan)


# ---------------------------------------------------------------------- the shared ArcGraph
def _fan(target: tuple[float, float] = (0.0, 1.0)) -> ArcSet:
    """Five circular arcs from transmitters along y = 0 whose ranges meet at ``target``, and one
    arc far away that crosses none of them."""
    xs = np.array([-0.4, -0.2, 0.0, 0.2, 0.4])
    tx = np.column_stack([xs, np.zeros(5)])
    d = np.asarray(target) - tx
    r = np.hypot(d[:, 0], d[:, 1])
    mid = np.arctan2(d[:, 1], d[:, 0])
    return ArcSet.from_arrays(
        tx_xy=np.vstack([tx, [[5.0, 5.0]]]),
        path=np.append(2 * r, 1.0),
        phi_lo=np.append(mid - 0.3, 0.0),
        phi_hi=np.append(mid + 0.3, 0.5),
    )


def test_arc_graph_shares_the_table_and_graphs_of_its_arcs() -> None:
    arcs = _fan()
    g = ArcGraph.of(arcs)
    want = arc_intersections(arcs)
    got = g.table()
    assert g.table() is got  # computed once
    assert np.array_equal(got.i, want.i) and np.array_equal(got.j, want.j)
    np.testing.assert_array_equal(got.points, want.points)
    # the default graph is every intersection (theta_t = 0), as intersection_graph's default
    full = g.graph()
    assert sorted(full.edges) == sorted(intersection_graph(arcs).edges)
    assert full.number_of_nodes() == len(arcs) and full.degree(5) == 0
    assert full.number_of_edges() == len({(int(a), int(b)) for a, b in zip(want.i, want.j)})
    assert full.number_of_edges() == 10  # the five arcs all cross near the target
    steep = g.graph(math.radians(30.0))
    assert sorted(steep.edges) == sorted(
        intersection_graph(arcs, min_angle=math.radians(30.0)).edges
    )
    assert steep.number_of_edges() < full.number_of_edges()


def test_arc_graph_groups_the_arcs_that_agree_on_one_reflector() -> None:
    g = ArcGraph.of(_fan())
    groups = g.reflector_groups(min_angle=0.0, agree=0.01, min_size=3)
    assert [x.tolist() for x in groups] == [[0, 1, 2, 3, 4]]
    assert g.reflector_groups(min_angle=0.0, agree=0.01, min_size=6) == []


def test_equal_groups_come_in_the_order_of_their_smallest_arc() -> None:
    # Two five-arc fans, 3 m apart, their rows interleaved: fan A is arcs {0, 5, 6, 7, 8},
    # fan B {1, 2, 3, 4, 9}. Equal sizes, so the group holding arc 0 comes first.
    a = b = _fan((0.0, 1.0))
    fan_b = ArcSet.from_arrays(
        tx_xy=b.tx_xy[:5] + np.array([3.0, 0.0]),
        path=b.path[:5],
        phi_lo=b.phi_lo[:5],
        phi_hi=b.phi_hi[:5],
    )
    order = [("a", 0), ("b", 0), ("b", 1), ("b", 2), ("b", 3),
             ("a", 1), ("a", 2), ("a", 3), ("a", 4), ("b", 4)]  # fmt: skip
    src = {"a": a, "b": fan_b}
    arcs = ArcSet.from_arrays(
        tx_xy=[src[f].tx_xy[k] for f, k in order],
        path=[src[f].path[k] for f, k in order],
        phi_lo=[src[f].phi_lo[k] for f, k in order],
        phi_hi=[src[f].phi_hi[k] for f, k in order],
    )
    groups = ArcGraph.of(arcs).reflector_groups(min_angle=0.0, agree=0.01, min_size=3)
    assert [x.tolist() for x in groups] == [[0, 5, 6, 7, 8], [1, 2, 3, 4, 9]]


def test_near_tangent_points_merge_whichever_pair_they_belong_to() -> None:
    # The merge of points closer than 3 tol runs along each pair: the pair (1, 2), after the
    # pair (0, 1) with its own crossing, merges its two near-tangent crossings (5e-5 mm apart)
    # just as it does alone.
    base = _arcs([(0, 0, 0.2, 0.05, 3.0, 0.2, 1.0)])
    arcs = _tangent_circle(base, 0, 0.55, 0.4, 1.0)
    c = arcs.tx_xy[1] + 1e-9 * (base.points_at([0.55], [0])[0] - arcs.tx_xy[1]) / 0.4
    r = float(np.hypot(*base.points_at([0.8], [0])[0]))
    rows = [
        (0.0, 0.0, 0.0, 0.0, 2.0 * r, 0.2, 1.0),  # a circle about T crossing the ellipse at 0.8
        (*arcs.tx_xy[0], *arcs.rx_xy[0], arcs.path[0], arcs.phi_lo[0], arcs.phi_hi[0]),
        (c[0], c[1], c[0], c[1], arcs.path[1], arcs.phi_lo[1], arcs.phi_hi[1]),
    ]
    alone = arc_intersections(_arcs(rows[1:]), [[0, 1]])
    both = arc_intersections(_arcs(rows), [[0, 1], [1, 2]])
    assert len(alone) == 1
    assert np.count_nonzero((both.i == 0) & (both.j == 1)) >= 1
    assert np.count_nonzero((both.i == 1) & (both.j == 2)) == 1


@pytest.mark.parametrize(("gap", "touch"), [(1e-5, True), (5e-5, False)])
def test_a_near_miss_touches_only_within_half_the_tolerance(gap: float, touch: bool) -> None:
    # An elliptic arc (numeric method) and a circle moved ``gap`` away from tangency: the
    # nearest approach has a path residual of about 2 gap, a touch only below tol / 2 = 5e-5.
    base = _arcs([(0, 0, 0.2, 0.05, 3.0, 0.2, 1.0)])
    arcs = _tangent_circle(base, 0, 0.55, 0.4, 1.0)
    c = arcs.tx_xy[1] - gap * (base.points_at([0.55], [0])[0] - arcs.tx_xy[1]) / 0.4
    moved = _arcs(
        [
            (*arcs.tx_xy[0], *arcs.rx_xy[0], arcs.path[0], arcs.phi_lo[0], arcs.phi_hi[0]),
            (c[0], c[1], c[0], c[1], arcs.path[1], arcs.phi_lo[1], arcs.phi_hi[1]),
        ]
    )
    assert len(arc_intersections(moved, [[0, 1]])) == (1 if touch else 0)


def test_circles_further_apart_than_a_quarter_tolerance_do_not_touch() -> None:
    # the closed form's touch rule: a gap of at most tol / 4 (2.5e-5 m at the default tol)
    for gap, n in [(2.4e-5, 1), (3e-5, 0)]:
        arcs = ArcSet.from_arrays(
            tx_xy=[[0.0, 0.0], [2.0 + gap, 0.0]],
            path=[2.0, 2.0],
            phi_lo=[-0.3, math.pi - 0.3],
            phi_hi=[0.3, math.pi + 0.3],
        )
        assert len(arc_intersections(arcs, [[0, 1]])) == n


@pytest.mark.parametrize("gap", [0.0, 1e-9, 1e-5])
def test_circles_a_hair_apart_touch_at_the_middle_of_the_gap(gap: float) -> None:
    # radius 1 about (0, 0) and about (2 + gap, 0): within the tolerance (1e-4 m) they touch,
    # at the point halfway between their nearest points, (1 + gap / 2, 0), at angle 0
    arcs = ArcSet.from_arrays(
        tx_xy=[[0.0, 0.0], [2.0 + gap, 0.0]],
        path=[2.0, 2.0],
        phi_lo=[-0.3, math.pi - 0.3],
        phi_hi=[0.3, math.pi + 0.3],
    )
    table = arc_intersections(arcs, [[0, 1]])
    np.testing.assert_allclose(table.points, [[1.0 + gap / 2, 0.0]], atol=1e-9)
    assert table.angles[0] == pytest.approx(0.0, abs=1e-9)


def _fan_and_a_loose_triangle() -> ArcSet:
    """:func:`_fan` (arcs 0-4 meet at (0, 1)) and three unit-path circles 5-7 near (5, 5) that
    cross pairwise at three points 5-10 cm apart, at 60, 55 and 42 degrees: (5, 6) at
    (5.25, 5 + sqrt(3) / 4), (5, 7) and (6, 7) at arc 6's polar angle 2.3."""
    fan = _fan()
    p = np.array([5.5 + 0.5 * math.cos(2.3), 5.0 + 0.5 * math.sin(2.3)])
    return ArcSet.from_arrays(
        tx_xy=np.vstack([fan.tx_xy[:5], [[5.0, 5.0], [5.5, 5.0]], p + np.array([0.0, 0.5])]),
        path=np.append(fan.path[:5], [1.0, 1.0, 1.0]),
        phi_lo=np.append(fan.phi_lo[:5], [0.8, 1.8, -1.9]),
        phi_hi=np.append(fan.phi_hi[:5], [1.3, 2.4, -1.2]),
    )


@pytest.mark.parametrize("min_size", [1, 2])
def test_reflector_groups_of_two_arcs_need_no_other_crossing(min_size: int) -> None:
    # min_size 2 asks for min_size - 2 = 0 other points: every crossing of two arcs counts (the
    # paper's ATM and TBF take one crossing as a reflector), so the three circles that cross
    # pairwise at three separate points are a group; min_size 1 is the same, as a group is made
    # of edges. From min_size 3 on, each of their crossings needs another point within agree.
    arcs = _fan_and_a_loose_triangle()
    table = arc_intersections(arcs)
    loose = table.i >= 5
    assert [(int(a), int(b)) for a, b in zip(table.i[loose], table.j[loose])] == [
        (5, 6), (5, 7), (6, 7)
    ]  # fmt: skip
    np.testing.assert_allclose(table.points[loose][0], [5.25, 5.0 + math.sqrt(3) / 4], atol=1e-9)
    gaps = np.linalg.norm(table.points[loose][:, None] - table.points[loose][None], axis=2)
    assert np.all(gaps[np.triu_indices(3, 1)] > 0.05)
    g = ArcGraph.of(arcs)
    groups = g.reflector_groups(min_angle=0.0, agree=0.01, min_size=min_size)
    assert [x.tolist() for x in groups] == [[0, 1, 2, 3, 4], [5, 6, 7]]
    steep = g.reflector_groups(min_angle=math.radians(61.0), agree=0.01, min_size=min_size)
    assert [5, 6, 7] not in [x.tolist() for x in steep]  # their crossings are at 42-60 degrees
    for n in (3, 4, 5):
        assert [x.tolist() for x in g.reflector_groups(min_angle=0.0, agree=0.01, min_size=n)] == [
            [0, 1, 2, 3, 4]
        ]


@pytest.mark.parametrize("big_first", [True, False])
@pytest.mark.parametrize("gap", [0.0, 1e-9, 1e-5])
def test_a_circle_a_hair_inside_another_touches_at_the_middle_of_the_gap(
    big_first: bool, gap: float
) -> None:
    # radius 1 about (0, 0) and radius 0.5 about (0.5 - gap, 0), inside it: the nearest points
    # are (1, 0) and (1 - gap, 0), on the side away from the small circle's centre, so the
    # touch is at (1 - gap / 2, 0), whichever circle is arc i
    rows = [((0.0, 0.0), 2.0), ((0.5 - gap, 0.0), 1.0)]
    if not big_first:
        rows.reverse()
    arcs = ArcSet.from_arrays(
        tx_xy=[c for c, _ in rows], path=[p for _, p in rows], phi_lo=[-0.3] * 2, phi_hi=[0.3] * 2
    )
    table = arc_intersections(arcs, [[0, 1]])
    np.testing.assert_allclose(table.points, [[1.0 - gap / 2, 0.0]], atol=1e-9)
    assert table.angles[0] == pytest.approx(0.0, abs=1e-6)


def test_roots_are_refined_by_newton_steps_not_by_halving_the_bracket() -> None:
    # An ellipse crossing a circle at about 59 degrees, bracketed by a whole 0.1 rad sample
    # interval of the circle: Newton's method from the secant point reaches |g| < 1e-12 in a
    # handful of steps (quadratic convergence); halving the bracket would need about 35.
    arcs = _arcs([(0, 0, 0, 0, 2.0, 0.0, 1.5), (0.6, -0.2, 1.1, 0.1, 1.6, 1.2, 3.0)])
    phi = np.linspace(0.0, 1.5, 16)  # 0.1 rad apart
    pts = arcs.points_at(phi, np.zeros(16, dtype=np.int64))
    g = arcs.path_residual(pts, np.ones(16, dtype=np.int64))
    (k,) = np.flatnonzero(np.sign(g[1:]) != np.sign(g[:-1]))
    geom = _Pairs(arcs, np.array([0]), np.array([1]))
    calls = []

    class Counting:
        def g(self, x: np.ndarray, kk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            calls.append(x.shape[0])
            return geom.g(x, kk)

    root = _refine_roots(
        Counting(),  # type: ignore[arg-type]
        phi[k : k + 1],
        phi[k + 1 : k + 2],
        g[k : k + 1],
        g[k + 1 : k + 2],
        np.array([0]),
    )
    assert phi[k] < root[0] < phi[k + 1]
    residual = arcs.path_residual(arcs.points_at(root, [0]), [1])
    assert abs(residual[0]) < 1e-11
    assert len(calls) <= 6, calls


def _pushed_tangent_circle(base: ArcSet, side: float, depth: float) -> tuple[float, ...]:
    """A 0.4 m circle tangent to ``base``'s arc 0 at 0.55 rad, outside (side 1) or inside
    (side -1) it, its centre moved ``depth`` towards the tangent point: it crosses twice. Its
    interval is shifted by 0.0123 rad, so the near-tangency lies inside a sample interval of the
    numeric method (5.75 of its ten 0.05 rad intervals from the start), not on a sample."""
    arcs = _tangent_circle(base, 0, 0.55, 0.4, side)
    q = base.points_at([0.55], [0])[0]
    c = arcs.tx_xy[1] + depth * (q - arcs.tx_xy[1]) / 0.4
    lo, hi = arcs.phi_lo[1] + 0.0123, arcs.phi_hi[1] + 0.0123
    return (c[0], c[1], c[0], c[1], arcs.path[1], lo, hi)


@pytest.mark.parametrize("order", [(1.0, -1.0), (-1.0, 1.0)])
@pytest.mark.parametrize("depth", [1e-3, 1e-5, 1e-6])
def test_near_tangent_crossings_from_inside_and_outside_in_one_call(
    order: tuple[float, float], depth: float
) -> None:
    # Along a 0.4 m circle outside the ellipse the other's focal residual g has a minimum at the
    # near-tangency, along one inside it a maximum (|g'| < 1 m/rad everywhere on so small a
    # circle); either way, alone or after the other pair in one call, both crossings are found
    # where the reference (each circle walked in 20 001 steps, 10 um) sees the residual change sign.
    row0 = (0.0, 0.0, 0.2, 0.05, 3.0, 0.2, 1.0)
    base = _arcs([row0])
    rows = [row0, *(_pushed_tangent_circle(base, side, depth) for side in order)]
    arcs = _arcs(rows)
    table = arc_intersections(arcs, [[0, 1], [0, 2]])
    _check_on_both(arcs, table)
    for k in (1, 2):
        want = _dense_crossings(arcs, k, 0, n=20_001)
        assert want.shape == (2, 2)
        got = table.points[table.j == k]
        assert got.shape == (2, 2)
        order = np.argsort(got[:, 0]), np.argsort(want[:, 0])
        np.testing.assert_allclose(got[order[0]], want[order[1]], atol=2e-5)
        alone = arc_intersections(_arcs([row0, rows[k]]), [[0, 1]])
        np.testing.assert_array_equal(alone.points, got)


@pytest.mark.parametrize("company", [False, True])
@pytest.mark.parametrize(("side", "depth"), [(1.0, 8e-4), (-1.0, 4e-4)])
@pytest.mark.parametrize("keep", ["after", "before"])
def test_a_shallow_crossing_cut_before_its_extremum_is_one_root_not_a_touch(
    side: float, depth: float, keep: str, company: bool
) -> None:
    # At tol = 4 mm a 0.4 m circle pushed 0.8 mm across the ellipse's arc from outside (0.4 mm
    # from inside, where the curvatures differ less) has an extremum of g within tol / 2 (1.6
    # and 0.8 mm) and its two crossings about 2.2 and 2.1 cm (0.056 and 0.052 rad) either side,
    # further apart than the 3 tol merge. The circle's
    # interval keeps one crossing (0.07 rad past the near-tangency, 0.03 rad before it, or
    # the mirror image): the numeric method's four sample intervals then hold the extremum in
    # the second and the crossing in the last (first). That is one point, at the crossing the
    # reference (the circle walked in 20 001 steps) finds; the extremum is no touch, as g
    # changes sign between it and the arc's end. With ``company`` a second pair (a circle
    # about the ellipse's transmitter, crossing it once at 0.8 rad, ending outside it) follows
    # in the same call, so the pair's end is not the last break point of the batch.
    tol = 4e-3
    row0 = (0.0, 0.0, 0.2, 0.05, 3.0, 0.2, 1.0)
    base = _arcs([row0])
    c = _pushed_tangent_circle(base, side, depth)
    q = base.points_at([0.55], [0])[0]
    toward = math.atan2(q[1] - c[1], q[0] - c[0])
    lo, hi = (toward - 0.03, toward + 0.07) if keep == "after" else (toward - 0.07, toward + 0.03)
    r = float(np.hypot(*base.points_at([0.8], [0])[0]))
    other = [(0.0, 0.0, 0.0, 0.0, 2.0 * r, 0.7, 0.9)] if company else []
    arcs = _arcs([row0, (*c[:5], lo, hi), *other])
    want = _dense_crossings(arcs, 1, 0, n=20_001)
    assert want.shape == (1, 2)
    table = arc_intersections(arcs, [[0, 1], [0, 2]] if company else [[0, 1]], tol=tol)
    first = table.j == 1
    assert np.count_nonzero(first) == 1
    np.testing.assert_allclose(table.points[first], want, atol=2e-5)
    assert abs(arcs.path_residual(table.points[first], [0])[0]) < 1e-9
    if company:
        np.testing.assert_allclose(table.points[~first], base.points_at([0.8], [0]), atol=1e-9)


def test_a_touch_at_exactly_zero_degrees_is_an_edge_of_the_default_graph() -> None:
    # radius 1 about (0, 0) and 0.5 about (0.5, 0) touch at (1, 0), at the polar angle 0 of
    # both, with the tangent (0, 1): the transversal angle is exactly 0, and min_angle = 0
    # keeps every intersection
    arcs = ArcSet.from_arrays(
        tx_xy=[[0.0, 0.0], [0.5, 0.0]], path=[2.0, 1.0], phi_lo=[-0.3, -0.3], phi_hi=[0.3, 0.3]
    )
    table = arc_intersections(arcs, [[0, 1]])
    assert table.angles.tolist() == [0.0]
    assert list(intersection_graph(arcs, table=table).edges) == [(0, 1)]
    groups = ArcGraph(arcs).reflector_groups(min_angle=0.0, agree=0.01, min_size=2)
    assert [x.tolist() for x in groups] == [[0, 1]]


@pytest.mark.parametrize("company", [False, True])
@pytest.mark.parametrize("side", [1.0, -1.0])
def test_a_touch_in_the_last_sample_interval_of_a_pair_is_found(side: float, company: bool) -> None:
    # A 0.4 m circle 10 um clear of the ellipse's arc (outside or inside it), g within tol / 2
    # at its nearest approach and no crossing, its interval ending 0.01 rad past that point:
    # the extremum lies in the last of the numeric method's seven sample intervals. It is one
    # touch, at the tangent point to within the gap, alone or with a second pair (a circle
    # crossing the ellipse once at 0.8 rad) after it in the same call.
    row0 = (0.0, 0.0, 0.2, 0.05, 3.0, 0.2, 1.0)
    base = _arcs([row0])
    c = _pushed_tangent_circle(base, side, -1e-5)
    q = base.points_at([0.55], [0])[0]
    toward = math.atan2(q[1] - c[1], q[0] - c[0])
    r = float(np.hypot(*base.points_at([0.8], [0])[0]))
    other = [(0.0, 0.0, 0.0, 0.0, 2.0 * r, 0.7, 0.9)] if company else []
    arcs = _arcs([row0, (*c[:5], toward - 0.3, toward + 0.01), *other])
    assert _dense_crossings(arcs, 1, 0, n=20_001).shape == (0, 2)
    table = arc_intersections(arcs, [[0, 1], [0, 2]] if company else [[0, 1]])
    first = table.j == 1
    assert np.count_nonzero(first) == 1
    np.testing.assert_allclose(table.points[first], [q], atol=2e-5)
    assert table.angles[first][0] < 1e-3
    if company:
        np.testing.assert_allclose(table.points[~first], base.points_at([0.8], [0]), atol=1e-9)


def test_two_needle_ellipses_one_ulp_over_their_focal_distance_do_not_exhaust_memory() -> None:
    # found by test_candidate_pairs_finds_every_truly_intersecting_pair outside CI: a speed
    # bound of ~1e15 m/rad asked for ~4e16 samples of one pair (MemoryError); now refused with
    # one line naming the arcs before anything is allocated
    tx = np.array([[-0.55, 0.0], [-0.4, -0.15]])
    rx = np.array([[-0.25, 0.0], [-0.4, 0.15]])
    path = np.linalg.norm(rx - tx, axis=1) * (1 + 4e-16)  # ArcSet accepts them
    arcs = ArcSet.from_arrays(tx_xy=tx, rx_xy=rx, path=path, phi_lo=[-0.5, 1.0], phi_hi=[0.5, 2.0])
    with pytest.raises(BudgetError, match=r"intersections of arcs [01] and [01] \(.* samples"):
        arc_intersections(arcs, [[0, 1]])  # the segments cross at (-0.4, 0)
    # a thin but physical ellipse (path 1 mm over the 30 cm baseline) is still computed
    path = np.linalg.norm(rx - tx, axis=1) + 1e-3
    arcs = ArcSet.from_arrays(tx_xy=tx, rx_xy=rx, path=path, phi_lo=[-0.5, 1.0], phi_hi=[0.5, 2.0])
    assert len(arc_intersections(arcs, [[0, 1]]).points) >= 1


def test_candidate_pairs_refuse_a_needle_ellipse_before_sampling_it() -> None:
    # candidate_pairs samples every arc's outline: a needle ellipse (path 4e-16 over its
    # baseline) would need ~1e18 samples (a random draw once asked numpy for 7.88 EiB); it
    # is one BudgetError line naming the arc, and a 1 mm thin one is still sampled
    tx = np.array([[0.0, 0.0], [0.0, 0.5]])
    rx = np.array([[0.3, 0.0], [0.0, 0.5]])
    path = np.array([0.3 * (1 + 4e-16), 1.0])
    arcs = ArcSet.from_arrays(tx_xy=tx, rx_xy=rx, path=path, phi_lo=[-0.5, -1.0], phi_hi=[0.5, 1.0])
    with pytest.raises(BudgetError, match=r"along arc 0: an ellipse almost flat"):
        candidate_pairs(arcs)
    thin = ArcSet.from_arrays(
        tx_xy=tx, rx_xy=rx, path=[0.301, 1.0], phi_lo=[-0.5, -1.0], phi_hi=[0.5, 1.0]
    )
    assert candidate_pairs(thin).shape[1] == 2


def _circle_through(p: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre and radius of the circle through the three points ``p`` (3, 2)."""
    (x1, y1), (x2, y2), (x3, y3) = p
    d = 2 * (x1 * (y2 - y3) + x2 * (y3 - y1) + x3 * (y1 - y2))
    s1, s2, s3 = x1 * x1 + y1 * y1, x2 * x2 + y2 * y2, x3 * x3 + y3 * y3
    c = np.array(
        [
            s1 * (y2 - y3) + s2 * (y3 - y1) + s3 * (y1 - y2),
            s1 * (x3 - x2) + s2 * (x1 - x3) + s3 * (x2 - x1),
        ]
    )
    return c / d, float(np.linalg.norm(p[0] - c / d))


@pytest.mark.parametrize("shift", [0.0, 0.02, 0.03, 0.07])
def test_a_circle_through_three_close_points_of_an_ellipse_crosses_it_three_times(
    shift: float,
) -> None:
    # The circle through three points 4.5 cm apart of an ellipse (foci (+-2, 0), a = 2.5),
    # where the ellipse's radius of curvature is 3 m, crosses it at exactly those points, with
    # two extrema of g between them, 10 cm of the circle in all: the circle's samples (2 cm
    # apart by its speed bound, 3 m/rad) must separate them wherever its interval starts;
    # at 0.1 rad (30 cm) they would share one interval.
    a, f = 2.5, 2.0
    b = math.sqrt(a * a - f * f)
    ts = np.linspace(0.05, 1.5, 2000)
    radius = (a * a * np.sin(ts) ** 2 + b * b * np.cos(ts) ** 2) ** 1.5 / (a * b)
    t0 = ts[np.argmin(np.abs(radius - 3.0))]
    t = np.array([t0 - 0.02, t0, t0 + 0.02])
    p = np.column_stack([a * np.cos(t), b * np.sin(t)])
    c, r = _circle_through(p)
    mid = math.atan2(p[1, 1] - c[1], p[1, 0] - c[0])
    lo = mid - 0.05 - shift
    arcs = ArcSet.from_arrays(
        tx_xy=[[-f, 0.0], c], rx_xy=[[f, 0.0], c], path=[2 * a, 2 * r],
        phi_lo=[0.05, lo], phi_hi=[0.65, lo + 0.2],
    )  # fmt: skip
    # (20 000 steps: at some shifts one of 20 001 lands on the middle point, where g is 0 and
    # the reference's sign test would count it twice)
    np.testing.assert_allclose(_dense_crossings(arcs, 1, 0, n=20_000), p, atol=2e-5)
    table = arc_intersections(arcs, [[0, 1]])
    np.testing.assert_allclose(table.points, p, atol=1e-9)


def test_edges_of_the_empty_and_the_smallest_cases() -> None:
    # no arcs and an explicit empty pair list: an empty table
    none = arc_intersections(_arcs([]), np.zeros((0, 2), dtype=np.int64))
    assert len(none) == 0 and none.points.shape == (0, 2)
    # two arcs crossing once: one table row, and with min_size 2 one group of both
    two = ArcSet.from_arrays(
        tx_xy=[[0, 0], [1, 0]], path=[2, 2], phi_lo=[0, np.pi / 2], phi_hi=[np.pi / 2, np.pi]
    )
    assert len(arc_intersections(two)) == 1
    groups = ArcGraph(two).reflector_groups(min_angle=0.0, agree=0.01, min_size=2)
    assert [x.tolist() for x in groups] == [[0, 1]]
    # the default graphs record min_angle 0 (every intersection), as the docstrings say
    assert intersection_graph(two).graph["min_angle"] == 0.0
    assert ArcGraph(two).graph().graph["min_angle"] == 0.0
    # a table naming arc m (one past the last) is foreign too
    table = IntersectionTable(i=[0], j=[2], points=[[0, 0]], angles=[0], phi_i=[0], phi_j=[0])
    with pytest.raises(ValueError, match="only 2 arcs"):
        intersection_graph(two, table=table)


@pytest.mark.parametrize("company", [False, True])
@pytest.mark.parametrize("side", [1.0, -1.0])
def test_a_touch_in_the_first_sample_interval_of_a_pair_is_found(
    side: float, company: bool
) -> None:
    # The mirror image of the last-interval touch: the circle's interval starts 0.01 rad before
    # its nearest approach, which lies in the first of seven sample intervals; with company, a
    # pair (a circle crossing the ellipse once at 0.8 rad) comes before it in the same call.
    row0 = (0.0, 0.0, 0.2, 0.05, 3.0, 0.2, 1.0)
    base = _arcs([row0])
    c = _pushed_tangent_circle(base, side, -1e-5)
    q = base.points_at([0.55], [0])[0]
    toward = math.atan2(q[1] - c[1], q[0] - c[0])
    r = float(np.hypot(*base.points_at([0.8], [0])[0]))
    other = [(0.0, 0.0, 0.0, 0.0, 2.0 * r, 0.7, 0.9)] if company else []
    arcs = _arcs([row0, *other, (*c[:5], toward - 0.01, toward + 0.3)])
    k = len(arcs) - 1
    assert _dense_crossings(arcs, k, 0, n=20_001).shape == (0, 2)
    table = arc_intersections(arcs, [[0, 1], [0, 2]] if company else [[0, 1]])
    touch = table.j == k
    assert np.count_nonzero(touch) == 1
    np.testing.assert_allclose(table.points[touch], [q], atol=2e-5)
    if company:
        np.testing.assert_allclose(table.points[~touch], base.points_at([0.8], [0]), atol=1e-9)


def test_an_arc_starting_at_the_other_arcs_receiver_is_intersected_cleanly() -> None:
    # The circle's first sample is exactly the ellipse's receiver (1, 0), where the unit vector
    # from that focus is 0 / 0: it must not turn into NaN (a RuntimeWarning is an error here),
    # and the crossing at the circle's polar angle 0.25 is found.
    p = np.array([math.cos(0.25), math.sin(0.25)])
    t, r = np.array([1.5, 0.6]), np.array([1.0, 0.0])
    path = float(np.linalg.norm(p - t) + np.linalg.norm(p - r))
    mid = math.atan2(p[1] - t[1], p[0] - t[0])
    arcs = ArcSet.from_arrays(
        tx_xy=[[0.0, 0.0], t], rx_xy=[[0.0, 0.0], r], path=[2.0, path],
        phi_lo=[0.0, mid - 0.6], phi_hi=[0.5, mid + 0.6],
    )  # fmt: skip
    table = arc_intersections(arcs, [[0, 1]])
    np.testing.assert_allclose(table.points, [p], atol=1e-9)
