"""Vote grids, arc cells and ray cells (sonarmap.grid)."""

from __future__ import annotations

import itertools
import math
from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from sonarmap.arcs import ArcSet
from sonarmap.doi import Rays
from sonarmap.grid import ArcCells, CellRule, GridSpec, RayCells, arc_cells, ray_cells, vote_grid

SETTINGS = settings(max_examples=60, deadline=None)

# ---------------------------------------------------------------------------- strategies


@st.composite
def arc_sets(draw: st.DrawFn, max_arcs: int = 6, elliptical: bool = True) -> ArcSet:
    """Small random ArcSets, circles and (optionally) ellipses, around the unit square."""
    m = draw(st.integers(1, max_arcs))
    tx = draw(hnp.arrays(np.float64, (m, 2), elements=st.floats(-0.2, 0.2)))
    ell = draw(hnp.arrays(bool, m)) if elliptical else np.zeros(m, dtype=bool)
    offset = draw(hnp.arrays(np.float64, (m, 2), elements=st.floats(-0.15, 0.15)))
    rx = tx + np.where(ell[:, None], offset, 0.0)
    focal = np.linalg.norm(rx - tx, axis=1)
    path = focal + draw(hnp.arrays(np.float64, m, elements=st.floats(0.1, 1.2)))
    lo = draw(hnp.arrays(np.float64, m, elements=st.floats(-math.pi, math.pi)))
    span = draw(hnp.arrays(np.float64, m, elements=st.floats(0.0, math.radians(60))))
    return ArcSet.from_arrays(tx_xy=tx, rx_xy=rx, path=path, phi_lo=lo, phi_hi=lo + span)


grids = st.builds(
    lambda ox, oy, res, rows, cols: GridSpec(origin=(ox, oy), resolution=res, shape=(rows, cols)),
    st.floats(-1.0, -0.5),
    st.floats(-1.0, -0.5),
    st.sampled_from([0.02, 0.03, 0.05]),
    st.integers(5, 60),
    st.integers(5, 60),
)


def reference_votes(arcs: ArcSet, spec: GridSpec, spacing: float) -> np.ndarray:
    """Slow reference: one Python set of cells per arc, from the same samples."""
    votes = np.zeros(spec.shape, dtype=np.int64)
    samples = arcs.sample(spacing)
    for i in range(len(arcs)):
        pts = samples.points[samples.arc == i]
        cells = set()
        for x, y in pts:
            r, c = spec.rowcol(x, y)
            if 0 <= r < spec.shape[0] and 0 <= c < spec.shape[1]:
                cells.add((int(r), int(c)))
        for r, c in cells:
            votes[r, c] += 1
    return votes


def chebyshev(a: tuple[int, int], b: tuple[int, int]) -> int:
    return max(abs(a[0] - b[0]), abs(a[1] - b[1]))


def connected(cells: list[tuple[int, int]], *, diagonal: bool) -> bool:
    """Whether a set of cells is one 4- or 8-connected component (BFS)."""
    if not cells:
        return True
    todo, seen, pool = [cells[0]], {cells[0]}, set(cells)
    steps = [(0, 1), (1, 0), (0, -1), (-1, 0)]
    if diagonal:
        steps += [(1, 1), (1, -1), (-1, 1), (-1, -1)]
    while todo:
        r, c = todo.pop()
        for dr, dc in steps:
            nb = (r + dr, c + dc)
            if nb in pool and nb not in seen:
                seen.add(nb)
                todo.append(nb)
    return len(seen) == len(pool)


# ---------------------------------------------------------------------------- vote grid


@SETTINGS
@given(arc_sets(), grids)
def test_chain_vote_grid_matches_slow_reference(arcs: ArcSet, spec: GridSpec) -> None:
    votes = vote_grid(arcs, spec, cells="chain")
    assert votes.shape == spec.shape and votes.dtype == np.int32
    np.testing.assert_array_equal(votes, reference_votes(arcs, spec, spec.resolution / 2))


def test_vote_grid_counts_an_arc_once_per_cell() -> None:
    # A tiny arc inside one cell gives many samples there but one vote.
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(10, 10))
    arcs = ArcSet.from_arrays(
        tx_xy=[[0.52, 0.55]] * 3, path=[0.04] * 3, phi_lo=[-0.1] * 3, phi_hi=[0.1] * 3
    )
    assert vote_grid(arcs, spec).sum() == 3 and vote_grid(arcs, spec)[5, 5] == 3
    votes = vote_grid(arcs, spec, cells="chain", spacing=0.0001)
    assert votes.sum() == 3 and votes[5, 5] == 3


