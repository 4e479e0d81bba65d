"""The numba kernels behind :mod:`sonarmap._online_jit` (imported only when numba is).

Module-level functions, so that numba's on-disk cache finds them again in the next
process. Every expression is the one of :func:`sonarmap.grid.arc_cells_few` (or of the
on-line method's numpy update) in the same order, with only correctly rounded IEEE-754
operations (``+ - * /``, ``sqrt``, ``floor``, ``ceil``) and no fast-math; every
transcendental value (``cos``, ``sin``, ``arctan2``, ``hypot``, ``mod``) comes in
computed by numpy. See :mod:`sonarmap._online_jit`.
"""

# mypy: disable-error-code="misc"
from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from sonarmap._online_jit import B2, DX, DY, HX, HY, PX, PY, RHO_END, U_END, V_END, A, F
from sonarmap._supercover_kernels import supercover

__all__ = [
    "arcs_candidates",
    "arcs_edges",
    "arcs_ends",
    "arcs_ratio",
    "arcs_select",
    "arcs_valid",
    "dm_rerank",
    "dm_votes",
    "ends_and_amplitudes",
    "extremes",
    "firing_cells",
    "pm_angles",
    "pm_marks",
    "remainder",
    "vt_votes",
]

#: No fast-math (no reassociation, no fused multiply-add): every operation rounds as numpy.
_jit = numba.njit(cache=True, error_model="numpy", fastmath=False, nogil=True)


@_jit
def remainder(a: float, b: float) -> float:
    # numpy's float ``np.mod(a, b)`` (npy_divmod): the exact IEEE fmod, moved to the
    # sign of b by one correctly rounded addition; a zero takes b's sign.
    m: float = np.fmod(a, b)
    if m != 0.0:
        if (b < 0.0) != (m < 0.0):
            m += b
    else:
        m = math.copysign(0.0, b)
    return m


@_jit
def ends_and_amplitudes(
    txy: Any, rxy: Any, path: Any, cos5: Any, sin3: Any, ox: float, oy: float, res: float,
    w: Any,
) -> bool:  # fmt: skip
    # arc_cells_few: ArcSet._derived (a, f, b**2), the end points (u_end, v_end,
    # rho_end: phi_lo then phi_hi) and the arguments of the two hypot calls (rx_amp:
    # hypot(hx[0], hy[0]), ry_amp: hypot(hx[1], hy[1])). cos5 = cos(alpha, phi_lo,
    # phi_hi, phi_lo - alpha, phi_hi - alpha), sin3 = sin(alpha, phi_lo, phi_hi), each
    # m long. Returns ArcSet._has_ellipse (any focal offset).
    m = path.shape[0]
    ellipse = False
    for j in range(m):
        dx = rxy[j, 0] - txy[j, 0]
        dy = rxy[j, 1] - txy[j, 1]
        a = path[j] / 2.0
        f = np.sqrt(dx * dx + dy * dy) / 2.0
        w[A, j] = a
        w[F, j] = f
        w[B2, j] = (a - f) * (a + f)
        if f != 0.0:
            ellipse = True
    for j in range(m):
        a, f, b2 = w[A, j], w[F, j], w[B2, j]
        ca, sa = cos5[j], sin3[j]
        for e in range(2):
            c_end, s_end = cos5[(1 + e) * m + j], sin3[(1 + e) * m + j]
            rho = b2 / (a - f * cos5[(3 + e) * m + j]) if ellipse else a
            w[RHO_END + e, j] = rho
            w[U_END + e, j] = (txy[j, 0] + rho * c_end - ox) / res
            w[V_END + e, j] = (txy[j, 1] + rho * s_end - oy) / res
        b = np.sqrt(b2)
        w[HX, j] = a * ca
        w[HY, j] = b * sa
        w[HX + 1, j] = a * sa
        w[HY + 1, j] = b * ca
    return ellipse


