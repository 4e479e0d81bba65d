"""Directions of interest: fixed, per-pose, line-of-sight and estimated rays (sonarmap.doi)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_strategies import SMALL, arc_sets
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from sonarmap.arcs import ArcSet
from sonarmap.doi import (
    DOI_KINDS,
    Rays,
    estimated_rays,
    fixed_rays,
    los_rays,
    make_rays,
    pose_rays,
)
from sonarmap.grid import GridSpec, ray_cells, vote_grid
from sonarmap.readings import Readings, SensorArray, wrap_angle

SETTINGS = settings(max_examples=50, deadline=None)


def cells_of(spec: GridSpec, rays: Rays, k: int) -> list[tuple[int, int]]:
    rc = ray_cells(spec, rays)
    sl = slice(int(rc.offsets[k]), int(rc.offsets[k + 1]))
    return list(zip(rc.row[sl].tolist(), rc.col[sl].tolist()))


SPEC = GridSpec.from_bounds((-1.5, -0.5, 1.5, 2.5), 0.01)  # the curved-surface grid, 300 x 300

# ---------------------------------------------------------------------------- fixed


def test_fixed_plus_y_rays_are_the_columns() -> None:
    rays = fixed_rays(SPEC, math.pi / 2)
    rows, cols = SPEC.shape
    assert rays.kind == "fixed" and len(rays) == cols == 300
    x, _ = SPEC.xy(np.zeros(cols), np.arange(cols))
    np.testing.assert_array_equal(rays.origins[:, 0], x)  # bottom edge centre of column k
    np.testing.assert_array_equal(rays.origins[:, 1], SPEC.origin[1])
    rc = ray_cells(SPEC, rays)
    np.testing.assert_array_equal(np.diff(rc.offsets), rows)
    np.testing.assert_array_equal(rc.col, np.repeat(np.arange(cols), rows))
    np.testing.assert_array_equal(rc.row, np.tile(np.arange(rows), cols))


def test_fixed_rays_along_the_other_axes() -> None:
    spec = GridSpec(origin=(0.25, -1.0), resolution=0.5, shape=(3, 4))
    rows, cols = spec.shape
    east = fixed_rays(spec, 0.0)
    assert len(east) == rows
    for k in range(rows):
        assert cells_of(spec, east, k) == [(k, c) for c in range(cols)]
    west = fixed_rays(spec, math.pi)
    for k in range(rows):
        assert cells_of(spec, west, k) == [(k, c) for c in reversed(range(cols))]
    south = fixed_rays(spec, -math.pi / 2)
    assert len(south) == cols
    for k in range(cols):
        assert cells_of(spec, south, k) == [(r, k) for r in reversed(range(rows))]


@SETTINGS
@given(
    angle=st.floats(-math.pi, math.pi),
    rows=st.integers(1, 25),
    cols=st.integers(1, 25),
    res=st.sampled_from([0.01, 0.1, 0.3]),
)
def test_fixed_rays_cover_the_grid_one_cell_apart(
    angle: float, rows: int, cols: int, res: float
) -> None:
    spec = GridSpec(origin=(-0.37, 0.11), resolution=res, shape=(rows, cols))
    rays = fixed_rays(spec, angle)
    assert np.allclose(wrap_angle(rays.angles - angle), 0.0)
    rc = ray_cells(spec, rays)
    assert np.all(np.diff(rc.offsets) > 0), "every ray crosses the grid"
    covered = np.zeros(spec.shape, dtype=bool)
    covered[rc.row, rc.col] = True
    assert covered.all(), "the family covers every cell"
    # Parallel lines, exactly one cell apart across the direction, origins on the grid edge.
    normal = np.array([-math.sin(angle), math.cos(angle)])
    offsets = rays.origins @ normal
    if len(rays) > 1:
        np.testing.assert_allclose(np.abs(np.diff(offsets)), res, rtol=1e-6)
    xmin, ymin, xmax, ymax = spec.bounds
    tol = 1e-9 * (1 + abs(xmin) + abs(xmax) + abs(ymin) + abs(ymax))
    ox, oy = rays.origins[:, 0], rays.origins[:, 1]
    on_edge = (np.abs(ox - xmin) < tol) | (np.abs(ox - xmax) < tol)
    on_edge |= (np.abs(oy - ymin) < tol) | (np.abs(oy - ymax) < tol)
    assert on_edge.all()


# ---------------------------------------------------------------------------- per pose


@st.composite
def paths(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    n = draw(st.integers(1, 12))
    steps = draw(hnp.arrays(np.float64, (n, 2), elements=st.floats(-0.12, 0.12)))
    still = draw(hnp.arrays(bool, (n, 1)))  # a pose that does not move (turns on the spot)
    origins = np.cumsum(np.where(still, 0.0, steps), axis=0)
    angles = draw(hnp.arrays(np.float64, n, elements=st.floats(-math.pi, math.pi)))
    return origins, angles


@SETTINGS
@given(paths(), st.sampled_from([0.01, 0.02, 0.05]))
# found by the drawn floats: a pose repeated later on the path (here turning back on the spot)
@example((np.zeros((3, 2)), np.array([1.0, 0.0, 1.0])), 0.01)
def test_pose_rays_are_dense_along_the_path(
    path: tuple[np.ndarray, np.ndarray], res: float
) -> None:
    origins, angles = path
    spec = GridSpec.from_bounds((-2.0, -2.0, 2.0, 2.0), res)
    rays = pose_rays(origins, angles, spec=spec)
    assert rays.kind == "wall"
    gaps = np.linalg.norm(np.diff(rays.origins, axis=0), axis=1)
    assert np.all(gaps <= res * (1 + 1e-9))
    # Every pose is a ray (in order), and in between the angle turns the short way.
    same = [np.all(rays.origins == o, axis=1) & (rays.angles == wrap_angle(a))
            for o, a in zip(origins, angles)]  # fmt: skip
    # each pose's ray, searched from the previous pose's on (a pose may repeat an earlier one)
    idx: list[int] = []
    for hit in same:
        later = np.flatnonzero(hit[idx[-1] if idx else 0 :]) + (idx[-1] if idx else 0)
        assert later.size, "a pose has no ray at or after the previous pose's"
        idx.append(int(later[0]))
    for i in range(len(idx) - 1):
        turn = wrap_angle(angles[i + 1] - angles[i])
        between = wrap_angle(rays.angles[idx[i] : idx[i + 1] + 1] - angles[i])
        if turn >= 0:
            assert np.all((between >= -1e-9) & (between <= turn + 1e-9))
        else:
            assert np.all((between <= 1e-9) & (between >= turn - 1e-9))


def test_pose_rays_interpolate_angles_across_pi() -> None:
    spec = GridSpec.from_bounds((-1.0, -1.0, 1.0, 1.0), 0.1)
    rays = pose_rays([[0.0, 0.0], [0.2, 0.0]], np.radians([179.0, -179.0]), spec=spec)
    assert len(rays) == 3
    assert abs(abs(rays.angles[1]) - math.pi) < 1e-9  # through 180 degrees, not through 0
    np.testing.assert_allclose(rays.origins[1], [0.1, 0.0])


def test_pose_rays_drop_repeats_and_rays_off_the_grid() -> None:
    spec = GridSpec.from_bounds((0.0, 0.0, 1.0, 1.0), 0.1)
    rays = pose_rays([[0.5, 0.5], [0.5, 0.5], [5.0, 5.0]], [0.0, 0.0, 0.0], spec=spec, kind="x")
    assert rays.kind == "x"
    assert np.all(np.diff(ray_cells(spec, rays).offsets) > 0)
    assert len(rays) < 2 + math.ceil(math.hypot(4.5, 4.5) / 0.1)
    assert np.all(rays.origins[:, 0] <= 1.0)  # the ones beyond the grid, pointing away, went
    with pytest.raises(ValueError, match="origins"):
        pose_rays([[0.0, 0.0, 0.0]], [0.0], spec=spec)
    with pytest.raises(ValueError, match="angles"):
        pose_rays([[0.0, 0.0]], [0.0, 1.0], spec=spec)


# ---------------------------------------------------------------------------- line of sight


def _readings(pose: np.ndarray, path: np.ndarray, tx: np.ndarray) -> Readings:
    n = pose.shape[0]
    return Readings.from_robot(
        sensors=SensorArray.preset("nomad200-front3"),
        t=np.arange(n) * 0.04,
        tx=tx,
        rx=tx,
        pose=pose,
        path=path,
    )


def test_los_rays_one_per_valid_reading_deduplicated() -> None:
    pose = np.array([[0.0, 0.0, math.pi / 2]] * 4 + [[0.1, 0.0, math.pi / 2]] * 2)
    tx = np.array([0, 1, 1, 2, 1, 1])
    path = np.array([2.0, 2.0, 2.1, math.inf, math.nan, 1.8])
    readings = _readings(pose, path, tx)
    rays = los_rays(readings, spec=SPEC)
    assert rays.kind == "los"
    # valid: 0, 1, 2, 5; readings 1 and 2 share transducer and pose.
    want = readings.tx_pose[[0, 1, 5]]
    np.testing.assert_array_equal(rays.origins, want[:, :2])
    np.testing.assert_array_equal(rays.angles, want[:, 2])


@SETTINGS
@given(
    st.integers(1, 8).flatmap(
        lambda n: st.tuples(
            hnp.arrays(np.float64, n, elements=st.floats(-1.5, 1.5)),
            hnp.arrays(np.float64, n, elements=st.floats(-1.5, 1.5)),
            hnp.arrays(
                np.float64,
                n,
                elements=st.one_of(
                    st.floats(-math.pi, math.pi),
                    st.sampled_from([0.0, math.pi / 2, -math.pi / 2, math.pi]),
                ),
            ),
        )
    ),
    st.one_of(st.just(math.inf), st.floats(0.01, 3.0)),
)
def test_los_rays_keep_exactly_the_sight_lines_with_a_cell_in_the_grid(poses, reach) -> None:
    """Each distinct transmitter pose gives its ray, in first-seen order, when the ray has a
    cell in the grid within its reach (ray_cells, itself checked against a brute force)."""
    x, y, heading = poses
    spec = GridSpec(origin=(-0.5, -0.5), resolution=0.1, shape=(10, 10))
    n = x.shape[0]
    # the middle transducer of the front three faces straight ahead (mount heading 0)
    readings = _readings(np.column_stack([x, y, heading]), np.full(n, 2.0), np.ones(n, int))
    rays = los_rays(readings, spec=spec, reach=reach)
    want = []
    for p in readings.tx_pose:
        if any(np.array_equal(p, q) for q in want):
            continue
        one = Rays(origins=[p[:2]], angles=[p[2]], reach=reach)
        if len(ray_cells(spec, one).row):
            want.append(p)
    got = np.column_stack([rays.origins, rays.angles]) if len(rays) else np.zeros((0, 3))
    np.testing.assert_array_equal(got, np.array(want).reshape(-1, 3))


# ---------------------------------------------------------------------------- estimated


def _wall_arcs(beta: float, *, squint: float = 0.0, noise: float = 0.0, seed: int = 0) -> ArcSet:
    """Circular arcs of a sensor moving parallel to a straight wall 1 m away.

    In the wall frame the robot moves along x at y = 0 and the wall is y = 1;
    the sensor faces ``squint`` away from the wall normal (+y), still close
    enough for the normal to lie in its beam, so every range is 1 m. The scene
    is then rotated by ``beta`` about the origin.
    """
    rng = np.random.default_rng(seed)
    x = np.arange(-1.0, 1.0001, 0.02)
    hb = math.radians(12.5)
    c, s = math.cos(beta), math.sin(beta)
    tx = np.column_stack([x * c, x * s])
    heading = np.full(x.shape[0], beta + math.pi / 2 + squint)
    path = 2.0 * (1.0 + noise * rng.standard_normal(x.shape[0]))
    return ArcSet.from_arrays(tx_xy=tx, path=path, phi_lo=heading - hb, phi_hi=heading + hb)


@pytest.mark.parametrize("beta_deg", [0.0, 30.0, -100.0, 170.0])
def test_estimated_rays_recover_a_straight_wall_normal(beta_deg: float) -> None:
    beta = math.radians(beta_deg)
    spec = GridSpec.from_bounds((-1.8, -1.8, 1.8, 1.8), 0.01)
    # The sensor squints 8 degrees off the wall normal, so its line of sight
    # is 8 degrees wrong; the votes still pile up along the wall.
    arcs = _wall_arcs(beta, squint=math.radians(8.0), noise=0.002, seed=3)
    rays = estimated_rays(arcs, spec)
    assert rays.kind == "estimated" and len(rays) == len(arcs)
    np.testing.assert_array_equal(rays.origins, arcs.tx_xy)  # from the transmitters
    err = np.degrees(np.abs(wrap_angle(rays.angles - (beta + math.pi / 2))))
    # Away from the ends of the observed stretch of wall (where the window
    # around a midpoint sees data on one side only) the normal is recovered
    # within a few degrees, pointing at the wall.
    along = arcs.midpoints() @ np.array([math.cos(beta), math.sin(beta)])
    interior = np.abs(along) <= 0.6
    assert interior.sum() > 40
    assert err[interior].max() < 3.0, err
    assert np.median(err) < 1.0
    assert err.max() < 8.0
    los = np.degrees(np.abs(wrap_angle(arcs.phi_mid - (beta + math.pi / 2))))
    assert los.min() > 7.9  # the line of sight would not do


def test_estimated_rays_fall_back_to_line_of_sight_without_votes() -> None:
    spec = GridSpec.from_bounds((-1.0, -1.0, 1.0, 1.0), 0.01)
    # One arc whose midpoint lies outside the grid: no votes near it.
    arcs = ArcSet.from_arrays(tx_xy=[[0.0, 0.0]], path=[4.0], phi_lo=[0.9], phi_hi=[1.1])
    rays = estimated_rays(arcs, spec)
    assert len(rays) == 1
    assert rays.angles[0] == pytest.approx(1.0)
    # A lone arc: the spread of its own cells is along the arc, so the DOI is
    # its normal, the line of sight.
    lone = ArcSet.from_arrays(tx_xy=[[0.0, 0.0]], path=[1.2], phi_lo=[-2.6], phi_hi=[-2.2])
    assert estimated_rays(lone, spec).angles[0] == pytest.approx(-2.4, abs=math.radians(2))
    with pytest.raises(ValueError, match="radius"):
        estimated_rays(lone, spec, radius=0.0)


# ---------------------------------------------------------------------------- dispatcher


def test_make_rays_dispatches_and_names_missing_inputs() -> None:
    assert make_rays("fixed", spec=SPEC, angle=math.pi / 2) == fixed_rays(SPEC, math.pi / 2)
    o, a = np.array([[0.0, 0.0], [0.05, 0.0]]), np.array([math.pi / 2] * 2)
    # rays from a sensor reach the reference sensor's 3.05 m by default (see the doi module)
    assert make_rays("wall", spec=SPEC, origins=o, angles=a) == pose_rays(
        o, a, spec=SPEC, reach=3.05
    )
    pose = np.array([[0.0, 0.0, math.pi / 2]] * 3)
    readings = _readings(pose, np.array([2.0, 2.0, 2.0]), np.array([0, 1, 2]))
    assert make_rays("los", spec=SPEC, readings=readings) == los_rays(
        readings, spec=SPEC, reach=3.05
    )
    arcs = _wall_arcs(0.0)
    assert make_rays("estimated", spec=SPEC, arcs=arcs) == estimated_rays(arcs, SPEC, reach=3.05)
    assert len(make_rays("estimated", spec=SPEC, readings=readings)) == 3
    with_doi = Readings(
        sensors=readings.sensors, t=readings.t, tx=readings.tx, rx=readings.rx,
        pose=readings.pose, tx_pose=readings.tx_pose, rx_pose=readings.rx_pose,
        path=readings.path, doi=np.full(3, math.pi / 2),
    )  # fmt: skip
    wall = make_rays("wall", spec=SPEC, readings=with_doi)
    assert len(wall) == 1 and wall.angles[0] == pytest.approx(math.pi / 2)
    for kind, kwargs, needle in [
        ("fixed", {}, "angle="),
        ("wall", {}, "origins="),
        ("wall", {"origins": o}, "angles="),
        ("wall", {"readings": readings}, "no doi"),
        ("los", {}, "readings="),
        ("estimated", {}, "arcs="),
        ("nonsense", {}, "unknown DOI kind"),
    ]:
        with pytest.raises(ValueError, match=needle):
            make_rays(kind, spec=SPEC, **kwargs)
    assert set(DOI_KINDS) == {"fixed", "wall", "los", "estimated"}


def test_rays_from_a_sensor_reach_the_reference_range_by_default() -> None:
    from sonarmap.doi import REFERENCE_RANGE, make_rays

    spec = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(80, 80))
    assert REFERENCE_RANGE == 3.05  # the Sensus 500's 3.05 m (paper section 5)
    fixed = make_rays("fixed", spec=spec, angle=math.pi / 2)
    assert np.all(np.isinf(fixed.reach))
    wall = make_rays("wall", spec=spec, origins=[[1.0, 1.0], [1.0, 1.5]], angles=[0.0, 0.0])
    assert np.all(wall.reach == 3.05)
    wide = make_rays("wall", spec=spec, origins=[[1.0, 1.0]], angles=[0.0], reach=math.inf)
    assert np.all(np.isinf(wide.reach))
    assert np.all(make_rays("fixed", spec=spec, angle=0.0, reach=2.0).reach == 2.0)
    with pytest.raises(ValueError, match="reach"):
        make_rays("wall", spec=spec, origins=[[1.0, 1.0]], angles=[0.0], reach=0.0)
    with pytest.raises(ValueError, match="reach"):
        Rays(origins=[[0.0, 0.0]], angles=[0.0], reach=[math.nan])
    with pytest.raises(ValueError, match="reach"):
        Rays(origins=[[0.0, 0.0]], angles=[0.0], reach=[1.0, 2.0])
    # a ray whose reach ends before the grid has no cell, and pose_rays drops it
    off = make_rays("wall", spec=spec, origins=[[-4.0, 1.0]], angles=[0.0])
    assert len(off) == 0
    assert len(make_rays("wall", spec=spec, origins=[[-2.0, 1.0]], angles=[0.0])) == 1


# ---------------------------------------------------------------------------- mutation survivors


def test_pose_rays_drop_a_repeat_anywhere_and_keep_a_return_to_the_start() -> None:
    """Only a pose equal to the one before it is a repeat: a later standstill is dropped, a
    path back to where it began is not (5 and then 3 rays 0.1 m apart, counted by hand)."""
    spec = GridSpec.from_bounds((-1.0, -1.0, 1.0, 1.0), 0.1)
    still = pose_rays([[0.0, 0.0], [0.2, 0.0], [0.2, 0.0], [0.4, 0.0]], [0.0] * 4, spec=spec)
    np.testing.assert_allclose(still.origins[:, 0], [0.0, 0.1, 0.2, 0.3, 0.4], atol=1e-12)
    back = pose_rays([[0.0, 0.0], [0.2, 0.0], [0.0, 0.0]], [0.0] * 3, spec=spec)
    np.testing.assert_allclose(back.origins[:, 0], [0.0, 0.1, 0.2, 0.1, 0.0], atol=1e-12)


def test_rays_that_only_graze_the_grid_are_kept_when_they_have_a_cell() -> None:
    """Rays the slab test cannot settle (inside the grid for less than its margin, or along an
    edge) are decided by their cells: one starting a nanometre inside an edge and leaving at
    once has its start cell; one along the left edge has column 0 (cells are half-open), one
    along the right edge has none."""
    spec = GridSpec(origin=(-0.5, -0.5), resolution=0.1, shape=(10, 10))
    origins = [[-0.5 + 1e-9, 0.0], [0.5 - 1e-9, 0.0], [0.0, -0.5 + 1e-9], [-0.5, -0.6],
               [0.5, -0.6], [-0.6, -0.5], [-0.6, 0.5]]  # fmt: skip
    angles = [math.pi, 0.0, -math.pi / 2, math.pi / 2, math.pi / 2, 0.0, 0.0]
    got = [len(pose_rays(np.array([o]), [a], spec=spec)) for o, a in zip(origins, angles)]
    # start cells; left edge: column 0, right: none; bottom edge: row 0, top: none
    assert got == [1, 1, 1, 1, 0, 1, 0]
    both = pose_rays(np.array(origins[:2]), angles[:2], spec=spec)  # 1 m apart: 11 rays
    assert len(both) == 11


def test_an_isotropic_window_falls_back_to_the_line_of_sight() -> None:
    """Four arcs facing one cell centre from the four sides: their votes around it are
    symmetric under a quarter turn, so the spread has no main axis and each DOI is its own
    line of sight (0, 90, 180, -90 degrees)."""
    centre = np.array([0.01, 0.61])  # the centre of a cell of SMALL
    sides = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    heading = np.arctan2(-sides[:, 1], -sides[:, 0])
    hb = math.radians(12.5)
    arcs = ArcSet.from_arrays(tx_xy=centre + 0.3 * sides, path=np.full(4, 0.6),
                              phi_lo=heading - hb, phi_hi=heading + hb)  # fmt: skip
    rays = estimated_rays(arcs, SMALL)
    np.testing.assert_allclose(np.abs(wrap_angle(rays.angles - heading)), 0.0, atol=1e-9)


def test_rays_need_a_positive_reach_and_empty_inputs_give_no_rays() -> None:
    for bad in (0.0, -0.5, math.nan):
        with pytest.raises(ValueError, match="reach must be positive"):
            Rays(origins=[[0.0, 0.0]], angles=[0.0], reach=bad)
    assert len(Rays(origins=[[0.0, 0.0]], angles=[0.0], reach=1e-9)) == 1
    spec = GridSpec.from_bounds((-1.0, -1.0, 1.0, 1.0), 0.1)
    none = pose_rays(np.zeros((0, 2)), np.zeros(0), spec=spec, kind="wall")
    assert none.kind == "wall" and none.origins.shape == (0, 2) and none.angles.shape == (0,)
    empty_arcs = ArcSet.from_arrays(tx_xy=np.zeros((0, 2)), path=[], phi_lo=[], phi_hi=[])
    est = estimated_rays(empty_arcs, spec)
    assert est.kind == "estimated" and est.origins.shape == (0, 2) and len(est) == 0


def _window_reference(arcs: ArcSet, spec: GridSpec, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """The estimated DOI of each arc by brute force, from the docstring: the votes of the cells
    whose centres lie within ``radius`` of the midpoint, as weighted points; the DOI is normal
    to the covariance's main eigenvector (numpy's eigh), pointing from the transmitter towards
    the midpoint. Returns the angles and whether each is well defined (two or more voted cells
    in the window, a clear main axis, no cell centre on the window's rim, the DOI not across
    the sight line)."""
    votes = vote_grid(arcs, spec).astype(np.float64)
    rows, cols = spec.shape
    (ox, oy), res = spec.origin, spec.resolution
    cy, cx = np.meshgrid(oy + (np.arange(rows) + 0.5) * res, ox + (np.arange(cols) + 0.5) * res,
                         indexing="ij")  # fmt: skip
    mids = arcs.midpoints()
    angles, sure = np.zeros(len(arcs)), np.zeros(len(arcs), dtype=bool)
    for k, (mx, my) in enumerate(mids):
        d2 = (cx - mx) ** 2 + (cy - my) ** 2
        w = np.where(d2 <= radius**2, votes, 0.0)
        rim = np.abs(np.sqrt(d2) - radius) < 1e-9 * res
        if np.count_nonzero(w) < 2 or np.any(rim & (votes > 0)):
            continue  # one voted cell is isotropic: np.cov of it is round-off, not an axis
        pts = np.column_stack([cx.ravel(), cy.ravel()])
        cov = np.cov(pts.T, aweights=w.ravel(), bias=True)
        val, vec = np.linalg.eigh(cov)
        if not val[1] - val[0] > 1e-3 * (val[0] + val[1]):
            continue  # nearly isotropic: the axis is ill-conditioned
        axis = vec[:, 1]
        normal = np.array([-axis[1], axis[0]])
        sight = mids[k] - arcs.tx_xy[k]
        toward = normal @ sight
        if abs(toward) < 1e-6 * np.linalg.norm(sight):
            continue
        normal = normal if toward > 0 else -normal
        angles[k], sure[k] = math.atan2(normal[1], normal[0]), True
    return angles, sure


# Arcs near the grid's bottom-left corner: windows cut by row 0 and column 0.
_CORNER = ArcSet.from_arrays(
    tx_xy=[[-0.75, 0.3], [-0.7, 0.35], [-0.6, 0.3], [-0.3, 0.35]],
    path=[0.5, 0.56, 0.5, 0.64],
    phi_lo=[-1.8, -2.0, -1.9, -1.6],
    phi_hi=[-1.4, -1.6, -1.5, -1.2],
)


#: Transmitters drawn one cell inside SMALL, so each ray has its start cell.
_INNER = GridSpec(origin=(-0.78, 0.02), resolution=0.02, shape=(58, 78))

#: Three equal short ellipses whose window holds one voted cell (and a fourth far away): the
#: library falls back to the line of sight; the reference once took np.cov's round-off on that
#: one cell for an axis (session 5: the drawn test was dropped for it, then the reference fixed).
_ONE_CELL = ArcSet.from_arrays(
    tx_xy=[[0.0, 0.02148438]] * 3 + [[0.0, 1.0]],
    rx_xy=[[-0.0135299, 0.07447177]] * 3 + [[-0.0135299, 1.0529874]],
    path=[0.2578125] * 4,
    phi_lo=[0.1875] * 4,
    phi_hi=[0.3125] * 4,
    tx_heading=[0.25] * 4,
    rx_heading=[0.25] * 4,
)


@settings(max_examples=20, deadline=None)
@given(arc_sets(_INNER, min_arcs=2, max_arcs=12, max_range=0.4))
@example(_CORNER)
@example(_ONE_CELL)
def test_estimated_rays_are_the_normals_of_the_brute_force_window_covariance(
    arcs: ArcSet,
) -> None:
    radius = 0.15
    rays = estimated_rays(arcs, SMALL, radius=radius)
    want, sure = _window_reference(arcs, SMALL, radius)
    assert len(rays) == len(arcs)
    err = np.abs(wrap_angle(rays.angles - want))[sure]
    assert np.all(err < 1e-6), err


def test_a_window_with_one_voted_cell_falls_back_to_the_line_of_sight() -> None:
    votes = vote_grid(_ONE_CELL, SMALL)
    assert np.count_nonzero(votes[:10, 40:50]) == 1  # the three equal arcs: one cell
    rays = estimated_rays(_ONE_CELL, SMALL, radius=0.15)
    sight = _ONE_CELL.midpoints()[0] - _ONE_CELL.tx_xy[0]
    assert rays.angles[0] == pytest.approx(math.atan2(sight[1], sight[0]), abs=1e-12)
