"""RayCells.values and detected_full_rays against the plain fancy-indexing formulas."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_strategies import SMALL, ray_sets
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarmap import metrics
from sonarmap.doi import Rays
from sonarmap.grid import ray_cells
from sonarmap.metrics import detected_full_rays


@settings(max_examples=30, deadline=None)
@given(
    rays=ray_sets(),
    seed=st.integers(0, 2**32 - 1),
    density=st.floats(0.0, 0.2),
    step=st.integers(1, 40),
)
def test_values_and_detected_rays_match_fancy_indexing(
    rays: Rays, seed: int, density: float, step: int
) -> None:
    cells = ray_cells(SMALL, rays)
    rng = np.random.default_rng(seed)
    votes = rng.integers(0, 9, SMALL.shape).astype(np.int32)
    got = cells.values(votes)
    assert got.dtype == votes.dtype and np.array_equal(got, votes[cells.row, cells.col])
    grid = rng.random(SMALL.shape) < density
    hits = grid[cells.row, cells.col].astype(np.float64)
    want = np.bincount(cells.ray_index(), weights=hits, minlength=len(cells)) > 0
    assert np.array_equal(detected_full_rays(grid, cells), want)
    with pytest.MonkeyPatch.context() as mp:  # in chunks of entries, splitting rays
        mp.setattr(metrics, "_ENTRIES_CHUNK", step)
        assert np.array_equal(detected_full_rays(grid, cells), want)
