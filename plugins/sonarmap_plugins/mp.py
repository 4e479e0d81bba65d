"""mp: morphological processing, thinning of the binary arc map (paper section 3.4).

The binary ultrasonic arc map has a cell set where at least one arc crosses
it. One thinning pass of order ``m`` clears every set cell with fewer than
``m`` set cells among its 8 neighbours (``m = 0`` changes nothing, ``m = 1`` is
pruning, ``m = 8`` erosion). The paper applies a single pass; ``iterations``
repeats the pass on its own result.

Registered in pyproject.toml as ``mp = "sonarmap_plugins.mp"`` under the
``sonarmap`` entry point group.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

import sonarmap as sm
from sonarmap.methods import ConfigError, check_ranges, ranged
from sonarmap.shared import shared_vote_grid

__all__ = ["MP", "MPConfig", "neighbour_counts", "thin"]


#: Most thinning passes a config may ask for.
MAX_ITERATIONS = 100


@dataclass(frozen=True, slots=True, kw_only=True)
class MPConfig:
    """Parameters of the mp method.

    Attributes
    ----------
    m : int, default 7
        Thinning order, 0 to 8: a set cell with fewer than ``m`` set
        8-neighbours is cleared (the paper's choice for the rooms, Tables 7-8).
    iterations : int, default 1
        Thinning passes, 1 to 100; the paper applies one (each pass visits
        every cell, so the count is bounded).
    """

    m: int = ranged(7, lo=0, hi=8)
    iterations: int = ranged(1, lo=1, hi=MAX_ITERATIONS)

    def __post_init__(self) -> None:
        for name in ("m", "iterations"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                raise ConfigError(f"mp: {name} must be an integer, got {value!r}")
            object.__setattr__(self, name, int(value))
        check_ranges(self, "mp")


def neighbour_counts(image: ArrayLike) -> NDArray[np.uint8]:
    """Number of set cells among the 8 neighbours of every cell.

    Cells beyond the edge of the grid count as unset.

    Parameters
    ----------
    image : array_like of bool, shape (rows, cols)

    Returns
    -------
    numpy.ndarray of uint8, shape (rows, cols)

    Examples
    --------
    >>> neighbour_counts([[1, 1], [1, 0]]).tolist()
    [[2, 2], [2, 3]]
    """
    b = np.asarray(image, dtype=bool)
    if b.ndim != 2:
        raise ValueError(f"image must be 2-D, got shape {b.shape}")
    p = np.pad(b, 1).astype(np.uint8)
    rows, cols = b.shape
    total = np.zeros((rows, cols), dtype=np.uint8)
    for dr in (0, 1, 2):
        for dc in (0, 1, 2):
            if dr == 1 and dc == 1:
                continue
            total += p[dr : dr + rows, dc : dc + cols]
    return total


def thin(image: ArrayLike, m: int, *, iterations: int = 1) -> NDArray[np.bool_]:
    """Thinning of order ``m`` (paper section 3.4), applied ``iterations`` times.

    Each pass is parallel: every set cell with fewer than ``m`` set
    8-neighbours (counted before the pass) is cleared.

    Parameters
    ----------
    image : array_like of bool, shape (rows, cols)
    m : int
        Thinning order, 0 to 8.
    iterations : int, default 1

    Returns
    -------
    numpy.ndarray of bool, shape (rows, cols)

    Examples
    --------
    >>> thin([[1, 1, 0], [1, 1, 0], [0, 0, 1]], 1).astype(int).tolist()
    [[1, 1, 0], [1, 1, 0], [0, 0, 1]]
    >>> thin([[1, 1, 0], [1, 1, 0], [0, 0, 0]], 4).astype(int).tolist()
    [[0, 0, 0], [0, 0, 0], [0, 0, 0]]
    """
    b = np.array(image, dtype=bool)
    for _ in range(iterations):
        b &= neighbour_counts(b) >= m
    return b


class MP:
    """Morphological processing: thinning of the binary arc map (paper section 3.4).

    ``build`` returns the thinned binary UAM, with the vote grid as layer
    ``"votes"``.
    """

    name = "mp"
    kind: Literal["grid"] = "grid"

    def default_config(self) -> MPConfig:
        """The paper's choice: one pass of order 7."""
        return MPConfig()

    def build(self, arcs: sm.ArcSet, config: MPConfig, /, *, context: sm.MethodContext) -> sm.Map:
        """Thin the binary arc map of ``arcs``.

        Parameters
        ----------
        arcs : ArcSet
            The ultrasonic arc map.
        config : MPConfig
            Thinning order and number of passes.
        context : MethodContext
            ``context.spec`` is the raster.

        Returns
        -------
        Map
            Occupied cells and layer ``"votes"`` on ``context.spec``.
        """
        votes = shared_vote_grid(context.shared, arcs, context.spec)
        grid = thin(votes > 0, config.m, iterations=config.iterations)
        return sm.Map(
            grid=grid,
            spec=context.spec,
            layers={"votes": votes},
            provenance=sm.Provenance.of(self.name, config),
        )


@sm.hookimpl
def sonarmap_register_methods(methods: sm.MethodRegistry) -> None:
    """Register :class:`MP` as method ``mp``."""
    methods.add(MP())
