"""Stage 2b of the pipeline: where arcs cross, as a table and as a graph.

The ATM method (paper section 3.6) and TBF work on the intersections of the
arcs of an ultrasonic arc map. This module finds them exactly, from the
analytic form of :class:`~sonarmap.arcs.ArcSet`:

1. :func:`candidate_pairs` asks the spatial index (an ``STRtree`` over the
   arcs' ``LineString`` approximations) which pairs of arcs touch. It never
   looks at all pairs.
2. :func:`arc_intersections` intersects each candidate pair analytically:
   two circular arcs in closed form; any pair with an elliptical arc by
   bracketed root finding on the other arc's focal equation (below). The
   result is an :class:`IntersectionTable`, one row per intersection point.
3. :func:`intersection_graph` turns the table into a ``networkx.Graph`` whose
   nodes are arc indices and whose edges are the crossing pairs.

Every intersection point ``P`` satisfies ``|P - T| + |P - R| = L`` for both
arcs to within ``tol`` (by default 0.1 mm; in practice to about 1e-12 m for
transversal crossings) and lies inside both arcs' angular intervals. The
*transversal angle* of an intersection is the angle between the two arcs'
tangent lines at ``P``, in ``[0, pi/2]`` (paper section 4.3, Choset et al.
2003).

Numeric method (pairs with an ellipse)
--------------------------------------
One arc ``u`` (the shorter) is parametrised by its polar angle ``phi``; the
other arc ``v`` is written implicitly, ``F_v(P) = |P - T_v| + |P - R_v| - L_v``.
The intersections are the roots of ``g(phi) = F_v(P_u(phi))``, a smooth
function of one variable whose derivative is
``g'(phi) = (e_T + e_R) . dP_u/dphi`` with ``e_T``, ``e_R`` the unit vectors from
``v``'s foci. (This is Newton's method on ``P_u(phi_u) = P_v(phi_v)`` with
``phi_v`` eliminated, which needs no seeds and cannot converge to a point off
either curve.) ``g`` and ``g'`` are sampled along ``u`` at most 2 cm and 0.1 rad
apart; every sample interval in which ``g'`` changes sign is split at the
extremum of ``g`` (bisection on ``g'``), so ``g`` is monotone between
consecutive break points. Each sign change of ``g`` between break points
brackets exactly one root, refined by safeguarded Newton iterations to
``|g| < 1e-12`` m; near-tangent crossings, however close their two points, are
found this way. An extremum with ``|g| <= tol / 2`` and no root on either side
(up to the neighbouring extremum or the arc's end) is a tangential contact and
gives one point. Roots outside ``v``'s interval are dropped and points of one
pair closer than ``3 tol`` are merged. A point's residual on ``v`` is ``|g|`` and
on ``u`` zero up to rounding. Everything is vectorised over pairs and samples;
pairs are processed in chunks of 2**18 samples to bound memory.

Limits
------
* Coincident arcs (the same curve: equal foci, in either order, and equal
  path, to within ``tol`` in total) meet along a whole stretch, not in points;
  such pairs are skipped and give no row. This happens when a reading is
  repeated from the same pose.
* A tangential contact is reported only where the curves come within
  ``tol / 2`` (as path residual; a gap of ``tol / 4`` between two circles); a
  near-tangent pair that misses by more has no intersection, and one that
  crosses gives its two points (one if they are closer than ``3 tol``).
  Crossings at an arc's end point are kept (1e-12 rad slack).
* The numeric method assumes ``g`` has at most one extremum in each sample
  interval. Two conics violate that only where they osculate over a stretch
  (almost coincident curves); there two close roots may be missed.
* :func:`candidate_pairs` is exact for the polyline approximations, whose
  chords sag inside the curve by up to ``resolution**2 / (8 rho)`` (1e-5 m at
  5 mm and 0.3 m). Curves that cross while their polylines do not are missed:
  in tests with radii of 0.3-3 m this happened only below 0.6 degrees, or
  within about ``sag / sin(angle)`` of an arc's end (3 of 104,000 crossings in
  ``benchmarks/bench_graph.py``). Pass ``pairs`` yourself to
  :func:`arc_intersections` to search other pairs.
"""

from __future__ import annotations

import gc
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import networkx as nx
import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from sonarmap._arrays import frozen
from sonarmap.arcs import DEFAULT_GEOMETRY_RESOLUTION, ArcSet
from sonarmap.budget import check_memory
from sonarmap.readings import wrap_angle

