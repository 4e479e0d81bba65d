"""What the reference sensor sees: structured-light visibility per surface.

The paper scores its maps against the profile its Nomad's Sensus 500
structured light saw (section 4.1), and that system "does not work in all
environments, such as those with dark-colored upholstery and glass". Its
room had "a window shade with vertical slats of 15 cm width": the laser
stripe comes back from the slat faces and passes through the gaps between
them to the window glass, which returns nothing. Sound, with a wavelength of
7 mm and a footprint of tens of centimetres, still sees the shade as one
wall. So the reference profile (``run.truth``) has gaps where the sonar
still hears echoes.

A :class:`StructuredLight` says which parts of the environment the reference
sensor can see at all; :func:`~sonarmap.sim.simulation.reference_profile`
keeps only those points. It changes nothing else: the environment, the echo
physics and therefore the readings are the same with or without it.

Lengths are in metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from sonarmap.sim.environment import Environment

__all__ = ["ReferenceKind", "Slats", "StructuredLight"]

#: How the reference profile is made from what the light saw (see :class:`StructuredLight`).
ReferenceKind = Literal["seen", "span"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True, slots=True, kw_only=True)
class Slats:
    """A slatted surface: the light returns only from the slat faces.

    Along the surface, measured from its first point (each line string or
    ring of the surface from its own first point), slat faces cover
    ``[offset + k period, offset + k period + period - gap)`` for every
    integer ``k``; the rest, ``gap`` of every ``period``, is unseen.

    Parameters
    ----------
    surface : int
        Index of the surface in the environment's ``surfaces``.
    period : float
        Slat pitch, in metres (> 0).
    gap : float
        Unseen length per period, in metres (``0 < gap < period``).
    offset : float
        Where a slat face begins, in metres along the surface.
    """

    surface: int
    period: float
    gap: float
    offset: float = 0.0

    def __post_init__(self) -> None:
        if not self.period > 0:
            raise ValueError(f"slat period must be > 0, got {self.period!r}")
        if not 0 < self.gap < self.period:
            raise ValueError(f"slat gap must be in (0, period), got {self.gap!r}")

    def seen(self, along: FloatArray) -> BoolArray:
        """True where a point ``along`` metres from the surface's start is on a slat face."""
        phase = np.mod(np.asarray(along, dtype=np.float64) - self.offset, self.period)
        return np.asarray(phase < self.period - self.gap)


@dataclass(frozen=True, slots=True, kw_only=True)
class StructuredLight:
    """Which surfaces (and which parts of them) the reference sensor sees.

    Parameters
    ----------
    invisible : tuple of int
        Indices of surfaces the structured light does not see at all (glass,
        dark upholstery).
    slats : tuple of Slats
        Slatted surfaces, seen only on their slat faces.
    reference : {"seen", "span"}
        What the reference profile (``run.truth``) is made of. ``"seen"``
        (default): exactly what the light saw, gaps included, as the paper's
        room references (§4.3, Fig. 9a). ``"span"``: on every line string
        (or ring) of a surface, the whole stretch from the first to the last
        point the light saw, gaps bridged by the true surface -- the
        equivalent of the paper's curved-surface reference, a 9th-order
        polynomial fitted across the large gap in its structured-light data
        over the span the robot passed (§4.1, Fig. 2b). On a ring the
        stretch runs from the ring's first point; cylinders keep what was seen.

    The default sees everything.
    """

    invisible: tuple[int, ...] = ()
    slats: tuple[Slats, ...] = ()
    reference: ReferenceKind = "seen"

    def __post_init__(self) -> None:
        object.__setattr__(self, "invisible", tuple(int(i) for i in self.invisible))
        object.__setattr__(self, "slats", tuple(self.slats))
        if self.reference not in ("seen", "span"):
            raise ValueError(f"reference must be 'seen' or 'span', got {self.reference!r}")

    @property
    def sees_everything(self) -> bool:
        """True when nothing is hidden."""
        return not self.invisible and not self.slats

    def check(self, env: Environment) -> None:
        """Raise ``ValueError`` if a surface index is not one of ``env.surfaces``."""
        n = len(env.surfaces)
        for i in (*self.invisible, *(s.surface for s in self.slats)):
            if not 0 <= i < n:
                raise ValueError(f"surface index {i} out of range (the environment has {n})")

    def visible(self, env: Environment, part: IntArray, param: FloatArray) -> BoolArray:
        """Which samples of :meth:`Environment.samples` the light can see.

        Parameters
        ----------
        env : Environment
        part, param : numpy.ndarray, shape (N,)
            Segment index (or ``S + k`` for cylinder ``k``) and position along
            the segment in metres, as returned by ``env.samples``.

        Returns
        -------
        numpy.ndarray of bool, shape (N,)
            Cylinders are always visible.

        Raises
        ------
        ValueError
            If a surface index is not one of ``env.surfaces``.
        """
        self.check(env)
        part = np.asarray(part, dtype=np.int64)
        param = np.asarray(param, dtype=np.float64)
        ok = np.ones(part.shape[0], dtype=bool)
        on_seg = part < env.n_segments
        if self.sees_everything or not on_seg.any():
            return ok
        seg = part[on_seg]
        surface = env.seg_surface[seg]
        along = env.seg_offset[seg] + param[on_seg]
        seen = ~np.isin(surface, self.invisible)
        for s in self.slats:
            mine = surface == s.surface
            seen[mine] &= s.seen(along[mine])
        ok[on_seg] = seen
        return ok

    def bridge(
        self, env: Environment, part: IntArray, param: FloatArray, seen: BoolArray
    ) -> BoolArray:
        """The samples of the reference profile, given the samples the light saw.

        With ``reference="seen"`` that is ``seen`` itself; with ``"span"`` every
        sample of a line string (or ring) between its first and last seen
        sample, measured along it, is added (see the class docstring).

        Parameters
        ----------
        env : Environment
        part, param : numpy.ndarray, shape (N,)
            As returned by ``env.samples``.
        seen : numpy.ndarray of bool, shape (N,)
            Samples the light saw over the run.
        """
        seen = np.asarray(seen, dtype=bool)
        part = np.asarray(part, dtype=np.int64)
        on_seg = part < env.n_segments
        if self.reference == "seen" or not on_seg.any():
            return seen
        # A line string (or ring) starts where the distance along it is zero again.
        starts = np.asarray(env.seg_offset == 0.0)
        line_of_seg = np.cumsum(starts) - 1
        idx = np.flatnonzero(on_seg)
        seg = part[idx]
        line = line_of_seg[seg]
        along = env.seg_offset[seg] + np.asarray(param, dtype=np.float64)[idx]
        n_lines = int(line_of_seg[-1]) + 1 if line_of_seg.shape[0] else 0
        lo = np.full(n_lines, np.inf)
        hi = np.full(n_lines, -np.inf)
        hit = seen[idx]
        np.minimum.at(lo, line[hit], along[hit])
        np.maximum.at(hi, line[hit], along[hit])
        out = seen.copy()
        out[idx] |= (along >= lo[line]) & (along <= hi[line])
        return out
