"""Edge cases of grid.py that its mutation run showed untested: hand-derived cells, both engines.

Each test names the rule it pins; the expected cells are worked out from the geometry in the
test (the four cells around a vertex, the cells a straight ray crosses), not from the code.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from sonarmap import grid
from sonarmap.arcs import ArcSet
from sonarmap.budget import BudgetError
from sonarmap.doi import Rays
from sonarmap.errors import GridError
from sonarmap.grid import GridSpec, RayCells, arc_cells, arc_cells_few, ray_cells, vote_grid


@pytest.fixture(params=["0", "1"], ids=["numpy", "numba"])
def engine(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """Both engines: the numpy code and the compiled kernels (``SONARMAP_NUMBA``)."""
    monkeypatch.setenv("SONARMAP_NUMBA", request.param)
    return str(request.param)


@pytest.mark.parametrize(
    "origin",
    [5.0, None, "ab", (1.0, 2.0, 3.0), (1.0,), (1.0, "x")],
    ids=["number", "none", "text", "three", "one", "not-a-number"],
)
def test_an_origin_that_is_not_two_numbers_is_one_grid_error(origin: object) -> None:
    # float() / unpacking raise TypeError (5.0, None) or ValueError (the rest): both are
    # the caller's bad origin, one GridError line naming it.
    with pytest.raises(GridError, match="origin must be two numbers"):
        GridSpec(origin=origin, resolution=1.0, shape=(2, 2))  # type: ignore[arg-type]


def test_arcs_circling_a_vertex_keep_the_four_cells_around_it(engine: str) -> None:
    # Twenty circles of radius 1 nm centred 0.3 nm north-east of the vertices (k, 1), each
    # arc from 105 to 255 degrees: it starts north-east of the vertex, crosses x = k above it
    # (107.5 degrees), y = 1 left of it (197.5) and x = k below it (252.5), and ends
    # south-east. So its cells are exactly the four around the vertex. Every stretch is far
    # shorter than the arcs' 1e-9 cell tolerance at the vertex, so the supercover gives each
    # stretch the vertex's four cells: 16 keys an arc, the most its one x- and one y-line
    # allow (4 per stretch), which the compiled kernel's output buffer must hold.
    n, r = 20, 1e-9
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(3, n + 2))
    k = np.arange(1, n + 1, dtype=np.float64)
    centre = np.stack([k + 0.3 * r, np.full(n, 1.0 + 0.3 * r)], axis=1)
    arcs = ArcSet.from_arrays(
        tx_xy=centre,
        path=np.full(n, 2 * r),
        phi_lo=np.full(n, np.radians(105.0)),
        phi_hi=np.full(n, np.radians(255.0)),
    )
    got = arc_cells(arcs, spec)
    for j in range(n):
        mine = {(int(a), int(b)) for a, b in zip(got.row[got.arc == j], got.col[got.arc == j])}
        assert mine == {(0, j), (0, j + 1), (1, j), (1, j + 1)}
    want = np.zeros(spec.shape, dtype=np.int32)
    for j in range(n):
        want[0:2, j : j + 2] += 1
    assert np.array_equal(vote_grid(arcs, spec), want)


def _cells(spec: GridSpec, origin: tuple[float, float], angle: float, reach: float) -> list:
    rays = Rays(origins=np.array([origin]), angles=np.array([angle]), reach=np.array([reach]))
    got = ray_cells(spec, rays)
    return list(zip(got.row.tolist(), got.col.tolist()))


@pytest.mark.parametrize(
    ("below", "want"),
    [
        (0.0, [(0, 0), (0, 1), (1, 0), (1, 1)]),  # through the vertex: both sides, x first
        (0.35e-9, [(0, 0), (0, 1), (1, 0), (1, 1)]),  # within the 1e-9 tolerance: a vertex
        (1.75e-9, [(0, 0), (0, 1), (1, 1)]),  # under it: crosses x = 1 first, then y = 1
        (-1.75e-9, [(0, 0), (1, 0), (1, 1)]),  # over it: y = 1 first
    ],
)
def test_a_diagonal_ray_is_through_the_vertex_only_within_the_tolerance(
    engine: str, below: float, want: list
) -> None:
    # From (0.5, 0.5 - below) at 45 degrees for 1 m on a 1 m grid: it meets x = 1 at
    # t = 0.5 sqrt(2) = 0.707 and y = 1 at t = (0.5 + below) sqrt(2), so the crossings are
    # sqrt(2) * below apart: 0.5e-9 (one vertex crossing, within the documented 1e-9 cells)
    # or 2.47e-9 (two crossings: only the cells the ray's interior enters).
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(3, 3))
    assert _cells(spec, (0.5, 0.5 - below), np.pi / 4, 1.0) == want


def test_a_ray_along_an_axis_far_outside_the_grid_has_no_cells_and_no_warning(
    engine: str,
) -> None:
    # A 0.1 pm grid 4 cells wide: rays along x 5000 km above it and along y 5000 km to its
    # right (5e19 cells away) miss it. They must be dropped before any cell arithmetic (a
    # cell number of 5e19 does not fit an int64: numpy warns on the cast).
    spec = GridSpec(origin=(0.0, 0.0), resolution=1e-13, shape=(4, 4))
    rays = Rays(
        origins=np.array([[0.0, 5e6], [5e6, 0.0], [-1e-12, 1e-13]]),
        angles=np.array([0.0, np.pi / 2, 0.0]),
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = ray_cells(spec, rays)
    # The third, from 10 cells left of the grid along y = 1 cell, has row 1 (a ray on a line
    # takes the +y side): four cells.
    assert got.offsets.tolist() == [0, 0, 0, 4]
    assert got.row.tolist() == [1, 1, 1, 1] and got.col.tolist() == [0, 1, 2, 3]


def test_copies_of_an_arc_just_outside_a_vertex_get_its_cells_wherever_they_are(
    engine: str,
) -> None:
    # A circle about the origin of radius 10 m + 12 pm on a 1 cm grid passes 12 pm outside
    # the vertex (6, 8) (|(6, 8)| = 10 m): anticlockwise it goes from the cell south-east of
    # the vertex through the one north-east of it (for about 25 pm, 2.5e-9 cells, over the
    # 1e-9 cell tolerance) to the north-west one, and never enters the south-west one. Every
    # copy of the arc has these three cells (a regression: the sort keys 4 k + p of copy k
    # rounded its two crossings 3.5e-12 rad apart to one key from k = 4096 on, and those
    # copies took the south-west cell too).
    n = 4500
    spec = GridSpec(origin=(5.0, 7.0), resolution=0.01, shape=(200, 200))
    bearing = np.arctan2(8.0, 6.0)
    arcs = ArcSet.from_arrays(
        tx_xy=np.zeros((n, 2)),
        path=np.full(n, 2 * (10.0 + 1.2e-11)),
        phi_lo=np.full(n, bearing - 0.001),
        phi_hi=np.full(n, bearing + 0.001),
    )
    got = arc_cells(arcs, spec)
    se, ne, nw = (99, 100), (100, 100), (100, 99)
    assert np.array_equal(got.arc, np.repeat(np.arange(n), 3))
    assert got.row.reshape(n, 3).tolist() == [[se[0], ne[0], nw[0]]] * n
    assert got.col.reshape(n, 3).tolist() == [[se[1], ne[1], nw[1]]] * n
    want = np.zeros(spec.shape, dtype=np.int32)
    for cell in (se, ne, nw):
        want[cell] = n
    assert np.array_equal(vote_grid(arcs, spec), want)


def test_copies_of_a_few_arcs_just_outside_a_vertex_get_the_same_cells() -> None:
    # As above for arc_cells_few (the on-line path, up to 64 arcs): radius 1 km + 5 pm about
    # the origin, the vertex (600, 800) m, a 1 cm grid; the north-east passage is 1.04e-9
    # cells long, and copies from k = 48 on rounded its two crossings to one key.
    n = 64
    spec = GridSpec(origin=(595.0, 795.0), resolution=0.01, shape=(1000, 1000))
    bearing = np.arctan2(800.0, 600.0)
    arcs = ArcSet.from_arrays(
        tx_xy=np.zeros((n, 2)),
        path=np.full(n, 2 * (1000.0 + 5e-12)),
        phi_lo=np.full(n, bearing - 1e-5),
        phi_hi=np.full(n, bearing + 1e-5),
    )
    arc, row, col = arc_cells_few(arcs, spec)
    assert np.array_equal(arc, np.repeat(np.arange(n), 3))
    assert row.reshape(n, 3).tolist() == [[499, 500, 500]] * n
    assert col.reshape(n, 3).tolist() == [[500, 500, 499]] * n


@pytest.mark.parametrize(
    ("shape", "dtype"),
    [((1, 2**31 - 1), np.int32), ((2**16, 2**15), np.int64)],
    ids=["2**31-1 cells", "2**31 cells"],
)
def test_flat_cells_are_int32_below_2_to_the_31_cells_and_int64_from_there(
    monkeypatch: pytest.MonkeyPatch, shape: tuple[int, int], dtype: type
) -> None:
    # RayCells.flat holds row * cols + col: int32 while the last cell, 2**31 - 2 or less,
    # fits (int32 up to 2**31 - 1), int64 from 2**31 cells on. No grid-sized array is made,
    # but GridSpec asks the memory budget for one.
    monkeypatch.setenv("SONARMAP_MEMORY_BUDGET", "1e15")
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=shape)
    rays = Rays(origins=np.array([[0.5, 0.5]]), angles=np.array([0.0]), reach=np.array([3.0]))
    got = ray_cells(spec, rays)
    assert got.flat.dtype == dtype
    assert got.flat.tolist() == [0, 1, 2, 3]  # row 0, columns 0 to 3


@pytest.mark.parametrize(
    ("centre", "bearing", "shape", "cell"),
    [((0.5, 1.5), np.pi / 2, (4, 2), (1, 0)), ((1.5, 0.5), 0.0, (2, 4), (0, 1))],
    ids=["top-on-y-2", "right-on-x-2"],
)
def test_an_arc_touching_a_grid_line_a_quarter_of_the_way_along_stays_in_its_cell(
    engine: str,
    centre: tuple[float, float],
    bearing: float,
    shape: tuple[int, int],
    cell: tuple[int, int],
) -> None:
    # A circle of radius 0.5 m about (0.5, 1.5) reaches y = 2 (a grid line) at its top; the
    # arc from 90 - 5.7 to 90 + 17.2 degrees touches the line there, a quarter of its span
    # along, and otherwise lies in cell (1, 0) (x from 0.35 to 0.55 m, y from 1.98 m up): that
    # is its only cell. Its middle point is off the line, so it decides the cell; the quarter
    # point, on the line, would give the cell above. Likewise turned a quarter turn (the
    # circle about (1.5, 0.5) touching x = 2).
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=shape)
    arcs = ArcSet.from_arrays(
        tx_xy=[centre], path=[1.0], phi_lo=[bearing - 0.1], phi_hi=[bearing + 0.3]
    )
    got = arc_cells(arcs, spec)
    assert list(zip(got.row.tolist(), got.col.tolist())) == [cell]
    arc, row, col = arc_cells_few(arcs, spec)
    assert arc.tolist() == [0] and list(zip(row.tolist(), col.tolist())) == [cell]


@pytest.mark.parametrize("before", [0.03, 0.01])
def test_a_tilted_ellipse_starting_just_before_its_rightmost_point_keeps_the_cells_around_it(
    before: float,
) -> None:
    # The ellipse with foci (0, 0) and (1, 1) and path 2 m (a = 1, b**2 = 1/2, axis at 45
    # degrees) is rightmost at x = 0.5 + sqrt(3) / 2, 30 degrees from the first focus, y =
    # 0.5 + 0.25 / (sqrt(3) / 2). An arc from `before` rad short of that bearing turns there:
    # it crosses the x-lines between its start and the rightmost point twice. Every cell of a
    # point sampled along it (2e5 points, 2e-6 rad apart) is among its cells, in
    # arc_cells_few (which finds the extreme from its own sums) as in arc_cells.
    spec = GridSpec(origin=(1.3, 0.6), resolution=0.0002, shape=(1500, 500))
    b = np.pi / 6
    arcs = ArcSet.from_arrays(
        tx_xy=[[0.0, 0.0]], rx_xy=[[1.0, 1.0]], path=[2.0], phi_lo=[b - before], phi_hi=[b + 0.3]
    )
    phi = np.linspace(b - before, b + 0.3, 200_001)
    pts = arcs.points_at(phi, np.zeros(phi.size, dtype=np.int64))
    row, col = spec.rowcol(pts[:, 0], pts[:, 1])
    inside = spec.inside(row, col)  # the arc leaves the grid's top at y = 0.9 m
    sampled = set(zip(row[inside].tolist(), col[inside].tolist()))
    assert max(c for _, c in sampled) == 330  # (0.5 + sqrt(3) / 2 - 1.3) / 0.0002 = 330.1
    _, r, c = arc_cells_few(arcs, spec)
    assert sampled <= set(zip(r.tolist(), c.tolist()))
    whole = arc_cells(arcs, spec)
    assert np.array_equal(whole.row, r) and np.array_equal(whole.col, c)


def test_bounds_too_many_cells_tall_for_a_float_are_one_budget_error() -> None:
    # Half a cell wide and 1e310 cells tall (1 m at 1e-310 m, a subnormal resolution): the
    # number of cells is not a float, so the grid is refused before its shape is rounded up
    # (math.ceil of an infinity would raise OverflowError).
    with pytest.raises(BudgetError, match="cells of 1e-310 m"):
        GridSpec.from_bounds((0.0, 0.0, 0.5e-310, 1.0), 1e-310)


def test_ray_cells_copy_the_callers_writable_arrays_and_keep_read_only_ones() -> None:
    # RayCells' documented rule: arrays are copied unless they are already read-only arrays
    # of their type that own their data. So the caller's writable arrays stay the caller's
    # (writable, and changing them changes nothing in the RayCells), and read-only ones are
    # the RayCells' own arrays, without a copy.
    flat, off = np.array([0, 4], dtype=np.int32), np.array([0, 1, 2], dtype=np.int64)
    got = RayCells(flat=flat, offsets=off, shape=(3, 3))
    assert flat.flags.writeable and off.flags.writeable
    flat[0], off[1] = 8, 2
    assert got.flat.tolist() == [0, 4] and got.offsets.tolist() == [0, 1, 2]
    flat, off = np.array([0, 4], dtype=np.int32), np.array([0, 1, 2], dtype=np.int64)
    flat.flags.writeable = off.flags.writeable = False
    kept = RayCells(flat=flat, offsets=off, shape=(3, 3))
    assert np.shares_memory(kept.flat, flat) and np.shares_memory(kept.offsets, off)


def test_a_few_short_arcs_do_not_go_through_arc_cells_and_a_big_firing_does(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # arc_cells_few's documented hand-over: a firing whose candidate crossings fit in one
    # chunk of arc_cells is done in its own pass; more go to arc_cells itself. Three arcs of
    # a few cells each (about 20 candidate crossings) fit in the default chunk, not in one of
    # 10; the cells are arc_cells' either way.
    arcs = ArcSet.from_arrays(
        tx_xy=[[0.5, 0.5], [1.5, 1.0], [2.0, 2.5]],
        path=[2.0, 3.0, 2.4],
        phi_lo=[0.1, 1.0, -2.0],
        phi_hi=[0.9, 2.0, -1.2],
    )
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(6, 6))
    whole = arc_cells(arcs, spec)
    calls: list[int] = []
    real = grid._arc_cells_arrays

    def spy(*args):  # type: ignore[no-untyped-def]
        calls.append(1)
        return real(*args)

    monkeypatch.setattr(grid, "_arc_cells_arrays", spy)
    for chunk, handed_over in ((grid._CHUNK_CROSSINGS, False), (10, True)):
        monkeypatch.setattr(grid, "_CHUNK_CROSSINGS", chunk)
        calls.clear()
        arc, row, col = arc_cells_few(arcs, spec)
        assert bool(calls) == handed_over
        assert np.array_equal(arc, whole.arc) and np.array_equal(row, whole.row)
        assert np.array_equal(col, whole.col)
