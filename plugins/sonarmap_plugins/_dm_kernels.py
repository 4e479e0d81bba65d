"""The numba kernel of dm's directional maxima (imported only when numba is; see :mod:`._dm_jit`).

A module-level function, so that numba's on-disk cache finds it again in the next process.
Integer work only (vote counts compared and counted), so it keeps exactly the cells
:func:`sonarmap_plugins.dm._ray_maxima` keeps.
"""

# mypy: disable-error-code="misc"
from __future__ import annotations

from typing import Any

import numba

__all__ = ["ray_maxima"]

_jit = numba.njit(cache=True, error_model="numpy", fastmath=False, nogil=True)


@_jit
def ray_maxima(flat: Any, off: Any, votes: Any, coin: Any, low: int, out: Any) -> int:
    # Ray k owns flat[off[k]:off[k + 1]]. Its candidates are the cells at the ray's
    # largest vote, if that is at least ``low``; of n candidates the one of rank
    # (n - 1) // 2 (n odd) or n // 2 - 1 + coin[k] (n even) is written to out.
    kept = 0
    for k in range(off.shape[0] - 1):
        e0, e1 = off[k], off[k + 1]
        if e0 == e1:
            continue
        best = votes[flat[e0]]
        n = 1
        for e in range(e0 + 1, e1):
            v = votes[flat[e]]
            if v > best:
                best = v
                n = 1
            elif v == best:
                n += 1
        if best < low:
            continue
        target = (n - 1) // 2 + (coin[k] if n % 2 == 0 else 0)
        for e in range(e0, e1):
            if votes[flat[e]] == best:
                if target == 0:
                    out[kept] = flat[e]
                    kept += 1
                    break
                target -= 1
    return kept
