"""rcd: regions of constant depth (Leonard & Durrant-Whyte, *Directed Sonar Sensing for
Mobile Robot Navigation*, Kluwer 1992; IEEE Trans. Robotics and Automation 7(3), 1991).

A scanning transducer facing a plane or a corner returns nearly the same range
over an angular interval: a *region of constant depth* (RCD). Here an RCD is a
run of consecutive readings of one transmitter-receiver pair (in firing order)
whose consecutive ranges differ by at most ``depth_tol`` and that
spans at least ``min_width`` of heading with at least ``min_readings``
readings. Each RCD is reduced to one observation: the reflector at its range
along its central heading.

How an RCD behaves across sensor positions decides what made it: a plane
keeps its RCDs tangent to one line (the range changes with the normal offset
of the sensor), a corner or an edge puts them all at one distance from a
fixed point, a cylinder at one distance plus a radius. RCD observations from
different transducers (positions at least ``pose_spacing`` apart) that lie
within ``group_radius`` of each other are grouped; for every group with at
least ``min_poses`` positions, the plane, point and cylinder models are
fitted to all the readings of its RCDs by least squares
(:mod:`sonarmap.fitting`) and the decision is: *plane* if its residual sum of
squares is below the point's (both have two parameters), else *cylinder* if
the radius is significant (F-test at 99.9 %, radius at least ``min_radius``),
else a *point*. That needs parallax: when the positions of a group span less
than ``min_baseline`` (a sensor rotating in place, as in the corner replicas,
sees every reflector from one point of its ring, where a plane and a point at
the same range give the same RCD to within a millimetre), the width of the
widest RCD decides instead: ``plane_width`` or more is a plane. A point is a
``corner`` when its RCDs are at least ``corner_width`` wide, an ``edge``
otherwise: corners retro-reflect and are heard over a wide RCD, edges diffract
weakly and give narrow RCDs (Leonard & Durrant-Whyte 1992, section 2.6). Natural for rotating data
such as the paper's corner replicas (section 3.7).

With ``groups = "graph"`` the run's arc intersection graph (the context's
:class:`sonarmap.graph.ArcGraph`, shared with the methods and the other
extractors) also joins RCDs: two RCDs whose arcs lie in one reflector group
(arcs crossing at transversal angles of at least ``min_angle`` that agree on
one point within ``agree``, :meth:`sonarmap.graph.ArcGraph.reflector_groups`)
are one reflector, however far apart their central-heading observations are
(an RCD's observation is on its central heading, up to a half beamwidth off
the reflector's bearing).
Registered as ``rcd = "sonarmap_plugins.rcd"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import networkx as nx
import numpy as np
from numpy.typing import NDArray

import sonarmap as sm
from sonarmap.arcs import ArcSet
from sonarmap.extractors import ExtractorContext
from sonarmap.features import (
    POINT_SUBTYPES,
    Circles,
    FeatureProvenance,
    FeatureSet,
    Points,
    Segments,
)
from sonarmap.fitting import (
    CHI2_1DOF_999,
    fit_circle_to_arcs,
    fit_line_to_arcs,
    fit_point_to_arcs,
    line_tangency,
)
from sonarmap.methods import ConfigError
from sonarmap.readings import wrap_angle
from sonarmap.registry import ExtractorRegistry

__all__ = ["RCD", "RCDConfig", "regions_of_constant_depth"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, slots=True, kw_only=True)
class RCDConfig:
    """Parameters of the rcd extractor.

    Attributes
    ----------
    depth_tol : float, default 0.01
        Largest range difference within an RCD, in metres.
    min_readings : int, default 3
        Fewest readings of an RCD.
    min_width : float, default 2 degrees
        Smallest heading span of an RCD, in radians.
    group_radius : float, default 0.10
        RCD observations closer than this are one reflector, in metres.
    min_poses : int, default 1
        Fewest distinct transducer positions of a reflector (1: a scan from one
        place, where the RCD's central heading places the reflector).
    pose_spacing : float, default 0.02
        Positions closer than this are one, in metres.
    min_baseline : float, default 0.3
        Extent of the transducer positions above which the range behaviour across
        positions decides plane against point; below it (a sensor rotating in
        place sees every reflector from nearly one position) the RCD width does.
    plane_width : float, default 20 degrees
        Without parallax, a reflector whose widest RCD spans at least this is a
        plane, in radians: a plane returns a strong echo across nearly the
        whole beam (2 x 12.5 degrees for the Polaroid 6500), weaker reflectors
        over less (Leonard & Durrant-Whyte 1992, RCD width as echo strength).
    corner_width : float, default 8 degrees
        A point reflector whose widest RCD spans at least this is a corner, in radians.
    min_radius : float, default 0.04
        Smallest cylinder radius, in metres.
    range_sigma : float, default 0.005
        Smallest range noise assumed for the covariances, in metres.
    bistatic : bool, default False
        Also form RCDs of elliptical (cross-echo) readings. Leonard and
        Durrant-Whyte's RCDs are a single transducer's own echoes; an RCD places
        its reflector at ``path / 2`` along the transmitter's heading, which is
        exact only for monostatic readings, so cross echoes (many once the
        effective common beam keeps them) would add biased duplicates.
    groups : {'distance', 'graph'}, default 'distance'
        How RCDs are joined into one reflector: their observations within
        ``group_radius`` (``'distance'``), or that *or* their arcs in one
        reflector group of the run's arc intersection graph (``'graph'``).
    min_angle : float, default 10 degrees
        Smallest transversal angle of the graph's crossings (the paper's
        theta_t), in radians (``groups = 'graph'``).
    agree : float, default 0.03
        Crossings within this of each other are one reflector, in metres
        (``groups = 'graph'``).
    """

    depth_tol: float = 0.01
    min_readings: int = 3
    min_width: float = math.radians(2.0)
    group_radius: float = 0.10
    min_poses: int = 1
    pose_spacing: float = 0.02
    min_baseline: float = 0.3
    plane_width: float = math.radians(20.0)
    corner_width: float = math.radians(8.0)
    min_radius: float = 0.04
    range_sigma: float = 0.005
    bistatic: bool = False
    groups: Literal["distance", "graph"] = "distance"
    min_angle: float = math.radians(10.0)
    agree: float = 0.03

    def __post_init__(self) -> None:
        if self.groups not in ("distance", "graph"):
            raise ConfigError(f"rcd: groups must be 'distance' or 'graph', got {self.groups!r}")
        if not (math.isfinite(self.min_angle) and 0 <= self.min_angle < math.pi / 2):
            raise ConfigError(f"rcd: min_angle must be in [0, pi/2), got {self.min_angle!r}")
        for name in ("depth_tol", "group_radius", "pose_spacing", "range_sigma", "agree"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"rcd: {name} must be a positive number, got {v!r}")
        if self.min_readings < 2 or self.min_poses < 1:
            raise ConfigError("rcd: min_readings must be >= 2 and min_poses >= 1")


@dataclass(frozen=True, slots=True, kw_only=True)
class RCDs:
    """Regions of constant depth.

    Attributes
    ----------
    arcs : tuple of numpy.ndarray of int64
        Arc indices of each RCD, in firing order.
    xy : numpy.ndarray, shape (D, 2)
        Its observation: mean transmitter position plus mean range along the
        central heading, in metres.
    width : numpy.ndarray, shape (D,)
        Heading span, in radians.
    position : numpy.ndarray, shape (D, 2)
        Mean transmitter position, in metres.
    """

    arcs: tuple[IntArray, ...]
    xy: FloatArray
    width: FloatArray
    position: FloatArray


def regions_of_constant_depth(arcs: ArcSet, config: RCDConfig) -> RCDs:
    """The RCDs of ``arcs`` (vectorised: one sort and one cumulative sum)."""
    m = len(arcs)
    if m == 0:
        z = np.zeros((0, 2))
        return RCDs(arcs=(), xy=z, width=np.zeros(0), position=z)
    order = np.lexsort((arcs.source, arcs.rx, arcs.tx))
    rng = arcs.semi_major[order]
    pair = arcs.tx[order] * 100003 + arcs.rx[order]
    head = np.unwrap(arcs.tx_heading[order])
    new = np.ones(m, dtype=bool)
    new[1:] = (pair[1:] != pair[:-1]) | (np.abs(np.diff(rng)) > config.depth_tol)
    starts = np.flatnonzero(new)
    ends = np.append(starts[1:], m)
    count = ends - starts
    hmin = np.minimum.reduceat(head, starts)
    hmax = np.maximum.reduceat(head, starts)
    width = hmax - hmin
    keep = (count >= config.min_readings) & (width >= config.min_width)
    idx = [order[s:e] for s, e, k in zip(starts, ends, keep) if k]
    if not idx:
        z = np.zeros((0, 2))
        return RCDs(arcs=(), xy=z, width=np.zeros(0), position=z)
    pos = np.array([arcs.tx_xy[i].mean(axis=0) for i in idx])
    mid = np.array([float(np.mean(np.unwrap(arcs.tx_heading[i]))) for i in idx])
    r = np.array([float(arcs.semi_major[i].mean()) for i in idx])
    xy = pos + r[:, None] * np.column_stack([np.cos(mid), np.sin(mid)])
    return RCDs(arcs=tuple(idx), xy=xy, width=width[keep], position=pos)


def _groups(rcds: RCDs, radius: float, arc_group: IntArray | None = None) -> list[IntArray]:
    """Connected groups of RCD observations within ``radius`` of each other, and (when
    ``arc_group`` labels each arc with its reflector group, -1 for none) of RCDs with
    arcs in one reflector group; in order of each group's first RCD."""
    n = len(rcds.arcs)
    d = np.linalg.norm(rcds.xy[:, None] - rcds.xy[None], axis=2)  # RCDs number in the tens
    g = nx.Graph()
    g.add_nodes_from(range(n))
    i, j = np.nonzero(np.triu(d <= radius, 1))
    g.add_edges_from(zip(i.tolist(), j.tolist()))
    if arc_group is not None:
        rcd_of = np.repeat(np.arange(n), [len(a) for a in rcds.arcs])
        lab = arc_group[np.concatenate(rcds.arcs)] if n else np.zeros(0, dtype=np.int64)
        has = lab >= 0
        # an RCD joins the reflector-group nodes ("r", label) its arcs belong to
        g.add_edges_from((int(k), ("r", int(v))) for k, v in zip(rcd_of[has], lab[has]))
    comps = [sorted(c for c in comp if isinstance(c, int)) for comp in nx.connected_components(g)]
    return sorted((np.array(c, dtype=np.int64) for c in comps if c), key=lambda c: int(c[0]))


