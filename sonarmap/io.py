"""Reading and writing sonar data through format plugins.

A format is an object with a ``name``, ``suffixes`` (lower-case, with the dot),
``kinds`` (what it holds: any of ``"run"``, ``"readings"``, ``"arcs"``,
``"map"``) and ``read(path)`` and/or ``write(obj, path)``. Formats are found by
suffix unless named; a directory holding ``metadata.yaml`` (a ROS 2 bag) is read
by the ``rosbag`` format. Writers should write through :func:`atomic_output`, so a
failure never leaves a half-written file and never touches the input.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from sonarmap.errors import FormatError

__all__ = [
    "ROS2_BAG_FORMAT",
    "Format",
    "atomic_output",
    "convert",
    "find_format",
    "kind_of",
    "read",
    "write",
]

#: The format that reads a directory holding ``metadata.yaml`` (a ROS 2 bag).
ROS2_BAG_FORMAT = "rosbag"


@runtime_checkable
class Format(Protocol):
    """A file format a plugin provides (``read`` and ``write`` are each optional)."""

    @property
    def name(self) -> str: ...

    @property
    def suffixes(self) -> tuple[str, ...]: ...

    @property
    def kinds(self) -> tuple[str, ...]: ...


def kind_of(obj: Any) -> str:
    """``"run"``, ``"readings"``, ``"arcs"`` or ``"map"`` for a sonarmap object."""
    from sonarmap.arcs import ArcSet
    from sonarmap.maps import Map
    from sonarmap.readings import Readings
    from sonarmap.run import Run

    for cls, kind in ((Run, "run"), (Readings, "readings"), (ArcSet, "arcs"), (Map, "map")):
        if isinstance(obj, cls):
            return kind
    raise TypeError(f"cannot write a {type(obj).__name__}")


def _suffix(path: Path) -> str:
    name = path.name.lower()
    # longest known multi-part suffixes first
    for multi in (".geo.json", ".run.npz", ".map.npz"):
        if name.endswith(multi):
            return multi
    return path.suffix.lower()


def find_format(path: str | os.PathLike[str], *, mode: str, name: str | None = None) -> Any:
    """The format to ``mode`` (``"read"`` or ``"write"``) ``path`` with.

    Raises
    ------
    FormatError
        If ``name`` is unknown or cannot ``mode``, or no format (or more than one)
        claims the suffix.
    """
    from sonarmap.registry import load_registries

    formats = load_registries().formats
    p = Path(path)
    if name is not None:
        fmt = formats[name]
        if not hasattr(fmt, mode):
            raise FormatError(f"{p}: format {name!r} cannot {mode}")
        return fmt
    if mode == "read" and p.is_dir() and (p / "metadata.yaml").is_file():
        # a ROS 2 bag directory (what `ros2 bag record` writes)
        if ROS2_BAG_FORMAT not in formats.names():
            raise FormatError(
                f"{p}: a ROS 2 bag directory, but no installed format reads ROS bags "
                "(pip install 'sonarmap[ros]')"
            )
        return formats[ROS2_BAG_FORMAT]
    candidates = formats.for_suffix(_suffix(p), mode=mode)
    if not candidates and _suffix(p) != p.suffix.lower():
        candidates = formats.for_suffix(p.suffix.lower(), mode=mode)
    if not candidates:
        known = sorted({s for f in formats.values() if hasattr(f, mode) for s in f.suffixes})
        raise FormatError(
            f"{p}: no installed format can {mode} {p.suffix or 'files without a suffix'!r}; "
            f"known suffixes: {', '.join(known) or 'none'}"
        )
    if len(candidates) > 1:
        names = ", ".join(f.name for f in candidates)
        raise FormatError(f"{p}: several formats claim {p.suffix!r} ({names}); choose one")
    return candidates[0]


def read(
    path: str | os.PathLike[str],
    *,
    format: str | None = None,
    options: Mapping[str, Any] | None = None,
) -> Any:
    """Read a Run, Readings, ArcSet or Map from ``path``.

    Parameters
    ----------
    path : path-like
        The file (or ROS 2 bag directory).
    format : str, optional
        The format's name; by default chosen by suffix.
    options : mapping, optional
        Keyword options for the format's reader (e.g. ``sensors``, ``topics``
        for ROS bags); refused by a reader that does not take them.

    Raises
    ------
    FormatError
        If the file is missing, unreadable or malformed (message starts ``path:``),
        or the format's reader takes none of ``options``.
    """
    p = Path(path)
    if not p.exists():
        raise FormatError(f"{p}: no such file or directory")
    fmt = find_format(p, mode="read", name=format)
    if not options:
        return fmt.read(p)
    import inspect

    accepted = inspect.signature(fmt.read).parameters
    unknown = sorted(k for k in options if k not in accepted)
    if unknown:
        raise FormatError(
            f"{p}: the {fmt.name} reader takes no option {unknown[0]!r} "
            f"(it takes: {', '.join(k for k in accepted if k != 'path') or 'none'})"
        )
    return fmt.read(p, **options)


def write(obj: Any, path: str | os.PathLike[str], *, format: str | None = None) -> None:
    """Write ``obj`` to ``path`` in the format its suffix (or ``format``) names.

    Raises
    ------
    FormatError
        If the format cannot hold this kind of object, or writing fails.
    """
    p = Path(path)
    fmt = find_format(p, mode="write", name=format)
    kind = kind_of(obj)
    if kind not in fmt.kinds:
        # a Run's readings can go wherever readings can
        if kind == "run" and "readings" in fmt.kinds:
            obj, kind = obj.readings, "readings"
        else:
            raise FormatError(
                f"{p}: format {fmt.name!r} cannot hold a {kind} (holds {'/'.join(fmt.kinds)})"
            )
    fmt.write(obj, p)


def convert(
    src: str | os.PathLike[str],
    dst: str | os.PathLike[str],
    *,
    from_format: str | None = None,
    to_format: str | None = None,
    options: Mapping[str, Any] | None = None,
) -> Any:
    """Read ``src`` (with reader ``options``, see :func:`read`) and write it to ``dst``.

    Returns the object converted.

    Raises
    ------
    FormatError
        If ``dst`` is ``src`` (the input is never overwritten) or either side fails.
    """
    s, d = Path(src), Path(dst)
    if d.exists() and s.exists() and os.path.samefile(s, d):
        raise FormatError(f"{d}: refusing to overwrite the input file")
    obj = read(s, format=from_format, options=options)
    write(obj, d, format=to_format)
    return obj


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str], *, directory: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    On any exception the temporary file (or directory) is removed and ``path``
    is left as it was, so a failed write never leaves a partial file.

    Parameters
    ----------
    path : path-like
        The final destination.
    directory : bool
        Yield a temporary *directory* path that does not yet exist (for formats
        such as ROS 2 bags that are directories).
    """
    final = Path(path)
    parent = final.parent if str(final.parent) else Path(".")
    if not parent.is_dir():
        raise FormatError(f"{final}: directory {parent} does not exist")
    fd, tmp_name = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=parent)
    os.close(fd)
    tmp = Path(tmp_name)
    if directory:
        tmp.unlink()
    try:
        yield tmp
        if directory and final.exists():
            import shutil

            shutil.rmtree(final) if final.is_dir() else final.unlink()
        os.replace(tmp, final)
    except BaseException:
        if tmp.is_dir():
            import shutil

            shutil.rmtree(tmp, ignore_errors=True)
        else:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
        raise
