"""Point-target triangulation of sonar readings (Wijk & Christensen 2000; paper section 3.7).

Two monostatic readings from different places put a point target (an edge, a
pole, a corner seen from outside) on two circles: ``|P - T_i| = r_i`` and
``|P - T_j| = r_j``. With the baseline ``b = |T_j - T_i|``, its unit vector
``u`` and the normal ``n = (-u_y, u_x)``::

    a = (r_i**2 - r_j**2 + b**2) / (2 b),   h**2 = r_i**2 - a**2,   P = T_i + a u +/- h n

The validity tests of ``research/algorithms.md`` section 4.2 decide whether a
pair triangulates (C1 is the caller's: only valid readings become arcs):

* C2 baseline: ``min_baseline <= b <= max_baseline``;
* C3 triangle: the circles come within ``3 sigma_r`` of each other,
  ``|r_i - r_j| <= b + 3 sigma_r`` and ``r_i + r_j >= b - 3 sigma_r``; a
  negative ``h**2`` (circles that just miss) is then clamped to 0. (The
  research notes also bound ``h**2 >= -(3 sigma_r)**2``; since
  ``h**2 ~ -2 r delta`` for an inconsistency ``delta``, that bound is far
  tighter than the range tolerance it accompanies, so it is not used.);
* C4 beams: exactly one of the two candidates lies inside both beams (widened
  by ``beam_margin``); both inside is ambiguous and fails;
* C5 conditioning: the angle ``gamma = angle(T_i, P, T_j) >= min_angle`` and the
  first-order position error ``sqrt(trace Sigma_P) <= max_sigma``, where
  ``Sigma_P = N^-1 diag(sigma_r**2, sigma_r**2) N^-T`` and ``N`` stacks the unit
  vectors from the transmitters to ``P`` (so ``sqrt(trace Sigma_P) =
  sqrt(2) sigma_r / sin(gamma)``).

Besides the pair geometry this module holds the machinery TBF builds on and a
third party may reuse: grouping firings into scans (:func:`scan_index`), the
pairs of a sliding window of scans (:func:`window_pairs`) and the per-reading
fusion with the maximum-deviation test (:func:`fuse_by_reading`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, Literal, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sonarmap import _triangulation_jit as _jit
from sonarmap._arrays import frozen
from sonarmap.arcs import ArcKind, ArcSet
from sonarmap.readings import Readings, wrap_angle

__all__ = [
    "FusedReadings",
    "PairTriangulation",
    "TriangulationFailure",
    "fuse_by_reading",
    "scan_index",
    "triangulate_arcs",
    "window_pairs",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]
G = TypeVar("G", bound=np.generic)


class TriangulationFailure(IntEnum):
    """Why a pair did not triangulate (the first test it failed)."""

    OK = 0
    NOT_CIRCULAR = 1  #: one of the arcs is elliptical (bistatic): no point-target model here
    BASELINE = 2  #: C2
    TRIANGLE = 3  #: C3
    BEAM = 4  #: C4, no candidate inside both beams
    AMBIGUOUS = 5  #: C4, both candidates inside both beams
    CONDITIONING = 6  #: C5


def _frozen(a: NDArray[G]) -> NDArray[G]:
    # No copy: the arrays are the function's own (or the caller's, as given).
    return frozen(a, copy=None, order="C")


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class PairTriangulation:
    """Point-target triangulations of pairs of circular arcs.

    Attributes
    ----------
    pairs : numpy.ndarray of int64, shape (P, 2)
        Arc indices ``(i, j)`` of each pair.
    ok : numpy.ndarray of bool, shape (P,)
        True where the pair passed every validity test.
    reason : numpy.ndarray of int8, shape (P,)
        :class:`TriangulationFailure` code of the first failed test (0 where ``ok``).
    points : numpy.ndarray, shape (P, 2)
        Triangulated point, in metres; NaN where the pair failed before a
        candidate was chosen (not circular, C2, C3, or no candidate inside both
        beams: those pairs are rejected without the rest of the geometry).
    cov : numpy.ndarray, shape (P, 2, 2)
        First-order covariance of ``points``, in square metres; NaN where undefined.
    gamma : numpy.ndarray, shape (P,)
        Angle ``T_i P T_j`` subtended by the baseline at the point, in radians
        (NaN where ``points`` is).
    """

    pairs: IntArray
    ok: BoolArray
    reason: NDArray[np.int8]
    points: FloatArray
    cov: FloatArray
    gamma: FloatArray

    def __len__(self) -> int:
        return int(self.ok.shape[0])


#: Pairs triangulated at a time by :func:`triangulate_arcs` (about 0.3 KB of work per pair).
_CHUNK_PAIRS = 1 << 16


def triangulate_arcs(
    arcs: ArcSet,
    pairs: ArrayLike,
    *,
    range_sigma: float = 0.002,
    min_baseline: float = 0.10,
    max_baseline: float = 0.60,
    min_angle: float = math.radians(5.0),
    max_sigma: float = 0.02,
    beam_margin: float = 0.0,
) -> PairTriangulation:
    """Triangulate pairs of circular arcs under the point-target hypothesis.

    Each arc is read as a monostatic reading: transmitter ``arcs.tx_xy``, range
    ``arcs.path / 2`` and beam ``[phi_lo, phi_hi]``. The tests C2-C5 of the
    module docstring decide which pairs succeed.

    Parameters
    ----------
    arcs : ArcSet
        The arcs; elliptical ones never triangulate (reason ``NOT_CIRCULAR``).
    pairs : array_like of int, shape (P, 2)
        Arc index pairs.
    range_sigma : float
        Standard deviation of a range, in metres (sets the C3 tolerance ``3 sigma`` and Sigma_P).
    min_baseline, max_baseline : float
        C2 limits on the distance between the two transmitters, in metres.
    min_angle : float
        C5 lower limit on the angle ``gamma`` subtended at the point, in radians.
    max_sigma : float
        C5 upper limit on ``sqrt(trace Sigma_P)``, in metres.
    beam_margin : float
        Widening of each beam for C4, in radians.

    Returns
    -------
    PairTriangulation
        One row per pair, in the order given.

    Examples
    --------
    >>> import numpy as np
    >>> from sonarmap import ArcSet
    >>> target = np.array([0.1, 1.0])
    >>> tx = np.array([[0.0, 0.0], [0.3, 0.0]])
    >>> d = target - tx
    >>> bearing = np.arctan2(d[:, 1], d[:, 0])
    >>> arcs = ArcSet.from_arrays(tx_xy=tx, path=2 * np.hypot(d[:, 0], d[:, 1]),
    ...                           phi_lo=bearing - 0.2, phi_hi=bearing + 0.2)
    >>> tri = triangulate_arcs(arcs, [[0, 1]])
    >>> bool(tri.ok[0]), np.round(tri.points[0], 12).tolist()
    (True, [0.1, 1.0])
    """
    pr = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    n = pr.shape[0]
    reason = np.zeros(n, dtype=np.int8)
    points = np.full((n, 2), np.nan)
    cov = np.full((n, 2, 2), np.nan)
    gamma = np.full(n, np.nan)
    beams = _Beams.of(arcs, beam_margin)  # per arc: the trigonometry once per arc
    fast = _jit.wanted(n)
    # bounded memory: every value is per pair, so the chunks fill their rows of the outputs
    for lo in range(0, n, _CHUNK_PAIRS):
        rows = slice(lo, lo + _CHUNK_PAIRS)
        run = _jit.triangulate if fast else _triangulate_chunk
        run(
            arcs, pr[rows], beams.arrays(), reason=reason[rows], points=points[rows],
            cov=cov[rows], gamma=gamma[rows], range_sigma=range_sigma,
            min_baseline=min_baseline, max_baseline=max_baseline, min_angle=min_angle,
            max_sigma=max_sigma, margin=_BEAM_MARGIN,
        )  # fmt: skip
    return PairTriangulation(
        pairs=_frozen(pr),
        ok=_frozen(reason == 0),
        reason=_frozen(reason),
        points=_frozen(points),
        cov=_frozen(cov),
        gamma=_frozen(gamma),
    )


def _triangulate_chunk(
    arcs: ArcSet,
    pr: IntArray,
    beam_arrays: tuple[NDArray[Any], ...],
    *,
    reason: NDArray[np.int8],
    points: FloatArray,
    cov: FloatArray,
    gamma: FloatArray,
    range_sigma: float,
    min_baseline: float,
    max_baseline: float,
    min_angle: float,
    max_sigma: float,
    margin: float,
) -> None:
    """:func:`triangulate_arcs` of pairs ``pr`` in numpy, into the outputs' rows given.

    The arguments are those of :func:`._triangulation_jit.triangulate`, which gives the same
    values bit for bit (``margin`` is :data:`_BEAM_MARGIN`).
    """
    beams = _Beams(*beam_arrays)
    i, j = pr[:, 0], pr[:, 1]
    # Each test runs only on the pairs that passed the earlier ones (``live``, indices
    # into the pairs), with the same arithmetic per pair as on all of them. Arrays are
    # 1-D and gathered with ``take``: boolean masks and row indexing of (P, 2) arrays
    # cost several times more.
    kind = arcs.kind
    circular = (kind.take(i) == ArcKind.CIRCLE) & (kind.take(j) == ArcKind.CIRCLE)
    reason[~circular] = TriangulationFailure.NOT_CIRCULAR
    live = np.flatnonzero(circular)
    i, j = i.take(live), j.take(live)

    tx, ty = arcs.tx_xy[:, 0], arcs.tx_xy[:, 1]
    tix, tiy, tjx, tjy = tx.take(i), ty.take(i), tx.take(j), ty.take(j)
    dx, dy = tjx - tix, tjy - tiy
    # C2 in two steps: the squared baseline rejects the clear cases without ``hypot``.
    b2 = dx * dx + dy * dy
    far = (b2 < (min_baseline * (1.0 - 1e-9)) ** 2) | (b2 > (max_baseline * (1.0 + 1e-9)) ** 2)
    live, (i, j, tix, tiy, tjx, tjy, dx, dy) = _reject(
        reason, live, far & (b2 > 0.0), TriangulationFailure.BASELINE, i, j, tix, tiy, tjx,
        tjy, dx, dy,
    )  # fmt: skip
    b = np.hypot(dx, dy)
    bad = (b < min_baseline) | (b > max_baseline) | ~(b > 0)
    live, (i, j, tix, tiy, tjx, tjy, dx, dy, b) = _reject(
        reason, live, bad, TriangulationFailure.BASELINE, i, j, tix, tiy, tjx, tjy, dx, dy, b
    )

    eps_r = 3.0 * range_sigma
    ri, rj = arcs.path.take(i) / 2.0, arcs.path.take(j) / 2.0
    bad = (np.abs(ri - rj) > b + eps_r) | (ri + rj < b - eps_r)
    live, (i, j, tix, tiy, tjx, tjy, dx, dy, b, ri, rj) = _reject(
        reason, live, bad, TriangulationFailure.TRIANGLE, i, j, tix, tiy, tjx, tjy, dx, dy, b,
        ri, rj,
    )  # fmt: skip
    a = (ri * ri - rj * rj + b * b) / (2.0 * b)
    h = np.sqrt(np.maximum((ri - a) * (ri + a), 0.0))
    ux, uy = dx / b, dy / b
    bx, by = tix + a * ux, tiy + a * uy
    # The two candidates T_i + a u +/- h n with n = (-u_y, u_x).
    cx = (bx - h * uy, bx + h * uy)
    cy = (by + h * ux, by - h * ux)

    beam_i, beam_j = beams.take(i), beams.take(j)
    inside = [
        beam_i.holds(cx[s] - tix, cy[s] - tiy) & beam_j.holds(cx[s] - tjx, cy[s] - tjy)
        for s in (0, 1)
    ]
    n_inside = inside[0].astype(np.int8) + inside[1]
    # When h == 0 both candidates coincide: not ambiguous.
    reason[live.take(np.flatnonzero((n_inside == 2) & (h > 0)))] = TriangulationFailure.AMBIGUOUS
    first = inside[0]
    live, (first, tix, tiy, tjx, tjy, c0x, c1x, c0y, c1y) = _reject(
        reason, live, n_inside == 0, TriangulationFailure.BEAM, first, tix, tiy, tjx, tjy,
        cx[0], cx[1], cy[0], cy[1],
    )  # fmt: skip
    px = np.where(first, c0x, c1x)
    py = np.where(first, c0y, c1y)

    vix, viy, vjx, vjy = px - tix, py - tiy, px - tjx, py - tjy
    # A point on a transmitter gives 0 / 0: no warnings.
    with np.errstate(divide="ignore", invalid="ignore"):
        li, lj = np.hypot(vix, viy), np.hypot(vjx, vjy)
        nix, niy, njx, njy = vix / li, viy / li, vjx / lj, vjy / lj
        g = np.arccos(np.clip(nix * njx + niy * njy, -1.0, 1.0))
        # Sigma_P = sigma^2 (N^T N)^-1 with N = [ni^T; nj^T]; det(N^T N) = sin^2(gamma).
        n00, n11 = nix * nix + njx * njx, niy * niy + njy * njy
        n01 = nix * niy + njx * njy
        det = n00 * n11 - n01 * n01
        s2 = range_sigma * range_sigma
        c00, c11, c01 = s2 * (n11 / det), s2 * (n00 / det), s2 * (-n01 / det)
        sigma_p = np.sqrt(c00 + c11)
        conditioned = (g >= min_angle) & (sigma_p <= max_sigma)
    c = np.stack([c00, c01, c01, c11], axis=1)
    c[~(det > 0)] = np.nan
    points[live, 0], points[live, 1] = px, py
    cov[live] = c.reshape(-1, 2, 2)
    gamma[live] = g
    reason[live[~conditioned & (reason.take(live) == 0)]] = TriangulationFailure.CONDITIONING


def _reject(
    reason: NDArray[np.int8],
    live: IntArray,
    bad: BoolArray,
    code: TriangulationFailure,
    *values: NDArray[Any],
) -> tuple[IntArray, list[NDArray[Any]]]:
    """Mark the ``bad`` live pairs with ``code``; the live pairs and their values left."""
    reason[live.take(np.flatnonzero(bad))] = code
    keep = np.flatnonzero(~bad)
    return live.take(keep), [v.take(keep) for v in values]


#: Relative margin on ``cos^2`` within which :meth:`_Beams.holds` decides with the angle.
_BEAM_MARGIN = 1e-9


class _Beams:
    """The beams ``[phi_lo - margin, phi_hi + margin]`` of arcs ``k``, for C4.

    :meth:`holds` gives the decision of ``abs(wrap_angle(arctan2(vy, vx) - phi_mid))
    <= half + margin + 1e-12``, decided without trigonometry by the sign of
    ``dot(v, m)**2 - cos(H)**2 |v|**2`` (``m`` the beam's unit axis, ``H`` its
    widened half width) where that is clear by more than :data:`_BEAM_MARGIN`
    relative to ``|v|**2`` (about 5e-10 rad, far beyond the rounding of either
    form); the few directions within that margin of the edge take the angle form.
    """

    def __init__(
        self, mid: FloatArray, half: FloatArray, mx: FloatArray, my: FloatArray,
        c2: FloatArray, wide: BoolArray,
    ) -> None:  # fmt: skip
        self.mid, self.half, self.mx, self.my, self.c2, self.wide = mid, half, mx, my, c2, wide

    @classmethod
    def of(cls, arcs: ArcSet, margin: float) -> _Beams:
        """Every arc's beam, widened by ``margin`` (radians)."""
        mid = arcs.phi_mid
        half = (arcs.phi_hi - arcs.phi_lo) / 2.0 + margin + 1e-12
        c = np.cos(half)
        return cls(mid, half, np.cos(mid), np.sin(mid), c * c, c < 0.0)

    def arrays(self) -> tuple[NDArray[Any], ...]:
        """``(mid, half, mx, my, c2, wide)``, per arc (for the compiled kernels)."""
        return self.mid, self.half, self.mx, self.my, self.c2, self.wide

    def take(self, k: IntArray) -> _Beams:
        """The beams of arcs ``k``."""
        return _Beams(
            self.mid.take(k), self.half.take(k), self.mx.take(k), self.my.take(k),
            self.c2.take(k), self.wide.take(k),
        )  # fmt: skip

    def holds(self, vx: FloatArray, vy: FloatArray) -> BoolArray:
        """True where direction ``(vx, vy)`` lies inside the beam (one per arc of ``k``)."""
        q = vx * self.mx + vy * self.my
        l2 = vx * vx + vy * vy
        e = q * q - self.c2 * l2
        ahead = q >= 0.0
        out = np.where(self.wide, ahead | (e <= 0.0), ahead & (e >= 0.0))
        unsure = np.flatnonzero(np.abs(e) <= _BEAM_MARGIN * l2)
        if unsure.size:
            d = np.arctan2(vy.take(unsure), vx.take(unsure)) - self.mid.take(unsure)
            out[unsure] = np.abs(wrap_angle(d)) <= self.half.take(unsure)
        return np.asarray(out)