@_jit
def extremes(txy: Any, rxy: Any, cos5: Any, sin3: Any, amp: Any, w: Any) -> None:
    # arc_cells_few: the four extreme points (rows k = 0..3 of px, py) and their
    # offsets from the transmitter (the arguments of the bearings' arctan2).
    # amp = (rx_amp, ry_amp), shape (2, m).
    m = w.shape[1]
    for j in range(m):
        ca, sa = cos5[j], sin3[j]
        tx, ty = txy[j, 0], txy[j, 1]
        cx, cy = (tx + rxy[j, 0]) / 2.0, (ty + rxy[j, 1]) / 2.0
        f = w[F, j]
        shear = f * f * sa * ca
        nshear = -shear
        rx_amp, ry_amp = amp[0, j], amp[1, j]
        ox4 = (rx_amp, -rx_amp, shear / ry_amp, nshear / ry_amp)
        oy4 = (shear / rx_amp, nshear / rx_amp, ry_amp, -ry_amp)
        for k in range(4):
            x = cx + ox4[k]
            y = cy + oy4[k]
            w[PX + k, j] = x
            w[PY + k, j] = y
            w[DX + k, j] = x - tx
            w[DY + k, j] = y - ty


@_jit
def firing_cells(
    txy: Any, w: Any, cos5: Any, sin3: Any, phi_lo: Any, phi_hi: Any, modv: Any,
    ellipse: bool, ox: float, oy: float, res: float, rows: int, cols: int,
    arc_tol: float, vertex_near: float, chunk_crossings: int,
    stamp: Any, stamp0: int, keys: Any, arc: Any, cell: Any,
) -> int:  # fmt: skip
    # The rest of arc_cells_few: the bounding boxes in cell units, the grid lines
    # within them, the speed bound, then the supercover kernel (the keys of
    # grid._supercover_chunk) and arc_cells's first occurrence of each (arc, cell),
    # found with stamp[cell] = stamp0 + arc + 1, into arc[:n] and cell[:n].
    # Returns n; -1 where the numpy code must decide (a non-finite value, or more
    # crossings than one chunk of arc_cells holds); -2 - size where keys, arc and
    # cell need ``size`` elements (nothing is changed then).
    m = w.shape[1]
    a = w[A]
    f = w[F]
    b2 = w[B2]
    tx = np.ascontiguousarray(txy[:, 0])
    ty = np.ascontiguousarray(txy[:, 1])
    two_pi = 2.0 * np.pi
    fc = np.empty(m)
    fs = np.empty(m)
    cl = np.empty(m)
    sl = np.empty(m)
    ch = np.empty(m)
    sh = np.empty(m)
    span = np.empty(m)
    bound = np.empty(m)
    xfirst = np.empty(m, dtype=np.int64)
    xcount = np.empty(m, dtype=np.int64)
    yfirst = np.empty(m, dtype=np.int64)
    ycount = np.empty(m, dtype=np.int64)
    turn_u = np.empty(m, dtype=np.bool_)
    turn_v = np.empty(m, dtype=np.bool_)
    up_u = np.empty(m, dtype=np.bool_)
    up_v = np.empty(m, dtype=np.bool_)
    none = np.zeros(0, dtype=np.int64)
    empty = -1
    total = 0
    curve = False
    for j in range(m):
        width = phi_hi[j] - phi_lo[j]
        on = np.empty(5, dtype=np.bool_)
        for k in range(5):
            rel = np.pi - modv[k, j]
            if rel < -1e-12:
                rel = rel + two_pi
            elif rel < 0.0:
                rel = 0.0
            on[k] = rel <= width + 1e-12
        u_lo, u_hi = w[U_END, j], w[U_END + 1, j]
        v_lo, v_hi = w[V_END, j], w[V_END + 1, j]
        ue0 = (w[PX, j] - ox) / res if on[0] else u_lo
        ue1 = (w[PX + 1, j] - ox) / res if on[1] else u_lo
        ve0 = (w[PY + 2, j] - oy) / res if on[2] else v_lo
        ve1 = (w[PY + 3, j] - oy) / res if on[3] else v_lo
        turn_u[j] = on[0] or on[1]
        turn_v[j] = on[2] or on[3]
        up_u[j] = u_hi > u_lo
        up_v[j] = v_hi > v_lo
        for axis in range(2):
            if axis == 0:
                w0, w1, w2, w3, limit = u_lo, u_hi, ue0, ue1, cols
            else:
                w0, w1, w2, w3, limit = v_lo, v_hi, ve0, ve1, rows
            if not (np.isfinite(w0) and np.isfinite(w1) and np.isfinite(w2) and np.isfinite(w3)):
                return empty
            lo = min(min(w0, w1), min(w2, w3))
            hi = max(max(w0, w1), max(w2, w3))
            first = max(math.floor(lo) + 1, 0)
            last = min(math.ceil(hi) - 1, limit)
            count = max(last - first + 1, 0)
            total += count
            if axis == 0:
                xfirst[j], xcount[j] = first, count
            else:
                yfirst[j], ycount[j] = first, count
        ca, sa = cos5[j], sin3[j]
        fc[j] = f[j] * ca
        fs[j] = f[j] * sa
        if fc[j] != 0.0 or fs[j] != 0.0:
            curve = True
        cl[j], ch[j] = cos5[m + j], cos5[2 * m + j]
        sl[j], sh[j] = sin3[m + j], sin3[2 * m + j]
        span[j] = width
        rho_max = max(w[RHO_END, j], w[RHO_END + 1, j]) if ellipse else a[j]
        if on[4]:
            rho_max = b2[j] / (a[j] - f[j])
        q = rho_max * f[j] / b2[j]
        bound[j] = rho_max * np.sqrt(1.0 + q * q)
    if 2 * total + 2 * m > chunk_crossings:
        return empty
    capacity = 0
    for j in range(m):
        capacity += 2 * (xcount[j] + ycount[j]) + 1
    if keys.shape[0] < 4 * capacity:
        return -2 - 4 * capacity
    size = rows * cols
    ell = np.empty(m, dtype=np.bool_)
    ell[:] = curve
    n = supercover(
        a, b2, fc, fs, tx, ty, cl, sl, ch, sh, span, bound,
        xfirst, xcount, yfirst, ycount, turn_u, turn_v, up_u, up_v,
        ox, oy, res, rows, cols, size, ell, arc_tol, vertex_near, keys,
        False, 0, none, none,
    )  # fmt: skip
    if n < 0:
        return empty
    got = 0
    for i in range(n):
        k = keys[i]
        j = k // size
        c = k - j * size
        mark = stamp0 + j + 1
        if stamp[c] != mark:
            stamp[c] = mark
            arc[got] = j
            cell[got] = c
            got += 1
    return got


