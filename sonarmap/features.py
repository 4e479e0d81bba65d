"""Stage 3b of the pipeline: geometric features — walls, corners, edges and cylinders.

A :class:`FeatureSet` is what a feature extractor returns (see
:mod:`sonarmap.extractors`): line **segments** in normal form, **points** with a
subtype and **circles**, each with its covariance, its support (the readings or
map points it was estimated from) and the :class:`FeatureProvenance` of the set.
The paper (Barshan 2007, section 1) contrasts such feature-based maps with grids;
this module holds the value object, its exchange formats (GeoJSON, CSV, native
``.npz``) and its scoring against a run's environment (:func:`evaluate_features`).

Conventions
-----------
A line is ``{x : x . n(alpha) = rho}`` with ``n(alpha) = (cos alpha, sin alpha)``,
``alpha`` in (-pi, pi] and ``rho >= 0`` (when ``rho`` is 0 the normal points
either way). A segment is the part of its line between two endpoints ``a`` and
``b``; its covariance is that of ``(alpha, rho)`` (rad², rad·m, m²). Point
subtypes follow the physics of sonar reflectors: ``edge`` is a convex vertex or
a post (it diffracts), ``corner`` a concave vertex (a two-bounce retro-reflector),
``unknown`` when the extractor cannot tell. A point's covariance is that of its
position (m²); a circle's that of ``(cx, cy, radius)``. Lengths in metres, angles
in radians.
"""

from __future__ import annotations

import csv
import io as _io
import itertools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry.base import BaseGeometry

from sonarmap._arrays import frozen
from sonarmap._version import __version__
from sonarmap.errors import FormatError, SonarmapError
from sonarmap.maps import Landmarks

