"""Features as ``visualization_msgs/MarkerArray`` in a ROS bag, for RViz and Foxglove.

One ``MarkerArray`` on ``/sonarmap/features`` (frame ``map``, stamp 0):
segments as one ``LINE_LIST`` (namespace ``segments``, red), points as one
``SPHERE_LIST`` per subtype (``corner`` blue, ``edge`` green, ``unknown``
grey), each circle as a ``CYLINDER`` 0.3 m tall (``circles``, magenta). The
suffix picks the bag: ``.bag`` ROS 1 (Noetic types), ``.mcap`` ROS 2 (Humble
types, MCAP storage). Needs the ``ros`` extra (rosbags).
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from sonarmap.errors import FormatError
from sonarmap.features import POINT_SUBTYPES, FeatureSet

__all__ = ["TOPIC", "write_features_bag"]

#: Topic the marker array is written to.
TOPIC = "/sonarmap/features"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
MARKER = "visualization_msgs/msg/Marker"

_COLOURS = {
    "segments": (0.84, 0.15, 0.16),
    "corner": (0.12, 0.47, 0.71),
    "edge": (0.17, 0.63, 0.17),
    "unknown": (0.5, 0.5, 0.5),
    "circles": (0.58, 0.40, 0.74),
}


def _default(ts: Any, name: str) -> Any:
    """A message of type ``name`` with every field zero, empty or default."""
    from rosbags.interfaces import Nodetype

    _, fields = ts.fielddefs[name]
    kwargs: dict[str, Any] = {}
    for fname, (ntype, detail) in fields:
        if ntype == Nodetype.NAME:
            kwargs[fname] = _default(ts, detail)
        elif ntype == Nodetype.BASE:
            kind = detail[0]
            kwargs[fname] = (
                ""
                if kind == "string"
                else False
                if kind == "bool"
                else 0.0
                if kind.startswith("float")
                else 0
            )
        elif ntype == Nodetype.ARRAY:
            (inner_type, inner), length = detail
            if inner_type == Nodetype.BASE:
                kwargs[fname] = np.zeros(length, dtype=_dtype(inner[0]))
            else:
                kwargs[fname] = [_default(ts, inner) for _ in range(length)]
        else:  # a sequence
            (inner_type, inner), _ = detail
            kwargs[fname] = (
                np.zeros(0, dtype=_dtype(inner[0])) if inner_type == Nodetype.BASE else []
            )
    return ts.types[name](**kwargs)


def _dtype(kind: str) -> Any:
    names = {"bool": np.bool_, "byte": np.uint8, "char": np.uint8, "octet": np.uint8}
    return names.get(kind, np.dtype(kind) if kind not in ("string",) else object)


def _markers(fs: FeatureSet, ts: Any) -> Any:
    point_t = ts.types["geometry_msgs/msg/Point"]
    colour_t = ts.types["std_msgs/msg/ColorRGBA"]
    markers = []

    def marker(ns: str, kind: int, ident: int) -> Any:
        m = _default(ts, MARKER)
        m.header.frame_id = "map"
        m.ns, m.id, m.type, m.action = ns, ident, kind, 0
        m.pose.orientation.w = 1.0
        r, g, b = _COLOURS[ns]
        m.color = colour_t(r=r, g=g, b=b, a=1.0)
        return m

    s = fs.segments
    if len(s):
        m = marker("segments", 5, 0)  # LINE_LIST
        m.scale.x = 0.02
        m.points = [
            point_t(x=float(x), y=float(y), z=0.0)
            for a, b in zip(s.a.tolist(), s.b.tolist())
            for x, y in (a, b)
        ]
        markers.append(m)
    for code, name in enumerate(POINT_SUBTYPES):
        sel = fs.points.subtype == code
        if sel.any():
            m = marker(name, 7, 0)  # SPHERE_LIST
            m.scale.x = m.scale.y = m.scale.z = 0.06
            m.points = [point_t(x=x, y=y, z=0.0) for x, y in fs.points.xy[sel].tolist()]
            markers.append(m)
    for k, ((x, y), r) in enumerate(zip(fs.circles.center.tolist(), fs.circles.radius.tolist())):
        m = marker("circles", 3, k)  # CYLINDER
        m.pose.position.x, m.pose.position.y, m.pose.position.z = x, y, 0.15
        m.scale.x = m.scale.y = 2 * r
        m.scale.z = 0.3
        markers.append(m)
    return ts.types[MARKER_ARRAY](markers=markers)


def write_features_bag(fs: FeatureSet, path: str | Path) -> None:
    """Write ``fs`` as one MarkerArray to a ROS 1 ``.bag`` or ROS 2 ``.mcap`` file.

    Raises
    ------
    FormatError
        If rosbags is missing or the suffix is neither ``.bag`` nor ``.mcap``.
    """
    from sonarmap.io import atomic_output

    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in (".bag", ".mcap"):
        raise FormatError(f"{p}: marker bags are .bag (ROS 1) or .mcap (ROS 2)")
    try:
        import rosbags.rosbag1
        import rosbags.rosbag2
        import rosbags.typesys
    except ImportError:
        raise FormatError(
            f"{p}: ROS bags need the 'rosbags' library: pip install 'sonarmap[ros]'"
        ) from None
    ros1 = suffix == ".bag"
    store = rosbags.typesys.Stores.ROS1_NOETIC if ros1 else rosbags.typesys.Stores.ROS2_HUMBLE
    ts = rosbags.typesys.get_typestore(store)
    msg = _markers(fs, ts)
    data = ts.serialize_ros1(msg, MARKER_ARRAY) if ros1 else ts.serialize_cdr(msg, MARKER_ARRAY)
    with atomic_output(p, directory=True) as tmp:
        if ros1:
            with rosbags.rosbag1.Writer(tmp) as w:
                conn = w.add_connection(TOPIC, MARKER_ARRAY, typestore=ts, latching=1)
                w.write(conn, 0, data)
            return
        scratch = Path(tempfile.mkdtemp(prefix=f".{p.name}.", dir=tmp.parent))
        try:
            bag = scratch / p.stem
            plugin = rosbags.rosbag2.StoragePlugin.MCAP
            with rosbags.rosbag2.Writer(bag, version=9, storage_plugin=plugin) as w:
                conn = w.add_connection(TOPIC, MARKER_ARRAY, typestore=ts)
                w.write(conn, 0, data)
            (bag / f"{bag.name}.mcap").replace(tmp)
        finally:
            shutil.rmtree(scratch, ignore_errors=True)
