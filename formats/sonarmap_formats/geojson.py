"""geojson: arcs, map points, landmarks and the truth as GeoJSON (RFC 7946 structure).

Writes one ``FeatureCollection``; every feature's ``properties`` carry
``kind``, ``frame`` (``"sonarmap-local"``) and ``units`` (``"m"``):

=============== ================= ===================================================
kind            geometry          properties (besides kind, frame, units)
=============== ================= ===================================================
``arc``         LineString        ``curve`` (circle/ellipse), ``index``, ``source``,
                                  ``tx``, ``rx``, ``path_m``, ``phi_lo_rad``,
                                  ``phi_hi_rad``, ``tx_xy_m``, ``rx_xy_m``,
                                  ``max_gap_m`` (densification)
``map_points``  MultiPoint        ``method``, ``params``, ``version``, ``spec``, ``count``
``landmark``    Point             ``index``, ``cov_m2`` (2 x 2), ``hits``
``truth``       any               ``name``
``environment`` any               ``name``
``trajectory``  LineString        the robot's path
=============== ================= ===================================================

What is written for each object: a Map gives ``map_points`` (its occupied
points: the coordinates of a vector map, cell centres of a grid map) and its
landmarks; an ArcSet its arcs; Readings their arcs and trajectory; a Run all of
that plus the truth and the environment. Arcs are densified: consecutive
vertices are at most ``max_gap_m`` apart along the curve (default 1 cm).

Coordinates are **local Cartesian metres** in sonarmap's world frame, not
WGS 84 longitude/latitude as RFC 7946 section 4 prescribes for GeoJSON
exchanged without a prior arrangement. The structure is RFC 7946 (no ``crs``
member, polygons wound counter-clockwise, no NaN), and the frame is stated in
the top-level foreign member ``sonarmap`` and in every feature, but GIS tools
will show the data as if metres were degrees. Georeference it yourself if you
need a real map projection.

Reading gives back a Map: the ``map_points`` features (or, in a file from
elsewhere, every Point and MultiPoint that is not a landmark) become
``coords``; ``landmark`` features become landmarks with their covariances;
``method``, ``params`` and ``spec`` are restored when present. Registered as
``geojson = "sonarmap_formats.geojson"``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import mapping

from sonarmap._version import __version__
from sonarmap.arcs import ArcSet, arcs_from_readings
from sonarmap.errors import FormatError
from sonarmap.grid import GridSpec
from sonarmap.hookspecs import hookimpl
from sonarmap.io import atomic_output
from sonarmap.maps import Landmarks, Map, Provenance
from sonarmap.readings import Readings
from sonarmap.run import Run
from sonarmap_formats._common import from_json, kind_to_write, read_text, reading, to_json

__all__ = ["FRAME", "GeoJSONFormat", "arc_features"]

FRAME = "sonarmap-local"
_COMMON = {"frame": FRAME, "units": "m"}


# ============================================================================ writing
def arc_features(arcs: ArcSet, *, max_gap: float = 0.01) -> list[dict[str, Any]]:
    """One LineString feature per arc, vertices at most ``max_gap`` metres apart."""
    if len(arcs) == 0:
        return []
    samples = arcs.sample(max_gap)
    counts = np.bincount(samples.arc, minlength=len(arcs))
    coords = np.split(samples.points, np.cumsum(counts)[:-1])
    feats = []
    for i, xy in enumerate(coords):
        props = {
            "kind": "arc",
            **_COMMON,
            "curve": "circle" if arcs.kind[i] == 0 else "ellipse",
            "index": i,
            "source": int(arcs.source[i]),
            "tx": int(arcs.tx[i]),
            "rx": int(arcs.rx[i]),
            "path_m": float(arcs.path[i]),
            "phi_lo_rad": float(arcs.phi_lo[i]),
            "phi_hi_rad": float(arcs.phi_hi[i]),
            "tx_xy_m": arcs.tx_xy[i].tolist(),
            "rx_xy_m": arcs.rx_xy[i].tolist(),
            "max_gap_m": max_gap,
        }
        feats.append(_feature({"type": "LineString", "coordinates": xy.tolist()}, props))
    return feats


def _feature(geometry: Any, properties: Mapping[str, Any]) -> dict[str, Any]:
    return {"type": "Feature", "geometry": geometry, "properties": dict(properties)}


def _geometry_feature(geom: Any, kind: str, name: str) -> dict[str, Any]:
    oriented = shapely.orient_polygons(geom)  # RFC 7946: exteriors counter-clockwise
    return _feature(mapping(oriented), {"kind": kind, **_COMMON, "name": name})


def _map_features(m: Map) -> list[dict[str, Any]]:
    pts = m.points()
    props: dict[str, Any] = {
        "kind": "map_points",
        **_COMMON,
        "method": m.provenance.method,
        "params": dict(m.provenance.params),
        "version": m.provenance.version,
        "count": int(pts.shape[0]),
    }
    if m.spec is not None:
        props["spec"] = {
            "origin_m": list(m.spec.origin),
            "resolution_m": m.spec.resolution,
            "shape": list(m.spec.shape),
        }
    feats = [_feature({"type": "MultiPoint", "coordinates": pts.tolist()}, props)]
    if m.landmarks is not None:
        lm = m.landmarks
        for i in range(len(lm)):
            lp = {"kind": "landmark", **_COMMON, "index": i, "cov_m2": lm.cov[i].tolist(),
                  "hits": int(lm.hits[i])}  # fmt: skip
            feats.append(_feature({"type": "Point", "coordinates": lm.xy[i].tolist()}, lp))
    return feats


def _readings_features(r: Readings, max_gap: float) -> list[dict[str, Any]]:
    feats = arc_features(arcs_from_readings(r), max_gap=max_gap)
    if len(r) >= 2:
        path = {"type": "LineString", "coordinates": r.pose[:, :2].tolist()}
        feats.append(_feature(path, {"kind": "trajectory", **_COMMON}))
    return feats


# ============================================================================ reading
def _where(i: int, key: str = "") -> str:
    return f"features[{i}]" + (f".{key}" if key else "")


def _positions(path: Path, where: str, value: Any, depth: int) -> NDArray[np.float64]:
    """Positions nested ``depth`` deep (0: one position) as an (n, 2) array."""

    def fail(msg: str) -> FormatError:
        return FormatError(f"{path}: {where}.coordinates: {msg}")

    flat: list[Any] = [value]
    for _ in range(depth):
        nxt: list[Any] = []
        for v in flat:
            if not isinstance(v, list):
                raise fail(f"expected a list, got {type(v).__name__}")
            nxt.extend(v)
        flat = nxt
    out = np.empty((len(flat), 2))
    for k, pos in enumerate(flat):
        if not isinstance(pos, list) or not 2 <= len(pos) <= 3:
            raise fail(f"position {k}: expected [x, y] or [x, y, z], got {str(pos)[:40]}")
        if not all(isinstance(c, int | float) and not isinstance(c, bool) for c in pos):
            raise fail(f"position {k}: coordinates must be numbers")
        if not all(math.isfinite(c) for c in pos):
            raise fail(f"position {k}: coordinates must be finite")
        out[k] = pos[:2]
    return out


def _points_of(path: Path, i: int, geom: Any) -> NDArray[np.float64] | None:
    if not isinstance(geom, Mapping):
        return None
    kind = geom.get("type")
    if kind == "Point":
        return _positions(path, _where(i, "geometry"), geom.get("coordinates"), 0)
    if kind == "MultiPoint":
        return _positions(path, _where(i, "geometry"), geom.get("coordinates"), 1)
    return None


def _spec(path: Path, i: int, value: Any) -> GridSpec | None:
    if value is None:
        return None
    where = f"{path}: {_where(i, 'properties.spec')}"
    if not isinstance(value, Mapping):
        raise FormatError(f"{where}: expected an object")
    with reading(where):
        origin, res, shape = value["origin_m"], value["resolution_m"], value["shape"]
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in shape):
            raise ValueError(f"shape must be two integers, got {shape!r}")
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in [*origin, res]):
            raise ValueError("origin_m and resolution_m must be numbers")
        if len(origin) != 2 or len(shape) != 2:
            raise ValueError("origin_m and shape need two values each")
        return GridSpec(origin=(origin[0], origin[1]), resolution=res, shape=(shape[0], shape[1]))


def read_map(path: Path) -> Map:
    """Map points and landmarks of a GeoJSON file (see the module docstring)."""
    text = read_text(path)
    try:
        doc = from_json(text)
    except json.JSONDecodeError as exc:
        raise FormatError(f"{path}:{exc.lineno}: invalid JSON: {exc.msg}") from None
    except ValueError as exc:
        raise FormatError(f"{path}: invalid JSON: {exc}") from None
    if isinstance(doc, Mapping) and doc.get("type") == "Feature":
        features: Any = [doc]
    elif isinstance(doc, Mapping) and doc.get("type") == "FeatureCollection":
        features = doc.get("features")
        if not isinstance(features, list):
            raise FormatError(f"{path}: FeatureCollection.features must be a list")
    else:
        found = doc.get("type") if isinstance(doc, Mapping) else type(doc).__name__
        raise FormatError(f"{path}: expected a GeoJSON FeatureCollection or Feature, got {found!r}")
    tagged: list[NDArray[np.float64]] = []
    untagged: list[NDArray[np.float64]] = []
    lm_xy, lm_cov, lm_hits = [], [], []
    provenance = Provenance(method="geojson")
    spec = None
    for i, feat in enumerate(features):
        if not isinstance(feat, Mapping) or feat.get("type") != "Feature":
            raise FormatError(f"{path}: {_where(i)}: expected a Feature object")
        props = feat.get("properties") or {}
        if not isinstance(props, Mapping):
            raise FormatError(f"{path}: {_where(i, 'properties')}: expected an object or null")
        kind = props.get("kind")
        pts = _points_of(path, i, feat.get("geometry"))
        if kind == "landmark":
            if pts is None or pts.shape[0] != 1:
                raise FormatError(f"{path}: {_where(i, 'geometry')}: a landmark must be a Point")
            cov = props.get("cov_m2", [[0.0, 0.0], [0.0, 0.0]])
            hits = props.get("hits", 0)
            with reading(f"{path}: {_where(i, 'properties')}"):
                c = np.array(cov, dtype=np.float64)
                if c.shape != (2, 2) or not np.all(np.isfinite(c)):
                    raise ValueError(f"cov_m2 must be a finite 2 x 2 matrix, got {cov!r}")
                if not isinstance(hits, int) or isinstance(hits, bool):
                    raise ValueError(f"hits must be an integer, got {hits!r}")
            lm_xy.append(pts[0])
            lm_cov.append(c)
            lm_hits.append(hits)
        elif kind == "map_points":
            if pts is None:
                raise FormatError(
                    f"{path}: {_where(i, 'geometry')}: map points must be a MultiPoint or Point"
                )
            tagged.append(pts)
            method, params = props.get("method", "geojson"), props.get("params", {})
            version = props.get("version", __version__)
            if not isinstance(method, str) or not isinstance(params, Mapping):
                raise FormatError(f"{path}: {_where(i, 'properties')}: bad method or params")
            if not isinstance(version, str):
                raise FormatError(f"{path}: {_where(i, 'properties.version')}: expected a string")
            provenance = Provenance(method=method, params=dict(params), version=version)
            spec = _spec(path, i, props.get("spec")) or spec
        elif pts is not None and kind is None:
            untagged.append(pts)
    chosen = tagged or untagged
    if not chosen and not lm_xy:
        raise FormatError(f"{path}: no map points or landmarks (Point/MultiPoint features) found")
    coords = np.concatenate(chosen) if chosen else np.zeros((0, 2))
    landmarks = None
    if lm_xy:
        landmarks = Landmarks(xy=np.array(lm_xy), cov=np.array(lm_cov), hits=np.array(lm_hits))
    return Map(provenance=provenance, coords=coords, spec=spec, landmarks=landmarks)


# ============================================================================ the format
class GeoJSONFormat:
    """GeoJSON: arcs (LineStrings), map points, landmarks with covariance, the truth."""

    name = "geojson"
    suffixes = (".geojson", ".geo.json")
    kinds = ("run", "readings", "arcs", "map")
    description = "GeoJSON arcs, map points, landmarks and truth in local metres"

    def __init__(self, *, max_gap: float = 0.01) -> None:
        self.max_gap = max_gap

    def write(self, obj: Any, path: str | Path) -> None:
        """Write ``obj`` as a FeatureCollection (atomically).

        Raises
        ------
        FormatError
            If ``obj`` is not a Run, Readings, ArcSet or Map.
        """
        p = Path(path)
        kind = kind_to_write(obj, p)
        feats: list[dict[str, Any]] = []
        if kind == "map":
            feats = _map_features(obj)
        elif kind == "arcs":
            feats = arc_features(obj, max_gap=self.max_gap)
        elif kind == "readings":
            feats = _readings_features(obj, self.max_gap)
        else:
            run: Run = obj
            for geom, gkind in ((run.truth, "truth"), (run.environment, "environment")):
                if geom is not None:
                    feats.append(_geometry_feature(geom, gkind, run.name))
            feats += _readings_features(run.readings, self.max_gap)
        doc = {
            "type": "FeatureCollection",
            "sonarmap": {"version": __version__, "object": kind, **_COMMON},
            "features": feats,
        }
        try:
            text = json.dumps(to_json(doc, "document"), allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise FormatError(f"{p}: cannot write {exc}") from None
        with atomic_output(p) as tmp:
            tmp.write_text(text + "\n", encoding="utf-8")

    def read(self, path: str | Path) -> Map:
        """Read the map points and landmarks of a GeoJSON file as a Map.

        Raises
        ------
        FormatError
            ``path:line: ...`` for invalid JSON, ``path: features[i]...: ...``
            for a bad feature.
        """
        p = Path(path)
        with reading(p):
            return read_map(p)


@hookimpl
def sonarmap_register_formats(formats: Any) -> None:
    """Register the geojson format."""
    formats.add(GeoJSONFormat())
