"""ROS bags as robots record them, written here with the ``rosbags`` library itself.

Every bag is built message by message with ``rosbags.rosbag1.Writer`` (ROS 1
Noetic definitions) or ``rosbags.rosbag2.Writer`` (ROS 2 Humble definitions),
never with sonarmap's own writer. The robot moves linearly in x, y and yaw, so
the pose at any stamp is known exactly; every reading sonarmap returns must
put its transducer within 1e-5 m of where the bag says it was, with the range
the bag holds (float32), or the command must fail with one line.
"""

from __future__ import annotations

import json
import logging
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

pytest.importorskip("rosbags")

from rosbags.highlevel import AnyReader
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from sonarmap_formats.rosbag import ranges_from_points, read_bag

from sonarmap.cli import main
from sonarmap.io import read, write
from sonarmap.readings import SensorArray

VX, VY, WZ = 0.5, 0.2, 0.3  # robot velocity (m/s, m/s) and turn rate (rad/s)
F32 = 1e-6  # a float32 range (< 8 m) is within this of the float64 it came from


def robot(t: np.ndarray) -> np.ndarray:
    """The robot's true pose at times ``t`` (s): linear in x, y and yaw."""
    t = np.asarray(t, dtype=np.float64)
    return np.column_stack([1.0 + VX * t, -0.5 + VY * t, 0.1 + WZ * t])


def on_robot(pose: np.ndarray, mount: np.ndarray) -> np.ndarray:
    """World (x, y, heading) of a mount (x, y, heading) on a robot at ``pose`` (slow, plain)."""
    out = []
    for (x, y, th), (mx, my, mh) in zip(pose, mount, strict=True):
        h = math.atan2(math.sin(th + mh), math.cos(th + mh))
        out.append((x + math.cos(th) * mx - math.sin(th) * my,
                    y + math.sin(th) * mx + math.cos(th) * my, h))  # fmt: skip
    return np.asarray(out)