def _arc_groups(arcs: ArcSet, context: ExtractorContext, config: RCDConfig) -> IntArray:
    """The reflector group of each of ``arcs`` in their intersection graph (-1: none).

    The graph is the context's when it is of these arcs (the run's one graph), else
    theirs (:meth:`sonarmap.graph.ArcGraph.of`, cached on the arcs). A group counts only
    when its transversal crossings lie within ``group_radius`` of their median: a
    reflector is one place, while connected components chain the arcs of a wall, whose
    neighbours cross each other all along it, into groups metres long.
    """
    from sonarmap.graph import ArcGraph

    graph = context.graph
    if graph is None or graph.arcs is not arcs:
        graph = ArcGraph.of(arcs)
    label = np.full(len(arcs), -1, dtype=np.int64)
    groups = graph.reflector_groups(
        min_angle=config.min_angle, agree=config.agree, min_size=config.min_readings
    )
    for k, grp in enumerate(groups):
        label[grp] = k
    table = graph.table()
    row = (label[table.i] >= 0) & (label[table.i] == label[table.j])
    row &= table.angles >= config.min_angle
    lab, pts = label[table.i[row]], table.points[row]
    compact = np.zeros(len(groups) + 1, dtype=bool)  # [-1]: no group
    for k in np.unique(lab).tolist():  # groups number in the tens
        p = pts[lab == k]
        spread = np.linalg.norm(p - np.median(p, axis=0), axis=1)
        compact[k] = float(spread.max()) <= config.group_radius
    return np.where(compact[label], label, -1)