def test_vote_grid_counts_an_arc_that_comes_back_once() -> None:
    # The top of this circle pokes above the row line y = 1.00 for less than a
    # cell's width: the arc goes (99, 60) -> (100, 60) -> (99, 60), so its keys
    # repeat without being consecutive duplicates.
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.01, shape=(120, 120))
    arcs = ArcSet.from_arrays(
        tx_xy=[[0.605, 0.0]],
        path=[2 * 1.00001],
        phi_lo=[math.pi / 2 - 0.0049],
        phi_hi=[math.pi / 2 + 0.0049],
    )
    samples = arcs.sample(spec.resolution / 2)
    rows, cols = spec.rowcol(samples.points[:, 0], samples.points[:, 1])
    sequence = [k for k, _ in itertools.groupby(zip(rows.tolist(), cols.tolist()))]
    assert sequence == [(99, 60), (100, 60), (99, 60)]  # the arc really does come back
    cells = arc_cells(arcs, spec)
    assert list(zip(cells.row.tolist(), cells.col.tolist())) == [(99, 60), (100, 60)]
    votes = vote_grid(arcs, spec)
    assert votes[99, 60] == 1 and votes[100, 60] == 1 and votes.sum() == 2


def test_vote_grid_empty_and_outside() -> None:
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(4, 4))
    empty = ArcSet.from_arrays(tx_xy=np.zeros((0, 2)), path=[], phi_lo=[], phi_hi=[])
    assert vote_grid(empty, spec).sum() == 0
    far = ArcSet.from_arrays(tx_xy=[[10.0, 10.0]], path=[1.0], phi_lo=[0.0], phi_hi=[0.3])
    assert vote_grid(far, spec).sum() == 0
    assert len(arc_cells(far, spec)) == 0


@pytest.mark.parametrize("spacing", [0.0, -1.0, 0.1, 0.2, math.nan])
def test_spacing_must_be_below_the_resolution(spacing: float) -> None:
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(4, 4))
    arcs = ArcSet.from_arrays(tx_xy=[[0.0, 0.0]], path=[0.4], phi_lo=[0.0], phi_hi=[0.3])
    with pytest.raises(ValueError, match="spacing"):
        vote_grid(arcs, spec, cells="chain", spacing=spacing)


# ---------------------------------------------------------------------------- arc cells


@SETTINGS
@given(arc_sets(), grids)
def test_arc_cells_are_unique_grouped_and_agree_with_votes(arcs: ArcSet, spec: GridSpec) -> None:
    cells = arc_cells(arcs, spec)
    assert isinstance(cells, ArcCells)
    assert np.all(np.diff(cells.arc) >= 0)  # each arc's cells are contiguous
    assert np.all(spec.inside(cells.row, cells.col))
    triples = list(zip(cells.arc.tolist(), cells.row.tolist(), cells.col.tolist()))
    assert len(triples) == len(set(triples))
    counts = Counter(zip(cells.row.tolist(), cells.col.tolist()))
    votes = vote_grid(arcs, spec)
    assert votes.sum() == len(cells)
    for (r, c), k in counts.items():
        assert votes[r, c] == k