@_jit
def vt_votes(cell: Any, votes: Any, grid: Any, threshold: int) -> None:
    # VTOnline.update on a grid: one vote per (arc, cell), the thresholded map kept.
    for i in range(cell.shape[0]):
        c = cell[i]
        votes[c] += 1
        grid[c] = votes[c] >= threshold


@_jit
def dm_votes(
    cell: Any, votes: Any, cell_offsets: Any, by_cell: Any, tail: Any,
    entry: Any, owner: Any, ray_max: Any, touched: Any, seen: Any,
) -> tuple[Any, Any]:  # fmt: skip
    # DMOnline.update's votes and running maxima: add the votes, raise the
    # maximum of every ray through a voted cell, and list (sorted, once each) the
    # voted cells and the rays whose cell there reached their maximum.
    # touched, seen: scratch bool arrays of the grid's and the rays' sizes, left all False.
    nc = 0
    uniq = np.empty(cell.shape[0], dtype=np.int64)
    for i in range(cell.shape[0]):
        c = cell[i]
        votes[c] += 1
        if not touched[c]:
            touched[c] = True
            uniq[nc] = c
            nc += 1
    flat = np.sort(uniq[:nc])
    for i in range(nc):
        touched[flat[i]] = False
    # the entries of the voted cells: the CSR part, then the tail in order
    count = 0
    for i in range(nc):
        count += cell_offsets[flat[i] + 1] - cell_offsets[flat[i]]
    ent = np.empty(count + tail.shape[0], dtype=np.int64)
    ne = 0
    for i in range(nc):
        for e in range(cell_offsets[flat[i]], cell_offsets[flat[i] + 1]):
            ent[ne] = by_cell[e]
            ne += 1
    if tail.shape[0]:
        for i in range(nc):
            touched[flat[i]] = True
        for t in range(tail.shape[0]):
            if touched[entry[tail[t]]]:
                ent[ne] = tail[t]
                ne += 1
        for i in range(nc):
            touched[flat[i]] = False
    for i in range(ne):
        e = ent[i]
        v = votes[entry[e]]
        if v > ray_max[owner[e]]:
            ray_max[owner[e]] = v
    rays = np.empty(ne, dtype=np.int64)
    nr = 0
    for i in range(ne):
        e = ent[i]
        r = owner[e]
        if votes[entry[e]] >= ray_max[r] and not seen[r]:
            seen[r] = True
            rays[nr] = r
            nr += 1
    for i in range(nr):
        seen[rays[i]] = False
    return flat, np.sort(rays[:nr])


