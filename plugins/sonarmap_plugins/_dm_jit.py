"""Compiled directional maxima of dm's batch build (optional, numba).

:func:`sonarmap_plugins.dm.kept_cells` runs :func:`kept_cells` when numba is installed (the
``fast`` extra) and the rays are long enough, and its numpy code otherwise. The kernel
(:mod:`._dm_kernels`) walks every ray twice (its largest vote and the number of cells at it,
then the tied cell of the median rank), with the same coins: the same cells, in the same
order, as the numpy code (integer comparisons only). It saves the numpy code's gathers and
temporaries, about 0.9 ms of 1.2 on the ``room`` replica's 2.3e5 ray cells.
``SONARMAP_NUMBA`` decides as in :mod:`sonarmap._supercover_jit`: ``1`` always, ``0`` never,
unset or ``auto`` from :data:`MIN_ENTRIES` ray cells on, where the ray cells' own kernel
(:func:`sonarmap.grid.ray_cells`) already runs by default, so numba's import is paid.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sonarmap import _supercover_jit

__all__ = ["MIN_ENTRIES", "kept_cells", "wanted"]

#: Ray cells from which ``auto`` runs the kernel (``room`` tiled x36 has 1.6e7).
MIN_ENTRIES = 16_000_000

_KERNELS: dict[str, Any] = {}


def _names() -> dict[str, Any]:
    from sonarmap_plugins import _dm_kernels as k

    return {"ray_maxima": k.ray_maxima}


def wanted(entries: int) -> bool:
    """Whether to run the kernel on ``entries`` ray cells (see the module notes)."""
    return _supercover_jit.policy(entries, MIN_ENTRIES) and _supercover_jit.load(_KERNELS, _names)


def kept_cells(
    flat: np.ndarray[Any, np.dtype[np.signedinteger[Any]]],
    offsets: np.ndarray[Any, np.dtype[np.int64]],
    votes: np.ndarray[Any, np.dtype[np.integer[Any]]],
    coin: np.ndarray[Any, np.dtype[np.int64]],
    low: int,
) -> np.ndarray[Any, np.dtype[np.signedinteger[Any]]]:
    """The flat cells kept on the rays ``flat``/``offsets`` (CSR) of the flat ``votes``.

    Call only when :func:`wanted`.
    """
    out = np.empty(offsets.shape[0] - 1, dtype=flat.dtype)
    n = int(_KERNELS["ray_maxima"](flat, offsets, votes, coin, low, out))
    out.resize(n, refcheck=False)
    return out
