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
from typing import Literal, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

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
        Triangulated point, in metres; NaN where no candidate survived.
    cov : numpy.ndarray, shape (P, 2, 2)
        First-order covariance of ``points``, in square metres; NaN where undefined.
    gamma : numpy.ndarray, shape (P,)
        Angle ``T_i P T_j`` subtended by the baseline at the point, in radians.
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
    if n > _CHUNK_PAIRS:  # bounded memory: every value is per pair, so chunks concatenate
        parts = [
            triangulate_arcs(
                arcs,
                pr[lo : lo + _CHUNK_PAIRS],
                range_sigma=range_sigma,
                min_baseline=min_baseline,
                max_baseline=max_baseline,
                min_angle=min_angle,
                max_sigma=max_sigma,
                beam_margin=beam_margin,
            )
            for lo in range(0, n, _CHUNK_PAIRS)
        ]
        return PairTriangulation(
            pairs=_frozen(pr),
            ok=_frozen(np.concatenate([t.ok for t in parts])),
            reason=_frozen(np.concatenate([t.reason for t in parts])),
            points=_frozen(np.concatenate([t.points for t in parts])),
            cov=_frozen(np.concatenate([t.cov for t in parts])),
            gamma=_frozen(np.concatenate([t.gamma for t in parts])),
        )
    i, j = pr[:, 0], pr[:, 1]
    reason = np.zeros(n, dtype=np.int8)

    def fail(mask: BoolArray, code: TriangulationFailure) -> None:
        reason[(reason == 0) & mask] = code

    circular = (arcs.kind[i] == ArcKind.CIRCLE) & (arcs.kind[j] == ArcKind.CIRCLE)
    fail(~circular, TriangulationFailure.NOT_CIRCULAR)

    ti, tj = arcs.tx_xy[i], arcs.tx_xy[j]
    ri, rj = arcs.path[i] / 2.0, arcs.path[j] / 2.0
    d = tj - ti
    b = np.hypot(d[:, 0], d[:, 1])
    fail((b < min_baseline) | (b > max_baseline) | ~(b > 0), TriangulationFailure.BASELINE)

    eps_r = 3.0 * range_sigma
    bs = np.where(b > 0, b, 1.0)
    a = (ri * ri - rj * rj + bs * bs) / (2.0 * bs)
    h2 = (ri - a) * (ri + a)
    bad_triangle = (np.abs(ri - rj) > b + eps_r) | (ri + rj < b - eps_r)
    fail(bad_triangle, TriangulationFailure.TRIANGLE)
    h = np.sqrt(np.maximum(h2, 0.0))

    u = d / bs[:, None]
    nrm = np.column_stack([-u[:, 1], u[:, 0]])
    base = ti + a[:, None] * u
    cand = np.stack([base + h[:, None] * nrm, base - h[:, None] * nrm], axis=1)  # (P, 2, 2)

    def in_beam(p: FloatArray, k: IntArray) -> BoolArray:
        v = p - arcs.tx_xy[k]
        bearing = np.arctan2(v[:, 1], v[:, 0])
        half = (arcs.phi_hi[k] - arcs.phi_lo[k]) / 2.0
        off = np.abs(wrap_angle(bearing - arcs.phi_mid[k]))
        return np.asarray(off <= half + beam_margin + 1e-12)

    inside = np.stack(
        [in_beam(cand[:, s], i) & in_beam(cand[:, s], j) for s in (0, 1)], axis=1
    )  # (P, 2)
    n_inside = inside.sum(axis=1)
    fail(n_inside == 0, TriangulationFailure.BEAM)
    # When h == 0 both candidates coincide: not ambiguous.
    fail((n_inside == 2) & (h > 0), TriangulationFailure.AMBIGUOUS)
    choice = np.where(inside[:, 0], 0, 1)
    points = cand[np.arange(n), choice]
    points[n_inside == 0] = np.nan

    vi, vj = points - ti, points - tj
    # Failed pairs may give a point on a transmitter (0 / 0) or none (NaN): no warnings.
    with np.errstate(divide="ignore", invalid="ignore"):
        ni = vi / np.hypot(vi[:, 0], vi[:, 1])[:, None]
        nj = vj / np.hypot(vj[:, 0], vj[:, 1])[:, None]
        cosg = np.clip(np.sum(ni * nj, axis=1), -1.0, 1.0)
        gamma = np.arccos(cosg)
        # Sigma_P = sigma^2 (N^T N)^-1 with N = [ni^T; nj^T]; det(N^T N) = sin^2(gamma).
        ntn = ni[:, :, None] * ni[:, None, :] + nj[:, :, None] * nj[:, None, :]
        det = ntn[:, 0, 0] * ntn[:, 1, 1] - ntn[:, 0, 1] * ntn[:, 1, 0]
        inv = np.empty_like(ntn)
        inv[:, 0, 0], inv[:, 1, 1] = ntn[:, 1, 1] / det, ntn[:, 0, 0] / det
        inv[:, 0, 1] = inv[:, 1, 0] = -ntn[:, 0, 1] / det
        cov = range_sigma * range_sigma * inv
        sigma_p = np.sqrt(cov[:, 0, 0] + cov[:, 1, 1])
        cov[~(det > 0)] = np.nan
        conditioned = (gamma >= min_angle) & (sigma_p <= max_sigma)
    fail(~conditioned, TriangulationFailure.CONDITIONING)
    return PairTriangulation(
        pairs=_frozen(pr),
        ok=_frozen(reason == 0),
        reason=_frozen(reason),
        points=_frozen(points),
        cov=_frozen(cov),
        gamma=_frozen(gamma),
    )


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
    return np.column_stack([order[first], order[second]]).astype(np.int64)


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