def scan_index(readings: Readings) -> IntArray:
    """Number the scans of the array: which sweep of the sensors each reading belongs to.

    Readings are taken in time order (ties keep their order). Rows with the same
    time and transmitter are one firing (a pulse and every echo of it). The
    transducers fire in sequence (paper section 2), so a new scan starts at a
    firing whose transmitter index is not greater than the previous firing's.

    Parameters
    ----------
    readings : Readings
        The readings.

    Returns
    -------
    numpy.ndarray of int64, shape (N,)
        Scan number of each reading (0, 1, ... in time order), in the readings' row order.

    Examples
    --------
    >>> import numpy as np
    >>> from sonarmap import Readings, SensorArray
    >>> arr = SensorArray.preset("nomad200-front3")
    >>> r = Readings.from_robot(sensors=arr, t=[0, 1, 2, 3, 4, 5], tx=[0, 1, 2, 0, 1, 2],
    ...                         rx=[0, 1, 2, 0, 1, 2], pose=np.zeros((6, 3)), path=np.ones(6))
    >>> scan_index(r).tolist()
    [0, 0, 0, 1, 1, 1]
    """
    n = len(readings)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    order = np.argsort(readings.t, kind="stable")
    t, tx = readings.t[order], readings.tx[order]
    new_firing = np.ones(n, dtype=bool)
    new_firing[1:] = (t[1:] != t[:-1]) | (tx[1:] != tx[:-1])
    firing = np.cumsum(new_firing) - 1
    first = np.flatnonzero(new_firing)
    ftx = tx[first]
    new_scan = np.ones(first.shape[0], dtype=bool)
    new_scan[1:] = ftx[1:] <= ftx[:-1]
    scan_of_firing = np.cumsum(new_scan) - 1
    out = np.empty(n, dtype=np.int64)
    out[order] = scan_of_firing[firing]
    return out