class RCD:
    """Planes, corners, edges and cylinders from regions of constant depth (Leonard &
    Durrant-Whyte 1992)."""

    name = "rcd"
    input = "arcs"

    def default_config(self) -> RCDConfig:
        return RCDConfig()

    def extract(
        self, arcs: ArcSet, config: RCDConfig, /, *, context: ExtractorContext
    ) -> FeatureSet:
        """Features of ``arcs`` from their RCDs."""
        index = np.arange(len(arcs))  # of the arcs given, for the support
        given = arcs
        if not config.bistatic:
            index = np.flatnonzero(arcs.kind == int(sm.ArcKind.CIRCLE))
            arcs = arcs.take(index)
        rcds = regions_of_constant_depth(arcs, config)
        arc_group = _arc_groups(given, context, config)[index] if config.groups == "graph" else None
        segs, pts, circ = [], [], []
        for g in _groups(rcds, config.group_radius, arc_group):
            pos = rcds.position[g]
            distinct = np.unique(np.floor(pos / config.pose_spacing).astype(np.int64), axis=0)
            if distinct.shape[0] < config.min_poses:
                continue
            support = np.concatenate([rcds.arcs[k] for k in g])
            centre = rcds.xy[g].mean(axis=0)
            normal = centre - pos.mean(axis=0)
            alpha0 = math.atan2(normal[1], normal[0])
            rho0 = float(centre @ np.array([math.cos(alpha0), math.sin(alpha0)]))
            if rho0 < 0:
                alpha0, rho0 = float(wrap_angle(alpha0 + math.pi)), -rho0
            lfit = fit_line_to_arcs(arcs, support, alpha0, rho0, sigma=config.range_sigma)
            pfit = fit_point_to_arcs(arcs, support, centre, sigma=config.range_sigma)
            rss_l = float(lfit.residuals @ lfit.residuals)
            rss_p = float(pfit.residuals @ pfit.residuals)
            txy = arcs.tx_xy[support]
            baseline = float(np.linalg.norm(txy.max(axis=0) - txy.min(axis=0)))
            if baseline >= config.min_baseline:
                plane = rss_l < rss_p  # motion: the range behaviour decides
            else:
                # no parallax (e.g. rotating in place): the RCD width decides
                plane = float(rcds.width[g].max()) >= config.plane_width
            if plane:
                _, tan, _ = line_tangency(arcs, support, float(lfit.x[0]), float(lfit.x[1]))
                tdir = np.array([-math.sin(lfit.x[0]), math.cos(lfit.x[0])])
                foot = lfit.x[1] * np.array([math.cos(lfit.x[0]), math.sin(lfit.x[0])])
                t = tan @ tdir
                segs.append((foot + t.min() * tdir, foot + t.max() * tdir, lfit, support))
                continue
            cfit = fit_circle_to_arcs(
                arcs, support, pfit.x, config.min_radius, sigma=config.range_sigma
            )
            rss_c = float(cfit.residuals @ cfit.residuals)
            dof = max(len(support) - 3, 1)
            r, sr = float(cfit.x[2]), math.sqrt(max(float(cfit.cov[2, 2]), 0.0))
            if (
                r >= config.min_radius
                and r >= 3 * sr
                and (rss_p - rss_c) / max(rss_c / dof, config.range_sigma**2) >= CHI2_1DOF_999
            ):
                circ.append((cfit, support))
                continue
            wide = float(rcds.width[g].max()) >= config.corner_width
            pts.append((pfit, support, POINT_SUBTYPES.index("corner" if wide else "edge")))
        source = arcs.source
        support_of = (lambda idx: source[idx]) if np.all(source >= 0) else (lambda idx: index[idx])
        segments = (
            Segments(
                a=[s[0] for s in segs],
                b=[s[1] for s in segs],
                alpha=[s[2].x[0] for s in segs],
                rho=[s[2].x[1] for s in segs],
                cov=[s[2].cov for s in segs],
                support=tuple(support_of(s[3]) for s in segs),
            )
            if segs
            else Segments.empty()
        )
        points = (
            Points(
                xy=[p[0].x for p in pts],
                subtype=[p[2] for p in pts],
                cov=[p[0].cov for p in pts],
                support=tuple(support_of(p[1]) for p in pts),
            )
            if pts
            else Points.empty()
        )
        circles = (
            Circles(
                center=[c[0].x[:2] for c in circ],
                radius=[c[0].x[2] for c in circ],
                cov=[c[0].cov for c in circ],
                support=tuple(support_of(c[1]) for c in circ),
            )
            if circ
            else Circles.empty()
        )
        prov = FeatureProvenance(
            extractor=self.name,
            params=sm.Provenance.of(self.name, config).params,
            source="arcs",
            support="readings" if np.all(source >= 0) else "none",
        )
        return FeatureSet(provenance=prov, segments=segments, points=points, circles=circles)


@sm.hookimpl
def sonarmap_register_extractors(extractors: ExtractorRegistry) -> None:
    extractors.add(RCD())
