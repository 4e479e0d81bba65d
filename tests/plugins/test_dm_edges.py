"""On-line and batch DM at its edges, in both engines (SONARMAP_NUMBA 0 and 1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba_mode import numba_mode
from sonarmap_plugins import dm

import sonarmap as sm
from sonarmap import _online_jit
from sonarmap.doi import make_rays
from sonarmap.grid import GridSpec, ray_cells, vote_grid

SENSORS = sm.SensorArray.preset("nomad200-front3")
ENGINES = pytest.mark.parametrize("mode", ["0", "1"])
# not square (rows != cols), so a row/column mix-up shows
SPEC = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(9, 11))


def _los_mapper(mode):
    with numba_mode(mode):
        return sm.online("dm", sensors=SENSORS, grid=SPEC, seed=0, threshold=1, doi="los")


@ENGINES
def test_online_dm_without_rays_holds_only_per_cell_memory(mode):
    """Before its first reading, a los mapper has no rays: its memory is the per-cell state
    alone, counted by hand: int32 votes and keepers (4 + 4 bytes a cell), the bool map (1),
    the int64 cell -> entries offsets (8 a cell, plus one), the rays' int64 offsets (the
    leading 0: 8 bytes) and, with the kernels, their bool scratch (1 a cell) and buffers.
    A first reading adds its ray's cells and state, and its los key (3 float64). The mapper
    adds its mask of changed cells on the bounded grid (bool, 1 byte a cell)."""
    mapper = _los_mapper(mode)
    state = mapper.state
    cells = SPEC.size
    fast = 0 if state._fast is None else cells + state._fast.nbytes
    assert (state._fast is not None) == (mode == "1" and _online_jit.enabled())
    assert state.nbytes == (4 + 4 + 1) * cells + 8 * (cells + 1) + 8 + fast
    assert mapper.nbytes == state.nbytes + cells
    # one reading from (0.25, 0.25) facing +x: one los ray
    pose = [(0.25 - 0.2305, 0.25, 0.0)]  # transducer 1 is 0.2305 m ahead of the robot
    readings = sm.Readings.from_robot(sensors=SENSORS, t=[0.0], tx=[1], rx=[1], pose=pose,
                                      path=[1.0])  # fmt: skip
    before = mapper.nbytes
    mapper.update(readings)
    assert state.offsets.shape == (2,)  # one ray
    assert mapper.nbytes > before + 3 * 8


def _brute_force_dm(votes, rays, threshold, seed):
    """DM by paper section 3.3, ray by ray: on each ray's cells (in order from its origin) keep
    the median of the cells tied at the ray's maximum, when that is at least the threshold (of
    an even number, the lower middle one or the upper by the ray's coin)."""
    cells = ray_cells(SPEC, rays)
    coins = np.random.default_rng(seed).integers(0, 2, size=len(rays))
    grid = np.zeros(SPEC.size, dtype=bool)
    flat_votes = votes.reshape(-1)
    for k in range(len(rays)):
        ray = [int(c) for c in cells.flat[cells.offsets[k] : cells.offsets[k + 1]]]
        if not ray:
            continue
        top = max(int(flat_votes[c]) for c in ray)
        if top < max(threshold, 1):
            continue
        tied = [c for c in ray if flat_votes[c] == top]
        n = len(tied)
        grid[tied[(n - 1) // 2] if n % 2 else tied[n // 2 - 1 + int(coins[k])]] = True
    return grid.reshape(SPEC.shape)


def _readings():
    """Eight firings from below the middle of the grid, facing up, one pose repeated in a later
    firing (the same transducer at the same pose: one los ray, as in the batch); sonar and
    bistatic arcs that cross, so cells reach 3 votes and a column has two cells tied at 2."""
    poses = [(0.3, -0.2, 1.5), (0.5, -0.2, 1.6), (0.3, -0.2, 1.5), (0.7, -0.15, 1.55),
             (0.4, -0.1, 1.65), (0.6, -0.2, 1.45), (0.5, -0.2, 1.6),
             (0.45, -0.15, 1.5)]  # fmt: skip
    tx = [1, 1, 1, 0, 2, 1, 1, 1]
    rx = [1, 1, 1, 1, 2, 0, 1, 2]
    path = [0.7, 0.9, 0.7, 0.95, 0.75, 0.9, 0.9, 0.72]
    return sm.Readings.from_robot(sensors=SENSORS, t=[0.1 * k for k in range(8)], tx=tx, rx=rx,
                                  pose=poses, path=path)  # fmt: skip


@ENGINES
@pytest.mark.parametrize("doi", ["los", "fixed"])
def test_online_dm_is_the_brute_force_dm_after_every_firing(mode, doi):
    """After each firing, on-line DM's votes are the vote grid of the arcs so far and its map
    is DM computed ray by ray on them (the los rays of the firings so far, duplicates once, in
    first-seen order; or the columns), at thresholds 1 and 2 and for several coin seeds."""
    readings = _readings()
    want = []  # (votes, rays) after each firing
    for k in range(len(readings)):
        so_far = readings.take(list(range(k + 1)))
        votes = vote_grid(sm.arcs_from_readings(so_far), SPEC)
        if doi == "los":
            rays = make_rays("los", spec=SPEC, readings=so_far)
        else:
            rays = make_rays("fixed", spec=SPEC, angle=math.pi / 2)
        want.append((votes, rays))
    final = want[-1][0]
    top = final.max(axis=0)
    assert final.max() == 3
    assert any((final[:, c] == top[c]).sum() == 2 for c in range(SPEC.shape[1]) if top[c] >= 2)
    for threshold, seed in ((1, 0), (1, 1), (2, 2), (2, 3)):
        with numba_mode(mode):
            mapper = sm.online("dm", sensors=SENSORS, grid=SPEC, seed=seed, threshold=threshold,
                               doi=doi, angle=math.pi / 2)  # fmt: skip
        for k, (votes, rays) in enumerate(want):
            mapper.update(readings.take([k]))
            got = mapper.map()
            np.testing.assert_array_equal(got.layers["votes"], votes)
            np.testing.assert_array_equal(got.grid, _brute_force_dm(votes, rays, threshold, seed))


def test_directional_maxima_refuses_offsets_without_their_leading_zero():
    """K rays need K + 1 offsets, the first 0: none at all is refused as bad offsets."""
    with pytest.raises(ValueError, match="offsets must start at 0"):
        dm.directional_maxima([], [], threshold=1)
    assert dm.directional_maxima([], [0], threshold=1).shape == (0,)


def test_online_dm_without_the_kernels_runs_numpy_code_only(monkeypatch):
    """SONARMAP_NUMBA=0: the mapper runs no compiled kernel (with the kernel table emptied it
    still maps) and gives the brute-force DM of the run."""
    readings = _readings()
    monkeypatch.setattr(_online_jit, "KERNELS", {})
    with numba_mode("0"):
        mapper = sm.online("dm", sensors=SENSORS, grid=SPEC, seed=5, threshold=1, doi="fixed")
    assert mapper.state._fast is None
    mapper.update(readings)
    votes = vote_grid(sm.arcs_from_readings(readings), SPEC)
    rays = make_rays("fixed", spec=SPEC, angle=math.pi / 2)
    np.testing.assert_array_equal(mapper.map().grid, _brute_force_dm(votes, rays, 1, 5))