@SETTINGS
@given(arc_sets(), grids, st.floats(0.2, 0.9))
def test_chain_cells_lie_between_the_long_stays_and_the_touched_cells(
    arcs: ArcSet, spec: GridSpec, fraction: float
) -> None:
    """ "chain" samples the arc at most ``spacing`` apart: a cell holding a stretch of the arc
    longer than ``spacing`` must be there, and only cells the arc reaches can be. Checked on
    the curve itself, walked in 4000 steps of ``phi`` (not with the sampling chain uses)."""
    spacing = fraction * spec.resolution
    cells = arc_cells(arcs, spec, cells="chain", spacing=spacing)
    have = set(zip(cells.arc.tolist(), cells.row.tolist(), cells.col.tolist()))
    steps = 4000
    for k in range(len(arcs)):
        phi = np.linspace(arcs.phi_lo[k], arcs.phi_hi[k], steps + 1)
        pts = arcs.points_at(phi, np.full(phi.shape, k))
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        step = float(seg.max()) if seg.size else 0.0
        mid = 0.5 * (pts[1:] + pts[:-1])
        rows, cols = spec.rowcol(mid[:, 0], mid[:, 1])
        stay: Counter[tuple[int, int]] = Counter()
        for r, c, length in zip(rows.tolist(), cols.tolist(), seg.tolist(), strict=True):
            stay[(r, c)] += length
        mine = {(r, c) for (a, r, c) in have if a == k}
        for (r, c), length in stay.items():
            if spec.inside(r, c) and length > spacing + 3 * step:
                assert (r, c) in mine, ((r, c), length, spacing)
        # every chain cell is reached by the curve (to within one walking step)
        x0, y0 = spec.origin
        res = spec.resolution
        for r, c in mine:
            lo = np.array([x0 + c * res, y0 + r * res]) - step
            hi = lo + res + 2 * step
            assert np.any(np.all((pts >= lo) & (pts <= hi), axis=1)), (k, r, c)


@SETTINGS
@given(arc_sets(max_arcs=4), st.sampled_from(["supercover", "chain"]))
def test_arc_cells_form_an_8_connected_chain(arcs: ArcSet, rule: CellRule) -> None:
    # A grid that holds every arc entirely: each arc's cells must be one
    # 8-connected chain, and in the returned order every cell after the first
    # touches (8-adjacency) a cell already reached.
    spec = GridSpec.from_bounds((-1.6, -1.6, 1.6, 1.6), 0.02)
    cells = arc_cells(arcs, spec, cells=rule)
    for i in range(len(arcs)):
        sel = cells.arc == i
        chain = list(zip(cells.row[sel].tolist(), cells.col[sel].tolist()))
        assert chain, "an arc inside the grid has cells"
        assert connected(chain, diagonal=True)
        for k in range(1, len(chain)):
            assert min(chebyshev(chain[k], p) for p in chain[:k]) == 1
        # Ordered along the arc: the cells' centres follow increasing phi.
        x, y = spec.xy(cells.row[sel], cells.col[sel])
        phi = arcs.angle_of(np.column_stack([x, y]), i)
        rel = np.unwrap(phi - arcs.phi_lo[i])
        assert np.all(
            np.diff(rel) > -4 * spec.resolution / arcs.radius_at(rel + arcs.phi_lo[i], i)[:-1]
        )


# ---------------------------------------------------------------------------- supercover


@st.composite
def analytic_arcs(draw: st.DrawFn) -> ArcSet:
    """One circular or elliptical arc drawn from floats: centre, foci, path, angles."""
    tx = (draw(st.floats(-0.6, 0.6)), draw(st.floats(-0.6, 0.6)))
    if draw(st.booleans()):
        rx = tx
        path = 2.0 * draw(st.floats(0.01, 1.5))
    else:
        dist = draw(st.floats(0.001, 0.4))
        ang = draw(st.floats(-math.pi, math.pi))
        rx = (tx[0] + dist * math.cos(ang), tx[1] + dist * math.sin(ang))
        path = dist + draw(st.floats(0.005, 1.5))
    lo = draw(st.floats(-math.pi, math.pi))
    span = draw(st.one_of(st.just(0.0), st.floats(0.0, 0.99 * math.pi)))
    return ArcSet.from_arrays(tx_xy=[tx], rx_xy=[rx], path=[path], phi_lo=[lo], phi_hi=[lo + span])


float_grids = st.builds(
    lambda ox, oy, res, rows, cols: GridSpec(origin=(ox, oy), resolution=res, shape=(rows, cols)),
    st.floats(-2.3, -0.2),
    st.floats(-2.3, -0.2),
    st.floats(0.02, 0.25),
    st.integers(1, 150),
    st.integers(1, 150),
)

#: Tolerance of the slow reference, in cells: points closer than this to a grid
#: line decide nothing, and a cell counts as entered within this depth.
REF_TOL = 1e-6


