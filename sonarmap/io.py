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
import re
import secrets
import shutil
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from sonarmap.errors import FormatError, UnknownFormatError

__all__ = [
    "ROS2_BAG_FORMAT",
    "TEMP_PATTERN",
    "Format",
    "atomic_output",
    "check_distinct",
    "check_writable",
    "convert",
    "files_of",
    "find_format",
    "kind_of",
    "read",
    "remove_stale_temporaries",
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


def check_writable(path: str | os.PathLike[str], *, directory: bool = False) -> None:
    """Refuse, before any work, an output path that cannot be written.

    Raises
    ------
    FormatError
        When the directory of ``path`` does not exist or is not writable, or
        ``path`` is an existing directory and ``directory`` is false.
    """
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise FormatError(f"{p}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise FormatError(f"{p}: directory {parent} is not writable")
    if not directory and p.is_dir():
        raise FormatError(f"{p}: is a directory, not a file")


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
            raise UnknownFormatError(f"{p}: format {name!r} cannot {mode}")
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
        raise UnknownFormatError(
            f"{p}: no installed format can {mode} {p.suffix or 'files without a suffix'!r}; "
            f"known suffixes: {', '.join(known) or 'none'}"
        )
    if len(candidates) > 1:
        names = ", ".join(f.name for f in candidates)
        raise UnknownFormatError(f"{p}: several formats claim {p.suffix!r} ({names}); choose one")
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
    return _read_with(find_format(p, mode="read", name=format), p, options)


def _read_with(fmt: Any, p: Path, options: Mapping[str, Any] | None) -> Any:
    """``fmt.read(p, **options)``, refusing options the reader does not take."""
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


def files_of(fmt: Any, path: str | os.PathLike[str], *, mode: str) -> list[Path]:
    """Every file ``fmt`` reads (``mode="read"``) or writes (``"write"``) for ``path``.

    A format whose data spans several files (ROS ``map_server``: a YAML file and
    the image it names) declares them with a ``files(path, *, mode)`` method;
    for any other format it is ``path`` alone.
    """
    declared = getattr(fmt, "files", None)
    if callable(declared):
        return [Path(p) for p in declared(Path(path), mode=mode)]
    return [Path(path)]


def _identity(path: Path) -> tuple[Path, tuple[int, int] | None]:
    resolved = path.resolve()
    try:
        st = os.stat(path)
    except OSError:
        return resolved, None
    return resolved, (st.st_dev, st.st_ino)


def check_distinct(
    inputs: Sequence[str | os.PathLike[str]], outputs: Sequence[str | os.PathLike[str]]
) -> None:
    """Refuse outputs that would overwrite an input.

    An output clashes with an input when it is the same file (after resolving
    links, or the same inode), lies inside an input directory, or is a
    directory holding an input.

    Raises
    ------
    FormatError
        ``"{output}: refusing to overwrite {input}, an input of this command"``.
    """
    ins = [(Path(p), *_identity(Path(p))) for p in inputs]
    for out in map(Path, outputs):
        ro, oid = _identity(out)
        for given, ri, iid in ins:
            same = ro == ri or (oid is not None and oid == iid)
            if same or ri in ro.parents or ro in ri.parents:
                what = "the input file" if out == given else f"{given}, an input of this command"
                raise FormatError(f"{out}: refusing to overwrite {what}")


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

    No file the conversion writes may be a file it reads: multi-file formats
    declare all of theirs (:func:`files_of`).

    Raises
    ------
    FormatError
        If a file to write is one read (the input is never overwritten) or
        either side fails.
    """
    s, d = Path(src), Path(dst)
    if not s.exists():
        raise FormatError(f"{s}: no such file or directory")
    reader = find_format(s, mode="read", name=from_format)
    writer = find_format(d, mode="write", name=to_format)
    check_distinct(files_of(reader, s, mode="read"), files_of(writer, d, mode="write"))
    obj = _read_with(reader, s, options)
    write(obj, d, format=to_format)
    return obj


#: Names of the temporary files and directories :func:`atomic_output` creates beside
#: an output: ``.NAME.sonarmap-tmp-PID-TAG``. Ones left by a process that no longer
#: runs (killed mid-write) are removed by the next write to the same directory.
TEMP_PATTERN = re.compile(r"^\..+\.sonarmap-tmp-(\d+)-[0-9a-z]+$")


def _temp_name(final: Path) -> Path:
    return final.with_name(f".{final.name}.sonarmap-tmp-{os.getpid()}-{secrets.token_hex(4)}")


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def remove_stale_temporaries(directory: str | os.PathLike[str]) -> list[Path]:
    """Remove the temporary outputs left in ``directory`` by writers that were killed.

    Only names of the :data:`TEMP_PATTERN` whose process id no longer runs are
    removed; returns what was removed.
    """
    removed: list[Path] = []
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return removed
    for entry in entries:
        m = TEMP_PATTERN.match(entry.name)
        if m is None or _alive(int(m.group(1))):
            continue
        path = Path(entry.path)
        try:
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(path)
            else:
                path.unlink()
        except OSError:
            continue
        removed.append(path)
    return removed


def _umask() -> int:
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)  # no /proc: read it the racy way
    os.umask(mask)
    return mask


def _anonymous_file(parent: Path) -> int | None:
    """An unnamed file in ``parent`` (Linux ``O_TMPFILE``), or ``None`` where unsupported."""
    flag = getattr(os, "O_TMPFILE", None)
    if flag is None or not Path("/proc/self/fd").is_dir() or _umask() & 0o600:
        return None  # writers reopen the file by its /proc name: the owner must read and write
    try:
        return os.open(parent, flag | os.O_RDWR | getattr(os, "O_CLOEXEC", 0), 0o666)
    except OSError:
        return None


def _link(fd: int, target: Path) -> None:
    """``linkat(AT_FDCWD, "/proc/self/fd/FD", dir, name, AT_SYMLINK_FOLLOW)``."""
    # os.link calls plain link() (which does not follow the /proc link) unless a dir fd is given
    dirfd = os.open(target.parent if str(target.parent) else ".", os.O_RDONLY)
    try:
        os.link(f"/proc/self/fd/{fd}", target.name, dst_dir_fd=dirfd, follow_symlinks=True)
    finally:
        os.close(dirfd)


def _link_into_place(fd: int, final: Path) -> None:
    """Give the anonymous file ``fd`` the name ``final`` (replacing what is there)."""
    if not os.path.lexists(final):
        try:
            _link(fd, final)  # the file appears, complete, under its name
            return
        except FileExistsError:
            pass
    tmp = _temp_name(final)
    _link(fd, tmp)
    try:
        os.replace(tmp, final)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def _fail(final: Path, exc: OSError) -> FormatError:
    """A write error naming the output, never a temporary name."""
    return FormatError(f"{final}: cannot write: {exc.strerror or type(exc).__name__}")


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str], *, directory: bool = False) -> Iterator[Path]:
    """Yield a temporary path for ``path``; on success it becomes ``path``, whole.

    Every sonarmap writer goes through here, so a failed or killed write never
    leaves a partial output and never touches anything but ``path``:

    * a single file is written into an anonymous file (Linux ``O_TMPFILE``; the
      path yielded is its ``/proc/self/fd`` name) that gets a name only once
      complete; elsewhere into ``.NAME.sonarmap-tmp-PID-TAG`` renamed at the end;
    * a directory, or a file a library insists on creating by name (ROS bags), is
      built inside a directory ``.NAME.sonarmap-tmp-PID-TAG`` and renamed into
      place; such directories left by a killed process are removed by the next
      write to the same directory (:func:`remove_stale_temporaries`).

    Files are created with mode ``0o666`` less the umask, as ``open`` would.

    Parameters
    ----------
    path : path-like
        The final destination.
    directory : bool
        Yield a path that does not yet exist, to be created by the caller (a
        directory, such as a ROS 2 bag, or a file written by name).

    Raises
    ------
    FormatError
        If the directory of ``path`` does not exist, ``path`` is an existing
        directory (for a file), or writing fails (the message names ``path``).
    """
    final = Path(path)
    parent = final.parent if str(final.parent) else Path(".")
    if not parent.is_dir():
        raise FormatError(f"{final}: directory {parent} does not exist")
    if not directory and final.is_dir():
        raise FormatError(f"{final}: is a directory, not a file")
    remove_stale_temporaries(parent)
    if directory:
        yield from _build_directory(final)
        return
    fd = _anonymous_file(parent)
    if fd is not None:
        try:
            try:
                yield Path(f"/proc/self/fd/{fd}")
            except OSError as exc:
                raise _fail(final, exc) from exc
            try:
                _link_into_place(fd, final)
            except OSError as exc:
                raise _fail(final, exc) from exc
        finally:
            os.close(fd)
        return
    tmp = _temp_name(final)
    try:
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        try:
            yield tmp
        except OSError as exc:
            raise _fail(final, exc) from exc
        os.replace(tmp, final)
    except OSError as exc:
        raise _fail(final, exc) from exc
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def _build_directory(final: Path) -> Iterator[Path]:
    work = _temp_name(final)
    try:
        os.mkdir(work, 0o777)
    except OSError as exc:
        raise _fail(final, exc) from exc
    try:
        tmp = work / final.name
        try:
            yield tmp
        except OSError as exc:
            raise _fail(final, exc) from exc
        if not os.path.lexists(tmp):
            raise FormatError(f"{final}: the writer produced nothing")
        try:
            if os.path.lexists(final):
                os.replace(final, work / ".old")  # inside the temporary: cleaned up with it
            os.replace(tmp, final)
        except OSError as exc:
            raise _fail(final, exc) from exc
    finally:
        shutil.rmtree(work, ignore_errors=True)
