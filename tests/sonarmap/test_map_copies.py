"""Map keeps a read-only array that owns its data as it is, and copies every other."""

from __future__ import annotations

import numpy as np

from sonarmap.grid import GridSpec
from sonarmap.maps import Map, Provenance

SPEC = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(3, 4))


def _map(grid: np.ndarray, votes: np.ndarray) -> Map:
    return Map(grid=grid, spec=SPEC, layers={"votes": votes}, provenance=Provenance(method="t"))


def test_a_writable_or_borrowed_array_is_copied_and_frozen() -> None:
    grid = np.zeros(SPEC.shape, dtype=bool)
    votes = np.arange(12, dtype=np.int32).reshape(SPEC.shape)  # a view (base is not None)
    votes.flags.writeable = False
    m = _map(grid, votes)
    assert m.grid is not grid and m.layers["votes"] is not votes
    assert not m.grid.flags.writeable and not m.layers["votes"].flags.writeable
    grid[0, 0] = True  # the caller's array stays its own
    assert not m.grid[0, 0]


def test_a_read_only_owner_is_kept_without_a_copy() -> None:
    grid = np.zeros(SPEC.shape, dtype=bool)
    grid.flags.writeable = False
    votes = np.zeros(SPEC.shape, dtype=np.int32)
    votes.flags.writeable = False
    m = _map(grid, votes)
    assert m.grid is grid and m.layers["votes"] is votes