def cell_units(spec: GridSpec, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return (pts[:, 0] - spec.origin[0]) / spec.resolution, (
        pts[:, 1] - spec.origin[1]
    ) / spec.resolution


def slow_supercover_check(arcs: ArcSet, spec: GridSpec, got: set[tuple[int, int]]) -> None:
    """Compare one arc's supercover with dense sampling (1/500 cell) and exact corner checks.

    - Every cell holding a sample farther than REF_TOL from all grid lines is in ``got``.
    - Every cell of ``got`` that no sample fell in is a corner clip: refining the
      arc 2000-fold around the samples nearest the cell finds a point inside it
      (to within REF_TOL cells).
    """
    s = arcs.sample(spec.resolution / 500)
    u, v = cell_units(spec, s.points)
    col, row = np.floor(u), np.floor(v)
    depth = np.minimum.reduce([u - col, col + 1 - u, v - row, row + 1 - v])
    inside = spec.inside(row, col)
    sure = {(int(r), int(c)) for r, c, ok in zip(row, col, inside & (depth > REF_TOL)) if ok}
    assert sure <= got, sorted(sure - got)
    seen = {(int(r), int(c)) for r, c, ok in zip(row, col, inside) if ok}
    step = 1.0 / 500  # sample spacing, in cells
    for r, c in got - seen:
        signed = np.minimum.reduce([u - c, c + 1 - u, v - r, r + 1 - v])
        # refine between the neighbours of every sample near the cell (the 50 nearest)
        near = np.flatnonzero(signed > -2 * step)
        near = near[np.argsort(-signed[near])][:50] if near.size else [int(np.argmax(signed))]
        best = -np.inf
        for j in near:
            a, b = s.phi[max(j - 1, 0)], s.phi[min(j + 1, len(s.phi) - 1)]
            fine = arcs.points_at(np.linspace(a, b, 4001), np.zeros(4001, dtype=np.int64))
            fu, fv = cell_units(spec, fine)
            best = max(best, np.max(np.minimum.reduce([fu - c, c + 1 - fu, fv - r, r + 1 - fv])))
        assert best > -REF_TOL, ((r, c), best)


@settings(max_examples=150, deadline=None)
@given(analytic_arcs(), float_grids)
def test_supercover_holds_exactly_the_cells_the_arc_enters(arcs: ArcSet, spec: GridSpec) -> None:
    cells = arc_cells(arcs, spec)
    got = set(zip(cells.row.tolist(), cells.col.tolist()))
    assert len(got) == len(cells)
    slow_supercover_check(arcs, spec, got)
    votes = vote_grid(arcs, spec)
    assert votes.sum() == len(got) and all(votes[r, c] == 1 for r, c in got)


@SETTINGS
@given(arc_sets(), grids)
def test_supercover_contains_the_chain(arcs: ArcSet, spec: GridSpec) -> None:
    # Every cell a sample falls in is crossed by the arc, so the chain is a
    # subset of the supercover (up to samples within 1e-9 cells of a grid line).
    exact = arc_cells(arcs, spec)
    have = set(zip(exact.arc.tolist(), exact.row.tolist(), exact.col.tolist()))
    samples = arcs.sample(spec.resolution / 2)
    u, v = cell_units(spec, samples.points)
    far = np.minimum(np.abs(u - np.rint(u)), np.abs(v - np.rint(v))) > 1e-9
    rows, cols = spec.rowcol(samples.points[:, 0], samples.points[:, 1])
    ok = spec.inside(rows, cols) & far
    want = set(zip(samples.arc[ok].tolist(), rows[ok].tolist(), cols[ok].tolist()))
    assert want <= have


def test_supercover_exact_cases() -> None:
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(4, 4))

    def cells(tx: list[float], r: float, lo: float, hi: float) -> list[tuple[int, int]]:
        arcs = ArcSet.from_arrays(tx_xy=[tx], path=[2 * r], phi_lo=[lo], phi_hi=[hi])
        c = arc_cells(arcs, spec)
        return list(zip(c.row.tolist(), c.col.tolist()))

    # Tangent to a grid line from one side: no cell on the other side.
    assert cells([1.0, 0.5], 1.0, -0.2, 0.2) == [(0, 1)]  # touches x = 2 at phi = 0
    assert cells([1.5, 1.0], 1.0, 1.2, 1.9) == [(1, 1)]  # touches y = 2 at phi = pi / 2
    assert cells([1.0, 0.0], 1.0, -0.5, 0.5) == [(0, 1)]  # and the grid's lower edge
    # A point arc (zero span) has the cell of its point.
    assert cells([0.5, 0.5], 1.0, 0.3, 0.3) == [(0, 1)]
    # Through the vertex (2, 1) (radius sqrt(5) about the origin): all four cells
    # around it, like ray_cells; just outside / inside it: the clipped side cell.
    assert sorted(cells([0.0, 0.0], math.sqrt(5.0), 0.3, 0.6)) == [(0, 1), (0, 2), (1, 1), (1, 2)]
    assert cells([0.0, 0.0], 2.24, 0.3, 0.6) == [(0, 2), (1, 2), (1, 1)]
    assert cells([0.0, 0.0], 2.232, 0.3, 0.6) == [(0, 2), (0, 1), (1, 1)]


