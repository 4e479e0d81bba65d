"""Least-squares estimation of features from arcs and from points.

Shared by the feature extractors (:mod:`sonarmap.extractors`):

* from **arcs** (readings): a line tangent to an arc (the specular wall,
  Tardós et al. 2002), a point on an arc (an edge or a corner), a circle
  tangent to an arc (a cylinder); each Gauss-Newton fit returns the estimate
  and its covariance ``sigma**2 (J^T J)^-1``, with ``sigma`` the RMS residual
  (degrees-of-freedom corrected) but never below the given range noise;
* from **points** (a map): the total-least-squares line and the geometric
  (orthogonal-distance) circle;
* :func:`point_subtypes`: corner or edge from the walls that meet at a point.

All residuals are in range units (metres): half the acoustic path, so that a
monostatic reading's residual is its range error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sonarmap.arcs import ArcSet
from sonarmap.features import POINT_SUBTYPES
from sonarmap.readings import wrap_angle

__all__ = [
    "CHI2_1DOF_999",
    "Fit",
    "circle_fit",
    "fit_circle_to_arcs",
    "fit_line_to_arcs",
    "fit_point_to_arcs",
    "in_beam",
    "line_tangency",
    "point_subtypes",
    "segment_vertices",
    "snap_ends",
    "tls_line",
]

#: 99.9 % quantile of chi-square with 1 degree of freedom: the F-test threshold of an extra
#: parameter (the cylinder-vs-point decision of the extractors).
CHI2_1DOF_999 = 10.83


FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class Fit:
    """A least-squares estimate.

    Attributes
    ----------
    x : numpy.ndarray
        The parameters.
    cov : numpy.ndarray
        Their covariance.
    residuals : numpy.ndarray
        Residual of each observation at ``x``, in metres.
    sigma : float
        The noise used for ``cov``, in metres.
    """

    x: FloatArray
    cov: FloatArray
    residuals: FloatArray
    sigma: float


def _gn_step(jac: FloatArray, res: FloatArray) -> FloatArray:
    """Gauss-Newton step ``-(J^T J)^-1 J^T r`` (normal equations: a 2 x 2 or 3 x 3 solve)."""
    jtj = jac.T @ jac
    try:
        return np.asarray(np.linalg.solve(jtj, -(jac.T @ res)), dtype=np.float64)
    except np.linalg.LinAlgError:
        step, *_ = np.linalg.lstsq(jac, -res, rcond=None)
        return np.asarray(step, dtype=np.float64)


def _cov(jac: FloatArray, res: FloatArray, floor: float) -> tuple[FloatArray, float]:
    n, p = jac.shape
    dof = max(n - p, 1)
    sigma = max(math.sqrt(float(res @ res) / dof), floor)
    jtj = jac.T @ jac
    try:
        cov = np.linalg.inv(jtj) * sigma**2
    except np.linalg.LinAlgError:
        cov = np.full((p, p), np.inf)
    return np.asarray(cov, dtype=np.float64), sigma


def _shape(arcs: ArcSet, idx: IntArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Centre, axis direction, semi-axes a and b of each arc's curve."""
    c = (arcs.tx_xy[idx] + arcs.rx_xy[idx]) / 2.0
    u_ang = arcs.axis_angle[idx]
    a = arcs.semi_major[idx]
    b = np.sqrt(arcs.semi_minor_sq[idx])
    return c, u_ang, a, b


