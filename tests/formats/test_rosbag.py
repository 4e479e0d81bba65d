"""ROS bags (through rosbags): round trips, the simulated room, foreign bags, REP 117, bad bags."""

from __future__ import annotations

import builtins
import math
import tempfile
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from simulated import simulated
from sonarmap_formats.rosbag import RosbagFormat, read_bag

import sonarmap.io as io
from sonarmap.errors import FormatError
from sonarmap.readings import Readings, SensorArray

FMT = RosbagFormat()
F32 = 2.0**-23  # float32 relative precision


def _sorted(r: Readings) -> Readings:
    """The order a bag gives readings back in: stamp, then transmitter, then receiver."""
    return r.take(np.lexsort((r.rx, r.tx, np.rint(r.t * 1e9))))


def assert_same_to_float32(a: Readings, b: Readings) -> None:
    """``b`` (read from a bag) equals ``a``: ranges to float32 precision, the rest to float64."""
    a = _sorted(a)
    assert len(a) == len(b)
    assert np.array_equal(a.tx, b.tx) and np.array_equal(a.rx, b.rx)
    assert np.allclose(a.t, b.t, rtol=0, atol=1e-9)  # nanosecond stamps
    for f in ("pose", "tx_pose", "rx_pose"):
        assert np.allclose(getattr(a, f), getattr(b, f), rtol=0, atol=1e-12), f
    fin = np.isfinite(a.path)
    assert np.array_equal(fin, np.isfinite(b.path))
    for special in (np.isnan, np.isposinf, np.isneginf):  # REP 117 statuses survive
        assert np.array_equal(special(a.path), special(b.path))
    assert np.all(np.abs(a.path[fin] - b.path[fin]) <= 2 * F32 * np.abs(a.path[fin]))
    assert np.array_equal(a.valid, b.valid)


@pytest.mark.parametrize("name", ["r.bag", "r.db3", "r.mcap", "r.MCAP"])
def test_round_trip(tmp_path: Path, fx: SimpleNamespace, name: str) -> None:
    readings = fx.make_readings()
    assert np.any(readings.tx != readings.rx)
    io.write(readings, tmp_path / name)
    assert [p.name for p in tmp_path.iterdir()] == [name]  # one file, nothing left beside it
    back = io.read(tmp_path / name)
    assert back.sensors == readings.sensors  # exact, from /sonarmap/sensor_array
    assert_same_to_float32(readings, back)
    assert np.all(np.isnan(back.doi))  # ROS messages carry no direction of interest


def test_ros2_bag_directory(tmp_path: Path, fx: SimpleNamespace) -> None:
    readings = fx.make_readings(60)
    FMT.write(readings, tmp_path / "bagdir")
    assert (tmp_path / "bagdir" / "metadata.yaml").is_file()
    assert_same_to_float32(readings, io.read(tmp_path / "bagdir", format="rosbag"))


@pytest.mark.slow  # simulating the room takes about 13 s
def test_simulated_room_run_reads_back_from_a_ros2_bag(tmp_path: Path) -> None:
    run = simulated("room")
    assert len(run.readings) > 100
    io.write(run, tmp_path / "room.db3")  # a Run's readings
    back = io.read(tmp_path / "room.db3")
    assert back.sensors == run.readings.sensors
    assert_same_to_float32(run.readings, back)


def test_poses_from_tf_and_mounts_from_tf_static(tmp_path: Path, fx: SimpleNamespace) -> None:
    readings = fx.make_readings(90)
    FMT.write(readings, tmp_path / "r.mcap")
    # ignore the bag's sonarmap extras: poses from /tf, mounts from /tf_static, model from Range
    back = read_bag(tmp_path / "r.mcap", pose_source="tf")
    assert_same_to_float32(readings, back)
    other = SensorArray(mounts=readings.sensors.mounts * 2.0)
    given = read_bag(tmp_path / "r.mcap", sensors=other)
    assert given.sensors == other