@SETTINGS
@given(
    st.floats(-3.0, 3.0), st.floats(-3.0, 3.0), st.integers(1, 9), st.integers(1, 9),
    st.floats(0.0, 0.5), st.floats(0.0, 0.5), st.sampled_from([1.0, 0.25, 0.5]),
)  # fmt: skip
def test_an_arc_through_a_vertex_takes_the_four_cells_around_it(
    cx: float, cy: float, i: int, j: int, before: float, after: float, res: float
) -> None:
    # dyadic cell sizes: the vertex is exact in floating point; the scene scales with res
    spec = GridSpec(origin=(-5.0 * res, -5.0 * res), resolution=res, shape=(20, 20))
    cx, cy = cx * res, cy * res
    vx, vy = i * res, j * res  # a grid vertex
    r = math.hypot(vx - cx, vy - cy)
    if r < 0.5 * res:
        return
    at = math.atan2(vy - cy, vx - cx)
    if min(abs(math.cos(at)), abs(math.sin(at))) < 0.05:
        return  # tangent to a grid line at the vertex: it enters only two of the cells
    arcs = ArcSet.from_arrays(
        tx_xy=[[cx, cy]], path=[2 * r], phi_lo=[at - before - 1e-3], phi_hi=[at + after + 1e-3]
    )
    cells = arc_cells(arcs, spec)
    got = set(zip(cells.row.tolist(), cells.col.tolist()))
    r0, c0 = j + 5, i + 5  # the cell whose lower-left corner is the vertex
    assert {(r0 - 1, c0 - 1), (r0 - 1, c0), (r0, c0 - 1), (r0, c0)} <= got
    slow_supercover_check(arcs, spec, got)


def test_cell_rule_validation() -> None:
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(4, 4))
    arcs = ArcSet.from_arrays(tx_xy=[[0.0, 0.0]], path=[0.4], phi_lo=[0.0], phi_hi=[0.3])
    with pytest.raises(ValueError, match="cells must be"):
        vote_grid(arcs, spec, cells="dense")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="spacing applies"):
        arc_cells(arcs, spec, spacing=0.01)


