"""tabular: readings as CSV (or TSV) text, one row per reading, units in the column names.

A file sonarmap writes looks like::

    # sonarmap-tabular 1
    # sensors: {"name": "nomad200-front3", "mounts": [[0.2305, 0.0, 0.0], ...], "transducer": {...}}
    t_s,tx,rx,x_m,y_m,theta_rad,tx_x_m,tx_y_m,tx_heading_rad,rx_x_m,rx_y_m,rx_heading_rad,path_m,doi_rad
    0.0,0,0,-0.75,0.0,1.5707963267948966,...,2.395,nan

- ``t_s``: firing time (s); ``tx``, ``rx``: transducer indices (0-based);
  ``x_m, y_m, theta_rad``: robot pose; ``tx_*``/``rx_*``: world poses of the
  transmitter and the receiver; ``path_m``: total acoustic path
  (``inf`` = no echo, ``-inf`` = too close, ``nan`` = invalid, REP 117);
  ``doi_rad``: direction of interest (``nan`` = unknown).
- Floats are written with Python's shortest round-trip ``repr``, so a round
  trip through CSV is exact.
- The ``# sensors:`` comment holds the sensor array as JSON (mounts in the
  robot frame, metres and radians; the transducer model).

Files from elsewhere may be leaner. Only ``t_s``, ``tx``, ``x_m``, ``y_m``,
``theta_rad`` and ``path_m`` (or ``range_m``, the monostatic range, half the
path) are required; ``rx`` defaults to ``tx`` (monostatic), ``doi_rad`` to
unknown, and angles may be given in degrees instead (``theta_deg``,
``tx_heading_deg``, ``rx_heading_deg``, ``doi_deg``). Without a ``# sensors:``
line the transducer mounts are recovered from the ``tx_*``/``rx_*`` columns
(and the transducer model defaults to the ``polaroid-6500`` preset); a file
with neither is read with a named array (``sensors=`` here, ``--sensors
PRESET|FILE`` on the command line), which also overrides the ``# sensors:``
line. The ``# sensors:`` JSON also holds per-transducer models and where each
transducer's data came from (topic, frame, number) when the readings have
them. Lines starting with ``#`` and blank lines are ignored. Registered as
``tabular = "sonarmap_formats.tabular"``.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import re
import warnings
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sonarmap.errors import FormatError
from sonarmap.hookspecs import hookimpl
from sonarmap.io import atomic_output
from sonarmap.readings import Readings, SensorArray, TransducerModel, wrap_angle
from sonarmap_formats._common import cut, reading, readings_of

__all__ = ["COLUMNS", "VERSION", "TabularFormat"]

VERSION = 1
MAGIC = "# sonarmap-tabular"

#: The columns sonarmap writes, in order: (column name, Readings field, component).
COLUMNS: tuple[tuple[str, str, int | None], ...] = (
    ("t_s", "t", None),
    ("tx", "tx", None),
    ("rx", "rx", None),
    ("x_m", "pose", 0),
    ("y_m", "pose", 1),
    ("theta_rad", "pose", 2),
    ("tx_x_m", "tx_pose", 0),
    ("tx_y_m", "tx_pose", 1),
    ("tx_heading_rad", "tx_pose", 2),
    ("rx_x_m", "rx_pose", 0),
    ("rx_y_m", "rx_pose", 1),
    ("rx_heading_rad", "rx_pose", 2),
    ("path_m", "path", None),
    ("doi_rad", "doi", None),
)

# accepted column name -> (canonical name, factor to sonarmap units)
_DEG = math.pi / 180.0
_ALIASES: dict[str, tuple[str, float]] = {name: (name, 1.0) for name, _, _ in COLUMNS}
_ALIASES.update(
    {
        "range_m": ("path_m", 2.0),
        "theta_deg": ("theta_rad", _DEG),
        "tx_heading_deg": ("tx_heading_rad", _DEG),
        "rx_heading_deg": ("rx_heading_rad", _DEG),
        "doi_deg": ("doi_rad", _DEG),
    }
)
_REQUIRED = ("t_s", "tx", "x_m", "y_m", "theta_rad", "path_m")
_CHUNK = 100_000  # rows formatted at a time when writing


# ============================================================================ writing
def _sensors_json(sensors: SensorArray) -> str:
    return json.dumps(sensors.to_dict(), allow_nan=False)


def write_readings(readings: Readings, path: Path, *, delimiter: str = ",") -> None:
    """Write ``readings`` as delimited text with the sonarmap columns (atomically)."""
    template = delimiter.join(["{!r}"] * len(COLUMNS)) + "\n"
    fmt = template.format
    with atomic_output(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as fh:
        fh.write(f"{MAGIC} {VERSION}\n")
        fh.write(f"# sensors: {_sensors_json(readings.sensors)}\n")
        fh.write(delimiter.join(name for name, _, _ in COLUMNS) + "\n")
        for start in range(0, len(readings), _CHUNK):
            stop = start + _CHUNK
            cols = []
            for _, field, comp in COLUMNS:
                a = getattr(readings, field)[start:stop]
                cols.append((a if comp is None else a[:, comp]).tolist())
            fh.write("".join(map(fmt, *cols)))


# ============================================================================ reading
@dataclasses.dataclass(slots=True)
class _Preamble:
    """What precedes the data: comment settings and the header row."""

    header_line: int  # 1-based line number of the header row
    names: list[str]
    sensors: Mapping[str, Any] | None
    sensors_line: int


def _preamble(path: Path, delimiter: str) -> _Preamble:
    sensors: Mapping[str, Any] | None = None
    sensors_line = 0
    with open(path, encoding="utf-8", newline="") as fh:
        for lineno, line in enumerate(fh, start=1):
            text = line.strip()
            if not text:
                continue
            if text.startswith(MAGIC):
                rest = text[len(MAGIC) :].strip()
                if not rest.isdigit():
                    raise FormatError(f"{path}:{lineno}: expected '{MAGIC} <version>'")
                if int(rest) > VERSION:
                    raise FormatError(
                        f"{path}:{lineno}: written with tabular format version {rest}; "
                        f"this sonarmap reads versions up to {VERSION}: upgrade sonarmap"
                    )
                continue
            if text.startswith("#"):
                body = text[1:].strip()
                if body.startswith("sensors:"):
                    try:
                        value = json.loads(body[len("sensors:") :])
                    except ValueError as exc:
                        raise FormatError(
                            f"{path}:{lineno}: sensors: invalid JSON ({exc})"
                        ) from None
                    if not isinstance(value, dict):
                        raise FormatError(f"{path}:{lineno}: sensors: expected a JSON object")
                    sensors, sensors_line = value, lineno
                continue
            names = [
                n.strip().strip('"').lower() for n in next(csv.reader([text], delimiter=delimiter))
            ]
            return _Preamble(lineno, names, sensors, sensors_line)
    raise FormatError(f"{path}:1: no header row (expected columns {', '.join(_REQUIRED)}, ...)")


def _columns(path: Path, pre: _Preamble) -> dict[str, tuple[int, float]]:
    """Canonical column name -> (position in the file, unit factor)."""
    out: dict[str, tuple[int, float]] = {}
    where = f"{path}:{pre.header_line}"
    for i, name in enumerate(pre.names):
        if name not in _ALIASES:
            known = ", ".join(sorted(_ALIASES))
            raise FormatError(f"{where}: unknown column {name!r} (known: {known})")
        canon, factor = _ALIASES[name]
        if canon in out:
            raise FormatError(f"{where}: column {name!r} given twice (or with two units)")
        out[canon] = (i, factor)
    missing = [c for c in _REQUIRED if c not in out]
    if missing:
        raise FormatError(f"{where}: missing column(s) {', '.join(missing)}")
    for side in ("tx", "rx"):
        group = [f"{side}_x_m", f"{side}_y_m", f"{side}_heading_rad"]
        given = [g for g in group if g in out]
        if given and len(given) != 3:
            raise FormatError(f"{where}: give all of {', '.join(group)} or none")
    return out


def _data_lines(path: Path, pre: _Preamble, delimiter: str) -> Iterator[tuple[int, list[str]]]:
    """(line number, fields) of every data row, slowly but exactly."""
    with open(path, encoding="utf-8", newline="") as fh:
        for lineno, line in enumerate(fh, start=1):
            if lineno <= pre.header_line:
                continue
            text = line.strip()
            if not text or text.startswith("#"):
                continue
            try:
                yield lineno, next(csv.reader([text], delimiter=delimiter))
            except csv.Error as exc:
                raise FormatError(f"{path}:{lineno}: {cut(str(exc))}") from None


def _diagnose(path: Path, pre: _Preamble, delimiter: str, cause: str) -> FormatError:
    """The first line the fast parser could not take, with the reason."""
    ncols = len(pre.names)
    for lineno, fields in _data_lines(path, pre, delimiter):
        if len(fields) != ncols:
            return FormatError(f"{path}:{lineno}: expected {ncols} columns, got {len(fields)}")
        for name, value in zip(pre.names, fields):
            if not _NUMBER.fullmatch(value.strip()):
                return FormatError(
                    f"{path}:{lineno}: column {name}: {cut(repr(value), 60)} is not a number"
                )
    return FormatError(f"{path}: {cut(_ROW.sub('', cause))}")


#: A number as numpy's text parser takes it (ASCII digits only: Python's float() would
#: also take other scripts' digits, which numpy refuses).
_NUMBER = re.compile(
    r"[+-]?(?:(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|nan|inf|infinity)",
    re.IGNORECASE | re.ASCII,
)
_ROW = re.compile(r" at row \d+.*")  # numpy counts data rows, not the file's lines


def _line_of_row(path: Path, pre: _Preamble, delimiter: str, row: int) -> int:
    for k, (lineno, _) in enumerate(_data_lines(path, pre, delimiter)):
        if k == row:
            return lineno
    return pre.header_line


def _check(path: Path, pre: _Preamble, delimiter: str, ok: NDArray[np.bool_], message: str) -> None:
    bad = np.flatnonzero(~ok)
    if bad.size:
        line = _line_of_row(path, pre, delimiter, int(bad[0]))
        raise FormatError(f"{path}:{line}: {message}")


def _sensor_array(
    path: Path,
    pre: _Preamble,
    data: dict[str, NDArray[np.float64]],
    tx: Any,
    rx: Any,
    given: SensorArray | None,
) -> SensorArray:
    if given is not None:
        return given
    if pre.sensors is not None:
        where = f"{path}:{pre.sensors_line}: sensors"
        s = dict(pre.sensors)
        with reading(where):
            if s.get("transducer") is None:
                s["transducer"] = dataclasses.asdict(TransducerModel.preset("polaroid-6500"))
            name = s.get("name", "custom")
            if not isinstance(name, str):
                raise ValueError(f"name must be a string, got {name!r}")
            return SensorArray.from_dict(s)
    # recover the mounts from the world poses of the transducers
    parts = []
    for side, idx in (("tx", tx), ("rx", rx)):
        if f"{side}_x_m" in data:
            world = np.column_stack(
                [data[f"{side}_x_m"], data[f"{side}_y_m"], data[f"{side}_heading_rad"]]
            )
            parts.append((idx, world))
    if not parts:
        raise FormatError(
            f"{path}:{pre.header_line}: no '# sensors:' line and no tx_x_m, tx_y_m, "
            "tx_heading_rad columns: cannot place the transducers "
            "(name the array: --sensors PRESET, or sensors=SensorArray.preset(...))"
        )
    k = max(int(i.max()) + 1 if i.size else 1 for i, _ in parts)
    mounts = np.zeros((k, 3))  # a transducer that never appears keeps (0, 0, 0)
    seen = np.zeros(k, dtype=bool)
    x, y, th = data["x_m"], data["y_m"], data["theta_rad"]
    for idx, world in parts:
        which, first = np.unique(idx, return_index=True)  # the first row of each transducer
        new = ~seen[which]
        which, r = which[new], first[new]
        c, s_ = np.cos(th[r]), np.sin(th[r])
        dx, dy = world[r, 0] - x[r], world[r, 1] - y[r]
        mounts[which, 0] = c * dx + s_ * dy
        mounts[which, 1] = -s_ * dx + c * dy
        mounts[which, 2] = wrap_angle(world[r, 2] - th[r])
        seen[which] = True
    with reading(f"{path}:{pre.header_line}"):
        return SensorArray(mounts=mounts, transducer=TransducerModel.preset("polaroid-6500"))


def read_readings(
    path: Path, *, delimiter: str = ",", sensors: SensorArray | None = None
) -> Readings:
    """Read readings from delimited text (see the module docstring for the columns).

    Parameters
    ----------
    path : Path
        The file.
    delimiter : str
        ``","`` or ``"\\t"``.
    sensors : SensorArray, optional
        The sensor array, overriding the file's ``# sensors:`` line; needed
        when the file has neither that line nor ``tx_*`` columns.

    Raises
    ------
    FormatError
        ``path:line: ...`` naming the first bad line and what is wrong with it.
    """
    try:
        return _read(path, delimiter, sensors)
    except UnicodeDecodeError:
        raise FormatError(f"{path}:{_bad_utf8_line(path)}: not UTF-8 text") from None


def _bad_utf8_line(path: Path) -> int:
    with open(path, "rb") as fh:
        for lineno, line in enumerate(fh, start=1):
            try:
                line.decode("utf-8")
            except UnicodeDecodeError:
                return lineno
    return 1


def _read(path: Path, delimiter: str, given: SensorArray | None) -> Readings:
    with reading(path, keep=(UnicodeDecodeError,)):
        pre = _preamble(path, delimiter)
        cols = _columns(path, pre)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "input contained no data"
            try:
                table = np.loadtxt(
                    path,
                    delimiter=delimiter,
                    comments="#",
                    skiprows=pre.header_line,
                    ndmin=2,
                    dtype=np.float64,
                    quotechar='"',
                    encoding="utf-8",
                )
            except ValueError as exc:
                raise _diagnose(path, pre, delimiter, str(exc).splitlines()[0]) from None
        if table.size == 0:
            table = np.zeros((0, len(pre.names)))
        if table.shape[1] != len(pre.names):
            raise _diagnose(path, pre, delimiter, f"expected {len(pre.names)} columns")
        data = {
            name: table[:, i] * factor if factor != 1.0 else table[:, i]
            for name, (i, factor) in cols.items()
        }
        del table

        def check(ok: NDArray[np.bool_], message: str) -> None:
            _check(path, pre, delimiter, ok, message)

        n = data["t_s"].shape[0]
        for name in ("t_s", "x_m", "y_m", "theta_rad", "tx_x_m", "tx_y_m", "tx_heading_rad",
                     "rx_x_m", "rx_y_m", "rx_heading_rad"):  # fmt: skip
            if name in data:
                check(np.isfinite(data[name]), f"column {name} must be finite")
        if "doi_rad" in data:
            check(~np.isinf(data["doi_rad"]), "column doi_rad must be finite or nan")
        with np.errstate(invalid="ignore"):
            bad = np.isfinite(data["path_m"]) & (data["path_m"] < 0)
            check(~bad, "path/range must be >= 0 (or inf, -inf, nan)")
        idx = {}
        for name in ("tx", "rx"):
            if name not in data:
                continue
            v = data[name]
            check(np.isfinite(v) & (v == np.round(v)) & (v >= 0) & (v < 2**31),
                  f"column {name} must hold transducer indices 0, 1, 2...")  # fmt: skip
            idx[name] = v.astype(np.int64)
        tx = idx["tx"]
        rx = idx.get("rx", tx)
        sensors = _sensor_array(path, pre, data, tx, rx, given)
        for name, ind in (("tx", tx), ("rx", rx)):
            check(
                ind < len(sensors),
                f"column {name}: the sensor array has {len(sensors)} transducers",
            )
        # Build the final columns, then drop the parsed table before Readings
        # copies them, so that at most two copies of the data are alive at once.
        pose = np.column_stack([data["x_m"], data["y_m"], data["theta_rad"]]).reshape(n, 3)
        poses = {}
        for side, k in (("tx", tx), ("rx", rx)):
            if f"{side}_x_m" in data:
                xyh = [data[f"{side}_x_m"], data[f"{side}_y_m"], data[f"{side}_heading_rad"]]
                poses[side] = np.column_stack(xyh)
            else:
                poses[side] = sensors.world_poses(pose, k)
        t = data["t_s"].copy()
        path_m = data["path_m"].copy()
        doi = data["doi_rad"].copy() if "doi_rad" in data else np.full(n, np.nan)
        del data
        return Readings(
            sensors=sensors, t=t, tx=tx, rx=rx, pose=pose, tx_pose=poses["tx"],
            rx_pose=poses["rx"], path=path_m, doi=doi,
        )  # fmt: skip


# ============================================================================ the format
class TabularFormat:
    """Readings as CSV/TSV: one row a reading, units in the column names."""

    name = "tabular"
    suffixes = (".csv", ".tsv")
    kinds = ("readings",)
    description = "readings as CSV/TSV text, one row a reading, units in the column names"

    @staticmethod
    def _delimiter(path: Path) -> str:
        return "\t" if path.suffix.lower() == ".tsv" else ","

    def read(self, path: str | Path, *, sensors: SensorArray | None = None) -> Readings:
        """Read readings from a ``.csv`` (comma) or ``.tsv`` (tab) file.

        ``sensors`` names the array (e.g. ``SensorArray.preset("nomad200-ring16")``)
        for a file with only ``t_s, tx, x_m, y_m, theta_rad, range_m``.
        """
        p = Path(path)
        return read_readings(p, delimiter=self._delimiter(p), sensors=sensors)

    def write(self, obj: Any, path: str | Path) -> None:
        """Write readings (or a Run's readings) to ``path``, atomically."""
        p = Path(path)
        readings = readings_of(obj, p, "the tabular format holds")
        write_readings(readings, p, delimiter=self._delimiter(p))


@hookimpl
def sonarmap_register_formats(formats: Any) -> None:
    """Register the tabular format."""
    formats.add(TabularFormat())
