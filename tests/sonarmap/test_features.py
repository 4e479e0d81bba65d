"""Feature extraction: the FeatureSet, extractors (hough, fit), environment features, scoring."""

from __future__ import annotations

import itertools
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from in_process import run_cli

import sonarmap as sm
from sonarmap.arcs import ArcSet
from sonarmap.feature_scores import MatchRule, environment_features, evaluate_features, ray_error
from sonarmap.features import (
    POINT_SUBTYPES,
    FeatureProvenance,
    FeatureSet,
    Points,
    Segments,
    features_from_geojson,
    features_to_geojson,
    read_features,
    write_features,
)
from sonarmap.fitting import line_tangency

DATA = Path(__file__).resolve().parents[1] / "data"
HALF_BEAM = math.radians(12.5)


@pytest.fixture(scope="module")
def registries() -> sm.Registries:
    return sm.load_registries()


def _facing(sensors: np.ndarray, target_dir: np.ndarray, ranges: np.ndarray) -> ArcSet:
    """Monostatic arcs of the given ranges, beams centred on ``target_dir`` (radians)."""
    return ArcSet.from_arrays(
        tx_xy=sensors,
        path=2 * ranges,
        phi_lo=target_dir - HALF_BEAM,
        phi_hi=target_dir + HALF_BEAM,
        source=np.arange(len(ranges)),
    )


def _wall_arcs(n_poses: int, noise: np.ndarray, *, alpha: float = math.pi / 2, rho: float = 2.0):
    """A wall ``x . n(alpha) = rho`` seen perpendicularly from ``n_poses`` poses 0.25 m apart."""
    n = np.array([math.cos(alpha), math.sin(alpha)])
    t = np.array([-n[1], n[0]])
    along = 0.25 * np.arange(n_poses)
    sensors = along[:, None] * t[None, :] + 0.2 * n[None, :]
    ranges = rho - sensors @ n + noise[:n_poses]
    return _facing(sensors, np.full(n_poses, alpha), ranges)


# --------------------------------------------------------------------------- hough
def test_a_wall_seen_from_five_poses_is_one_segment_exact_within_the_noise(registries):
    rng = np.random.default_rng(3)
    sigma = 0.002
    noise = rng.normal(0, sigma, 5)
    covs = []
    for n_poses in (3, 4, 5):
        arcs = _wall_arcs(n_poses, noise)
        fs = sm.extract(arcs, "hough", registries=registries, min_votes=3, min_baseline=0.3)
        assert len(fs.segments) == 1, fs.counts()
        assert len(fs.points) == 0 and len(fs.circles) == 0
        seg = fs.segments
        err = np.array([math.remainder(seg.alpha[0] - math.pi / 2, 2 * math.pi), seg.rho[0] - 2.0])
        sd = np.sqrt(np.diag(seg.cov[0]))
        assert np.all(np.abs(err) <= 3 * sd), (err, sd)
        assert abs(seg.rho[0] - 2.0) <= 3 * sigma
        assert seg.support[0].tolist() == list(range(n_poses))
        covs.append(seg.cov[0])
    # each pose added shrinks the covariance: P_k - P_k+1 is positive semi-definite (up to
    # the change of linearisation point, 1e-4 of the trace) and the trace falls
    for before, after in itertools.pairwise(covs):
        assert np.all(np.linalg.eigvalsh(before - after) >= -1e-4 * np.trace(before))
        assert np.trace(after) < np.trace(before)


def test_a_point_target_is_one_edge_point_and_no_segment(registries):
    rng = np.random.default_rng(4)
    target = np.array([0.4, 2.0])
    sensors = np.column_stack([np.linspace(-0.6, 0.6, 5), np.zeros(5)])
    d = target - sensors
    ranges = np.linalg.norm(d, axis=1) + rng.normal(0, 0.002, 5)
    arcs = _facing(sensors, np.arctan2(d[:, 1], d[:, 0]), ranges)
    fs = sm.extract(arcs, "hough", registries=registries, min_votes=4)
    assert len(fs.segments) == 0, fs.segments.alpha
    assert len(fs.circles) == 0
    assert len(fs.points) == 1
    assert fs.points.subtypes() == ["edge"]
    err = fs.points.xy[0] - target
    assert float(err @ np.linalg.solve(fs.points.cov[0], err)) <= 13.8  # chi2(2) 99.9 %
    assert np.linalg.norm(err) < 0.02


def test_a_cylinder_is_a_circle_not_a_point(registries):
    centre, radius = np.array([0.0, 2.0]), 0.2
    ang = np.linspace(-1.0, 1.0, 9) - math.pi / 2  # sensors on an arc below the cylinder
    sensors = centre + 1.5 * np.column_stack([np.cos(ang), np.sin(ang)])
    d = centre - sensors
    ranges = np.linalg.norm(d, axis=1) - radius
    arcs = _facing(sensors, np.arctan2(d[:, 1], d[:, 0]), ranges)
    fs = sm.extract(arcs, "hough", registries=registries)
    assert len(fs.circles) == 1 and len(fs.points) == 0 and len(fs.segments) == 0
    assert np.allclose(fs.circles.center[0], centre, atol=0.005)
    assert abs(fs.circles.radius[0] - radius) < 0.005