def window_pairs(scan: ArrayLike, columns: int) -> IntArray:
    """Pairs of items whose scans lie within one sliding window of ``columns`` scans.

    Item ``p`` pairs with item ``q`` when ``0 <= |scan[q] - scan[p]| <= columns - 1``
    and ``p != q``; this is the union of the pairs of every window position of
    a window that holds the ``columns`` most recent scans (paper section 3.7).

    Parameters
    ----------
    scan : array_like of int, shape (K,)
        Scan number of each item.
    columns : int
        Window width in scans (>= 1).

    Returns
    -------
    numpy.ndarray of int64, shape (P, 2)
        Item index pairs ``(p, q)``, each unordered pair once, with ``scan[p] <= scan[q]``.

    Examples
    --------
    >>> window_pairs([0, 0, 1, 2], 2).tolist()
    [[0, 1], [0, 2], [1, 2], [2, 3]]
    """
    if columns < 1:
        raise ValueError(f"columns must be >= 1, got {columns!r}")
    s = np.asarray(scan, dtype=np.int64).reshape(-1)
    order = np.argsort(s, kind="stable")
    ss = s[order]
    pos = np.arange(ss.shape[0])
    hi = np.searchsorted(ss, ss + (columns - 1), side="right")
    counts = hi - pos - 1
    total = int(counts.sum())
    first = np.repeat(pos, counts)
    offset = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    second = first + 1 + offset
    out = np.empty((total, 2), dtype=np.int64)
    out[:, 0], out[:, 1] = order.take(first), order.take(second)
    return out


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class FusedReadings:
    """Per-reading fusion of successful triangulations (TBF, algorithms.md 4.4-4.5).

    Attributes
    ----------
    n_t : numpy.ndarray of int64, shape (K,)
        Successful triangulations each item took part in.
    points : numpy.ndarray, shape (K, 2)
        Mean of the item's triangulation points, in metres (NaN where ``n_t == 0``).
    deviation : numpy.ndarray, shape (K,)
        Largest distance from ``points`` to one of the item's triangulation
        points, in metres (NaN where ``n_t == 0``).
    diameter : numpy.ndarray, shape (K,)
        Largest distance between two of the item's triangulation points, in
        metres (0 where ``n_t == 1``, NaN where ``n_t == 0``).
    cov : numpy.ndarray, shape (K, 2, 2)
        Mean covariance of the item's triangulations, in square metres.
    """

    n_t: IntArray
    points: FloatArray
    deviation: FloatArray
    diameter: FloatArray
    cov: FloatArray

    def __len__(self) -> int:
        return int(self.n_t.shape[0])

    def edge_like(
        self, max_deviation: float, *, measure: Literal["diameter", "mean"] = "diameter"
    ) -> BoolArray:
        """True where the item triangulated and its spread is at most ``max_deviation`` (m).

        Parameters
        ----------
        max_deviation : float
            Threshold, in metres.
        measure : {'diameter', 'mean'}, default 'diameter'
            ``diameter``: the largest distance between two of the item's
            triangulations (the paper's "maximum deviation between successful
            triangulations"); ``mean``: the largest distance from their mean.
        """
        spread = self.diameter if measure == "diameter" else self.deviation
        with np.errstate(invalid="ignore"):
            return np.asarray((self.n_t > 0) & (spread <= max_deviation))


