"""The simulated world: specular surfaces and cylinders.

An :class:`Environment` holds line segments (from WKT line strings and polygon
boundaries) and cylinders (circles in the plane). Every surface is a mirror
for sound (paper section 2). Derived once at construction:

* **segments**: end points ``a``, ``b``, unit direction ``u``, left normal
  ``n`` (the normal is two-sided: a segment reflects to whichever side the
  transducer is on), length;
* **vertices**: the end points of the segments, merged where they coincide.
  A vertex where exactly two segments meet with a turn smaller than
  ``smooth_turn`` is *smooth*: it is part of a polyline approximating a curve
  and reflects specularly whenever the bisector of the incoming and outgoing
  rays lies between the two normals. Every other vertex (free ends of line
  strings, corners, convex edges) is *sharp* and diffracts;
* **corner pairs**: ordered pairs of segments meeting at a sharp vertex, the
  two-bounce retro-reflectors of concave corners.

All lengths are in metres and all angles in radians.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry.base import BaseGeometry

from sonarmap._arrays import frozen

__all__ = ["Environment", "occluded"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: Legs shorter than this fraction of a millimetre at either end do not count
#: as hitting the surface they start or end on.
_END_TOL = 1e-7


def _lines_of(geom: BaseGeometry) -> list[FloatArray]:
    """Coordinate arrays of every line string and polygon ring in ``geom``."""
    out: list[FloatArray] = []
    if geom.is_empty:
        return out
    kind = geom.geom_type
    if kind in ("LineString", "LinearRing"):
        out.append(np.asarray(geom.coords, dtype=np.float64)[:, :2])
    elif kind == "Polygon":
        out.append(np.asarray(geom.exterior.coords, dtype=np.float64)[:, :2])
        out.extend(np.asarray(r.coords, dtype=np.float64)[:, :2] for r in geom.interiors)
    elif kind in ("MultiLineString", "MultiPolygon", "GeometryCollection"):
        for part in geom.geoms:
            out.extend(_lines_of(part))
    else:
        raise ValueError(f"a {kind} is not a surface; use line strings or polygons")
    return out


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Environment:
    """Specular surfaces and cylinders in the plane.

    Parameters
    ----------
    surfaces : sequence of shapely geometry
        Line strings, linear rings and polygons (their boundaries are the surfaces).
    cylinders : array_like, shape (K, 3)
        ``(cx, cy, radius)`` of each cylinder, in metres.
    smooth_turn : float
        Vertices where two segments meet with a turn below this angle (radians)
        are smooth (part of a curve) rather than sharp.

    Attributes
    ----------
    seg_a, seg_b : numpy.ndarray, shape (S, 2)
        Segment end points.
    seg_u, seg_n : numpy.ndarray, shape (S, 2)
        Unit direction ``(b - a) / |b - a|`` and its left normal.
    seg_len : numpy.ndarray, shape (S,)
        Segment lengths.
    vert_xy : numpy.ndarray, shape (V, 2)
        Vertex positions.
    vert_smooth : numpy.ndarray of bool, shape (V,)
        True for smooth vertices.
    vert_n1, vert_n2 : numpy.ndarray, shape (V, 2)
        For smooth vertices, the normals of the incoming and outgoing segment
        (oriented consistently along the polyline); zero for sharp vertices.
    corner_pairs : numpy.ndarray of int64, shape (P, 2)
        Ordered pairs of segments sharing a sharp vertex.
    seg_surface : numpy.ndarray of int64, shape (S,)
        Index in ``surfaces`` of the geometry each segment comes from.
    seg_offset : numpy.ndarray, shape (S,)
        Distance along its line string or ring from the first point to ``seg_a``,
        in metres (for features laid out along a surface, such as the slats of
        :class:`~sonarmap.sim.light.StructuredLight`).
    """

    surfaces: tuple[BaseGeometry, ...] = ()
    cylinders: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    smooth_turn: float = math.radians(20.0)
    seg_a: FloatArray = field(init=False, repr=False)
    seg_b: FloatArray = field(init=False, repr=False)
    seg_u: FloatArray = field(init=False, repr=False)
    seg_n: FloatArray = field(init=False, repr=False)
    seg_len: FloatArray = field(init=False, repr=False)
    vert_xy: FloatArray = field(init=False, repr=False)
    vert_smooth: BoolArray = field(init=False, repr=False)
    vert_n1: FloatArray = field(init=False, repr=False)
    vert_n2: FloatArray = field(init=False, repr=False)
    corner_pairs: IntArray = field(init=False, repr=False)
    seg_surface: IntArray = field(init=False, repr=False)
    seg_offset: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "surfaces", tuple(self.surfaces))
        cyl = np.asarray(self.cylinders, dtype=np.float64).reshape(-1, 3)
        if np.any(~np.isfinite(cyl)) or np.any(cyl[:, 2] <= 0):
            raise ValueError("cylinders need finite centres and positive radii")
        object.__setattr__(self, "cylinders", frozen(cyl, dtype=np.float64))
        a_list: list[FloatArray] = []
        b_list: list[FloatArray] = []
        chain_prev: list[int] = []  # index of the previous segment along the polyline
        surface_of: list[int] = []
        offset_of: list[float] = []
        for k, geom in enumerate(self.surfaces):
            for coords in _lines_of(geom):
                keep = np.ones(len(coords), dtype=bool)
                keep[1:] = np.any(np.abs(np.diff(coords, axis=0)) > 1e-12, axis=1)
                pts = coords[keep]
                closed = len(pts) > 2 and np.allclose(pts[0], pts[-1], atol=1e-12)
                first = len(a_list)
                along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
                for i in range(len(pts) - 1):
                    a_list.append(pts[i])
                    b_list.append(pts[i + 1])
                    chain_prev.append(len(a_list) - 2 if i > 0 else -1)
                    surface_of.append(k)
                    offset_of.append(float(along[i]))
                if closed and len(a_list) - first >= 2:
                    chain_prev[first] = len(a_list) - 1
        a = np.asarray(a_list, dtype=np.float64).reshape(-1, 2)
        b = np.asarray(b_list, dtype=np.float64).reshape(-1, 2)
        d = b - a
        length = np.hypot(d[:, 0], d[:, 1])
        u = d / np.where(length > 0, length, 1.0)[:, None]
        n = np.column_stack([-u[:, 1], u[:, 0]])
        for name, arr in (("seg_a", a), ("seg_b", b), ("seg_u", u), ("seg_n", n)):
            object.__setattr__(self, name, frozen(arr, dtype=np.float64))
        object.__setattr__(self, "seg_len", frozen(length, dtype=np.float64))
        object.__setattr__(self, "seg_surface", frozen(surface_of, dtype=np.int64))
        object.__setattr__(self, "seg_offset", frozen(offset_of, dtype=np.float64))
        self._build_vertices(a, b, u, n, np.asarray(chain_prev, dtype=np.int64))

    def _build_vertices(
        self, a: FloatArray, b: FloatArray, u: FloatArray, n: FloatArray, prev: IntArray
    ) -> None:
        ends = np.concatenate([a, b]).reshape(-1, 2)
        key = np.round(ends / 1e-9).astype(np.int64)
        uniq, inverse = np.unique(key, axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        nv = uniq.shape[0]
        xy = np.zeros((nv, 2))
        xy[inverse] = ends
        s = a.shape[0]
        seg_of_end = np.concatenate([np.arange(s), np.arange(s)])
        incident: list[list[int]] = [[] for _ in range(nv)]
        for end, v in enumerate(inverse.tolist()):
            incident[v].append(int(seg_of_end[end]))
        smooth = np.zeros(nv, dtype=bool)
        n1 = np.zeros((nv, 2))
        n2 = np.zeros((nv, 2))
        pairs: list[tuple[int, int]] = []
        for v, segs in enumerate(incident):
            if len(segs) == 2:
                i, j = segs
                # order the two so that i -> j follows the polyline where it is one
                if prev[i] == j:
                    i, j = j, i
                if prev[j] == i:
                    turn = abs(math.atan2(u[i, 0] * u[j, 1] - u[i, 1] * u[j, 0], u[i] @ u[j]))
                    if turn < self.smooth_turn:
                        smooth[v] = True
                        n1[v], n2[v] = n[i], n[j]
                        continue
            pairs.extend((i, j) for i in segs for j in segs if i != j)
        object.__setattr__(self, "vert_xy", frozen(xy, dtype=np.float64))
        object.__setattr__(self, "vert_smooth", frozen(smooth, dtype=bool))
        object.__setattr__(self, "vert_n1", frozen(n1, dtype=np.float64))
        object.__setattr__(self, "vert_n2", frozen(n2, dtype=np.float64))
        object.__setattr__(
            self,
            "corner_pairs",
            frozen(pairs, dtype=np.int64, reshape=(-1, 2)),
        )

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_wkt(
        cls,
        surfaces: Iterable[str],
        cylinders: Sequence[tuple[float, float, float]] = (),
        *,
        smooth_turn: float = math.radians(20.0),
    ) -> Environment:
        """Build an environment from WKT strings and ``(cx, cy, radius)`` triples.

        Raises
        ------
        ValueError
            If a string is not WKT or not a line string / polygon.
        """
        geoms = []
        for text in surfaces:
            try:
                geoms.append(shapely.from_wkt(text))
            except shapely.errors.GEOSException as exc:
                raise ValueError(f"not valid WKT: {exc}") from None
        return cls(
            surfaces=tuple(geoms),
            cylinders=np.asarray(cylinders, dtype=np.float64).reshape(-1, 3),
            smooth_turn=smooth_turn,
        )

    # ------------------------------------------------------------------ views
    @property
    def n_segments(self) -> int:
        """Number of segments."""
        return int(self.seg_a.shape[0])

    @property
    def n_cylinders(self) -> int:
        """Number of cylinders."""
        return int(self.cylinders.shape[0])

    def geometry(self, *, quad_segs: int = 32) -> BaseGeometry:
        """The whole environment as a shapely ``MultiLineString``.

        Cylinders become their outlines, approximated by ``4 * quad_segs`` chords.
        """
        lines = [shapely.LineString(c) for g in self.surfaces for c in _lines_of(g)]
        for cx, cy, r in self.cylinders:
            lines.append(shapely.Point(cx, cy).buffer(r, quad_segs=quad_segs).exterior)
        return shapely.MultiLineString([shapely.LineString(ln.coords) for ln in lines])

    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of every surface and cylinder, in metres."""
        pts = [self.seg_a, self.seg_b]
        if self.n_cylinders:
            c, r = self.cylinders[:, :2], self.cylinders[:, 2:3]
            pts += [c - r, c + r]
        allp = np.concatenate(pts)
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

    def clearance(self, points: ArrayLike) -> FloatArray:
        """Distance from each point to the nearest surface or cylinder, in metres.

        Parameters
        ----------
        points : array_like, shape (N, 2)
        """
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        best = np.full(p.shape[0], np.inf)
        if self.n_segments:
            w = p[:, None, :] - self.seg_a[None]
            t = np.clip(np.einsum("nsk,sk->ns", w, self.seg_u), 0.0, self.seg_len)
            foot = self.seg_a[None] + t[..., None] * self.seg_u[None]
            best = np.minimum(best, np.hypot(*np.moveaxis(p[:, None] - foot, -1, 0)).min(axis=1))
        if self.n_cylinders:
            dc = np.hypot(*np.moveaxis(p[:, None] - self.cylinders[None, :, :2], -1, 0))
            best = np.minimum(best, np.abs(dc - self.cylinders[None, :, 2]).min(axis=1))
        return np.asarray(best)

    def facets(self, spacing: float) -> tuple[FloatArray, FloatArray, BoolArray]:
        """Sample every surface at about ``spacing`` metres, for the roughness model.

        Returns
        -------
        points : numpy.ndarray, shape (F, 2)
            Facet centres (segments split into equal pieces no longer than ``spacing``).
        normals : numpy.ndarray, shape (F, 2)
            Unit normals (segment left normals; outward normals on cylinders).
        two_sided : numpy.ndarray of bool, shape (F,)
            True for segment facets (they reflect to both sides).
        """
        pts, nrm, two = [], [], []
        if self.n_segments:
            k = np.maximum(1, np.ceil(self.seg_len / spacing)).astype(np.int64)
            seg = np.repeat(np.arange(self.n_segments), k)
            start = np.concatenate([[0], np.cumsum(k)[:-1]])
            frac = (np.arange(seg.shape[0]) - start[seg] + 0.5) / k[seg]
            pts.append(self.seg_a[seg] + (frac * self.seg_len[seg])[:, None] * self.seg_u[seg])
            nrm.append(self.seg_n[seg])
            two.append(np.ones(seg.shape[0], dtype=bool))
        for cx, cy, r in self.cylinders:
            m = max(8, math.ceil(2 * math.pi * r / spacing))
            g = (np.arange(m) + 0.5) * (2 * math.pi / m)
            nn = np.column_stack([np.cos(g), np.sin(g)])
            pts.append(np.array([cx, cy]) + r * nn)
            nrm.append(nn)
            two.append(np.zeros(m, dtype=bool))
        if not pts:
            return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, dtype=bool)
        return np.concatenate(pts), np.concatenate(nrm), np.concatenate(two)

    def facet_lengths(self, spacing: float) -> FloatArray:
        """Length of every facet of :meth:`facets` (same order), in metres.

        A segment's facets share its length equally; a cylinder's are arcs of
        ``2 pi r / m``.
        """
        parts = []
        if self.n_segments:
            k = np.maximum(1, np.ceil(self.seg_len / spacing)).astype(np.int64)
            parts.append(np.repeat(self.seg_len / k, k))
        for _cx, _cy, r in self.cylinders:
            m = max(8, math.ceil(2 * math.pi * r / spacing))
            parts.append(np.full(m, 2 * math.pi * r / m))
        return np.concatenate(parts) if parts else np.zeros(0)

    def samples(self, spacing: float) -> tuple[FloatArray, IntArray, FloatArray]:
        """Points along every surface (segments then cylinders), for the reference profile.

        Returns
        -------
        points : numpy.ndarray, shape (N, 2)
            Samples, ending points included, no further apart than ``spacing``.
        part : numpy.ndarray of int64, shape (N,)
            Segment index (``0..S-1``) or ``S + k`` for cylinder ``k``.
        param : numpy.ndarray, shape (N,)
            Position along the segment (metres from ``seg_a``) or angle on the cylinder.
        """
        pts, part, param = [], [], []
        for s in range(self.n_segments):
            k = max(1, math.ceil(self.seg_len[s] / spacing))
            t = np.linspace(0.0, self.seg_len[s], k + 1)
            pts.append(self.seg_a[s] + t[:, None] * self.seg_u[s])
            part.append(np.full(k + 1, s))
            param.append(t)
        for c, (cx, cy, r) in enumerate(self.cylinders):
            m = max(16, math.ceil(2 * math.pi * r / spacing))
            g = np.arange(m) * (2 * math.pi / m)
            pts.append(np.column_stack([cx + r * np.cos(g), cy + r * np.sin(g)]))
            part.append(np.full(m, self.n_segments + c))
            param.append(g)
        if not pts:
            return np.zeros((0, 2)), np.zeros(0, dtype=np.int64), np.zeros(0)
        return (
            np.concatenate(pts),
            np.concatenate(part).astype(np.int64),
            np.concatenate(param),
        )

    def occluded(self, p0: ArrayLike, p1: ArrayLike) -> BoolArray:
        """True where the straight leg ``p0 -> p1`` is blocked.

        See :func:`occluded`.
        """
        return occluded(self, p0, p1)


