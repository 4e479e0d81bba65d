"""Helpers shared by the built-in formats (private).

Every reader funnels its work through :func:`reading`, so that anything that
goes wrong while parsing a file becomes one :class:`~sonarmap.FormatError`
whose message starts with the path (and a line or record number where the
reader knows one), never another exception.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import warnings
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sonarmap.errors import FormatError
from sonarmap.io import kind_of
from sonarmap.readings import Readings, wrap_angle

__all__ = [
    "MAX_QUOTE",
    "cut",
    "describe",
    "from_json",
    "interpolate_poses",
    "kind_to_write",
    "read_text",
    "reading",
    "readings_of",
    "to_json",
]


@contextlib.contextmanager
def reading(
    path: str | os.PathLike[str], what: str = "", *, keep: tuple[type[BaseException], ...] = ()
) -> Iterator[None]:
    """Turn any exception raised inside the block into a :class:`FormatError`.

    A :class:`FormatError` passes through unchanged; anything else (a numpy
    ``ValueError``, a ``KeyError`` from a missing member, a ``zipfile`` error,
    ``MemoryError`` from an absurd size...) becomes ``FormatError("path: what:
    message")`` chained to the original.

    Parameters
    ----------
    path : path-like
        The file being read (first in the message).
    what : str
        Where in the file, e.g. ``"member 'readings/t'"`` or ``"line 3"``.
    keep : tuple of exception types
        Exceptions to let through unchanged (the caller handles them).
    """
    try:
        with warnings.catch_warnings():
            # a warning while parsing (numpy's "invalid value", a SyntaxWarning from a
            # corrupt .npy header) means the data is not what it claims: an error
            warnings.simplefilter("error")
            yield
    except FormatError:
        raise
    except keep:
        raise
    except (Exception, RecursionError) as exc:  # a reader boundary: report, do not crash
        where = f"{what}: " if what else ""
        raise FormatError(f"{path}: {where}{describe(exc)}") from exc


#: Longest offending value or message quoted in an error, in characters.
MAX_QUOTE = 120


def cut(text: str, limit: int = MAX_QUOTE) -> str:
    """``text`` shortened to ``limit`` characters (with an ellipsis), on one line."""
    one = " ".join(str(text).split())
    return one if len(one) <= limit else one[: limit - 3] + "..."


def describe(exc: BaseException) -> str:
    """What went wrong, in words: an exception a library raised, for a reader's message.

    Libraries signal a corrupt file with exceptions whose text alone says
    nothing (a ``KeyError`` is just the key, a ``MemoryError`` usually nothing);
    each kind gets a sentence, and any text is cut to :data:`MAX_QUOTE`.
    """
    text = str(exc).splitlines()[0] if str(exc).strip() else ""
    if isinstance(exc, MemoryError):
        return "a size in the file is too large to allocate (corrupt or truncated file?)"
    if isinstance(exc, RecursionError):
        return "data nested too deeply to read (corrupt file?)"
    if isinstance(exc, KeyError):
        key = exc.args[0] if exc.args else "?"
        return f"missing or unknown entry {cut(repr(key), 60)} (corrupt or incomplete file?)"
    if isinstance(exc, AssertionError):
        detail = f" ({cut(text, 60)})" if text else ""
        return f"malformed data: an internal consistency check failed{detail}"
    if isinstance(exc, IndexError | EOFError) or type(exc).__name__ == "error":  # struct.error
        return f"truncated or malformed data ({cut(text, 80) or type(exc).__name__})"
    if isinstance(exc, OverflowError):
        return f"a number in the file is out of range ({cut(text, 80)})"
    if not text:
        return f"malformed data ({type(exc).__name__})"
    return cut(text)


def readings_of(obj: Any, path: str | os.PathLike[str], holds: str) -> Readings:
    """The readings to write: ``obj`` itself, or the readings of a Run.

    Parameters
    ----------
    obj : Readings or Run
        What the caller was asked to write.
    path : path-like
        The file to be written (first in the message, as given).
    holds : str
        What the format holds, as the start of the sentence, e.g. ``"ROS bags hold"``.

    Raises
    ------
    FormatError
        ``"{path}: {holds} readings, not a {type}"`` when ``obj`` has no readings.
    """
    readings = getattr(obj, "readings", obj)
    if not isinstance(readings, Readings):
        raise FormatError(f"{path}: {holds} readings, not a {type(obj).__name__}")
    return readings


def kind_to_write(obj: Any, path: str | os.PathLike[str]) -> str:
    """:func:`~sonarmap.io.kind_of` ``obj``, or a :class:`FormatError` naming ``path``.

    Raises
    ------
    FormatError
        ``"{path}: cannot write a {type}"`` when ``obj`` is no Run, Readings, ArcSet or Map.
    """
    try:
        return kind_of(obj)
    except TypeError as exc:
        raise FormatError(f"{path}: {exc}") from None


def read_text(path: Path) -> str:
    """The whole of a UTF-8 text file; a decoding error names the line it is on."""
    data = path.read_bytes()
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise FormatError(f"{path}:{line}: not UTF-8 text ({exc.reason})") from None


# ---------------------------------------------------------------------------- JSON
# Standard JSON has no NaN or infinity. Non-finite floats are written as the
# tagged object {"$float": "nan" | "inf" | "-inf"} and restored on reading, so
# meta data and parameters round-trip exactly (finite floats round-trip through
# repr exactly already).

_TAG = "$float"


def to_json(value: Any, where: str = "value") -> Any:
    """A JSON-encodable copy of ``value`` (non-finite floats tagged).

    Raises
    ------
    TypeError
        If ``value`` holds something JSON cannot represent (the message names where).
    """
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, np.generic):
        return to_json(value.item(), where)
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        if math.isfinite(value):
            return value
        return {_TAG: "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")}
    if isinstance(value, np.ndarray):
        return to_json(value.tolist(), where)
    if isinstance(value, list | tuple):
        return [to_json(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise TypeError(f"{where} has a non-string key {k!r}")
            out[k] = to_json(v, f"{where}.{k}")
        return out
    raise TypeError(f"{where} is a {type(value).__name__}, which JSON cannot hold")


def _untag(obj: dict[str, Any]) -> Any:
    if len(obj) == 1 and _TAG in obj and obj[_TAG] in ("nan", "inf", "-inf"):
        return float(obj[_TAG])
    return obj


def _no_constants(name: str) -> Any:
    raise ValueError(f"non-standard JSON constant {name}")


def from_json(text: str | bytes) -> Any:
    """Parse JSON written by :func:`to_json` (tagged floats restored; bare NaN refused)."""
    return json.loads(text, object_hook=_untag, parse_constant=_no_constants)


def interpolate_poses(
    stamps: NDArray[Any],
    poses: NDArray[np.float64],
    at: NDArray[Any],
    *,
    extrapolate: bool = False,
) -> NDArray[np.float64]:
    """Robot poses at times ``at``, interpolated linearly between samples.

    Parameters
    ----------
    stamps : numpy.ndarray, shape (S,)
        Sample times (any unit; integer nanoseconds or float seconds).
    poses : numpy.ndarray, shape (S, 3)
        ``(x, y, yaw)`` at the samples, metres and radians.
    at : numpy.ndarray, shape (N,)
        Query times, in the unit of ``stamps``.
    extrapolate : bool
        Queries outside the samples continue the end segments linearly instead
        of taking the nearest end.

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        Interpolated poses; yaw turns the shorter way; a query at a sample time
        gives that sample exactly; queries outside the samples take the nearest end
        (or, with ``extrapolate``, continue the end segment).
    """
    order = np.argsort(stamps, kind="stable")
    s, p = stamps[order], poses[order]
    s, keep = np.unique(s, return_index=True)
    p = p[keep]
    if s.size == 1:
        return np.asarray(np.repeat(p, at.shape[0], axis=0), dtype=np.float64)
    i = np.clip(np.searchsorted(s, at), 1, s.size - 1)
    t0, t1 = s[i - 1], s[i]
    w = ((at - t0) / (t1 - t0))[:, None]
    if not extrapolate:
        w = np.clip(w, 0.0, 1.0)
    p0, p1 = p[i - 1], p[i]
    d = p1 - p0
    d[:, 2] = wrap_angle(d[:, 2])
    out = np.asarray(p0 + w * d, dtype=np.float64)
    out[at == t1] = p1[at == t1]  # exact where a sample was taken
    out[:, 2] = wrap_angle(out[:, 2])
    return out
