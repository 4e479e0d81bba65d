"""Run a block with ``SONARMAP_NUMBA`` set: the on-line kernels on ("1") or off ("0")."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def numba_mode(mode: str) -> Iterator[None]:
    """``SONARMAP_NUMBA=mode`` inside the block (mappers read it when they are made)."""
    old = os.environ.get("SONARMAP_NUMBA")
    os.environ["SONARMAP_NUMBA"] = mode
    try:
        yield
    finally:
        if old is None:
            del os.environ["SONARMAP_NUMBA"]
        else:
            os.environ["SONARMAP_NUMBA"] = old