#: Largest number of point pairs handled at once when computing diameters.
_DIAMETER_CHUNK = 1 << 22


def _segment_max_hypot(
    dx: FloatArray, dy: FloatArray, starts: IntArray, lengths: IntArray
) -> FloatArray:
    """``max(hypot(dx, dy))`` over each segment ``[starts[s], starts[s] + lengths[s])``.

    Segments are contiguous and non-empty. The squared lengths pick, per segment,
    the entries within a relative 1e-12 of its largest (rounding moves a square by
    about 1e-15 relative), and only those take ``hypot``: the same value as
    ``hypot`` of every entry, at a fraction of its cost.
    """
    s2 = dx * dx + dy * dy
    m2 = np.maximum.reduceat(s2, starts)
    seg = np.repeat(np.arange(starts.shape[0]), lengths)
    near = np.flatnonzero(s2 >= m2.take(seg) * (1.0 - 1e-12))
    out = np.full(starts.shape[0], -np.inf)
    np.maximum.at(out, seg.take(near), np.hypot(dx.take(near), dy.take(near)))
    out[np.isnan(m2)] = np.nan  # a NaN entry makes its segment's maximum NaN, as np.maximum
    return out


def _group_diameters(
    g: IntArray, px: FloatArray, py: FloatArray, starts: IntArray, counts: IntArray
) -> FloatArray:
    """Largest distance between two points of the same group (NaN for empty groups).

    ``g`` is sorted; group ``k`` holds the points ``starts[k] : starts[k] + counts[k]``.
    """
    out = np.where(counts > 0, 0.0, np.nan)
    n_pairs = counts * (counts - 1) // 2
    # Split the groups into chunks of bounded pair count (a loop over chunks, not groups).
    multi = np.flatnonzero(counts > 1)
    if multi.size:
        fast = _jit.wanted(int(n_pairs.sum()), _jit.MIN_POINT_PAIRS)
        chunk = (np.cumsum(n_pairs[multi]) - 1) // _DIAMETER_CHUNK
        for sel in np.split(multi, np.flatnonzero(np.diff(chunk)) + 1):
            if fast:
                out[sel] = _jit.group_diameters(sel, starts, counts, px, py)
                continue
            # Every pair (p, q), p < q, of each group in ``sel``, grouped by group.
            lo, hi = starts[sel[0]], starts[sel[-1]] + counts[sel[-1]]
            pos = np.arange(lo, hi)
            later = starts.take(g[lo:hi]) + counts.take(g[lo:hi]) - pos - 1
            first = np.repeat(pos, later)
            ends = np.cumsum(later)
            second = first + 1 + (np.arange(int(ends[-1])) - np.repeat(ends - later, later))
            dx = px.take(first) - px.take(second)
            dy = py.take(first) - py.take(second)
            m = n_pairs.take(sel)
            out[sel] = _segment_max_hypot(dx, dy, np.cumsum(m) - m, m)
    return np.asarray(out)


