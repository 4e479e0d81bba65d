"""Compiled kernels of bu's batch update (optional, numba): the per-cell loop, fused.

:func:`sonarmap_plugins.bu.elfes_grids` runs :func:`sums` when numba is installed (the
``fast`` extra) and the work is large enough, and its numpy code otherwise. The kernels
(:mod:`._bu_kernels`) give **the same fixed-point sums bit for bit**: they evaluate the
numpy code's expressions in the same order with only correctly rounded operations and
no fast-math, and the transcendental functions stay numpy's (``arctan2`` and ``log1p``
run on the kernels' outputs, numpy's ``sin``/``cos`` per arc before them), since a
compiled kernel's libm may differ from numpy's in the last bit. A cell whose update is
exactly zero is skipped (it adds a zero term). They save the numpy code's temporaries
and its padding, about two thirds of its time; numba's import and cache load costs about
0.5 CPU s once per process (as :mod:`sonarmap._supercover_jit`'s). ``SONARMAP_NUMBA``
decides as there: ``1`` always, ``0`` never, unset or ``auto`` from :data:`MIN_CELLS`
(sector cells) on, where the time saved passes the import.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from sonarmap.grid import GridSpec
    from sonarmap_plugins.bu import _Sectors

__all__ = ["MIN_CELLS", "sums", "wanted"]

#: Sector cells from which ``auto`` runs the kernels: at about 40 ns a cell saved, the
#: 0.5 CPU s of numba's import pays from about 1.2e7 (the ``room`` replica has 2.2e6).
MIN_CELLS = 12_000_000

#: Cells evaluated at a time (their arrays stay in cache).
_CHUNK_CELLS = 1 << 16

_KERNELS: dict[str, Any] = {}


def wanted(cells: int) -> bool:
    """Whether to run the kernels on ``cells`` sector cells (see the module notes)."""
    mode = os.environ.get("SONARMAP_NUMBA", "auto")
    if mode == "0" or (mode != "1" and cells < MIN_CELLS):
        return False
    if not _KERNELS:
        try:
            from sonarmap_plugins import _bu_kernels as k
        except ImportError:
            return False
        _KERNELS.update(geometry=k.geometry, terms=k.terms, accumulate=k.accumulate)
    return True


def sums(
    sectors: _Sectors,
    spec: GridSpec,
    r_min: float,
    r_eps: float,
    log_e: np.ndarray[Any, np.dtype[np.int64]],
    log_o: np.ndarray[Any, np.dtype[np.int64]],
) -> bool:
    """Add every sector cell's fixed-point terms to ``log_e`` and ``log_o``, or return False.

    False (nothing added) when the kernels are not wanted; the caller runs the numpy code.
    """
    from sonarmap_plugins.bu import _LOG_FLOOR, LOG_QUANTUM

    z = sectors
    total = int(z.n.sum())
    if not wanted(total):
        return False
    # the circles' pairs first: a chunk of circles needs no receiver's arctan2
    order = np.argsort(z.ell.take(z.arc), kind="stable")
    arc, row, c_lo, j0, n = (x.take(order) for x in (z.arc, z.row, z.c_lo, z.j0, z.n))
    n_circle = int(np.count_nonzero(~z.ell.take(z.arc)))
    at = np.zeros(n.shape[0] + 1, dtype=np.int64)
    np.cumsum(n, out=at[1:])
    geometry, terms, accumulate = (_KERNELS[k] for k in ("geometry", "terms", "accumulate"))
    ox, oy = spec.origin
    res, n_cols = float(spec.resolution), int(spec.shape[1])
    width = min(total, _CHUNK_CELLS + int(n.max(initial=0)))
    sigma, across, along, across_r, along_r = (np.zeros(width) for _ in range(5))
    flat_e, flat_o = np.empty(width, dtype=np.int64), np.empty(width, dtype=np.int64)
    q_e, q_o = np.empty(width), np.empty(width)
    ends = np.searchsorted(at, np.arange(_CHUNK_CELLS, total, _CHUNK_CELLS), side="right") - 1
    bounds = np.unique(np.concatenate([[0, n_circle], ends, [n.shape[0]]]))
    scale = 1.0 / LOG_QUANTUM
    for p0, p1 in zip(bounds[:-1].tolist(), bounds[1:].tolist()):
        m = int(at[p1] - at[p0])
        geometry(
            p0, p1, at, arc, row, c_lo, j0, n, float(ox), float(oy), res,
            z.t_x, z.t_y, z.ux, z.uy, z.r_x, z.r_y, z.vx, z.vy, z.ell, z.common,
            sigma, across, along, across_r, along_r,
        )  # fmt: skip
        theta = np.arctan2(across[:m], along[:m])
        ellipses = z.common and p0 >= n_circle
        theta_r = np.arctan2(across_r[:m], along_r[:m]) if ellipses else theta
        ne, no = terms(
            p0, p1, at, arc, row, c_lo, j0, n, n_cols, z.r, z.hb, z.ell, z.common,
            float(r_min), float(r_eps), theta, theta_r, sigma, flat_e, q_e, flat_o, q_o,
        )  # fmt: skip
        for flat, q, count, acc in ((flat_e, q_e, ne, log_e), (flat_o, q_o, no, log_o)):
            with np.errstate(divide="ignore"):
                log_q = np.log1p(np.negative(q[:count]))
            accumulate(flat[:count], log_q, _LOG_FLOOR, scale, acc)
    return True