def _foreign_bag(
    path: Path, *, ros1: bool = False, odom: bool = False, static: bool = True
) -> None:
    """Two sonars on their own topics, tf at 10 Hz, ranges at odd times: a 'real robot' bag."""
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_JAZZY)
    if ros1:  # the Noetic store has no tf2_msgs
        tf = "geometry_msgs/TransformStamped[] transforms"
        ts.register(get_types_from_msg(tf, "tf2_msgs/msg/TFMessage"))
    t = ts.types
    ser = ts.serialize_ros1 if ros1 else ts.serialize_cdr

    def header(ns: int, frame: str) -> Any:
        stamp = t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        extra = {"seq": 0} if ros1 else {}
        return t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame, **extra)

    def quat(yaw: float) -> Any:
        return t["geometry_msgs/msg/Quaternion"](x=0, y=0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))

    def tfmsg(ns: int, parent: str, child: str, x: float, y: float, yaw: float) -> Any:
        tr = t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](x=x, y=y, z=0.0), rotation=quat(yaw)
        )
        stamped = t["geometry_msgs/msg/TransformStamped"](
            header=header(ns, parent), child_frame_id=child, transform=tr
        )
        return t["tf2_msgs/msg/TFMessage"](transforms=[stamped])

    rng_cls = t["sensor_msgs/msg/Range"]
    extra = {"variance": 0.0} if "variance" in rng_cls.__dataclass_fields__ else {}

    def rmsg(ns: int, frame: str, r: float) -> Any:
        return rng_cls(header=header(ns, frame), radiation_type=0, field_of_view=0.5,
                       min_range=0.2, max_range=6.0, range=r, **extra)  # fmt: skip

    msgs: list[tuple[int, str, str, Any]] = []
    if static:
        msgs.append(
            (
                0,
                "/tf_static",
                "tf2_msgs/msg/TFMessage",
                tfmsg(0, "base_link", "front_sonar", 0.3, 0.0, 0.0),
            )
        )
        msgs.append((0, "/tf_static", "tf2_msgs/msg/TFMessage",
                     tfmsg(0, "base_link", "left_sonar", 0.0, 0.2, math.pi / 2)))  # fmt: skip
    for k in range(11):  # robot drives along x at 1 m/s, turning slowly, pose every 0.1 s
        ns = k * 100_000_000
        x, yaw = 0.1 * k, 0.05 * k
        if odom:
            o = t["nav_msgs/msg/Odometry"]
            pose = t["geometry_msgs/msg/Pose"](
                position=t["geometry_msgs/msg/Point"](x=x, y=0.0, z=0.0), orientation=quat(yaw)
            )
            cov = np.zeros(36)
            twist = t["geometry_msgs/msg/Twist"](
                linear=t["geometry_msgs/msg/Vector3"](x=0, y=0, z=0),
                angular=t["geometry_msgs/msg/Vector3"](x=0, y=0, z=0),
            )
            msgs.append((ns, "/wheel_odom", "nav_msgs/msg/Odometry", o(
                header=header(ns, "odom"), child_frame_id="base_link",
                pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
                twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov),
            )))  # fmt: skip
        else:
            msgs.append(
                (ns, "/tf", "tf2_msgs/msg/TFMessage", tfmsg(ns, "odom", "base_link", x, 0.0, yaw))
            )
    for ns, topic, frame, r in [
        (50_000_000, "/front_sonar", "front_sonar", 1.0),
        (150_000_000, "/left_sonar", "left_sonar", math.inf),
        (250_000_000, "/front_sonar", "front_sonar", -math.inf),
        (350_000_000, "/left_sonar", "left_sonar", math.nan),
        (950_000_000, "/front_sonar", "front_sonar", 7.5),  # finite but beyond max_range
    ]:
        msgs.append((ns, topic, "sensor_msgs/msg/Range", rmsg(ns, frame, r)))
    msgs.sort(key=lambda m: m[0])
    w = Writer1(path) if ros1 else Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    with w:
        conns: dict[str, Any] = {}
        for ns, topic, msgtype, msg in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], ns, ser(msg, msgtype))


@pytest.mark.parametrize(("ros1", "odom"), [(False, False), (True, False), (False, True)])
def test_foreign_bag(tmp_path: Path, ros1: bool, odom: bool) -> None:
    path = tmp_path / ("f.bag" if ros1 else "f")
    _foreign_bag(path, ros1=ros1, odom=odom)
    r = read_bag(path)
    # topics in sorted order: /front_sonar -> 0, /left_sonar -> 1
    assert r.tx.tolist() == [0, 1, 0, 1, 0] and np.array_equal(r.rx, r.tx)
    assert np.allclose(r.sensors.mounts, [[0.3, 0, 0], [0, 0.2, math.pi / 2]])
    assert r.sensors.half_beamwidth == pytest.approx(0.25) and r.sensors.max_range == 6.0
    # poses interpolated at the range stamps (halfway between the 10 Hz samples)
    s = np.array([0.05, 0.15, 0.25, 0.35, 0.95])
    assert np.allclose(r.t, s)
    assert np.allclose(r.pose, np.column_stack([s, np.zeros(5), 0.5 * s]), atol=1e-12)
    # REP 117: +inf no echo, -inf too close, NaN invalid; 7.5 m is finite but out of limits
    assert r.status_counts() == {
        "valid": 1, "no_echo": 1, "too_close": 1, "invalid": 1, "out_of_limits": 1
    }  # fmt: skip
    assert r.path[0] == 2.0
    # a given mapping selects and numbers topics
    only = read_bag(path, topics={"/left_sonar": 0})
    assert len(only) == 2 and np.allclose(only.sensors.mounts, [[0, 0.2, math.pi / 2]])
    cross = read_bag(path, topics={"/front_sonar": (0, 1), "/left_sonar": 1})
    assert cross.tx.tolist() == [0, 1, 0, 1, 0] and cross.rx.tolist() == [1, 1, 1, 1, 1]


