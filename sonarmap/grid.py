"""Stage 2a of the pipeline: grids, rasterized on demand.

A :class:`GridSpec` fixes the raster: ``grid[row, col]``, rows grow with +y,
the origin is the lower-left corner of cell (0, 0), cells are square.
``spec.rowcol(x, y)`` and ``spec.xy(row, col)`` are the only conversions, and
``imshow(grid, origin="lower", extent=spec.extent)`` draws a grid right.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["GridSpec"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, slots=True, kw_only=True)
class GridSpec:
    """A square-cell raster over the plane.

    Attributes
    ----------
    origin : tuple of float
        World ``(x, y)`` of the lower-left corner of cell (0, 0), in metres.
    resolution : float
        Cell side, in metres.
    shape : tuple of int
        ``(rows, cols)``; rows run along +y, columns along +x.
    """

    origin: tuple[float, float]
    resolution: float
    shape: tuple[int, int]

    def __post_init__(self) -> None:
        ox, oy = (float(v) for v in self.origin)
        if not (math.isfinite(ox) and math.isfinite(oy)):
            raise ValueError(f"grid origin must be finite, got {self.origin!r}")
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"grid resolution must be positive, got {self.resolution!r}")
        rows, cols = (int(v) for v in self.shape)
        if rows < 1 or cols < 1:
            raise ValueError(f"grid shape must be positive, got {self.shape!r}")
        object.__setattr__(self, "origin", (ox, oy))
        object.__setattr__(self, "resolution", float(self.resolution))
        object.__setattr__(self, "shape", (rows, cols))

    @classmethod
    def from_bounds(
        cls, bounds: tuple[float, float, float, float], resolution: float
    ) -> GridSpec:
        """The smallest grid of ``resolution`` cells covering ``(xmin, ymin, xmax, ymax)``.

        The origin is ``(xmin, ymin)``; the shape is rounded up so the grid covers
        the bounds (a bound that is a whole number of cells away is not padded).
        """
        xmin, ymin, xmax, ymax = (float(b) for b in bounds)
        if not (xmax > xmin and ymax > ymin):
            raise ValueError(f"bounds must have xmax > xmin and ymax > ymin, got {bounds!r}")
        res = float(resolution)
        cols = max(1, math.ceil((xmax - xmin) / res - 1e-9))
        rows = max(1, math.ceil((ymax - ymin) / res - 1e-9))
        return cls(origin=(xmin, ymin), resolution=res, shape=(rows, cols))

    @property
    def size(self) -> int:
        """Number of cells."""
        return self.shape[0] * self.shape[1]

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of the grid, in metres."""
        ox, oy = self.origin
        return (ox, oy, ox + self.shape[1] * self.resolution, oy + self.shape[0] * self.resolution)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` for matplotlib's ``imshow(..., origin="lower")``."""
        xmin, ymin, xmax, ymax = self.bounds
        return (xmin, xmax, ymin, ymax)

    def rowcol(self, x: ArrayLike, y: ArrayLike) -> tuple[IntArray, IntArray]:
        """Row and column of the cells holding world points (may lie outside the grid)."""
        ox, oy = self.origin
        col = np.floor((np.asarray(x, dtype=np.float64) - ox) / self.resolution)
        row = np.floor((np.asarray(y, dtype=np.float64) - oy) / self.resolution)
        return row.astype(np.int64), col.astype(np.int64)

    def xy(self, row: ArrayLike, col: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """World coordinates of cell centres, in metres."""
        ox, oy = self.origin
        x = ox + (np.asarray(col, dtype=np.float64) + 0.5) * self.resolution
        y = oy + (np.asarray(row, dtype=np.float64) + 0.5) * self.resolution
        return x, y

    def inside(self, row: ArrayLike, col: ArrayLike) -> NDArray[np.bool_]:
        """True where ``(row, col)`` is a cell of the grid."""
        r, c = np.asarray(row), np.asarray(col)
        return np.asarray((r >= 0) & (r < self.shape[0]) & (c >= 0) & (c < self.shape[1]))

    def cell_centers(self) -> FloatArray:
        """Centres of all cells, shape (rows, cols, 2), in metres."""
        rows, cols = np.indices(self.shape)
        x, y = self.xy(rows, cols)
        return np.stack([x, y], axis=-1)
