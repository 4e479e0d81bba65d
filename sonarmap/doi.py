"""Directions of interest (DOI): rays along which DM keeps one cell and CDR is scored.

A DOI is a ray: an origin and a direction (design.md section 4). A
:class:`Rays` set is what a run carries, what DM consumes and what CDR scores.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sonarmap.readings import wrap_angle

__all__ = ["Rays"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Rays:
    """A set of directions of interest.

    Attributes
    ----------
    origins : numpy.ndarray, shape (K, 2)
        Ray origins, in metres.
    angles : numpy.ndarray, shape (K,)
        Ray directions, in radians (wrapped to (-pi, pi]).
    kind : str
        Where the rays came from: ``fixed``, ``wall``, ``los`` or ``estimated``.
    """

    origins: FloatArray
    angles: FloatArray
    kind: str = "fixed"

    def __post_init__(self) -> None:
        o = np.array(self.origins, dtype=np.float64).reshape(-1, 2)
        a = wrap_angle(np.array(self.angles, dtype=np.float64).reshape(-1))
        if a.shape[0] != o.shape[0]:
            raise ValueError(f"{o.shape[0]} ray origins but {a.shape[0]} angles")
        if not (np.all(np.isfinite(o)) and np.all(np.isfinite(a))):
            raise ValueError("ray origins and angles must be finite")
        for name, arr in (("origins", o), ("angles", a)):
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    def __len__(self) -> int:
        return int(self.angles.shape[0])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Rays):
            return NotImplemented
        return (
            self.kind == other.kind
            and np.array_equal(self.origins, other.origins)
            and np.array_equal(self.angles, other.angles)
        )

    __hash__ = None  # type: ignore[assignment]

    @property
    def directions(self) -> FloatArray:
        """Unit direction vectors, shape (K, 2)."""
        return np.column_stack([np.cos(self.angles), np.sin(self.angles)])
