"""The private read-only array helper shared by the core's value objects."""

from __future__ import annotations

import numpy as np
import pytest

from sonarmap._arrays import frozen
from sonarmap.errors import ReadingsError


def test_frozen_copies_converts_and_locks() -> None:
    src = np.arange(6, dtype=np.int32)
    out = frozen(src, dtype=np.float64, reshape=(-1, 2))
    assert out.dtype == np.float64
    assert out.shape == (3, 2)
    assert not out.flags.writeable
    assert src.flags.writeable
    assert not np.shares_memory(out, src)
    src[0] = 99
    assert out[0, 0] == 0.0


def test_frozen_without_copy_locks_the_array_itself() -> None:
    src = np.arange(4.0)
    out = frozen(src, copy=None, order="C")
    assert out is src
    assert not src.flags.writeable
    strided = np.arange(8.0)[::2]
    out = frozen(strided, copy=None, order="C")
    assert out.flags.c_contiguous
    assert strided.flags.writeable


def test_frozen_names_the_owner_and_raises_the_given_error() -> None:
    with pytest.raises(ValueError, match=r"^Thing\.x must have shape \(3,\), got \(2,\)$"):
        frozen([1, 2], shape=(3,), name="x", owner="Thing")
    with pytest.raises(ReadingsError, match=r"^x must have shape \(2, 2\), got \(4,\)$"):
        frozen(np.zeros(4), shape=(2, 2), name="x", error=ReadingsError)
