"""Landmark tracking: fuse repeated point observations into landmarks with covariances.

This is the only module that imports filterpy. Each landmark is a static
point with a linear Kalman filter over its position (state ``x = (px, py)``,
``F = I``, ``H = I``, process noise ``Q = process_noise * I`` per observation).
An observation ``z`` with covariance ``R`` is associated with the landmark of
smallest squared Mahalanobis distance ``y^T S^-1 y`` (``y = z - x``,
``S = P + Q + R``) if that distance is at most ``gate``; otherwise it starts a
new, tentative landmark. A landmark is confirmed once it has ``confirm_hits``
observations. Association is greedy, in the order the observations arrive
(nearest neighbour with a chi-square gate).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter
from numpy.typing import ArrayLike, NDArray

from sonarmap.maps import Landmarks

__all__ = ["CHI2_2DOF_99", "LandmarkTracker", "TrackerConfig", "track_landmarks"]

FloatArray = NDArray[np.float64]

#: 99 % quantile of the chi-square distribution with 2 degrees of freedom.
CHI2_2DOF_99 = 9.210340371976184


@dataclass(frozen=True, slots=True, kw_only=True)
class TrackerConfig:
    """Parameters of :class:`LandmarkTracker`.

    Attributes
    ----------
    gate : float, default 9.21
        Largest squared Mahalanobis distance (dimensionless) at which an
        observation is associated with a landmark; 9.21 is the 99 % chi-square
        quantile for 2 degrees of freedom.
    confirm_hits : int, default 3
        Observations a landmark needs to be confirmed.
    process_noise : float, default 0.0
        Variance added to each landmark's position per observation, in square
        metres (0 for a truly static landmark).
    """

    gate: float = CHI2_2DOF_99
    confirm_hits: int = 3
    process_noise: float = 0.0

    def __post_init__(self) -> None:
        if not self.gate > 0:
            raise ValueError(f"gate must be positive, got {self.gate!r}")
        if self.confirm_hits < 1:
            raise ValueError(f"confirm_hits must be >= 1, got {self.confirm_hits!r}")
        if not self.process_noise >= 0:
            raise ValueError(f"process_noise must be >= 0, got {self.process_noise!r}")


class LandmarkTracker:
    """Associate point observations with landmarks and refine them by Kalman updates.

    Parameters
    ----------
    config : TrackerConfig, optional
        Gate, confirmation count and process noise.

    Examples
    --------
    >>> import numpy as np
    >>> tr = LandmarkTracker(TrackerConfig(confirm_hits=2))
    >>> cov = np.eye(2) * 1e-4
    >>> [tr.observe([1.0, 2.0], cov), tr.observe([1.004, 2.0], cov), tr.observe([3.0, 0.0], cov)]
    [0, 0, 1]
    >>> lm = tr.landmarks()
    >>> len(lm), np.round(lm.xy[0], 3).tolist(), lm.hits.tolist()
    (1, [1.002, 2.0], [2])
    """

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self._filters: list[KalmanFilter] = []
        self._hits: list[int] = []
        # Dense copies of every landmark's state and covariance, so that the gate is
        # evaluated for all landmarks at once.
        self._x = np.zeros((0, 2))
        self._p = np.zeros((0, 2, 2))

    def __len__(self) -> int:
        return len(self._filters)

    def observe(self, point: ArrayLike, cov: ArrayLike) -> int:
        """Fuse one observation; return the index of the landmark it updated or created.

        Parameters
        ----------
        point : array_like, shape (2,)
            Observed position, in metres.
        cov : array_like, shape (2, 2)
            Its covariance, in square metres (symmetric positive definite).
        """
        z = np.asarray(point, dtype=np.float64).reshape(2)
        r = np.asarray(cov, dtype=np.float64).reshape(2, 2)
        if not (np.all(np.isfinite(z)) and np.all(np.isfinite(r))):
            raise ValueError("observation and covariance must be finite")
        q = self.config.process_noise * np.eye(2)
        if self._x.shape[0]:
            y = z[None, :] - self._x
            s = self._p + q[None] + r[None]
            sol = np.linalg.solve(s, y[:, :, None])[:, :, 0]
            d2 = np.einsum("ij,ij->i", y, sol)
            best = int(np.argmin(d2))
            if d2[best] <= self.config.gate:
                kf = self._filters[best]
                kf.predict(Q=q)
                kf.update(z, R=r)
                self._x[best] = kf.x[:, 0]
                self._p[best] = kf.P
                self._hits[best] += 1
                return best
        kf = KalmanFilter(dim_x=2, dim_z=2)
        kf.x = z.reshape(2, 1).copy()
        kf.P = r.copy()
        kf.F = np.eye(2)
        kf.H = np.eye(2)
        kf.R = r.copy()
        self._filters.append(kf)
        self._hits.append(1)
        self._x = np.vstack([self._x, z[None]])
        self._p = np.concatenate([self._p, r[None]])
        return len(self._filters) - 1

    def landmarks(self, *, confirmed_only: bool = True) -> Landmarks:
        """The landmarks, by default only those with at least ``confirm_hits`` observations."""
        hits = np.asarray(self._hits, dtype=np.int64)
        keep = hits >= self.config.confirm_hits if confirmed_only else np.ones(hits.shape, bool)
        return Landmarks(xy=self._x[keep], cov=self._p[keep], hits=hits[keep])


def track_landmarks(
    points: ArrayLike,
    cov: ArrayLike,
    order: ArrayLike | None = None,
    *,
    config: TrackerConfig | None = None,
) -> Landmarks:
    """Track point observations into confirmed landmarks.

    Parameters
    ----------
    points : array_like, shape (K, 2)
        Observed positions, in metres.
    cov : array_like, shape (K, 2, 2)
        Their covariances, in square metres.
    order : array_like, shape (K,), optional
        Sort key giving the order in which the observations arrived (e.g. time
        or scan number); stable ties; the given order when omitted.
    config : TrackerConfig, optional
        Gate, confirmation count and process noise.

    Returns
    -------
    Landmarks
        Confirmed landmarks with their covariances and hit counts.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    c = np.asarray(cov, dtype=np.float64).reshape(-1, 2, 2)
    if c.shape[0] != p.shape[0]:
        raise ValueError(f"{p.shape[0]} points but {c.shape[0]} covariances")
    idx = (
        np.arange(p.shape[0])
        if order is None
        else np.argsort(np.asarray(order).reshape(p.shape[0]), kind="stable")
    )
    tracker = LandmarkTracker(config)
    for k in idx:
        tracker.observe(p[k], c[k])
    return tracker.landmarks()
