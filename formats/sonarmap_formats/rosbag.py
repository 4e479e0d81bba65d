"""rosbag: sonar readings in ROS 1 ``.bag`` and ROS 2 ``.db3``/``.mcap`` bags (via rosbags).

Needs the optional ``rosbags`` library: ``pip install 'sonarmap[ros]'``.

Reading
-------
- **Ranges** come from ``sensor_msgs/Range`` messages, one topic per
  transducer. Transducer indices come from a given ``topics`` mapping (topic ->
  index, or -> ``(tx, rx)`` for a topic of cross echoes); without one, topics
  named ``.../<k>`` (and ``.../<tx>_to_<rx>`` for cross echoes, as sonarmap
  writes them) are numbered by their names, and any other set of Range topics
  is numbered in sorted order, one transducer each. The stamp of a reading is
  its message's ``header.stamp``.
- **REP 117**: ``range`` ``+inf`` (no echo), ``-inf`` (too close) and ``NaN``
  (invalid) are kept as they are; a finite range ``r`` becomes the path
  ``2 r``. Finite ranges outside ``[min_range, max_range]`` are kept and are
  simply not :attr:`~sonarmap.Readings.valid`.
- **Robot poses** at the range stamps come from ``nav_msgs/Odometry`` (the
  only Odometry topic, or ``/odom``, or the one named by ``pose_source``),
  else from ``tf``: the chain of transforms from the root frame to
  ``base_frame`` (dynamic ones interpolated linearly at the stamps, yaw along
  the shorter way; stamps outside the recorded span take the nearest pose).
- **Mounts**: a given ``sensors`` array, else the JSON sensor array sonarmap
  writes on ``/sonarmap/sensor_array`` (``std_msgs/String``), else the static
  transforms (``/tf_static``) from ``base_frame`` to each Range message's
  ``frame_id``, with the transducer model from the Range messages
  (``field_of_view / 2``, ``min_range``, ``max_range``).
- Readings come back ordered by stamp, then transmitter, then receiver. The
  direction of interest is not carried by ROS messages: it reads as NaN.

Writing
-------
A Run's or Readings' readings are written so that ROS tools can replay them:
``/sonar/<k>`` (monostatic) and ``/sonar/<tx>_to_<rx>`` (cross echoes) as
``sensor_msgs/Range`` (``range`` = path / 2, float32, frame ``sonar_<tx>``);
``/odom`` (``nav_msgs/Odometry``, ``odom`` -> ``base_link``) and ``/tf`` at
every robot pose; ``/tf_static`` with ``base_link`` -> ``sonar_<k>``; and
``/sonarmap/sensor_array`` with the exact sensor array as JSON. ``.bag``
files use ROS 1 Noetic message definitions, ``.db3``/``.mcap`` (a single
storage file, which rosbags >= 0.11 and recent ``ros2 bag`` read directly)
and suffix-less paths (a ROS 2 bag directory) use ROS 2 Humble definitions.
Registered as ``rosbag = "sonarmap_formats.rosbag"``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sonarmap.errors import FormatError
from sonarmap.hookspecs import hookimpl
from sonarmap.io import atomic_output
from sonarmap.readings import Readings, SensorArray, TransducerModel, wrap_angle
from sonarmap_formats._common import interpolate_poses, reading, readings_of

__all__ = ["RosbagFormat", "read_bag", "write_bag"]

RANGE = "sensor_msgs/msg/Range"
ODOMETRY = "nav_msgs/msg/Odometry"
TF = "tf2_msgs/msg/TFMessage"
STRING = "std_msgs/msg/String"
SENSORS_TOPIC = "/sonarmap/sensor_array"
_INDEX = re.compile(r"(?:^|/)[A-Za-z_]*?(\d+)(?:_to_(\d+))?$")
_TF_MSG = "geometry_msgs/TransformStamped[] transforms"
FloatArray = NDArray[np.float64]


def _import_rosbags(path: Path) -> Any:
    try:
        import rosbags.highlevel
        import rosbags.rosbag1
        import rosbags.rosbag2
        import rosbags.typesys
    except ImportError:
        raise FormatError(
            f"{path}: ROS bags need the 'rosbags' library: pip install 'sonarmap[ros]'"
        ) from None
    return rosbags


# ============================================================================ 2-D transforms
def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _compose(a: FloatArray, b: FloatArray) -> FloatArray:
    """Pose ``a`` then ``b`` (both (..., 3) arrays of x, y, yaw)."""
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack(
        [
            a[..., 0] + c * b[..., 0] - s * b[..., 1],
            a[..., 1] + s * b[..., 0] + c * b[..., 1],
            wrap_angle(a[..., 2] + b[..., 2]),
        ],
        axis=-1,
    )


# ============================================================================ reading
@dataclasses.dataclass(slots=True)
class _Scan:
    """Everything gathered in one pass over the bag."""

    ranges: dict[str, list[tuple[int, float]]] = dataclasses.field(default_factory=dict)
    range_info: dict[str, tuple[str, float, float, float]] = dataclasses.field(default_factory=dict)
    odom: dict[str, list[tuple[int, float, float, float]]] = dataclasses.field(default_factory=dict)
    tf: dict[str, tuple[str, list[tuple[int, float, float, float]]]] = dataclasses.field(
        default_factory=dict
    )
    static: dict[str, tuple[str, float, float, float]] = dataclasses.field(default_factory=dict)
    sensors_json: str | None = None


def _scan(path: Path, rb: Any, wanted: set[str] | None) -> _Scan:
    suffix = path.suffix
    if path.is_file() and suffix.lower() in (".db3", ".mcap", ".bag") and suffix != suffix.lower():
        # rosbags picks the storage by the exact (lower-case) suffix
        with tempfile.TemporaryDirectory() as d:
            alias = Path(d) / f"bag{suffix.lower()}"
            alias.symlink_to(path.resolve())
            try:
                return _scan(alias, rb, wanted)
            except FormatError as exc:
                raise FormatError(str(exc).replace(str(alias), str(path))) from exc.__cause__
    scan = _Scan()
    reader_cls = rb.highlevel.AnyReader
    with reading(path), reader_cls([path]) as reader:
        conns = [
            c
            for c in reader.connections
            if (c.msgtype == RANGE and (wanted is None or c.topic in wanted))
            or c.msgtype in (ODOMETRY, TF)
            or (c.msgtype == STRING and c.topic == SENSORS_TOPIC)
        ]
        for k, (conn, _, raw) in enumerate(reader.messages(connections=conns)):
            with reading(path, f"message {k} on {conn.topic}"):
                msg = reader.deserialize(raw, conn.msgtype)
                if conn.msgtype == RANGE:
                    st = msg.header.stamp
                    ns = int(st.sec) * 1_000_000_000 + int(st.nanosec)
                    scan.ranges.setdefault(conn.topic, []).append((ns, float(msg.range)))
                    if conn.topic not in scan.range_info:
                        scan.range_info[conn.topic] = (
                            str(msg.header.frame_id).lstrip("/"),
                            float(msg.field_of_view),
                            float(msg.min_range),
                            float(msg.max_range),
                        )
                elif conn.msgtype == ODOMETRY:
                    st, pose = msg.header.stamp, msg.pose.pose
                    ns = int(st.sec) * 1_000_000_000 + int(st.nanosec)
                    row = (
                        ns,
                        float(pose.position.x),
                        float(pose.position.y),
                        _yaw(pose.orientation),
                    )
                    scan.odom.setdefault(conn.topic, []).append(row)
                elif conn.msgtype == TF:
                    static = "static" in conn.topic
                    for tr in msg.transforms:
                        parent = str(tr.header.frame_id).lstrip("/")
                        child = str(tr.child_frame_id).lstrip("/")
                        st, t = tr.header.stamp, tr.transform
                        ns = int(st.sec) * 1_000_000_000 + int(st.nanosec)
                        xyz = (float(t.translation.x), float(t.translation.y), _yaw(t.rotation))
                        if static:
                            scan.static[child] = (parent, *xyz)
                        else:
                            entry = scan.tf.setdefault(child, (parent, []))
                            entry[1].append((ns, *xyz))
                else:
                    scan.sensors_json = str(msg.data)
    return scan


def _topic_indices(
    path: Path, topics: list[str], given: Mapping[str, int | tuple[int, int]] | None
) -> dict[str, tuple[int, int]]:
    if given is not None:
        out = {}
        for topic, v in given.items():
            pair = (v, v) if isinstance(v, int) else tuple(v)
            if len(pair) != 2 or not all(isinstance(i, int) and i >= 0 for i in pair):
                raise FormatError(
                    f"{path}: topic {topic!r}: index must be k or (tx, rx), got {v!r}"
                )
            out[topic] = (int(pair[0]), int(pair[1]))
        return out
    named = {t: _INDEX.search(t) for t in topics}
    if all(named.values()):
        out = {}
        for t, m in named.items():
            assert m is not None
            tx = int(m.group(1))
            out[t] = (tx, int(m.group(2)) if m.group(2) else tx)
        if len(set(out.values())) == len(out):
            return out
    return {t: (i, i) for i, t in enumerate(sorted(topics))}


def _static_pose(scan: _Scan, frame: str, base: str) -> FloatArray | None:
    """Pose of ``frame`` in ``base`` through static transforms, or None."""
    pose = np.zeros(3)
    seen = set()
    while frame != base:
        if frame in seen or frame not in scan.static:
            return None
        seen.add(frame)
        parent, x, y, yaw = scan.static[frame]
        pose = _compose(np.array([x, y, yaw]), pose)
        frame = parent
    return pose


def _sensors(
    path: Path,
    scan: _Scan,
    index: dict[str, tuple[int, int]],
    sensors: SensorArray | None,
    base: str,
) -> SensorArray:
    if sensors is not None:
        return sensors
    if scan.sensors_json is not None:
        with reading(path, f"topic {SENSORS_TOPIC}"):
            d = json.loads(scan.sensors_json)
            return SensorArray(
                mounts=np.asarray(d["mounts"], dtype=np.float64),
                transducer=TransducerModel(**d["transducer"]),
                name=str(d.get("name", "custom")),
            )
    used = sorted(index, key=lambda t: index[t])
    n = max(max(p) for p in index.values()) + 1
    frames: dict[int, tuple[str, str]] = {}
    for t in used:
        tx, rx = index[t]
        if tx == rx or tx not in frames:
            frames[tx] = (scan.range_info[t][0], t)
    mounts = np.zeros((n, 3))
    for k in range(n):
        if k not in frames:
            raise FormatError(
                f"{path}: transducer {k} has no topic of its own to find its frame: "
                "give sensors=SensorArray(...)"
            )
        frame, topic = frames[k]
        m = _static_pose(scan, frame, base)
        if m is None:
            raise FormatError(
                f"{path}: no static transform from {base!r} to {frame!r} (topic {topic}): "
                "give sensors=SensorArray(...) or record /tf_static"
            )
        mounts[k] = m
    frame, fov, rmin, rmax = scan.range_info[used[0]]
    with reading(path, f"topic {used[0]}: Range field_of_view/min_range/max_range"):
        model = TransducerModel(
            name="ros-range", half_beamwidth=fov / 2.0, min_range=rmin, max_range=rmax
        )
    return SensorArray(mounts=mounts, transducer=model, name="ros")


def _poses(path: Path, scan: _Scan, at: NDArray[np.int64], source: str, base: str) -> FloatArray:
    if source not in ("auto", "tf"):
        if source not in scan.odom:
            raise FormatError(f"{path}: no nav_msgs/Odometry messages on {source!r}")
        topic: str | None = source
    elif source == "auto" and scan.odom:
        if len(scan.odom) == 1:
            topic = next(iter(scan.odom))
        elif "/odom" in scan.odom:
            topic = "/odom"
        else:
            names = ", ".join(sorted(scan.odom))
            raise FormatError(f"{path}: several Odometry topics ({names}): choose one")
    else:
        topic = None
    if topic is not None:
        rows = np.array(scan.odom[topic], dtype=np.float64)
        return interpolate_poses(rows[:, 0].astype(np.int64), rows[:, 1:], at)
    # tf: from the root of base's tree down to base
    chain = []
    frame = base
    seen = set()
    while frame not in seen:
        seen.add(frame)
        if frame in scan.tf:
            parent, samples = scan.tf[frame]
            arr = np.array(samples, dtype=np.float64)
            chain.append(interpolate_poses(arr[:, 0].astype(np.int64), arr[:, 1:], at))
        elif frame in scan.static:
            parent, x, y, yaw = scan.static[frame]
            chain.append(np.broadcast_to(np.array([x, y, yaw]), (at.shape[0], 3)))
        else:
            break
        frame = parent
    if not any(frame in scan.tf for frame in seen):
        raise FormatError(
            f"{path}: no robot poses: no nav_msgs/Odometry and no tf transforms to {base!r}"
        )
    pose = np.zeros((at.shape[0], 3))
    for step in reversed(chain):
        pose = _compose(pose, np.asarray(step))
    return pose


def read_bag(
    path: str | Path,
    *,
    topics: Mapping[str, int | tuple[int, int]] | None = None,
    sensors: SensorArray | None = None,
    pose_source: str = "auto",
    base_frame: str = "base_link",
) -> Readings:
    """Readings from a ROS 1 or ROS 2 bag (see the module docstring).

    Parameters
    ----------
    path : path-like
        A ``.bag`` file, a ``.db3``/``.mcap`` file or a ROS 2 bag directory.
    topics : mapping, optional
        Range topic -> transducer index (or ``(tx, rx)``); other Range topics are ignored.
    sensors : SensorArray, optional
        The array (mounts and transducer model); otherwise taken from the bag.
    pose_source : str
        ``"auto"`` (Odometry if any, else tf), ``"tf"``, or an Odometry topic name.
    base_frame : str
        The robot's frame (mount and tf lookups).

    Raises
    ------
    FormatError
        ``path: ...`` (with the message index and topic where one is at fault).
    """
    p = Path(path)
    rb = _import_rosbags(p)
    scan = _scan(p, rb, None if topics is None else set(topics))
    if not scan.ranges:
        raise FormatError(
            f"{p}: no sensor_msgs/Range messages" + (" on the given topics" if topics else "")
        )
    index = _topic_indices(p, sorted(scan.ranges), topics)
    array = _sensors(p, scan, index, sensors, base_frame)
    ns_parts, tx_parts, rx_parts, r_parts = [], [], [], []
    for topic in sorted(scan.ranges):
        rows = scan.ranges[topic]
        tx, rx = index[topic]
        if max(tx, rx) >= len(array):
            raise FormatError(
                f"{p}: topic {topic} is transducer {max(tx, rx)}, "
                f"but the sensor array has {len(array)}"
            )
        ns_parts.append(np.array([r[0] for r in rows], dtype=np.int64))
        r_parts.append(np.array([r[1] for r in rows], dtype=np.float64))
        tx_parts.append(np.full(len(rows), tx))
        rx_parts.append(np.full(len(rows), rx))
    ns, rng = np.concatenate(ns_parts), np.concatenate(r_parts)
    tx_all, rx_all = np.concatenate(tx_parts), np.concatenate(rx_parts)
    order = np.lexsort((rx_all, tx_all, ns))
    ns, rng, tx_all, rx_all = ns[order], rng[order], tx_all[order], rx_all[order]
    pose = _poses(p, scan, ns, pose_source, base_frame)
    with np.errstate(invalid="ignore"):
        path_m = np.where(np.isfinite(rng), 2.0 * rng, rng)
    with reading(p):
        return Readings.from_robot(
            sensors=array, t=ns / 1e9, tx=tx_all, rx=rx_all, pose=pose, path=path_m
        )


# ============================================================================ writing
def _quaternion(types: Any, yaw: float) -> Any:
    return types["geometry_msgs/msg/Quaternion"](
        x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0)
    )


class _Messages:
    """Builds and serializes the messages for one typestore."""

    def __init__(self, ts: Any, ros1: bool) -> None:
        self.ts, self.ros1, self.t = ts, ros1, ts.types
        self.seq = 0

    def serialize(self, msg: Any, msgtype: str) -> bytes:
        data = (
            self.ts.serialize_ros1(msg, msgtype)
            if self.ros1
            else self.ts.serialize_cdr(msg, msgtype)
        )
        return bytes(data)

    def header(self, ns: int, frame: str) -> Any:
        stamp = self.t["builtin_interfaces/msg/Time"](
            sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000
        )
        if self.ros1:
            self.seq += 1
            return self.t["std_msgs/msg/Header"](seq=self.seq, stamp=stamp, frame_id=frame)
        return self.t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def vector(self, x: float, y: float) -> Any:
        return self.t["geometry_msgs/msg/Vector3"](x=x, y=y, z=0.0)

    def range(self, ns: int, frame: str, model: TransducerModel, r: float) -> bytes:
        cls = self.t[RANGE]
        extra = {"variance": 0.0} if "variance" in cls.__dataclass_fields__ else {}
        msg = cls(
            header=self.header(ns, frame),
            radiation_type=cls.ULTRASOUND,
            field_of_view=2.0 * model.half_beamwidth,
            min_range=model.min_range,
            max_range=model.max_range,
            range=r,
            **extra,
        )
        return self.serialize(msg, RANGE)

    def odometry(self, ns: int, x: float, y: float, yaw: float) -> bytes:
        t = self.t
        zeros = np.zeros(36, dtype=np.float64)
        pose = t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=x, y=y, z=0.0), orientation=_quaternion(t, yaw)
        )
        twist = t["geometry_msgs/msg/Twist"](
            linear=self.vector(0.0, 0.0), angular=self.vector(0.0, 0.0)
        )
        msg = t[ODOMETRY](
            header=self.header(ns, "odom"),
            child_frame_id="base_link",
            pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=zeros),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=zeros.copy()),
        )
        return self.serialize(msg, ODOMETRY)

    def tf(self, items: list[tuple[int, str, str, float, float, float]]) -> bytes:
        t = self.t
        transforms = [
            t["geometry_msgs/msg/TransformStamped"](
                header=self.header(ns, parent),
                child_frame_id=child,
                transform=t["geometry_msgs/msg/Transform"](
                    translation=self.vector(x, y), rotation=_quaternion(t, yaw)
                ),
            )
            for ns, parent, child, x, y, yaw in items
        ]
        return self.serialize(t[TF](transforms=transforms), TF)

    def string(self, text: str) -> bytes:
        return self.serialize(self.t[STRING](data=text), STRING)


def _bag_messages(readings: Readings, msgs: _Messages) -> list[tuple[int, str, str, bytes]]:
    """(stamp ns, topic, msgtype, payload) of every message, in stamp order."""
    if len(readings) and float(readings.t.min()) < 0:
        raise ValueError("ROS stamps cannot be negative: shift t to start at 0 or later")
    ns = np.rint(readings.t * 1e9).astype(np.int64)
    model = readings.sensors.transducer
    t0 = int(ns.min()) if len(readings) else 0
    out: list[tuple[int, str, str, bytes]] = []
    sensors = readings.sensors
    out.append((t0, SENSORS_TOPIC, STRING, msgs.string(json.dumps({
        "name": sensors.name, "mounts": sensors.mounts.tolist(),
        "transducer": dataclasses.asdict(sensors.transducer),
    }))))  # fmt: skip
    static = [
        (t0, "base_link", f"sonar_{k}", float(m[0]), float(m[1]), float(m[2]))
        for k, m in enumerate(sensors.mounts)
    ]
    out.append((t0, "/tf_static", TF, msgs.tf(static)))
    key = np.column_stack([ns.astype(np.float64), readings.pose])
    _, first = np.unique(key, axis=0, return_index=True)
    for i in np.sort(first):
        x, y, th = (float(v) for v in readings.pose[i])
        out.append((int(ns[i]), "/odom", ODOMETRY, msgs.odometry(int(ns[i]), x, y, th)))
        out.append((int(ns[i]), "/tf", TF, msgs.tf([(int(ns[i]), "odom", "base_link", x, y, th)])))
    half = readings.path / 2.0
    for i in range(len(readings)):
        tx, rx = int(readings.tx[i]), int(readings.rx[i])
        topic = f"/sonar/{tx}" if tx == rx else f"/sonar/{tx}_to_{rx}"
        out.append(
            (int(ns[i]), topic, RANGE, msgs.range(int(ns[i]), f"sonar_{tx}", model, float(half[i])))
        )
    out.sort(key=lambda m: m[0])  # stable: equal stamps keep their order
    return out


def write_bag(readings: Readings, path: str | Path) -> None:
    """Write readings as a ROS bag; the suffix picks ROS 1 (``.bag``) or ROS 2 (see module doc).

    Raises
    ------
    FormatError
        If rosbags is missing, a stamp is negative, or the writer fails.
    """
    p = Path(path)
    rb = _import_rosbags(p)
    suffix = p.suffix.lower()
    ros1 = suffix == ".bag"
    store = rb.typesys.Stores.ROS1_NOETIC if ros1 else rb.typesys.Stores.ROS2_HUMBLE
    ts = rb.typesys.get_typestore(store)
    if TF not in ts.types:  # the Noetic store lacks tf2_msgs
        ts.register(rb.typesys.get_types_from_msg(_TF_MSG, TF))
    msgs = _Messages(ts, ros1)
    try:
        messages = _bag_messages(readings, msgs)
    except ValueError as exc:
        raise FormatError(f"{p}: {exc}") from None
    with atomic_output(p, directory=True) as tmp:
        if ros1:
            with rb.rosbag1.Writer(tmp) as w:
                _write_all(w, messages, msgs.ts, ros1=True)
            return
        plugin = rb.rosbag2.StoragePlugin
        storage = plugin.MCAP if suffix == ".mcap" else plugin.SQLITE3
        scratch = Path(tempfile.mkdtemp(prefix=f".{p.name}.", dir=tmp.parent))
        try:
            bag = scratch / (p.stem if suffix in (".db3", ".mcap") else p.name)
            with rb.rosbag2.Writer(bag, version=9, storage_plugin=storage) as w:
                _write_all(w, messages, msgs.ts, ros1=False)
            if suffix in (".db3", ".mcap"):
                (bag / f"{bag.name}{suffix}").replace(tmp)
            else:
                bag.replace(tmp)
        finally:
            shutil.rmtree(scratch, ignore_errors=True)


def _write_all(w: Any, messages: list[tuple[int, str, str, bytes]], ts: Any, *, ros1: bool) -> None:
    conns: dict[str, Any] = {}
    for ns, topic, msgtype, data in messages:
        if topic not in conns:
            extra = {"latching": 1} if ros1 and topic in ("/tf_static", SENSORS_TOPIC) else {}
            conns[topic] = w.add_connection(topic, msgtype, typestore=ts, **extra)
        w.write(conns[topic], ns, data)


# ============================================================================ the format
class RosbagFormat:
    """ROS 1/2 bags: sensor_msgs/Range per transducer, poses from Odometry or tf."""

    name = "rosbag"
    suffixes = (".bag", ".db3", ".mcap")
    kinds = ("readings",)
    description = "ROS 1 .bag and ROS 2 .db3/.mcap bags: Range, Odometry, tf (needs rosbags)"

    def __init__(
        self,
        *,
        topics: Mapping[str, int | tuple[int, int]] | None = None,
        sensors: SensorArray | None = None,
        pose_source: str = "auto",
        base_frame: str = "base_link",
    ) -> None:
        self.topics, self.sensors = topics, sensors
        self.pose_source, self.base_frame = pose_source, base_frame

    def read(self, path: str | Path) -> Readings:
        """Read readings from a bag (see :func:`read_bag`).

        Whatever rosbags raises on a corrupt bag (``MemoryError`` for an absurd
        record length, ``AssertionError``, a bare ``KeyError``...) becomes a
        :class:`~sonarmap.FormatError` that says in words what is wrong.
        """
        with reading(path):  # the reader's boundary (see _common.describe)
            return read_bag(
                path,
                topics=self.topics,
                sensors=self.sensors,
                pose_source=self.pose_source,
                base_frame=self.base_frame,
            )

    def write(self, obj: Any, path: str | Path) -> None:
        """Write readings (or a Run's readings) as a bag (see :func:`write_bag`)."""
        write_bag(readings_of(obj, path, "ROS bags hold"), path)


@hookimpl
def sonarmap_register_formats(formats: Any) -> None:
    """Register the rosbag format."""
    formats.add(RosbagFormat())
