"""The per-run shared structures: computed once, equal to a fresh computation, never stale."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarmap.arcs import ArcSet
from sonarmap.doi import Rays
from sonarmap.grid import GridSpec, ray_cells, vote_grid
from sonarmap.methods import MethodContext
from sonarmap.shared import SharedCache, shared_ray_cells, shared_vote_grid

SPEC = GridSpec.from_bounds((-3.0, -3.0, 3.0, 3.0), 0.05)


def _arcs(x: float, y: float, r: float, heading: float) -> ArcSet:
    return ArcSet.from_arrays(
        tx_xy=[[x, y]], path=[2.0 * r], phi_lo=[heading - 0.2], phi_hi=[heading + 0.2]
    )


@settings(max_examples=25, deadline=None)
@given(
    x=st.floats(-1.0, 1.0),
    y=st.floats(-1.0, 1.0),
    r=st.floats(0.2, 1.5),
    heading=st.floats(-math.pi, math.pi),
)
def test_shared_vote_grid_is_the_vote_grid_once(
    x: float, y: float, r: float, heading: float
) -> None:
    cache = SharedCache()
    arcs = _arcs(x, y, r, heading)
    first = shared_vote_grid(cache, arcs, SPEC)
    assert np.array_equal(first, vote_grid(arcs, SPEC))
    assert shared_vote_grid(cache, arcs, SPEC) is first
    assert (cache.misses, cache.hits) == (1, 1)
    # other parameters are another entry
    chain = shared_vote_grid(cache, arcs, SPEC, cells="chain")
    assert np.array_equal(chain, vote_grid(arcs, SPEC, cells="chain"))
    assert cache.misses == 2


def test_new_inputs_are_new_keys_and_values_are_read_only() -> None:
    cache = SharedCache()
    a, b = _arcs(0.0, 0.0, 1.0, 0.0), _arcs(0.5, 0.0, 1.0, 0.0)
    va = shared_vote_grid(cache, a, SPEC)
    vb = shared_vote_grid(cache, b, SPEC)
    assert not np.array_equal(va, vb)
    with pytest.raises(ValueError):
        va[0, 0] = 7  # no method can change what the next reads
    rays = Rays(origins=[[0.0, 0.0], [1.0, -1.0]], angles=[0.3, 2.0], reach=2.0)
    cells = shared_ray_cells(cache, SPEC, rays)
    want = ray_cells(SPEC, rays)
    assert np.array_equal(cells.row, want.row) and np.array_equal(cells.offsets, want.offsets)
    other = Rays(origins=[[0.0, 0.0], [1.0, -1.0]], angles=[0.3, 2.0], reach=1.0)
    assert len(shared_ray_cells(cache, SPEC, other).row) < len(cells.row)
    assert shared_ray_cells(None, SPEC, rays) is not cells  # no cache: computed afresh


def test_cold_context_has_fresh_shared_structures() -> None:
    ctx = MethodContext(spec=SPEC, shared=SharedCache())
    arcs = _arcs(0.0, 0.0, 1.0, 0.0)
    warm = shared_vote_grid(ctx.shared, arcs, SPEC)
    cold = ctx.cold()
    assert cold.shared is not ctx.shared and cold.shared is not None and len(cold.shared) == 0
    assert shared_vote_grid(cold.shared, arcs, SPEC) is not warm
    assert MethodContext(spec=SPEC).cold().shared is None


def test_compare_shares_one_vote_grid_and_reports_cold_and_warm_times() -> None:
    from pathlib import Path

    from sonarmap import io
    from sonarmap.arcs import arcs_from_readings
    from sonarmap.compare import compare, context_for
    from sonarmap.registry import load_registries

    run = io.read(Path(__file__).parents[1] / "data" / "replicas" / "curved-surface.run.npz")
    methods = load_registries().methods
    arcs = arcs_from_readings(run.readings)
    results = compare(run, methods, names=["vt", "dm", "mp"], arcs=arcs, repeats=2)
    assert all(r.cpu_s >= 0 and r.cpu_warm_s >= 0 for r in results)
    # the same arcs in one context: one vote grid, then hits
    ctx = context_for(run, arcs=arcs)
    for name in ("vt", "dm", "mp"):
        m = methods[name]
        m.build(arcs, m.default_config(), context=ctx)
    assert ctx.shared is not None and ctx.shared.misses == 2  # the vote grid, DM's ray cells
    assert ctx.shared.hits == 2