__all__ = [
    "ArcGraph",
    "ArcIntersections",
    "IntersectionTable",
    "arc_intersections",
    "candidate_pairs",
    "intersection_graph",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: Largest spacing of the samples of ``g`` along the parametrised arc, in metres.
_SAMPLE_SPACING = 0.02
#: Largest angular step of those samples, in radians.
_SAMPLE_ANGLE = 0.1
#: Fewest sample intervals per arc pair.
_MIN_INTERVALS = 4
#: Root refinement stops when ``|g|`` falls below this, in metres.
_ROOT_TOL = 1e-12
_NEWTON_ITERATIONS = 60
#: Samples per chunk of the numeric method (bounds its temporaries to ~100 MiB).
_CHUNK_SAMPLES = 1 << 18
#: Bytes of temporaries per sample (``_CHUNK_SAMPLES`` of them take ~100 MiB).
_BYTES_PER_SAMPLE = 400
_EXTREMUM_BISECTIONS = 40
_TWO_PI = 2.0 * math.pi


def _frozen(a: ArrayLike, dtype: Any, shape: tuple[int, ...], name: str) -> NDArray[Any]:
    return frozen(a, dtype=dtype, shape=shape, name=name, owner="IntersectionTable")


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class ArcIntersections:
    """The intersections on one arc, seen from that arc (:meth:`IntersectionTable.for_arc`).

    Attributes
    ----------
    arc : int
        The arc.
    other : numpy.ndarray of int64, shape (K,)
        The arc it crosses at each point.
    points : numpy.ndarray, shape (K, 2)
        Intersection points, in metres.
    angles : numpy.ndarray, shape (K,)
        Transversal angles, in radians, in ``[0, pi/2]``.
    phi : numpy.ndarray, shape (K,)
        Position of each point along ``arc``: its polar angle about the arc's
        transmitter, in radians, within ``[phi_lo, phi_hi]``; sorted ascending.
    phi_other : numpy.ndarray, shape (K,)
        The same along ``other``.
    """

    arc: int
    other: IntArray
    points: FloatArray
    angles: FloatArray
    phi: FloatArray
    phi_other: FloatArray

    def __len__(self) -> int:
        return int(self.other.shape[0])


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class IntersectionTable:
    """Arc intersection points, one row per point (a pair of arcs may cross twice).

    Attributes
    ----------
    i, j : numpy.ndarray of int64, shape (P,)
        The two arcs, ``i < j``.
    points : numpy.ndarray, shape (P, 2)
        Intersection points, in metres.
    angles : numpy.ndarray, shape (P,)
        Transversal angle: the angle between the two arcs' tangent lines at the
        point, in radians, in ``[0, pi/2]``.
    phi_i, phi_j : numpy.ndarray, shape (P,)
        Polar angle of the point about arc ``i``'s (``j``'s) transmitter, in
        radians: the position along the arc. Not wrapped: the value lies in the
        arc's ``[phi_lo, phi_hi]``, so it grows along the arc even across
        ``pi`` and ``arcs.points_at(phi_i, i)`` gives the point back.

    Notes
    -----
    :func:`arc_intersections` sorts the rows by ``(i, j, phi_i)``.
    """

    i: IntArray
    j: IntArray
    points: FloatArray
    angles: FloatArray
    phi_i: FloatArray
    phi_j: FloatArray

    def __post_init__(self) -> None:
        n = np.asarray(self.i).reshape(-1).shape[0]
        object.__setattr__(self, "i", _frozen(self.i, np.int64, (n,), "i"))
        object.__setattr__(self, "j", _frozen(self.j, np.int64, (n,), "j"))
        object.__setattr__(self, "points", _frozen(self.points, np.float64, (n, 2), "points"))
        for name in ("angles", "phi_i", "phi_j"):
            object.__setattr__(self, name, _frozen(getattr(self, name), np.float64, (n,), name))
        if np.any(self.i >= self.j):
            raise ValueError("IntersectionTable needs i < j in every row")

    @classmethod
    def empty(cls) -> IntersectionTable:
        """A table with no rows."""
        n, z = np.zeros(0, dtype=np.int64), np.zeros(0)
        return cls(i=n, j=n, points=np.zeros((0, 2)), angles=z, phi_i=z, phi_j=z)

    def __len__(self) -> int:
        return int(self.i.shape[0])

    def take(self, index: ArrayLike) -> IntersectionTable:
        """A subset of the rows (integer index or boolean mask), as a new table.

        Examples
        --------
        Keep only the transversal intersections (at least 13 degrees):

        >>> import numpy as np
        >>> from sonarmap.arcs import ArcSet
        >>> arcs = ArcSet.from_arrays(tx_xy=[[0, 0], [1, 0]], path=[2, 2],
        ...                           phi_lo=[0, np.pi / 2], phi_hi=[np.pi / 2, np.pi])
        >>> table = arc_intersections(arcs)
        >>> len(table), len(table.take(table.angles >= np.deg2rad(13)))
        (1, 1)
        """
        idx = np.asarray(index)
        return IntersectionTable(
            i=self.i[idx],
            j=self.j[idx],
            points=self.points[idx],
            angles=self.angles[idx],
            phi_i=self.phi_i[idx],
            phi_j=self.phi_j[idx],
        )

    def for_arc(self, k: int) -> ArcIntersections:
        """The intersections on arc ``k``, with positions along ``k``, sorted by position.

        Parameters
        ----------
        k : int
            Arc index.

        Returns
        -------
        ArcIntersections
        """
        first = self.i == k
        second = self.j == k
        sel = np.flatnonzero(first | second)
        is_i = first[sel]
        phi = np.where(is_i, self.phi_i[sel], self.phi_j[sel])
        order = np.argsort(phi, kind="stable")
        sel, is_i = sel[order], is_i[order]
        return ArcIntersections(
            arc=int(k),
            other=np.where(is_i, self.j[sel], self.i[sel]),
            points=self.points[sel],
            angles=self.angles[sel],
            phi=np.where(is_i, self.phi_i[sel], self.phi_j[sel]),
            phi_other=np.where(is_i, self.phi_j[sel], self.phi_i[sel]),
        )


# ---------------------------------------------------------------------- candidate pairs
def candidate_pairs(arcs: ArcSet, *, resolution: float = DEFAULT_GEOMETRY_RESOLUTION) -> IntArray:
    """Pairs of arcs whose ``LineString`` approximations intersect.

    One bulk ``STRtree`` query over :meth:`ArcSet.geometry` finds the pairs whose
    bounding boxes overlap; a vectorised, prepared ``shapely.intersects`` keeps
    those whose polylines really touch. The result equals
    ``arcs.tree(resolution).query(arcs.geometry(resolution), predicate="intersects")``
    restricted to ``i < j``, but tests each pair once instead of twice.

    Parameters
    ----------
    arcs : ArcSet
        The arcs.
    resolution : float, optional
        Vertex spacing of the polylines, in metres (see :meth:`ArcSet.geometry`).

    Returns
    -------
    numpy.ndarray of int64, shape (P, 2)
        Pairs ``(i, j)`` with ``i < j``, sorted lexicographically.

    Examples
    --------
    >>> from sonarmap.arcs import ArcSet
    >>> arcs = ArcSet.from_arrays(tx_xy=[[0, 0], [1, 0], [9, 9]], path=[2, 2, 2],
    ...                           phi_lo=[0, 1.5, 0], phi_hi=[1.5, 3.1, 1])
    >>> candidate_pairs(arcs).tolist()
    [[0, 1]]
    """
    if len(arcs) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    geoms = arcs.geometry(resolution)
    q = arcs.tree(resolution).query(geoms)
    keep = q[0] < q[1]
    i, j = q[0][keep].astype(np.int64), q[1][keep].astype(np.int64)
    fresh = ~shapely.is_prepared(geoms)
    shapely.prepare(geoms[fresh])
    try:
        hit = shapely.intersects(geoms[i], geoms[j])
    finally:
        shapely.destroy_prepared(geoms[fresh])
    pairs = np.column_stack([i[hit], j[hit]])
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return np.asarray(pairs[order], dtype=np.int64)


# ---------------------------------------------------------------------- helpers
def _normalise_pairs(arcs: ArcSet, pairs: ArrayLike) -> IntArray:
    p = np.asarray(pairs)
    if p.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if p.ndim != 2 or p.shape[1] != 2 or not np.issubdtype(p.dtype, np.integer):
        raise ValueError(f"pairs must be an integer array of shape (P, 2), got {p.dtype} {p.shape}")
    p = p.astype(np.int64)
    if p.min() < 0 or p.max() >= len(arcs):
        raise ValueError(f"pairs must index arcs in [0, {len(arcs)}), got {p.min()}..{p.max()}")
    if np.any(p[:, 0] == p[:, 1]):
        raise ValueError("pairs must not pair an arc with itself")
    return np.unique(np.sort(p, axis=1), axis=0)


def _coincident(arcs: ArcSet, i: IntArray, j: IntArray, tol: float) -> BoolArray:
    """Pairs on the same curve: equal foci (in either order) and path, within ``tol`` in total."""
    t_i, r_i, t_j, r_j = arcs.tx_xy[i], arcs.rx_xy[i], arcs.tx_xy[j], arcs.rx_xy[j]
    dl = np.abs(arcs.path[i] - arcs.path[j])
    same = np.linalg.norm(t_i - t_j, axis=1) + np.linalg.norm(r_i - r_j, axis=1)
    swapped = np.linalg.norm(t_i - r_j, axis=1) + np.linalg.norm(r_i - t_j, axis=1)
    return np.asarray(np.minimum(same, swapped) + dl <= tol)


def _unwrap(arcs: ArcSet, phi: FloatArray, index: IntArray) -> FloatArray:
    """Polar angles re-expressed in ``[phi_lo, phi_lo + 2 pi)`` of their arcs."""
    lo = arcs.phi_lo[index]
    rel = wrap_angle(phi - lo)
    rel = np.where(rel < -1e-12, rel + _TWO_PI, np.maximum(rel, 0.0))
    return np.asarray(lo + rel)


def _inside(arcs: ArcSet, phi: FloatArray, index: IntArray) -> BoolArray:
    return np.asarray(arcs.contains_angle(phi, index))


class _Pairs:
    """Per-pair parameters of the numeric method, as 1-D component arrays.

    ``u`` is the parametrised arc, ``v`` the implicit one. Gathering 1-D arrays
    per sample is several times faster than gathering rows of (M, 2) arrays.
    """

    def __init__(self, arcs: ArcSet, u: IntArray, v: IntArray) -> None:
        a, f = arcs.semi_major.take(u), arcs.focal_half.take(u)
        alpha = arcs.axis_angle.take(u)
        self.ux, self.uy = arcs.tx_xy[:, 0].take(u), arcs.tx_xy[:, 1].take(u)
        self.b2 = (a - f) * (a + f)
        self.a = a
        self.fc, self.fs = f * np.cos(alpha), f * np.sin(alpha)
        self.tx, self.ty = arcs.tx_xy[:, 0].take(v), arcs.tx_xy[:, 1].take(v)
        self.rx, self.ry = arcs.rx_xy[:, 0].take(v), arcs.rx_xy[:, 1].take(v)
        self.path = arcs.path.take(v)

    def g(
        self, phi: FloatArray, k: IntArray, *, derivative: bool = True
    ) -> tuple[FloatArray, FloatArray]:
        """``g(phi) = F_v(P_u(phi))`` and ``g'(phi)`` for pairs ``k``, metres (per radian)."""
        c, s = np.cos(phi), np.sin(phi)
        fc, fs, b2 = self.fc[k], self.fs[k], self.b2[k]
        # f cos(phi - alpha) and f sin(phi - alpha)
        fcos = fc * c + fs * s
        rho = b2 / (self.a[k] - fcos)
        px = self.ux[k] + rho * c
        py = self.uy[k] + rho * s
        dtx, dty = px - self.tx[k], py - self.ty[k]
        drx, dry = px - self.rx[k], py - self.ry[k]
        nt = np.maximum(np.sqrt(dtx * dtx + dty * dty), 1e-300)
        nr = np.maximum(np.sqrt(drx * drx + dry * dry), 1e-300)
        value = nt + nr - self.path[k]
        if not derivative:
            return value, value
        drho = -(rho * rho) * (fc * s - fs * c) / b2
        dpx = drho * c - rho * s
        dpy = drho * s + rho * c
        gx = dtx / nt + drx / nr
        gy = dty / nt + dry / nr
        return value, gx * dpx + gy * dpy


def _speed_bound(arcs: ArcSet, index: IntArray) -> FloatArray:
    """Upper bound of ``|dP/dphi|`` on arcs ``index``, in metres per radian."""
    a, f = arcs.semi_major[index], arcs.focal_half[index]
    b2 = (a - f) * (a + f)
    rho = a + f
    return np.asarray(rho * np.sqrt(1.0 + (rho * f / b2) ** 2))


# ---------------------------------------------------------------------- closed form
def _circle_circle(
    arcs: ArcSet, i: IntArray, j: IntArray, tol: float
) -> tuple[IntArray, FloatArray]:
    """Closed-form intersections of circular arcs ``i`` and ``j``.

    Crossing circles give ``C1 + a u +/- h u_perp`` (see :func:`arc_intersections`).
    Circles that miss by a gap of at most ``tol / 4`` (the numeric method's
    ``|g| <= tol / 2``, as ``g`` is twice the distance for a circle) touch: the
    point is the midpoint of the closest points, off each circle by half the
    gap. Returns the pair number (into ``i``) and the candidate points; the
    caller keeps those inside both intervals.
    """
    c1, c2 = arcs.tx_xy[i], arcs.tx_xy[j]
    r1, r2 = arcs.path[i] / 2.0, arcs.path[j] / 2.0
    dv = c2 - c1
    d = np.hypot(dv[:, 0], dv[:, 1])
    gap = np.maximum(d - (r1 + r2), np.abs(r1 - r2) - d)
    ok = (d > 0) & (gap <= tol / 4.0)
    n = np.flatnonzero(ok)
    d, r1, r2, dv, c1, c2, gap = d[n], r1[n], r2[n], dv[n], c1[n], c2[n], gap[n]
    u = dv / d[:, None]
    perp = np.column_stack([-u[:, 1], u[:, 0]])
    crossing = gap <= 0
    # Crossing: the chord through the two points is at distance a from C1.
    a = np.where(crossing, (r1 * r1 - r2 * r2 + d * d) / (2.0 * d), 0.0)
    h = np.where(crossing, np.sqrt(np.maximum(r1 * r1 - a * a, 0.0)), 0.0)
    # Touching: closest points C1 + s1 r1 u and C2 + s2 r2 u.
    s1 = np.where(d > r1 + r2, 1.0, np.where(r2 > r1, -1.0, 1.0))
    s2 = np.where(d > r1 + r2, -1.0, np.where(r2 > r1, -1.0, 1.0))
    touch = 0.5 * (c1 + (s1 * r1)[:, None] * u + c2 + (s2 * r2)[:, None] * u)
    base = np.where(crossing[:, None], c1 + a[:, None] * u, touch)
    pts = np.concatenate([base + h[:, None] * perp, base - h[:, None] * perp])
    pair = np.concatenate([n, n])
    single = np.concatenate([np.zeros(n.shape[0], dtype=bool), ~crossing])
    return pair[~single], pts[~single]


# ---------------------------------------------------------------------- numeric method
def _refine_roots(
    geom: _Pairs, lo: FloatArray, hi: FloatArray, g_lo: FloatArray, g_hi: FloatArray, k: IntArray
) -> FloatArray:
    """Roots of ``g`` in brackets ``[lo, hi]`` where ``g(lo)`` and ``g(hi)`` differ in sign.

    Newton steps from the secant point, replaced by bisection whenever a step
    would leave the bracket, which shrinks around the root at every iteration.
    """
    lo, hi = lo.copy(), hi.copy()
    neg_lo = g_lo < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        x = lo - g_lo * (hi - lo) / (g_hi - g_lo)
    x = np.where(np.isfinite(x) & (x > lo) & (x < hi), x, (lo + hi) / 2.0)
    active = np.arange(x.shape[0])
    for _ in range(_NEWTON_ITERATIONS):
        if active.size == 0:
            break
        xa = x[active]
        val, der = geom.g(xa, k[active])
        same = (val < 0) == neg_lo[active]
        la = np.where(same, xa, lo[active])
        ha = np.where(same, hi[active], xa)
        lo[active], hi[active] = la, ha
        with np.errstate(divide="ignore", invalid="ignore"):
            step = xa - val / der
        bad = ~np.isfinite(step) | (step <= la) | (step >= ha)
        x[active] = np.where(bad, (la + ha) / 2.0, step)
        done = (np.abs(val) < _ROOT_TOL) | (ha - la <= 4.0 * np.spacing(np.abs(ha)))
        x[active[done]] = xa[done]
        active = active[~done]
    return x


def _extrema(
    geom: _Pairs, lo: FloatArray, hi: FloatArray, d_lo: FloatArray, k: IntArray
) -> FloatArray:
    """Zeros of ``g'`` in ``[lo, hi]`` where ``g'`` changes sign, by bisection.

    ``_EXTREMUM_BISECTIONS`` halvings of a sample interval (at most 0.1 rad)
    put the extremum within 1e-13 rad, so ``g`` there is at its extreme value
    to rounding.
    """
    lo, hi = lo.copy(), hi.copy()
    pos_lo = d_lo >= 0
    for _ in range(_EXTREMUM_BISECTIONS):
        mid = (lo + hi) / 2.0
        _, der = geom.g(mid, k)
        same = (der >= 0) == pos_lo
        lo = np.where(same, mid, lo)
        hi = np.where(same, hi, mid)
    return np.asarray((lo + hi) / 2.0)


def _numeric(
    arcs: ArcSet, i: IntArray, j: IntArray, tol: float
) -> tuple[IntArray, FloatArray, IntArray]:
    """Intersections of arc pairs by root finding on the focal equation (module docstring).

    Returns, per point: the pair number (into ``i``), its polar angle about the
    parametrised arc and that arc's index. Pairs are processed in chunks of
    about ``_CHUNK_SAMPLES`` samples to bound the memory of the temporaries.
    """
    span = arcs.phi_hi - arcs.phi_lo
    length_i = span[i] * _speed_bound(arcs, i)
    length_j = span[j] * _speed_bound(arcs, j)
    swap = length_j < length_i
    u = np.where(swap, j, i)
    v = np.where(swap, i, j)
    length = np.minimum(length_i, length_j)
    steps = np.maximum(length / _SAMPLE_SPACING, span[u] / _SAMPLE_ANGLE)
    if steps.size:
        w = int(np.argmax(steps))  # NaN included: argmax finds the first NaN
        if not steps[w] <= _CHUNK_SAMPLES:  # a pair is never split: its samples are one chunk
            check_memory(
                (float(steps[w]) + 1.0) * _BYTES_PER_SAMPLE,
                f"the intersections of arcs {int(u[w])} and {int(v[w])} "
                f"({float(steps[w]):.3g} samples along arc {int(u[w])}: an ellipse almost flat "
                "on its focal segment)",
            )
    n_int = np.maximum(np.ceil(steps).astype(np.int64), _MIN_INTERVALS)
    chunk = np.cumsum(n_int + 1) // _CHUNK_SAMPLES
    cuts = (np.flatnonzero(np.diff(chunk)) + 1).tolist()
    pairs, phis = [np.zeros(0, dtype=np.int64)], [np.zeros(0)]
    for s, e in zip([0, *cuts], [*cuts, u.shape[0]]):
        pair, phi = _numeric_chunk(arcs, u[s:e], v[s:e], n_int[s:e], tol)
        pairs.append(pair + s)
        phis.append(phi)
    pair = np.concatenate(pairs)
    return pair, np.concatenate(phis), u[pair]


def _numeric_chunk(
    arcs: ArcSet, u: IntArray, v: IntArray, n_int: IntArray, tol: float
) -> tuple[IntArray, FloatArray]:
    """:func:`_numeric` on one chunk: pair numbers (into ``u``) and angles along ``u``."""
    span = arcs.phi_hi - arcs.phi_lo
    geom = _Pairs(arcs, u, v)
    counts = n_int + 1
    pid = np.repeat(np.arange(u.shape[0]), counts)
    starts = np.cumsum(counts) - counts
    local = np.arange(pid.shape[0]) - np.repeat(starts, counts)
    phi = arcs.phi_lo[u][pid] + local * (span[u] / n_int)[pid]
    g, gd = geom.g(phi, pid)

    # Split every sample interval in which g' changes sign at g's extremum.
    same_pair = pid[1:] == pid[:-1]
    turn = np.flatnonzero(same_pair & ((gd[1:] >= 0) != (gd[:-1] >= 0)))
    phi_x = _extrema(geom, phi[turn], phi[turn + 1], gd[turn], pid[turn])
    g_x, _ = geom.g(phi_x, pid[turn], derivative=False)

    # Break points in order along each pair: sample k -> key 2k, extremum after k -> 2k + 1.
    key = np.concatenate([2 * np.arange(phi.shape[0]), 2 * turn + 1])
    order = np.argsort(key, kind="stable")
    b_phi = np.concatenate([phi, phi_x])[order]
    b_g = np.concatenate([g, g_x])[order]
    b_pid = np.concatenate([pid, pid[turn]])[order]

    # Roots: sign changes of g between consecutive break points of one pair.
    neg = b_g < 0
    cross = np.flatnonzero((b_pid[1:] == b_pid[:-1]) & (neg[1:] != neg[:-1]))
    rp = b_pid[cross]
    root = _refine_roots(geom, b_phi[cross], b_phi[cross + 1], b_g[cross], b_g[cross + 1], rp)

    # Tangential contacts: an extremum within tol / 2 with no root on either side. g is
    # monotone from the extremum to the neighbouring extremum (or the end of the arc), so
    # there is no root on a side exactly when g has the same sign at its far end.
    nb = b_phi.shape[0]
    b_ext = np.zeros(nb, dtype=bool)
    b_ext[order >= phi.shape[0]] = True
    first = np.ones(nb, dtype=bool)
    first[1:] = b_pid[1:] != b_pid[:-1]
    last = np.ones(nb, dtype=bool)
    last[:-1] = first[1:]
    pos = np.arange(nb)
    prev_anchor = np.maximum.accumulate(np.where(b_ext | first, pos, 0))
    next_anchor = np.minimum.accumulate(np.where(b_ext | last, pos, nb - 1)[::-1])[::-1]
    where = np.flatnonzero(b_ext)  # break-point positions of the extrema, in key order
    left = np.where(first[where], where, prev_anchor[np.maximum(where - 1, 0)])
    right = np.where(last[where], where, next_anchor[np.minimum(where + 1, nb - 1)])
    touch_b = (
        (np.abs(b_g[where]) <= tol / 2.0) & (neg[left] == neg[where]) & (neg[right] == neg[where])
    )
    touch_pair = b_pid[where][touch_b]
    touch_phi = b_phi[where][touch_b]

    pair = np.concatenate([rp, touch_pair])
    return pair, np.concatenate([root, touch_phi])


# ---------------------------------------------------------------------- public
def arc_intersections(
    arcs: ArcSet, pairs: ArrayLike | None = None, *, tol: float = 1e-4
) -> IntersectionTable:
    """All intersection points of arcs, with their transversal angles.

    Parameters
    ----------
    arcs : ArcSet
        The arcs.
    pairs : array_like of int, shape (P, 2), optional
        Pairs of arcs to intersect (either order; duplicates are ignored).
        Default: :func:`candidate_pairs` at the default resolution.
    tol : float, optional
        Accuracy, in metres (default 0.1 mm): every point lies on both arcs to
        within ``tol`` of path residual. Also the scale of the tangency
        threshold (``tol / 2``), of duplicate merging (``3 tol``) and of the
        coincidence test (see the module docstring).

    Returns
    -------
    IntersectionTable
        One row per point, sorted by ``(i, j, phi_i)``.

    Notes
    -----
    Circle-circle pairs use the closed form: with centres ``C1``, ``C2`` at
    distance ``d`` and radii ``r1``, ``r2``, ``a = (r1**2 - r2**2 + d**2) / (2 d)``
    and ``h = sqrt(r1**2 - a**2)``; the points are ``C1 + a u +/- h u_perp``, with
    ``u`` the unit vector from ``C1`` to ``C2``. Pairs with an ellipse use the
    numeric method of the module docstring. Either way, only points inside both
    arcs' angular intervals are kept, and coincident arcs are skipped.

    Examples
    --------
    Two quarter circles of radius 1 about (0, 0) and (1, 0) cross at
    ``(1/2, sqrt(3)/2)`` at 60 degrees:

    >>> import numpy as np
    >>> from sonarmap.arcs import ArcSet
    >>> arcs = ArcSet.from_arrays(tx_xy=[[0, 0], [1, 0]], path=[2, 2],
    ...                           phi_lo=[0, np.pi / 2], phi_hi=[np.pi / 2, np.pi])
    >>> table = arc_intersections(arcs)
    >>> table.points.round(4).tolist(), np.rad2deg(table.angles).round(6).tolist()
    ([[0.5, 0.866]], [60.0])
    """
    if not (math.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be a positive number of metres, got {tol!r}")
    p = candidate_pairs(arcs) if pairs is None else _normalise_pairs(arcs, pairs)
    return _intersect(arcs, p, tol)


def _intersect(
    arcs: ArcSet, p: IntArray, tol: float, *, closed_form: bool = True
) -> IntersectionTable:
    """:func:`arc_intersections` of normalised pairs; ``closed_form=False`` (for tests)
    sends circle-circle pairs through the numeric method too."""
    # Index gathers on 1-D columns (``take``) throughout: in numpy 2.4 they are many times
    # faster than row fancy indexing or boolean masks of (P, 2) arrays, and give the same.
    fine = np.flatnonzero(~_coincident(arcs, p[:, 0], p[:, 1], tol))
    p0, p1 = p[:, 0].take(fine), p[:, 1].take(fine)
    if p0.shape[0] == 0:
        return IntersectionTable.empty()
    circles = (arcs.kind.take(p0) == 0) & (arcs.kind.take(p1) == 0) & closed_form
    cc = np.flatnonzero(circles)
    nm = np.flatnonzero(~circles)

    cc_pair, cc_pts = _circle_circle(arcs, p0.take(cc), p1.take(cc), tol)
    nm_pair, nm_phi, nm_u = _numeric(arcs, p0.take(nm), p1.take(nm), tol)
    nm_pts = arcs.points_at(nm_phi, nm_u)
    pair = np.concatenate([cc[cc_pair], nm[nm_pair]])
    pts = np.concatenate([cc_pts, nm_pts])
    i, j = p0.take(pair), p1.take(pair)
    phi_i = _unwrap(arcs, arcs.angle_of(pts, i), i)
    phi_j = _unwrap(arcs, arcs.angle_of(pts, j), j)
    # The parametrised arc of the numeric method knows its angle exactly.
    n_cc = cc_pair.shape[0]
    on_i = np.zeros(pts.shape[0], dtype=bool)
    on_j = np.zeros(pts.shape[0], dtype=bool)
    on_i[n_cc:] = nm_u == i[n_cc:]
    on_j[n_cc:] = ~on_i[n_cc:]
    phi_i = np.where(on_i, np.concatenate([np.zeros(n_cc), nm_phi]), phi_i)
    phi_j = np.where(on_j, np.concatenate([np.zeros(n_cc), nm_phi]), phi_j)

    keep = np.flatnonzero(_inside(arcs, phi_i, i) & _inside(arcs, phi_j, j))
    pair, pts, i, j = pair.take(keep), pts.take(keep, axis=0), i.take(keep), j.take(keep)
    phi_i = np.clip(phi_i.take(keep), arcs.phi_lo.take(i), arcs.phi_hi.take(i))
    phi_j = np.clip(phi_j.take(keep), arcs.phi_lo.take(j), arcs.phi_hi.take(j))

    # Sort along each pair and merge points closer than 3 tol (keep the first).
    # Pairs are sorted, so this also sorts the rows by (i, j, phi_i).
    order = np.lexsort((phi_i, pair))
    pair, pts = pair.take(order), pts.take(order, axis=0)
    first = np.ones(pair.shape[0], dtype=bool)
    near = np.linalg.norm(np.diff(pts, axis=0), axis=1) < 3.0 * tol
    first[1:] = (pair[1:] != pair[:-1]) | ~near
    keep = np.flatnonzero(first)
    sel = order.take(keep)
    i, j, pts = i.take(sel), j.take(sel), pts.take(keep, axis=0)
    phi_i, phi_j = phi_i.take(sel), phi_j.take(sel)

    t_i = arcs.tangents_at(phi_i, i)
    t_j = arcs.tangents_at(phi_j, j)
    cross = np.abs(t_i[:, 0] * t_j[:, 1] - t_i[:, 1] * t_j[:, 0])
    dot = np.abs(np.einsum("ij,ij->i", t_i, t_j))
    angles = np.arctan2(cross, dot)
    return IntersectionTable(i=i, j=j, points=pts, angles=angles, phi_i=phi_i, phi_j=phi_j)


def intersection_graph(
    arcs: ArcSet, *, table: IntersectionTable | None = None, min_angle: float = 0.0
) -> nx.Graph:
    """The arc intersection graph: arcs as nodes, crossing pairs as edges.

    Parameters
    ----------
    arcs : ArcSet
        The arcs.
    table : IntersectionTable, optional
        Precomputed intersections; :func:`arc_intersections` of ``arcs`` by default.
    min_angle : float, optional
        Smallest transversal angle an intersection needs to count, in radians
        (the paper's ``theta_t``; default 0, every intersection).

    Returns
    -------
    networkx.Graph
        Nodes ``0 .. len(arcs) - 1`` (every arc, isolated ones included). One
        edge per pair with at least one intersection at ``>= min_angle``, with
        attributes (over those intersections only, ordered along arc ``i``):

        * ``points``: numpy.ndarray, shape (k, 2), metres;
        * ``angles``: numpy.ndarray, shape (k,), transversal angles in radians;
        * ``phi``: dict ``{i: (k,), j: (k,)}``, the positions along each arc
          (polar angles about its transmitter, in ``[phi_lo, phi_hi]``).

        ``G.graph["min_angle"]`` records ``min_angle``.

    Examples
    --------
    >>> import numpy as np
    >>> from sonarmap.arcs import ArcSet
    >>> arcs = ArcSet.from_arrays(tx_xy=[[0, 0], [1, 0], [9, 9]], path=[2, 2, 2],
    ...                           phi_lo=[0, np.pi / 2, 0], phi_hi=[np.pi / 2, np.pi, 1])
    >>> g = intersection_graph(arcs, min_angle=np.deg2rad(13))
    >>> sorted(g.nodes), list(g.edges), g.edges[0, 1]["points"].round(3).tolist()
    ([0, 1, 2], [(0, 1)], [[0.5, 0.866]])
    """
    if not math.isfinite(min_angle):
        raise ValueError(f"min_angle must be a finite angle in radians, got {min_angle!r}")
    t = arc_intersections(arcs) if table is None else table
    m = len(arcs)
    if len(t) and int(t.j.max()) >= m:
        raise ValueError(f"table refers to arc {int(t.j.max())} but there are only {m} arcs")
    sel = np.flatnonzero(t.angles >= min_angle)
    sel = sel[np.lexsort((t.phi_i[sel], t.j[sel], t.i[sel]))]
    i, j = t.i[sel], t.j[sel]
    points, angles, phi_i, phi_j = t.points[sel], t.angles[sel], t.phi_i[sel], t.phi_j[sel]
    new = np.ones(sel.shape[0], dtype=bool)
    new[1:] = (i[1:] != i[:-1]) | (j[1:] != j[:-1])
    starts = np.flatnonzero(new)
    ends = np.append(starts[1:], sel.shape[0])

    def edges() -> Iterator[tuple[int, int, dict[str, Any]]]:
        for s, e, a, b in zip(
            starts.tolist(), ends.tolist(), i[starts].tolist(), j[starts].tolist()
        ):
            yield (
                a,
                b,
                {
                    "points": points[s:e],
                    "angles": angles[s:e],
                    "phi": {a: phi_i[s:e], b: phi_j[s:e]},
                },
            )

    graph = nx.Graph(min_angle=float(min_angle))
    graph.add_nodes_from(range(m))
    # Millions of small attribute dicts would trigger many full garbage collections
    # (2.4x slower at 1.5 million edges); none of them can be part of a cycle.
    enabled = gc.isenabled()
    gc.disable()
    try:
        graph.add_edges_from(edges())
    finally:
        if enabled:
            gc.enable()
    return graph


class ArcGraph:
    """A run's arc intersections, built on first use and cached, for feature grouping.

    Methods and extractors receive one ``ArcGraph`` through their context
    (:class:`sonarmap.extractors.ExtractorContext`), so the intersections of a
    run are computed once however many consumers ask. ATM and TBF keep working
    on the vectorised :class:`IntersectionTable` (:meth:`table`), which is far
    faster than walking graph edges; the ``networkx`` graph (:meth:`graph`) is
    for grouping arcs by the reflector they share (:meth:`reflector_groups`).

    Parameters
    ----------
    arcs : ArcSet
        The arcs.

    Examples
    --------
    Three arcs through one point from three positions form one group:

    >>> import numpy as np
    >>> from sonarmap.arcs import ArcSet
    >>> c = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, -0.5]])
    >>> p = np.array([0.5, 1.0])
    >>> d = p - c
    >>> mid = np.arctan2(d[:, 1], d[:, 0])
    >>> arcs = ArcSet.from_arrays(tx_xy=c, path=2 * np.linalg.norm(d, axis=1),
    ...                           phi_lo=mid - 0.2, phi_hi=mid + 0.2)
    >>> g = ArcGraph(arcs)
    >>> [sorted(x.tolist()) for x in g.reflector_groups(min_angle=np.radians(10), agree=0.01)]
    [[0, 1, 2]]
    """

    def __init__(self, arcs: ArcSet) -> None:
        self.arcs = arcs
        self._table: IntersectionTable | None = None
        self._graphs: dict[float, nx.Graph] = {}

    @classmethod
    def of(cls, arcs: ArcSet) -> ArcGraph:
        """The one ``ArcGraph`` of ``arcs``, kept in the ArcSet's own cache, so every
        method and extractor given the same arcs shares its intersections."""
        cache = arcs._cache  # the ArcSet's cache of derived data (same package)
        if "arc_graph" not in cache:
            cache["arc_graph"] = cls(arcs)
        graph: ArcGraph = cache["arc_graph"]
        return graph

    def table(self) -> IntersectionTable:
        """:func:`arc_intersections` of the arcs (computed once)."""
        if self._table is None:
            self._table = arc_intersections(self.arcs)
        return self._table

    def graph(self, min_angle: float = 0.0) -> nx.Graph:
        """:func:`intersection_graph` at ``min_angle`` (radians; one graph per angle, cached)."""
        key = float(min_angle)
        if key not in self._graphs:
            self._graphs[key] = intersection_graph(self.arcs, table=self.table(), min_angle=key)
        return self._graphs[key]

    def reflector_groups(
        self, *, min_angle: float, agree: float, min_size: int = 3
    ) -> list[IntArray]:
        """Groups of arcs that cross transversally at one common reflector.

        An edge of :meth:`graph` at ``min_angle`` (the paper's theta_t) is kept
        when one of its crossing points has at least ``min_size - 2`` other
        crossing points within ``agree`` metres: each further arc through the
        reflector adds at least one crossing there, so the arcs then agree on
        one reflector rather than merely crossing. The groups are the connected
        components of the kept edges with at least ``min_size`` arcs, largest
        first; each is an array of arc indices.

        With ``min_size`` 2 (or 1) no other point is needed: every edge is kept
        and the groups are the connected components of :meth:`graph` with an
        edge, as the paper takes one crossing of two arcs as a reflector (ATM's
        arc with a single intersection, section 3.6; TBF's single
        triangulation, ``n_t >= 1``, section 3.7). A group always has at least
        two arcs.
        """
        g = self.graph(min_angle)
        t = self.table()
        sel = np.flatnonzero(t.angles >= min_angle)
        if sel.size == 0:
            return []
        pts = t.points[sel]
        tree = shapely.STRtree(shapely.points(pts))
        q, _ = tree.query(shapely.points(pts), predicate="dwithin", distance=agree)
        dense = np.bincount(q, minlength=sel.size) - 1 >= max(min_size - 2, 0)
        keep = nx.Graph()
        keep.add_edges_from(
            (a, b)
            for a, b in zip(t.i[sel][dense].tolist(), t.j[sel][dense].tolist())
            if g.has_edge(a, b)
        )
        groups = [np.array(sorted(c), dtype=np.int64) for c in nx.connected_components(keep)]
        groups = [x for x in groups if x.size >= min_size]
        groups.sort(key=lambda x: (-x.size, int(x[0])))
        return groups
