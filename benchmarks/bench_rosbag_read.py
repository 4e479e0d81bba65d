"""Benchmark: read a ROS 1 bag of N Range messages (default 20,000) with ``read_bag``.

Run ``python benchmarks/bench_rosbag_read.py [--messages N]``.

The bag is written with ``rosbags`` (one ``/sonar`` topic carrying eight
``sonar_k`` frames at 80 Hz, Odometry at 10 Hz, mounts on ``/tf_static``).
Prints, for the same bag in the same run (best of three each):

- a bare baseline: ``AnyReader`` deserializing every message, nothing else
  (what any reader of the bag must pay);
- ``read_bag``: the same pass plus transducers, mounts, poses and Readings;

and the ratio read_bag / bare.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.rosbag1 import Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from sonarmap_formats.rosbag import read_bag


def make_bag(path: Path, n: int) -> None:
    ts = get_typestore(Stores.ROS1_NOETIC)
    ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                   "tf2_msgs/msg/TFMessage"))  # fmt: skip
    t = ts.types

    def header(ns: int, frame: str) -> object:
        stamp = t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        return t["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame)

    def quat(yaw: float) -> object:
        return t["geometry_msgs/msg/Quaternion"](x=0, y=0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))

    vec = t["geometry_msgs/msg/Vector3"]
    msgs = []
    static = [t["geometry_msgs/msg/TransformStamped"](
        header=header(0, "base_link"), child_frame_id=f"sonar_{k}",
        transform=t["geometry_msgs/msg/Transform"](
            translation=vec(x=0.2 * math.cos(k), y=0.2 * math.sin(k), z=0.0), rotation=quat(k)),
    ) for k in range(8)]  # fmt: skip
    msgs.append((0, "/tf_static", "tf2_msgs/msg/TFMessage",
                 t["tf2_msgs/msg/TFMessage"](transforms=static)))  # fmt: skip
    duration = n / 80.0
    cov = np.zeros(36)
    for k in range(int(duration * 10) + 2):
        ns = k * 100_000_000
        pose = t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=0.1 * k, y=0.0, z=0.0),
            orientation=quat(0.01 * k),
        )
        twist = t["geometry_msgs/msg/Twist"](linear=vec(x=0, y=0, z=0), angular=vec(x=0, y=0, z=0))
        msgs.append(
            (
                ns,
                "/odom",
                "nav_msgs/msg/Odometry",
                t["nav_msgs/msg/Odometry"](
                    header=header(ns, "odom"),
                    child_frame_id="base_link",
                    pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
                    twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov),
                ),
            )
        )
    rng = np.random.default_rng(0)
    for j in range(n):
        ns = 1_000_000 + j * 12_500_000
        msgs.append((ns, "/sonar", "sensor_msgs/msg/Range", t["sensor_msgs/msg/Range"](
            header=header(ns, f"sonar_{j % 8}"), radiation_type=0, field_of_view=0.4,
            min_range=0.1, max_range=6.0, range=float(rng.uniform(0.2, 5.0)))))  # fmt: skip
    msgs.sort(key=lambda m: m[0])
    with Writer(path) as w:
        conns = {}
        for ns, topic, msgtype, msg in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            w.write(conns[topic], ns, ts.serialize_ros1(msg, msgtype))


def bare(path: Path) -> int:
    count = 0
    with AnyReader([path]) as reader:
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            count += 1
    return count


def best(fn, repeats: int = 3) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--messages", type=int, default=20_000)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "bench.bag"
        make_bag(path, args.messages)
        r = read_bag(path)
        assert len(r) == args.messages and len(r.sensors) == 8
        t_bare = best(lambda: bare(path))
        t_read = best(lambda: read_bag(path))
    print(f"{args.messages} Range messages (+ odometry at 10 Hz), ROS 1 bag")
    print(f"  bare AnyReader deserialize: {t_bare:.3f} s")
    print(f"  read_bag:                   {t_read:.3f} s")
    print(f"  ratio read_bag / bare:      {t_read / t_bare:.2f}")


if __name__ == "__main__":
    main()