@_jit
def arcs_valid(
    path: Any, rx: Any, mins: Any, maxs: Any, lo: float, hi: float, ok: Any, counts: Any
) -> bool:  # fmt: skip
    # FiringArcs.valid (a finite range path / 2 within the receiver's limits: lo, hi, or
    # per receiver mins[rx], maxs[rx] when those are given) into ok, and
    # Readings.status_counts (no echo, too close, invalid, out of limits) into counts.
    # Returns whether any reading is valid.
    for j in range(4):
        counts[j] = 0
    anyone = False
    for i in range(path.shape[0]):
        p = path[i]
        r = p / 2.0
        low = lo if mins.shape[0] == 0 else mins[rx[i]]
        high = hi if maxs.shape[0] == 0 else maxs[rx[i]]
        good = np.isfinite(r) and r >= low and r <= high
        ok[i] = good
        anyone = anyone or good
        if p == np.inf:
            counts[0] += 1
        elif p == -np.inf:
            counts[1] += 1
        elif p != p:
            counts[2] += 1
        elif not good:
            counts[3] += 1
    return anyone


@_jit
def arcs_candidates(
    path: Any, tx: Any, rx: Any, tx_pose: Any, rx_pose: Any, ok: Any, hbs: Any, hb: float,
    absorption: float, tvg: bool, start: float, full: float, width: float, steps: int,
    idx: Any, v: Any,
) -> tuple[int, int, int]:  # fmt: skip
    # FiringArcs.__call__ up to the effective beam: the candidates (valid, not
    # degenerate; idx[0, :nc]), their half beams (v[0, :nc]), and for the bistatic
    # ones (idx[1, :nb], positions in the candidates) the exponent of spreading's
    # 10 ** x (v[1, :nb]) and the end of tvg_threshold's gain step (v[2, :nb]).
    # Returns (degenerate, nc, nb).
    n = path.shape[0]
    nc = 0
    nb = 0
    degenerate = 0
    for i in range(n):
        if not ok[i]:
            continue
        if tx[i] != rx[i]:
            dx = rx_pose[i, 0] - tx_pose[i, 0]
            dy = rx_pose[i, 1] - tx_pose[i, 1]
            if not path[i] > np.sqrt(dx * dx + dy * dy):
                degenerate += 1
                continue
            idx[1, nb] = nc
            nb += 1
        idx[0, nc] = i
        v[0, nc] = hb if hbs.shape[0] == 0 else hbs[tx[i]]
        nc += 1
    for q in range(nb):
        p = path[idx[0, idx[1, q]]]
        v[1, q] = -absorption * p / 20.0
        if tvg:
            k = np.floor((p - start) / width)
            k = min(max(k, 0.0), steps - 1.0)
            v[2, q] = full if p >= full else start + (k + 1.0) * width
    return degenerate, nc, nb


@_jit
def arcs_ratio(
    e10: Any, pw: Any, path: Any, cand: Any, bi: Any, spread_full: float, margin: float,
    has_margin: bool, burst: float, tvg: bool, s: Any,
) -> None:  # fmt: skip
    # effective_half_beamwidth's ratio max(spreading(p) / required(p), 1) into s[8],
    # from e10 = 10 ** expo and pw = (full / end) ** exponent (numpy's).
    for q in range(bi.shape[0]):
        p = path[cand[bi[q]]]
        th = spread_full * pw[q] if tvg else spread_full
        if has_margin:
            th = th * margin
        r = (e10[q] / p) / (th / burst)
        s[8, q] = r if r > 1.0 else 1.0


@_jit
def arcs_edges(
    lg: Any, v: Any, path: Any, tx_pose: Any, rx_pose: Any, cand: Any, bi: Any, s: Any
) -> None:  # fmt: skip
    # The effective half beam (max(hb sqrt(log(ratio) / 2), hb)) and
    # _receiver_edges up to its cosines: rows 0-7 of s are half, a, f, b2, -dy,
    # -dx and chi (the -half edge, the +half edge).
    for q in range(bi.shape[0]):
        i = cand[bi[q]]
        hb = v[0, bi[q]]
        theta = hb * np.sqrt(lg[q] / 2.0)
        half = theta if theta > hb else hb
        a = path[i] / 2.0
        dx = rx_pose[i, 0] - tx_pose[i, 0]
        dy = rx_pose[i, 1] - tx_pose[i, 1]
        f = np.sqrt(dx * dx + dy * dy) / 2.0
        s[0, q] = half
        s[1, q] = a
        s[2, q] = f
        s[3, q] = (a - f) * (a + f)
        s[4, q] = -dy
        s[5, q] = -dx
        psi_r = rx_pose[i, 2]
        s[6, q] = psi_r + -half
        s[7, q] = psi_r + half


