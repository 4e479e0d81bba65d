"""Private helper: the read-only arrays held by the core's value objects.

Every frozen dataclass of the core (:class:`~sonarmap.readings.Readings`,
:class:`~sonarmap.arcs.ArcSet`, :class:`~sonarmap.graph.IntersectionTable`,
:class:`~sonarmap.maps.Map`, ...) stores its arrays as private, read-only
copies so that nobody can change a value object after it was validated.
:func:`frozen` is the one place that makes them.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, DTypeLike, NDArray

__all__ = ["frozen"]


def frozen(
    a: ArrayLike,
    *,
    dtype: DTypeLike | None = None,
    reshape: int | tuple[int, ...] | None = None,
    shape: tuple[int, ...] | None = None,
    name: str = "array",
    owner: str = "",
    error: type[Exception] = ValueError,
    copy: bool | None = True,
    order: Literal["K", "C"] = "K",
) -> NDArray[Any]:
    """Return ``a`` as a read-only array, by default a private copy.

    Parameters
    ----------
    a : array_like
        The values.
    dtype : data-type, optional
        Convert to this type; ``None`` keeps (or infers) the type of ``a``.
    reshape : int or tuple of int, optional
        Reshape the array to this (``-1`` allowed) before anything else is checked.
    shape : tuple of int, optional
        The shape the array must have (after ``reshape``).
    name, owner : str
        Name the array in the shape error: ``"{owner}.{name} must have shape ..."``
        (just ``name`` when ``owner`` is empty).
    error : type of Exception, default ValueError
        What to raise when the shape is wrong.
    copy : bool or None, default True
        As in :func:`numpy.array`: ``True`` always copies; ``None`` copies only
        when the type or the memory layout must change (and then the result may
        be ``a`` itself, made read-only in place).
    order : {"K", "C"}, default "K"
        Memory layout, as in :func:`numpy.array` (``"C"``: C-contiguous).

    Returns
    -------
    numpy.ndarray
        The array, with ``flags.writeable`` False.

    Raises
    ------
    Exception
        ``error``, when ``shape`` is given and the array does not have it.

    Examples
    --------
    >>> import numpy as np
    >>> a = frozen([1, 2, 3], dtype=np.float64, shape=(3,), name="x", owner="Thing")
    >>> a.tolist(), a.flags.writeable
    ([1.0, 2.0, 3.0], False)
    >>> frozen([1, 2], shape=(3,), name="x", owner="Thing")
    Traceback (most recent call last):
    ...
    ValueError: Thing.x must have shape (3,), got (2,)
    """
    arr: NDArray[Any] = np.array(a, dtype=dtype, copy=copy, order=order)
    if reshape is not None:
        arr = arr.reshape(reshape)
    if shape is not None and arr.shape != shape:
        label = f"{owner}.{name}" if owner else name
        raise error(f"{label} must have shape {shape}, got {arr.shape}")
    arr.flags.writeable = False
    return arr