class Bag:
    """Messages for one bag, serialized for ROS 1 (Noetic) or ROS 2 (Humble)."""

    def __init__(self, ros1: bool, epoch: int = 0) -> None:
        self.ros1, self.epoch = ros1, epoch  # epoch: ns added to every stamp
        self.ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
        if "tf2_msgs/msg/TFMessage" not in self.ts.types:  # Noetic's store lacks tf2_msgs
            tf = "geometry_msgs/TransformStamped[] transforms"
            self.ts.register(get_types_from_msg(tf, "tf2_msgs/msg/TFMessage"))
        self.t = self.ts.types
        self.msgs: list[tuple[int, str, str, Any]] = []

    def header(self, ns: int, frame: str) -> Any:
        ns += self.epoch
        stamp = self.t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        extra = {"seq": 0} if self.ros1 else {}
        return self.t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame, **extra)

    def quat(self, yaw: float) -> Any:
        return self.t["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)
        )

    def vec(self, x: float, y: float, z: float = 0.0) -> Any:
        return self.t["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)

    def tf(self, ns: int, parent: str, child: str, x: float, y: float, yaw: float,
           z: float = 0.0, topic: str = "/tf") -> None:  # fmt: skip
        tr = self.t["geometry_msgs/msg/Transform"](translation=self.vec(x, y, z),
                                                   rotation=self.quat(yaw))  # fmt: skip
        st = self.t["geometry_msgs/msg/TransformStamped"](
            header=self.header(ns, parent), child_frame_id=child, transform=tr
        )
        self.msgs.append((ns, topic, "tf2_msgs/msg/TFMessage",
                          self.t["tf2_msgs/msg/TFMessage"](transforms=[st])))  # fmt: skip

    def mount(self, frame: str, m: tuple[float, float, float], z: float = 0.2) -> None:
        self.tf(0, "base_link", frame, m[0], m[1], m[2], z=z, topic="/tf_static")

    def odom(self, ns: int, x: float, y: float, yaw: float, topic: str = "/odom") -> None:
        t = self.t
        cov = np.zeros(36)
        pose = t["geometry_msgs/msg/Pose"](position=t["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                                           orientation=self.quat(yaw))  # fmt: skip
        twist = t["geometry_msgs/msg/Twist"](linear=self.vec(0, 0), angular=self.vec(0, 0))
        msg = t["nav_msgs/msg/Odometry"](
            header=self.header(ns, "odom"), child_frame_id="base_link",
            pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov.copy()),
        )  # fmt: skip
        self.msgs.append((ns, topic, "nav_msgs/msg/Odometry", msg))

    def range(self, ns: int, topic: str, frame: str, r: float, *, kind: int = 0,
              fov: float = 0.4, rmin: float = 0.1, rmax: float = 6.0) -> None:  # fmt: skip
        cls = self.t["sensor_msgs/msg/Range"]
        extra = {"variance": 0.0} if "variance" in cls.__dataclass_fields__ else {}
        msg = cls(header=self.header(ns, frame), radiation_type=kind, field_of_view=fov,
                  min_range=rmin, max_range=rmax, range=r, **extra)  # fmt: skip
        self.msgs.append((ns, topic, "sensor_msgs/msg/Range", msg))

    def cloud(self, ns: int, topic: str, frame: str, pts: np.ndarray, two: bool) -> None:
        t = self.t
        pts32 = np.asarray(pts, dtype=np.float32)
        if not two:
            msg = t["sensor_msgs/msg/PointCloud"](
                header=self.header(ns, frame),
                points=[t["geometry_msgs/msg/Point32"](x=float(p[0]), y=float(p[1]), z=0.0)
                        for p in pts32],
                channels=[],
            )  # fmt: skip
            self.msgs.append((ns, topic, "sensor_msgs/msg/PointCloud", msg))
            return
        field = t["sensor_msgs/msg/PointField"]
        fields = [field(name=c, offset=4 * i, datatype=7, count=1) for i, c in enumerate("xyz")]
        data = np.column_stack([pts32, np.zeros(len(pts32), np.float32)]).astype("<f4")
        msg = t["sensor_msgs/msg/PointCloud2"](
            header=self.header(ns, frame), height=1, width=len(pts32), fields=fields,
            is_bigendian=False, point_step=12, row_step=12 * len(pts32),
            data=np.frombuffer(data.tobytes(), dtype=np.uint8), is_dense=True,
        )  # fmt: skip
        self.msgs.append((ns, topic, "sensor_msgs/msg/PointCloud2", msg))

    def save(self, path: Path) -> Path:
        """Write the bag (``.bag``: ROS 1; a directory or ``.mcap`` file: ROS 2)."""
        self.msgs.sort(key=lambda m: m[0])
        if self.ros1:
            w: Any = Writer1(path)
        else:
            single = path.suffix in (".mcap", ".db3")
            bag = path.with_suffix("") if single else path
            plugin = StoragePlugin.MCAP if path.suffix == ".mcap" else StoragePlugin.SQLITE3
            w = Writer2(bag, version=8, storage_plugin=plugin)
        with w:
            conns: dict[str, Any] = {}
            for ns, topic, msgtype, msg in self.msgs:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, msgtype, typestore=self.ts)
                data = (self.ts.serialize_ros1 if self.ros1 else self.ts.serialize_cdr)(
                    msg, msgtype
                )
                w.write(conns[topic], ns + self.epoch, data)
        if not self.ros1 and path.suffix in (".mcap", ".db3"):  # the storage file on its own
            (path.with_suffix("") / f"{path.stem}{path.suffix}").replace(path)
        return path


LAYOUTS = ["ros1", "ros2-dir", "ros2-db3", "ros2-mcap"]


def _path(tmp_path: Path, layout: str) -> Path:
    names = {"ros1": "rec.bag", "ros2-dir": "rec", "ros2-db3": "rec.db3", "ros2-mcap": "rec.mcap"}
    return tmp_path / names[layout]


def _poses(bag: Bag, t0: float = 0.0, t1: float = 2.0, hz: float = 10.0, tf: bool = False) -> None:
    for t in np.arange(t0, t1 + 1e-9, 1.0 / hz):
        ns = round(t * 1e9)
        x, y, yaw = robot(np.array([ns / 1e9]))[0]
        if tf:
            bag.tf(ns, "odom", "base_link", x, y, yaw)
        else:
            bag.odom(ns, x, y, yaw)


def _ranges(n: int, t0: float = 0.05, hz: float = 20.0, seed: int = 0) -> list[tuple[int, float]]:
    """(stamp ns, range) at ``hz``, ranges spread over 0.5-4.5 m."""
    rng = np.random.default_rng(seed)
    return [(round((t0 + k / hz) * 1e9) + 1234, float(rng.uniform(0.5, 4.5))) for k in range(n)]


def check(readings: Any, expected: dict[tuple[str, str], list[tuple[int, float]]],
          mounts: dict[str, tuple[float, float, float]], epoch: int = 0) -> None:  # fmt: skip
    """Every reading's transducer pose within 1e-5 m and its range within float32."""
    labels = readings.sensors.labels
    assert labels is not None
    got: dict[tuple[str, str], list[int]] = {}
    for i, k in enumerate(readings.tx.tolist()):
        got.setdefault((labels[k].topic, labels[k].frame), []).append(i)
    assert set(got) == set(expected)
    for key, rows in expected.items():
        idx = np.array(got[key])
        ns = np.array([r[0] for r in rows], dtype=np.int64)
        assert (readings.stamp_ns[idx] - epoch).tolist() == ns.tolist()  # exact to the ns
        truth = on_robot(robot(ns / 1e9), np.tile(mounts[key[1]], (len(rows), 1)))
        assert np.abs(readings.tx_pose[idx, :2] - truth[:, :2]).max() < 1e-5
        dh = np.angle(np.exp(1j * (readings.tx_pose[idx, 2] - truth[:, 2])))
        assert np.abs(dh).max() < 1e-5
        r = np.array([x[1] for x in rows])
        assert np.abs(readings.range[idx] - r).max() < F32


RING8 = {f"sonar_{k}": (0.2 * math.cos(k * math.pi / 4), 0.2 * math.sin(k * math.pi / 4),
                        k * math.pi / 4) for k in range(8)}  # fmt: skip


# ---------------------------------------------------------------------------- item 1
@pytest.mark.parametrize("layout", LAYOUTS)
def test_one_topic_many_frames(tmp_path: Path, layout: str) -> None:
    bag = Bag(layout == "ros1")
    for frame, m in RING8.items():
        bag.mount(frame, m)
    _poses(bag)
    expected: dict[tuple[str, str], list[tuple[int, float]]] = {}
    for j, (ns, r) in enumerate(_ranges(36)):  # /sonar carries all eight, in turn
        frame = f"sonar_{j % 8}"
        bag.range(ns, "/sonar", frame, r)
        expected.setdefault(("/sonar", frame), []).append((ns, float(np.float32(r))))
    r = read(bag.save(_path(tmp_path, layout)))
    assert len(r.sensors) == 8 and len(r) == 36
    check(r, expected, RING8)
    assert [lab.index for lab in r.sensors.labels] == list(range(8))  # from the frame names
    assert all(lab.z == pytest.approx(0.2) for lab in r.sensors.labels)


# ---------------------------------------------------------------------------- item 5
@pytest.mark.parametrize(
    ("topics", "numbers"),
    [
        (["/front_sonar", "/left_sonar", "/rear_sonar"], [-1, -1, -1]),  # named, no numbers
        (["/sonar/s0", "/sonar/s1", "/sonar/s15"], [0, 1, 15]),  # the Nomad's own gaps
    ],
)
@pytest.mark.parametrize("layout", ["ros1", "ros2-dir"])
def test_named_and_gap_numbered_topics(
    tmp_path: Path, layout: str, topics: list[str], numbers: list[int]
) -> None:
    bag = Bag(layout == "ros1")
    frames = [t.rsplit("/", 1)[1] for t in topics]
    mounts = {f: (0.1 * k, -0.05 * k, 0.7 * k - 1.0) for k, f in enumerate(frames)}
    for f, m in mounts.items():
        bag.mount(f, m)
    _poses(bag)
    expected: dict[tuple[str, str], list[tuple[int, float]]] = {}
    for j, (ns, r) in enumerate(_ranges(30)):
        k = j % 3
        bag.range(ns, topics[k], frames[k], r)
        expected.setdefault((topics[k], frames[k]), []).append((ns, float(np.float32(r))))
    r = read(bag.save(_path(tmp_path, layout)))
    assert len(r.sensors) == 3  # dense: only the transducers that have data
    check(r, expected, mounts)
    assert sorted(lab.index for lab in r.sensors.labels) == sorted(numbers)
    # the robot's own preset keeps the robot's numbering: /sonar/s15 is sonar 15
    if numbers[0] == 0:
        mine = read_bag(_path(tmp_path, layout), sensors=SensorArray.preset("nomad200-ring16"))
        assert sorted(set(mine.tx.tolist())) == [0, 1, 15]


# ---------------------------------------------------------------------------- item 2
def test_infrared_is_skipped_and_each_sonar_keeps_its_limits(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    bag = Bag(False)
    mounts = {"sonar_a": (0.2, 0.0, 0.0), "sonar_b": (0.0, 0.2, 1.5), "ir": (0.1, 0.1, 0.5)}
    for f, m in mounts.items():
        bag.mount(f, m)
    _poses(bag)
    expected: dict[tuple[str, str], list[tuple[int, float]]] = {}
    for j, (ns, _) in enumerate(_ranges(30)):
        r = 4.0  # beyond sonar_a's 3 m, within sonar_b's 6 m
        if j % 3 == 0:
            bag.range(ns, "/ir", "ir", 0.3, kind=1, fov=0.05, rmin=0.02, rmax=0.8)
            continue
        topic, frame, rmax = ("/sonar_a", "sonar_a", 3.0) if j % 3 == 1 else (
            "/sonar_b", "sonar_b", 6.0)  # fmt: skip
        bag.range(ns, topic, frame, r, rmax=rmax, fov=0.3 if rmax == 3.0 else 0.5)
        expected.setdefault((topic, frame), []).append((ns, r))
    path = bag.save(tmp_path / "mixed")
    with caplog.at_level(logging.WARNING, logger="sonarmap"):
        r = read(path)
    assert "skipped 10 non-ultrasound Range messages on /ir" in caplog.text
    check(r, expected, mounts)
    s = r.sensors
    assert s.models is not None and s.max_ranges.tolist() == [3.0, 6.0]
    assert s.half_beamwidths == pytest.approx([0.15, 0.25])
    # each reading is judged by its own transducer's limits: 10 out, 10 valid
    assert r.status_counts()["valid"] == 10 and r.status_counts()["out_of_limits"] == 10
    assert np.all(r.valid == (r.tx == 1))
    with pytest.raises(Exception, match="different max_range"):
        _ = s.max_range  # no silent single model


# ---------------------------------------------------------------------------- item 6
@pytest.mark.parametrize("two", [False, True], ids=["PointCloud", "PointCloud2"])
@pytest.mark.parametrize("layout", ["ros1", "ros2-dir"])
def test_rosaria_sonar_point_clouds(tmp_path: Path, layout: str, two: bool, capsys: Any) -> None:
    preset = SensorArray.preset("pioneer-p3dx")
    m = preset.mounts
    bag = Bag(layout == "ros1")
    _poses(bag)
    rng = np.random.default_rng(3)
    topic = "/RosAria/sonar_pointcloud2" if two else "/RosAria/sonar"
    stamps, ranges = [], []
    for k in range(10):
        ns = round((0.05 + 0.1 * k) * 1e9)
        r = rng.uniform(0.3, 4.5, 16)
        r[k % 16] = 5.0  # ARIA's "no echo"
        pts = m[:, :2] + r[:, None] * np.column_stack([np.cos(m[:, 2]), np.sin(m[:, 2])])
        # RosAria's own frame (robot coordinates, no transform published), or base_link
        bag.cloud(ns, topic, "sonar_frame" if layout == "ros1" else "base_link", pts, two)
        stamps.append(ns)
        ranges.append(r)
    path = bag.save(_path(tmp_path, layout))
    # without the robot's sensors: one line, exit 1
    assert main(["convert", str(path), str(tmp_path / "x.csv")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--sensors pioneer-p3dx" in err[0]
    # the wrong robot's ring is refused, not mapped
    assert main(["convert", str(path), str(tmp_path / "x.csv"), "--sensors", "pioneer-p3at"]) == 1
    assert "off the axis of sonar" in capsys.readouterr().err
    assert not (tmp_path / "x.csv").exists()
    r = read_bag(path, sensors=preset)
    assert len(r) == 160 and r.status_counts()["no_echo"] == 10
    want = np.concatenate(ranges)
    order = np.argsort(np.repeat(stamps, 16) * 16 + np.tile(np.arange(16), 10), kind="stable")
    want = np.where(want >= 5.0, np.inf, want)[order]
    fin = np.isfinite(want)
    assert np.array_equal(np.isinf(r.range), ~fin)
    assert np.abs(r.range[fin] - want[fin]).max() < 5e-6  # float32 points, metres
    truth = on_robot(robot(r.t), m[r.tx])
    assert np.abs(r.tx_pose[:, :2] - truth[:, :2]).max() < 1e-5
    assert [lab.topic for lab in r.sensors.labels] == [topic] * 16
    # written back as one Range topic per sonar, read back the same
    write(r, tmp_path / "back.bag")
    back = read(tmp_path / "back.bag")
    assert np.array_equal(back.tx, r.tx) and np.array_equal(back.stamp_ns, r.stamp_ns)
    assert np.abs(back.range[fin] - r.range[fin]).max() < F32 * 5
    assert back.sensors == r.sensors


# ---------------------------------------------------------------------------- poses
@pytest.mark.parametrize("layout", LAYOUTS)
def test_tf_only_no_odometry(tmp_path: Path, layout: str) -> None:
    bag = Bag(layout == "ros1")
    mounts = {"sonar_0": (0.2, 0.1, 0.3)}
    bag.mount("sonar_0", mounts["sonar_0"])
    _poses(bag, tf=True, hz=10.0)
    rows = [(ns, float(np.float32(r))) for ns, r in _ranges(30)]
    for ns, r in rows:
        bag.range(ns, "/sonar/0", "sonar_0", r)
    r = read(bag.save(_path(tmp_path, layout)))
    check(r, {("/sonar/0", "sonar_0"): rows}, mounts)


def test_odometry_10hz_sonar_20hz(tmp_path: Path) -> None:
    bag = Bag(False)
    bag.mount("s", (0.25, 0.0, 0.0))
    _poses(bag, hz=10.0)
    rows = [(ns, float(np.float32(r))) for ns, r in _ranges(38, hz=20.0)]
    for ns, r in rows:
        bag.range(ns, "/s", "s", r)
    r = read(bag.save(tmp_path / "b"))
    check(r, {("/s", "s"): rows}, {"s": (0.25, 0.0, 0.0)})


def test_odometry_of_another_frame_goes_through_tf_static(tmp_path: Path, capsys: Any) -> None:
    bag = Bag(True)
    bag.tf(0, "base_footprint", "base_link", 0.1, 0.05, 0.2, topic="/tf_static")
    bag.mount("s", (0.25, 0.0, 0.3))
    for t in np.arange(0.0, 2.0 + 1e-9, 0.1):  # odometry of base_footprint
        ns = round(t * 1e9)
        bag.odom(ns, *robot(np.array([ns / 1e9]))[0])
    for _, _, msgtype, msg in bag.msgs:
        if msgtype == "nav_msgs/msg/Odometry":
            msg.child_frame_id = "base_footprint"
    rows = [(ns, float(np.float32(r))) for ns, r in _ranges(20)]
    for ns, r in rows:
        bag.range(ns, "/s", "s", r)
    path = bag.save(tmp_path / "fp.bag")
    r = read(path)
    ns = np.array([row[0] for row in rows])
    base = on_robot(robot(ns / 1e9), np.tile([0.1, 0.05, 0.2], (len(rows), 1)))
    truth = on_robot(base, np.tile([0.25, 0.0, 0.3], (len(rows), 1)))
    assert np.abs(r.tx_pose[:, :2] - truth[:, :2]).max() < 1e-5
    assert np.abs(np.angle(np.exp(1j * (r.tx_pose[:, 2] - truth[:, 2])))).max() < 1e-5

    # without the link, one line and exit 1 (never the footprint's pose taken for base_link's)
    def links_footprint(m: tuple[int, str, str, Any]) -> bool:
        return m[1] == "/tf_static" and m[3].transforms[0].child_frame_id == "base_link"

    bag.msgs = [m for m in bag.msgs if not links_footprint(m)]
    path2 = bag.save(tmp_path / "nolink.bag")
    assert main(["convert", str(path2), str(tmp_path / "o.csv")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is of frame 'base_footprint'" in err[0]


# ---------------------------------------------------------------------------- item 3
def test_ranges_before_the_first_pose(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, capsys: Any
) -> None:
    bag = Bag(True)
    bag.mount("s", (0.25, 0.0, 0.0))
    _poses(bag, t0=0.5, t1=2.0)  # poses from 0.5 s; ranges from 0.05 s
    rows = [(ns, float(np.float32(r))) for ns, r in _ranges(30)]
    for ns, r in rows:
        bag.range(ns, "/s", "s", r)
    path = bag.save(tmp_path / "late.bag")
    inside = [row for row in rows if row[0] >= 500_000_000]
    with caplog.at_level(logging.WARNING, logger="sonarmap"):
        r = read(path)
    assert len(r) == len(inside) == 21
    assert "9 of 30 readings are stamped outside the pose record" in caplog.text
    check(r, {("/s", "s"): inside}, {"s": (0.25, 0.0, 0.0)})
    # extrapolation (the motion is linear, so it is exact) within a stated reach
    ext = read_bag(path, outside="extrapolate", extrapolate_s=0.3)
    reach = [row for row in rows if row[0] >= 200_000_000]
    check(ext, {("/s", "s"): reach}, {"s": (0.25, 0.0, 0.0)})
    # nearest keeps all (the old behaviour, now only on request)
    assert len(read_bag(path, outside="nearest")) == 30
    # the CLI says what it dropped, on stderr
    assert main(["convert", str(path), str(tmp_path / "o.csv")]) == 0
    assert "9 dropped" in capsys.readouterr().err
    assert main(["convert", str(path), str(tmp_path / "o.csv"), "--outside", "nearest"]) == 0


def test_no_overlap_with_the_pose_record_is_one_line(tmp_path: Path, capsys: Any) -> None:
    bag = Bag(False)
    bag.mount("s", (0.25, 0.0, 0.0))
    _poses(bag, t0=5.0, t1=6.0)
    for ns, r in _ranges(10):
        bag.range(ns, "/s", "s", r)
    path = bag.save(tmp_path / "b")
    assert main(["convert", str(path), str(tmp_path / "o.csv")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert "no reading is stamped within the pose record" in err[-1]
    assert all(line.startswith("sonarmap: ") for line in err)


# ---------------------------------------------------------------------------- item 4 / 7
def test_bag_directory_needs_no_from_and_options_reach_the_reader(
    tmp_path: Path, capsys: Any
) -> None:
    bag = Bag(False)
    for f, m in RING8.items():
        bag.mount(f, m)
    _poses(bag)
    for j, (ns, r) in enumerate(_ranges(40)):
        bag.range(ns, f"/sonar/{j % 8}", f"sonar_{j % 8}", r)
    bag.range(30_000, "/sonar/0", "sonar_0", 1.0)  # before the first pose
    path = bag.save(tmp_path / "dir")
    assert main(["convert", str(path), str(tmp_path / "all.csv")]) == 0
    assert "dir -> " in capsys.readouterr().err
    assert main(["convert", str(path), str(tmp_path / "some.csv"), "--topics", "/sonar/[01]",
                 "--outside", "nearest"]) == 0  # fmt: skip
    some = read(tmp_path / "some.csv")
    assert len(some) == 11 and len(some.sensors) == 2
    assert main(["convert", str(path), str(tmp_path / "m.csv"),
                 "--topics", "/sonar/3=0,/sonar/5=1"]) == 0  # fmt: skip
    assert len(read(tmp_path / "m.csv").sensors) == 2
    assert main(["convert", str(path), str(tmp_path / "x.csv"), "--pose-source", "tf"]) == 1
    assert "no robot poses" in capsys.readouterr().err
    for bad in (["--topics", "/a=b"], ["--outside", "later"], ["--sensors", "no-such-robot"]):
        with pytest.raises(SystemExit) as exc:  # usage errors: one line, exit 2
            main(["convert", str(path), str(tmp_path / "x.csv"), *bad])
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"argument {bad[0]}" in err[0]
    with pytest.raises(SystemExit) as exc:
        main(["map", str(path), "--method", "dm", "--bounds", "3,2,1", "-o", "m.map.npz"])
    assert exc.value.code == 2 and "--bounds" in capsys.readouterr().err
    assert main(["convert", str(path), str(tmp_path / "x.csv"), "--resolution", "0.1"]) == 1
    assert "do not apply" in capsys.readouterr().err
    assert not (tmp_path / "x.csv").exists()


# ---------------------------------------------------------------------------- item 8
@pytest.mark.parametrize("layout", LAYOUTS)
def test_round_trip_loads_with_the_stock_typestores(tmp_path: Path, layout: str) -> None:
    epoch = 1_734_000_000_123_456_789  # real stamps: float64 seconds lose ~100 ns here
    bag = Bag(layout == "ros1", epoch=epoch)
    for f, m in RING8.items():
        bag.mount(f, m, z=0.31)
    _poses(bag)
    rows = []
    for j, (ns, r) in enumerate(_ranges(24)):
        rows.append((ns, r))
        bag.range(ns, "/ring", f"sonar_{j % 8}", r)
    src = bag.save(_path(tmp_path, layout))
    first = read(src)
    exp = {("/ring", f"sonar_{j % 8}"): [(ns, float(np.float32(r))) for i, (ns, r) in
           enumerate(rows) if i % 8 == j % 8] for j in range(8)}  # fmt: skip
    check(first, exp, RING8, epoch=epoch)
    out = tmp_path / ("back.bag" if layout == "ros1" else "back")
    write(first, out, format="rosbag")  # a suffix-less path: a ROS 2 bag directory
    # stock typestores deserialize every message
    store = get_typestore(Stores.ROS1_NOETIC if layout == "ros1" else Stores.ROS2_HUMBLE)
    n = 0
    topics = set()
    with AnyReader([out], default_typestore=store) as reader:
        for conn, stamp, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            n += 1
            topics.add(conn.topic)
            if conn.msgtype == "sensor_msgs/msg/Range":
                ns = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                assert ns == stamp and (ns - epoch) in {r[0] for r in rows}  # exact ns
                assert msg.header.frame_id.startswith("sonar_")
            if conn.topic == "/tf_static":
                z = {tr.child_frame_id: tr.transform.translation.z for tr in msg.transforms}
                assert z == {f: pytest.approx(0.31) for f in RING8}  # mount z kept
    assert n > len(rows) and "/ring" in topics and "/sonar/0" not in topics  # names kept
    if layout != "ros1":
        meta = (out / "metadata.yaml").read_text()
        assert re.search(r"^  version: 5$", meta, flags=re.M)  # what Humble writes and reads
        from ruamel.yaml import YAML

        info = YAML(typ="safe").load(meta)["rosbag2_bagfile_information"]
        qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
               for t in info["topics_with_message_count"]}  # fmt: skip
        assert all(isinstance(q, str) for q in qos.values())  # Humble: a YAML string
        static = YAML(typ="safe").load(qos["/tf_static"])
        assert static[0]["durability"] == 1  # TRANSIENT_LOCAL, as tf2's static broadcaster
        assert "type_description_hash" not in meta
    again = read(out)
    assert again.stamp_ns.tolist() == first.stamp_ns.tolist()
    assert [(lab.topic, lab.frame) for lab in again.sensors.labels] == [
        (lab.topic, lab.frame) for lab in first.sensors.labels
    ]
    assert np.array_equal(again.tx, first.tx) and np.array_equal(again.path, first.path)
    assert np.abs(again.tx_pose - first.tx_pose).max() < 1e-9


# ---------------------------------------------------------------------------- item 9
def test_lean_csv_with_a_sensors_preset(tmp_path: Path, capsys: Any) -> None:
    csv = tmp_path / "mine.csv"
    csv.write_text("t_s,tx,x_m,y_m,theta_rad,range_m\n0.0,0,0,0,0,1.5\n0.1,1,0,0,0,2.0\n")
    assert main(["convert", str(csv), str(tmp_path / "o.run.npz")]) == 1
    assert "--sensors" in capsys.readouterr().err
    assert main(["convert", str(csv), str(tmp_path / "o.csv"), "--sensors", "nomad200-front3"]) == 0
    r = read(tmp_path / "o.csv")
    assert r.sensors == SensorArray.preset("nomad200-front3") and r.range.tolist() == [1.5, 2.0]
    # or a file holding the array
    array = tmp_path / "array.json"
    array.write_text(json.dumps(SensorArray.preset("pioneer-p3dx-front8").to_dict()))
    assert main(["convert", str(csv), str(tmp_path / "p.csv"), "--sensors", str(array)]) == 0
    assert read(tmp_path / "p.csv").sensors == SensorArray.preset("pioneer-p3dx-front8")
    array.write_text('{"mounts": [[0, 0]]}')
    capsys.readouterr()
    assert main(["convert", str(csv), str(tmp_path / "q.csv"), "--sensors", str(array)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "array.json: sensor array: missing key 'transducer'" in err[0]


# ---------------------------------------------------------------------------- walk-through
ROOM = (-2.5, -2.0, 2.5, 2.0)  # xmin, ymin, xmax, ymax of the walls (m)
DOC = Path(__file__).resolve().parents[2] / "docs" / "howto" / "from-a-bag.md"


def room_bag(path: Path) -> Path:
    """A robot with a ring of 8 sonars crossing a 5 m x 4 m room, 12 s, ROS 1.

    Each sonar hears the nearest wall whose normal lies within its beam (12.5
    degrees): the specular echo, at the wall's perpendicular distance; else no echo.
    """
    hb = math.radians(12.5)
    bag = Bag(True)
    for f, m in RING8.items():
        bag.mount(f, m)

    def pose(t: float) -> tuple[float, float, float]:
        return (-1.2 + 0.2 * t, -0.6 + 0.1 * t, 0.15 * t)

    for k in range(121):
        t = k * 0.1
        bag.odom(round(t * 1e9), *pose(t))
    walls = ((0.0, ROOM[2], 1), (math.pi, ROOM[0], -1), (math.pi / 2, ROOM[3], 1),
             (-math.pi / 2, ROOM[1], -1))  # fmt: skip
    for j in range(480):
        t = 0.025 * (j + 1)
        k = j % 8
        x, y, th = pose(t)
        ((sx, sy, h),) = on_robot(np.array([[x, y, th]]), np.array([RING8[f"sonar_{k}"]]))
        best = math.inf
        for normal, at, sign in walls:
            off = math.atan2(math.sin(h - normal), math.cos(h - normal))
            dist = sign * (at - (sx if normal in (0.0, math.pi) else sy))
            if abs(off) <= hb:
                best = min(best, dist)
        bag.range(round(t * 1e9), f"/sonar/{k}", f"sonar_{k}", best, fov=2 * hb,
                  rmin=0.15, rmax=6.0)  # fmt: skip
    return bag.save(path)


def load_map_server(yaml_path: Path) -> tuple[np.ndarray, np.ndarray]:
    """World (x, y) of the occupied cells of a map_server map (trinary mode, PGM image).

    Written from the map_server YAML/PGM description, not from sonarmap: pixel
    ``p`` has occupancy ``(255 - p) / 255`` (``negate: 0``), occupied when above
    ``occupied_thresh``; row 0 of the image is the top (largest y); ``origin`` is
    the world pose of the lower-left pixel's corner.
    """
    conf: dict[str, str] = {}
    for line in yaml_path.read_text().splitlines():
        if ":" in line and not line.lstrip().startswith("#"):
            key, value = line.split(":", 1)
            conf[key.strip()] = value.strip()
    assert conf["mode"] == "trinary" and conf["negate"] == "0"
    data = (yaml_path.parent / conf["image"]).read_bytes()
    head = re.match(rb"P5\s+(?:#[^\n]*\n\s*)*(\d+)\s+(\d+)\s+(\d+)\s", data)
    assert head is not None
    w, h, maxval = (int(v) for v in head.groups())
    assert maxval == 255
    img = np.frombuffer(data[head.end() : head.end() + w * h], dtype=np.uint8).reshape(h, w)
    res = float(conf["resolution"])
    ox, oy, _ = (float(v) for v in conf["origin"].strip("[]").split(","))
    occ = np.argwhere((255.0 - img) / 255.0 > float(conf["occupied_thresh"]))
    return ox + (occ[:, 1] + 0.5) * res, oy + (h - 1 - occ[:, 0] + 0.5) * res


def test_walk_through_bag_to_map_server(tmp_path: Path, monkeypatch: Any, capsys: Any) -> None:
    monkeypatch.chdir(tmp_path)
    room_bag(tmp_path / "robot.bag")
    block = re.search(r"```console\n(.*?)```", DOC.read_text(), flags=re.S)
    assert block is not None
    commands = [line[2:].split() for line in block.group(1).splitlines() if line.startswith("$ ")]
    assert any(c[:2] == ["sonarmap", "map"] and "dm" in c for c in commands)
    for cmd in commands:
        assert cmd[0] == "sonarmap"
        assert main(cmd[1:]) == 0, cmd
    err = capsys.readouterr().err
    assert "grid " in err and "sensor path +" in err  # the bounded grid, said on stderr
    for name, res in (("map.yaml", 0.01), ("coarse.yaml", 0.02)):
        xs, ys = load_map_server(tmp_path / name)
        assert len(xs) > 50
        to_wall = np.minimum.reduce([np.abs(xs - ROOM[0]), np.abs(xs - ROOM[2]),
                                     np.abs(ys - ROOM[1]), np.abs(ys - ROOM[3])])  # fmt: skip
        assert np.median(to_wall) <= res and np.percentile(to_wall, 95) <= 2 * res + 0.02
        # every wall is seen
        assert np.sum(np.abs(xs - ROOM[0]) < 0.05) > 5 and np.sum(np.abs(xs - ROOM[2]) < 0.05) > 5
        assert np.sum(np.abs(ys - ROOM[1]) < 0.05) > 5 and np.sum(np.abs(ys - ROOM[3]) < 0.05) > 5
    csv = read(tmp_path / "readings.csv")
    assert [lab.topic for lab in csv.sensors.labels] == [f"/sonar/{k}" for k in range(8)]


def test_every_reading_command_takes_a_bag_directory(tmp_path: Path, capsys: Any) -> None:
    first = read(room_bag(tmp_path / "robot.bag"))
    write(first, tmp_path / "room", format="rosbag")  # a ROS 2 directory
    d = str(tmp_path / "room")
    assert main(["convert", d, str(tmp_path / "r.csv")]) == 0
    assert main(["map", d, "--method", "dm", "-o", str(tmp_path / "m.map.npz")]) == 0
    assert main(["evaluate", str(tmp_path / "m.map.npz"), "--run", d]) == 1  # no truth: 1 line
    assert main(["plot", d, "-o", str(tmp_path / "p.png")]) == 0
    assert main(["compare", d, "--methods", "dm", "--repeats", "1", "--json"]) == 0
    assert (tmp_path / "p.png").stat().st_size > 0
    err = capsys.readouterr().err
    assert "Traceback" not in err


def test_stray_far_echoes_do_not_blow_up_the_grid(tmp_path: Path, capsys: Any) -> None:
    r = read(room_bag(tmp_path / "robot.bag"))
    # a handful of stray echoes at 5.9 m, as multipath gives
    far = r.path.copy()
    far[np.flatnonzero(r.valid)[:4]] = 2 * 5.9
    from sonarmap.readings import Readings

    noisy = Readings(sensors=r.sensors, t=r.t, tx=r.tx, rx=r.rx, pose=r.pose, tx_pose=r.tx_pose,
                     rx_pose=r.rx_pose, path=far, doi=r.doi, stamp_ns=r.stamp_ns)  # fmt: skip
    write(noisy, tmp_path / "noisy.bag")
    assert main(["map", str(tmp_path / "noisy.bag"), "--method", "dm", "-o",
                 str(tmp_path / "m.map.npz")]) == 0  # fmt: skip
    err = capsys.readouterr().err
    m = re.search(r"grid (\d+)x(\d+) cells of 1 cm over the sensor path", err)
    assert m is not None, err
    # the sensors' path grown by the 0.95 quantile of the ranges (+ 0.1 m margin) bounds it
    q = float(np.quantile(noisy.range[noisy.valid], 0.95))
    xy = noisy.tx_pose[noisy.valid, :2]
    span = xy.max(axis=0) - xy.min(axis=0) + 2 * (q + 0.1)
    assert q < 3.5 and int(m.group(1)) * int(m.group(2)) <= np.prod(np.ceil(span / 0.01) + 1)
    assert main(["map", str(tmp_path / "noisy.bag"), "--method", "dm", "--bounds", "arcs",
                 "-o", str(tmp_path / "m2.map.npz")]) == 0  # fmt: skip
    m2 = re.search(r"grid (\d+)x(\d+) cells", capsys.readouterr().err)
    assert m2 is not None and int(m2.group(1)) * int(m2.group(2)) > int(m.group(1)) * int(
        m.group(2)
    )


# ---------------------------------------------------------------------------- geometry
@given(
    mount=st.tuples(st.floats(-0.4, 0.4), st.floats(-0.4, 0.4), st.floats(-math.pi, math.pi)),
    r=st.floats(0.0, 6.0),
    side=st.floats(-0.05, 0.05),
)
def test_ranges_from_points_against_plain_trigonometry(
    mount: tuple[float, float, float], r: float, side: float
) -> None:
    mx, my, h = mount
    # a point r along the axis and `side` across it
    px = mx + r * math.cos(h) - side * math.sin(h)
    py = my + r * math.sin(h) + side * math.cos(h)
    ranges, off = ranges_from_points(np.array([[px, py]]), np.array([mount]))
    assert ranges[0] == pytest.approx(math.hypot(r, side), abs=1e-12)
    # refused exactly when it is more than 5 mm off the axis (1e-9 m slack for rounding)
    if abs(side) > 0.005 + 1e-9:
        assert off.tolist() == [0]
    elif abs(side) < 0.005 - 1e-9:
        assert off.tolist() == []
