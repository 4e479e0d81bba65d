"""Structures shared by the methods of one run: computed once, invalidated by construction.

The methods of one :func:`~sonarmap.compare.compare` or :func:`~sonarmap.compare.sweep` see
the same arcs, grid and DOI rays, and several build the same intermediate structure: the
vote grid (VT, DM, MP) and the cells of the DOI rays (DM and the scoring reference). A
:class:`SharedCache` in the :class:`~sonarmap.methods.MethodContext` computes each once per
run and parameters. Keys hold the *identity* of the inputs (:class:`~sonarmap.arcs.ArcSet`,
:class:`~sonarmap.doi.Rays`: immutable, with read-only arrays) and the value of the
parameters (:class:`~sonarmap.grid.GridSpec` is a frozen value); the cache keeps the inputs
alive, so an identity is never reused while its entry exists. New arcs or rays are new
keys: nothing is ever stale. Cached arrays are read-only, so no method can change what the
next one reads.

The arc intersections have their own shared home, :meth:`sonarmap.graph.ArcGraph.of`.

Examples
--------
>>> import numpy as np
>>> from sonarmap.arcs import ArcSet
>>> from sonarmap.grid import GridSpec, vote_grid
>>> arcs = ArcSet.from_arrays(tx_xy=[[0.0, 0.0]], path=[2.0], phi_lo=[-0.2], phi_hi=[0.2])
>>> spec = GridSpec.from_bounds((-2.0, -2.0, 2.0, 2.0), 0.1)
>>> cache = SharedCache()
>>> v = shared_vote_grid(cache, arcs, spec)
>>> v is shared_vote_grid(cache, arcs, spec), cache.misses, cache.hits
(True, 1, 1)
>>> bool(np.array_equal(v, vote_grid(arcs, spec)))
True
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from sonarmap.arcs import ArcSet
from sonarmap.doi import Rays
from sonarmap.grid import CellRule, GridSpec, RayCells, ray_cells, vote_grid

__all__ = ["SharedCache", "shared_ray_cells", "shared_vote_grid"]

T = TypeVar("T")


class SharedCache:
    """Values computed once per set of inputs (by identity) and parameters (by value).

    Attributes
    ----------
    hits, misses : int
        How many look-ups found their value, and how many computed it.
    """

    def __init__(self) -> None:
        self._store: dict[Hashable, tuple[tuple[Any, ...], Any]] = {}
        self.hits = 0
        self.misses = 0

    def get(self, name: str, inputs: tuple[Any, ...], params: Hashable, make: Callable[[], T]) -> T:
        """The value of ``make()`` for these ``inputs`` (identity) and ``params`` (value).

        Parameters
        ----------
        name : str
            What is computed (part of the key).
        inputs : tuple
            Immutable objects the value is computed from, compared by identity.
        params : hashable
            Everything else the value depends on, compared by value.
        make : callable
            Computes the value on a miss.
        """
        key = (name, tuple(id(x) for x in inputs), params)
        entry = self._store.get(key)
        if entry is not None:
            self.hits += 1
            value: T = entry[1]
            return value
        self.misses += 1
        made = make()
        self._store[key] = (inputs, made)  # the inputs stay alive: their ids stay theirs
        return made

    def __len__(self) -> int:
        return len(self._store)


def shared_vote_grid(
    cache: SharedCache | None,
    arcs: ArcSet,
    spec: GridSpec,
    *,
    cells: CellRule = "supercover",
    spacing: float | None = None,
) -> NDArray[np.int32]:
    """:func:`~sonarmap.grid.vote_grid`, once per arcs, grid and rule (read-only array).

    Without a cache (``None``) it is computed afresh.
    """

    def make() -> NDArray[np.int32]:
        votes = vote_grid(arcs, spec, cells=cells, spacing=spacing)
        votes.flags.writeable = False
        return votes

    if cache is None:
        return make()
    return cache.get("vote_grid", (arcs,), (spec, cells, spacing), make)


def shared_ray_cells(cache: SharedCache | None, spec: GridSpec, rays: Rays) -> RayCells:
    """:func:`~sonarmap.grid.ray_cells`, once per grid and rays (arrays read-only).

    Without a cache (``None``) it is computed afresh.
    """
    if cache is None:
        return ray_cells(spec, rays)
    return cache.get("ray_cells", (rays,), spec, lambda: ray_cells(spec, rays))
