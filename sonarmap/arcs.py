"""Stage 1 of the pipeline: arcs, the ultrasonic arc map (UAM).

A monostatic echo of path ``L`` puts the reflector on the circle of radius
``L / 2`` about the transducer; a bistatic echo puts it on the ellipse whose
foci are the transmitter ``T`` and the receiver ``R`` and whose major axis is
``L`` (paper section 2, Fig. 1). Both are one curve family, written in polar
form about the transmitter::

    rho(phi) = b**2 / (a - f * cos(phi - alpha)),   P(phi) = T + rho(phi) * (cos phi, sin phi)

with ``a = L / 2``, ``f = |R - T| / 2``, ``b**2 = a**2 - f**2`` and ``alpha`` the
direction of ``R - T``. A circle is the case ``f = 0``. Every point satisfies
``|P - T| + |P - R| = L`` exactly.

An arc is the part of its curve inside the beam: ``phi`` within
``heading_T +/- half_beamwidth`` and, for ellipses, the bearing of ``P`` from
``R`` within ``heading_R +/- half_beamwidth`` too. Because both foci lie inside
the ellipse, the bearing from ``R`` grows monotonically with ``phi``, so the
common part is one interval ``[phi_lo, phi_hi]``, found in closed form.

:class:`ArcSet` holds the analytic parameters in arrays (the single source of
truth); shapely geometry and an ``STRtree`` are built lazily and cached, for
indexing, export and plotting.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any, Literal, overload

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from sonarmap._arrays import frozen
from sonarmap.budget import check_memory
from sonarmap.errors import ReadingsError
from sonarmap.readings import MAX_POSITION, Readings, wrap_angle
from sonarmap.receiver import POLAROID_6500, Receiver, spreading

__all__ = [
    "Arc",
    "ArcKind",
    "ArcSamples",
    "ArcSet",
    "ArcStats",
    "arcs_from_readings",
    "effective_half_beamwidth",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Default resolution of the shapely LineString approximation, in metres.
DEFAULT_GEOMETRY_RESOLUTION = 0.005


#: Bytes per sample of :meth:`ArcSet.sample` (two coordinates, the arc and phi, and the
#: temporaries that make them).
_BYTES_PER_SAMPLE = 64.0
#: Samples that :meth:`ArcSet.sample` makes without asking the memory budget.
_SAMPLE_MEMORY_FREE = 1e6


class ArcKind(IntEnum):
    """The curve an arc lies on."""

    CIRCLE = 0
    ELLIPSE = 1


@dataclass(frozen=True, slots=True, kw_only=True)
class ArcStats:
    """What happened to each reading on the way to arcs.

    Attributes
    ----------
    readings : int
        Readings considered.
    arcs : int
        Arcs made.
    no_echo, too_close, invalid, out_of_limits : int
        Readings with no position (REP 117: ``+inf``, ``-inf``, ``NaN``, finite
        but outside ``[min_range, max_range]``).
    degenerate : int
        Bistatic readings whose path is not longer than the focal distance.
    no_common_beam : int
        Bistatic readings whose ellipse has no part inside both beams.
    """

    readings: int = 0
    arcs: int = 0
    no_echo: int = 0
    too_close: int = 0
    invalid: int = 0
    out_of_limits: int = 0
    degenerate: int = 0
    no_common_beam: int = 0


@dataclass(frozen=True, slots=True, kw_only=True)
class ArcSamples:
    """Points sampled along arcs.

    Attributes
    ----------
    points : numpy.ndarray, shape (K, 2)
        Sample positions, in metres.
    arc : numpy.ndarray of int64, shape (K,)
        Index of the arc each sample lies on; samples of one arc are
        contiguous and ordered by increasing ``phi``.
    phi : numpy.ndarray, shape (K,)
        Polar angle of each sample about its arc's transmitter, in radians.
    """

    points: FloatArray
    arc: IntArray
    phi: FloatArray


@dataclass(frozen=True, slots=True)
class Arc:
    """Scalar view of one arc of an :class:`ArcSet` (``arcs[i]``)."""

    index: int
    kind: ArcKind
    tx_xy: tuple[float, float]
    rx_xy: tuple[float, float]
    path: float
    phi_lo: float
    phi_hi: float
    source: int

    @property
    def radius(self) -> float:
        """Radius of a circular arc (``path / 2``), in metres."""
        return self.path / 2.0


def _as(a: ArrayLike, dtype: Any, shape: tuple[int, ...], name: str) -> NDArray[Any]:
    return frozen(a, dtype=dtype, shape=shape, name=name, owner="ArcSet", error=ReadingsError)


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class ArcSet:
    """A set of circular and elliptical arcs in analytic form.

    Attributes
    ----------
    kind : numpy.ndarray of int8, shape (M,)
        :class:`ArcKind` of each arc.
    tx_xy, rx_xy : numpy.ndarray, shape (M, 2)
        Transmitter and receiver positions (the foci), in metres. Equal for circles.
    path : numpy.ndarray, shape (M,)
        Total acoustic path (the major axis), in metres; a circle's radius is ``path / 2``.
    phi_lo, phi_hi : numpy.ndarray, shape (M,)
        Angular interval of the arc about the transmitter, in radians;
        ``phi_lo`` is in (-pi, pi] and ``phi_lo <= phi_hi < phi_lo + pi``.
    tx_heading, rx_heading : numpy.ndarray, shape (M,)
        World headings of the transmitter and receiver, in radians.
    tx, rx : numpy.ndarray of int64, shape (M,)
        Transducer indices (``-1`` when unknown).
    source : numpy.ndarray of int64, shape (M,)
        Index of the reading each arc came from (``-1`` for hand-made arcs).
    stats : ArcStats
        Counts of readings that did not become arcs, and why.
    """

    kind: NDArray[np.int8]
    tx_xy: FloatArray
    rx_xy: FloatArray
    path: FloatArray
    phi_lo: FloatArray
    phi_hi: FloatArray
    tx_heading: FloatArray
    rx_heading: FloatArray
    tx: IntArray
    rx: IntArray
    source: IntArray
    stats: ArcStats = field(default_factory=ArcStats)
    _cache: dict[Any, Any] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        m = np.asarray(self.path).reshape(-1).shape[0]
        object.__setattr__(self, "kind", _as(self.kind, np.int8, (m,), "kind"))
        for name in ("tx_xy", "rx_xy"):
            object.__setattr__(self, name, _as(getattr(self, name), np.float64, (m, 2), name))
        for name in ("path", "phi_lo", "phi_hi", "tx_heading", "rx_heading"):
            object.__setattr__(self, name, _as(getattr(self, name), np.float64, (m,), name))
        for name in ("tx", "rx", "source"):
            object.__setattr__(self, name, _as(getattr(self, name), np.int64, (m,), name))
        for name in ("tx_xy", "rx_xy", "path", "phi_lo", "phi_hi"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ReadingsError(f"ArcSet.{name} must be finite")
        for name in ("tx_xy", "rx_xy"):
            if np.any(np.abs(getattr(self, name)) > MAX_POSITION):
                raise ReadingsError(f"ArcSet.{name} must lie within +/-{MAX_POSITION:g} m")
        if np.any(self.path > 2 * MAX_POSITION):
            raise ReadingsError(f"ArcSet.path must be at most {2 * MAX_POSITION:g} m")
        if np.any(self.phi_hi < self.phi_lo) or np.any(self.phi_hi - self.phi_lo >= math.pi):
            raise ReadingsError("ArcSet needs phi_lo <= phi_hi < phi_lo + pi")
        focal = np.linalg.norm(self.rx_xy - self.tx_xy, axis=1)
        if np.any(self.path <= focal):
            raise ReadingsError("ArcSet.path must exceed the focal distance |rx_xy - tx_xy|")

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_arrays(
        cls,
        *,
        tx_xy: ArrayLike,
        path: ArrayLike,
        phi_lo: ArrayLike,
        phi_hi: ArrayLike,
        rx_xy: ArrayLike | None = None,
        tx_heading: ArrayLike | None = None,
        rx_heading: ArrayLike | None = None,
        source: ArrayLike | None = None,
    ) -> ArcSet:
        """Hand-made arcs, e.g. for tests and examples.

        Parameters
        ----------
        tx_xy : array_like, shape (M, 2)
            Transmitter positions (circle centres), in metres.
        path : array_like, shape (M,)
            Total paths, in metres (twice the radius for circles).
        phi_lo, phi_hi : array_like, shape (M,)
            Angular intervals about the transmitter, in radians.
        rx_xy : array_like, shape (M, 2), optional
            Receiver positions; circles where omitted or equal to ``tx_xy``.
        tx_heading, rx_heading : array_like, optional
            Headings; the middle of the interval where omitted.
        source : array_like of int, optional
            Reading indices; ``-1`` where omitted.
        """
        txy = np.asarray(tx_xy, dtype=np.float64).reshape(-1, 2)
        m = txy.shape[0]
        rxy = txy if rx_xy is None else np.asarray(rx_xy, dtype=np.float64).reshape(-1, 2)
        lo = wrap_angle(np.asarray(phi_lo, dtype=np.float64).reshape(m))
        hi = lo + (np.asarray(phi_hi, dtype=np.float64).reshape(m) - np.asarray(phi_lo).reshape(m))
        mid = (lo + hi) / 2.0
        kind = np.where(np.all(np.isclose(rxy, txy, rtol=0, atol=0), axis=1), 0, 1)
        return cls(
            kind=kind,
            tx_xy=txy,
            rx_xy=rxy,
            path=np.asarray(path, dtype=np.float64).reshape(m),
            phi_lo=lo,
            phi_hi=hi,
            tx_heading=wrap_angle(mid if tx_heading is None else tx_heading),
            rx_heading=wrap_angle(mid if rx_heading is None else rx_heading),
            tx=np.full(m, -1),
            rx=np.full(m, -1),
            source=np.full(m, -1) if source is None else np.asarray(source, dtype=np.int64),
            stats=ArcStats(readings=m, arcs=m),
        )

    # ------------------------------------------------------------------ container protocol
    def __len__(self) -> int:
        return int(self.path.shape[0])

    @overload
    def __getitem__(self, index: int) -> Arc: ...
    @overload
    def __getitem__(self, index: slice | ArrayLike) -> ArcSet: ...
    def __getitem__(self, index: Any) -> Arc | ArcSet:
        if isinstance(index, int | np.integer):
            i = int(index)
            if not -len(self) <= i < len(self):
                raise IndexError(f"arc index {i} out of range for {len(self)} arcs")
            i %= len(self)
            return Arc(
                index=i,
                kind=ArcKind(int(self.kind[i])),
                tx_xy=(float(self.tx_xy[i, 0]), float(self.tx_xy[i, 1])),
                rx_xy=(float(self.rx_xy[i, 0]), float(self.rx_xy[i, 1])),
                path=float(self.path[i]),
                phi_lo=float(self.phi_lo[i]),
                phi_hi=float(self.phi_hi[i]),
                source=int(self.source[i]),
            )
        return self.take(index)

    def take(self, index: slice | ArrayLike) -> ArcSet:
        """A subset of the arcs (integer index, slice or boolean mask), as a new ArcSet."""
        idx = np.arange(len(self))[index] if isinstance(index, slice) else np.asarray(index)
        names = (
            "kind", "tx_xy", "rx_xy", "path", "phi_lo", "phi_hi",
            "tx_heading", "rx_heading", "tx", "rx", "source",
        )  # fmt: skip
        return ArcSet(**{n: np.asarray(getattr(self, n))[idx] for n in names}, stats=self.stats)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ArcSet):
            return NotImplemented
        names = (
            "kind", "tx_xy", "rx_xy", "path", "phi_lo", "phi_hi",
            "tx_heading", "rx_heading", "tx", "rx", "source",
        )  # fmt: skip
        return self.stats == other.stats and all(
            np.array_equal(getattr(self, n), getattr(other, n)) for n in names
        )

    __hash__ = None  # type: ignore[assignment]

    # ------------------------------------------------------------------ derived parameters
    @property
    def semi_major(self) -> FloatArray:
        """``a = path / 2``, in metres."""
        return self._derived()[0]

    @property
    def focal_half(self) -> FloatArray:
        """``f = |R - T| / 2``, in metres (0 for circles)."""
        return self._derived()[1]

    @property
    def semi_minor_sq(self) -> FloatArray:
        """``b**2 = a**2 - f**2``, in square metres."""
        return self._derived()[2]

    @property
    def axis_angle(self) -> FloatArray:
        """``alpha``, the direction of ``R - T`` (0 for circles), in radians."""
        return self._derived()[3]

    def _derived(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(a, f, b**2, alpha)``, computed once per ArcSet (read-only arrays)."""
        if "derived" not in self._cache:
            d = self.rx_xy - self.tx_xy
            a = self.path / 2.0
            f = np.linalg.norm(d, axis=1) / 2.0
            arrays = (a, f, (a - f) * (a + f), np.arctan2(d[:, 1], d[:, 0]))
            for arr in arrays:
                arr.flags.writeable = False
            self._cache["derived"] = arrays
        derived: tuple[FloatArray, FloatArray, FloatArray, FloatArray] = self._cache["derived"]
        return derived

    @property
    def phi_mid(self) -> FloatArray:
        """Middle of each arc's angular interval, in radians."""
        return np.asarray((self.phi_lo + self.phi_hi) / 2.0)

    # ------------------------------------------------------------------ evaluation
    def _index(self, index: ArrayLike | None, n: int) -> IntArray:
        if index is None:
            if n != len(self):
                raise ValueError("give index= when phi does not have one value per arc")
            return np.arange(len(self))
        return np.broadcast_to(np.asarray(index, dtype=np.int64), (n,))

    def radius_at(self, phi: ArrayLike, index: ArrayLike | None = None) -> FloatArray:
        """Distance from the transmitter to the curve at polar angles ``phi``.

        Parameters
        ----------
        phi : array_like, shape (K,)
            Polar angles about the transmitter, in radians.
        index : array_like of int, shape (K,), optional
            Arc of each angle; one angle per arc when omitted.

        Returns
        -------
        numpy.ndarray, shape (K,)
            ``rho = b**2 / (a - f cos(phi - alpha))``, in metres.
        """
        ph = np.asarray(phi, dtype=np.float64).reshape(-1)
        i = self._index(index, ph.shape[0])
        a_all, f_all, b2_all, alpha_all = self._derived()
        if not self._has_ellipse():  # circles only: rho = a
            return np.asarray(a_all[i])
        f = f_all[i]
        return np.asarray(b2_all[i] / (a_all[i] - f * np.cos(ph - alpha_all[i])))

    def points_at(self, phi: ArrayLike, index: ArrayLike | None = None) -> FloatArray:
        """Curve points at polar angles ``phi`` about the transmitter, shape (K, 2), metres."""
        ph = np.asarray(phi, dtype=np.float64).reshape(-1)
        i = self._index(index, ph.shape[0])
        rho = self.radius_at(ph, i)
        unit = np.column_stack([np.cos(ph), np.sin(ph)])
        return np.asarray(self.tx_xy[i] + rho[:, None] * unit, dtype=np.float64)

    def tangents_at(self, phi: ArrayLike, index: ArrayLike | None = None) -> FloatArray:
        """Unit tangents (direction of increasing ``phi``) at polar angles ``phi``, shape (K, 2)."""
        ph = np.asarray(phi, dtype=np.float64).reshape(-1)
        i = self._index(index, ph.shape[0])
        rho = self.radius_at(ph, i)
        drho = -(rho**2) * self.focal_half[i] * np.sin(ph - self.axis_angle[i])
        drho = drho / self.semi_minor_sq[i]
        c, s = np.cos(ph), np.sin(ph)
        t = np.column_stack([drho * c - rho * s, drho * s + rho * c])
        return np.asarray(t / np.linalg.norm(t, axis=1, keepdims=True))

    def midpoints(self) -> FloatArray:
        """The point in the middle of each arc's interval, shape (M, 2), metres.

        For a circular arc this is the point on the line of sight at the
        measured range (the point-marking mark, paper section 3.1).
        """
        return self.points_at(self.phi_mid)

    def contains_angle(self, phi: ArrayLike, index: ArrayLike | None = None) -> NDArray[np.bool_]:
        """True where polar angle ``phi`` (about the transmitter) lies inside the arc's interval."""
        ph = np.asarray(phi, dtype=np.float64).reshape(-1)
        i = self._index(index, ph.shape[0])
        rel = wrap_angle(ph - self.phi_lo[i])
        rel = np.where(rel < -1e-12, rel + 2.0 * np.pi, np.maximum(rel, 0.0))
        return np.asarray(rel <= (self.phi_hi[i] - self.phi_lo[i]) + 1e-12)

    def _has_ellipse(self) -> bool:
        """True when some arc has distinct foci (computed once per ArcSet)."""
        if "has_ellipse" not in self._cache:
            self._cache["has_ellipse"] = bool(np.any(self.focal_half))
        has: bool = self._cache["has_ellipse"]
        return has

    def _speed_bound(self) -> FloatArray:
        """Upper bound of ``|dP/dphi|`` over each arc, in metres per radian (computed once
        per ArcSet, read-only)."""
        if "speed_bound" not in self._cache:
            bound = self._speed_bound_of()
            bound.flags.writeable = False
            self._cache["speed_bound"] = bound
        cached: FloatArray = self._cache["speed_bound"]
        return cached

    def _speed_bound_of(self) -> FloatArray:
        a, f, b2 = self.semi_major, self.focal_half, self.semi_minor_sq
        rho_max = np.maximum(self.radius_at(self.phi_lo), self.radius_at(self.phi_hi))
        # rho is maximal at phi = alpha; include it when inside the interval.
        inside = self.contains_angle(self.axis_angle)
        rho_max = np.where(inside, b2 / (a - f), rho_max)
        return np.asarray(rho_max * np.sqrt(1.0 + (rho_max * f / b2) ** 2))

    def lengths(self) -> FloatArray:
        """Arc lengths, in metres.

        Integrates the speed ``sqrt(rho**2 + rho'**2)`` with 32-point
        Gauss-Legendre quadrature: exact for circles, relative error below 1e-9
        for the ellipses sonar produces.
        """
        if len(self) == 0:
            return np.zeros(0)
        nodes, weights = np.polynomial.legendre.leggauss(32)
        half = (self.phi_hi - self.phi_lo) / 2.0
        ph = (self.phi_lo + half)[:, None] + half[:, None] * nodes[None, :]
        idx = np.repeat(np.arange(len(self)), nodes.size)
        flat = ph.reshape(-1)
        rho = self.radius_at(flat, idx)
        drho = -(rho**2) * self.focal_half[idx] * np.sin(flat - self.axis_angle[idx])
        drho = drho / self.semi_minor_sq[idx]
        speed = np.sqrt(rho**2 + drho**2).reshape(ph.shape)
        return np.asarray(half * (speed @ weights))

    def sample(self, spacing: float, *, index: ArrayLike | None = None) -> ArcSamples:
        """Points along the arcs, at most ``spacing`` apart along each arc, end points included.

        Parameters
        ----------
        spacing : float
            Largest distance between consecutive samples of one arc, in metres.
        index : array_like of int, optional
            Sample only these arcs (default all).

        Returns
        -------
        ArcSamples
            Samples grouped by arc, each arc's in order of increasing ``phi``.
        """
        if not spacing > 0:
            raise ValueError(f"spacing must be positive, got {spacing!r}")
        sel = np.arange(len(self)) if index is None else np.asarray(index, dtype=np.int64)
        span = self.phi_hi[sel] - self.phi_lo[sel]  # only the selected arcs: chunks stay O(chunk)
        bound = self._speed_bound()[sel]
        steps = span * bound / spacing
        total = float(np.sum(steps)) + 2.0 * steps.size
        if steps.size and not total <= _SAMPLE_MEMORY_FREE:
            w = int(np.argmax(steps))  # NaN included: argmax finds the first NaN
            check_memory(
                total * _BYTES_PER_SAMPLE,
                f"sampling {steps.size} arcs every {spacing:g} m ({float(steps[w]):.3g} samples "
                f"along arc {int(sel[w])}: an ellipse almost flat on its focal segment)",
            )
        n = np.maximum(np.ceil(steps).astype(np.int64), 1)
        counts = n + 1
        arc = np.repeat(sel, counts)
        starts = np.cumsum(counts) - counts
        local = np.arange(int(counts.sum())) - np.repeat(starts, counts)
        phi = self.phi_lo[arc] + local * np.repeat(span / n, counts)
        return ArcSamples(points=self.points_at(phi, arc), arc=arc, phi=phi)

    def path_residual(self, points: ArrayLike, index: ArrayLike) -> FloatArray:
        """``|P - T| + |P - R| - path`` for points ``P`` said to lie on arcs ``index``, metres."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        i = np.broadcast_to(np.asarray(index, dtype=np.int64), (p.shape[0],))
        d = np.linalg.norm(p - self.tx_xy[i], axis=1) + np.linalg.norm(p - self.rx_xy[i], axis=1)
        return np.asarray(d - self.path[i])

    def angle_of(self, points: ArrayLike, index: ArrayLike) -> FloatArray:
        """Polar angle of points about the transmitters of arcs ``index``, in radians."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        i = np.broadcast_to(np.asarray(index, dtype=np.int64), (p.shape[0],))
        d = p - self.tx_xy[i]
        return np.asarray(np.arctan2(d[:, 1], d[:, 0]))

    # ------------------------------------------------------------------ shapely views
    def geometry(self, resolution: float = DEFAULT_GEOMETRY_RESOLUTION) -> NDArray[np.object_]:
        """Shapely ``LineString`` approximations of the arcs (cached per resolution).

        Parameters
        ----------
        resolution : float
            Largest distance between consecutive vertices, in metres.

        Returns
        -------
        numpy.ndarray of shapely.LineString, shape (M,)
        """
        key = ("geometry", float(resolution))
        if key not in self._cache:
            if len(self) == 0:
                self._cache[key] = np.empty(0, dtype=object)
            else:
                s = self.sample(resolution)
                self._cache[key] = shapely.linestrings(s.points, indices=s.arc)
        return np.asarray(self._cache[key])

    def tree(self, resolution: float = DEFAULT_GEOMETRY_RESOLUTION) -> shapely.STRtree:
        """An ``STRtree`` over :meth:`geometry` (cached per resolution)."""
        key = ("tree", float(resolution))
        if key not in self._cache:
            self._cache[key] = shapely.STRtree(self.geometry(resolution))
        return self._cache[key]

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of all arcs, in metres (NaN when empty)."""
        if len(self) == 0:
            return (math.nan, math.nan, math.nan, math.nan)
        p = self.sample(0.01).points
        lo, hi = p.min(axis=0), p.max(axis=0)
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


def effective_half_beamwidth(
    path: ArrayLike,
    half_beamwidth: float | FloatArray,
    receiver: Receiver | float = POLAROID_6500,
    absorption: float = 1.6,
) -> FloatArray:
    """Amplitude-dependent effective half beamwidth of a two-way echo, in radians.

    With a Gaussian one-way pattern ``exp(-theta**2 / theta0**2)`` and a
    perpendicular plane's amplitude ``s(L)`` (:func:`sonarmap.receiver.spreading`),
    a reflector ``theta`` off both axes is heard while
    ``exp(-2 theta**2 / theta0**2) s(L) >= receiver.required(L)``: the
    threshold of the receiver's gain step at that path, raised by the part
    of the envelope's rise the burst leaves (:meth:`Receiver.required
    <sonarmap.receiver.Receiver.required>`), the same detector that decides
    which echoes the simulator hears. The result is never below
    ``half_beamwidth`` (arcs keep at least the nominal beam).

    Parameters
    ----------
    path : array_like
        Acoustic paths, in metres (> 0).
    half_beamwidth : float or numpy.ndarray
        Nominal half beamwidth ``theta0``, in radians (one per path, or one for all).
    receiver : Receiver or float
        The detector; a number is the range, in metres, of the just-detected
        on-axis plane under one fixed threshold (:meth:`Receiver.fixed
        <sonarmap.receiver.Receiver.fixed>`, with ``absorption``). Default:
        the Polaroid 6500 (:data:`sonarmap.receiver.POLAROID_6500`).
    absorption : float
        dB per metre of path, for a numeric ``receiver`` only.

    Examples
    --------
    >>> import math
    >>> theta = effective_half_beamwidth([1.0, 2.0, 12.0], math.radians(12.5))
    >>> [round(math.degrees(v), 1) for v in theta]
    [18.1, 17.5, 12.5]
    >>> theta = effective_half_beamwidth([1.0, 2.0, 12.0], math.radians(12.5), 6.5)
    >>> [round(math.degrees(v), 1) for v in theta]
    [19.3, 17.5, 12.5]
    """
    rec = receiver if isinstance(receiver, Receiver) else Receiver.fixed(receiver, absorption)
    p = np.asarray(path, dtype=np.float64)
    ratio = np.maximum(spreading(p, rec.absorption) / rec.required(p), 1.0)
    theta = half_beamwidth * np.sqrt(np.log(ratio) / 2.0)
    return np.asarray(np.maximum(theta, half_beamwidth))


def _receiver_edges(
    t_xy: FloatArray,
    r_xy: FloatArray,
    path: FloatArray,
    psi_t: FloatArray,
    psi_r: FloatArray,
    half_beam: float | FloatArray,
) -> FloatArray:
    """Where R's beam edges ``psi_r -/+ half_beam`` meet the ellipse, as bearings from T.

    R's two beam-edge rays are intersected with the ellipse (polar form about R,
    whose axis points from R to T) and converted to bearings from T relative to
    ``psi_t``, wrapped to (-pi, pi]: a (2, n) array, row 0 the ``-half_beam``
    edge. The two edges are stacked, so each step is one numpy call for both.
    """
    n = path.shape[0]
    a = path / 2.0
    tx, ty, rx, ry = t_xy[:, 0], t_xy[:, 1], r_xy[:, 0], r_xy[:, 1]
    dx, dy = rx - tx, ry - ty
    f = np.sqrt(dx * dx + dy * dy) / 2.0
    b2 = (a - f) * (a + f)
    alpha_r = np.arctan2(-dy, -dx)  # axis direction seen from R: towards T
    half = np.broadcast_to(half_beam, (n,))
    chi = psi_r + np.concatenate((-half, half)).reshape(2, n)
    rho = b2 / (a - f * np.cos(chi - alpha_r))
    qx = rx + rho * np.cos(chi)
    qy = ry + rho * np.sin(chi)
    return wrap_angle(np.arctan2(qy - ty, qx - tx) - psi_t)


def _bistatic_interval(
    t_xy: FloatArray,
    r_xy: FloatArray,
    path: FloatArray,
    psi_t: FloatArray,
    psi_r: FloatArray,
    half_beam: float | FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Transmitter-angle interval of the ellipse part inside both beams.

    Returns ``(lo, hi)`` relative to ``psi_t`` (radians); empty where ``lo > hi``:
    the receiver's beam (:func:`_receiver_edges`) clipped to the transmitter's.
    """
    bounds = _receiver_edges(t_xy, r_xy, path, psi_t, psi_r, half_beam)
    return np.maximum(-half_beam, bounds[0]), np.minimum(half_beam, bounds[1])


def arcs_from_readings(
    readings: Readings,
    *,
    half_beamwidth: float | None = None,
    bistatic_span: Literal["both", "transmitter", "effective"] = "effective",
    receiver: Receiver = POLAROID_6500,
) -> ArcSet:
    """Turn readings into arcs: the ultrasonic arc map (paper section 2).

    Monostatic valid readings become circular arcs centred on the transducer,
    radius ``path / 2``, spanning ``heading +/- half_beamwidth``. Bistatic valid
    readings become elliptical arcs with foci at the transmitter and receiver
    and major axis ``path``, limited to the part inside both beams. Readings
    without a position (REP 117 ``+/-inf``, ``NaN``, out of limits), bistatic
    readings whose path does not exceed the focal distance and ellipses with no
    part in both beams give no arc; they are counted in :attr:`ArcSet.stats`.

    Parameters
    ----------
    readings : Readings
        The readings.
    half_beamwidth : float, optional
        Half-angle of the arcs, in radians; the transducer's nominal value by default.
    bistatic_span : {"effective", "both", "transmitter"}
        Which part of an ellipse is the arc. ``"effective"`` (default): inside
        both beams, each widened to the amplitude-dependent effective half
        beamwidth of the echo's path (:func:`effective_half_beamwidth`, never
        narrower than the nominal one): strong near echoes are heard farther
        off axis, as with the real Polaroid 6500, so an echo between adjacent
        Nomad sensors (22.5 degrees apart) at 1 m, which no part of the
        nominal common beam can explain, gets the arc it came from.
        ``"both"``: inside the nominal beams of the transmitter and of the
        receiver (those of adjacent Nomad sensors meet only beyond about 2 m).
        ``"transmitter"``: inside the transmitter's nominal beam only. The
        paper does not say which it drew; its curved-surface UAM has more arcs
        (350) than firings (305), so it kept elliptical arcs at about 1 m.
    receiver : Receiver
        ``"effective"`` only: the ranging module's detector, the one the
        effective beam is derived from (default: the Polaroid 6500 with its
        stepped gain, :data:`sonarmap.receiver.POLAROID_6500`, as simulated
        by the built-in replicas).

    Returns
    -------
    ArcSet
        One arc per usable reading, in reading order; ``source`` indexes ``readings``.
    """
    if half_beamwidth is None and readings.sensors.models is not None:
        hb: Any = readings.sensors.half_beamwidths[readings.tx]  # each transmitter's own
    else:
        hb = (
            readings.sensors.transducer.half_beamwidth if half_beamwidth is None else half_beamwidth
        )
        hb = float(hb)
        if not 0 < hb < math.pi / 2:
            raise ReadingsError(f"half_beamwidth must be in (0, pi/2), got {hb!r}")
    status = readings.status_counts()
    valid = readings.valid
    t_xy = readings.tx_pose[:, :2]
    r_xy = readings.rx_pose[:, :2]
    focal = np.linalg.norm(r_xy - t_xy, axis=1)
    bistatic = ~readings.monostatic
    with np.errstate(invalid="ignore"):
        degenerate = valid & bistatic & ~(readings.path > focal)
    cand = np.flatnonzero(valid & ~degenerate)
    psi_t = readings.tx_pose[cand, 2]
    psi_r = readings.rx_pose[cand, 2]
    hb_c = np.broadcast_to(np.asarray(hb, dtype=np.float64), readings.tx.shape)[cand]
    lo, hi = -hb_c.copy(), hb_c.copy()
    bi = bistatic[cand]
    if bistatic_span not in ("both", "transmitter", "effective"):
        raise ValueError(
            f"bistatic_span must be 'both', 'transmitter' or 'effective', got {bistatic_span!r}"
        )
    if bistatic_span != "transmitter" and np.any(bi):
        path_bi = readings.path[cand[bi]]
        half: FloatArray = hb_c[bi]  # each transmitter's own nominal half beamwidth
        if bistatic_span == "effective":
            half = effective_half_beamwidth(path_bi, half, receiver)
            lo[bi], hi[bi] = -half, half
        blo, bhi = _bistatic_interval(
            t_xy[cand[bi]], r_xy[cand[bi]], path_bi, psi_t[bi], psi_r[bi], half
        )
        lo[bi], hi[bi] = blo, bhi
    keep = lo <= hi
    sel = cand[keep]
    stats = ArcStats(
        readings=len(readings),
        arcs=int(sel.shape[0]),
        no_echo=status["no_echo"],
        too_close=status["too_close"],
        invalid=status["invalid"],
        out_of_limits=status["out_of_limits"],
        degenerate=int(degenerate.sum()),
        no_common_beam=int((~keep).sum()),
    )
    return ArcSet(
        kind=bistatic[sel].astype(np.int8),
        tx_xy=t_xy[sel],
        rx_xy=r_xy[sel],
        path=readings.path[sel],
        phi_lo=wrap_angle(psi_t[keep] + lo[keep]),
        phi_hi=wrap_angle(psi_t[keep] + lo[keep]) + (hi[keep] - lo[keep]),
        tx_heading=psi_t[keep],
        rx_heading=psi_r[keep],
        tx=readings.tx[sel],
        rx=readings.rx[sel],
        source=sel,
        stats=stats,
    )
