"""Directions of interest (DOI): rays along which DM keeps one cell and CDR is scored.

A DOI is a ray: an origin and a direction (docs/glossary.md). A
:class:`Rays` set is what a run carries, what DM consumes and what CDR scores;
its cells are :func:`sonarmap.grid.ray_cells`. The builders:

- :func:`fixed_rays`: one direction for the whole run, parallel rays one cell
  apart covering the grid (for +y: the grid's columns);
- :func:`pose_rays`: per-pose rays (``wall``: from the robot centre,
  perpendicular to the path, towards the followed wall), densified along the
  path so that neighbouring rays start at most one cell apart;
- :func:`los_rays`: per reading, from the transmitter along its line of sight;
- :func:`estimated_rays`: from the data alone, perpendicular to the direction of
  largest spread of nearby votes (the paper's proposal, section 3.3);
- :func:`make_rays`: the dispatcher a scenario's ``[doi] kind`` goes through.

Every builder but :func:`fixed_rays` (whose rays all cross the grid) drops rays
that have no cell in the grid: such a ray could be neither full nor empty.

**How far a ray reaches** (:attr:`Rays.reach`). A DOI is scored, and DM
inspects it, from its origin out to ``reach`` metres or the grid edge,
whichever comes first. The paper scores a DOI against "the actual profile
revealed by the structured-light data" (section 3.8), whose "operating range
... is from 30.5 cm to 3.05 m" (section 5): beyond 3.05 m from the sensor the
reference reveals nothing, so a direction can be called full or empty only
that far. Rays that start at the sensor (``wall``: the robot centre; ``los``
and ``estimated``: the transmitter) therefore reach :data:`REFERENCE_RANGE`
(3.05 m) by default (:func:`make_rays`); ``fixed`` rays start at the grid's
edge, not at a sensor, and reach across the grid (on the curved surface the
3.05 m from the path lie beyond the grid's far edge anyway). DM uses the same
rays as CDR, which keeps the paper's CDR(DM) = CDR(VT) (section 4.3): a
maximum picked beyond the scored part of a ray would empty a direction that
VT fills. The low-level builders default to ``reach=inf`` (the grid edge).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sonarmap._arrays import frozen
from sonarmap.arcs import ArcSet, arcs_from_readings
from sonarmap.grid import MAX_COORDINATE, GridSpec, ray_cells, vote_grid
from sonarmap.readings import Readings, wrap_angle

__all__ = [
    "DOI_KINDS",
    "REFERENCE_RANGE",
    "Rays",
    "estimated_rays",
    "fixed_rays",
    "los_rays",
    "make_rays",
    "pose_rays",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Rays:
    """A set of directions of interest.

    Attributes
    ----------
    origins : numpy.ndarray, shape (K, 2)
        Ray origins, in metres.
    angles : numpy.ndarray, shape (K,)
        Ray directions, in radians (wrapped to (-pi, pi]).
    kind : str
        Where the rays came from: ``fixed``, ``wall``, ``los`` or ``estimated``.
    reach : numpy.ndarray, shape (K,)
        How far each ray is scored and inspected from its origin, in metres
        (``inf``: to the grid edge, the default). A scalar is broadcast. See
        the module docstring for the paper's reason to stop at 3.05 m.
    """

    origins: FloatArray
    angles: FloatArray
    kind: str = "fixed"
    reach: FloatArray | float = math.inf

    def __post_init__(self) -> None:
        o = frozen(self.origins, dtype=np.float64, reshape=(-1, 2))
        raw = np.asarray(self.angles, dtype=np.float64).reshape(-1)
        if raw.shape[0] != o.shape[0]:
            raise ValueError(f"{o.shape[0]} ray origins but {raw.shape[0]} angles")
        if not (np.all(np.isfinite(o)) and np.all(np.isfinite(raw))):  # before wrapping them
            raise ValueError("ray origins and angles must be finite")
        if o.size and float(np.abs(o).max()) > MAX_COORDINATE:
            raise ValueError(f"ray origins must lie within +/-{MAX_COORDINATE:g} m")
        a = frozen(wrap_angle(raw), copy=None)
        r = np.asarray(self.reach, dtype=np.float64)
        if r.ndim == 0:
            r = np.full(o.shape[0], float(r))
        if r.shape != (o.shape[0],):
            raise ValueError(f"{o.shape[0]} rays but reach has shape {r.shape}")
        if not np.all(r > 0):  # NaN fails too
            raise ValueError("ray reach must be positive (inf: to the grid edge)")
        for name, arr in (("origins", o), ("angles", a), ("reach", frozen(r))):
            object.__setattr__(self, name, arr)

    def __len__(self) -> int:
        return int(self.angles.shape[0])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Rays):
            return NotImplemented
        return (
            self.kind == other.kind
            and np.array_equal(self.origins, other.origins)
            and np.array_equal(self.angles, other.angles)
            and np.array_equal(self.reach, other.reach)
        )

    __hash__ = None  # type: ignore[assignment]

    @property
    def directions(self) -> FloatArray:
        """Unit direction vectors, shape (K, 2)."""
        return np.column_stack([np.cos(self.angles), np.sin(self.angles)])

    def with_reach(self, reach: ArrayLike) -> Rays:
        """The same rays reaching ``reach`` metres (scalar or one per ray; ``inf``: grid edge)."""
        r = np.asarray(reach, dtype=np.float64)
        return Rays(origins=self.origins, angles=self.angles, kind=self.kind, reach=r)


DOI_KINDS = ("fixed", "wall", "los", "estimated")

#: Largest range of the paper's reference sensor, the Nomad's Sensus 500
#: structured light ("from 30.5 cm to 3.05 m", section 5), in metres: how far
#: the DOIs that start at a sensor are scored by default (see the module docstring).
REFERENCE_RANGE = 3.05

#: Direction components smaller than this are taken as zero (as in :func:`ray_cells`).
_SNAP = 1e-12


def _empty(kind: str) -> Rays:
    return Rays(origins=np.zeros((0, 2)), angles=np.zeros(0), kind=kind)


def _hitting(
    spec: GridSpec, origins: FloatArray, angles: FloatArray, reach: float = math.inf
) -> NDArray[np.bool_]:
    """True for the rays that have at least one cell in ``spec`` within ``reach`` (metres).

    A slab test settles almost every ray; rays that only graze the grid's
    boundary are decided by :func:`ray_cells` itself, so the answer is exact.
    """
    n = angles.shape[0]
    if n == 0:
        return np.zeros(0, dtype=bool)
    xmin, ymin, xmax, ymax = spec.bounds
    d = np.column_stack([np.cos(angles), np.sin(angles)])
    d[np.abs(d) < _SNAP] = 0.0
    t0, t1 = np.zeros(n), np.full(n, float(reach))
    miss = np.zeros(n, dtype=bool)
    for axis, lo, hi in ((0, xmin, xmax), (1, ymin, ymax)):
        p, dp = origins[:, axis], d[:, axis]
        moving = dp != 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            ta, tb = (lo - p) / dp, (hi - p) / dp
        t0 = np.where(moving, np.maximum(t0, np.minimum(ta, tb)), t0)
        t1 = np.where(moving, np.minimum(t1, np.maximum(ta, tb)), t1)
        miss |= ~moving & ((p < lo) | (p > hi))
    miss |= t0 > t1
    # Clearly inside: the middle of the clipped segment is well inside the grid.
    margin = 1e-6 * spec.resolution
    mid = origins + (0.5 * (t0 + np.minimum(t1, t0 + 1.0)))[:, None] * d
    clear = ~miss & (t1 - t0 > margin)
    clear &= (mid[:, 0] > xmin + margin) & (mid[:, 0] < xmax - margin)
    clear &= (mid[:, 1] > ymin + margin) & (mid[:, 1] < ymax - margin)
    out = clear.copy()
    unsure = np.flatnonzero(~miss & ~clear)
    if unsure.size:
        cells = ray_cells(spec, Rays(origins=origins[unsure], angles=angles[unsure], reach=reach))
        out[unsure] = np.diff(cells.offsets) > 0
    return out


def fixed_rays(spec: GridSpec, angle: float, *, reach: float = math.inf) -> Rays:
    """One direction for the whole run: parallel rays one cell apart covering the grid.

    The rays are the lines in direction ``angle`` spaced ``spec.resolution``
    apart across the direction, centred on the grid, each starting where it
    enters the grid. Every cell of the grid lies on at least one of them. For
    ``angle = pi / 2`` on an axis-aligned grid they are exactly the grid's
    columns (ray ``k`` starts at the centre of the bottom edge of column ``k``,
    the paper's 300 DOIs on a 300 x 300 grid); for ``0`` they are the rows
    (starting at the left edge); for ``pi`` and ``-pi / 2`` the rows and columns
    run the other way.

    Parameters
    ----------
    spec : GridSpec
        The raster.
    angle : float
        Direction of the rays, in radians.
    reach : float
        How far each ray is scored from where it enters the grid, in metres
        (default: across the grid).

    Returns
    -------
    Rays
        ``kind="fixed"``. Mostly vertical families are ordered by increasing x,
        mostly horizontal ones by increasing y.
    """
    a = float(angle)
    if not math.isfinite(a):
        raise ValueError(f"fixed DOI angle must be finite, got {angle!r}")
    d = np.array([math.cos(a), math.sin(a)])
    d[np.abs(d) < _SNAP] = 0.0
    # Unit normal across the family: +x for mostly vertical rays, +y otherwise.
    nrm = np.array([-d[1], d[0]])
    if (abs(d[1]) > abs(d[0]) and nrm[0] < 0) or (abs(d[1]) <= abs(d[0]) and nrm[1] < 0):
        nrm = -nrm
    xmin, ymin, xmax, ymax = spec.bounds
    corners = np.array([[xmin, ymin], [xmax, ymin], [xmin, ymax], [xmax, ymax]])
    proj = corners @ nrm
    s_lo, s_hi = float(proj.min()), float(proj.max())
    res = spec.resolution
    count = max(1, math.ceil((s_hi - s_lo) / res - 1e-9))
    shift = 0.5 * ((s_hi - s_lo) - count * res)
    if abs(shift) < 1e-9 * res:
        shift = 0.0
    s = s_lo + shift + (np.arange(count) + 0.5) * res
    # Entry point of each line into the grid box: smallest t over the slabs.
    t_in = np.full(count, -np.inf)
    for axis, lo, hi in ((0, xmin, xmax), (1, ymin, ymax)):
        if d[axis] != 0.0:
            p = s * nrm[axis]
            ta, tb = (lo - p) / d[axis], (hi - p) / d[axis]
            t_in = np.maximum(t_in, np.minimum(ta, tb))
    origins = s[:, None] * nrm[None, :] + t_in[:, None] * d[None, :]
    # Axis-aligned families: put the origins exactly on the entry edge.
    for axis in (0, 1):
        if d[axis] == 0.0:
            origins[:, axis] = s * nrm[axis]
        elif d[1 - axis] == 0.0:
            origins[:, axis] = (xmin, ymin)[axis] if d[axis] > 0 else (xmax, ymax)[axis]
    return Rays(origins=origins, angles=np.full(count, a), kind="fixed", reach=reach)


def pose_rays(
    origins: ArrayLike,
    angles: ArrayLike,
    *,
    spec: GridSpec,
    kind: str = "wall",
    reach: float = math.inf,
) -> Rays:
    """Per-pose rays, densified along the path so neighbouring origins are at most one cell apart.

    Between consecutive poses ``i`` and ``i + 1`` that are ``d`` apart,
    ``ceil(d / resolution) - 1`` rays are inserted, their origins interpolated
    linearly and their angles along the shorter way round the circle, so
    neighbouring ray origins are at most ``spec.resolution`` apart. Exact
    repeats of the previous pose are dropped, and so are rays with no cell in
    the grid (they could be neither full nor empty).

    Parameters
    ----------
    origins : array_like, shape (P, 2)
        Ray origins along the path (e.g. the robot centre), in metres.
    angles : array_like, shape (P,)
        Ray directions, in radians (e.g. perpendicular to the path, towards the
        wall being followed).
    spec : GridSpec
        The raster (its resolution sets the density).
    kind : str
        The kind recorded on the rays, ``"wall"`` by default.
    reach : float
        How far each ray is scored, in metres (default: to the grid edge).

    Returns
    -------
    Rays
        The densified rays, in path order.
    """
    o = np.asarray(origins, dtype=np.float64)
    a = np.asarray(angles, dtype=np.float64).reshape(-1)
    if o.ndim != 2 or o.shape[1] != 2:
        raise ValueError(f"pose ray origins must have shape (P, 2), got {o.shape}")
    if a.shape[0] != o.shape[0]:
        raise ValueError(f"{o.shape[0]} pose ray origins but {a.shape[0]} angles")
    if not (np.all(np.isfinite(o)) and np.all(np.isfinite(a))):
        raise ValueError("pose ray origins and angles must be finite")
    if o.shape[0] == 0:
        return _empty(kind)
    a = wrap_angle(a)
    keep = np.ones(o.shape[0], dtype=bool)
    keep[1:] = np.any(o[1:] != o[:-1], axis=1) | (a[1:] != a[:-1])
    o, a = o[keep], a[keep]
    step = np.linalg.norm(np.diff(o, axis=0), axis=1)
    sub = np.maximum(np.ceil(step / spec.resolution).astype(np.int64), 1)
    seg = np.repeat(np.arange(sub.shape[0]), sub)
    frac = (np.arange(seg.shape[0]) - np.repeat(np.cumsum(sub) - sub, sub)) / sub[seg]
    turn = wrap_angle(a[1:] - a[:-1])
    dense_o = np.concatenate([o[seg] + frac[:, None] * (o[seg + 1] - o[seg]), o[-1:]])
    dense_a = np.concatenate([a[seg] + frac * turn[seg], a[-1:]])
    hits = _hitting(spec, dense_o, wrap_angle(dense_a), reach)
    return Rays(origins=dense_o[hits], angles=dense_a[hits], kind=kind, reach=reach)


def los_rays(readings: Readings, *, spec: GridSpec, reach: float = math.inf) -> Rays:
    """One ray per valid reading, from the transmitter along its line of sight.

    The paper's practical DOI (section 3.3): the direction the transmitter
    faces when it hears an echo. Rays with identical origin and angle (the
    same transducer at the same pose) are kept once, in first-seen order;
    rays with no cell in the grid are dropped.

    Parameters
    ----------
    readings : Readings
        The readings; only valid ones (``readings.valid``) give rays.
    spec : GridSpec
        The raster.
    reach : float
        How far each ray is scored, in metres (default: to the grid edge).

    Returns
    -------
    Rays
        ``kind="los"``.
    """
    pose = readings.tx_pose[readings.valid]
    if pose.shape[0] == 0:
        return _empty("los")
    _, first = np.unique(pose, axis=0, return_index=True)
    pose = pose[np.sort(first)]
    hits = _hitting(spec, pose[:, :2], pose[:, 2], reach)
    return Rays(origins=pose[hits, :2], angles=pose[hits, 2], kind="los", reach=reach)


def _window_moments(
    weights: FloatArray, spec: GridSpec, centres: FloatArray, radius: float
) -> FloatArray:
    """Moments of ``weights`` over the cells whose centres lie within ``radius`` of each centre.

    Returns an array of shape (M, 6): ``sum w``, ``sum w x``, ``sum w y``,
    ``sum w x^2``, ``sum w x y``, ``sum w y^2``, with ``x``, ``y`` the cell
    centres in cells relative to each window's centre cell. Each disc is cut
    into row spans summed with per-row prefix sums, so the cost is one pass
    over the grid plus ``O(radius / resolution)`` per window.
    """
    rows, cols = spec.shape
    m = centres.shape[0]
    out = np.zeros((m, 6))
    if m == 0:
        return out
    # Per-row prefix sums (along columns) of w, w*c, w*c^2 and, per row, the
    # factors r and r^2 are applied after the span sums.
    c = np.arange(cols, dtype=np.float64)
    pre = np.zeros((3, rows, cols + 1))
    np.cumsum(weights, axis=1, out=pre[0, :, 1:])
    np.cumsum(weights * c, axis=1, out=pre[1, :, 1:])
    np.cumsum(weights * c * c, axis=1, out=pre[2, :, 1:])
    ox, oy = spec.origin
    gx = (centres[:, 0] - ox) / spec.resolution - 0.5  # centre in cell-index units
    gy = (centres[:, 1] - oy) / spec.resolution - 0.5
    rr = radius / spec.resolution
    cc0 = np.rint(gx)
    rc0 = np.rint(gy)
    span = math.floor(rr) + 2
    offs = np.arange(-span, span + 1, dtype=np.float64)
    win = np.repeat(np.arange(m), offs.shape[0])
    r = np.floor(gy)[win] + np.tile(offs, m)
    dy = r - gy[win]
    half2 = rr * rr - dy * dy
    ok = (half2 >= 0) & (r >= 0) & (r < rows)
    win, r, half2 = win[ok], r[ok].astype(np.int64), half2[ok]
    half = np.sqrt(half2)
    c_lo = np.maximum(np.ceil(gx[win] - half), 0).astype(np.int64)
    c_hi = np.minimum(np.floor(gx[win] + half), cols - 1).astype(np.int64)
    ok = c_lo <= c_hi
    win, r, c_lo, c_hi = win[ok], r[ok], c_lo[ok], c_hi[ok]
    s0 = pre[0, r, c_hi + 1] - pre[0, r, c_lo]
    s1 = pre[1, r, c_hi + 1] - pre[1, r, c_lo]
    s2 = pre[2, r, c_hi + 1] - pre[2, r, c_lo]
    # Shift to window-local coordinates: x = c - cc0, y = r - rc0.
    x0 = cc0[win]
    y = r - rc0[win]
    sx = s1 - x0 * s0
    sxx = s2 - 2.0 * x0 * s1 + x0 * x0 * s0
    parts = (s0, sx, y * s0, sxx, y * sx, y * y * s0)
    for k, v in enumerate(parts):
        out[:, k] = np.bincount(win, weights=v, minlength=m)
    return out


def estimated_rays(
    arcs: ArcSet,
    spec: GridSpec,
    *,
    radius: float = 0.15,
    min_votes: int = 1,
    reach: float = math.inf,
) -> Rays:
    """DOIs estimated from the data alone (the paper's proposal, section 3.3).

    For each arc, the votes of :func:`vote_grid` in the cells whose centres lie
    within ``radius`` of the arc's midpoint (cells with fewer than ``min_votes``
    votes are ignored) are treated as a weighted point cloud of cell centres.
    Its principal axis (the eigenvector of the largest eigenvalue of the
    vote-weighted covariance, at angle ``0.5 * atan2(2 s_xy, s_xx - s_yy)``) is
    the direction of largest spread, i.e. the local run of the surface; the DOI
    is perpendicular to it. The ray starts at the arc's transmitter and points
    to the arc's side: its sign is chosen so that it points from the
    transmitter towards the arc's midpoint. Where the window holds no votes or
    the spread is isotropic, the line of sight from the transmitter to the
    midpoint is used instead. Rays with no cell in the grid are dropped.

    The estimate needs data on both sides of the midpoint: on a straight wall
    seen with an 8 degree squint it is within 3 degrees of the normal along
    the observed stretch (median below 1 degree) but drifts towards the arcs'
    own direction within about ``2 * radius`` of the stretch's ends.

    Parameters
    ----------
    arcs : ArcSet
        The arcs (one ray per arc, in arc order, before dropping).
    spec : GridSpec
        The raster the votes are counted on.
    radius : float
        Radius of the window around each arc's midpoint, in metres.
    min_votes : int
        Cells with fewer votes do not take part.
    reach : float
        How far each ray is scored, in metres (default: to the grid edge).

    Returns
    -------
    Rays
        ``kind="estimated"``.
    """
    if not (math.isfinite(radius) and radius > 0):
        raise ValueError(f"estimated DOI radius must be positive, got {radius!r}")
    if len(arcs) == 0:
        return _empty("estimated")
    votes = vote_grid(arcs, spec).astype(np.float64)
    weights = np.where(votes >= min_votes, votes, 0.0)
    mid = arcs.midpoints()
    mom = _window_moments(weights, spec, mid, radius)
    s0 = mom[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        mx, my = mom[:, 1] / s0, mom[:, 2] / s0
        cxx = mom[:, 3] / s0 - mx * mx
        cxy = mom[:, 4] / s0 - mx * my
        cyy = mom[:, 5] / s0 - my * my
    spread = 0.5 * np.arctan2(2.0 * cxy, cxx - cyy)
    aniso = np.hypot(cxx - cyy, 2.0 * cxy)
    sight = mid - arcs.tx_xy
    los = np.arctan2(sight[:, 1], sight[:, 0])
    ok = (s0 > 0) & np.isfinite(aniso) & (aniso > 1e-9 * np.maximum(cxx + cyy, 1e-300))
    angle = np.where(ok, spread + 0.5 * np.pi, los)
    toward = np.cos(angle) * sight[:, 0] + np.sin(angle) * sight[:, 1]
    angle = wrap_angle(np.where(toward < 0, angle + np.pi, angle))
    hits = _hitting(spec, arcs.tx_xy, angle, reach)
    return Rays(origins=arcs.tx_xy[hits], angles=angle[hits], kind="estimated", reach=reach)


def make_rays(
    kind: str,
    *,
    spec: GridSpec,
    readings: Readings | None = None,
    arcs: ArcSet | None = None,
    angle: float | None = None,
    origins: ArrayLike | None = None,
    angles: ArrayLike | None = None,
    reach: float | None = None,
) -> Rays:
    """Build the DOI rays of one kind (docs/glossary.md).

    Parameters
    ----------
    kind : str
        ``fixed`` (needs ``angle``), ``wall`` (needs ``origins`` and ``angles``,
        or ``readings`` with a recorded ``doi``: robot centres and DOIs at the
        firings), ``los`` (needs ``readings``) or ``estimated`` (needs ``arcs``,
        or ``readings`` to make them with :func:`arcs_from_readings`).
    spec : GridSpec
        The raster.
    readings, arcs, angle, origins, angles
        The inputs the kind needs (angles in radians, origins in metres).
    reach : float, optional
        How far the rays are scored, in metres (``inf``: to the grid edge). By
        default :data:`REFERENCE_RANGE` (3.05 m, the paper's reference
        sensor) for the rays that start at a sensor (``wall``, ``los``,
        ``estimated``) and the grid edge for ``fixed`` (see the module docstring).

    Raises
    ------
    ValueError
        For an unknown kind, or when the input the kind needs is missing.
    """
    if reach is not None and not reach > 0:
        raise ValueError(f"DOI reach must be positive (inf: to the grid edge), got {reach!r}")
    if kind == "fixed":
        if angle is None:
            raise ValueError("fixed DOI rays need angle= (the direction, in radians)")
        return fixed_rays(spec, angle, reach=math.inf if reach is None else reach)
    far = REFERENCE_RANGE if reach is None else float(reach)
    if kind == "wall":
        if origins is not None and angles is not None:
            return pose_rays(origins, angles, spec=spec, kind="wall", reach=far)
        if origins is not None or angles is not None:
            missing = "angles=" if angles is None else "origins="
            raise ValueError(f"wall DOI rays need {missing} as well")
        if readings is None:
            raise ValueError(
                "wall DOI rays need origins= and angles= (or readings= with a recorded doi)"
            )
        known = np.isfinite(readings.doi)
        if not np.any(known):
            raise ValueError("wall DOI rays need origins= and angles=: the readings record no doi")
        return pose_rays(
            readings.pose[known, :2], readings.doi[known], spec=spec, kind="wall", reach=far
        )
    if kind == "los":
        if readings is None:
            raise ValueError("los DOI rays need readings=")
        return los_rays(readings, spec=spec, reach=far)
    if kind == "estimated":
        if arcs is None:
            if readings is None:
                raise ValueError("estimated DOI rays need arcs= (or readings= to make them)")
            arcs = arcs_from_readings(readings)
        return estimated_rays(arcs, spec, reach=far)
    raise ValueError(f"unknown DOI kind {kind!r}; choose from: {', '.join(DOI_KINDS)}")
