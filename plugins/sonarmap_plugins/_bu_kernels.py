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

__all__ = ["accumulate", "geometry", "terms"]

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
        i = at[p] - base
        for lane in range(n[p]):
            jr = (j0[p] + lane) * res
            dx = dx0 + jr
            s = np.sqrt(dx * dx + dy2)
            across[i] = cxdy - cy * dx
            along[i] = cx * dx + cydy
            if e:
                ex = ex0 + jr
                s = 0.5 * (s + np.sqrt(ex * ex + ey2))
                if common:
                    across_r[i] = wxey - wy * ex
                    along_r[i] = wx * ex + wyey
            sigma[i] = s
            i += 1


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
