"""The numba kernels of bu's batch update (imported only when numba is; see :mod:`._bu_jit`).

Module-level functions, so that numba's on-disk cache finds them again in the next
process. They evaluate the expressions of :func:`sonarmap_plugins.bu._elfes_chunks` in the
same order with only correctly rounded IEEE-754 operations (``+ - * /``, ``sqrt``,
``rint``) and no fast-math; the ``arctan2`` and ``log1p`` between them are numpy's, called
by :mod:`._bu_jit` on the kernels' outputs.
"""

# mypy: disable-error-code="misc"
from __future__ import annotations

from typing import Any

import numba
import numpy as np

__all__ = ["accumulate", "geometry", "sector_pairs", "terms"]

#: No fast-math (no reassociation, no fused multiply-add): every operation rounds as numpy.
_jit = numba.njit(cache=True, error_model="numpy", fastmath=False, nogil=True)


@_jit
def geometry(
    p0: int, p1: int, at: Any, arc: Any, row: Any, c_lo: Any, j0: Any, n: Any,
    ox: float, oy: float, res: float,
    t_x: Any, t_y: Any, ux: Any, uy: Any, r_x: Any, r_y: Any, vx: Any, vy: Any,
    ell: Any, common: bool,
    sigma: Any, across: Any, along: Any, across_r: Any, along_r: Any,
) -> None:  # fmt: skip
    # Cells of pairs p0..p1 laid out one after the other from at[p] - at[p0]: the range
    # (elliptical for an ellipse) and the arguments of arctan2 off the line of sight
    # (and, for an ellipse under "common", off the receiver's).
    base = at[p0]
    for p in range(p0, p1):
        k = arc[p]
        x_first = ox + (c_lo[p] + 0.5) * res
        y_row = oy + (row[p] + 0.5) * res
        dx0 = x_first - t_x[k]
        dy = y_row - t_y[k]
        dy2 = dy * dy
        cx, cy = ux[k], uy[k]
        cxdy, cydy = cx * dy, cy * dy
        e = ell[k]
        ex0 = x_first - r_x[k]
        ey = y_row - r_y[k]
        ey2 = ey * ey
        wx, wy = vx[k], vy[k]
        wxey, wyey = wx * ey, wy * ey
        i0 = at[p] - base
        if not e:  # a circle: the loop without branches (it vectorises)
            for lane in range(n[p]):
                dx = dx0 + (j0[p] + lane) * res
                sigma[i0 + lane] = np.sqrt(dx * dx + dy2)
                across[i0 + lane] = cxdy - cy * dx
                along[i0 + lane] = cx * dx + cydy
            continue
        for lane in range(n[p]):
            i = i0 + lane
            jr = (j0[p] + lane) * res
            dx = dx0 + jr
            across[i] = cxdy - cy * dx
            along[i] = cx * dx + cydy
            ex = ex0 + jr
            sigma[i] = 0.5 * (np.sqrt(dx * dx + dy2) + np.sqrt(ex * ex + ey2))
            if common:
                across_r[i] = wxey - wy * ex
                along_r[i] = wx * ex + wyey


@_jit
def terms(
    p0: int, p1: int, at: Any, arc: Any, row: Any, c_lo: Any, j0: Any, n: Any, n_cols: int,
    r: Any, hb: Any, ell: Any, common: bool, r_min: float, r_eps: float,
    theta: Any, theta_r: Any, sigma: Any,
    flat_e: Any, q_e: Any, flat_o: Any, q_o: Any,
) -> tuple[int, int]:  # fmt: skip
    # Elfes' q of every cell of pairs p0..p1 whose update is not exactly zero (a zero q
    # adds a zero term): (flat, q) of the empty and of the occupied update.
    base = at[p0]
    ne = 0
    no = 0
    for p in range(p0, p1):
        k = arc[p]
        rp = r[k]
        span = rp - r_eps - r_min
        has_e = span > 0
        inv_span = 1.0 / span if has_e else 0.0
        top_e = rp - r_eps if has_e else -np.inf
        h = hb[k]
        cut = common and ell[k]
        f0 = row[p] * n_cols + c_lo[p] + j0[p]
        i = at[p] - base
        for lane in range(n[p]):
            t = theta[i] / h
            t = t * t
            ang = 1.0 - t
            if cut and not abs(theta_r[i]) <= h:
                ang = 0.0
            if ang > 0.0:
                s = sigma[i]
                if s >= r_min and s <= top_e:
                    u = (s - r_min) * inv_span
                    u = u * u
                    q = (1.0 - u) * ang
                    if q != 0.0:
                        flat_e[ne] = f0 + lane
                        q_e[ne] = q
                        ne += 1
                d = abs(s - rp)
                if d <= r_eps:
                    v = d / r_eps
                    q = (1.0 - v * v) * ang
                    if q != 0.0:
                        flat_o[no] = f0 + lane
                        q_o[no] = q
                        no += 1
            i += 1
    return ne, no