def test_supercover_chunking_does_not_change_the_answer(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(3)
    m = 200
    tx = rng.uniform(-1, 1, (m, 2))
    lo = rng.uniform(-3, 3, m)
    arcs = ArcSet.from_arrays(
        tx_xy=tx,
        rx_xy=tx + rng.uniform(-0.1, 0.1, (m, 2)),
        path=rng.uniform(0.5, 2.0, m),
        phi_lo=lo,
        phi_hi=lo + 0.4,
    )
    spec = GridSpec.from_bounds((-2.0, -2.0, 2.0, 2.0), 0.02)
    whole = arc_cells(arcs, spec)
    monkeypatch.setattr("sonarmap.grid._CHUNK_CROSSINGS", 500)
    parts = arc_cells(arcs, spec)
    for name in ("arc", "row", "col"):
        np.testing.assert_array_equal(getattr(whole, name), getattr(parts, name))


# ---------------------------------------------------------------------------- ray cells


def cells_of(rc: RayCells, k: int) -> list[tuple[int, int]]:
    sl = slice(int(rc.offsets[k]), int(rc.offsets[k + 1]))
    return list(zip(rc.row[sl].tolist(), rc.col[sl].tolist()))


def clip_to_cell(
    o: np.ndarray, d: np.ndarray, box: tuple[float, float, float, float]
) -> tuple[float, float] | None:
    """Liang-Barsky: the t-interval (t >= 0) of the ray inside a closed box, or None."""
    t0, t1 = 0.0, math.inf
    for axis, lo, hi in ((0, box[0], box[2]), (1, box[1], box[3])):
        if d[axis] == 0.0:
            if not lo <= o[axis] <= hi:
                return None
            continue
        ta, tb = (lo - o[axis]) / d[axis], (hi - o[axis]) / d[axis]
        t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
    return (t0, t1) if t0 <= t1 else None


small_grids = st.builds(
    lambda ox, oy, res, rows, cols: GridSpec(origin=(ox, oy), resolution=res, shape=(rows, cols)),
    st.floats(-2.0, 2.0),
    st.floats(-2.0, 2.0),
    st.sampled_from([0.1, 0.25, 1.0]),
    st.integers(1, 12),
    st.integers(1, 12),
)


@st.composite
def ray_sets(draw: st.DrawFn, spec: GridSpec) -> Rays:
    n = draw(st.integers(1, 6))
    xmin, ymin, xmax, ymax = spec.bounds
    w, h = xmax - xmin, ymax - ymin
    xs = draw(st.lists(st.floats(xmin - w, xmax + w), min_size=n, max_size=n))
    ys = draw(st.lists(st.floats(ymin - h, ymax + h), min_size=n, max_size=n))
    angles = draw(st.lists(st.floats(-math.pi, math.pi), min_size=n, max_size=n))
    return Rays(origins=np.column_stack([xs, ys]), angles=angles)


@SETTINGS
@given(st.data())
def test_ray_cells_brute_force_supercover(data: st.DataObject) -> None:
    spec = data.draw(small_grids)
    rays = data.draw(ray_sets(spec))
    rc = ray_cells(spec, rays)
    assert len(rc) == len(rays) and rc.offsets[0] == 0 and rc.offsets[-1] == rc.row.shape[0]
    res = spec.resolution
    for k in range(len(rays)):
        got = cells_of(rc, k)
        assert len(got) == len(set(got))
        assert all(spec.inside(r, c) for r, c in got)
        o, d = rays.origins[k], rays.directions[k]
        entry: dict[tuple[int, int], float] = {}
        must = set()
        for r in range(spec.shape[0]):
            for c in range(spec.shape[1]):
                x0, y0 = spec.origin[0] + c * res, spec.origin[1] + r * res
                # ray_cells treats a pass within 1e-9 cells of a corner as touching it
                tol = 1e-9 * res
                near = clip_to_cell(o, d, (x0 - tol, y0 - tol, x0 + res + tol, y0 + res + tol))
                if near is None:
                    continue
                entry[(r, c)] = near[0]
                span = clip_to_cell(o, d, (x0, y0, x0 + res, y0 + res))
                if span is None:
                    continue
                if span[1] - span[0] > 1e-7 * res:  # crosses the interior clearly
                    mid = o + 0.5 * (span[0] + span[1]) * d
                    inner = (x0 + 1e-9 < mid[0] < x0 + res - 1e-9) and (
                        y0 + 1e-9 < mid[1] < y0 + res - 1e-9
                    )
                    if inner:
                        must.add((r, c))
        # Every cell whose interior the ray crosses is there; nothing else
        # than cells the ray touches (to 1e-9 cells); ordered by distance from the origin.
        assert must <= set(got)
        assert set(got) <= set(entry)
        dist = [entry[cell] for cell in got]
        assert all(b >= a - 1e-9 * (1 + abs(a)) for a, b in itertools.pairwise(dist))
        assert connected(got, diagonal=False)


@SETTINGS
@given(st.data())
def test_ray_points_fall_in_ray_cells(data: st.DataObject) -> None:
    # Dense sampling of each ray (after its origin): rowcol of every sample
    # inside the grid is one of the ray's cells.
    spec = data.draw(small_grids)
    rays = data.draw(ray_sets(spec))
    rc = ray_cells(spec, rays)
    xmin, ymin, xmax, ymax = spec.bounds
    reach = np.hypot(xmax - xmin, ymax - ymin) + np.abs(rays.origins).max() + 10.0
    t = np.linspace(0.0, reach, 20001)[1:]
    # the ray as ray_cells defines it: direction components below 1e-12 are exactly zero
    dirs = np.where(np.abs(rays.directions) < 1e-12, 0.0, rays.directions)
    for k in range(len(rays)):
        pts = rays.origins[k] + t[:, None] * dirs[k]
        r, c = spec.rowcol(pts[:, 0], pts[:, 1])
        ok = spec.inside(r, c)
        assert set(zip(r[ok].tolist(), c[ok].tolist())) <= set(cells_of(rc, k))


@SETTINGS
@given(st.data())
def test_a_ray_with_a_reach_keeps_the_cells_it_enters_before_it(data: st.DataObject) -> None:
    spec = data.draw(small_grids)
    full = data.draw(ray_sets(spec))
    reach = data.draw(st.lists(st.floats(1e-3, 30.0), min_size=len(full), max_size=len(full)))
    short = ray_cells(spec, full.with_reach(reach))
    whole = ray_cells(spec, full)
    for k in range(len(full)):
        got, all_cells = cells_of(short, k), cells_of(whole, k)
        # a prefix of the whole ray's cells: those it enters before its reach
        assert got == all_cells[: len(got)]
        o, d = full.origins[k], full.directions[k]
        d = np.where(np.abs(d) < 1e-12, 0.0, d)
        for r, c in all_cells:
            x0, y0 = spec.origin[0] + c * spec.resolution, spec.origin[1] + r * spec.resolution
            span = clip_to_cell(o, d, (x0, y0, x0 + spec.resolution, y0 + spec.resolution))
            if span is None or abs(span[0] - reach[k]) < 1e-9 * (1 + reach[k]):
                continue  # corner touches and ties: either way
            assert ((r, c) in got) == (span[0] < reach[k]), ((r, c), span, reach[k])


def test_ray_cells_exact_cases() -> None:
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(4, 5))
    rays = Rays(
        origins=[
            [0.5, 0.0],  # up column 0 from its bottom edge centre
            [-3.0, 2.5],  # origin outside: enters at the left edge
            [0.5, 0.5],  # 45 degrees through vertices: both side cells, x-side first
            [2.0, -1.0],  # along the grid line x = 2: the +x side (column 2)
            [5.0, 0.5],  # along the right edge going up: no cells
            [10.0, 10.0],  # misses the grid
            [2.5, 1.5],  # pointing away, origin inside: only its own cells
        ],
        angles=[math.pi / 2, 0.0, math.pi / 4, math.pi / 2, math.pi / 2, 0.0, -math.pi],
    )
    rc = ray_cells(spec, rays)
    assert cells_of(rc, 0) == [(0, 0), (1, 0), (2, 0), (3, 0)]
    assert cells_of(rc, 1) == [(2, 0), (2, 1), (2, 2), (2, 3), (2, 4)]
    assert cells_of(rc, 2)[:7] == [(0, 0), (0, 1), (1, 0), (1, 1), (1, 2), (2, 1), (2, 2)]
    assert cells_of(rc, 3) == [(0, 2), (1, 2), (2, 2), (3, 2)]
    assert cells_of(rc, 4) == []
    assert cells_of(rc, 5) == []
    assert cells_of(rc, 6) == [(1, 2), (1, 1), (1, 0)]
    want = [k for k in range(7) for _ in cells_of(rc, k)]
    assert rc.ray_index().tolist() == want
    assert len(rc) == 7