def _group_diameters(group: IntArray, points: FloatArray, n_groups: int) -> FloatArray:
    """Largest distance between two points of the same group (NaN for empty groups)."""
    order = np.argsort(group, kind="stable")
    g, p = group[order], points[order]
    counts = np.bincount(g, minlength=n_groups)
    starts = np.cumsum(counts) - counts
    out = np.where(counts > 0, 0.0, np.nan)
    n_pairs = counts * (counts - 1) // 2
    # Split the groups into chunks of bounded pair count (a loop over chunks, not groups).
    multi = np.flatnonzero(counts > 1)
    if multi.size:
        chunk = (np.cumsum(n_pairs[multi]) - 1) // _DIAMETER_CHUNK
        for sel in np.split(multi, np.flatnonzero(np.diff(chunk)) + 1):
            lo, hi = starts[sel[0]], starts[sel[-1]] + counts[sel[-1]]
            pr = window_pairs(g[lo:hi], 1) + lo
            d = np.hypot(*(p[pr[:, 0]] - p[pr[:, 1]]).T)
            np.maximum.at(out, g[pr[:, 0]], d)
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
    p2 = np.concatenate([pts, pts])
    c2 = np.concatenate([cv, cv]).reshape(-1, 4)
    n_t = np.bincount(item, minlength=n_items).astype(np.int64)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = (
            np.column_stack(
                [np.bincount(item, weights=p2[:, k], minlength=n_items) for k in (0, 1)]
            )
            / n_t[:, None]
        )
        cmean = (
            np.column_stack(
                [np.bincount(item, weights=c2[:, k], minlength=n_items) for k in range(4)]
            ).reshape(n_items, 2, 2)
            / n_t[:, None, None]
        )
    dist = np.hypot(*(p2 - mean[item]).T)
    dev = np.full(n_items, -np.inf)
    np.maximum.at(dev, item, dist)
    dev[n_t == 0] = np.nan
    return FusedReadings(
        n_t=_frozen(n_t),
        points=_frozen(mean),
        deviation=_frozen(dev),
        diameter=_frozen(_group_diameters(item, p2, n_items)),
        cov=_frozen(cmean),
    )