@settings(max_examples=25, deadline=None)
@given(
    alpha=st.floats(-math.pi, math.pi),
    rho=st.floats(1.0, 3.0),
    spacing=st.floats(0.05, 0.28),  # hough splits a wall at gaps over max_gap = 0.3 m
    noise=st.lists(st.floats(-0.002, 0.002), min_size=6, max_size=6),
)
def test_hough_recovers_any_wall(alpha, rho, spacing, noise):
    n = np.array([math.cos(alpha), math.sin(alpha)])
    t = np.array([-n[1], n[0]])
    sensors = (spacing * np.arange(6))[:, None] * t + (rho - 0.9) * n
    ranges = rho - sensors @ n + np.array(noise)
    arcs = _facing(sensors, np.full(6, alpha), ranges)
    fs = sm.extract(arcs, sm.load_registries().extractors["hough"])
    assert len(fs.segments) == 1
    d_alpha = abs(math.remainder(fs.segments.alpha[0] - alpha, 2 * math.pi))
    assert d_alpha < math.radians(1.0)
    assert abs(fs.segments.rho[0] - rho) < 0.005


@settings(max_examples=50, deadline=None)
@given(
    cx=st.floats(-2, 2),
    cy=st.floats(-2, 2),
    fx=st.floats(-0.3, 0.3),
    fy=st.floats(-0.3, 0.3),
    extra=st.floats(0.2, 2.0),
    alpha=st.floats(-math.pi, math.pi),
    rho=st.floats(-3, 3),
)
def test_line_tangency_is_the_support_function_of_the_curve(cx, cy, fx, fy, extra, alpha, rho):
    """Reference: the largest ``x . m`` over a dense sampling of the whole ellipse."""
    tx = np.array([[cx - fx, cy - fy]])
    rx = np.array([[cx + fx, cy + fy]])
    focal = math.hypot(2 * fx, 2 * fy)
    path = focal + extra
    arcs = ArcSet.from_arrays(tx_xy=tx, rx_xy=rx, path=[path], phi_lo=[0.0], phi_hi=[1.0])
    res, tangent, sign = line_tangency(arcs, [0], alpha, rho)
    m = sign[0] * np.array([math.cos(alpha), math.sin(alpha)])
    a = path / 2
    b = math.sqrt(a * a - (focal / 2) ** 2)
    u = math.atan2(fy, fx) if focal > 0 else 0.0
    s = np.linspace(0, 2 * math.pi, 200001)
    pts = np.column_stack(
        [
            cx + a * np.cos(s) * math.cos(u) - b * np.sin(s) * math.sin(u),
            cy + a * np.cos(s) * math.sin(u) + b * np.sin(s) * math.cos(u),
        ]
    )
    h = float((pts @ m).max())
    assert res[0] + sign[0] * rho == pytest.approx(h, abs=1e-6)
    # the tangent point is on the curve and is where the maximum is reached
    on = np.linalg.norm(tangent[0] - tx[0]) + np.linalg.norm(tangent[0] - rx[0])
    assert on == pytest.approx(path, abs=1e-9)
    assert float(tangent[0] @ m) == pytest.approx(h, abs=1e-6)


# --------------------------------------------------------------------------- fit
def test_fit_finds_two_walls_and_the_corner_where_they_meet(registries):
    rng = np.random.default_rng(5)
    # an L whose points reach its vertex: a map sees a corner it heard
    wall1 = np.column_stack([np.linspace(0.0, 3.0, 150), np.zeros(150)])
    wall2 = np.column_stack([np.zeros(125), np.linspace(0.02, 2.5, 125)])
    pts = np.concatenate([wall1, wall2]) + rng.normal(0, 0.003, (275, 2))
    m = sm.Map(coords=pts, provenance=sm.Provenance(method="by-hand"))
    fs = sm.extract(m, "fit", registries=registries)
    assert len(fs.segments) == 2
    # rho is 0 for both walls, so the normal may point either way: compare mod 180 degrees
    assert sorted((np.round(np.degrees(fs.segments.alpha)) % 180).tolist()) == [0.0, 90.0]
    assert len(fs.points) == 1
    assert np.linalg.norm(fs.points.xy[0]) < 0.02
    assert fs.points.subtypes() == ["unknown"]  # no readings: no side to tell from
    assert fs.provenance.source == "map:by-hand" and fs.provenance.support == "points"
    # with the robot inside the angle the vertex is a concave corner
    ctx = sm.ExtractorContext(readings=_readings_at([[1.0, 1.0]]))
    fs = sm.extract(m, "fit", registries=registries, context=ctx)
    assert fs.points.subtypes() == ["corner"]


