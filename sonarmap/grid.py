"""Stage 2a of the pipeline: grids, rasterized on demand.

A :class:`GridSpec` fixes the raster: ``grid[row, col]``, rows grow with +y,
the origin is the lower-left corner of cell (0, 0), cells are square.
``spec.rowcol(x, y)`` and ``spec.xy(row, col)`` are the only conversions, and
``imshow(grid, origin="lower", extent=spec.extent)`` draws a grid right.

Besides the spec this module holds the shared raster machinery every grid
method builds on:

- :func:`arc_cells` and :func:`vote_grid`: the cells each arc passes through
  and the paper's UAM array (section 3.2), the number of distinct arcs per cell;
- :func:`ray_cells`: the cells each direction of interest passes through (a
  supercover line), in CSR layout, for DM and the CDR criterion.

All of it is vectorised over arcs and rays; there is no Python loop over arcs,
rays, samples or cells.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sonarmap import _supercover_jit
from sonarmap._arrays import frozen
from sonarmap.errors import GridError

if TYPE_CHECKING:
    from sonarmap.arcs import ArcSet
    from sonarmap.doi import Rays

__all__ = [
    "MAX_COORDINATE",
    "ArcCells",
    "CellRule",
    "GridSpec",
    "RayCells",
    "arc_cells",
    "arc_cells_few",
    "ray_cells",
    "vote_grid",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


#: Largest coordinate a grid may have, in metres: beyond it float64 keeps too few
#: digits of a centimetre for the geometry (GEOS) to be exact.
MAX_COORDINATE = 1e7


def _finite_pair(value: object) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in value)  # type: ignore[attr-defined]
    except (TypeError, ValueError):
        raise GridError(f"GridSpec origin must be two numbers (x, y), got {value!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise GridError(f"GridSpec origin must be finite, got {value!r}")
    return x, y


@dataclass(frozen=True, slots=True, kw_only=True)
class GridSpec:
    """A square-cell raster over the plane.

    Attributes
    ----------
    origin : tuple of float
        World ``(x, y)`` of the lower-left corner of cell (0, 0), in metres.
    resolution : float
        Cell side, in metres.
    shape : tuple of int
        ``(rows, cols)``; rows run along +y, columns along +x.
    """

    origin: tuple[float, float]
    resolution: float
    shape: tuple[int, int]

    def __post_init__(self) -> None:
        ox, oy = _finite_pair(self.origin)
        if max(abs(ox), abs(oy)) > MAX_COORDINATE:
            raise GridError(
                f"GridSpec origin must lie within +/-{MAX_COORDINATE:g} m, got {(ox, oy)!r}"
            )
        res = self.resolution
        if isinstance(res, bool) or not isinstance(res, int | float | np.integer | np.floating):
            raise GridError(f"GridSpec resolution must be a number of metres, got {res!r}")
        if not (math.isfinite(res) and res > 0):
            raise GridError(f"GridSpec resolution must be positive and finite, got {res!r}")
        shape = self.shape
        if not isinstance(shape, tuple | list) or len(shape) != 2:
            raise GridError(f"GridSpec shape must be (rows, cols), got {shape!r}")
        for v in shape:
            whole = isinstance(v, int | np.integer) or (
                isinstance(v, float | np.floating) and float(v).is_integer()
            )
            if isinstance(v, bool) or not whole:
                raise GridError(f"GridSpec shape must hold integers, got {shape!r}")
        rows, cols = (int(v) for v in shape)
        if rows < 1 or cols < 1:
            raise GridError(f"GridSpec shape must be positive, got {shape!r}")
        from sonarmap.budget import check_memory, grid_bytes

        check_memory(grid_bytes(rows * cols), f"a grid of {rows} x {cols} cells")
        object.__setattr__(self, "origin", (ox, oy))
        object.__setattr__(self, "resolution", float(res))
        object.__setattr__(self, "shape", (rows, cols))

    @classmethod
    def from_bounds(cls, bounds: tuple[float, float, float, float], resolution: float) -> GridSpec:
        """The smallest grid of ``resolution`` cells covering ``(xmin, ymin, xmax, ymax)``.

        The origin is ``(xmin, ymin)``; the shape is rounded up so the grid covers
        the bounds (a bound that is a whole number of cells away is not padded).
        """
        xmin, ymin, xmax, ymax = (float(b) for b in bounds)
        if not (xmax > xmin and ymax > ymin):
            raise GridError(f"bounds must have xmax > xmin and ymax > ymin, got {bounds!r}")
        res = float(resolution)
        if not (math.isfinite(res) and res > 0):
            raise GridError(f"GridSpec resolution must be positive and finite, got {resolution!r}")
        if not all(math.isfinite(b) for b in (xmin, ymin, xmax, ymax)):
            raise GridError(f"bounds must be finite, got {bounds!r}")
        cells = ((xmax - xmin) / res + 1) * ((ymax - ymin) / res + 1)
        from sonarmap.budget import check_memory, grid_bytes

        check_memory(grid_bytes(cells), f"a grid of {cells:.3g} cells of {res:g} m")
        cols = max(1, math.ceil((xmax - xmin) / res - 1e-9))
        rows = max(1, math.ceil((ymax - ymin) / res - 1e-9))
        return cls(origin=(xmin, ymin), resolution=res, shape=(rows, cols))

    @property
    def size(self) -> int:
        """Number of cells."""
        return self.shape[0] * self.shape[1]

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of the grid, in metres."""
        ox, oy = self.origin
        return (ox, oy, ox + self.shape[1] * self.resolution, oy + self.shape[0] * self.resolution)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` for matplotlib's ``imshow(..., origin="lower")``."""
        xmin, ymin, xmax, ymax = self.bounds
        return (xmin, xmax, ymin, ymax)

    def rowcol(self, x: ArrayLike, y: ArrayLike) -> tuple[IntArray, IntArray]:
        """Row and column of the cells holding world points (may lie outside the grid)."""
        ox, oy = self.origin
        col = np.floor((np.asarray(x, dtype=np.float64) - ox) / self.resolution)
        row = np.floor((np.asarray(y, dtype=np.float64) - oy) / self.resolution)
        return row.astype(np.int64), col.astype(np.int64)

    def xy(self, row: ArrayLike, col: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """World coordinates of cell centres, in metres."""
        ox, oy = self.origin
        x = ox + (np.asarray(col, dtype=np.float64) + 0.5) * self.resolution
        y = oy + (np.asarray(row, dtype=np.float64) + 0.5) * self.resolution
        return x, y

    def inside(self, row: ArrayLike, col: ArrayLike) -> NDArray[np.bool_]:
        """True where ``(row, col)`` is a cell of the grid."""
        r, c = np.asarray(row), np.asarray(col)
        return np.asarray((r >= 0) & (r < self.shape[0]) & (c >= 0) & (c < self.shape[1]))

    def cell_centers(self) -> FloatArray:
        """Centres of all cells, shape (rows, cols, 2), in metres."""
        rows, cols = np.indices(self.shape)
        x, y = self.xy(rows, cols)
        return np.stack([x, y], axis=-1)


# ---------------------------------------------------------------------------- arcs -> cells


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class ArcCells:
    """The unique ``(arc, cell)`` pairs of an arc set inside a grid.

    Attributes
    ----------
    arc : numpy.ndarray of int64, shape (K,)
        Arc index of each pair. The cells of one arc are contiguous and ordered
        along the arc (increasing ``phi``, by the first sample that fell in each).
    row, col : numpy.ndarray of int64, shape (K,)
        The cells, all inside the grid; no pair is repeated.
    """

    arc: IntArray
    row: IntArray
    col: IntArray

    def __post_init__(self) -> None:
        arrays = {
            n: frozen(getattr(self, n), dtype=np.int64, reshape=-1) for n in ("arc", "row", "col")
        }
        if len({a.shape for a in arrays.values()}) != 1:
            shapes = {n: a.shape for n, a in arrays.items()}
            raise ValueError(f"ArcCells arrays must have equal lengths, got {shapes}")
        for name, arr in arrays.items():
            object.__setattr__(self, name, arr)

    def __len__(self) -> int:
        return int(self.arc.shape[0])


#: Arcs sampled at a time by the ``"chain"`` rule of :func:`arc_cells` and :func:`vote_grid`.
_CHUNK_ARCS = 2048
#: Largest number of candidate grid-line crossings handled at a time by the supercover.
_CHUNK_CROSSINGS = 400_000
#: Crossings of one arc closer than this along it, in cells, are one crossing:
#: an arc through a grid vertex goes straight to the diagonal cell, and a cell
#: the arc enters for less than this length may be left out.
_ARC_TOL = 1e-9

#: A stretch shorter than _ARC_TOL whose middle is this close to a grid vertex
#: (in cells, along both axes) is the arc passing through the vertex.
_VERTEX_NEAR = 1e-7

#: The two rules that turn an arc into cells.
CellRule = Literal["supercover", "chain"]


def _check_rule(cells: str, spec: GridSpec, spacing: float | None) -> float:
    """Validate ``cells`` and ``spacing``; the sample spacing for ``"chain"`` (0 otherwise)."""
    if cells == "supercover":
        if spacing is not None:
            raise ValueError("spacing applies to cells='chain' only; the supercover is exact")
        return 0.0
    if cells != "chain":
        raise ValueError(f"cells must be 'supercover' or 'chain', got {cells!r}")
    return _check_spacing(spec, spacing)


def _check_spacing(spec: GridSpec, spacing: float | None) -> float:
    step = spec.resolution / 2.0 if spacing is None else float(spacing)
    if not (math.isfinite(step) and 0.0 < step < spec.resolution):
        raise ValueError(
            f"spacing must be in (0, resolution={spec.resolution!r}) so that an arc's "
            f"cells stay 8-connected, got {spacing!r}"
        )
    return step


def _check_keys(arcs: ArcSet, spec: GridSpec) -> None:
    if len(arcs) * spec.size >= 2**62:
        raise ValueError(f"{len(arcs)} arcs on a {spec.shape} grid overflow the int64 cell keys")


def _chain_keys(arcs: ArcSet, spec: GridSpec, step: float) -> IntArray:
    """Keys ``arc * size + row * cols + col`` of the cells hit by samples, in sample order.

    Cells outside the grid are dropped and runs of equal consecutive keys are
    collapsed; an arc that leaves a cell and comes back still repeats its key.
    """
    parts = list(_chain_key_chunks(arcs, spec, step))
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)


def _chain_key_chunks(arcs: ArcSet, spec: GridSpec, step: float) -> Iterator[IntArray]:
    """:func:`_chain_keys` chunk by chunk (no arc's keys span two chunks)."""
    if len(arcs) == 0:
        return
    _check_keys(arcs, spec)
    # Arcs go in chunks of about _CHUNK_ARCS, so the sample buffers stay small
    # and are reused (cold page faults on one huge buffer cost more than the work).
    for lo in range(0, len(arcs), _CHUNK_ARCS):
        samples = arcs.sample(step, index=np.arange(lo, min(lo + _CHUNK_ARCS, len(arcs))))
        row, col = spec.rowcol(samples.points[:, 0], samples.points[:, 1])
        inside = spec.inside(row, col)
        key = samples.arc[inside] * spec.size + row[inside] * spec.shape[1] + col[inside]
        if key.shape[0]:
            change = np.empty(key.shape[0], dtype=bool)
            change[0] = True
            np.not_equal(key[1:], key[:-1], out=change[1:])
            yield key[change]


def _arc_boxes(arcs: ArcSet, spec: GridSpec) -> tuple[NDArray[Any], ...]:
    """Exact bounding box of each arc in cell units, and where it turns.

    Returns ``(umin, umax, vmin, vmax, turn_u, turn_v, up_u, up_v)``:
    ``turn_u`` is True where an extreme of ``x`` lies on the arc (else the arc
    is monotone in ``x``, rising where ``up_u``), and likewise for ``y``.

    The box is spanned by the arc's end points and by those of the curve's four
    extreme points (leftmost, rightmost, lowest, highest) that lie on the arc.
    In the centred form ``P(t) = C + a cos t e1 + b sin t e2`` of the ellipse
    (``e1`` along the focal axis), ``x`` peaks at ``C + (Rx, f**2 sin cos / Rx)``
    with ``Rx = hypot(a cos alpha, b sin alpha)``, and ``y`` likewise.

    The arithmetic is :meth:`ArcSet.points_at` and :meth:`ArcSet.contains_angle`'s,
    element for element (so the same bits), on 1-D columns with the end points and
    the extreme points stacked: a few passes over the arcs instead of dozens.
    """
    m = len(arcs)
    out = tuple(np.empty(m) for _ in range(4)) + tuple(np.empty(m, dtype=bool) for _ in range(4))
    ellipse = arcs._has_ellipse()
    cols = (
        arcs.semi_major, arcs.focal_half, arcs.semi_minor_sq, arcs.axis_angle, arcs.tx_xy[:, 0],
        arcs.tx_xy[:, 1], arcs.rx_xy[:, 0], arcs.rx_xy[:, 1], arcs.phi_lo, arcs.phi_hi,
    )  # fmt: skip
    for lo in range(0, m, _BOX_BLOCK):  # blocks of arcs: the temporaries stay in cache
        sl = slice(lo, min(lo + _BOX_BLOCK, m))
        for dst, src in zip(out, _block_boxes(tuple(c[sl] for c in cols), spec, ellipse)):
            dst[sl] = src
    return out


#: Arcs :func:`_arc_boxes` handles at a time.
_BOX_BLOCK = 1 << 13


def _block_boxes(
    cols: tuple[FloatArray, ...], spec: GridSpec, ellipse: bool
) -> tuple[NDArray[Any], ...]:
    """:func:`_arc_boxes` of one block of arcs, from their columns ``(a, f, b**2, alpha,
    tx, ty, rx, ry, phi_lo, phi_hi)`` (``ellipse``: whether the whole arc set has an
    ellipse, as :meth:`ArcSet.radius_at` asks)."""
    a, f, b2, alpha, tx, ty, rx, ry, phi_lo, phi_hi = cols
    m = a.shape[0]
    ox, oy = spec.origin
    res = spec.resolution
    ca, sa = np.cos(alpha), np.sin(alpha)
    b = np.sqrt(b2)
    cx, cy = (tx + rx) / 2.0, (ty + ry) / 2.0
    shear = f * f * sa * ca
    rx_amp = np.hypot(a * ca, b * sa)
    ry_amp = np.hypot(a * sa, b * ca)
    # ArcSet.points_at(phi_lo) and (phi_hi): rows 0 and 1.
    ends = np.stack((phi_lo, phi_hi))
    rho = b2 / (a - f * np.cos(ends - alpha)) if ellipse else a
    u_end = np.broadcast_to((tx + rho * np.cos(ends) - ox) / res, (2, m))
    v_end = np.broadcast_to((ty + rho * np.sin(ends) - oy) / res, (2, m))
    # The four extreme points, rows 0..3 (x largest, x smallest, y largest, y smallest).
    nshear = -shear
    px = cx + np.stack((rx_amp, -rx_amp, shear / ry_amp, nshear / ry_amp))
    py = cy + np.stack((shear / rx_amp, nshear / rx_amp, ry_amp, -ry_amp))
    # ArcSet.contains_angle of their bearings (wrap_angle, then the interval test).
    rel = np.pi - np.mod(np.pi - (np.arctan2(py - ty, px - tx) - phi_lo), 2.0 * np.pi)
    rel = np.where(rel < -1e-12, rel + 2.0 * np.pi, np.maximum(rel, 0.0))
    on = rel <= (phi_hi - phi_lo) + 1e-12
    uu = np.concatenate((u_end, np.where(on[:2], (px[:2] - ox) / res, u_end[0])))
    vv = np.concatenate((v_end, np.where(on[2:], (py[2:] - oy) / res, v_end[0])))
    return (
        uu.min(axis=0), uu.max(axis=0), vv.min(axis=0), vv.max(axis=0),
        on[0] | on[1], on[2] | on[3], u_end[1] > u_end[0], v_end[1] > v_end[0],
    )  # fmt: skip


def _lines_within(lo: FloatArray, hi: FloatArray, n: int) -> tuple[IntArray, IntArray]:
    """First grid line strictly inside ``(lo, hi)`` and how many, limited to lines ``0..n``."""
    first = np.maximum(np.floor(lo).astype(np.int64) + 1, 0)
    last = np.minimum(np.ceil(hi).astype(np.int64) - 1, n)
    return first, np.maximum(last - first + 1, 0)


def _ragged(first: IntArray, count: IntArray) -> tuple[IntArray, IntArray]:
    """``(owner, value)`` listing ``first[k], first[k] + 1, ...`` (``count[k]`` values) per k."""
    owner = np.repeat(np.arange(first.shape[0]), count)
    start = np.cumsum(count) - count
    return owner, first[owner] + np.arange(owner.shape[0]) - start[owner]


def _on_curve(
    arcs: ArcSet, fc: FloatArray, fs: FloatArray, wx: FloatArray, wy: FloatArray, k: IntArray
) -> tuple[FloatArray, FloatArray]:
    """Points ``(x, y)`` of arcs ``k`` in unit directions ``(wx, wy)`` from their transmitters."""
    if np.any(fc) or np.any(fs):
        rho = arcs.semi_minor_sq[k] / (arcs.semi_major[k] - (wx * fc[k] + wy * fs[k]))
    else:  # circles only: rho = a
        rho = arcs.semi_major[k]
    # Column gathers: ``tx_xy[:, 0].take(k)`` is many times faster than ``tx_xy[k, 0]``.
    return arcs.tx_xy[:, 0].take(k) + rho * wx, arcs.tx_xy[:, 1].take(k) + rho * wy


def _unit(x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
    n = np.sqrt(x * x + y * y)
    return x / n, y / n


def _along_arcs(owner: IntArray, p: FloatArray) -> IntArray:
    """The order that sorts crossings by arc (``owner``), then along each arc by the
    pseudo-angle ``p`` in [0, 2]; stable (equal ``p`` of one arc stay in input order).

    One sort of the keys ``4 owner + p`` (runs of sorted keys: timsort) orders the arcs,
    since ``p <= 2 < 4``; it rounds away the last bits of ``p``, though (``ulp(4 owner)``,
    about ``owner * 9e-16``), so crossings of an arc far into a chunk that are closer than
    that would keep their input order, and an identical arc would get other cells at
    another place in the set. The runs of equal keys (rare) are sorted again by ``p``
    itself, which gives the exact order. The compiled kernel sorts each arc by ``p``
    alone: the same order.
    """
    key = owner * 4.0 + p
    order = np.argsort(key, kind="stable")
    sk = key[order]
    tie = sk[1:] == sk[:-1]
    if tie.any():
        run = np.concatenate(([0], np.cumsum(~tie)))  # equal keys: one run number
        member = np.zeros(order.shape[0], dtype=bool)
        member[1:] |= tie
        member[:-1] |= tie
        at = np.flatnonzero(member)
        sub = order[at]
        order[at] = sub[np.lexsort((p[sub], run[at]))]
    return np.asarray(order)


def _supercover_chunk(arcs: ArcSet, spec: GridSpec, boxes: tuple[NDArray[Any], ...]) -> IntArray:
    """Keys ``arc * size + cell`` of the supercover cells of ``arcs`` (local arc index).

    Keys are grouped by arc and ordered along it; an arc that leaves a cell and
    comes back repeats the key. Angles are carried as unit vectors (no
    trigonometry per crossing): a crossing is the direction ``w`` from the
    transmitter, ordered along the arc by a pseudo-angle from ``phi_lo``.
    """
    m = len(arcs)
    rows, cols = spec.shape
    ox, oy = spec.origin
    res = spec.resolution
    a, f, b2, alpha = arcs.semi_major, arcs.focal_half, arcs.semi_minor_sq, arcs.axis_angle
    fc, fs = f * np.cos(alpha), f * np.sin(alpha)
    tx, ty = arcs.tx_xy[:, 0], arcs.tx_xy[:, 1]
    span = arcs.phi_hi - arcs.phi_lo
    cl, sl = np.cos(arcs.phi_lo), np.sin(arcs.phi_lo)
    ch, sh = np.cos(arcs.phi_hi), np.sin(arcs.phi_hi)
    umin, umax, vmin, vmax, turn_u, turn_v, up_u, up_v = boxes
    # Where P(phi) = T + rho(phi) (cos phi, sin phi) meets x = X (d = X - Tx):
    #   (b2 + d fc) cos phi + d fs sin phi = d a,
    # and y = Y (e = Y - Ty):  e fc cos phi + (b2 + e fs) sin phi = e a.
    # Each is A cos phi + B sin phi = C: with S = sqrt(A**2 + B**2 - C**2) the
    # roots have (cos, sin) along (A C + B S, B C - A S) and (A C - B S, B C + A S),
    # none where S is not real.
    xk, xline = _ragged(*_lines_within(umin, umax, cols))
    yk, yline = _ragged(*_lines_within(vmin, vmax, rows))
    d = ox + xline * res - tx[xk]
    e = oy + yline * res - ty[yk]
    owner = np.concatenate([xk, yk])
    ca = np.concatenate([b2[xk] + d * fc[xk], e * fc[yk]])
    cb = np.concatenate([d * fs[xk], b2[yk] + e * fs[yk]])
    cc = np.concatenate([d * a[xk], e * a[yk]])
    disc = ca * ca + cb * cb - cc * cc
    # The first root is where the coordinate rises through the line, the second
    # where it falls. An arc monotone in x (no extreme of x on it) crosses every
    # x-line inside its box once, at the root of its sense; others try both.
    turns = np.concatenate([turn_u[xk], turn_v[yk]])
    rising = np.concatenate([up_u[xk], up_v[yk]])
    real = disc >= 0.0
    one, two = np.flatnonzero(real & ~turns), np.flatnonzero(real & turns)
    sq = np.sqrt(disc[one])
    sense = np.where(rising[one], 1.0, -1.0) * sq
    wx1 = ca[one] * cc[one] + cb[one] * sense
    wy1 = cb[one] * cc[one] - ca[one] * sense
    sq = np.sqrt(disc[two])
    acc, bcc, asq, bsq = ca[two] * cc[two], cb[two] * cc[two], ca[two] * sq, cb[two] * sq
    wx2 = np.concatenate([acc + bsq, acc - bsq])
    wy2 = np.concatenate([bcc - asq, bcc + asq])
    own2 = np.concatenate([owner[two], owner[two]])
    # On the arc: counter-clockwise from phi_lo and clockwise from phi_hi
    # (span < pi makes the two tests together exact).
    on = wy2 * cl[own2] - wx2 * sl[own2] >= 0.0
    on &= wx2 * sh[own2] - wy2 * ch[own2] >= 0.0
    owner = np.concatenate([owner[one], own2[on]])
    wx, wy = _unit(np.concatenate([wx1, wx2[on]]), np.concatenate([wy1, wy2[on]]))
    # Each arc's crossings with its two end points, sorted arc by arc and along each
    # arc by the pseudo-angle p in [0, 2] (monotone in the angle from phi_lo over [0, pi]).
    idx = np.arange(m)
    owner = np.concatenate([idx, owner, idx])
    wx = np.concatenate([cl, wx, ch])
    wy = np.concatenate([sl, wy, sh])
    c_rel = wx * cl[owner] + wy * sl[owner]
    s_rel = np.maximum(wy * cl[owner] - wx * sl[owner], 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.where(c_rel >= 0.0, s_rel / (c_rel + s_rel), 1.0 - c_rel / (s_rel - c_rel))
    order = _along_arcs(owner, p)
    owner, wx, wy = owner[order], wx[order], wy[order]
    # The stretches between consecutive crossings each lie in one cell: the
    # cell of their middle point. Stretches shorter than about _ARC_TOL cells go
    # (measured as sin(angle between their ends) times the speed bound, within
    # a factor pi / 2 of an upper bound on their length).
    k = owner[:-1]
    w0x, w0y, w1x, w1y = wx[:-1], wy[:-1], wx[1:], wy[1:]
    sin_gap = w0x * w1y - w0y * w1x
    gap = np.where(w0x * w1x + w0y * w1y > 0.0, sin_gap, 1.0)
    speed = arcs._speed_bound()[k] / res  # cells per radian, an upper bound
    # (An arc shorter than _ARC_TOL altogether keeps its stretches: a point has a cell.)
    same = owner[1:] == k
    long = (gap * speed > _ARC_TOL) | (span[k] * speed <= _ARC_TOL)
    keep = np.flatnonzero(same & long)
    short = np.flatnonzero(same & ~long)
    kk = k[keep]
    w0x, w0y, w1x, w1y = w0x[keep], w0y[keep], w1x[keep], w1y[keep]
    # The bisector of two directions less than pi apart (span < pi).
    mx, my = _unit(w0x + w1x, w0y + w1y)
    x, y = _on_curve(arcs, fc, fs, mx, my, kk)
    u, v = (x - ox) / res, (y - oy) / res
    # A middle point on a grid line is where the arc touches the line without
    # crossing it (a tangent); the point a quarter of the way along is then off it.
    on_u = np.abs(u - np.rint(u)) <= _ARC_TOL
    on_v = np.abs(v - np.rint(v)) <= _ARC_TOL
    redo = np.flatnonzero(on_u | on_v)
    if redo.shape[0]:
        qx, qy = _unit(w0x[redo] + mx[redo], w0y[redo] + my[redo])
        x, y = _on_curve(arcs, fc, fs, qx, qy, kk[redo])
        u[redo] = np.where(on_u[redo], (x - ox) / res, u[redo])
        v[redo] = np.where(on_v[redo], (y - oy) / res, v[redo])
    col, row = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    at = keep
    # A short stretch at a grid vertex is the arc passing through the vertex:
    # all four cells around it count (both side cells, as in ray_cells), so two
    # arcs crossing at a vertex share a cell. Other short stretches add nothing.
    if short.shape[0]:
        ks = k[short]
        mx, my = _unit(wx[:-1][short] + wx[1:][short], wy[:-1][short] + wy[1:][short])
        x, y = _on_curve(arcs, fc, fs, mx, my, ks)
        u, v = (x - ox) / res, (y - oy) / res
        ru, rv = np.rint(u), np.rint(v)
        vert = np.flatnonzero((np.abs(u - ru) <= _VERTEX_NEAR) & (np.abs(v - rv) <= _VERTEX_NEAR))
        if vert.shape[0]:
            vc = (ru[vert].astype(np.int64)[:, None] + np.array([[-1, 0, -1, 0]])).reshape(-1)
            vr = (rv[vert].astype(np.int64)[:, None] + np.array([[-1, -1, 0, 0]])).reshape(-1)
            at = np.concatenate([keep, np.repeat(short[vert], 4)])
            kk = np.concatenate([kk, np.repeat(ks[vert], 4)])
            col = np.concatenate([col, vc])
            row = np.concatenate([row, vr])
            order = np.argsort(at, kind="stable")
            kk, col, row = kk[order], col[order], row[order]
    key = kk * spec.size + row * cols + col
    inside = spec.inside(row, col)
    return key if inside.all() else key.take(np.flatnonzero(inside))


def _supercover_keys(arcs: ArcSet, spec: GridSpec) -> IntArray:
    """Keys ``arc * size + cell`` of every arc's supercover, grouped by arc, along each arc."""
    parts = list(_supercover_key_chunks(arcs, spec))
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)


def _supercover_key_chunks(arcs: ArcSet, spec: GridSpec) -> Iterator[IntArray]:
    """:func:`_supercover_keys` chunk by chunk (no arc's keys span two chunks)."""
    chunks = _supercover_chunks(arcs, spec)
    fast = next(chunks, False)
    for lo, sub, boxes in chunks:
        key = _supercover_chunk_jit(sub, spec, boxes) if fast else None
        if key is None:
            key = _supercover_chunk(sub, spec, boxes)
        yield key + lo * spec.size


def _supercover_chunks(arcs: ArcSet, spec: GridSpec) -> Iterator[Any]:
    """Whether to use the compiled kernels, then ``(lo, arcs, boxes)`` per chunk of arcs."""
    if len(arcs) == 0:
        yield False
        return
    boxes, edges, work = _supercover_plan(arcs, spec)
    yield _supercover_jit.wanted(work, _JIT_MIN_WORK)
    for lo, hi in zip(edges[:-1].tolist(), edges[1:].tolist()):
        sl = slice(lo, hi)
        yield lo, arcs.take(sl), tuple(b[sl] for b in boxes)


def _supercover_plan(
    arcs: ArcSet, spec: GridSpec
) -> tuple[tuple[NDArray[Any], ...], IntArray, int]:
    """The boxes of (at least one) ``arcs``, the edges of their chunks and the candidate
    crossings in all (the work the compiled kernels are chosen by)."""
    _check_keys(arcs, spec)
    boxes = _arc_boxes(arcs, spec)
    umin, umax, vmin, vmax = boxes[:4]
    _, nx = _lines_within(umin, umax, spec.shape[1])
    _, ny = _lines_within(vmin, vmax, spec.shape[0])
    # Chunks of arcs with a bounded number of candidate crossings keep memory flat.
    work = np.cumsum(2 * (nx + ny) + 2)
    cuts = np.searchsorted(work, np.arange(_CHUNK_CROSSINGS, int(work[-1]), _CHUNK_CROSSINGS))
    edges = np.unique(np.concatenate([[0], cuts, [len(arcs)]])).astype(np.int64)
    return boxes, edges, int(work[-1])


#: Fewest candidate crossings (summed over arcs) for which :func:`arc_cells` and
#: :func:`vote_grid` use the compiled kernels by default: below it numba's import
#: and cache load (about 0.5 CPU s a process) cost more than they save. The
#: ``room`` replica has about 1.1e5.
_JIT_MIN_WORK = 2_000_000


def _jit_inputs(
    arcs: ArcSet, spec: GridSpec, boxes: tuple[NDArray[Any], ...]
) -> tuple[tuple[NDArray[Any], ...], bool]:
    """The per-arc inputs of the compiled supercover kernel, and whether ``rho`` needs the
    ellipse formula (as in :func:`_on_curve`: any focal offset in the chunk)."""
    rows, cols = spec.shape
    umin, umax, vmin, vmax, turn_u, turn_v, up_u, up_v = boxes
    f, alpha = arcs.focal_half, arcs.axis_angle
    fc, fs = f * np.cos(alpha), f * np.sin(alpha)
    xfirst, xcount = _lines_within(umin, umax, cols)
    yfirst, ycount = _lines_within(vmin, vmax, rows)
    # Fresh writable C arrays of fixed dtypes: one compiled signature for every input.
    arrays = tuple(
        np.array(x, dtype=np.bool_ if x.dtype == np.bool_ else x.dtype, order="C", copy=True)
        for x in (
            arcs.semi_major, arcs.semi_minor_sq, fc, fs, arcs.tx_xy[:, 0], arcs.tx_xy[:, 1],
            np.cos(arcs.phi_lo), np.sin(arcs.phi_lo), np.cos(arcs.phi_hi), np.sin(arcs.phi_hi),
            arcs.phi_hi - arcs.phi_lo, arcs._speed_bound(),
            xfirst, xcount, yfirst, ycount, turn_u, turn_v, up_u, up_v,
        )
    )  # fmt: skip
    return arrays, bool(np.any(fc) or np.any(fs))


def _jit_inputs_all(
    arcs: ArcSet, spec: GridSpec, boxes: tuple[NDArray[Any], ...], edges: IntArray
) -> tuple[tuple[NDArray[Any], ...], NDArray[np.bool_]]:
    """:func:`_jit_inputs` of every chunk at once (the chunks ``edges[k]:edges[k + 1]``).

    The two values of a chunk that depend on its other arcs are per arc here: whether
    ``rho`` needs the ellipse formula (any focal offset in the chunk, the flag returned
    per arc) and :meth:`ArcSet._speed_bound` (the chunk's :meth:`ArcSet.radius_at`
    takes ``rho = a`` where the chunk holds circles only), so the values are the
    chunks' own, bit for bit.
    """
    rows, cols = spec.shape
    umin, umax, vmin, vmax, turn_u, turn_v, up_u, up_v = boxes
    a, f, b2, alpha = arcs.semi_major, arcs.focal_half, arcs.semi_minor_sq, arcs.axis_angle
    phi_lo, phi_hi = arcs.phi_lo, arcs.phi_hi
    fc, fs = f * np.cos(alpha), f * np.sin(alpha)
    starts, length = edges[:-1], np.diff(edges)
    ell = np.repeat(np.logical_or.reduceat((fc != 0.0) | (fs != 0.0), starts), length)
    has_e = np.repeat(np.logical_or.reduceat(f != 0.0, starts), length)
    span = phi_hi - phi_lo
    # ArcSet._speed_bound_of of each chunk.
    if has_e.any():
        rho_max = np.maximum(
            np.where(has_e, b2 / (a - f * np.cos(phi_lo - alpha)), a),
            np.where(has_e, b2 / (a - f * np.cos(phi_hi - alpha)), a),
        )
    else:
        rho_max = a
    rel = np.pi - np.mod(np.pi - (alpha - phi_lo), 2.0 * np.pi)  # contains_angle(alpha)
    rel = np.where(rel < -1e-12, rel + 2.0 * np.pi, np.maximum(rel, 0.0))
    rho_max = np.where(rel <= span + 1e-12, b2 / (a - f), rho_max)
    speed = rho_max * np.sqrt(1.0 + (rho_max * f / b2) ** 2)
    xfirst, xcount = _lines_within(umin, umax, cols)
    yfirst, ycount = _lines_within(vmin, vmax, rows)
    arrays = tuple(
        np.ascontiguousarray(x)
        for x in (
            a, b2, fc, fs, arcs.tx_xy[:, 0], arcs.tx_xy[:, 1],
            np.cos(phi_lo), np.sin(phi_lo), np.cos(phi_hi), np.sin(phi_hi), span, speed,
            xfirst, xcount, yfirst, ycount, turn_u, turn_v, up_u, up_v,
        )
    )  # fmt: skip
    return arrays, ell


def _supercover_chunk_jit(
    arcs: ArcSet, spec: GridSpec, boxes: tuple[NDArray[Any], ...]
) -> IntArray | None:
    """:func:`_supercover_chunk` by the compiled kernel: the same keys, or None where
    the numpy code must decide (a NaN or an infinity on the way)."""
    arrays, ellipses = _jit_inputs(arcs, spec, boxes)
    capacity = 4 * int(np.sum(2 * (arrays[13] + arrays[15]) + 1))
    ell = np.full(len(arcs), ellipses)
    return _supercover_jit.supercover_keys(
        arrays, *spec.origin, spec.resolution, spec.shape, ell, _ARC_TOL, _VERTEX_NEAR,
        capacity,
    )  # fmt: skip


def _vote_grid_jit(
    arcs: ArcSet, spec: GridSpec, cells: str, spacing: float | None
) -> NDArray[np.int32] | None:
    """:func:`vote_grid` by the compiled kernels, or None when they are not in use."""
    votes = np.zeros(spec.shape, dtype=np.int32)
    counts = votes.reshape(-1)  # a view: the kernels fill ``votes``, which owns its data
    # np.zeros maps pages lazily: the stamps cost memory only where an arc needs them.
    stamp = np.zeros(spec.size, dtype=np.int32 if len(arcs) < 2**31 - 1 else np.int64)
    if cells == "chain":
        step = _check_rule(cells, spec, spacing)
        if not _supercover_jit.wanted(len(arcs) * 16, _JIT_MIN_WORK):
            return None
        for key in _chain_key_chunks(arcs, spec, step):
            _supercover_jit.accumulate_votes(key, spec.size, stamp, counts)
        return votes
    _check_rule(cells, spec, spacing)
    m = len(arcs)
    if m == 0:
        return None
    boxes, edges, work = _supercover_plan(arcs, spec)
    if not _supercover_jit.wanted(work, _JIT_MIN_WORK):
        return None
    # One kernel call for all the arcs (it accumulates, so chunks would bound nothing); the
    # inputs are the chunks' own, so an arc it cannot decide goes to the numpy code of
    # its chunk, which then finishes that chunk.
    arrays, ell = _jit_inputs_all(arcs, spec, boxes, edges)
    lo = 0
    while lo < m:
        done = _supercover_jit.supercover_votes(
            arrays, *spec.origin, spec.resolution, spec.shape, ell, _ARC_TOL, _VERTEX_NEAR,
            lo, stamp, counts,
        )  # fmt: skip
        if done >= m:
            break
        c = int(np.searchsorted(edges, done, side="right")) - 1
        c0, lo = int(edges[c]), int(edges[c + 1])
        key = _supercover_chunk(arcs.take(slice(c0, lo)), spec, tuple(b[c0:lo] for b in boxes))
        key = key[key >= (done - c0) * spec.size] + c0 * spec.size
        _supercover_jit.accumulate_votes(key, spec.size, stamp, counts)
    return votes


def _arc_keys(arcs: ArcSet, spec: GridSpec, cells: str, spacing: float | None) -> IntArray:
    step = _check_rule(cells, spec, spacing)
    if cells == "chain":
        return _chain_keys(arcs, spec, step)
    return _supercover_keys(arcs, spec)


def _arc_key_chunks(
    arcs: ArcSet, spec: GridSpec, cells: str, spacing: float | None
) -> Iterator[IntArray]:
    """:func:`_arc_keys` chunk by chunk; the keys of one arc all lie in one chunk."""
    step = _check_rule(cells, spec, spacing)
    if cells == "chain":
        return _chain_key_chunks(arcs, spec, step)
    return _supercover_key_chunks(arcs, spec)


def arc_cells(
    arcs: ArcSet,
    spec: GridSpec,
    *,
    cells: CellRule = "supercover",
    spacing: float | None = None,
) -> ArcCells:
    """The grid cells each arc passes through.

    Two rules, chosen with ``cells``:

    ``"supercover"`` (default; paper section 3.2, "the number of arcs crossing
    a cell")
        Every cell whose interior the arc passes through, exactly. The
        crossings of the analytic arc (circle or ellipse, as :class:`ArcSet`
        describes it) with every vertical and horizontal grid line inside its
        bounding box are solved in closed form, sorted along the arc, and each
        stretch between two consecutive crossings (or an end point) gives the
        cell holding its middle point (or, where the arc touches a grid line
        there without crossing it, its quarter point). Crossings less than
        ``1e-9`` cells apart along the arc are one crossing: a cell the arc
        enters for less than ``1e-9`` cells of length, or touches without
        entering, may go either way. The one exception is an arc crossing
        both grid lines at a vertex (crossings merged within ``1e-7`` cells of
        it; not an arc tangent to one of the lines there): like
        :func:`ray_cells`, it takes all four cells around the vertex, so two
        arcs that cross exactly at a vertex share a cell. A cell holding only
        an end point of the arc counts.
    ``"chain"``
        The cells of samples ``spacing`` apart along the arc
        (:meth:`ArcSet.sample`). Consecutive samples differ by less than one
        cell in x and in y, so an arc's cells form an 8-connected chain
        without gaps, but a cell the arc only clips at a corner, between two
        samples, may be left out. Kept for comparison with earlier results.

    Cells outside the grid are dropped and each ``(arc, cell)`` pair is kept
    once. Both rules are vectorised over arcs, chunked for bounded memory.

    Parameters
    ----------
    arcs : ArcSet
        The arcs (circular and elliptical).
    spec : GridSpec
        The raster.
    cells : {"supercover", "chain"}
        The rule, see above.
    spacing : float, optional
        ``"chain"`` only: largest distance between samples along an arc, in
        metres, in ``(0, spec.resolution)``; default ``resolution / 2``.

    Returns
    -------
    ArcCells
        Unique ``(arc, row, col)`` triples; each arc's cells contiguous and in
        the order the arc first reaches them (increasing ``phi``).

    Raises
    ------
    ValueError
        If ``cells`` is unknown, ``spacing`` is given with ``"supercover"`` or
        is not in ``(0, resolution)``.

    Examples
    --------
    A circular arc that clips the corner of cell (1, 2) by 0.004 cell sides:
    the supercover counts it, samples half a cell apart step over it.

    >>> from sonarmap.arcs import ArcSet
    >>> spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(4, 4))
    >>> arcs = ArcSet.from_arrays(tx_xy=[[0.0, 0.0]], path=[2 * 2.24], phi_lo=[0.3],
    ...                           phi_hi=[0.6])
    >>> c = arc_cells(arcs, spec)
    >>> list(zip(c.row.tolist(), c.col.tolist()))
    [(0, 2), (1, 2), (1, 1)]
    >>> c = arc_cells(arcs, spec, cells="chain")
    >>> list(zip(c.row.tolist(), c.col.tolist()))
    [(0, 2), (1, 1)]
    """
    key = _arc_keys(arcs, spec, cells, spacing)
    if key.shape[0]:
        # First occurrence of each key, kept in order along the arcs (a sort-based
        # unique; numpy's hash-based np.unique is several times slower here).
        order = np.argsort(key)
        sk = key[order]
        start = np.flatnonzero(np.concatenate([[True], sk[1:] != sk[:-1]]))
        key = key[np.sort(np.minimum.reduceat(order, start))]
    arc, flat = np.divmod(key, spec.size)
    row, col = np.divmod(flat, spec.shape[1])
    return ArcCells(arc=arc, row=row, col=col)


def vote_grid(
    arcs: ArcSet,
    spec: GridSpec,
    *,
    cells: CellRule = "supercover",
    spacing: float | None = None,
) -> NDArray[np.int32]:
    """The ultrasonic arc map as an array of votes (paper section 3.2).

    Each cell holds the number of *distinct* arcs crossing it: an arc counts
    at most once per cell. The cells of an arc are those of :func:`arc_cells`
    under the same ``cells`` rule: by default the exact supercover (every cell
    whose interior the arc passes through), or the sampled 8-connected
    ``"chain"``. The work is vectorised over chunks of arcs: each chunk's
    ``(arc, cell)`` keys are sorted and made unique (an arc lies in one chunk),
    only their cells are kept (4 bytes a pair on grids below 2**31 cells), and
    one :func:`numpy.bincount` counts them; there is no loop over arcs.

    Parameters
    ----------
    arcs : ArcSet
        The arcs.
    spec : GridSpec
        The raster.
    cells : {"supercover", "chain"}
        How an arc becomes cells, see :func:`arc_cells`.
    spacing : float, optional
        ``"chain"`` only: largest distance between samples along an arc, in
        metres, in ``(0, resolution)``; default ``resolution / 2``.

    Returns
    -------
    numpy.ndarray of int32, shape ``spec.shape``
        ``votes[row, col]``, the number of arcs through each cell.
    """
    fast = _vote_grid_jit(arcs, spec, cells, spacing)
    if fast is not None:
        return fast
    small = _flat_dtype(spec.size)
    flat = []
    for key in _arc_key_chunks(arcs, spec, cells, spacing):
        key.sort()
        first = np.empty(key.shape[0], dtype=bool)
        first[:1] = True
        np.not_equal(key[1:], key[:-1], out=first[1:])
        key = key.take(np.flatnonzero(first))  # an index gather: faster than the boolean mask
        np.remainder(key, spec.size, out=key)
        flat.append(key.astype(small))
    cells_hit = np.concatenate(flat) if flat else np.zeros(0, dtype=small)
    counts = np.bincount(cells_hit, minlength=spec.size)
    # astype of the 2-D view: an array that owns its data (a Map can keep it without a copy)
    return np.asarray(counts.reshape(spec.shape).astype(np.int32))


# ---------------------------------------------------------------------------- rays -> cells


def _flat_dtype(size: int) -> type[np.signedinteger[Any]]:
    """The integer type of flat cell indices on a grid of ``size`` cells: int32 when they fit."""
    return np.int32 if size <= np.iinfo(np.int32).max else np.int64


def _kept(a: object, dtype: type[np.signedinteger[Any]]) -> bool | None:
    """``None`` (no copy) for a read-only ``dtype`` array that owns its data, else ``True``."""
    if isinstance(a, np.ndarray) and a.base is None and a.dtype == dtype:
        return None if not a.flags.writeable else True
    return True


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class RayCells:
    """The cells of a set of rays, in compressed sparse row (CSR) layout.

    Attributes
    ----------
    flat : numpy.ndarray of int32 (int64 on grids of 2**31 cells or more), shape (K,)
        The cells of all rays, concatenated, as flat indices into the grid
        (``row * shape[1] + col``, C order); all inside the grid. 4 bytes a
        cell, where a row and a column of int64 took 16.
    offsets : numpy.ndarray of int64, shape (n_rays + 1,)
        The cells of ray ``k`` are ``flat[offsets[k]:offsets[k + 1]]``,
        ordered by distance from the ray's origin.
    shape : tuple of int
        The grid's ``(rows, cols)``.

    Arrays are copied unless they are already read-only arrays of their type that
    own their data (as :func:`ray_cells` makes them): those are kept without a copy.
    """

    flat: NDArray[np.signedinteger[Any]]
    offsets: IntArray
    shape: tuple[int, int]

    def __post_init__(self) -> None:
        rows, cols = (int(n) for n in self.shape)
        if rows < 0 or cols < 0:
            raise ValueError(f"RayCells.shape must not be negative, got {self.shape}")
        kind = _flat_dtype(rows * cols)
        flat = frozen(self.flat, dtype=kind, reshape=-1, copy=_kept(self.flat, kind))
        off = frozen(self.offsets, dtype=np.int64, reshape=-1, copy=_kept(self.offsets, np.int64))
        if off.shape[0] < 1 or off[0] != 0 or off[-1] != flat.shape[0] or np.any(np.diff(off) < 0):
            raise ValueError("RayCells.offsets must rise from 0 to the number of cells")
        if flat.shape[0] and (int(flat.min()) < 0 or int(flat.max()) >= rows * cols):
            raise ValueError(f"RayCells.flat has a cell outside the {rows} x {cols} grid")
        object.__setattr__(self, "flat", flat)
        object.__setattr__(self, "offsets", off)
        object.__setattr__(self, "shape", (rows, cols))

    @property
    def row(self) -> IntArray:
        """The row of every cell, shape (K,), int64 (computed: a new array each call)."""
        out: IntArray = np.floor_divide(self.flat, self.shape[1], dtype=np.int64)
        out.flags.writeable = False
        return out

    @property
    def col(self) -> IntArray:
        """The column of every cell, shape (K,), int64 (computed: a new array each call)."""
        out: IntArray = np.remainder(self.flat, self.shape[1], dtype=np.int64)
        out.flags.writeable = False
        return out

    def values(self, grid: NDArray[Any]) -> NDArray[Any]:
        """``grid[row, col]`` for every cell, shape (K,), in CSR order.

        Gathered by flat index in chunks (``take``), so that the index is widened
        to ``intp`` one chunk at a time.

        Raises
        ------
        ValueError
            If ``grid`` does not have the cells' grid shape.
        """
        if tuple(np.shape(grid)) != self.shape:
            raise ValueError(f"a grid of shape {np.shape(grid)} for cells of a {self.shape} grid")
        flat = np.ascontiguousarray(grid).reshape(-1)
        out = np.empty(self.flat.shape[0], dtype=flat.dtype)
        step = 1 << 20
        for lo in range(0, out.shape[0], step):
            hi = min(lo + step, out.shape[0])
            np.take(flat, self.flat[lo:hi], out=out[lo:hi])
        return out

    def ray_index(self) -> IntArray:
        """The ray of each cell, shape (K,)."""
        return np.repeat(np.arange(len(self), dtype=np.int64), np.diff(self.offsets))

    def __len__(self) -> int:
        """Number of rays."""
        return int(self.offsets.shape[0] - 1)


#: Direction components smaller than this (of a unit vector) are taken as exactly
#: zero, so that ``cos(pi / 2)`` does not tilt a vertical ray.
_SNAP = 1e-12
#: Grid-line crossings closer than this along a ray (in cells, relative to the
#: distance travelled) are one crossing through a grid vertex.
_VERTEX_TOL = 1e-9
#: Largest number of grid-line crossings handled in one vectorised chunk.
_CHUNK_EVENTS = 250_000


def _unit_directions(angles: FloatArray) -> tuple[FloatArray, FloatArray]:
    du = np.cos(angles)
    dv = np.sin(angles)
    du = np.where(np.abs(du) < _SNAP, 0.0, du)
    dv = np.where(np.abs(dv) < _SNAP, 0.0, dv)
    return np.asarray(du), np.asarray(dv)


def _clip(
    p: FloatArray, dp: FloatArray, lo: float, hi: float, t0: FloatArray, t1: FloatArray
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Narrow ``[t0, t1]`` to where ``lo <= p + t dp <= hi``; also return the rays missing it."""
    moving = dp != 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = (lo - p) / dp
        tb = (hi - p) / dp
    t0 = np.where(moving, np.maximum(t0, np.minimum(ta, tb)), t0)
    t1 = np.where(moving, np.minimum(t1, np.maximum(ta, tb)), t1)
    miss = ~moving & ((p < lo) | (p > hi))
    return np.asarray(t0), np.asarray(t1), np.asarray(miss)


def _line_crossings(
    p: FloatArray, dp: FloatArray, pa: FloatArray, pb: FloatArray
) -> tuple[IntArray, IntArray, IntArray]:
    """First integer line crossed strictly after ``pa``, step (+1/-1/0) and count up to ``pb``."""
    step = np.sign(dp).astype(np.int64)
    up = np.floor(pa).astype(np.int64) + 1
    up_last = np.ceil(pb).astype(np.int64) - 1
    down = np.ceil(pa).astype(np.int64) - 1
    down_last = np.floor(pb).astype(np.int64) + 1
    first = np.where(step > 0, up, down)
    count = np.where(step > 0, up_last - up + 1, np.where(step < 0, down - down_last + 1, 0))
    return first, step, np.maximum(count, 0)


def _ray_cells_chunk(
    spec: GridSpec,
    u0: FloatArray,
    v0: FloatArray,
    du: FloatArray,
    dv: FloatArray,
    t0: FloatArray,
    t1: FloatArray,
    xf: IntArray,
    sx: IntArray,
    nx: IntArray,
    yf: IntArray,
    sy: IntArray,
    ny: IntArray,
) -> tuple[IntArray, IntArray, IntArray]:
    """Cells ``(ray, row, col)`` of rays crossing the padded grid box; see :func:`ray_cells`.

    Coordinates are in cells (``u`` along columns, ``v`` along rows) and ``t``
    is the distance along the ray in cells. Ray ``k`` crosses the x-lines
    ``xf + a * sx`` (``a < nx``) at ``txf + a / |du|`` and the y-lines
    ``yf + b * sy`` (``b < ny``) at ``tyf + b / |dv|``.
    """
    n = u0.shape[0]
    ne = nx + ny
    total = int(ne.sum())
    with np.errstate(divide="ignore", invalid="ignore"):
        txf = np.where(nx > 0, (xf - u0) / du, 0.0)
        tyf = np.where(ny > 0, (yf - v0) / dv, 0.0)
        dtx = np.where(nx > 0, 1.0 / np.abs(du), 0.0)
        dty = np.where(ny > 0, 1.0 / np.abs(dv), 0.0)
    rate_y = np.where(ny > 0, np.abs(dv), 0.0)
    # x-crossings, grouped by ray and in order along it.
    kx = np.repeat(np.arange(n), nx)
    ax = np.arange(kx.shape[0]) - (np.cumsum(nx) - nx)[kx]
    tx = txf[kx] + ax * dtx[kx]
    # Merge each ray's two sorted crossing lists without sorting: x-crossing a
    # goes to slot a + (number of the ray's y-crossings before it); the
    # y-crossings fill the other slots in order.
    q = (tx - tyf[kx]) * rate_y[kx]
    before = np.clip(np.ceil(q), 0, ny[kx]).astype(np.int64)
    base = np.cumsum(ne) - ne
    slot_x = base[kx] + ax + before
    # Output rows: per ray one start row, then one row per crossing (slot s of
    # ray k is row s + k + 1). Each row holds a unit step, the start row the
    # jump to the ray's start cell; a cumulative sum then gives the cells.
    m = n + total
    start_rows = base + np.arange(n)
    x_rows = slot_x + kx + 1
    dcol = np.zeros(m, dtype=np.int64)
    drow = np.zeros(m, dtype=np.int64)
    dcol[x_rows] = sx[kx]
    y_mask = np.ones(m, dtype=bool)
    y_mask[start_rows] = False
    y_mask[x_rows] = False
    drow[np.flatnonzero(y_mask)] = np.repeat(sy, ny)
    # Start cell. Along an axis the ray moves on, it is the cell just before the first line
    # crossed (the same lines the crossings count, so the two always agree, even for an origin
    # a rounding error away from a line); along an axis it does not move on, the cell of the
    # midpoint between t0 and the first crossing.
    first = np.minimum(np.where(nx > 0, txf, np.inf), np.where(ny > 0, tyf, np.inf))
    tm = 0.5 * (t0 + np.minimum(first, t1))
    c_mid = np.floor(u0 + tm * du).astype(np.int64)
    r_mid = np.floor(v0 + tm * dv).astype(np.int64)
    c0 = np.where(sx > 0, xf - 1, np.where(sx < 0, xf, c_mid))
    r0 = np.where(sy > 0, yf - 1, np.where(sy < 0, yf, r_mid))
    c_end = c0 + sx * nx
    r_end = r0 + sy * ny
    dcol[start_rows] = c0 - np.concatenate([[0], c_end[:-1]])
    drow[start_rows] = r0 - np.concatenate([[0], r_end[:-1]])
    col = np.cumsum(dcol)
    row = np.cumsum(drow)
    owner = np.repeat(np.arange(n), ne + 1)
    # Vertices: an x-crossing with a y-crossing of the same ray at the same
    # place (the nearest one, b, is next to it in the merged order). The two
    # crossings made one side cell and the diagonal cell; add the other side
    # cell so that both sides are there, x-side first.
    b = np.rint(q)
    vert = (b >= 0) & (b < ny[kx])
    vert &= np.abs(tyf[kx] + b * dty[kx] - tx) <= _VERTEX_TOL * (1.0 + np.abs(tx))
    vert &= (before == b) | (before == b + 1)
    if np.any(vert):
        xr = x_rows[vert]
        x_first = before[vert] == b[vert].astype(np.int64)
        sxv, syv = sx[kx[vert]], sy[kx[vert]]
        # x first: rows xr (x-side), xr + 1 (diagonal): insert the y-side after xr.
        # y first: rows xr - 1 (y-side), xr (diagonal): insert the x-side before xr - 1.
        at = np.where(x_first, xr + 1, xr - 1)
        ref = np.where(x_first, xr, xr - 1)
        ins_col = np.where(x_first, col[ref] - sxv, col[ref] + sxv)
        ins_row = np.where(x_first, row[ref] + syv, row[ref] - syv)
        col = np.insert(col, at, ins_col)
        row = np.insert(row, at, ins_row)
        owner = np.insert(owner, at, kx[vert])
    inside = spec.inside(row, col)
    if inside.all():  # the common case: no copies
        return owner, row, col
    keep = np.flatnonzero(inside)  # index gathers: several times faster than a boolean mask
    return owner.take(keep), row.take(keep), col.take(keep)


def _ray_cells_numpy(
    spec: GridSpec,
    parts: tuple[NDArray[Any], ...],
    hit: IntArray,
    lo: int,
    hi: int,
    flat: NDArray[np.signedinteger[Any]],
    per_ray: IntArray,
    at: int,
) -> int:
    """Flat cells of the hitting rays ``lo:hi`` by :func:`_ray_cells_chunk`, written from ``at``."""
    k, r, c = _ray_cells_chunk(spec, *(p[lo:hi] for p in parts))
    per_ray[hit[lo:hi]] += np.bincount(k, minlength=hi - lo)
    r *= spec.shape[1]
    r += c
    flat[at : at + r.shape[0]] = r
    return at + int(r.shape[0])


#: Fewest grid-line crossings (summed over rays) for which :func:`ray_cells` uses the
#: compiled kernel by default, as :data:`_JIT_MIN_WORK` for the supercover: the kernel
#: saves about 60 ns a crossing over the numpy code (measured on ``room`` tiled x1-x36),
#: so numba's 0.5 CPU s a process pays from about 8e6. The ``room`` replica's DOI rays
#: have about 2.2e5.
_RAY_JIT_MIN_WORK = 8_000_000


def _ray_cells_jit(
    spec: GridSpec,
    parts: tuple[NDArray[Any], ...],
    hit: IntArray,
    flat: NDArray[np.signedinteger[Any]],
    per_ray: IntArray,
) -> int:
    """:func:`ray_cells`' cells by the compiled kernel; the rays it cannot decide (a NaN
    or an infinity on the way) by :func:`_ray_cells_chunk`, one at a time."""
    arrays = tuple(np.ascontiguousarray(p) for p in parts)
    count = np.zeros(hit.shape[0], dtype=np.int64)
    lo, at = 0, 0
    while lo < hit.shape[0]:
        lo, at = _supercover_jit.ray_cells(arrays, spec.shape, _VERTEX_TOL, lo, flat, at, count)
        if lo < hit.shape[0]:
            at = _ray_cells_numpy(spec, parts, hit, lo, lo + 1, flat, per_ray, at)
            lo += 1
    per_ray[hit] += count
    return at


def ray_cells(spec: GridSpec, rays: Rays) -> RayCells:
    """The grid cells each ray passes through: a supercover line per ray.

    A ray's cells are every cell whose interior the ray crosses, from its
    origin (or from where it enters the grid, when the origin is outside) to
    the grid edge or to ``rays.reach`` metres from the origin, whichever comes
    first (the cell holding the end point included), ordered by distance from
    the origin. Two choices settle the
    measure-zero cases:

    - *Exact corner crossings*: when the ray passes exactly through a grid
      vertex (within ``1e-9`` cells), **both side cells** of the vertex are
      included, x-side first (the classic supercover). The cells of a ray are
      therefore always 4-connected, and any 8-connected chain of cells that
      crosses the ray shares a cell with it.
    - *Rays along a grid line*: a ray lying exactly on a grid line crosses no
      interior; it takes the cells on the ``+x`` (vertical line) or ``+y``
      (horizontal line) side, the ones :meth:`GridSpec.rowcol` gives its
      points. A ray along the top or right edge of the grid has no cells.

    Direction components below ``1e-12`` are taken as zero, so a ray at
    ``pi / 2`` is exactly vertical. With these rules the cell
    :meth:`GridSpec.rowcol` gives for any point of the ray after its origin
    (inside the grid) is among the ray's cells. Rays that miss the grid have
    no cells.

    The computation is vectorised over rays: the crossings of each ray with
    the grid's x- and y-lines are generated as ragged arrays, merged per ray
    by counting (no sort), and turned into cells by a segmented cumulative sum
    of unit steps. With numba installed (the ``fast`` extra) and at least
    8e6 crossings (or ``SONARMAP_NUMBA=1``), a compiled kernel walks the same
    crossings ray by ray with the same arithmetic and gives the same cells bit
    for bit (:mod:`sonarmap._supercover_jit`).

    Parameters
    ----------
    spec : GridSpec
        The raster.
    rays : Rays
        The rays (origins in metres, angles in radians).

    Returns
    -------
    RayCells
        The cells of every ray, in CSR layout, ray order as in ``rays``.
    """
    n = len(rays)
    rows, cols = spec.shape
    ox, oy = spec.origin
    res = spec.resolution
    u0 = (rays.origins[:, 0] - ox) / res
    v0 = (rays.origins[:, 1] - oy) / res
    du, dv = _unit_directions(rays.angles)
    # Clip to the grid box padded by one cell: the padding absorbs every
    # rounding question at the grid edge; padded cells are dropped at the end.
    t0, t1 = np.zeros(n), np.asarray(rays.reach / res, dtype=np.float64)
    t0, t1, miss_u = _clip(u0, du, -1.0, cols + 1.0, t0, t1)
    t0, t1, miss_v = _clip(v0, dv, -1.0, rows + 1.0, t0, t1)
    hit = np.flatnonzero(~miss_u & ~miss_v & (t0 < t1))
    u0, v0, du, dv, t0, t1 = (a[hit] for a in (u0, v0, du, dv, t0, t1))
    xf, sx, nx = _line_crossings(u0, du, u0 + t0 * du, u0 + t1 * du)
    yf, sy, ny = _line_crossings(v0, dv, v0 + t0 * dv, v0 + t1 * dv)
    # Chunks of rays with a bounded number of crossings keep memory flat.
    work = np.cumsum(nx + ny + 1)
    total = int(work[-1]) if work.shape[0] else 0
    cuts = np.searchsorted(work, np.arange(_CHUNK_EVENTS, total, _CHUNK_EVENTS))
    edges = np.unique(np.concatenate([[0], cuts, [hit.shape[0]]])).astype(np.int64)
    # The cells go straight into arrays sized for the most a ray can have (a start cell,
    # one per crossing, one more per vertex): np.empty commits memory only where it is
    # written, and the arrays are cut to length in place at the end (no copy).
    bound = total + int(hit.shape[0]) + int(nx.sum())
    flat = np.empty(bound, dtype=_flat_dtype(spec.size))
    per_ray = np.zeros(n, dtype=np.int64)
    parts = (u0, v0, du, dv, t0, t1, xf, sx, nx, yf, sy, ny)
    if _supercover_jit.wanted(total, _RAY_JIT_MIN_WORK):
        at = _ray_cells_jit(spec, parts, hit, flat, per_ray)
    else:
        at = 0
        for lo, hi in zip(edges[:-1].tolist(), edges[1:].tolist()):
            at = _ray_cells_numpy(spec, parts, hit, lo, hi, flat, per_ray, at)
    flat.resize(at, refcheck=False)
    offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(per_ray, out=offsets[1:])
    for arr in (flat, offsets):  # this function's own arrays: RayCells keeps them as they are
        arr.flags.writeable = False
    return RayCells(flat=flat, offsets=offsets, shape=spec.shape)


# ---------------------------------------------------------------------------- few arcs -> cells

#: Arcs up to which :func:`arc_cells_few` computes the cells itself (beyond: :func:`arc_cells`).
_FEW_ARCS = 64


def arc_cells_few(arcs: ArcSet, spec: GridSpec) -> tuple[IntArray, IntArray, IntArray]:
    """``(arc, row, col)`` of :func:`arc_cells` (``"supercover"``), fast for a few arcs.

    The on-line mappers' path for one firing (a few arcs). :func:`arc_cells`
    is written for whole runs: it chunks, builds sub-arc-sets, and goes through
    :class:`~sonarmap.arcs.ArcSet`'s evaluation helpers, some 200 numpy calls
    for three arcs, most of them on arrays of a handful of elements. This
    function does the same arithmetic, operation for operation, in one pass
    with the per-arc quantities stacked (the arcs' two end points, four
    extreme points and transcendental functions each in one call), so the
    result is bit-identical: numpy's element results do not depend on the
    length or layout of the array they are computed in
    (``tests/sonarmap/test_grid_few.py`` checks the equality with hypothesis
    on random circles and ellipses, grid-aligned ones included).

    More than ``_FEW_ARCS`` arcs, or more candidate crossings than one chunk of
    :func:`arc_cells` holds, go to :func:`arc_cells` itself.

    Parameters
    ----------
    arcs : ArcSet
        The arcs.
    spec : GridSpec
        The raster.

    Returns
    -------
    tuple of numpy.ndarray of int64
        ``(arc, row, col)``, equal to ``arc_cells(arcs, spec)``'s arrays (writable,
        owned by the caller).

    Examples
    --------
    >>> from sonarmap.arcs import ArcSet
    >>> spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(4, 4))
    >>> arcs = ArcSet.from_arrays(tx_xy=[[0.0, 0.0]], path=[2 * 2.24], phi_lo=[0.3],
    ...                           phi_hi=[0.6])
    >>> arc, row, col = arc_cells_few(arcs, spec)
    >>> list(zip(row.tolist(), col.tolist()))
    [(0, 2), (1, 2), (1, 1)]
    """
    m = len(arcs)
    if m == 0 or m > _FEW_ARCS:
        return _arc_cells_arrays(arcs, spec)
    _check_keys(arcs, spec)
    rows, cols = spec.shape
    ox, oy = spec.origin
    res = spec.resolution
    txy, rxy = arcs.tx_xy, arcs.rx_xy
    tx, ty = txy[:, 0], txy[:, 1]
    phi_lo, phi_hi = arcs.phi_lo, arcs.phi_hi
    # (Method calls and ufuncs on arrays of m elements: numpy's Python-level
    # wrappers such as np.where, np.tile or np.any cost several ufunc calls each.)
    # ArcSet._derived: a, f, b**2, alpha.
    d = rxy - txy
    dx, dy = d[:, 0], d[:, 1]
    a = arcs.path / 2.0
    f = np.sqrt(dx * dx + dy * dy) / 2.0
    b2 = (a - f) * (a + f)
    alpha = np.arctan2(dy, dx)
    ellipse = bool(f.any())  # ArcSet._has_ellipse
    ca, sa = np.cos(alpha), np.sin(alpha)
    # The end points (ArcSet.points_at at phi_lo, phi_hi): rows 0 and 1.
    ends = np.concatenate((phi_lo, phi_hi)).reshape(2, m)
    c_end, s_end = np.cos(ends), np.sin(ends)
    cl, ch = c_end[0], c_end[1]
    sl, sh = s_end[0], s_end[1]
    rho_end = b2 / (a - f * np.cos(ends - alpha)) if ellipse else a  # ArcSet.radius_at
    u_end = (tx + rho_end * c_end - ox) / res
    v_end = (ty + rho_end * s_end - oy) / res
    if not ellipse:
        u_end, v_end = u_end.reshape(2, m), v_end.reshape(2, m)
    u_lo, u_hi, v_lo, v_hi = u_end[0], u_end[1], v_end[0], v_end[1]
    # _arc_boxes: the four extreme points of each curve, rows k = 0..3.
    b = np.sqrt(b2)
    cx, cy = (tx + rxy[:, 0]) / 2.0, (ty + rxy[:, 1]) / 2.0
    shear = f * f * sa * ca
    rx_amp = np.hypot(a * ca, b * sa)
    ry_amp = np.hypot(a * sa, b * ca)
    nshear = -shear
    off_x = np.concatenate((rx_amp, -rx_amp, shear / ry_amp, nshear / ry_amp)).reshape(4, m)
    off_y = np.concatenate((shear / rx_amp, nshear / rx_amp, ry_amp, -ry_amp)).reshape(4, m)
    px, py = cx + off_x, cy + off_y
    # ArcSet.contains_angle of the extreme points' bearings (rows 0..3) and, for
    # the speed bound, of alpha (row 4).
    bearing = np.concatenate((np.arctan2(py - ty, px - tx).reshape(-1), alpha)).reshape(5, m)
    rel = np.pi - np.mod(np.pi - (bearing - phi_lo), 2.0 * np.pi)
    rel = np.where(rel < -1e-12, rel + 2.0 * np.pi, np.maximum(rel, 0.0))
    on5 = rel <= (phi_hi - phi_lo) + 1e-12
    pu, pv = (px - ox) / res, (py - oy) / res
    ue = np.where(on5[:2], pu[:2], u_lo)
    ve = np.where(on5[2:4], pv[2:], v_lo)
    turn = np.concatenate((on5[0] | on5[1], on5[2] | on5[3]))
    rising = np.concatenate((u_hi > u_lo, v_hi > v_lo))
    # _lines_within for x-lines (first m) and y-lines (next m) at once.
    # (axis 0: u then v; axis 1: the end points and the two extremes; min and max are exact)
    box = np.concatenate((u_end, ue, v_end, ve)).reshape(2, 4, m)
    lo_b, hi_b = box.min(axis=1).reshape(-1), box.max(axis=1).reshape(-1)
    limit = np.array((cols, rows)).repeat(m)
    first = np.maximum(np.floor(lo_b).astype(np.int64) + 1, 0)
    last = np.minimum(np.ceil(hi_b).astype(np.int64) - 1, limit)
    count = np.maximum(last - first + 1, 0)
    counts = count.tolist()
    n_x = sum(counts[:m])
    if 2 * sum(counts) + 2 * m > _CHUNK_CROSSINGS:  # several chunks: arc_cells's own
        return _arc_cells_arrays(arcs, spec)
    # _ragged over both: owner 0..m-1 is arc k's x-lines, m..2m-1 arc k - m's y-lines.
    own = np.arange(2 * m).repeat(count)
    start = count.cumsum() - count
    line = first[own] + np.arange(own.shape[0]) - start[own]
    xk, yk = own[:n_x], own[n_x:] - m
    # _supercover_chunk (its arc set is arcs.take(slice(0, m)): the same arrays).
    fc, fs = f * ca, f * sa
    dd = ox + line[:n_x] * res - tx[xk]
    ee = oy + line[n_x:] * res - ty[yk]
    owner = own - (own >= m) * m
    cca = np.concatenate((b2[xk] + dd * fc[xk], ee * fc[yk]))
    ccb = np.concatenate((dd * fs[xk], b2[yk] + ee * fs[yk]))
    ccc = np.concatenate((dd * a[xk], ee * a[yk]))
    disc = cca * cca + ccb * ccb - ccc * ccc
    real = disc >= 0.0
    turns = turn[own]
    one, two = (real & ~turns).nonzero()[0], (real & turns).nonzero()[0]
    sq = np.sqrt(disc[one])
    sense = np.where(rising[own[one]], 1.0, -1.0) * sq
    ca1, cb1, cc1 = cca[one], ccb[one], ccc[one]
    wx1 = ca1 * cc1 + cb1 * sense
    wy1 = cb1 * cc1 - ca1 * sense
    if two.shape[0]:
        ca2, cb2, cc2 = cca[two], ccb[two], ccc[two]
        sq = np.sqrt(disc[two])
        acc, bcc, asq, bsq = ca2 * cc2, cb2 * cc2, ca2 * sq, cb2 * sq
        wx2 = np.concatenate((acc + bsq, acc - bsq))
        wy2 = np.concatenate((bcc - asq, bcc + asq))
        own2 = owner[np.concatenate((two, two))]
        keep2 = ((wy2 * cl[own2] - wx2 * sl[own2] >= 0.0)
                 & (wx2 * sh[own2] - wy2 * ch[own2] >= 0.0)).nonzero()[0]  # fmt: skip
        wx = np.concatenate((wx1, wx2[keep2]))
        wy = np.concatenate((wy1, wy2[keep2]))
        cross = np.concatenate((owner[one], own2[keep2]))
    else:
        wx, wy, cross = wx1, wy1, owner[one]
    norm = np.sqrt(wx * wx + wy * wy)
    idx = np.arange(m)
    owner = np.concatenate((idx, cross, idx))
    wx = np.concatenate((cl, wx / norm, ch))
    wy = np.concatenate((sl, wy / norm, sh))
    clo, slo = cl[owner], sl[owner]
    c_rel = wx * clo + wy * slo
    s_rel = np.maximum(wy * clo - wx * slo, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.where(c_rel >= 0.0, s_rel / (c_rel + s_rel), 1.0 - c_rel / (s_rel - c_rel))
    order = _along_arcs(owner, p)
    owner, wx, wy = owner[order], wx[order], wy[order]
    # ArcSet._speed_bound.
    rho_max = np.maximum(rho_end[0], rho_end[1]) if ellipse else a
    rho_max = np.where(on5[4], b2 / (a - f), rho_max)
    q = rho_max * f / b2
    bound = rho_max * np.sqrt(1.0 + q * q)
    k = owner[:-1]
    w0x, w0y, w1x, w1y = wx[:-1], wy[:-1], wx[1:], wy[1:]
    sin_gap = w0x * w1y - w0y * w1x
    gap = np.where(w0x * w1x + w0y * w1y > 0.0, sin_gap, 1.0)
    speed = bound[k] / res
    same = owner[1:] == k
    long = (gap * speed > _ARC_TOL) | ((phi_hi - phi_lo)[k] * speed <= _ARC_TOL)
    keep = (same & long).nonzero()[0]
    short = (same & ~long).nonzero()[0]
    kk = k[keep]
    w0x, w0y, w1x, w1y = w0x[keep], w0y[keep], w1x[keep], w1y[keep]
    sx, sy = w0x + w1x, w0y + w1y
    n = np.sqrt(sx * sx + sy * sy)
    mx, my = sx / n, sy / n
    curve = bool(fc.any() or fs.any())  # _on_curve's test

    def on_curve(wx_: FloatArray, wy_: FloatArray, k_: IntArray) -> tuple[FloatArray, FloatArray]:
        rho = b2[k_] / (a[k_] - (wx_ * fc[k_] + wy_ * fs[k_])) if curve else a[k_]
        return tx[k_] + rho * wx_, ty[k_] + rho * wy_

    x, y = on_curve(mx, my, kk)
    u, v = (x - ox) / res, (y - oy) / res
    on_u = np.abs(u - np.rint(u)) <= _ARC_TOL
    on_v = np.abs(v - np.rint(v)) <= _ARC_TOL
    redo = (on_u | on_v).nonzero()[0]
    if redo.shape[0]:
        qx, qy = _unit(w0x[redo] + mx[redo], w0y[redo] + my[redo])
        x, y = on_curve(qx, qy, kk[redo])
        u[redo] = np.where(on_u[redo], (x - ox) / res, u[redo])
        v[redo] = np.where(on_v[redo], (y - oy) / res, v[redo])
    col, row = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    if short.shape[0]:
        ks = k[short]
        mx, my = _unit(wx[:-1][short] + wx[1:][short], wy[:-1][short] + wy[1:][short])
        x, y = on_curve(mx, my, ks)
        u, v = (x - ox) / res, (y - oy) / res
        ru, rv = np.rint(u), np.rint(v)
        vert = ((np.abs(u - ru) <= _VERTEX_NEAR) & (np.abs(v - rv) <= _VERTEX_NEAR)).nonzero()[0]
        if vert.shape[0]:
            vc = (ru[vert].astype(np.int64)[:, None] + np.array([[-1, 0, -1, 0]])).reshape(-1)
            vr = (rv[vert].astype(np.int64)[:, None] + np.array([[-1, -1, 0, 0]])).reshape(-1)
            at = np.concatenate((keep, short[vert].repeat(4)))
            kk = np.concatenate((kk, ks[vert].repeat(4)))
            col = np.concatenate((col, vc))
            row = np.concatenate((row, vr))
            order = at.argsort(kind="stable")
            kk, col, row = kk[order], col[order], row[order]
    inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
    if not inside.all():
        pick = inside.nonzero()[0]
        kk, row, col = kk[pick], row[pick], col[pick]
    # arc_cells's unique (first occurrence of each (arc, cell), in order along the arcs).
    if kk.shape[0] > 1:
        key = (kk * rows + row) * cols + col
        order = key.argsort()
        sk = key[order]
        first_of = np.empty(sk.shape[0], dtype=bool)
        first_of[0] = True
        np.not_equal(sk[1:], sk[:-1], out=first_of[1:])
        if not first_of.all():
            pick = np.minimum.reduceat(order, first_of.nonzero()[0])
            pick.sort()
            kk, row, col = kk[pick], row[pick], col[pick]
    return kk, row, col


def _arc_cells_arrays(arcs: ArcSet, spec: GridSpec) -> tuple[IntArray, IntArray, IntArray]:
    cells = arc_cells(arcs, spec)
    return cells.arc.copy(), cells.row.copy(), cells.col.copy()
