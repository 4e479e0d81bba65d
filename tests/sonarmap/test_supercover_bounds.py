"""The compiled supercover kernel stops at the end of its key buffer instead of writing past it.

Only the compiled kernel has such a buffer: the numpy code concatenates arrays of the size
it needs, so it has nothing to check.
"""

from __future__ import annotations

import numpy as np
import pytest

from sonarmap import _supercover_jit, grid
from sonarmap.arcs import ArcSet
from sonarmap.grid import GridSpec

pytest.importorskip("numba")


def _vertex_arcs() -> tuple[ArcSet, GridSpec]:
    """Twenty 1 nm arcs around the vertices (k, 1), each given the four cells around its
    vertex for each of its four stretches (as in test_grid_edges' circling-a-vertex case)."""
    n, r = 20, 1e-9
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(3, n + 2))
    k = np.arange(1, n + 1, dtype=np.float64)
    arcs = ArcSet.from_arrays(
        tx_xy=np.stack([k + 0.3 * r, np.full(n, 1.0 + 0.3 * r)], axis=1),
        path=np.full(n, 2 * r),
        phi_lo=np.full(n, np.radians(105.0)),
        phi_hi=np.full(n, np.radians(255.0)),
    )
    return arcs, spec


def _chunk(arcs: ArcSet, spec: GridSpec) -> tuple[ArcSet, tuple[np.ndarray, ...]]:
    """The one chunk of ``arcs``: its arcs and boxes."""
    chunks = grid._supercover_chunks(arcs, spec)
    next(chunks)
    ((_, sub, boxes),) = list(chunks)
    return sub, boxes


def _keys(arcs: ArcSet, spec: GridSpec, capacity: int) -> np.ndarray | None:
    """The kernel's keys of the one chunk of ``arcs``, in a buffer of ``capacity`` keys."""
    sub, boxes = _chunk(arcs, spec)
    arrays, ellipses = grid._jit_inputs(sub, spec, boxes)
    assert _supercover_jit.available()
    ell = np.full(len(sub), ellipses)  # the per-arc flag, as grid._supercover_chunk_jit
    return _supercover_jit.supercover_keys(
        arrays, *spec.origin, spec.resolution, spec.shape, ell,
        grid._ARC_TOL, grid._VERTEX_NEAR, capacity,
    )  # fmt: skip


def test_a_key_buffer_too_small_by_one_is_an_internal_error_not_a_heap_overwrite() -> None:
    arcs, spec = _vertex_arcs()
    sub, boxes = _chunk(arcs, spec)
    arrays, _ = grid._jit_inputs(sub, spec, boxes)
    stretches = int(np.sum(2 * (arrays[13] + arrays[15]) + 1))  # as _supercover_chunk_jit
    want = grid._supercover_chunk(sub, spec, boxes)
    # 4 stretches an arc (3 crossings), each given the vertex's 4 cells; the bound counts 5.
    assert want.shape[0] == 16 * 20 and stretches == 5 * 20
    # A buffer of exactly the keys gives the numpy code's keys; one fewer stops the kernel.
    got = _keys(arcs, spec, want.shape[0])
    assert got is not None and np.array_equal(got, want)
    with pytest.raises(RuntimeError, match=f"internal error.*buffer of {want.shape[0] - 1} "):
        _keys(arcs, spec, want.shape[0] - 1)
    with pytest.raises(RuntimeError, match=f"buffer of {3 * stretches} "):
        _keys(arcs, spec, 3 * stretches)  # mutant 572's bound, 3 keys per stretch