@_jit
def arcs_ends(
    cos4: Any, sin2: Any, tx_pose: Any, rx_pose: Any, cand: Any, bi: Any, s: Any
) -> None:  # fmt: skip
    # _receiver_edges: the beam edges on the ellipse as offsets from the
    # transmitter, into s[9:11] (y; the -half edge, the +half edge) and s[11:13] (x).
    for q in range(bi.shape[0]):
        i = cand[bi[q]]
        a, f, b2 = s[1, q], s[2, q], s[3, q]
        for e in range(2):
            rho = b2 / (a - f * cos4[e, q])
            qx = rx_pose[i, 0] + rho * cos4[2 + e, q]
            qy = rx_pose[i, 1] + rho * sin2[e, q]
            s[9 + e, q] = qy - tx_pose[i, 1]
            s[11 + e, q] = qx - tx_pose[i, 0]


@_jit
def arcs_select(
    ang: Any, s: Any, v: Any, cand: Any, bi: Any, tx: Any, rx: Any, path: Any,
    tx_pose: Any, rx_pose: Any, fout: Any, iout: Any, xy: Any, kind: Any,
) -> int:  # fmt: skip
    # FiringArcs.__call__ from the bistatic interval on: the interval of each
    # candidate (the receiver's edges clipped to the effective half beam), the arcs
    # kept (lo <= hi) and their fields: fout rows path, phi_lo (wrap_angle(psi_t + lo):
    # pi - mod(pi - (psi_t + lo), 2 pi), numpy's mod), phi_hi (phi_lo + width),
    # tx_heading, rx_heading; iout rows source, tx, rx; xy[0] tx_xy, xy[1] rx_xy; kind.
    # ang: numpy's arctan2 of the receiver's beam edges seen from the transmitter, shape
    # (2, nb); the interval's bounds are wrap_angle(ang - psi_t). Returns the number kept.
    # fout row 5: the half beam of the arc, the effective one of a bistatic arc
    # (effective_half_beamwidth of its path, the transmitter's nominal beam), the nominal
    # one of a circle (bu's per-arc beam under bistatic_sector="effective").
    nc = cand.shape[0]
    lo = np.empty(nc)
    hi = np.empty(nc)
    beam = np.empty(nc)
    for c in range(nc):
        lo[c] = -v[0, c]
        hi[c] = v[0, c]
        beam[c] = v[0, c]
    two_pi = 2.0 * np.pi
    for q in range(bi.shape[0]):
        half = s[0, q]
        beam[bi[q]] = half
        nh = -half
        psi_q = tx_pose[cand[bi[q]], 2]
        b0 = np.pi - remainder(np.pi - (ang[0, q] - psi_q), two_pi)
        b1 = np.pi - remainder(np.pi - (ang[1, q] - psi_q), two_pi)
        lo[bi[q]] = nh if nh >= b0 else b0
        hi[bi[q]] = half if half <= b1 else b1
    k = 0
    for c in range(nc):
        if not lo[c] <= hi[c]:
            continue
        i = cand[c]
        iout[0, k] = i
        iout[1, k] = tx[i]
        iout[2, k] = rx[i]
        kind[k] = 1 if tx[i] != rx[i] else 0
        xy[0, k, 0], xy[0, k, 1] = tx_pose[i, 0], tx_pose[i, 1]
        xy[1, k, 0], xy[1, k, 1] = rx_pose[i, 0], rx_pose[i, 1]
        psi_t = tx_pose[i, 2]
        fout[0, k] = path[i]
        phi_lo = np.pi - remainder(np.pi - (psi_t + lo[c]), two_pi)
        fout[1, k] = phi_lo
        fout[2, k] = phi_lo + (hi[c] - lo[c])
        fout[3, k] = psi_t
        fout[4, k] = rx_pose[i, 2]
        fout[5, k] = beam[c]
        k += 1
    return k


