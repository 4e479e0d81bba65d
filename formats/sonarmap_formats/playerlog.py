"""playerlog: Player/Stage ``writelog`` text logs (sonar geometry, sonar ranges, position2d).

A log is one message a line (Player file version 0.3.0)::

    ## Player version 3.0.2
    ## File version 0.3.0
    0000000000.000 16777343 6665 sonar 00 004 001 3 +0.200 +0.150 +0.0000 ...
    0000000000.100 16777343 6665 position2d 00 001 001 -0.750 0.000 1.5708 0 0 0 0
    0000000000.100 16777343 6665 sonar 00 001 001 3 2.395 2.000 2.410

Every message starts ``time host robot interface index type subtype``. The reader uses:

- ``sonar`` ``004 001`` (geometry reply) or ``001 002`` (geometry data):
  ``pose_count`` then ``x y yaw`` per transducer (robot frame, metres and
  radians; Player 3 6-value poses ``x y z roll pitch yaw`` are accepted too);
- ``sonar`` ``001 001`` (ranges): ``range_count`` then one range per
  transducer, in metres; every range becomes a monostatic reading at the
  message time (path = 2 x range; ``inf``/``-inf``/``nan`` follow REP 117);
- ``position2d`` ``001 001`` (odometry): ``px py pa ...``; the robot pose of a
  sonar message is interpolated linearly between position2d messages.

Other interfaces and message types (``sync``, ``laser``...) are skipped;
lines starting with ``#`` are comments. Player does not log the beam width
or range limits, so the transducer model is a reader option (default: the
``polaroid-6500`` preset) unless the log has a ``## sonarmap transducer:``
comment, which sonarmap writes. Only one sonar device is read (``sonar_index``,
default the first seen). Player's sonar interface has no cross echoes: the
writer refuses readings with ``tx != rx`` and, at a firing time where some
transducer has no reading, writes ``nan`` (invalid) for it. Registered as
``playerlog = "sonarmap_formats.playerlog"``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from sonarmap.errors import FormatError
from sonarmap.hookspecs import hookimpl
from sonarmap.io import atomic_output
from sonarmap.readings import Readings, SensorArray, TransducerModel
from sonarmap_formats._common import interpolate_poses, read_text, reading, readings_of

__all__ = ["PlayerLogFormat", "read_playerlog", "write_playerlog"]

_MODEL_TAG = "## sonarmap transducer:"
_HOST, _ROBOT = 16777343, 6665  # 127.0.0.1 as Player writes it, the default port


def _floats(path: Path, lineno: int, tokens: list[str], what: str) -> list[float]:
    try:
        return [float(t) for t in tokens]
    except ValueError:
        bad = next(t for t in tokens if not _is_float(t))
        raise FormatError(f"{path}:{lineno}: {what}: {bad[:20]!r} is not a number") from None


def _is_float(t: str) -> bool:
    try:
        float(t)
    except ValueError:
        return False
    return True


def _count(path: Path, lineno: int, payload: list[str], per: tuple[int, ...], what: str) -> int:
    """The leading count of a payload and the values per item it implies."""
    if not payload or not payload[0].isdigit():
        raise FormatError(
            f"{path}:{lineno}: {what}: expected a count, got {' '.join(payload)[:30]!r}"
        )
    n = int(payload[0])
    for k in per:
        if len(payload) - 1 == n * k:
            return k
    wants = " or ".join(str(n * k) for k in per)
    raise FormatError(
        f"{path}:{lineno}: {what}: count {n} needs {wants} values, got {len(payload) - 1}"
    )


def read_playerlog(
    path: str | Path,
    *,
    transducer: TransducerModel | None = None,
    sonar_index: int | None = None,
) -> Readings:
    """Readings from a Player/Stage text log (see the module docstring).

    Parameters
    ----------
    path : path-like
        The log file.
    transducer : TransducerModel, optional
        Beam width and range limits (Player does not log them).
    sonar_index : int, optional
        Which sonar device to read (default: the first one in the log).

    Raises
    ------
    FormatError
        ``path:line: ...`` naming the line at fault.
    """
    p = Path(path)
    model = transducer
    mounts: list[list[float]] | None = None
    sonar_t: list[float] = []
    sonar_r: list[list[float]] = []
    sonar_lines: list[int] = []
    odo_t: list[float] = []
    odo_p: list[list[float]] = []
    name = "player"
    for lineno, line in enumerate(read_text(p).splitlines(), start=1):
        text = line.strip()
        if text.startswith(_MODEL_TAG) and transducer is None:
            with reading(f"{p}:{lineno}: transducer"):
                d = json.loads(text[len(_MODEL_TAG) :])
                name = str(d.pop("array", name))
                model = TransducerModel(**d)
            continue
        if not text or text.startswith("#"):
            continue
        tok = text.split()
        if len(tok) < 7:
            raise FormatError(
                f"{p}:{lineno}: expected 'time host robot interface index type subtype ...', "
                f"got {len(tok)} fields"
            )
        iface = tok[3]
        if iface not in ("sonar", "position2d"):
            continue
        head = _floats(p, lineno, [tok[0]], "time")[0]
        if not math.isfinite(head):
            raise FormatError(f"{p}:{lineno}: time {tok[0]!r} is not finite")
        if not all(t.isdigit() for t in tok[4:7]):
            raise FormatError(f"{p}:{lineno}: index, type and subtype must be integers")
        index, mtype, subtype = int(tok[4]), int(tok[5]), int(tok[6])
        payload = tok[7:]
        if iface == "position2d":
            if (mtype, subtype) != (1, 1):
                continue
            if len(payload) < 3:
                raise FormatError(f"{p}:{lineno}: position2d: expected px py pa ...")
            odo = _floats(p, lineno, payload[:3], "position2d")
            if not all(math.isfinite(v) for v in odo):
                raise FormatError(f"{p}:{lineno}: position2d: pose must be finite")
            odo_t.append(head)
            odo_p.append(odo)
            continue
        if sonar_index is None:
            sonar_index = index
        if index != sonar_index:
            continue
        if (mtype, subtype) in ((4, 1), (1, 2)):
            per = _count(p, lineno, payload, (3, 6), "sonar geometry")
            values = np.array(_floats(p, lineno, payload[1:], "sonar geometry")).reshape(-1, per)
            geom = values[:, [0, 1, per - 1]]
            if not np.all(np.isfinite(geom)) or geom.shape[0] == 0:
                raise FormatError(f"{p}:{lineno}: sonar geometry must hold finite poses")
            if mounts is not None and sonar_r and len(geom) != len(mounts):
                raise FormatError(f"{p}:{lineno}: sonar geometry changed its transducer count")
            mounts = geom.tolist()
        elif (mtype, subtype) == (1, 1):
            _count(p, lineno, payload, (1,), "sonar ranges")
            ranges = _floats(p, lineno, payload[1:], "sonar ranges")
            if any(r < 0 and math.isfinite(r) for r in ranges):
                raise FormatError(f"{p}:{lineno}: sonar ranges: a range is negative")
            sonar_t.append(head)
            sonar_r.append(ranges)
            sonar_lines.append(lineno)
    if mounts is None:
        raise FormatError(
            f"{p}: no sonar geometry message (sonar 004 001 or 001 002): "
            "cannot place the transducers"
        )
    if not odo_t:
        raise FormatError(f"{p}: no position2d 001 001 messages: no robot poses")
    n = len(mounts)
    for lineno, ranges in zip(sonar_lines, sonar_r):
        if len(ranges) != n:
            raise FormatError(
                f"{p}:{lineno}: sonar ranges: {len(ranges)} ranges but the geometry has {n} sonars"
            )
    with reading(p):
        sensors = SensorArray(
            mounts=np.array(mounts),
            transducer=model or TransducerModel.preset("polaroid-6500"),
            name=name,
        )
    t = np.repeat(np.array(sonar_t, dtype=np.float64), n)
    k = np.tile(np.arange(n), len(sonar_t))
    r = np.array(sonar_r, dtype=np.float64).reshape(-1)
    pose = interpolate_poses(np.array(odo_t), np.array(odo_p, dtype=np.float64), t)
    with np.errstate(invalid="ignore"):
        path_m = np.where(np.isfinite(r), 2.0 * r, r)
    with reading(p):
        return Readings.from_robot(sensors=sensors, t=t, tx=k, rx=k, pose=pose, path=path_m)


def write_playerlog(readings: Readings, path: str | Path) -> None:
    """Write monostatic readings as a Player 0.3.0 text log (atomically).

    Raises
    ------
    FormatError
        If a reading is bistatic, or two readings at one time have different poses.
    """
    p = Path(path)
    cross = int(np.sum(~readings.monostatic))
    if cross:
        raise FormatError(
            f"{p}: Player sonar logs have no cross echoes, but {cross} readings have tx != rx "
            "(keep the monostatic ones: readings.take(readings.monostatic))"
        )
    n = len(readings.sensors)
    times, inverse = np.unique(readings.t, return_inverse=True)
    if np.unique(inverse * n + readings.tx).size != len(readings):
        raise FormatError(
            f"{p}: a transducer fired twice at one time; Player logs cannot hold that"
        )
    ranges = np.full((times.size, n), np.nan)
    ranges[inverse, readings.tx] = readings.path / 2.0
    poses = np.zeros((times.size, 3))
    poses[inverse] = readings.pose
    if not np.array_equal(poses[inverse], readings.pose):
        raise FormatError(f"{p}: readings fired at one time have different robot poses")
    model = dataclasses.asdict(readings.sensors.transducer) | {"array": readings.sensors.name}
    lines = [
        "## Player version 3.0.2",
        "## File version 0.3.0",
        "## Format: time host robot interface index type subtype payload (written by sonarmap)",
        f"{_MODEL_TAG} {json.dumps(model)}",
    ]
    t0 = float(times[0]) if times.size else 0.0
    geom = " ".join(f"{x!r} {y!r} {h!r}" for x, y, h in readings.sensors.mounts.tolist())
    lines.append(f"{t0!r} {_HOST} {_ROBOT} sonar 00 004 001 {n} {geom}")
    for t, pose, row in zip(times.tolist(), poses.tolist(), ranges.tolist()):
        x, y, a = pose
        lines.append(f"{t!r} {_HOST} {_ROBOT} position2d 00 001 001 {x!r} {y!r} {a!r} 0 0 0 0")
        lines.append(f"{t!r} {_HOST} {_ROBOT} sonar 00 001 001 {n} " + " ".join(map(repr, row)))
    with atomic_output(p) as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")


class PlayerLogFormat:
    """Player/Stage writelog text logs: sonar geometry, sonar ranges, position2d."""

    name = "playerlog"
    suffixes = (".log",)
    kinds = ("readings",)
    description = "Player/Stage writelog text logs (sonar geometry, ranges, position2d)"

    def __init__(
        self, *, transducer: TransducerModel | None = None, sonar_index: int | None = None
    ) -> None:
        self.transducer, self.sonar_index = transducer, sonar_index

    def read(self, path: str | Path) -> Readings:
        """Read readings from a Player log (see :func:`read_playerlog`)."""
        p = Path(path)
        with reading(p):
            return read_playerlog(p, transducer=self.transducer, sonar_index=self.sonar_index)

    def write(self, obj: Any, path: str | Path) -> None:
        """Write readings (or a Run's readings) as a Player log (see :func:`write_playerlog`)."""
        write_playerlog(readings_of(obj, path, "Player logs hold"), path)


@hookimpl
def sonarmap_register_formats(formats: Any) -> None:
    """Register the playerlog format."""
    formats.add(PlayerLogFormat())
