"""The documented order of ray cells at exact grid-vertex crossings.

``ray_cells`` lists, at a vertex, both side cells before the diagonal one, the
x-side (same row as the cell before the vertex) first. The merge of a ray's x-
and y-crossings meets a vertex in either order depending on rounding; these
tests cross many vertices in every direction so that both orders occur.
"""

from __future__ import annotations

import itertools
import math

from hypothesis import given, settings
from hypothesis import strategies as st

from sonarmap.doi import Rays
from sonarmap.grid import GridSpec, ray_cells

_DIRECTIONS = [
    (p, q)
    for p, q in itertools.product(range(-3, 4), repeat=2)
    if p and q and math.gcd(abs(p), abs(q)) == 1
]


def _vertex_triples(cells: list[tuple[int, int]]) -> list[tuple[tuple[int, int], ...]]:
    """Each (before, first side, second side, diagonal) run of a vertex crossing."""
    out = []
    for a, b, c, d in zip(cells, cells[1:], cells[2:], cells[3:]):
        diagonal = abs(d[0] - a[0]) == 1 and abs(d[1] - a[1]) == 1
        if diagonal and {b, c} == {(a[0], d[1]), (d[0], a[1])}:
            out.append((a, b, c, d))
    return out


def _check(spec: GridSpec, origins: list[list[float]], angles: list[float]) -> int:
    rc = ray_cells(spec, Rays(origins=origins, angles=angles))
    seen = 0
    for k in range(len(angles)):
        lo, hi = rc.offsets[k], rc.offsets[k + 1]
        cells = list(zip(rc.row[lo:hi].tolist(), rc.col[lo:hi].tolist(), strict=True))
        for a, b, _, d in _vertex_triples(cells):
            assert b == (a[0], d[1]), (k, a, b, d)  # the x-side cell comes first
            seen += 1
    return seen


def test_every_vertex_crossing_lists_the_x_side_cell_first() -> None:
    for res in (1.0, 0.3, 0.05, 0.01):
        spec = GridSpec(origin=(-0.3, -0.7), resolution=res, shape=(60, 60))
        origins, angles = [], []
        for (p, q), (i, j) in itertools.product(_DIRECTIONS, [(3, 5), (10, 20), (31, 7)]):
            origins.append([spec.origin[0] + i * res, spec.origin[1] + j * res])
            angles.append(math.atan2(q, p))
        assert _check(spec, origins, angles) > 800


@settings(max_examples=40, deadline=None)
@given(
    x0=st.floats(-50.0, 50.0),
    y0=st.floats(-50.0, 50.0),
    res=st.floats(0.005, 2.0),
    i=st.integers(0, 39),
    j=st.integers(0, 39),
    direction=st.sampled_from(_DIRECTIONS),
)
def test_vertex_order_holds_for_any_grid_and_lattice_origin(x0, y0, res, i, j, direction) -> None:
    spec = GridSpec(origin=(x0, y0), resolution=res, shape=(40, 40))
    p, q = direction
    origin = [x0 + i * res, y0 + j * res]
    _check(spec, [origin], [math.atan2(q, p)])