def test_ray_cells_empty_and_validation() -> None:
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(3, 3))
    rc = ray_cells(spec, Rays(origins=np.zeros((0, 2)), angles=[]))
    assert len(rc) == 0 and rc.offsets.tolist() == [0]
    with pytest.raises(ValueError, match="offsets"):
        RayCells(flat=[0], offsets=[0, 2], shape=(3, 3))
    with pytest.raises(ValueError, match="outside"):
        RayCells(flat=[9], offsets=[0, 1], shape=(3, 3))
    assert not rc.flat.flags.writeable and not rc.row.flags.writeable
    assert rc.flat.dtype == np.int32


def test_ray_cells_row_and_col_are_the_flat_index_split() -> None:
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(4, 5))
    rc = ray_cells(spec, Rays(origins=[[0.5, 0.5], [4.5, 0.5]], angles=[0.6, 2.0]))
    assert rc.flat.dtype == np.int32 and rc.row.dtype == np.int64
    np.testing.assert_array_equal(rc.row * 5 + rc.col, rc.flat)
    assert np.all((rc.col >= 0) & (rc.col < 5) & (rc.row >= 0) & (rc.row < 4))
    with pytest.raises(ValueError, match="shape"):
        rc.values(np.zeros((5, 4)))


def test_ray_cells_chunking_does_not_change_the_answer(monkeypatch: pytest.MonkeyPatch) -> None:
    import sonarmap.grid as grid

    rng = np.random.default_rng(7)
    spec = GridSpec(origin=(-1.0, -1.0), resolution=0.05, shape=(40, 30))
    rays = Rays(origins=rng.uniform(-2.0, 2.0, (300, 2)), angles=rng.uniform(-4.0, 4.0, 300))
    whole = ray_cells(spec, rays)
    monkeypatch.setattr(grid, "_CHUNK_EVENTS", 97)
    parts = ray_cells(spec, rays)
    for name in ("row", "col", "offsets"):
        np.testing.assert_array_equal(getattr(parts, name), getattr(whole, name))
    assert whole.row.shape[0] > 1000