def _two_walls(start: float, seed: int = 5) -> sm.Map:
    """Points of walls y = 0 (x from ``start`` to 2.5) and x = 0 (y from ``start`` to 2.5)."""
    rng = np.random.default_rng(seed)
    n = 100
    t = np.linspace(start, 2.5, n)
    pts = np.concatenate([np.column_stack([t, np.zeros(n)]), np.column_stack([np.zeros(n), t])])
    return sm.Map(
        coords=pts + rng.normal(0, 0.003, pts.shape), provenance=sm.Provenance(method="x")
    )


def test_fit_builds_no_vertex_where_two_walls_end_a_metre_apart(registries):
    # the walls' ends are 0.75 m from their lines' crossing, 1.06 m from each other, and no
    # map point is there: extending both lines to meet is a guess the data do not make
    ctx = sm.ExtractorContext(readings=_readings_at([[1.0, 1.0]]))
    fs = sm.extract(_two_walls(0.75), "fit", registries=registries, context=ctx)
    assert len(fs.segments) == 2 and len(fs.points) == 0
    # the same walls drawn up to the vertex make the corner
    fs = sm.extract(_two_walls(0.0), "fit", registries=registries, context=ctx)
    assert fs.points.subtypes() == ["corner"] and np.linalg.norm(fs.points.xy[0]) < 0.02


def test_fit_calls_a_vertex_seen_from_outside_both_walls_an_edge(registries):
    # each wall is seen from the side away from the other: a convex edge
    ctx = sm.ExtractorContext(readings=_readings_at([[1.0, -1.0], [-1.0, 1.0]]))
    fs = sm.extract(_two_walls(0.0), "fit", registries=registries, context=ctx)
    assert fs.points.subtypes() == ["edge"] and np.linalg.norm(fs.points.xy[0]) < 0.02


def test_fit_builds_no_vertex_when_one_wall_faces_the_other_and_one_turns_away(registries):
    # y = 0 is seen from below (the other wall is behind it), x = 0 from the right (the
    # other wall is in front of it): no corner or edge the two walls can make
    ctx = sm.ExtractorContext(readings=_readings_at([[1.25, -0.5], [0.5, 1.25]]))
    fs = sm.extract(_two_walls(0.0), "fit", registries=registries, context=ctx)
    assert len(fs.segments) == 2 and len(fs.points) == 0


def _readings_at(xy: list[list[float]]) -> sm.Readings:
    sensors = sm.SensorArray.preset("nomad200-front3")
    n = len(xy)
    pose = np.column_stack([np.asarray(xy, dtype=float), np.zeros(n)])
    return sm.Readings.from_robot(
        sensors=sensors,
        t=np.arange(n, dtype=float),
        tx=np.zeros(n, int),
        rx=np.zeros(n, int),
        pose=pose,
        path=np.full(n, 2.0),
    )


def test_landmarks_become_edge_points():
    lm = sm.Landmarks(xy=[[1.0, 2.0]], cov=np.eye(2)[None] * 1e-4, hits=[4])
    pts = Points.from_landmarks(lm)
    assert pts.subtypes() == ["edge"] and np.allclose(pts.cov, lm.cov)


# --------------------------------------------------------------------------- environment
def _room_with_recess_and_pillars() -> shapely.Polygon:
    outer = [(0, 0), (6, 0), (6, 4), (4, 4), (4, 5), (2, 5), (2, 4), (0, 4)]
    cylinder = shapely.Point(3.0, 1.5).buffer(0.3, quad_segs=32).exterior.coords
    square = [(4.8, 1.8), (5.2, 1.8), (5.2, 2.2), (4.8, 2.2)]
    return shapely.Polygon(outer, holes=[list(cylinder), square])


def test_environment_features_of_a_room_with_a_recess_and_pillars():
    room = _room_with_recess_and_pillars()
    gx, gy = np.meshgrid(np.linspace(0.3, 5.7, 19), np.linspace(0.3, 4.7, 15))
    obs = np.column_stack([gx.ravel(), gy.ravel()])
    obs = obs[shapely.contains(room, shapely.points(obs))]
    env = environment_features(room, observers=obs).features
    # 8 walls of the room (4 of them around the recess) + 4 faces of the square pillar
    assert len(env.segments) == 12
    assert np.allclose(
        sorted(np.round(env.segments.length, 6)), sorted([6, 4, 2, 1, 2, 1, 2, 4] + [0.4] * 4)
    )
    sub = env.points.subtypes()
    corners = {tuple(p) for p, s in zip(env.points.xy.round(6).tolist(), sub) if s == "corner"}
    edges = {tuple(p) for p, s in zip(env.points.xy.round(6).tolist(), sub) if s == "edge"}
    assert corners == {(0, 0), (6, 0), (6, 4), (4, 5), (2, 5), (0, 4)}
    assert edges == {(4, 4), (2, 4), (4.8, 1.8), (5.2, 1.8), (5.2, 2.2), (4.8, 2.2)}
    assert len(env.circles) == 1
    assert np.allclose(env.circles.center[0], [3.0, 1.5], atol=1e-9)
    assert env.circles.radius[0] == pytest.approx(0.3, abs=1e-9)