def line_tangency(
    arcs: ArcSet, idx: ArrayLike, alpha: float, rho: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """How well each arc's curve is tangent to the line ``x . n(alpha) = rho``.

    Returns
    -------
    residual : numpy.ndarray, shape (K,)
        ``h(m) - rho'``: the curve's support function in the line's outward
        direction ``m`` (away from the transmitter) minus the line's distance
        along ``m``, in metres (0 for a tangent curve).
    tangent : numpy.ndarray, shape (K, 2)
        The point of the curve whose outward normal is ``m``.
    sign : numpy.ndarray, shape (K,)
        +1 where ``m = n(alpha)``, -1 where ``m = -n(alpha)``.
    """
    i = np.asarray(idx, dtype=np.int64).reshape(-1)
    c, u_ang, a, b = _shape(arcs, i)
    n = np.array([math.cos(alpha), math.sin(alpha)])
    sign = np.where(rho - arcs.tx_xy[i] @ n >= 0, 1.0, -1.0)
    m = sign[:, None] * n[None, :]
    cu, su = np.cos(u_ang), np.sin(u_ang)
    mu = m[:, 0] * cu + m[:, 1] * su
    mv = -m[:, 0] * su + m[:, 1] * cu
    q = np.sqrt((a * mu) ** 2 + (b * mv) ** 2)
    h = np.einsum("kd,kd->k", c, m) + q
    # tangent point c + A m / sqrt(m^T A m), A = a^2 u u^T + b^2 v v^T
    am_u, am_v = a**2 * mu / q, b**2 * mv / q
    tangent = c + np.column_stack([am_u * cu - am_v * su, am_u * su + am_v * cu])
    return h - sign * rho, tangent, sign


def in_beam(arcs: ArcSet, idx: ArrayLike, points: ArrayLike, slack: float) -> NDArray[np.bool_]:
    """Is each point's bearing from its arc's transmitter inside the arc's interval (+- slack)?"""
    i = np.asarray(idx, dtype=np.int64).reshape(-1)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    d = p - arcs.tx_xy[i]
    phi = np.arctan2(d[:, 1], d[:, 0])
    mid = arcs.phi_mid[i]
    half = (arcs.phi_hi[i] - arcs.phi_lo[i]) / 2.0
    return np.asarray(np.abs(wrap_angle(phi - mid)) <= half + slack)


def fit_line_to_arcs(
    arcs: ArcSet, idx: ArrayLike, alpha: float, rho: float, *, sigma: float, iterations: int = 8
) -> Fit:
    """The line ``(alpha, rho)`` tangent to the arcs ``idx`` in the least-squares sense.

    One tangency constraint per arc (:func:`line_tangency`); the Jacobian of a
    residual is ``sign * (P . n'(alpha), -1)`` with ``P`` the tangent point.
    The result has ``rho >= 0``.
    """
    i = np.asarray(idx, dtype=np.int64).reshape(-1)
    x = np.array([alpha, rho], dtype=np.float64)
    for _ in range(iterations):
        res, tan, sign = line_tangency(arcs, i, float(x[0]), float(x[1]))
        dn = np.array([-math.sin(x[0]), math.cos(x[0])])
        jac = np.column_stack([sign * (tan @ dn), -sign])
        step = _gn_step(jac, res)
        x = x + step
        if np.all(np.abs(step) < 1e-10):
            break
    if x[1] < 0:
        x = np.array([x[0] + math.pi, -x[1]])
    x[0] = float(wrap_angle(x[0]))
    res, tan, sign = line_tangency(arcs, i, float(x[0]), float(x[1]))
    dn = np.array([-math.sin(x[0]), math.cos(x[0])])
    jac = np.column_stack([sign * (tan @ dn), -sign])
    cov, s = _cov(jac, res, sigma)
    return Fit(x=x, cov=cov, residuals=res, sigma=s)


def _point_residual(arcs: ArcSet, i: IntArray, p: FloatArray) -> tuple[FloatArray, FloatArray]:
    dt = p[None, :] - arcs.tx_xy[i]
    dr = p[None, :] - arcs.rx_xy[i]
    nt = np.maximum(np.linalg.norm(dt, axis=1), 1e-12)
    nr = np.maximum(np.linalg.norm(dr, axis=1), 1e-12)
    res = (nt + nr - arcs.path[i]) / 2.0
    jac = (dt / nt[:, None] + dr / nr[:, None]) / 2.0
    return res, jac


def fit_point_to_arcs(
    arcs: ArcSet, idx: ArrayLike, xy: ArrayLike, *, sigma: float, iterations: int = 10
) -> Fit:
    """The point lying on the arcs ``idx`` in the least-squares sense (a range constraint each:
    ``(|p - T| + |p - R| - L) / 2``)."""
    i = np.asarray(idx, dtype=np.int64).reshape(-1)
    p = np.asarray(xy, dtype=np.float64).reshape(2).copy()
    for _ in range(iterations):
        res, jac = _point_residual(arcs, i, p)
        step = _gn_step(jac, res)
        p = p + step
        if np.all(np.abs(step) < 1e-10):
            break
    res, jac = _point_residual(arcs, i, p)
    cov, s = _cov(jac, res, sigma)
    return Fit(x=p, cov=cov, residuals=res, sigma=s)


def fit_circle_to_arcs(
    arcs: ArcSet,
    idx: ArrayLike,
    center: ArrayLike,
    radius: float,
    *,
    sigma: float,
    iterations: int = 12,
) -> Fit:
    """The circle ``(cx, cy, R)`` tangent to the arcs ``idx``: residual
    ``(|c - T| + |c - R_x| - L) / 2 - R`` (exact for monostatic readings)."""
    i = np.asarray(idx, dtype=np.int64).reshape(-1)
    x = np.array([*np.asarray(center, dtype=np.float64).reshape(2), radius])
    for _ in range(iterations):
        res, jac = _point_residual(arcs, i, x[:2])
        res = res - x[2]
        jac = np.column_stack([jac, -np.ones(len(i))])
        step = _gn_step(jac, res)
        x = x + step
        if np.all(np.abs(step) < 1e-10):
            break
    res, jac = _point_residual(arcs, i, x[:2])
    res = res - x[2]
    jac = np.column_stack([jac, -np.ones(len(i))])
    cov, s = _cov(jac, res, sigma)
    return Fit(x=x, cov=cov, residuals=res, sigma=s)


def tls_line(points: ArrayLike, *, sigma: float = 0.0) -> Fit:
    """Total-least-squares line through points: ``x = (alpha, rho)``, ``rho >= 0``.

    The covariance is the first-order one of the orthogonal regression
    (Arras & Siegwart 1997): with ``n`` points of orthogonal residual variance
    ``s**2`` (at least ``sigma**2``) and spread ``S = sum((t - t_mean)**2)``
    along the line, ``var(alpha) = s**2 / S``, ``var(rho) = s**2 / n +
    t_mean**2 s**2 / S``, ``cov = -t_mean s**2 / S`` (``t`` measured from the
    foot of the perpendicular from the origin).

    Examples
    --------
    >>> f = tls_line([[0, 1], [1, 1], [2, 1]])
    >>> round(float(np.degrees(f.x[0])), 6), round(float(f.x[1]), 6)
    (90.0, 1.0)
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    mean = p.mean(axis=0)
    q = p - mean
    _, v = np.linalg.eigh(q.T @ q)
    normal = v[:, 0]
    rho = float(mean @ normal)
    if rho < 0:
        normal, rho = -normal, -rho
    alpha = math.atan2(normal[1], normal[0])
    res = q @ normal
    t_dir = np.array([-normal[1], normal[0]])
    t = p @ t_dir
    tm = float(t.mean())
    spread = float(((t - tm) ** 2).sum())
    n = len(p)
    s2 = max(float(res @ res) / max(n - 2, 1), sigma**2)
    if spread <= 0:
        cov = np.full((2, 2), np.inf)
    else:
        cov = np.array(
            [[s2 / spread, -tm * s2 / spread], [-tm * s2 / spread, s2 / n + tm**2 * s2 / spread]]
        )
    return Fit(x=np.array([alpha, rho]), cov=cov, residuals=res, sigma=math.sqrt(s2))


def circle_fit(points: ArrayLike, *, sigma: float = 0.0, iterations: int = 20) -> Fit:
    """Geometric circle fit (orthogonal distances) through points: ``x = (cx, cy, r)``.

    Started from the algebraic (Kåsa) fit and refined by Gauss-Newton on
    ``|p - c| - r``.

    Examples
    --------
    >>> t = np.linspace(0, np.pi, 20)
    >>> f = circle_fit(np.column_stack([1 + 2 * np.cos(t), -1 + 2 * np.sin(t)]))
    >>> np.round(f.x, 6).tolist()
    [1.0, -1.0, 2.0]
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    a = np.column_stack([2 * p, np.ones(len(p))])
    bvec = (p**2).sum(axis=1)
    sol, *_ = np.linalg.lstsq(a, bvec, rcond=None)
    x = np.array([sol[0], sol[1], math.sqrt(max(sol[2] + sol[0] ** 2 + sol[1] ** 2, 0.0))])

    def rj(x: FloatArray) -> tuple[FloatArray, FloatArray]:
        d = p - x[:2]
        dist = np.maximum(np.linalg.norm(d, axis=1), 1e-12)
        jac = np.column_stack([-d / dist[:, None], -np.ones(len(p))])
        return dist - x[2], jac

    for _ in range(iterations):
        res, jac = rj(x)
        step = _gn_step(jac, res)
        x = x + step
        if np.all(np.abs(step) < 1e-12):
            break
    res, jac = rj(x)
    cov, s = _cov(jac, res, sigma)
    return Fit(x=x, cov=cov, residuals=res, sigma=s)


def point_subtypes(
    points: ArrayLike,
    observers: ArrayLike,
    seg_a: ArrayLike,
    seg_b: ArrayLike,
    *,
    gap: float = 0.05,
    reach: float = 1.2,
    min_angle: float = math.radians(30.0),
    cov: ArrayLike | None = None,
) -> NDArray[np.int8]:
    """Corner or edge, from the walls that end at each point.

    A wall *ends at* a point when its line passes within ``gap`` of it (with
    ``cov``, each point's (P, 2, 2) covariance, within ``gap`` plus three of the
    point's standard deviations along the wall's normal: a point fixed by arcs
    from a short stretch of poses is uncertain along them), the
    point lies beyond (or within ``gap`` inside) one of its ends, and that end
    is at most ``reach`` away (sonar rarely sees a wall right up to its
    corner: a robot at distance ``d`` from two walls sees their tangent points
    stop about ``d`` from the vertex). A point two walls end at, whose
    directions differ by at least ``min_angle``, is a vertex: a ``corner``
    when its observer (the mean position of the sensors that saw it) is inside
    the angle smaller than 180 degrees the two walls make, an ``edge``
    otherwise. A point no pair of walls ends at is an ``edge``: an isolated
    reflector seen from several poses is a diffracting point (a convex edge or
    a post), since a concave corner is always the meeting of two walls.
    Returns :data:`~sonarmap.features.POINT_SUBTYPES` codes.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    o = np.asarray(observers, dtype=np.float64).reshape(-1, 2)
    a = np.asarray(seg_a, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(seg_b, dtype=np.float64).reshape(-1, 2)
    edge, corner = POINT_SUBTYPES.index("edge"), POINT_SUBTYPES.index("corner")
    out = np.full(len(p), edge, dtype=np.int8)
    if len(a) < 2 or len(p) == 0:
        return out
    d = b - a
    length = np.maximum(np.linalg.norm(d, axis=1), 1e-12)
    u = d / length[:, None]
    rel = p[:, None, :] - a[None, :, :]  # (P, S, 2)
    t = np.einsum("psd,sd->ps", rel, u)
    perp = np.abs(rel[..., 0] * u[None, :, 1] - rel[..., 1] * u[None, :, 0])
    reach_perp = np.full(perp.shape, gap)
    if cov is not None:
        c = np.asarray(cov, dtype=np.float64).reshape(-1, 2, 2)
        nrm = np.column_stack([-u[:, 1], u[:, 0]])  # each wall's unit normal
        var = np.einsum("sd,pde,se->ps", nrm, c, nrm)
        reach_perp = gap + 3.0 * np.sqrt(np.maximum(var, 0.0))
    beyond_b = (t >= length[None] - gap) & (t - length[None] <= reach)
    beyond_a = (t <= gap) & (-t <= reach)
    ends = (perp <= reach_perp) & (beyond_a | beyond_b)
    # ray from the point along the wall, towards the wall's other end
    far = np.where(beyond_b[..., None], a[None], b[None])
    for k in np.flatnonzero(ends.sum(axis=1) >= 2).tolist():  # a few points with walls
        segs = np.flatnonzero(ends[k])
        segs = segs[np.argsort(-length[segs])]
        rays = far[k, segs] - p[k]
        ang = np.arctan2(rays[:, 1], rays[:, 0])
        for j in range(1, len(segs)):
            diff = abs(float(wrap_angle(ang[j] - ang[0])))
            if min_angle <= diff <= math.pi - min_angle:
                e1, e2, w = rays[0], rays[j], o[k] - p[k]
                c12 = e1[0] * e2[1] - e1[1] * e2[0]
                s = 1.0 if c12 > 0 else -1.0
                inside = (
                    s * (e1[0] * w[1] - e1[1] * w[0]) > 0 and s * (w[0] * e2[1] - w[1] * e2[0]) > 0
                )
                out[k] = corner if inside else edge
                break
    return out


def _crossing(l1: FloatArray, l2: FloatArray) -> FloatArray:
    m = np.array([[math.cos(l1[0]), math.sin(l1[0])], [math.cos(l2[0]), math.sin(l2[0])]])
    return np.asarray(np.linalg.solve(m, np.array([l1[1], l2[1]])), dtype=np.float64)


def _wedge(w: FloatArray, e1: FloatArray, e2: FloatArray) -> bool:
    c12 = e1[0] * e2[1] - e1[1] * e2[0]
    s = 1.0 if c12 > 0 else -1.0
    return bool(s * (e1[0] * w[1] - e1[1] * w[0]) > 0 and s * (w[0] * e2[1] - w[1] * e2[0]) > 0)


def segment_vertices(
    seg_a: ArrayLike,
    seg_b: ArrayLike,
    lines: ArrayLike,
    covs: ArrayLike,
    *,
    observers: ArrayLike | None,
    join: float,
    min_angle: float = math.radians(30.0),
    margin: float = 0.1,
) -> tuple[FloatArray, FloatArray, NDArray[np.int8], list[tuple[int, int]]]:
    """Vertices where pairs of segments meet.

    Two segments meet when their directions differ by at least ``min_angle``
    and their lines cross within ``join`` of an end of each, but not inside
    either (more than ``margin`` from its ends). The vertex is the crossing of
    the lines; its covariance is propagated from the two ``(alpha, rho)``
    covariances (numerical Jacobian). Its subtype is ``corner`` when the
    observer nearest to it is inside the angle below 180 degrees the two
    segments make, ``edge`` otherwise, ``unknown`` without observers.

    Returns
    -------
    xy : numpy.ndarray, shape (V, 2)
    cov : numpy.ndarray, shape (V, 2, 2)
    subtype : numpy.ndarray of int8, shape (V,)
    pairs : list of (int, int)
        The two segments of each vertex.
    """
    a = np.asarray(seg_a, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(seg_b, dtype=np.float64).reshape(-1, 2)
    ln = np.asarray(lines, dtype=np.float64).reshape(-1, 2)
    cv = np.asarray(covs, dtype=np.float64).reshape(-1, 2, 2)
    obs = None if observers is None else np.asarray(observers, dtype=np.float64).reshape(-1, 2)
    xy: list[FloatArray] = []
    cov: list[FloatArray] = []
    sub: list[int] = []
    pairs: list[tuple[int, int]] = []

    def inside(v: FloatArray, p: FloatArray, q: FloatArray) -> bool:
        d = q - p
        length = float(np.linalg.norm(d))
        t = float((v - p) @ d) / length**2
        return margin / length < t < 1 - margin / length

    for s in range(len(a)):  # segments number in the tens: pairs are a few hundred
        for t in range(s + 1, len(a)):
            if abs(math.remainder(float(ln[s, 0] - ln[t, 0]), math.pi)) < min_angle:
                continue
            v = _crossing(ln[s], ln[t])
            ends_s = np.linalg.norm(np.stack([a[s], b[s]]) - v, axis=1)
            ends_t = np.linalg.norm(np.stack([a[t], b[t]]) - v, axis=1)
            if ends_s.min() > join or ends_t.min() > join:
                continue
            if inside(v, a[s], b[s]) or inside(v, a[t], b[t]):
                continue
            x = np.concatenate([ln[s], ln[t]])
            jac = np.zeros((2, 4))
            for k in range(4):
                xp = x.copy()
                xp[k] += 1e-7
                jac[:, k] = (_crossing(xp[:2], xp[2:]) - v) / 1e-7
            c = np.zeros((4, 4))
            c[:2, :2], c[2:, 2:] = cv[s], cv[t]
            xy.append(v)
            cov.append(jac @ c @ jac.T)
            pairs.append((s, t))
            if obs is None or len(obs) == 0:
                sub.append(POINT_SUBTYPES.index("unknown"))
                continue
            o = obs[int(np.argmin(np.linalg.norm(obs - v, axis=1)))]
            r1 = (a[s] if ends_s[0] > ends_s[1] else b[s]) - v
            r2 = (a[t] if ends_t[0] > ends_t[1] else b[t]) - v
            sub.append(POINT_SUBTYPES.index("corner" if _wedge(o - v, r1, r2) else "edge"))
    return (
        np.asarray(xy, dtype=np.float64).reshape(-1, 2),
        np.asarray(cov, dtype=np.float64).reshape(-1, 2, 2),
        np.asarray(sub, dtype=np.int8),
        pairs,
    )


def snap_ends(
    seg_a: ArrayLike,
    seg_b: ArrayLike,
    lines: ArrayLike,
    vertices: ArrayLike,
    pairs: list[tuple[int, int]],
) -> tuple[FloatArray, FloatArray]:
    """Move the end of each segment nearest to a vertex it meets onto that vertex's foot on
    its line (sonar rarely sees a wall up to its corner; the vertex says where it ends).

    Parameters
    ----------
    seg_a, seg_b : array_like, shape (S, 2)
        End points.
    lines : array_like, shape (S, 2)
        ``(alpha, rho)`` of each segment's line.
    vertices : array_like, shape (V, 2)
        Vertices, each where the segments ``pairs[v]`` meet.

    Returns
    -------
    (a, b) : numpy.ndarray, shape (S, 2) each
    """
    a = np.array(seg_a, dtype=np.float64).reshape(-1, 2)
    b = np.array(seg_b, dtype=np.float64).reshape(-1, 2)
    ln = np.asarray(lines, dtype=np.float64).reshape(-1, 2)
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 2)
    for k, (i, j) in enumerate(pairs):
        for s in (i, j):
            n = np.array([math.cos(ln[s, 0]), math.sin(ln[s, 0])])
            foot = v[k] - (v[k] @ n - ln[s, 1]) * n
            if np.linalg.norm(a[s] - v[k]) <= np.linalg.norm(b[s] - v[k]):
                a[s] = foot
            else:
                b[s] = foot
    return a, b