def test_a_ray_starting_a_rounding_error_beside_a_grid_line_keeps_its_cells() -> None:
    # Found by a property-test draw: the origin x = 0 lies 2e-16 m left of the line between
    # columns 7 and 8; the start cell once rounded to 8 and every later cell moved one column.
    spec = GridSpec(origin=(-1.9999999999999998, 0.0), resolution=0.25, shape=(3, 12))
    rc = ray_cells(spec, Rays(origins=[[0.0, 0.0]], angles=[1.0]))
    got = list(zip(rc.row.tolist(), rc.col.tolist(), strict=True))
    assert got == [(0, 7), (0, 8), (1, 8), (1, 9), (2, 9)]


def test_a_ray_starting_a_rounding_error_below_a_grid_line_keeps_its_cells() -> None:
    # The same case mirrored in y = x: the origin lies 2e-16 m below the line between rows 7
    # and 8, and the ray moves up; its start cell is the one before the first line it crosses.
    spec = GridSpec(origin=(0.0, -1.9999999999999998), resolution=0.25, shape=(12, 3))
    rc = ray_cells(spec, Rays(origins=[[0.0, 0.0]], angles=[math.pi / 2 - 1.0]))
    got = list(zip(rc.row.tolist(), rc.col.tolist(), strict=True))
    assert got == [(7, 0), (8, 0), (8, 1), (9, 1), (9, 2)]


@pytest.mark.parametrize("angle", [np.nextafter(math.pi / 2, 0.0), np.nextafter(math.pi / 2, 4.0)])
def test_a_ray_a_rounding_error_off_vertical_is_vertical(angle: float) -> None:
    # cos(angle) is +-1e-16 here: "direction components below 1e-12 are taken as zero", so a
    # ray starting on the line x = 1 lies along it and takes the cells on its +x side
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(4, 3))
    rc = ray_cells(spec, Rays(origins=[[1.0, 0.5]], angles=[angle]))
    assert list(zip(rc.row.tolist(), rc.col.tolist(), strict=True)) == [(r, 1) for r in range(4)]


def test_ray_cells_arrays_are_read_only():
    """RayCells keeps ray_cells' own arrays as they are (no copy), so they are frozen."""
    spec = GridSpec.from_bounds((0.0, 0.0, 1.0, 1.0), 0.1)
    cells = ray_cells(spec, Rays(origins=[[0.05, 0.05]], angles=[0.0]))
    assert len(cells.row) == 10  # the bottom row, by hand
    for arr in (cells.row, cells.col, cells.offsets):
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 3


def test_cell_centers_are_rows_by_columns_of_points():
    spec = GridSpec(origin=(1.0, -2.0), resolution=0.5, shape=(2, 3))
    c = spec.cell_centers()
    assert c.shape == (2, 3, 2)
    np.testing.assert_allclose(c[0, 0], [1.25, -1.75])  # by hand: origin + half a cell
    np.testing.assert_allclose(c[1, 2], [2.25, -1.25])  # row 1 is y, column 2 is x


def test_ray_cells_refuse_a_negative_shape_and_falling_offsets():
    # (session 5: replaces the row/col length check, gone with the flat cell indices)
    with pytest.raises(ValueError, match="must not be negative"):
        RayCells(flat=[], offsets=[0], shape=(-1, 3))
    with pytest.raises(ValueError, match="offsets"):
        RayCells(flat=[0, 1], offsets=[0, 2, 1, 2], shape=(3, 3))
    with pytest.raises(ValueError, match="outside"):
        RayCells(flat=[-1], offsets=[0, 1], shape=(3, 3))
    assert len(RayCells(flat=[0, 8], offsets=[0, 0, 2], shape=(3, 3))) == 2