def test_environment_features_keep_only_what_the_reference_saw():
    room = shapely.LineString([(0, 3), (0, 0), (4, 0)])
    truth = shapely.LineString([(0, 2), (0, 0), (3, 0)])  # saw 2 m of one wall, 3 m of the other
    env = environment_features(room, observers=[[1.0, 1.0]], truth=truth).features
    assert sorted(np.round(env.segments.length, 6).tolist()) == [2.0, 3.0]
    assert env.points.subtypes() == ["corner"]  # the free ends were not seen


@settings(max_examples=25, deadline=None)
@given(
    w=st.floats(2.0, 8.0),
    h=st.floats(2.0, 8.0),
    cuts=st.sets(st.integers(1, 3), max_size=3),
    flip=st.booleans(),
)
def test_environment_features_join_line_strings_that_meet_end_to_end(w, h, cuts, flip):
    # a room drawn as one open polyline, or cut into several line strings at its vertices
    # (as the replicas cut off the window's glass): the same walls and vertices, since the
    # simulator merges coincident end points into one vertex
    pts = [(0.0, 0.6 * h), (0.0, 0.0), (w, 0.0), (w, h), (0.3 * w, h)]
    whole = shapely.LineString(pts)
    bounds = [0, *sorted(cuts), len(pts) - 1]
    parts = [pts[i : j + 1] for i, j in itertools.pairwise(bounds)]
    if flip:
        parts = [p[::-1] for p in parts]
    split = shapely.MultiLineString(parts)
    obs = [[0.5 * w, 0.5 * h]]
    one = environment_features(whole, observers=obs).features
    many = environment_features(split, observers=obs).features
    assert len(many.segments) == len(one.segments) == 4

    def key(fs):
        return sorted(
            (round(x, 6), round(y, 6), s)
            for (x, y), s in zip(fs.points.xy.tolist(), fs.points.subtypes())
        )

    assert key(many) == key(one)
    assert [s for *_, s in key(one)].count("corner") == 3  # (0,0), (w,0), (w,h); two free ends


@settings(max_examples=25, deadline=None)
@given(
    width=st.floats(0.05, 0.3),
    pitch=st.floats(0.05, 0.3),
    angle=st.floats(0.2, math.pi - 0.2),
    gap=st.floats(0.03, 0.3),
)
def test_a_shade_is_one_wall_along_its_slats_front_ends(width, pitch, angle, gap):
    from sonarmap.sim.shade import Shade, shade_slats

    assume(gap > 0.5 * width * math.sin(angle) + 0.01)  # the slats hang clear of the glass
    glass = shapely.LineString([(0, 0), (4, 0)])
    shade = Shade(start=(0.0, gap), end=(4.0, gap), slat_width=width, pitch=pitch, angle=angle)
    slats = shade_slats(shade)
    env = environment_features(
        shapely.GeometryCollection([glass, slats]), observers=[[2.0, 1.0], [1.0, 1.2]]
    )
    seg = env.features.segments
    # the glass and the shade: two walls; no slat is a wall, no slat end a vertex
    assert len(seg) == 2
    k = int(np.argmax(seg.rho))
    front = gap + 0.5 * width * abs(math.sin(angle))  # the slats' ends on the room's side
    assert seg.rho[k] == pytest.approx(front, abs=1e-9)
    assert abs(math.cos(seg.alpha[k])) < 1e-9
    ends = np.asarray(shapely.get_coordinates(slats))
    assert seg.length[k] == pytest.approx(np.ptp(ends[:, 0]), abs=1e-9)
    # vertices: at most the glass's free ends (where the slats do not hide them)
    assert len(env.features.points) <= 2 and np.all(env.features.points.xy[:, 1] == 0)
    n = len(slats.geoms)
    assert len(env.optional.segments) == n and len(env.optional.points) == 2 * n


def test_optional_features_count_as_correct_but_are_not_required():
    room = shapely.MultiLineString([[(0, 3), (0, 0)], [(0, 0), (4, 0)]])
    truth = shapely.LineString([(0, 3), (0, 0)])  # the reference saw only the left wall
    env = environment_features(room, observers=[[1.0, 1.0]], truth=truth)
    assert len(env.features.segments) == 1 and len(env.optional.segments) == 1
    glass = Segments.from_endpoints([[0.5, 0.01]], [[3.5, 0.01]])
    nowhere = Segments.from_endpoints([[0.5, 2.0]], [[3.5, 2.0]])
    left = Segments.from_endpoints([[0.01, 0.2]], [[0.01, 2.8]])
    prov = FeatureProvenance(extractor="x")

    def score(*segs):
        fs = FeatureSet(
            provenance=prov,
            segments=Segments.from_endpoints(
                np.concatenate([x.a for x in segs]), np.concatenate([x.b for x in segs])
            ),
        )
        return evaluate_features(
            fs,
            None,
            truth_features=env.features,
            optional_features=env.optional,
            rule=MatchRule(min_length=0),
        ).kinds["segment"]

    k = score(left, glass)
    assert (k.precision, k.recall, k.n_true) == (1.0, 1.0, 1)  # the glass is really there
    k = score(glass)
    assert (k.precision, k.recall) == (1.0, 0.0)  # ... but finding it is not finding the wall
    k = score(left, nowhere)
    assert (k.precision, k.recall) == (0.5, 1.0)


