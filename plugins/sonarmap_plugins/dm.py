"""dm: directional maximum (paper section 3.3).

The vote grid is thresholded exactly as in VT; then along every direction of
interest (DOI) ray only the cell with the largest count is kept. Ties go to
the median tied cell by position along the ray; for an even number of ties one
of the two middle cells is chosen at random (seeded with ``context.seed``). The
map is the union of the kept cells over all rays (design.md section 4), hence a
subset of the VT map at the same threshold, with the same CDR (paper 4.3).

DOI sources (``DMConfig.doi``): ``auto`` uses the run's rays
(``context.rays``) and falls back to ``estimated`` when the run carries none;
``fixed`` is one direction for the whole grid (the paper's curved surface:
+y); ``wall`` is the per-pose direction recorded by the wall-following planner
(``readings.doi``); ``los`` is each reading's line of sight; ``estimated`` is
computed from the data alone, perpendicular to the direction of largest spread
of the votes around each reading, as the paper suggests in section 3.3.

Registered in pyproject.toml as ``dm = "sonarmap_plugins.dm"`` under the
``sonarmap`` entry point group.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

import sonarmap as sm
from sonarmap.doi import make_rays
from sonarmap.methods import ConfigError, check_ranges, ranged
from sonarmap.shared import shared_ray_cells, shared_vote_grid

__all__ = ["DM", "DMConfig", "directional_maxima", "doi_rays"]

DoiKind = Literal["auto", "fixed", "wall", "los", "estimated"]


@dataclass(frozen=True, slots=True, kw_only=True)
class DMConfig:
    """Parameters of the dm method.

    Attributes
    ----------
    threshold : int, default 4
        Smallest vote count a kept cell may have (the paper's choice, Tables 1, 7);
        at least 1.
    doi : {'auto', 'fixed', 'wall', 'los', 'estimated'}, default 'auto'
        Where the DOI rays come from; ``auto`` is the run's rays
        (``context.rays``), else ``estimated``.
    angle : float, default ``pi / 2``
        Direction of the ``fixed`` rays, in radians (the paper's +y).
    tie : {'median'}, default 'median'
        How equal maxima on a ray are resolved: the median tied cell by
        position along the ray (one of the two middle ones, seeded, for an
        even number), as in paper section 3.3.
    reach : float or None, default None
        How far along each ray DM looks, in metres (``inf``: to the grid
        edge), for the rays DM makes itself (``doi`` other than ``auto`` with
        run rays); ``None`` is :func:`sonarmap.doi.make_rays`' default, the
        reach CDR scores: 3.05 m (the reference sensor's range) for rays from
        a sensor, the grid edge for ``fixed``. The run's rays carry their own.
    """

    threshold: int = ranged(4, lo=1)
    doi: DoiKind = "auto"
    angle: float = ranged(math.pi / 2, lo=-2 * math.pi, hi=2 * math.pi)
    tie: Literal["median"] = "median"
    reach: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.threshold, bool) or not isinstance(self.threshold, numbers.Integral):
            raise ConfigError(f"dm: threshold must be an integer, got {self.threshold!r}")
        object.__setattr__(self, "threshold", int(self.threshold))
        check_ranges(self, "dm")
        if self.doi not in ("auto", "fixed", "wall", "los", "estimated"):
            raise ConfigError(
                f"dm: doi must be one of auto, fixed, wall, los, estimated, got {self.doi!r}"
            )
        if isinstance(self.angle, bool) or not (
            isinstance(self.angle, numbers.Real) and math.isfinite(self.angle)
        ):
            raise ConfigError(f"dm: angle must be a finite number of radians, got {self.angle!r}")
        object.__setattr__(self, "angle", float(self.angle))
        if self.tie != "median":
            raise ConfigError(f"dm: tie must be 'median', got {self.tie!r}")
        if self.reach is not None:
            if isinstance(self.reach, bool) or not (
                isinstance(self.reach, numbers.Real) and self.reach > 0
            ):
                raise ConfigError(
                    f"dm: reach must be a positive length in metres, got {self.reach!r}"
                )
            object.__setattr__(self, "reach", float(self.reach))


def directional_maxima(
    values: ArrayLike,
    offsets: ArrayLike,
    *,
    threshold: int,
    rng: np.random.Generator | int | None = None,
) -> NDArray[np.bool_]:
    """Which cells the directional maximum keeps, for rays given in CSR form.

    Ray ``k`` owns ``values[offsets[k]:offsets[k + 1]]``, ordered by distance
    from its origin. On each ray the cells whose value equals the ray's
    maximum, and is at least ``max(threshold, 1)``, are the candidates; of
    ``n`` candidates at positions ``p_0 < ... < p_{n-1}`` the one of rank
    ``(n - 1) // 2`` is kept when ``n`` is odd, and rank ``n / 2 - 1`` or
    ``n / 2`` (one draw of ``rng.integers(0, 2)`` per ray) when ``n`` is even.

    Parameters
    ----------
    values : array_like of int, shape (C,)
        Vote count of every (ray, cell) entry, in CSR order.
    offsets : array_like of int, shape (K + 1,)
        CSR offsets: ``offsets[0] == 0``, non-decreasing, ``offsets[-1] == C``.
    threshold : int
        Smallest count a kept cell may have.
    rng : numpy.random.Generator or int or None
        Source of the tie-breaking coins; one coin is drawn for every ray, so
        the same seed and rays give the same result.

    Returns
    -------
    numpy.ndarray of bool, shape (C,)
        True for the kept entries, at most one per ray.

    Examples
    --------
    >>> directional_maxima([1, 5, 2, 5, 5], [0, 5], threshold=4).tolist()
    [False, False, False, True, False]
    """
    v = np.asarray(values).reshape(-1)
    off = np.asarray(offsets, dtype=np.int64).reshape(-1)
    if off.size == 0 or off[0] != 0 or off[-1] != v.size or np.any(np.diff(off) < 0):
        raise ValueError("offsets must start at 0, be non-decreasing and end at len(values)")
    gen = np.random.default_rng(rng)
    n_rays = off.size - 1
    coin = gen.integers(0, 2, size=n_rays)
    keep = np.zeros(v.size, dtype=bool)
    if v.size == 0:
        return keep
    counts = np.diff(off)
    nonempty = counts > 0
    seg_max = np.zeros(n_rays, dtype=v.dtype)
    # Empty segments are dropped, so consecutive start indices bound each segment exactly.
    seg_max[nonempty] = np.maximum.reduceat(v, off[:-1][nonempty])
    cand = np.flatnonzero((v == np.repeat(seg_max, counts)) & (v >= max(int(threshold), 1)))
    if cand.size == 0:
        return keep
    # Candidates are few; rank them within their ray (they come in ray order).
    ray = np.searchsorted(off, cand, side="right") - 1
    first = np.concatenate([[True], ray[1:] != ray[:-1]])
    start = np.flatnonzero(first)
    rank = np.arange(cand.size) - np.repeat(start, np.diff(np.append(start, cand.size)))
    n_cand = np.bincount(ray, minlength=n_rays)
    target = (n_cand - 1) // 2 + np.where(n_cand % 2 == 0, coin, 0)
    keep[cand[rank == target[ray]]] = True
    return keep


def doi_rays(
    arcs: sm.ArcSet,
    *,
    kind: DoiKind,
    context: sm.MethodContext,
    angle: float = math.pi / 2,
    reach: float | None = None,
) -> sm.Rays:
    """The DOI rays DM uses for ``kind`` (see :class:`DMConfig`).

    Raises
    ------
    ConfigError
        For ``wall`` or ``los`` without readings in the context, or ``wall``
        with readings that record no DOI.
    """
    if kind == "auto":
        if context.rays is not None:
            return context.rays
        kind = "estimated"
    if kind in ("wall", "los") and context.readings is None:
        raise ConfigError(f"dm: doi={kind!r} needs the run's readings, and the context has none")
    try:
        return make_rays(
            kind, spec=context.spec, readings=context.readings, arcs=arcs, angle=angle, reach=reach
        )
    except ValueError as exc:
        raise ConfigError(f"dm: doi={kind!r}: {exc}") from exc


class DM:
    """Directional maximum (paper section 3.3).

    ``build`` thresholds the vote grid, keeps on every DOI ray the single
    maximum cell (:func:`directional_maxima`) and returns their union, with
    the vote grid as layer ``"votes"``.
    """

    name = "dm"
    kind: Literal["grid"] = "grid"

    def default_config(self) -> DMConfig:
        """The paper's choice: threshold 4, the run's DOI."""
        return DMConfig()

    def build(self, arcs: sm.ArcSet, config: DMConfig, /, *, context: sm.MethodContext) -> sm.Map:
        """Directional maximum of the vote grid of ``arcs``.

        Parameters
        ----------
        arcs : ArcSet
            The ultrasonic arc map.
        config : DMConfig
            Threshold, DOI source and tie rule.
        context : MethodContext
            Raster, the run's rays (for ``doi='auto'``), readings (for
            ``wall``/``los``) and the seed of the tie-breaking coins.

        Returns
        -------
        Map
            Occupied cells and layer ``"votes"`` on ``context.spec``.
        """
        spec = context.spec
        votes = shared_vote_grid(context.shared, arcs, spec)
        rays = doi_rays(
            arcs, kind=config.doi, context=context, angle=config.angle, reach=config.reach
        )
        cells = shared_ray_cells(context.shared, spec, rays)
        keep = directional_maxima(
            votes.ravel()[cells.row * spec.shape[1] + cells.col],
            cells.offsets,
            threshold=config.threshold,
            rng=np.random.default_rng(context.seed),
        )
        grid = np.zeros(spec.shape, dtype=bool)
        grid[cells.row[keep], cells.col[keep]] = True
        return sm.Map(
            grid=grid,
            spec=spec,
            layers={"votes": votes},
            provenance=sm.Provenance.of(self.name, config),
        )


@sm.hookimpl
def sonarmap_register_methods(methods: sm.MethodRegistry) -> None:
    """Register :class:`DM` as method ``dm``."""
    methods.add(DM())