__all__ = [
    "POINT_SUBTYPES",
    "Circles",
    "EnvironmentFeatures",
    "FeatureProvenance",
    "FeatureScores",
    "FeatureSet",
    "KindScores",
    "MatchRule",
    "Points",
    "Segments",
    "environment_features",
    "evaluate_features",
    "features_from_geojson",
    "features_to_geojson",
    "line_of",
    "ray_error",
    "read_features",
    "write_features",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Point subtypes, in the order of their integer codes.
POINT_SUBTYPES: tuple[str, ...] = ("unknown", "edge", "corner")
Subtype = Literal["unknown", "edge", "corner"]


def line_of(a: ArrayLike, b: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Normal form ``(alpha, rho)`` of the lines through ``a`` and ``b`` (shape (S, 2) each).

    Examples
    --------
    >>> alpha, rho = line_of([[0.0, 1.0]], [[2.0, 1.0]])
    >>> float(np.degrees(alpha[0])), float(rho[0])
    (90.0, 1.0)
    """
    pa = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    pb = np.asarray(b, dtype=np.float64).reshape(-1, 2)
    d = pb - pa
    n = np.column_stack([-d[:, 1], d[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    rho = np.einsum("ij,ij->i", pa, n)
    n = np.where((rho < 0)[:, None], -n, n)
    return np.arctan2(n[:, 1], n[:, 0]), np.abs(rho)


def _support(value: Sequence[ArrayLike] | None, n: int, owner: str) -> tuple[IntArray, ...]:
    if value is None:
        return tuple(frozen(np.zeros(0, dtype=np.int64)) for _ in range(n))
    out = tuple(frozen(np.asarray(s, dtype=np.int64).reshape(-1)) for s in value)
    if len(out) != n:
        raise ValueError(f"{owner}.support has {len(out)} entries for {n} features")
    return out


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Segments:
    """Line segments in normal form.

    Attributes
    ----------
    a, b : numpy.ndarray, shape (S, 2)
        Endpoints, in metres (``a`` to ``b`` runs in the line's direction ``(-sin α, cos α)``).
    alpha, rho : numpy.ndarray, shape (S,)
        Normal angle (radians, (-pi, pi]) and distance (metres, >= 0) of the line.
    cov : numpy.ndarray, shape (S, 2, 2)
        Covariance of ``(alpha, rho)``.
    support : tuple of numpy.ndarray of int64
        Per segment, the readings (or map points) it was estimated from.
    """

    a: FloatArray
    b: FloatArray
    alpha: FloatArray
    rho: FloatArray
    cov: FloatArray
    support: tuple[IntArray, ...] = ()

    def __post_init__(self) -> None:
        a = frozen(self.a, dtype=np.float64, reshape=(-1, 2))
        n = a.shape[0]
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", frozen(self.b, dtype=np.float64, reshape=(n, 2)))
        for name in ("alpha", "rho"):
            object.__setattr__(self, name, frozen(getattr(self, name), dtype=np.float64, reshape=n))
        object.__setattr__(self, "cov", frozen(self.cov, dtype=np.float64, reshape=(n, 2, 2)))
        object.__setattr__(self, "support", _support(self.support or None, n, "Segments"))

    @classmethod
    def empty(cls) -> Segments:
        """No segments."""
        z = np.zeros((0, 2))
        return cls(a=z, b=z, alpha=np.zeros(0), rho=np.zeros(0), cov=np.zeros((0, 2, 2)))

    @classmethod
    def from_endpoints(
        cls, a: ArrayLike, b: ArrayLike, *, cov: ArrayLike | None = None, support: Any = None
    ) -> Segments:
        """Segments between ``a`` and ``b``; their lines from :func:`line_of`; zero covariance
        where ``cov`` is omitted."""
        pa = np.asarray(a, dtype=np.float64).reshape(-1, 2)
        alpha, rho = line_of(pa, b)
        c = np.zeros((pa.shape[0], 2, 2)) if cov is None else np.asarray(cov, dtype=np.float64)
        sup = tuple(np.asarray(x, dtype=np.int64) for x in support) if support else ()
        pb = np.asarray(b, dtype=np.float64)
        return cls(a=pa, b=pb, alpha=alpha, rho=rho, cov=c, support=sup)

    def __len__(self) -> int:
        return int(self.a.shape[0])

    @property
    def length(self) -> FloatArray:
        """Segment lengths, in metres."""
        return np.asarray(np.linalg.norm(self.b - self.a, axis=1), dtype=np.float64)

    def geometry(self) -> NDArray[np.object_]:
        """shapely ``LineString`` of each segment."""
        return np.asarray(shapely.linestrings(np.stack([self.a, self.b], axis=1)), dtype=object)


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Points:
    """Point features (edges, corners, posts).

    Attributes
    ----------
    xy : numpy.ndarray, shape (P, 2)
        Positions, in metres.
    subtype : numpy.ndarray of int8, shape (P,)
        Index into :data:`POINT_SUBTYPES` (0 unknown, 1 edge, 2 corner).
    cov : numpy.ndarray, shape (P, 2, 2)
        Position covariances, in square metres.
    support : tuple of numpy.ndarray of int64
        Per point, the readings (or map points) it was estimated from.
    """

    xy: FloatArray
    subtype: NDArray[np.int8]
    cov: FloatArray
    support: tuple[IntArray, ...] = ()

    def __post_init__(self) -> None:
        xy = frozen(self.xy, dtype=np.float64, reshape=(-1, 2))
        n = xy.shape[0]
        sub = np.asarray(self.subtype)
        if sub.dtype.kind in "US":
            bad = [str(s) for s in sub.reshape(-1).tolist() if str(s) not in POINT_SUBTYPES]
            if bad:
                raise ValueError(f"point subtype {bad[0]!r} is not one of {list(POINT_SUBTYPES)}")
            sub = np.asarray([POINT_SUBTYPES.index(str(s)) for s in sub.reshape(-1).tolist()])
        sub = np.asarray(sub, dtype=np.int8).reshape(n)
        if np.any((sub < 0) | (sub >= len(POINT_SUBTYPES))):
            raise ValueError("point subtype codes must be 0 (unknown), 1 (edge) or 2 (corner)")
        object.__setattr__(self, "xy", xy)
        object.__setattr__(self, "subtype", frozen(sub))
        object.__setattr__(self, "cov", frozen(self.cov, dtype=np.float64, reshape=(n, 2, 2)))
        object.__setattr__(self, "support", _support(self.support or None, n, "Points"))

    @classmethod
    def empty(cls) -> Points:
        """No points."""
        return cls(xy=np.zeros((0, 2)), subtype=np.zeros(0, np.int8), cov=np.zeros((0, 2, 2)))

    @classmethod
    def from_landmarks(cls, landmarks: Landmarks, *, subtype: Subtype = "edge") -> Points:
        """Point features from tracked landmarks (e.g. TBF's edges, :mod:`sonarmap.track`).

        The support of each point is empty (a landmark keeps only its hit count).
        """
        n = len(landmarks)
        return cls(
            xy=landmarks.xy,
            subtype=np.full(n, POINT_SUBTYPES.index(subtype), dtype=np.int8),
            cov=landmarks.cov,
        )

    def __len__(self) -> int:
        return int(self.xy.shape[0])

    def subtypes(self) -> list[str]:
        """Subtype names, one per point."""
        return [POINT_SUBTYPES[int(s)] for s in self.subtype]

    def geometry(self) -> NDArray[np.object_]:
        """shapely ``Point`` of each point."""
        return np.asarray(shapely.points(self.xy), dtype=object)


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Circles:
    """Circular features (cylinders).

    Attributes
    ----------
    center : numpy.ndarray, shape (C, 2)
        Centres, in metres.
    radius : numpy.ndarray, shape (C,)
        Radii, in metres (> 0).
    cov : numpy.ndarray, shape (C, 3, 3)
        Covariance of ``(cx, cy, radius)``.
    support : tuple of numpy.ndarray of int64
        Per circle, the readings (or map points) it was estimated from.
    """

    center: FloatArray
    radius: FloatArray
    cov: FloatArray
    support: tuple[IntArray, ...] = ()

    def __post_init__(self) -> None:
        c = frozen(self.center, dtype=np.float64, reshape=(-1, 2))
        n = c.shape[0]
        r = frozen(self.radius, dtype=np.float64, reshape=n)
        if np.any(~(r > 0)):
            raise ValueError("circle radii must be positive")
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "radius", r)
        object.__setattr__(self, "cov", frozen(self.cov, dtype=np.float64, reshape=(n, 3, 3)))
        object.__setattr__(self, "support", _support(self.support or None, n, "Circles"))

    @classmethod
    def empty(cls) -> Circles:
        """No circles."""
        return cls(center=np.zeros((0, 2)), radius=np.zeros(0), cov=np.zeros((0, 3, 3)))

    def __len__(self) -> int:
        return int(self.center.shape[0])

    def geometry(self, *, quad_segs: int = 16) -> NDArray[np.object_]:
        """shapely outline (``LineString`` ring) of each circle."""
        rings = [
            shapely.LineString(shapely.Point(x, y).buffer(r, quad_segs=quad_segs).exterior.coords)
            for (x, y), r in zip(self.center.tolist(), self.radius.tolist())
        ]
        return np.asarray(rings, dtype=object).reshape(len(self))


@dataclass(frozen=True, slots=True, kw_only=True)
class FeatureProvenance:
    """How a feature set was made.

    Attributes
    ----------
    extractor : str
        Registered extractor name.
    params : dict
        Its parameters, JSON-compatible (radians, metres).
    source : str
        What it ran on: ``"run"``, ``"arcs"`` or ``"map:METHOD"``.
    support : {'readings', 'points', 'none'}
        What the features' support indices index: the run's readings, the
        source map's :meth:`~sonarmap.Map.points`, or nothing.
    version : str
        sonarmap version.
    """

    extractor: str
    params: Mapping[str, Any] = field(default_factory=dict)
    source: str = "arcs"
    support: Literal["readings", "points", "none"] = "readings"
    version: str = __version__


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class FeatureSet:
    """Segments, points and circles extracted from one source.

    Examples
    --------
    >>> fs = FeatureSet(
    ...     provenance=FeatureProvenance(extractor="by-hand"),
    ...     segments=Segments.from_endpoints([[0, 0]], [[2, 0]]),
    ...     points=Points(xy=[[2, 0]], subtype=["corner"], cov=np.eye(2)[None] * 1e-4),
    ... )
    >>> len(fs), fs.counts()
    (2, {'segment': 1, 'point': 1, 'circle': 0})
    """

    provenance: FeatureProvenance
    segments: Segments = field(default_factory=Segments.empty)
    points: Points = field(default_factory=Points.empty)
    circles: Circles = field(default_factory=Circles.empty)

    def __len__(self) -> int:
        return len(self.segments) + len(self.points) + len(self.circles)

    def counts(self) -> dict[str, int]:
        """Number of features of each kind."""
        return {
            "segment": len(self.segments),
            "point": len(self.points),
            "circle": len(self.circles),
        }

    def geometry(self) -> BaseGeometry:
        """Every feature as one shapely ``GeometryCollection``."""
        parts = [
            *self.segments.geometry().tolist(),
            *self.points.geometry().tolist(),
            *self.circles.geometry().tolist(),
        ]
        return shapely.GeometryCollection(parts)


# ---------------------------------------------------------------------------- exchange
def _num(v: float) -> float:
    if not math.isfinite(v):
        raise FormatError(f"cannot write a non-finite number ({v!r}) to GeoJSON")
    return float(v)


def features_to_geojson(fs: FeatureSet) -> dict[str, Any]:
    """The feature set as a GeoJSON ``FeatureCollection`` (RFC 7946 structure).

    Segments are ``LineString`` features, points and circles ``Point`` features
    (a circle at its centre with ``radius_m``). Every feature's properties carry
    ``kind`` (``segment``/``point``/``circle``), ``extractor``, ``support`` (a
    list of indices) and ``covariance`` (nested lists: 2 x 2 of ``(alpha, rho)``,
    2 x 2 of the position, 3 x 3 of ``(cx, cy, radius)``); segments also
    ``alpha_rad`` and ``rho_m``, points ``subtype``, circles ``radius_m``.
    Coordinates are sonarmap's local metres (see :mod:`sonarmap_formats.geojson`
    for the same caveat); the frame and the provenance are in the foreign
    top-level member ``sonarmap``.
    """
    p = fs.provenance
    common = {"extractor": p.extractor, "frame": "sonarmap-local", "units": "m"}
    feats: list[dict[str, Any]] = []
    s = fs.segments
    for k in range(len(s)):
        feats.append(
            {
                "type": "Feature",
                "geometry": {
                    "type": "LineString",
                    "coordinates": [[_num(v) for v in s.a[k]], [_num(v) for v in s.b[k]]],
                },
                "properties": {
                    "kind": "segment",
                    **common,
                    "alpha_rad": _num(s.alpha[k]),
                    "rho_m": _num(s.rho[k]),
                    "covariance": [[_num(v) for v in row] for row in s.cov[k]],
                    "support": s.support[k].tolist(),
                },
            }
        )
    pt = fs.points
    for k in range(len(pt)):
        feats.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [_num(v) for v in pt.xy[k]]},
                "properties": {
                    "kind": "point",
                    **common,
                    "subtype": POINT_SUBTYPES[int(pt.subtype[k])],
                    "covariance": [[_num(v) for v in row] for row in pt.cov[k]],
                    "support": pt.support[k].tolist(),
                },
            }
        )
    c = fs.circles
    for k in range(len(c)):
        feats.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [_num(v) for v in c.center[k]]},
                "properties": {
                    "kind": "circle",
                    **common,
                    "radius_m": _num(c.radius[k]),
                    "covariance": [[_num(v) for v in row] for row in c.cov[k]],
                    "support": c.support[k].tolist(),
                },
            }
        )
    return {
        "type": "FeatureCollection",
        "features": feats,
        "sonarmap": {
            "kind": "features",
            "frame": "sonarmap-local",
            "units": "m",
            "extractor": p.extractor,
            "params": dict(p.params),
            "source": p.source,
            "support": p.support,
            "version": p.version,
        },
    }


def features_from_geojson(doc: Mapping[str, Any], *, where: str = "GeoJSON") -> FeatureSet:
    """A feature set from :func:`features_to_geojson`'s output.

    Raises
    ------
    FormatError
        Naming the feature and key that is missing or malformed.
    """
    if not isinstance(doc, Mapping) or doc.get("type") != "FeatureCollection":
        raise FormatError(f"{where}: not a GeoJSON FeatureCollection")
    feats = doc.get("features")
    if not isinstance(feats, list):
        raise FormatError(f"{where}: 'features' must be a list")
    meta = doc.get("sonarmap") if isinstance(doc.get("sonarmap"), Mapping) else {}
    assert isinstance(meta, Mapping)
    seg: dict[str, list[Any]] = {"a": [], "b": [], "alpha": [], "rho": [], "cov": [], "sup": []}
    pts: dict[str, list[Any]] = {"xy": [], "sub": [], "cov": [], "sup": []}
    cir: dict[str, list[Any]] = {"c": [], "r": [], "cov": [], "sup": []}
    extractor = meta.get("extractor")
    for i, f in enumerate(feats):
        at = f"{where}: features[{i}]"
        try:
            props = f["properties"]
            kind = props["kind"]
            coords = np.asarray(f["geometry"]["coordinates"], dtype=np.float64)
            cov = np.asarray(props["covariance"], dtype=np.float64)
            sup = np.asarray(props.get("support", []), dtype=np.int64)
            extractor = extractor or props.get("extractor")
            if kind == "segment":
                seg["a"].append(coords[0])
                seg["b"].append(coords[-1])
                if "alpha_rad" in props:
                    seg["alpha"].append(float(props["alpha_rad"]))
                    seg["rho"].append(float(props["rho_m"]))
                else:
                    al, rh = line_of(coords[0], coords[-1])
                    seg["alpha"].append(float(al[0]))
                    seg["rho"].append(float(rh[0]))
                seg["cov"].append(cov.reshape(2, 2))
                seg["sup"].append(sup)
            elif kind == "point":
                pts["xy"].append(coords.reshape(2))
                sub = props.get("subtype", "unknown")
                if sub not in POINT_SUBTYPES:
                    raise FormatError(f"{at}: subtype {sub!r} is not one of {list(POINT_SUBTYPES)}")
                pts["sub"].append(POINT_SUBTYPES.index(sub))
                pts["cov"].append(cov.reshape(2, 2))
                pts["sup"].append(sup)
            elif kind == "circle":
                cir["c"].append(coords.reshape(2))
                cir["r"].append(float(props["radius_m"]))
                cir["cov"].append(cov.reshape(3, 3))
                cir["sup"].append(sup)
            else:
                raise FormatError(f"{at}: kind {kind!r} is not segment, point or circle")
        except FormatError:
            raise
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise FormatError(f"{at}: malformed ({type(exc).__name__}: {exc})") from None
    segments = (
        Segments(
            a=np.array(seg["a"]),
            b=np.array(seg["b"]),
            alpha=np.array(seg["alpha"]),
            rho=np.array(seg["rho"]),
            cov=np.array(seg["cov"]),
            support=tuple(seg["sup"]),
        )
        if seg["a"]
        else Segments.empty()
    )
    points = (
        Points(
            xy=np.array(pts["xy"]),
            subtype=np.array(pts["sub"]),
            cov=np.array(pts["cov"]),
            support=tuple(pts["sup"]),
        )
        if pts["xy"]
        else Points.empty()
    )
    try:
        circles = (
            Circles(
                center=np.array(cir["c"]),
                radius=np.array(cir["r"]),
                cov=np.array(cir["cov"]),
                support=tuple(cir["sup"]),
            )
            if cir["c"]
            else Circles.empty()
        )
    except ValueError as exc:
        raise FormatError(f"{where}: {exc}") from None
    support = meta.get("support", "readings")
    prov = FeatureProvenance(
        extractor=str(extractor or "unknown"),
        params=dict(meta.get("params", {})),
        source=str(meta.get("source", "arcs")),
        support=support if support in ("readings", "points", "none") else "none",
        version=str(meta.get("version", __version__)),
    )
    return FeatureSet(provenance=prov, segments=segments, points=points, circles=circles)


_CSV_FIELDS = (
    "kind",
    "subtype",
    "x0_m",
    "y0_m",
    "x1_m",
    "y1_m",
    "alpha_rad",
    "rho_m",
    "radius_m",
    "covariance",
    "support",
    "extractor",
)


def _csv_text(fs: FeatureSet) -> str:
    buf = _io.StringIO()
    w = csv.DictWriter(buf, fieldnames=_CSV_FIELDS, lineterminator="\n")
    w.writeheader()
    for feat in features_to_geojson(fs)["features"]:
        props, coords = feat["properties"], feat["geometry"]["coordinates"]
        first = coords[0] if props["kind"] == "segment" else coords
        last = coords[-1] if props["kind"] == "segment" else ["", ""]
        w.writerow(
            {
                "kind": props["kind"],
                "subtype": props.get("subtype", ""),
                "x0_m": repr(first[0]),
                "y0_m": repr(first[1]),
                "x1_m": last[0] if last[0] == "" else repr(last[0]),
                "y1_m": last[1] if last[1] == "" else repr(last[1]),
                "alpha_rad": props.get("alpha_rad", ""),
                "rho_m": props.get("rho_m", ""),
                "radius_m": props.get("radius_m", ""),
                "covariance": json.dumps(props["covariance"]),
                "support": " ".join(str(v) for v in props["support"]),
                "extractor": props["extractor"],
            }
        )
    return buf.getvalue()


def _native_arrays(fs: FeatureSet) -> dict[str, Any]:
    def packed(support: tuple[IntArray, ...]) -> tuple[IntArray, IntArray]:
        sizes = np.asarray([len(s) for s in support], dtype=np.int64)
        flat = np.concatenate(support) if support else np.zeros(0, dtype=np.int64)
        return np.asarray(flat, dtype=np.int64), np.concatenate([[0], np.cumsum(sizes)])

    out: dict[str, Any] = {}
    s, p, c = fs.segments, fs.points, fs.circles
    out.update(seg_a=s.a, seg_b=s.b, seg_alpha=s.alpha, seg_rho=s.rho, seg_cov=s.cov)
    out.update(pt_xy=p.xy, pt_subtype=p.subtype, pt_cov=p.cov)
    out.update(cir_center=c.center, cir_radius=c.radius, cir_cov=c.cov)
    for key, sup in (("seg", s.support), ("pt", p.support), ("cir", c.support)):
        out[f"{key}_support"], out[f"{key}_support_offsets"] = packed(sup)
    prov = fs.provenance
    meta = {
        "kind": "features",
        "extractor": prov.extractor,
        "params": dict(prov.params),
        "source": prov.source,
        "support": prov.support,
        "version": prov.version,
    }
    out["meta"] = np.asarray(json.dumps(meta))
    return out


def _from_native(path: Path) -> FeatureSet:
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
        meta = json.loads(str(d["meta"]))
        if meta.get("kind") != "features":
            raise FormatError(f"{path}: not a sonarmap feature file")

        def unpack(key: str) -> list[IntArray]:
            flat, off = d[f"{key}_support"], d[f"{key}_support_offsets"]
            return [flat[off[k] : off[k + 1]] for k in range(len(off) - 1)]

        fs = FeatureSet(
            provenance=FeatureProvenance(
                extractor=meta["extractor"],
                params=meta["params"],
                source=meta["source"],
                support=meta["support"],
                version=meta["version"],
            ),
            segments=Segments(
                a=d["seg_a"],
                b=d["seg_b"],
                alpha=d["seg_alpha"],
                rho=d["seg_rho"],
                cov=d["seg_cov"],
                support=tuple(unpack("seg")),
            ),
            points=Points(
                xy=d["pt_xy"], subtype=d["pt_subtype"], cov=d["pt_cov"], support=tuple(unpack("pt"))
            ),
            circles=Circles(
                center=d["cir_center"],
                radius=d["cir_radius"],
                cov=d["cir_cov"],
                support=tuple(unpack("cir")),
            ),
        )
    except FormatError:
        raise
    except (OSError, KeyError, ValueError, json.JSONDecodeError) as exc:
        raise FormatError(f"{path}: not a readable feature file ({exc})") from None
    return fs


def _kind_of_path(path: Path) -> str:
    name = path.name.lower()
    if name.endswith((".geojson", ".json")):
        return "geojson"
    if name.endswith(".csv"):
        return "csv"
    if name.endswith(".npz"):
        return "native"
    raise FormatError(f"{path}: unknown feature file suffix; use .geojson, .csv or .features.npz")


def write_features(fs: FeatureSet, path: str | Path) -> None:
    """Write ``fs`` to ``path``: GeoJSON (``.geojson``/``.json``), CSV (``.csv``) or the
    native ``.npz`` (``.features.npz``), chosen by suffix.

    The file is written to a temporary name and renamed, so a failure leaves no
    partial output.

    Raises
    ------
    FormatError
        For an unknown suffix (before anything is written).
    """
    from sonarmap.io import atomic_output

    p = Path(path)
    kind = _kind_of_path(p)
    if kind == "native":
        arrays = _native_arrays(fs)
        with atomic_output(p) as tmp, open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)
        return
    text = (
        json.dumps(features_to_geojson(fs), indent=1, allow_nan=False)
        if kind == "geojson"
        else _csv_text(fs)
    )
    with atomic_output(p) as tmp:
        Path(tmp).write_text(text, encoding="utf-8")


def read_features(path: str | Path) -> FeatureSet:
    """Read a feature file written by :func:`write_features` (GeoJSON or native).

    Raises
    ------
    FormatError
        If the file is missing, of another kind, or malformed.
    """
    p = Path(path)
    kind = _kind_of_path(p)
    if not p.exists():
        raise FormatError(f"{p}: no such file")
    if kind == "native":
        return _from_native(p)
    if kind == "csv":
        raise FormatError(f"{p}: CSV feature files are write-only; use GeoJSON or .features.npz")
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FormatError(f"{p}: not JSON ({exc})") from None
    return features_from_geojson(doc, where=str(p))


# ---------------------------------------------------------------------------- truth
@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class EnvironmentFeatures:
    """The features of an environment, as :func:`environment_features` derives them.

    Attributes
    ----------
    features : FeatureSet
        Segments (the seen part of each wall), points (``corner`` at concave,
        ``edge`` at convex vertices and free ends), circles (cylinders); zero covariances.
    seen_length : numpy.ndarray, shape (S,)
        Length of each segment, in metres (the part the reference saw).
    """

    features: FeatureSet
    seen_length: FloatArray


def _circle_of_ring(xy: FloatArray, *, min_vertices: int, rtol: float) -> tuple[float, ...] | None:
    """``(cx, cy, r)`` if the closed ring ``xy`` is a regular polygon approximating a circle."""
    pts = xy[:-1]
    if len(pts) < min_vertices:
        return None
    c = pts.mean(axis=0)
    d = np.linalg.norm(pts - c, axis=1)
    r = float(d.mean())
    if r <= 0 or np.ptp(d) > rtol * r:
        return None
    # the chord-polygon's mean vertex radius is the circle's radius (vertices lie on it)
    return (float(c[0]), float(c[1]), r)


def environment_features(
    environment: BaseGeometry,
    *,
    observers: ArrayLike,
    truth: BaseGeometry | None = None,
    smooth_turn: float = math.radians(10.0),
    seen_tol: float = 0.01,
    circle_min_vertices: int = 16,
) -> EnvironmentFeatures:
    """Walls, corners, edges and cylinders of an environment.

    Parameters
    ----------
    environment : shapely geometry
        Line strings and polygons (their rings); closed rings of at least
        ``circle_min_vertices`` vertices equidistant from their centroid (to
        0.1 %) are cylinders (as :meth:`sonarmap.sim.Environment.geometry` draws them).
    observers : array_like, shape (K, 2)
        Where the sensors were (e.g. the robot's path), in metres. A vertex's
        free side is the side of the nearest observer with a clear line of
        sight; a vertex no observer sees gives no feature.
    truth : shapely geometry, optional
        What the reference saw. When given, each wall becomes the segment
        spanning the part of it within ``seen_tol`` of ``truth`` (walls it
        missed give nothing), and vertices and cylinders count only within
        ``seen_tol`` of it.
    smooth_turn : float
        Consecutive pieces turning by less than this (radians) meet at a smooth
        vertex, which is no feature. A chain of pieces between sharp vertices is
        one wall when it is straight (no vertex more than ``seen_tol`` off its
        chord); otherwise it is a curved surface, which has no feature kind
        and gives nothing.
    seen_tol : float
        Distance from ``truth`` that counts as seen, in metres.

    Returns
    -------
    EnvironmentFeatures

    Notes
    -----
    A vertex joining two walls is *concave* (a ``corner``) when its free side
    is the inside of the angle smaller than 180 degrees, *convex* (an ``edge``)
    otherwise; the free end of a line string is an ``edge`` (a diffracting
    point, e.g. a door jamb).
    """
    obs = np.asarray(observers, dtype=np.float64).reshape(-1, 2)
    lines: list[FloatArray] = []
    circles: list[tuple[float, ...]] = []

    def collect(g: BaseGeometry) -> None:
        if g.is_empty:
            return
        t = g.geom_type
        if t in ("LineString", "LinearRing"):
            xy = np.asarray(g.coords, dtype=np.float64)[:, :2]
            closed = len(xy) > 3 and np.allclose(xy[0], xy[-1])
            circ = (
                _circle_of_ring(xy, min_vertices=circle_min_vertices, rtol=1e-3) if closed else None
            )
            if circ is not None:
                circles.append(circ)
            else:
                lines.append(xy)
        elif t == "Polygon":
            for ring in (g.exterior, *g.interiors):
                collect(shapely.LineString(ring.coords))
        elif t in ("MultiLineString", "MultiPolygon", "GeometryCollection"):
            for part in g.geoms:
                collect(part)
        else:
            raise SonarmapError(f"environment holds a {t}; features need lines or polygons")

    collect(environment)
    seg_a: list[FloatArray] = []
    seg_b: list[FloatArray] = []
    vertices: list[tuple[FloatArray, FloatArray | None, FloatArray | None]] = []
    for xy in lines:
        keep = np.ones(len(xy), dtype=bool)
        keep[1:] = np.linalg.norm(np.diff(xy, axis=0), axis=1) > 1e-9
        xy = xy[keep]
        closed = len(xy) > 3 and np.allclose(xy[0], xy[-1])
        pts = xy[:-1] if closed else xy
        n = len(pts)
        if n < 2:
            continue
        # vertices where the direction turns by at least smooth_turn split walls
        idx = np.arange(n)
        prev = pts[(idx - 1) % n]
        nxt = pts[(idx + 1) % n]
        d1, d2 = pts - prev, nxt - pts
        turn = np.abs(
            np.arctan2(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0], np.einsum("ij,ij->i", d1, d2))
        )
        sharp = turn >= smooth_turn
        if not closed:
            sharp[0] = sharp[-1] = True
        breaks = np.flatnonzero(sharp)
        if closed and breaks.size == 0:
            breaks = np.array([0])
        order = list(breaks) + ([breaks[0] + n] if closed else [])
        for s, e in itertools.pairwise(order):
            chain = pts[np.arange(s, e + 1) % n]
            d = chain[-1] - chain[0]
            off = np.abs(d[0] * (chain[:, 1] - chain[0, 1]) - d[1] * (chain[:, 0] - chain[0, 0]))
            if float(off.max()) > seen_tol * float(np.linalg.norm(d)):
                continue  # a curved surface (smooth vertices bending away): no wall
            seg_a.append(chain[0])
            seg_b.append(chain[-1])
        for k in breaks.tolist():
            vertices.append(
                (
                    pts[k],
                    None if (not closed and k == 0) else pts[(k - 1) % n],
                    None if (not closed and k == n - 1) else pts[(k + 1) % n],
                )
            )
    a = np.asarray(seg_a, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(seg_b, dtype=np.float64).reshape(-1, 2)
    # --- what the reference saw of each wall
    if truth is not None and len(a):
        tpts = _vertices_of(truth)
        d = b - a
        length = np.linalg.norm(d, axis=1)
        u = d / length[:, None]
        rel = tpts[None, :, :] - a[:, None, :]
        along = np.einsum("skd,sd->sk", rel, u)
        perp = np.abs(rel[..., 0] * u[:, None, 1] - rel[..., 1] * u[:, None, 0])
        on = (perp <= seen_tol) & (along >= -seen_tol) & (along <= length[:, None] + seen_tol)
        has = on.any(axis=1)
        lo = np.where(on, along, np.inf).min(axis=1)
        hi = np.where(on, along, -np.inf).max(axis=1)
        lo, hi = np.clip(lo, 0, length), np.clip(hi, 0, length)
        has &= hi - lo > seen_tol
        a, b = (a + u * lo[:, None])[has], (a + u * hi[:, None])[has]
    # --- classify vertices from the nearest observer that sees them
    world = shapely.MultiLineString([shapely.LineString(x) for x in lines]) if lines else None
    pxy: list[FloatArray] = []
    psub: list[int] = []
    for v, p, q in vertices:
        if truth is not None and truth.distance(shapely.Point(v)) > seen_tol:
            continue
        o = _visible_observer(v, obs, world)
        if o is None:
            continue
        if p is None or q is None:
            psub.append(POINT_SUBTYPES.index("edge"))
        else:
            psub.append(POINT_SUBTYPES.index("corner" if _inside_wedge(o, v, p, q) else "edge"))
        pxy.append(v)
    if truth is not None:
        circles = [
            c for c in circles if abs(truth.distance(shapely.Point(c[0], c[1])) - c[2]) <= seen_tol
        ]
    circ = np.asarray(circles, dtype=np.float64).reshape(-1, 3)
    fs = FeatureSet(
        provenance=FeatureProvenance(extractor="environment", source="run", support="none"),
        segments=Segments.from_endpoints(a, b) if len(a) else Segments.empty(),
        points=Points(
            xy=np.asarray(pxy).reshape(-1, 2),
            subtype=np.asarray(psub, dtype=np.int8),
            cov=np.zeros((len(pxy), 2, 2)),
        ),
        circles=Circles(center=circ[:, :2], radius=circ[:, 2], cov=np.zeros((len(circ), 3, 3))),
    )
    return EnvironmentFeatures(features=fs, seen_length=fs.segments.length)


def _vertices_of(geom: BaseGeometry) -> FloatArray:
    """Every vertex of ``geom`` (densely sampled truth), shape (K, 2)."""
    return np.asarray(shapely.get_coordinates(geom), dtype=np.float64).reshape(-1, 2)


def _visible_observer(
    v: FloatArray, obs: FloatArray, world: BaseGeometry | None, *, tries: int = 32
) -> FloatArray | None:
    if len(obs) == 0:
        return None
    d = np.linalg.norm(obs - v, axis=1)
    order = np.argsort(d)[:tries]
    cand = obs[order]
    if world is None:
        return np.asarray(cand[0], dtype=np.float64)
    # stop the sight line 1 mm short of the vertex so its own walls do not block it
    to = v + (cand - v) * (1e-3 / np.maximum(d[order], 1e-3))[:, None]
    sight = shapely.linestrings(np.stack([cand, to], axis=1))
    clear = ~shapely.intersects(sight, world)
    k = np.flatnonzero(clear)
    return None if k.size == 0 else np.asarray(cand[k[0]], dtype=np.float64)


def _inside_wedge(o: FloatArray, v: FloatArray, p: FloatArray, q: FloatArray) -> bool:
    """Is ``o`` inside the angle below 180 degrees at ``v`` between the rays to ``p`` and ``q``?"""
    e1, e2, w = p - v, q - v, o - v

    def cross(x: FloatArray, y: FloatArray) -> float:
        return float(x[0] * y[1] - x[1] * y[0])

    c12 = cross(e1, e2)
    if c12 == 0:
        return False
    s = 1.0 if c12 > 0 else -1.0
    return s * cross(e1, w) > 0 and s * cross(w, e2) > 0


# ---------------------------------------------------------------------------- scoring
@dataclass(frozen=True, slots=True, kw_only=True)
class MatchRule:
    """How detected features are matched to the environment's (see :func:`evaluate_features`).

    Attributes
    ----------
    angle : float, default 10 degrees
        Largest orientation difference of a matched segment, in radians.
    offset : float, default 0.10
        Largest distance of a matched segment's midpoint from the true line, in metres.
    overlap : float, default 0.5
        Smallest fraction of a detected segment's length that must project onto
        the true segment (extended by ``offset`` at each end).
    min_length : float, default 1.0
        True walls shorter than this (as seen) are not required for recall, in metres;
        detections matched to them are still correct.
    radius : float, default 0.10
        Largest distance between a matched point (or circle centre) and the true
        one, in metres.
    """

    angle: float = math.radians(10.0)
    offset: float = 0.10
    overlap: float = 0.5
    min_length: float = 1.0
    radius: float = 0.10


@dataclass(frozen=True, slots=True, kw_only=True)
class KindScores:
    """Scores of one feature kind.

    Attributes
    ----------
    kind : str
        ``segment``, ``point``, ``corner``, ``edge`` or ``circle``.
    n_true, n_found : int
        True features (required for recall) and detections of the kind.
    precision, recall : float
        Matched detections / detections; matched true features / true features
        (NaN when the denominator is 0).
    errors : dict
        Means over matches (NaN when none): ``orientation_deg``, ``offset_cm``,
        ``endpoint_cm`` (segments); ``position_cm`` (points, circles);
        ``radius_cm`` (circles); and the largest, ``orientation_deg_max``,
        ``offset_cm_max``, ``position_cm_max``, ``radius_cm_max``.
    nees : float
        Mean normalised estimation error squared of the matches (expected: the
        dimension, 2 or 3, for a consistent covariance); NaN when no match has
        an invertible covariance.
    """

    kind: str
    n_true: int
    n_found: int
    precision: float
    recall: float
    errors: Mapping[str, float]
    nees: float

    def to_json(self) -> dict[str, Any]:
        """JSON-compatible dict (NaN as ``None``)."""

        def num(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {
            "kind": self.kind,
            "n_true": self.n_true,
            "n_found": self.n_found,
            "precision": num(self.precision),
            "recall": num(self.recall),
            **{k: num(v) for k, v in self.errors.items()},
            "nees": num(self.nees),
        }


@dataclass(frozen=True, slots=True, kw_only=True)
class FeatureScores:
    """A feature set scored against an environment (:func:`evaluate_features`).

    Attributes
    ----------
    kinds : dict of str to KindScores
        ``segment``, ``point`` (any subtype), ``corner``, ``edge``, ``circle``.
    rule : MatchRule
    ray_error : dict
        :func:`ray_error` of the features (MAE and CDR along the DOI rays folded
        into one number), when the run has truth, a grid and DOI rays; else empty.
    """

    kinds: Mapping[str, KindScores]
    rule: MatchRule
    ray_error: Mapping[str, float] = field(default_factory=dict)

    def to_json(self) -> list[dict[str, Any]]:
        """One JSON row per kind."""
        return [k.to_json() for k in self.kinds.values()]


def _ratio(a: int, b: int) -> float:
    return a / b if b else math.nan


def _mean(x: Sequence[float] | FloatArray) -> float:
    arr = np.asarray(x, dtype=np.float64)
    arr = arr[np.isfinite(arr)]
    return float(arr.mean()) if arr.size else math.nan


def _max(x: Sequence[float] | FloatArray) -> float:
    arr = np.asarray(x, dtype=np.float64)
    arr = arr[np.isfinite(arr)]
    return float(arr.max()) if arr.size else math.nan


def _nees(err: FloatArray, cov: FloatArray) -> FloatArray:
    """``e^T P^-1 e`` per row; NaN where ``P`` is singular."""
    out = np.full(len(err), np.nan)
    for k in range(len(err)):  # one small solve per matched feature (tens)
        c = cov[k]
        if np.all(np.isfinite(c)) and np.linalg.cond(c) < 1e12 and np.trace(c) > 0:
            out[k] = float(err[k] @ np.linalg.solve(c, err[k]))
    return out


def _greedy(dist: FloatArray, limit: float) -> list[tuple[int, int]]:
    """One-to-one pairs (row, col) in increasing distance, each at most ``limit``."""
    if dist.size == 0:
        return []
    rows, cols = np.nonzero(dist <= limit)
    order = np.argsort(dist[rows, cols], kind="stable")
    used_r: set[int] = set()
    used_c: set[int] = set()
    pairs = []
    for r, c in zip(rows[order].tolist(), cols[order].tolist()):
        if r not in used_r and c not in used_c:
            pairs.append((r, c))
            used_r.add(r)
            used_c.add(c)
    return pairs


_SEGMENT_ERRORS = (
    "orientation_deg",
    "offset_cm",
    "endpoint_cm",
    "orientation_deg_max",
    "offset_cm_max",
)


def _score_segments(found: Segments, true: Segments, rule: MatchRule) -> KindScores:
    nf, nt = len(found), len(true)
    required = true.length >= rule.min_length
    if nf == 0 or nt == 0:
        return KindScores(
            kind="segment",
            n_true=int(required.sum()),
            n_found=nf,
            precision=_ratio(0, nf),
            recall=_ratio(0, int(required.sum())),
            errors=dict.fromkeys(_SEGMENT_ERRORS, math.nan),
            nees=math.nan,
        )
    # orientation difference of the lines (mod pi), midpoint offset, overlap fraction
    dang = (
        np.abs(np.angle(np.exp(2j * (found.alpha[:, None] - true.alpha[None, :])))) / 2.0
    )  # (F, T) in [0, pi/2]
    mid = (found.a + found.b) / 2
    n_true = np.column_stack([np.cos(true.alpha), np.sin(true.alpha)])
    off = np.abs(mid @ n_true.T - true.rho[None, :])
    u = np.column_stack([-n_true[:, 1], n_true[:, 0]])
    ta, tb = np.einsum("td,td->t", true.a, u), np.einsum("td,td->t", true.b, u)
    tlo, thi = np.minimum(ta, tb) - rule.offset, np.maximum(ta, tb) + rule.offset
    fa, fb = found.a @ u.T, found.b @ u.T  # (F, T)
    flo, fhi = np.minimum(fa, fb), np.maximum(fa, fb)
    inter = np.clip(np.minimum(fhi, thi) - np.maximum(flo, tlo), 0, None)
    frac = inter / np.maximum(found.length[:, None], 1e-9)
    ok = (dang <= rule.angle) & (off <= rule.offset) & (frac >= rule.overlap)
    # a detection is correct when it matches any true wall; a wall is found when any
    # detection matches it; errors are taken on each wall's longest matching detection
    matched_found = ok.any(axis=1)
    found_true = ok.any(axis=0)
    or_err, off_err, end_err, nees = [], [], [], []
    for t in np.flatnonzero(found_true).tolist():
        cands = np.flatnonzero(ok[:, t])
        f = int(cands[np.argmax(found.length[cands])])
        or_err.append(math.degrees(float(dang[f, t])))
        off_err.append(100.0 * float(off[f, t]))
        ends_f = sorted([float(fa[f, t]), float(fb[f, t])])
        ends_t = sorted([float(ta[t]), float(tb[t])])
        end_err.append(100.0 * (abs(ends_f[0] - ends_t[0]) + abs(ends_f[1] - ends_t[1])) / 2)
        # (alpha, rho) error with the detection's normal flipped to the true one's side
        al, rh = float(found.alpha[f]), float(found.rho[f])
        if math.cos(al - float(true.alpha[t])) < 0:
            al, rh = al + math.pi, -rh
        e = np.array([math.remainder(al - float(true.alpha[t]), 2 * math.pi), rh - true.rho[t]])
        nees.append(float(_nees(e[None], found.cov[f][None])[0]))
    return KindScores(
        kind="segment",
        n_true=int(required.sum()),
        n_found=nf,
        precision=_ratio(int(matched_found.sum()), nf),
        recall=_ratio(int((found_true & required).sum()), int(required.sum())),
        errors={
            "orientation_deg": _mean(or_err),
            "offset_cm": _mean(off_err),
            "endpoint_cm": _mean(end_err),
            "orientation_deg_max": _max(or_err),
            "offset_cm_max": _max(off_err),
        },
        nees=_mean(nees),
    )


def _score_points(
    kind: str,
    found_xy: FloatArray,
    found_cov: FloatArray,
    true_xy: FloatArray,
    rule: MatchRule,
) -> KindScores:
    nf, nt = len(found_xy), len(true_xy)
    dist = np.linalg.norm(found_xy[:, None, :] - true_xy[None, :, :], axis=2)
    pairs = _greedy(dist, rule.radius)
    err = np.array([found_xy[f] - true_xy[t] for f, t in pairs]).reshape(-1, 2)
    cov = np.array([found_cov[f] for f, _ in pairs]).reshape(-1, 2, 2)
    return KindScores(
        kind=kind,
        n_true=nt,
        n_found=nf,
        precision=_ratio(len(pairs), nf),
        recall=_ratio(len(pairs), nt),
        errors={
            "position_cm": _mean(100.0 * np.linalg.norm(err, axis=1)),
            "position_cm_max": _max(100.0 * np.linalg.norm(err, axis=1)),
        },
        nees=_mean(_nees(err, cov)),
    )


def _score_circles(found: Circles, true: Circles, rule: MatchRule) -> KindScores:
    dist = np.linalg.norm(found.center[:, None, :] - true.center[None, :, :], axis=2)
    pairs = _greedy(dist, rule.radius)
    err = np.array(
        [[*(found.center[f] - true.center[t]), found.radius[f] - true.radius[t]] for f, t in pairs]
    ).reshape(-1, 3)
    cov = np.array([found.cov[f] for f, _ in pairs]).reshape(-1, 3, 3)
    return KindScores(
        kind="circle",
        n_true=len(true),
        n_found=len(found),
        precision=_ratio(len(pairs), len(found)),
        recall=_ratio(len(pairs), len(true)),
        errors={
            "position_cm": _mean(100.0 * np.linalg.norm(err[:, :2], axis=1)),
            "radius_cm": _mean(100.0 * np.abs(err[:, 2])),
            "position_cm_max": _max(100.0 * np.linalg.norm(err[:, :2], axis=1)),
            "radius_cm_max": _max(100.0 * np.abs(err[:, 2])),
        },
        nees=_mean(_nees(err, cov)),
    )


def evaluate_features(
    features: FeatureSet,
    run: Any,
    *,
    rule: MatchRule | None = None,
    truth_features: FeatureSet | None = None,
) -> FeatureScores:
    """Score ``features`` against the features of ``run.environment``.

    The true features are :func:`environment_features` of the run's
    environment, observed from the robot's path, restricted to what the run's
    reference (``run.truth``) saw.

    Matching rule (parameters in :class:`MatchRule`):

    * **segments**: a detection matches a true wall when their lines differ by
      at most ``rule.angle`` in orientation, the detection's midpoint is at
      most ``rule.offset`` from the wall's line, and at least ``rule.overlap``
      of the detection projects onto the wall. Precision: detections matching
      some wall / detections (a wall split into two detections counts both as
      correct). Recall: walls at least ``rule.min_length`` long with a match /
      such walls. Errors on each found wall's longest matching detection:
      orientation (degrees), midpoint offset (cm), mean distance between the
      detection's and the seen wall's end points along the wall (cm).
    * **points**: one-to-one, greedily by increasing distance, within
      ``rule.radius``; ``point`` ignores subtypes; ``corner`` and ``edge``
      match only detections of that subtype against true vertices of that subtype.
    * **circles**: one-to-one by centre distance within ``rule.radius``.

    With a run that has truth and DOI rays, the scores also carry
    :func:`ray_error`, the single MAE-and-CDR criterion.

    NEES is ``e^T P^-1 e`` of the matched errors (``(alpha, rho)``,
    position, ``(cx, cy, radius)``) with each detection's covariance, averaged.

    Parameters
    ----------
    features : FeatureSet
    run : Run
        Needs ``environment``; ``truth`` limits the true features to what was seen.
    rule : MatchRule, optional
    truth_features : FeatureSet, optional
        Use these as the true features instead of deriving them.

    Raises
    ------
    SonarmapError
        If the run has no environment and no ``truth_features`` are given.
    """
    rule = rule or MatchRule()
    if truth_features is None:
        if getattr(run, "environment", None) is None:
            raise SonarmapError(f"{run.name}: the run has no environment to score features against")
        truth_features = environment_features(
            run.environment, observers=run.readings.pose[:, :2], truth=run.truth
        ).features
    t, f = truth_features, features
    kinds: dict[str, KindScores] = {"segment": _score_segments(f.segments, t.segments, rule)}
    kinds["point"] = _score_points("point", f.points.xy, f.points.cov, t.points.xy, rule)
    for name in ("corner", "edge"):
        code = POINT_SUBTYPES.index(name)
        fm, tm = f.points.subtype == code, t.points.subtype == code
        kinds[name] = _score_points(name, f.points.xy[fm], f.points.cov[fm], t.points.xy[tm], rule)
    kinds["circle"] = _score_circles(f.circles, t.circles, rule)
    rays: dict[str, float] = {}
    if run is not None and getattr(run, "truth", None) is not None and len(run.doi):
        rays = ray_error(f, run)
    return FeatureScores(kinds=kinds, rule=rule, ray_error=rays)


def _first_hit(segs: NDArray[np.object_], origins: FloatArray, geom: BaseGeometry) -> FloatArray:
    """Distance from each ray's origin to its first crossing of ``geom`` (inf: none)."""
    hits = shapely.intersection(segs, geom)
    coords, which = shapely.get_coordinates(hits, return_index=True)
    out = np.full(len(segs), np.inf)
    if len(coords):
        d = np.linalg.norm(coords - origins[which], axis=1)
        np.minimum.at(out, which, d)
    return out


def ray_error(
    features: FeatureSet | BaseGeometry, run: Any, *, cap: float = 0.10
) -> dict[str, float]:
    """One number for a feature map, folding MAE and CDR together (paper section 5).

    Along every direction-of-interest ray of the run (clipped to its grid) the
    range to the first crossing of the features (segments and circle outlines,
    or any shapely geometry) is compared with the range to the reference
    profile (``run.truth``). A ray's error is ``min(|r_features - r_truth|, cap)``
    when both cross it, ``cap`` when only one does (a miss or a false
    detection, as CDR counts them), 0 when neither does. Returns the mean of
    that, ``ray_error_m``, with ``mae_m`` (the mean ``|r_features - r_truth|``,
    uncapped, over the rays both cross) and ``cdr_o`` (the fraction of rays where features and truth
    agree on full or empty), so that ``ray_error_m = (1 - cdr_o) * cap +
    (matched share) * mae_m`` up to the cap: a perfect map scores 0, a blank
    map ``cap`` times the share of full rays.

    Parameters
    ----------
    features : FeatureSet or shapely geometry
    run : Run
        Needs ``truth``, ``grid`` and ``doi``.
    cap : float
        Error charged for a miss or a false detection, in metres.

    Raises
    ------
    SonarmapError
        If the run has no truth.
    """
    from sonarmap.metrics import ray_segments

    if getattr(run, "truth", None) is None:
        raise SonarmapError(f"{run.name}: the run has no truth for the ray error")
    geom = features.geometry() if isinstance(features, FeatureSet) else features
    segs = ray_segments(run.grid, run.doi)
    keep = ~shapely.is_empty(segs)
    segs, origins = segs[keep], run.doi.origins[keep]
    if len(segs) == 0:
        return {"ray_error_m": math.nan, "mae_m": math.nan, "cdr_o": math.nan}
    r_truth = _first_hit(segs, origins, run.truth)
    r_feat = np.full(len(segs), np.inf) if geom.is_empty else _first_hit(segs, origins, geom)
    full_t, full_f = np.isfinite(r_truth), np.isfinite(r_feat)
    both = full_t & full_f
    err = np.zeros(len(segs))
    err[both] = np.minimum(np.abs(r_feat[both] - r_truth[both]), cap)
    err[full_t ^ full_f] = cap
    return {
        "ray_error_m": float(err.mean()),
        "mae_m": float(np.abs(r_feat[both] - r_truth[both]).mean()) if both.any() else math.nan,
        "cdr_o": float((full_t == full_f).mean()),
    }