def test_evaluate_features_of_the_truth_itself_is_perfect():
    room = _room_with_recess_and_pillars()
    obs = [[1.0, 1.0], [3.0, 4.5], [5.5, 3.0], [5.5, 1.0], [4.5, 2.0], [5.0, 2.6], [5.0, 1.4]]
    truth = environment_features(room, observers=obs).features
    sc = evaluate_features(truth, None, truth_features=truth, rule=MatchRule(min_length=0))
    for kind in ("segment", "point", "corner", "edge", "circle"):
        k = sc.kinds[kind]
        assert k.precision == 1.0 and k.recall == 1.0, kind
    assert sc.kinds["segment"].errors["orientation_deg"] == 0
    assert sc.kinds["segment"].errors["endpoint_cm"] == 0


def test_evaluate_features_measures_offset_orientation_and_nees():
    true = FeatureSet(
        provenance=FeatureProvenance(extractor="truth"),
        segments=Segments.from_endpoints([[0, 1]], [[2, 1]]),
    )
    shifted = Segments.from_endpoints(
        [[0, 1.01]], [[2, 1.01 + 2 * math.tan(math.radians(1))]], cov=[np.diag([1e-4, 1e-4])]
    )
    found = FeatureSet(provenance=FeatureProvenance(extractor="x"), segments=shifted)
    k = evaluate_features(found, None, truth_features=true).kinds["segment"]
    assert k.precision == 1 and k.recall == 1
    assert k.errors["orientation_deg"] == pytest.approx(1.0, abs=1e-9)
    mid_offset = 1.01 + math.tan(math.radians(1)) - 1
    assert k.errors["offset_cm"] == pytest.approx(100 * mid_offset, abs=1e-9)
    assert k.nees > 0


def test_a_run_without_environment_cannot_be_scored():
    run = sm.Run.from_readings(_readings_at([[0.0, 0.0], [0.1, 0.0]]), name="rec")
    fs = FeatureSet(provenance=FeatureProvenance(extractor="x"))
    with pytest.raises(sm.SonarmapError, match="no environment"):
        evaluate_features(fs, run)


# --------------------------------------------------------------------------- exchange
def _example_set() -> FeatureSet:
    return FeatureSet(
        provenance=FeatureProvenance(extractor="hough", params={"gate": 0.03}, source="arcs"),
        segments=Segments.from_endpoints(
            [[0.0, 0.0], [1.0, 1.0]],
            [[2.0, 0.0], [1.0, 3.0]],
            cov=[np.diag([1e-5, 2e-6]), np.diag([3e-5, 4e-6])],
            support=[[1, 2, 3], [4]],
        ),
        points=Points(xy=[[2.0, 0.0]], subtype=["corner"], cov=[np.eye(2) * 1e-4], support=[[7]]),
        circles=sm.Circles(center=[[3.0, 3.0]], radius=[0.15], cov=[np.eye(3) * 1e-6]),
    )


def _check_rfc7946(doc: dict) -> None:
    """The structure RFC 7946 prescribes (sections 3.1-3.3), for the geometries we write."""
    assert doc["type"] == "FeatureCollection"  # 3.3
    assert isinstance(doc["features"], list)
    assert "crs" not in doc  # removed in RFC 7946 (section 4)

    def position(p):  # 3.1.1: two or three numbers, no NaN
        assert isinstance(p, list) and len(p) in (2, 3)
        assert all(isinstance(v, float | int) and math.isfinite(v) for v in p)

    for f in doc["features"]:
        assert f["type"] == "Feature"  # 3.2
        assert "geometry" in f and "properties" in f
        assert isinstance(f["properties"], dict)
        g = f["geometry"]
        if g["type"] == "Point":  # 3.1.2
            position(g["coordinates"])
        elif g["type"] == "LineString":  # 3.1.4: two or more positions
            assert len(g["coordinates"]) >= 2
            for p in g["coordinates"]:
                position(p)
        else:
            raise AssertionError(f"unexpected geometry {g['type']}")
        assert f["properties"]["kind"] in ("segment", "point", "circle")
        assert "covariance" in f["properties"] and "support" in f["properties"]
        assert "extractor" in f["properties"]
        if f["properties"]["kind"] == "point":
            assert f["properties"]["subtype"] in POINT_SUBTYPES
        if f["properties"]["kind"] == "circle":
            assert g["type"] == "Point" and f["properties"]["radius_m"] > 0