@_jit
def dm_rerank(
    rays: Any, offsets: Any, entry: Any, votes: Any, ray_max: Any, threshold: int,
    n_ties: Any, coin: Any, kept: Any, keepers: Any, grid: Any,
) -> Any:  # fmt: skip
    # DMOnline._rerank: on each ray, the cells tied at its maximum (and at least
    # threshold), the median tie kept (rank (n - 1) // 2, or n / 2 - 1 + coin for
    # even n), the keepers of the cells that changed hands and the map there.
    # Returns the flat cells that moved: the old kept cells, then the new ones.
    nr = rays.shape[0]
    old = np.empty(nr, dtype=np.int64)
    new = np.empty(nr, dtype=np.int64)
    for q in range(nr):
        r = rays[q]
        top = ray_max[r]
        n = 0
        for e in range(offsets[r], offsets[r + 1]):
            v = votes[entry[e]]
            if v == top and v >= threshold:
                n += 1
        n_ties[r] = n
        target = (n - 1) // 2 + (coin[r] if n % 2 == 0 else 0)
        chosen = -1
        rank = 0
        for e in range(offsets[r], offsets[r + 1]):
            v = votes[entry[e]]
            if v == top and v >= threshold:
                if rank == target:
                    chosen = entry[e]
                    break
                rank += 1
        old[q] = kept[r]
        new[q] = chosen
        kept[r] = chosen
    no = 0
    nn = 0
    for q in range(nr):
        if new[q] != old[q]:
            if old[q] >= 0:
                keepers[old[q]] -= 1
                old[no] = old[q]
                no += 1
            if new[q] >= 0:
                keepers[new[q]] += 1
                new[nn] = new[q]
                nn += 1
    moved = np.empty(no + nn, dtype=np.int64)
    moved[:no] = old[:no]
    moved[no:] = new[:nn]
    for i in range(no + nn):
        grid[moved[i]] = keepers[moved[i]] > 0
    return moved


@_jit
def pm_angles(
    kind: Any, txy: Any, rxy: Any, phi_lo: Any, phi_hi: Any, heading: Any, w: Any
) -> None:
    # plugins' pm._marks_xy: the angle of each mark (w[0]: the line of sight of a
    # circle, phi_mid of an ellipse) and the focal offsets dy, dx (w[1], w[2]; the
    # arguments of the axis angle's arctan2).
    for j in range(kind.shape[0]):
        w[0, j] = heading[j] if kind[j] == 0 else (phi_lo[j] + phi_hi[j]) / 2.0
        w[1, j] = rxy[j, 1] - txy[j, 1]
        w[2, j] = rxy[j, 0] - txy[j, 0]


@_jit
def pm_marks(
    kind: Any, txy: Any, path: Any, w: Any, cos2: Any, sin1: Any, ox: float, oy: float,
    res: float, rows: int, cols: int, grid: Any, marks: Any, rc: Any,
) -> int:  # fmt: skip
    # pm._marks_xy and PMOnline.update on a grid: the marks T + rho (cos, sin)(angle)
    # (rho = a for a circle, b**2 / (a - f cos(phi - alpha)) for an ellipse) that
    # fall on the grid into marks[:k] and their cells into rc[:, :k], set in grid.
    # cos2 = cos(angle, phi - alpha), sin1 = sin(angle). Returns k; -1 where a mark
    # is not finite or too far for int64 cells (the numpy code decides).
    m = kind.shape[0]
    k = 0
    for j in range(m):
        a = path[j] / 2.0
        if kind[j] == 0:
            rho = a
        else:
            dy, dx = w[1, j], w[2, j]
            f = np.sqrt(dx * dx + dy * dy) / 2.0
            b2 = (a - f) * (a + f)
            rho = b2 / (a - f * cos2[m + j])
        x = txy[j, 0] + rho * cos2[j]
        y = txy[j, 1] + rho * sin1[j]
        u = np.floor((x - ox) / res)
        v = np.floor((y - oy) / res)
        if not (np.abs(u) < 2.0**62 and np.abs(v) < 2.0**62):
            return -1
        col = np.int64(u)
        row = np.int64(v)
        if row >= 0 and row < rows and col >= 0 and col < cols:
            marks[k, 0] = x
            marks[k, 1] = y
            rc[0, k] = row
            rc[1, k] = col
            k += 1
    for i in range(k):
        grid[rc[0, i] * cols + rc[1, i]] = True
    return k
