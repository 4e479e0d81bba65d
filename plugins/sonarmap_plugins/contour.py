"""contour: polar polynomials fitted to a map about a vantage point (the paper's section 5).

Barshan (2007, section 5) proposes fitting "polar polynomials or active,
snake-like contour models to the resulting maps" so that MAE and CDR reduce to
one criterion. This extractor does the first: the map's points are written in
polar form ``(theta, r)`` about a vantage point (``vantage``: the mean robot
position from ``context.readings``, else the centroid of the points; or
``x,y``), sorted by ``theta`` and split into surfaces wherever consecutive
points are more than ``max_gap`` apart in angle or their ranges differ by more
than ``max_jump``. Each surface with at least ``min_points`` points gets a
polynomial ``r(theta)`` of degree ``min(degree, points // 4)`` (the paper fitted
a 9th-order polynomial to its curved surface, section 4.1) by least squares
with ``numpy.polynomial.Polynomial.fit`` (a scaled domain keeps it well
conditioned), refitted once without the points more than ``3`` robust
standard deviations (1.4826 MAD) off. The contour is sampled every ``spacing``
metres of arc and returned as a chain of segments; each chord's ``(alpha,
rho)`` covariance is propagated from the coefficient covariance through its
two end ranges. The single criterion is :func:`sonarmap.feature_scores.ray_error`
(MAE and CDR along the DOI rays folded into one number, in metres); ``sonarmap
features`` and ``evaluate_features`` report it for every extractor.
Registered as ``contour = "sonarmap_plugins.contour"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import Polynomial
from numpy.typing import NDArray

import sonarmap as sm
from sonarmap.extractors import ExtractorContext
from sonarmap.features import FeatureProvenance, FeatureSet, Segments, line_of
from sonarmap.maps import Map
from sonarmap.methods import ConfigError
from sonarmap.registry import ExtractorRegistry

__all__ = ["Contour", "ContourConfig", "polar_contours"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, slots=True, kw_only=True)
class ContourConfig:
    """Parameters of the contour extractor.

    Attributes
    ----------
    degree : int, default 9
        Largest polynomial degree (the paper's 9th order, section 4.1).
    vantage : str, default 'auto'
        ``auto`` (the mean robot position, else the points' centroid) or ``"x,y"`` in metres.
    max_gap : float, default 5 degrees
        Consecutive points further apart in angle start a new surface, in radians.
    max_jump : float, default 0.15
        Consecutive points whose ranges differ by more start a new surface, in metres.
    min_points : int, default 20
        Fewest points of a surface.
    spacing : float, default 0.05
        Chord length of the sampled contour, in metres.
    point_sigma : float, default 0.005
        Smallest range noise of a map point assumed for the covariances, in metres.
    """

    degree: int = 9
    vantage: str = "auto"
    max_gap: float = math.radians(5.0)
    max_jump: float = 0.15
    min_points: int = 20
    spacing: float = 0.05
    point_sigma: float = 0.005

    def __post_init__(self) -> None:
        if self.degree < 0 or self.min_points < 2:
            raise ConfigError("contour: degree must be >= 0 and min_points >= 2")
        for name in ("max_gap", "max_jump", "spacing", "point_sigma"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"contour: {name} must be a positive number, got {v!r}")
        if self.vantage != "auto":
            try:
                x, y = (float(v) for v in self.vantage.split(","))
            except ValueError:
                raise ConfigError(
                    f"contour: vantage must be 'auto' or 'x,y', got {self.vantage!r}"
                ) from None
            if not (math.isfinite(x) and math.isfinite(y)):
                raise ConfigError(f"contour: vantage must be finite, got {self.vantage!r}")


@dataclass(frozen=True, slots=True)
class PolarContour:
    """One surface's fit: ``r(theta)`` about ``vantage`` over ``[theta_lo, theta_hi]``."""

    poly: Polynomial
    cov: FloatArray
    theta_lo: float
    theta_hi: float
    support: IntArray


def _vantage(points: FloatArray, config: ContourConfig, context: ExtractorContext) -> FloatArray:
    if config.vantage != "auto":
        return np.array([float(v) for v in config.vantage.split(",")])
    if context.readings is not None and len(context.readings):
        return np.asarray(context.readings.pose[:, :2].mean(axis=0), dtype=np.float64)
    return np.asarray(points.mean(axis=0), dtype=np.float64)


def _design(poly: Polynomial, theta: FloatArray) -> FloatArray:
    """Rows ``d r / d c_k`` at ``theta`` (the power basis in the scaled domain)."""
    off, scl = poly.mapparms()
    u = off + scl * theta
    return np.vander(u, poly.degree() + 1, increasing=True)


def polar_contours(
    points: FloatArray, vantage: FloatArray, config: ContourConfig
) -> list[PolarContour]:
    """The polar polynomial of each surface of ``points`` about ``vantage``."""
    d = points - vantage
    theta = np.arctan2(d[:, 1], d[:, 0])
    r = np.linalg.norm(d, axis=1)
    order = np.argsort(theta, kind="stable")
    th, rr, idx = theta[order], r[order], order
    # the largest angular gap is where the circle is cut, so a surface never wraps
    if len(th) > 1:
        gaps = np.diff(np.append(th, th[0] + 2 * math.pi))
        cut = int(np.argmax(gaps)) + 1
        th = np.concatenate([th[cut:], th[:cut] + 2 * math.pi])
        rr = np.concatenate([rr[cut:], rr[:cut]])
        idx = np.concatenate([idx[cut:], idx[:cut]])
    breaks = np.flatnonzero(
        (np.diff(th) > config.max_gap) | (np.abs(np.diff(rr)) > config.max_jump)
    )
    out = []
    for sl in np.split(np.arange(len(th)), breaks + 1):
        if len(sl) < config.min_points:
            continue
        t, rad = th[sl], rr[sl]
        deg = min(config.degree, len(sl) // 4)
        poly = Polynomial.fit(t, rad, deg)
        res = rad - poly(t)
        mad = 1.4826 * float(np.median(np.abs(res - np.median(res))))
        keep = np.abs(res) <= max(3 * mad, 3 * config.point_sigma)
        if keep.sum() < config.min_points:
            continue
        t, rad, sup = t[keep], rad[keep], idx[sl][keep]
        poly = Polynomial.fit(t, rad, deg)
        a = _design(poly, t)
        res = rad - poly(t)
        dof = max(len(t) - deg - 1, 1)
        s2 = max(float(res @ res) / dof, config.point_sigma**2)
        cov = np.linalg.pinv(a.T @ a) * s2
        out.append(PolarContour(poly, cov, float(t.min()), float(t.max()), np.sort(sup)))
    return out


class Contour:
    """Polar-polynomial contours of a map about a vantage point (Barshan 2007, section 5)."""

    name = "contour"
    input = "map"

    def default_config(self) -> ContourConfig:
        return ContourConfig()

    def extract(
        self, map_: Map, config: ContourConfig, /, *, context: ExtractorContext
    ) -> FeatureSet:
        """Contours of ``map_``'s points, as chains of segments."""
        p = map_.points()
        a_all, b_all, cov_all, sup_all = [], [], [], []
        if len(p) >= config.min_points:
            v = _vantage(p, config, context)
            for c in polar_contours(p, v, config):
                mean_r = float(np.mean(c.poly(np.linspace(c.theta_lo, c.theta_hi, 16))))
                n = max(math.ceil((c.theta_hi - c.theta_lo) * mean_r / config.spacing), 1)
                th = np.linspace(c.theta_lo, c.theta_hi, n + 1)
                r = c.poly(th)
                xy = v + r[:, None] * np.column_stack([np.cos(th), np.sin(th)])
                dsn = _design(c.poly, th)
                rcov = dsn @ c.cov @ dsn.T  # covariance of the sampled ranges
                for k in range(n):  # chords of one contour: tens
                    a, b = xy[k], xy[k + 1]
                    jac = np.zeros((2, 2))
                    base = np.concatenate(line_of(a, b))
                    for j, (tt, kk) in enumerate(((th[k], k), (th[k + 1], k + 1))):
                        e = np.array([math.cos(tt), math.sin(tt)]) * 1e-6
                        pa, pb = (a + e, b) if j == 0 else (a, b + e)
                        moved = np.concatenate(line_of(pa, pb))
                        diff = moved - base
                        diff[0] = math.remainder(float(diff[0]), 2 * math.pi)
                        jac[:, j] = diff / 1e-6
                        del kk
                    rc = rcov[np.ix_([k, k + 1], [k, k + 1])]
                    a_all.append(a)
                    b_all.append(b)
                    cov_all.append(jac @ rc @ jac.T)
                    sup_all.append(c.support)
        segments = (
            Segments.from_endpoints(a_all, b_all, cov=np.array(cov_all), support=sup_all)
            if a_all
            else Segments.empty()
        )
        prov = FeatureProvenance(
            extractor=self.name,
            params=sm.Provenance.of(self.name, config).params,
            source=f"map:{map_.method}",
            support="points",
        )
        return FeatureSet(provenance=prov, segments=segments)


@sm.hookimpl
def sonarmap_register_extractors(extractors: ExtractorRegistry) -> None:
    extractors.add(Contour())
