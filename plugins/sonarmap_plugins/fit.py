"""fit: walls, corners and cylinders fitted to any map's points.

For maps of points (DM, ATM, TBF, VT... ; a grid map gives its occupied cell
centres) the usual line extractor on *unordered* points is RANSAC followed by
total least squares (Nguyen et al., "A comparison of line extraction
algorithms using 2D laser rangefinder", IROS 2005, rank split-and-merge first
on *ordered* scans, which a map is not). Each round draws ``hypotheses``
point pairs at once (seeded with ``context.seed``), keeps the line with most
points within ``tol``, refits it by total least squares
(:func:`sonarmap.fitting.tls_line`, which gives the ``(alpha, rho)``
covariance), re-selects its inliers and splits them where consecutive points
along the line are more than ``max_gap`` apart; every piece with at least
``min_points`` points and ``min_length`` metres becomes a segment (end points:
the extreme projections of its points) and its points are removed.

Corners and edges are where two segments' supported extents meet
(:func:`meeting_vertices`): two segments whose directions differ by at least
``min_corner_angle`` give a vertex at the crossing of their lines when the
crossing is inside neither, within ``join`` of an end of each, and the map has
a point inside the crossing's 99 % ellipse (its covariance, propagated from
both lines, widened by ``tol``): sonar rarely sees a wall up to its corner,
but a corner or an edge is heard from wide angles, so the map has points at a
vertex it saw, and none where two lines are merely extended across an
opening. Each segment's face is the side of its line where the robot position
nearest its middle is (``context.readings``): the vertex is a ``corner`` when
each segment lies on the other's face side, an ``edge`` when each lies behind
the other, and no vertex otherwise; ``unknown`` without readings. Circles: RANSAC on triples
of the points left, refined by the geometric fit
(:func:`sonarmap.fitting.circle_fit`); radii within ``[min_radius,
max_radius]``. A map's landmarks (TBF's tracked edges) become ``edge`` points
(:meth:`sonarmap.features.Points.from_landmarks`). numpy only: every round is
one vectorised inlier count over all hypotheses and points.
Registered as ``fit = "sonarmap_plugins.fit"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

import sonarmap as sm
from sonarmap.extractors import ExtractorContext
from sonarmap.features import (
    POINT_SUBTYPES,
    Circles,
    FeatureProvenance,
    FeatureSet,
    Points,
    Segments,
)
from sonarmap.fitting import Fit as LSFit
from sonarmap.fitting import circle_fit, snap_ends, tls_line
from sonarmap.maps import Map
from sonarmap.methods import ConfigError
from sonarmap.registry import ExtractorRegistry

__all__ = ["FitConfig", "MapFit", "meeting_vertices"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, slots=True, kw_only=True)
class FitConfig:
    """Parameters of the fit extractor.

    Attributes
    ----------
    tol : float, default 0.02
        Largest distance of an inlier from a line or circle, in metres.
    max_gap : float, default 0.25
        Inliers further apart than this along a line split it, in metres.
    min_points : int, default 15
        Fewest points of a segment or circle.
    min_length : float, default 0.3
        Shortest segment, in metres.
    hypotheses : int, default 400
        Point pairs (triples for circles) drawn per RANSAC round.
    join : float, default 1.2
        Two segments meet only where their lines cross within this of an end of each (and
        the map has a point there), in metres.
    min_corner_angle : float, default 30 degrees
        Smallest angle between two segments that meet at a vertex, in radians.
    circles : bool, default True
        Look for circles in the points no segment took.
    min_radius, max_radius : float, default 0.04, 0.5
        Radii a circle may have, in metres.
    point_sigma : float, default 0.005
        Smallest position noise of a map point assumed for the covariances, in metres.
    snap_ends : bool, default True
        Move the ends of two segments that meet to their vertex
        (:func:`sonarmap.fitting.snap_ends`).
    """

    tol: float = 0.02
    max_gap: float = 0.25
    min_points: int = 15
    min_length: float = 0.3
    hypotheses: int = 400
    join: float = 1.2
    min_corner_angle: float = math.radians(30.0)
    circles: bool = True
    min_radius: float = 0.04
    max_radius: float = 0.5
    point_sigma: float = 0.005
    snap_ends: bool = True

    def __post_init__(self) -> None:
        for name in ("tol", "max_gap", "join", "point_sigma", "max_radius"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"fit: {name} must be a positive number, got {v!r}")
        if self.min_points < 3 or self.hypotheses < 1:
            raise ConfigError("fit: min_points must be >= 3 and hypotheses >= 1")


def _segments(
    p: FloatArray, config: FitConfig, rng: np.random.Generator
) -> tuple[list[tuple[FloatArray, FloatArray, LSFit, IntArray]], NDArray[np.bool_]]:
    left = np.ones(len(p), dtype=bool)
    out = []
    while left.sum() >= config.min_points:
        idx = np.flatnonzero(left)
        q = p[idx]
        i = rng.integers(0, len(q), config.hypotheses)
        j = rng.integers(0, len(q), config.hypotheses)
        d = q[j] - q[i]
        norm = np.linalg.norm(d, axis=1)
        ok = norm > config.tol
        if not ok.any():
            break
        n = np.column_stack([-d[ok, 1], d[ok, 0]]) / norm[ok, None]
        rho = np.einsum("hd,hd->h", q[i[ok]], n)
        counts = (np.abs(q @ n.T - rho[None, :]) <= config.tol).sum(axis=0)
        best = int(np.argmax(counts))
        if counts[best] < config.min_points:
            break
        inl = np.abs(q @ n[best] - rho[best]) <= config.tol
        fit = tls_line(q[inl], sigma=config.point_sigma)
        for _ in range(2):
            nn = np.array([math.cos(fit.x[0]), math.sin(fit.x[0])])
            inl = np.abs(q @ nn - fit.x[1]) <= config.tol
            if inl.sum() < 3:
                break
            fit = tls_line(q[inl], sigma=config.point_sigma)
        nn = np.array([math.cos(fit.x[0]), math.sin(fit.x[0])])
        tdir = np.array([-nn[1], nn[0]])
        members = idx[inl]
        t = p[members] @ tdir
        order = np.argsort(t)
        members, t = members[order], t[order]
        cuts = np.flatnonzero(np.diff(t) > config.max_gap) + 1
        took = False
        for piece, tp in zip(np.split(members, cuts), np.split(t, cuts)):
            if len(piece) < config.min_points or tp[-1] - tp[0] < config.min_length:
                continue
            pf = tls_line(p[piece], sigma=config.point_sigma)
            pn = np.array([math.cos(pf.x[0]), math.sin(pf.x[0])])
            pt = np.array([-pn[1], pn[0]])
            ts = p[piece] @ pt
            foot = pn * pf.x[1]
            out.append((foot + ts.min() * pt, foot + ts.max() * pt, pf, piece))
            left[piece] = False
            took = True
        if not took:
            left[members] = False  # a line of scattered points: none of them forms a wall
    return out, left


def _circles(
    p: FloatArray, left: NDArray[np.bool_], config: FitConfig, rng: np.random.Generator
) -> list[tuple[LSFit, IntArray]]:
    out = []
    left = left.copy()
    for _ in range(10):
        idx = np.flatnonzero(left)
        if len(idx) < config.min_points:
            break
        q = p[idx]
        tri = rng.integers(0, len(q), (config.hypotheses, 3))
        a, b, c = q[tri[:, 0]], q[tri[:, 1]], q[tri[:, 2]]
        d = 2 * (a[:, 0] * (b[:, 1] - c[:, 1]) + b[:, 0] * (c[:, 1] - a[:, 1]))
        d = d + 2 * c[:, 0] * (a[:, 1] - b[:, 1])
        ok = np.abs(d) > 1e-9
        a, b, c, d = a[ok], b[ok], c[ok], d[ok]
        sa, sb, sc = (a**2).sum(1), (b**2).sum(1), (c**2).sum(1)
        ux = (sa * (b[:, 1] - c[:, 1]) + sb * (c[:, 1] - a[:, 1]) + sc * (a[:, 1] - b[:, 1])) / d
        uy = (sa * (c[:, 0] - b[:, 0]) + sb * (a[:, 0] - c[:, 0]) + sc * (b[:, 0] - a[:, 0])) / d
        centre = np.column_stack([ux, uy])
        r = np.linalg.norm(a - centre, axis=1)
        keep = (r >= config.min_radius) & (r <= config.max_radius)
        if not keep.any():
            break
        centre, r = centre[keep], r[keep]
        dist = np.linalg.norm(q[:, None, :] - centre[None], axis=2)
        counts = (np.abs(dist - r[None]) <= config.tol).sum(axis=0)
        best = int(np.argmax(counts))
        if counts[best] < config.min_points:
            break
        inl = np.abs(dist[:, best] - r[best]) <= config.tol
        fit = circle_fit(q[inl], sigma=config.point_sigma)
        inl = np.abs(np.linalg.norm(q - fit.x[:2], axis=1) - fit.x[2]) <= config.tol
        if inl.sum() >= config.min_points:
            fit = circle_fit(q[inl], sigma=config.point_sigma)
            if config.min_radius <= fit.x[2] <= config.max_radius:
                out.append((fit, idx[inl]))
        left[idx[inl]] = False
    return out


_CHI2_2_99 = 9.2103  # 99 % quantile of chi-square with 2 degrees of freedom


def _crossings(lines: FloatArray, other: FloatArray) -> FloatArray:
    """Crossing points, shape (P, 2), of the lines ``(alpha, rho)`` (P, 2) and ``other``."""
    c1, s1, r1 = np.cos(lines[:, 0]), np.sin(lines[:, 0]), lines[:, 1]
    c2, s2, r2 = np.cos(other[:, 0]), np.sin(other[:, 0]), other[:, 1]
    det = c1 * s2 - s1 * c2
    return np.column_stack([(r1 * s2 - r2 * s1) / det, (c1 * r2 - c2 * r1) / det])


def meeting_vertices(
    seg_a: FloatArray,
    seg_b: FloatArray,
    lines: FloatArray,
    covs: FloatArray,
    points: FloatArray,
    *,
    observers: FloatArray | None,
    spread: float,
    join: float,
    min_angle: float,
    margin: float,
) -> tuple[FloatArray, FloatArray, NDArray[np.int8], list[tuple[int, int]]]:
    """Vertices where pairs of segments' supported extents meet, vectorised over pairs.

    Segments ``s`` and ``t`` whose directions differ by at least ``min_angle`` (radians)
    meet at the crossing ``v`` of their lines when ``v`` is inside neither (more than
    ``margin`` metres from its ends), within ``join`` metres of an end of each, and the map
    saw it: some map point is inside the crossing's 99 % ellipse, its covariance ``C``
    widened by a map point's own spread, ``(p - v)' (C + spread^2 I)^-1 (p - v) <=
    chi2_2(0.99) = 9.21``. A concave corner (a retro-reflector) and a convex edge (a
    diffracting point) are heard from wide angles, so the map has points at a vertex it saw;
    a crossing with none is two lines extended through space the map has no points in
    (a wall carried across an opening, or to a junction hidden behind another wall).
    Each segment's face is the side of its line
    where the observer nearest its middle is; the vertex is a ``corner`` when each segment's
    far end is on the other's face side (concave), an ``edge`` when each is behind the other
    (convex), and is dropped when one is in front and the other behind (no vertex the two
    walls can make as seen). Without observers every vertex is ``unknown``.

    Parameters
    ----------
    seg_a, seg_b : numpy.ndarray, shape (S, 2)
        End points, in metres.
    lines : numpy.ndarray, shape (S, 2)
        ``(alpha, rho)`` of each segment's line, in radians and metres.
    covs : numpy.ndarray, shape (S, 2, 2)
        Covariance of each ``(alpha, rho)``.
    points : numpy.ndarray, shape (N, 2)
        The map's points, in metres.
    spread : float
        Standard deviation of a map point about the surface it lies on, in metres.
    observers : numpy.ndarray, shape (K, 2), or None
        Robot positions, in metres.

    Returns
    -------
    xy : numpy.ndarray, shape (V, 2)
    cov : numpy.ndarray, shape (V, 2, 2)
    subtype : numpy.ndarray of int8, shape (V,)
        Index into :data:`sonarmap.features.POINT_SUBTYPES`.
    pairs : list of (int, int)
        The two segments of each vertex.
    """
    s_i, t_i = np.triu_indices(len(seg_a), k=1)
    diff = np.abs(np.remainder(lines[s_i, 0] - lines[t_i, 0] + np.pi / 2, np.pi) - np.pi / 2)
    s_i, t_i = s_i[diff >= min_angle], t_i[diff >= min_angle]
    v = _crossings(lines[s_i], lines[t_i])

    def ends(k: IntArray) -> tuple[FloatArray, FloatArray]:
        da = np.linalg.norm(seg_a[k] - v, axis=1)
        db = np.linalg.norm(seg_b[k] - v, axis=1)
        d = seg_b[k] - seg_a[k]
        length = np.linalg.norm(d, axis=1)
        t = np.einsum("pd,pd->p", v - seg_a[k], d) / length**2
        inside = (t > margin / length) & (t < 1 - margin / length)
        near = np.minimum(da, db)
        far = np.where((da > db)[:, None], seg_a[k], seg_b[k])
        return far, np.where(inside, np.inf, near)

    far_s, gate_s = ends(s_i)
    far_t, gate_t = ends(t_i)
    meet = np.maximum(gate_s, gate_t) <= join
    sub = np.full(len(v), POINT_SUBTYPES.index("unknown"), dtype=np.int8)
    if observers is not None and len(observers) and len(v):
        mid = (seg_a + seg_b) / 2
        nearest = observers[np.argmin(np.linalg.norm(mid[:, None] - observers[None], axis=2), 1)]
        n = np.column_stack([np.cos(lines[:, 0]), np.sin(lines[:, 0])])
        face = np.sign(np.einsum("sd,sd->s", nearest, n) - lines[:, 1])

        def front(k: IntArray, far: FloatArray) -> NDArray[np.bool_]:
            # is the other segment's far end on the face side of line k?
            side: NDArray[np.bool_] = (
                np.sign(np.einsum("pd,pd->p", far, n[k]) - lines[k, 1]) == face[k]
            )
            return side

        fs, ft = front(s_i, far_t), front(t_i, far_s)
        meet &= fs == ft
        sub = np.where(fs, POINT_SUBTYPES.index("corner"), POINT_SUBTYPES.index("edge"))
        sub = sub.astype(np.int8)
    # covariance: numerical Jacobian of the crossing in the four line parameters
    x = np.concatenate([lines[s_i], lines[t_i]], axis=1)
    jac = np.empty((len(v), 2, 4))
    for k in range(4):  # the four parameters, each perturbation vectorised over pairs
        xp = x.copy()
        xp[:, k] += 1e-7
        jac[:, :, k] = (_crossings(xp[:, :2], xp[:, 2:]) - v) / 1e-7
    c = np.zeros((len(v), 4, 4))
    c[:, :2, :2], c[:, 2:, 2:] = covs[s_i], covs[t_i]
    cov = jac @ c @ jac.transpose(0, 2, 1)
    if len(v):
        d = points[None, :, :] - v[:, None, :]
        w = np.linalg.inv(cov + spread**2 * np.eye(2))
        seen = (np.einsum("vnd,vde,vne->vn", d, w, d) <= _CHI2_2_99).any(axis=1)
        meet &= seen
    s_i, t_i, v, sub, cov = s_i[meet], t_i[meet], v[meet], sub[meet], cov[meet]
    pairs = list(zip(s_i.tolist(), t_i.tolist(), strict=True))
    return v.reshape(-1, 2), cov.reshape(-1, 2, 2), sub, pairs


class MapFit:
    """Walls, corners and cylinders fitted to a map's points (RANSAC + total least squares)."""

    name = "fit"
    input = "map"

    def default_config(self) -> FitConfig:
        return FitConfig()

    def extract(self, map_: Map, config: FitConfig, /, *, context: ExtractorContext) -> FeatureSet:
        """Features of ``map_``'s points (and its landmarks)."""
        p = map_.points()
        rng = np.random.default_rng(context.seed)
        segs, left = _segments(p, config, rng)
        observers = None if context.readings is None else context.readings.pose[:, :2]
        lines = np.array([s[2].x for s in segs]).reshape(-1, 2)
        vxy, vcov, vsub, pairs = meeting_vertices(
            np.array([s[0] for s in segs]).reshape(-1, 2),
            np.array([s[1] for s in segs]).reshape(-1, 2),
            lines,
            np.array([s[2].cov for s in segs]).reshape(-1, 2, 2),
            p,
            observers=observers,
            spread=config.tol,
            join=config.join,
            min_angle=config.min_corner_angle,
            margin=5 * config.tol,
        )
        vsup = [np.concatenate([segs[i][3], segs[j][3]]) for i, j in pairs]
        circ = _circles(p, left, config, rng) if config.circles else []
        seg_a = np.array([s[0] for s in segs]).reshape(-1, 2)
        seg_b = np.array([s[1] for s in segs]).reshape(-1, 2)
        if config.snap_ends and pairs:
            seg_a, seg_b = snap_ends(seg_a, seg_b, lines, vxy, pairs)
        segments = (
            Segments(
                a=seg_a,
                b=seg_b,
                alpha=[s[2].x[0] for s in segs],
                rho=[s[2].x[1] for s in segs],
                cov=[s[2].cov for s in segs],
                support=[s[3] for s in segs],
            )
            if segs
            else Segments.empty()
        )
        points = Points(xy=vxy, subtype=vsub, cov=vcov, support=tuple(vsup))
        if map_.landmarks is not None and len(map_.landmarks):
            lm = Points.from_landmarks(map_.landmarks)
            points = Points(
                xy=np.concatenate([points.xy, lm.xy]),
                subtype=np.concatenate([points.subtype, lm.subtype]),
                cov=np.concatenate([points.cov, lm.cov]),
                support=[*points.support, *lm.support],
            )
        circles = (
            Circles(
                center=[c[0].x[:2] for c in circ],
                radius=[c[0].x[2] for c in circ],
                cov=[c[0].cov for c in circ],
                support=[c[1] for c in circ],
            )
            if circ
            else Circles.empty()
        )
        prov = FeatureProvenance(
            extractor=self.name,
            params=sm.Provenance.of(self.name, config).params,
            source=f"map:{map_.method}",
            support="points",
        )
        return FeatureSet(provenance=prov, segments=segments, points=points, circles=circles)


@sm.hookimpl
def sonarmap_register_extractors(extractors: ExtractorRegistry) -> None:
    extractors.add(MapFit())