def occluded(env: Environment, p0: ArrayLike, p1: ArrayLike) -> BoolArray:
    """True where the straight leg ``p0 -> p1`` crosses a surface or a cylinder.

    Touching a surface within a fraction of a micrometre of either end of the
    leg does not count, so legs may start and end on the surfaces that reflect
    them. A leg passing exactly through a vertex is blocked.

    Parameters
    ----------
    env : Environment
    p0, p1 : array_like, shape (N, 2)
        Leg end points, in metres.
    """
    a0 = np.asarray(p0, dtype=np.float64).reshape(-1, 2)
    a1 = np.asarray(p1, dtype=np.float64).reshape(-1, 2)
    d = a1 - a0
    dlen = np.hypot(d[:, 0], d[:, 1])
    tol = _END_TOL / np.maximum(dlen, _END_TOL)
    blocked = np.zeros(a0.shape[0], dtype=bool)
    if env.n_segments:
        e = env.seg_b - env.seg_a
        w = env.seg_a[None] - a0[:, None]  # (N, S, 2)
        den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / den
            s = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / den
        hit = (
            (np.abs(den) > 1e-15)
            & (t > tol[:, None])
            & (t < 1.0 - tol[:, None])
            & (s >= -1e-12)
            & (s <= 1.0 + 1e-12)
        )
        blocked |= hit.any(axis=1)
    if env.n_cylinders:
        c = env.cylinders[:, :2]
        r = env.cylinders[:, 2]
        w = c[None] - a0[:, None]  # (N, K, 2)
        dd = np.maximum(dlen**2, 1e-300)
        tau = np.clip((w[..., 0] * d[:, None, 0] + w[..., 1] * d[:, None, 1]) / dd[:, None], 0, 1)
        closest = a0[:, None] + tau[..., None] * d[:, None]
        dist = np.hypot(*np.moveaxis(closest - c[None], -1, 0))
        blocked |= (dist < r[None] - 1e-7).any(axis=1)
    return np.asarray(blocked)