def _same(a: FeatureSet, b: FeatureSet) -> None:
    for name in ("a", "b", "alpha", "rho", "cov"):
        assert np.array_equal(getattr(a.segments, name), getattr(b.segments, name)), name
    for name in ("xy", "subtype", "cov"):
        assert np.array_equal(getattr(a.points, name), getattr(b.points, name)), name
    for name in ("center", "radius", "cov"):
        assert np.array_equal(getattr(a.circles, name), getattr(b.circles, name)), name
    for x, y in (
        (a.segments.support, b.segments.support),
        (a.points.support, b.points.support),
        (a.circles.support, b.circles.support),
    ):
        assert [s.tolist() for s in x] == [s.tolist() for s in y]
    assert a.provenance == b.provenance


def test_geojson_is_rfc7946_and_reads_back_into_the_same_set(tmp_path):
    fs = _example_set()
    doc = features_to_geojson(fs)
    _check_rfc7946(doc)
    path = tmp_path / "f.geojson"
    write_features(fs, path)
    _check_rfc7946(json.loads(path.read_text()))
    _same(read_features(path), fs)
    _same(features_from_geojson(doc), fs)


def test_native_file_reads_back_and_csv_has_one_row_per_feature(tmp_path):
    fs = _example_set()
    write_features(fs, tmp_path / "f.features.npz")
    _same(read_features(tmp_path / "f.features.npz"), fs)
    write_features(fs, tmp_path / "f.csv")
    rows = (tmp_path / "f.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + len(fs)
    assert rows[0].startswith("kind,subtype,")


def test_malformed_geojson_names_the_feature():
    doc = features_to_geojson(_example_set())
    del doc["features"][2]["properties"]["covariance"]
    with pytest.raises(sm.FormatError, match=r"features\[2\]"):
        features_from_geojson(doc)


# --------------------------------------------------------------------------- plugins, CLI
def _cli(*args: str, pythonpath: Path | None = None):
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(pythonpath), env.get("PYTHONPATH", "")])
    return subprocess.run(
        [sys.executable, "-m", "sonarmap", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )


def test_a_third_party_extractor_is_discovered_and_runs_from_the_cli(tmp_path):
    res = _cli("extractors", "--json", pythonpath=DATA / "extractorplugin")
    assert res.returncode == 0, res.stderr
    rows = {r["name"]: r for r in json.loads(res.stdout)}
    assert {"hough", "fit", "nearest_demo"} <= set(rows)
    assert rows["nearest_demo"]["provider"] == "plugin 'extractordemo'"
    assert rows["nearest_demo"]["input"] == "arcs"
    out = tmp_path / "demo.geojson"
    res = _cli(
        "features",
        "corner-90",
        "--extractor",
        "nearest_demo",
        "--set",
        "scale=1",
        "-o",
        str(out),
        "--json",
        pythonpath=DATA / "extractorplugin",
    )
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert [f["properties"]["extractor"] for f in doc["features"]["features"]] == ["nearest_demo"]
    assert {r["kind"] for r in doc["scores"]} >= {"segment", "point", "circle"}
    assert read_features(out).provenance.extractor == "nearest_demo"


def test_features_cli_errors_are_one_line(tmp_path):
    # every one a usage error: exit 2, one line, before any simulation
    res = run_cli("features", "corner-90", "--extractor", "fit")
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0 and "--from-map" in res.stderr
    res = run_cli("features", "corner-90", "--extractor", "nope")
    assert res.returncode == 2 and "no extractor named 'nope'" in res.stderr
    res = run_cli("features", "corner-90", "-o", str(tmp_path / "x.txt"))
    assert res.returncode == 2 and "suffix" in res.stderr
    assert not (tmp_path / "x.txt").exists()
    res = run_cli("features", "corner-90", "--set", "gate=-1")
    assert res.returncode == 2 and "gate" in res.stderr and "Traceback" not in res.stderr


def test_clustered_covariance_is_consistent_when_errors_share_a_cluster():
    # a line y = a + b t fitted to 12 clusters of 40 readings; each cluster shares one
    # error (sd 5 mm) on top of its readings' own noise (sd 1 mm): the readings' own
    # covariance is far too small, the cluster-robust one about right (NEES ~ 2)
    from sonarmap_plugins.hough import _clustered_cov

    rng = np.random.default_rng(11)
    t = np.linspace(-2.0, 2.0, 480)
    cluster = np.repeat(np.arange(12), 40)
    jac = np.column_stack([np.ones_like(t), t])
    nees_iid, nees_cl = [], []
    for _ in range(300):
        err = rng.normal(0, 0.005, 12)[cluster] + rng.normal(0, 0.001, t.size)
        x, *_ = np.linalg.lstsq(jac, err, rcond=None)
        res = err - jac @ x
        iid = np.linalg.inv(jac.T @ jac) * (res @ res) / (t.size - 2)
        cl = _clustered_cov(jac, res, cluster)
        nees_iid.append(x @ np.linalg.solve(iid, x))
        nees_cl.append(x @ np.linalg.solve(cl, x))
    assert np.mean(nees_iid) > 20
    # chi-square with 2 degrees of freedom: mean 2, median 1.39 (12 clusters estimate
    # the covariance loosely and somewhat low, which fattens the tail: 1.8 and 3.8 here,
    # against 118 for the readings' own covariance)
    assert 1.0 < np.median(nees_cl) < 2.2 and np.mean(nees_cl) < 5.0
    assert _clustered_cov(jac, res, np.zeros(t.size, dtype=np.int64)) is None  # one cluster


# --------------------------------------------------------------------------- rcd
REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("scenario", ["corner-90", "corner-30"])
def test_rcd_tells_a_corner_from_a_plane(registries, scenario):
    vertex = np.array([0.0, 1.25])
    fs = sm.extract(sm.simulate(scenario), "rcd", registries=registries)
    near = np.linalg.norm(fs.points.xy - vertex, axis=1) < 0.10  # the matching radius
    assert near.sum() == 1 and fs.points.subtypes()[int(np.argmax(near))] == "corner"
    plane = sm.extract(
        sm.simulate(str(REPO / "benchmarks" / "scenarios" / "plane-rotate.toml")),
        "rcd",
        registries=registries,
    )
    assert np.all(np.linalg.norm(plane.points.xy - vertex, axis=1) > 0.10)
    ahead = np.abs(np.abs(plane.segments.alpha) - math.pi / 2) < math.radians(3)
    assert ahead.sum() == 1 and abs(plane.segments.rho[ahead][0] - 1.25) < 0.01


def _two_sweeps(target: np.ndarray, positions: np.ndarray, offset: float) -> ArcSet:
    """A sensor sweeping +- 7 degrees about a heading ``offset`` off the target's bearing,
    at each position in turn: one RCD per position, its central heading off the target."""
    tx, lo, hi = [], [], []
    for pos in positions:
        d = target - pos
        bearing = math.atan2(d[1], d[0])
        for h in bearing + offset + np.radians(np.linspace(-7, 7, 15)):
            tx.append(pos)
            lo.append(h - HALF_BEAM)
            hi.append(h + HALF_BEAM)
    tx_xy = np.array(tx)
    ranges = np.linalg.norm(target - tx_xy, axis=1)
    return ArcSet.from_arrays(
        tx_xy=tx_xy, path=2 * ranges, phi_lo=lo, phi_hi=hi, source=np.arange(len(tx_xy))
    )


def test_rcd_graph_groups_join_the_rcds_of_one_reflector(registries):
    # two sweeps of one point from 1.2 m apart, each RCD's central heading 8 degrees off
    # it: their observations are 0.28 m off the target, on either side, so distance
    # grouping (0.10 m) keeps them apart; their arcs cross at the target (28 degrees)
    target = np.array([0.0, 2.0])
    arcs = _two_sweeps(target, np.array([[-0.5, 0.0], [0.7, 0.1]]), math.radians(8))
    apart = sm.extract(arcs, "rcd", registries=registries)
    assert len(apart.points) == 2
    assert np.all(np.linalg.norm(apart.points.xy - target, axis=1) > 0.1)
    joined = sm.extract(arcs, "rcd", registries=registries, groups="graph")
    assert len(joined.points) == 1 and len(joined.segments) == 0
    assert np.linalg.norm(joined.points.xy[0] - target) < 0.01
    assert sorted(joined.points.support[0].tolist()) == list(range(len(arcs)))


# --------------------------------------------------------------------------- contour, ray error
def test_contour_follows_a_curved_surface(registries):
    rng = np.random.default_rng(6)
    t = np.linspace(math.radians(40), math.radians(140), 300)
    wall = 2.0 + 0.1 * np.cos(3 * t)  # a wavy surface about the origin
    pts = np.column_stack([wall * np.cos(t), wall * np.sin(t)]) + rng.normal(0, 0.003, (300, 2))
    m = sm.Map(coords=pts, provenance=sm.Provenance(method="by-hand"))
    fs = sm.extract(m, "contour", registries=registries, vantage="0,0")
    assert len(fs.segments) > 10 and len(fs.points) == 0
    ends = np.concatenate([fs.segments.a, fs.segments.b])
    theta = np.arctan2(ends[:, 1], ends[:, 0])
    assert np.all(np.abs(np.linalg.norm(ends, axis=1) - (2.0 + 0.1 * np.cos(3 * theta))) < 0.01)
    assert np.all(np.isfinite(fs.segments.cov)) and np.all(fs.segments.cov[:, 1, 1] > 0)


def test_ray_error_is_zero_for_the_truth_and_the_cap_for_nothing():
    run = sm.simulate("corner-90")
    perfect = ray_error(run.truth, run)
    assert perfect == {"ray_error_m": 0.0, "mae_m": 0.0, "cdr_o": 1.0}
    blank = ray_error(shapely.GeometryCollection(), run, cap=0.1)
    full_share = 1 - blank["cdr_o"]  # every full ray is missed, every empty one is right
    assert blank["ray_error_m"] == pytest.approx(0.1 * full_share)
    assert math.isnan(blank["mae_m"])


def test_a_duplicate_extractor_name_names_both_providers():
    class One:
        @sm.hookimpl
        def sonarmap_register_extractors(self, extractors):
            extractors.add(sm.load_registries().extractors["hough"])

    pm = sm.plugin_manager(plugins=[One()])
    with pytest.raises(sm.RegistryError, match=r"extractor 'hough' is registered twice: by "):
        sm.load_registries(pm)


def test_an_extractor_on_the_wrong_input_is_one_clear_error(registries):
    arcs = _wall_arcs(5, np.zeros(5))
    with pytest.raises(sm.SonarmapError, match="works on map"):
        sm.extract(arcs, "fit", registries=registries)
    with pytest.raises(sm.SonarmapError, match="from-map"):
        sm.extract(sm.simulate("corner-90"), "fit", registries=registries)


def test_the_arc_graph_is_built_once_and_shared(registries):
    from sonarmap.compare import context_for
    from sonarmap.graph import ArcGraph

    run = sm.simulate("corner-90")
    arcs = sm.arcs_from_readings(run.readings)
    method_ctx = context_for(run, arcs=arcs)
    extractor_ctx = sm.ExtractorContext.of(arcs=arcs, readings=run.readings)
    assert method_ctx.graph is extractor_ctx.graph is ArcGraph.of(arcs)
    assert method_ctx.graph.table() is extractor_ctx.graph.table()


def test_hough_point_candidates_from_the_graph(registries):
    rng = np.random.default_rng(4)
    target = np.array([0.4, 2.0])
    sensors = np.column_stack([np.linspace(-0.6, 0.6, 5), np.zeros(5)])
    d = target - sensors
    ranges = np.linalg.norm(d, axis=1) + rng.normal(0, 0.002, 5)
    arcs = _facing(sensors, np.arctan2(d[:, 1], d[:, 0]), ranges)
    fs = sm.extract(arcs, "hough", registries=registries, min_votes=4, points="graph")
    assert len(fs.points) == 1 and len(fs.segments) == 0
    assert np.linalg.norm(fs.points.xy[0] - target) < 0.02


@pytest.mark.parametrize("suffix", [".bag", ".mcap"])
def test_features_as_a_marker_array_bag(tmp_path, suffix):
    from rosbags.highlevel import AnyReader

    path = tmp_path / f"features{suffix}"
    write_features(_example_set(), path)
    with AnyReader([path]) as reader:
        msgs = [(c.topic, reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages()]
    assert [t for t, _ in msgs] == ["/sonarmap/features"]
    markers = {(m.ns, m.type): m for m in msgs[0][1].markers}
    assert len(markers[("segments", 5)].points) == 4  # LINE_LIST: two points per segment
    assert len(markers[("corner", 7)].points) == 1  # SPHERE_LIST
    cyl = markers[("circles", 3)]  # CYLINDER
    assert (cyl.pose.position.x, cyl.pose.position.y, cyl.scale.x) == (3.0, 3.0, 0.3)
    assert {m.header.frame_id for m in markers.values()} == {"map"}


def test_an_extractor_that_crashes_is_one_error_naming_it():
    class Broken:
        name, input = "broken", "arcs"

        def default_config(self):
            return None

        def extract(self, arcs, config, *, context):
            return 1 / 0

    with pytest.raises(sm.SonarmapError, match="extractor 'broken' failed: ZeroDivisionError"):
        sm.extract(_wall_arcs(3, np.zeros(3)), Broken())


@settings(max_examples=20, deadline=None)
@given(
    cx=st.floats(-1.0, 1.0),
    cy=st.floats(1.5, 3.0),
    radius=st.sampled_from([0.0, 0.1, 0.2, 0.35]),
    spread=st.floats(0.3, 1.2),
    seeds=st.lists(
        st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.sampled_from([0.0, 0.1, 0.2])),
        min_size=1,
        max_size=12,
    ),
)
def test_hough_batch_screen_agrees_with_the_one_at_a_time_refinement(cx, cy, radius, spread, seeds):
    # the batched screen decides, for many peaks at once, what _refine_point + _grouped decide
    # one at a time; a disagreement would change which features hough keeps
    from sonarmap_plugins import hough as hg

    centre = np.array([cx, cy])
    ang = np.linspace(-spread, spread, 11) - math.pi / 2
    sensors = centre + 1.5 * np.column_stack([np.cos(ang), np.sin(ang)])
    d = centre - sensors
    arcs = _facing(sensors, np.arctan2(d[:, 1], d[:, 0]), np.linalg.norm(d, axis=1) - radius)
    config = hg.HoughConfig()
    xy0 = centre + np.array([[s[0], s[1]] for s in seeds])
    r0 = np.array([s[2] for s in seeds])
    free = np.arange(len(arcs))
    pos_id = hg._position_ids(arcs.tx_xy, config.pose_spacing)
    pairs = hg._Pairs(arcs, free, config.beam_slack)
    screen, _ = hg._screen_points(arcs, pairs, pos_id, xy0, r0, config)
    ex = hg.Hough()
    for k in range(len(seeds)):
        found = ex._refine_point(arcs, free, xy0[k], float(r0[k]), config)
        one = found is not None and hg._grouped(arcs, found[1], config)
        assert bool(screen[k]) == one, (k, seeds[k])