def test_missing_pieces_are_clear_errors(tmp_path: Path) -> None:
    _foreign_bag(tmp_path / "nostatic", static=False)
    with pytest.raises(FormatError, match="no static transform from 'base_link' to 'front_sonar'"):
        read_bag(tmp_path / "nostatic")
    two = SensorArray(mounts=[[0.3, 0, 0], [0, 0.2, 1.0]])
    assert len(read_bag(tmp_path / "nostatic", sensors=two)) == 5
    with pytest.raises(FormatError, match="no nav_msgs/Odometry messages on '/odom'"):
        read_bag(tmp_path / "nostatic", sensors=two, pose_source="/odom")
    with pytest.raises(FormatError, match="no robot poses"):
        read_bag(tmp_path / "nostatic", sensors=two, base_frame="robot")
    with pytest.raises(
        FormatError,
        match="no sonar sensor_msgs/Range or sonar point-cloud messages on the given topics",
    ):
        read_bag(tmp_path / "nostatic", topics={"/nothing": 0})
    with pytest.raises(FormatError, match="the sensor array has 2"):
        read_bag(tmp_path / "nostatic", sensors=two, topics={"/front_sonar": 5})


def test_missing_rosbags_tells_how_to_install(
    tmp_path: Path, fx: SimpleNamespace, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = builtins.__import__

    def no_rosbags(name: str, *args: Any, **kwargs: Any) -> Any:
        if name.startswith("rosbags"):
            raise ImportError(f"No module named {name!r}")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_rosbags)
    for call in (lambda: FMT.write(fx.make_readings(3), tmp_path / "x.bag"),
                 lambda: FMT.read(tmp_path / "x.bag")):  # fmt: skip
        with pytest.raises(FormatError, match=r"pip install 'sonarmap\[ros\]'"):
            call()
    assert list(tmp_path.iterdir()) == []


def test_failed_write_leaves_no_output(tmp_path: Path, fx: SimpleNamespace) -> None:
    r = fx.make_readings(10)
    bad = Readings.from_robot(
        sensors=r.sensors, t=r.t - 1.0, tx=r.tx, rx=r.rx, pose=r.pose, path=r.path
    )
    for name in ("x.bag", "x.mcap", "xdir"):
        with pytest.raises(FormatError, match="stamps cannot be negative"):
            FMT.write(bad, tmp_path / name)
    assert list(tmp_path.iterdir()) == []
    FMT.write(r, tmp_path / "old.mcap")
    before = (tmp_path / "old.mcap").read_bytes()
    with pytest.raises(FormatError):
        FMT.write(bad, tmp_path / "old.mcap")
    assert (tmp_path / "old.mcap").read_bytes() == before
    with pytest.raises(FormatError, match="hold readings"):
        FMT.write(fx.make_map(), tmp_path / "m.bag")


@pytest.fixture(scope="module")
def good_bags(tmp_path_factory: pytest.TempPathFactory, fx: SimpleNamespace) -> dict[str, bytes]:
    d = tmp_path_factory.mktemp("bags")
    out = {}
    for suffix in (".bag", ".mcap", ".db3"):
        FMT.write(fx.make_readings(12), d / f"g{suffix}")
        out[suffix] = (d / f"g{suffix}").read_bytes()
    return out


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(data=st.data(), suffix=st.sampled_from([".bag", ".mcap", ".db3"]))
def test_fuzz_damaged_bags(
    data: st.DataObject, suffix: str, good_bags: dict[str, bytes], fx: SimpleNamespace
) -> None:
    with tempfile.TemporaryDirectory() as d:
        damaged = data.draw(fx.mutations(good_bags[suffix]))
        out = fx.check_reader(FMT.read, Path(d) / f"bad{suffix}", damaged)
        assert isinstance(out, FormatError | Readings)
