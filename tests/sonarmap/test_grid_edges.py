"""Edge cases of grid.py that its mutation run showed untested: hand-derived cells, both engines.

Each test names the rule it pins; the expected cells are worked out from the geometry in the
test (the four cells around a vertex, the cells a straight ray crosses), not from the code.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from sonarmap.arcs import ArcSet
from sonarmap.doi import Rays
from sonarmap.errors import GridError
from sonarmap.grid import GridSpec, arc_cells, ray_cells, vote_grid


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