@_jit
def accumulate(flat: Any, log_q: Any, floor: float, scale: float, acc: Any) -> None:
    # acc[flat] += rint(max(log(1 - q), floor) * scale), scale a power of two.
    for i in range(flat.shape[0]):
        x = log_q[i]
        if x < floor:
            x = floor
        acc[flat[i]] += np.int64(np.rint(x * scale))


@_jit
def _clip_row(lo: float, hi: float, dy: float, s1: float, c1: float, s2: float, c2: float) -> Any:
    # bu._wedge_clip for one row: a dx >= b for (a, b) = (-s1, -c1 dy) and (s2, c2 dy).
    for a, c in ((-s1, -c1), (s2, c2)):
        b = c * dy
        if a > 0.0:
            bound = b / a
            lo = max(lo, bound)
        elif a < 0.0:
            bound = b / a
            hi = min(hi, bound)
        elif b > 0.0:
            hi = -np.inf
    return lo, hi


@_jit
def sector_pairs(
    sx: Any, sy: Any, radius: Any, j_lo: Any, j_hi: Any,
    s1: Any, c1: Any, s2: Any, c2: Any,
    rx: Any, ry: Any, mask: Any, rs1: Any, rc1: Any, rs2: Any, rc2: Any,
    ox: float, oy: float, res: float, n_cols: int, tol: float,
    arc_out: Any, row_out: Any, c_lo_out: Any, j0_out: Any, n_out: Any,
) -> int:  # fmt: skip
    # bu._sector_pairs, arc by arc and row by row, with the same expressions.
    m = 0
    for k in range(sx.shape[0]):
        rad2 = radius[k] * radius[k]
        x0 = sx[k] - ox
        r_x0 = rx[k] - ox
        for row in range(j_lo[k], j_hi[k] + 1):
            y_row = oy + (row + 0.5) * res
            dy = y_row - sy[k]
            hw = np.sqrt(max(rad2 - dy * dy, 0.0))
            lo, hi = _clip_row(-hw, hw, dy, s1[k], c1[k], s2[k], c2[k])
            c_lo = min(max(np.ceil((x0 + lo - tol) / res - 0.5), 0.0), float(n_cols))
            c_hi = min(max(np.floor((x0 + hi + tol) / res - 0.5), -1.0), float(n_cols - 1))
            if not c_hi >= c_lo:
                continue
            k_lo = c_lo
            if mask[k]:
                r_lo, r_hi = _clip_row(
                    -np.inf, np.inf, y_row - ry[k], rs1[k], rc1[k], rs2[k], rc2[k]
                )
                k_lo = max(c_lo, np.ceil((r_x0 + r_lo - tol) / res - 0.5))
                c_hi = min(c_hi, np.floor((r_x0 + r_hi + tol) / res - 0.5))
                if not c_hi >= k_lo:
                    continue
            arc_out[m] = k
            row_out[m] = row
            c_lo_out[m] = np.int64(c_lo)
            j0_out[m] = np.int64(k_lo) - np.int64(c_lo)
            n_out[m] = np.int64(c_hi) - np.int64(k_lo) + 1
            m += 1
    return m