def fuse_by_reading(
    pairs: ArrayLike, points: ArrayLike, cov: ArrayLike, n_items: int
) -> FusedReadings:
    """Fuse successful pair triangulations per item.

    Each pair ``(p, q)`` counts once for ``p`` and once for ``q``: ``n_t`` is
    the number of partners an item triangulated with, its point is the mean of
    those triangulations, and its spread (maximum deviation from the mean, and
    diameter) says whether they agree: a point target gives one point up to
    noise, a wall spreads them along itself by about half the baseline.

    Parameters
    ----------
    pairs : array_like of int, shape (P, 2)
        Item indices of the successful pairs.
    points : array_like, shape (P, 2)
        Their triangulated points, in metres.
    cov : array_like, shape (P, 2, 2)
        Their covariances, in square metres.
    n_items : int
        Number of items.

    Returns
    -------
    FusedReadings
    """
    pr = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    cv = np.asarray(cov, dtype=np.float64).reshape(-1, 2, 2)
    item = np.concatenate([pr[:, 0], pr[:, 1]])
    px, py = np.concatenate([pts[:, 0], pts[:, 0]]), np.concatenate([pts[:, 1], pts[:, 1]])
    c4 = cv.reshape(-1, 4)
    n_t = np.bincount(item, minlength=n_items).astype(np.int64)
    mean = np.empty((n_items, 2))
    cmean = np.empty((n_items, 2, 2))
    with np.errstate(invalid="ignore", divide="ignore"):
        mean[:, 0] = np.bincount(item, weights=px, minlength=n_items) / n_t
        mean[:, 1] = np.bincount(item, weights=py, minlength=n_items) / n_t
        for k in range(4):
            col = np.concatenate([c4[:, k], c4[:, k]])
            cmean[:, k // 2, k % 2] = np.bincount(item, weights=col, minlength=n_items) / n_t
    # The items' entries, grouped: deviation and diameter are maxima per group.
    order = np.argsort(item, kind="stable")
    g, gx, gy = item.take(order), px.take(order), py.take(order)
    starts = np.cumsum(n_t) - n_t
    present = np.flatnonzero(n_t)
    dev = np.full(n_items, np.nan)
    if present.size:
        dev[present] = _segment_max_hypot(
            gx - mean[:, 0].take(g), gy - mean[:, 1].take(g), starts[present], n_t[present]
        )
    return FusedReadings(
        n_t=_frozen(n_t),
        points=_frozen(mean),
        deviation=_frozen(dev),
        diameter=_frozen(_group_diameters(g, gx, gy, starts, n_t)),
        cov=_frozen(cmean),
    )
