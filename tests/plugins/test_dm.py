"""Directional maximum (paper section 3.3; design.md section 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from geometry_strategies import arc_sets, polylines, ray_sets
from hypothesis import given, settings
from hypothesis import strategies as st
from sonarmap_plugins import dm, vt

import sonarmap as sm
from sonarmap.arcs import ArcSet
from sonarmap.doi import make_rays
from sonarmap.grid import GridSpec, ray_cells, vote_grid
from sonarmap.methods import ConfigError, configure
from sonarmap.metrics import evaluate
from sonarmap.run import Run


def _reference_keep(values, offsets, threshold, coins):
    """The tie rule ray by ray, written out plainly."""
    keep = np.zeros(len(values), dtype=bool)
    for k in range(len(offsets) - 1):
        lo, hi = offsets[k], offsets[k + 1]
        seg = list(values[lo:hi])
        if not seg or max(seg) < max(threshold, 1):
            continue
        tied = [lo + i for i, v in enumerate(seg) if v == max(seg)]
        n = len(tied)
        keep[tied[(n - 1) // 2] if n % 2 else tied[n // 2 - 1 + int(coins[k])]] = True
    return keep


@st.composite
def csr(draw):
    counts = draw(st.lists(st.integers(0, 12), min_size=0, max_size=15))
    values = draw(st.lists(st.integers(0, 4), min_size=sum(counts), max_size=sum(counts)))
    return np.array(values, dtype=np.int32), np.concatenate([[0], np.cumsum(counts)]).astype(int)


@settings(max_examples=100, deadline=None)
@given(data=csr(), threshold=st.integers(-1, 5), seed=st.integers(0, 2**32 - 1))
def test_directional_maxima_matches_the_ray_by_ray_rule(data, threshold, seed):
    values, offsets = data
    coins = np.random.default_rng(seed).integers(0, 2, size=len(offsets) - 1)
    got = dm.directional_maxima(values, offsets, threshold=threshold, rng=seed)
    assert np.array_equal(got, _reference_keep(values, offsets, threshold, coins))


def test_directional_maxima_takes_the_middle_of_an_odd_number_of_ties():
    keep = dm.directional_maxima([5, 1, 5, 5, 0, 5, 5], [0, 7], threshold=4, rng=0)
    assert keep.tolist() == [False, False, False, True, False, False, False]


def test_directional_maxima_takes_one_of_the_two_middle_of_an_even_number_of_ties():
    values, offsets = [5, 0, 5, 5, 0, 5], [0, 6]
    picks = {
        int(np.flatnonzero(dm.directional_maxima(values, offsets, threshold=4, rng=s))[0])
        for s in range(40)
    }
    assert picks == {2, 3}
    first = dm.directional_maxima(values, offsets, threshold=4, rng=7)
    assert all(
        np.array_equal(first, dm.directional_maxima(values, offsets, threshold=4, rng=7))
        for _ in range(3)
    )


def test_directional_maxima_keeps_nothing_below_the_threshold_or_on_empty_rays():
    keep = dm.directional_maxima([3, 2, 3, 0, 0], [0, 3, 3, 5], threshold=4, rng=0)
    assert not keep.any()
    assert dm.directional_maxima([], [0], threshold=1).shape == (0,)
    with pytest.raises(ValueError, match="offsets"):
        dm.directional_maxima([1, 2], [0, 1], threshold=1)


def test_dm_keeps_one_cell_per_column_on_a_horizontal_band(gm):
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.01, shape=(100, 100))
    # Circles about points on y = 0 with radius 0.5 pile up votes along y = 0.5.
    xs = np.linspace(0.2, 0.8, 25)
    arcs = ArcSet.from_arrays(
        tx_xy=np.column_stack([xs, np.zeros_like(xs)]),
        path=np.full(xs.shape, 1.0),
        phi_lo=np.full(xs.shape, math.pi / 2 - gm.HALF_BEAM),
        phi_hi=np.full(xs.shape, math.pi / 2 + gm.HALF_BEAM),
    )
    rays = gm.column_rays(spec)
    ctx = sm.MethodContext(spec=spec, rays=rays)
    result = dm.DM().build(arcs, dm.DMConfig(threshold=4), context=ctx)
    rows, cols = np.nonzero(result.grid)
    assert rows.size > 0
    assert np.bincount(cols).max() == 1
    _, y = spec.xy(rows, cols)
    assert np.median(np.abs(y - 0.5)) <= 0.02


@st.composite
def _rays_of_kind(draw, kind, gm):
    if kind == "fixed":
        angle = draw(st.floats(-math.pi, math.pi))
        return make_rays("fixed", spec=gm.SMALL, angle=angle)
    if kind == "estimated":
        return make_rays("estimated", spec=gm.SMALL, arcs=draw(arc_sets()))
    if kind == "columns":
        return gm.column_rays()
    return draw(ray_sets())


@settings(max_examples=40, deadline=None)
@given(
    data=st.data(),
    arcs=arc_sets(min_arcs=5, max_arcs=60),
    truth=polylines(),
    threshold=st.integers(1, 6),
    kind=st.sampled_from(["fixed", "los", "estimated", "columns"]),
    seed=st.integers(0, 2**32 - 1),
)
def test_dm_map_is_a_subset_of_vt_with_the_same_cdr(gm, data, arcs, truth, threshold, kind, seed):
    rays = data.draw(_rays_of_kind(kind, gm))
    run = Run(name="drawn", readings=gm.no_readings(), grid=gm.SMALL, doi=rays, truth=truth)
    ctx = gm.context(rays=rays, seed=seed)  # the seed breaks DM's ties
    by_dm = dm.DM().build(arcs, dm.DMConfig(threshold=threshold), context=ctx)
    by_vt = vt.VT().build(arcs, vt.VTConfig(threshold=threshold), context=ctx)
    assert not np.any(by_dm.grid & ~by_vt.grid)
    s_dm, s_vt = evaluate(by_dm, run), evaluate(by_vt, run)
    for name in ("cdr_o", "cdr_f", "cdr_e"):
        a, b = getattr(s_dm, name), getattr(s_vt, name)
        assert a == b or (math.isnan(a) and math.isnan(b)), (name, a, b)


@settings(max_examples=30, deadline=None)
@given(
    arcs=arc_sets(max_arcs=50),
    rays=ray_sets(),
    threshold=st.integers(1, 5),
    seed=st.integers(0, 2**32 - 1),
)
def test_dm_keeps_exactly_one_cell_on_every_ray_that_vt_fills(gm, arcs, rays, threshold, seed):
    ctx = gm.context(rays=rays, seed=seed)
    grid = dm.DM().build(arcs, dm.DMConfig(threshold=threshold), context=ctx).grid
    votes = vote_grid(arcs, gm.SMALL)
    cells = ray_cells(gm.SMALL, rays)
    ray = cells.ray_index()
    on_vt = np.bincount(ray, weights=votes[cells.row, cells.col] >= threshold, minlength=len(rays))
    on_dm = np.bincount(ray, weights=grid[cells.row, cells.col], minlength=len(rays))
    assert np.array_equal(on_dm > 0, on_vt > 0)
    # The kept cell of each ray holds the ray's largest count.
    for k in np.flatnonzero(on_vt > 0)[:5]:
        sel = ray == k
        v = votes[cells.row[sel], cells.col[sel]]
        assert v[grid[cells.row[sel], cells.col[sel]]].max() == v.max()


def test_dm_is_reproducible_for_a_seed(gm):
    arcs = gm.random_arcs(21, n=60)
    rays = gm.random_rays(21, n=80)
    maps = [
        dm.DM().build(arcs, dm.DMConfig(threshold=1), context=gm.context(rays=rays, seed=5)).grid
        for _ in range(2)
    ]
    assert maps[0].tobytes() == maps[1].tobytes()


def test_dm_auto_uses_the_runs_rays_else_estimated_rays(gm):
    arcs = gm.random_arcs(8, n=50)
    rays = gm.random_rays(8)
    with_rays = gm.context(rays=rays)
    assert dm.doi_rays(arcs, kind="auto", context=with_rays) is rays
    auto = dm.DM().build(arcs, dm.DMConfig(threshold=1), context=with_rays).grid
    cells = ray_cells(gm.SMALL, rays)
    votes = vote_grid(arcs, gm.SMALL)
    keep = dm.directional_maxima(
        votes[cells.row, cells.col], cells.offsets, threshold=1, rng=np.random.default_rng(0)
    )
    expected = np.zeros(gm.SMALL.shape, dtype=bool)
    expected[cells.row[keep], cells.col[keep]] = True
    assert auto.any()
    assert np.array_equal(auto, expected)
    no_rays = gm.context()
    by_auto = dm.DM().build(arcs, dm.DMConfig(), context=no_rays).grid
    by_est = dm.DM().build(arcs, dm.DMConfig(doi="estimated"), context=no_rays).grid
    assert np.array_equal(by_auto, by_est)
    assert dm.doi_rays(arcs, kind="auto", context=no_rays).kind == "estimated"


def test_dm_fixed_rays_follow_the_angle(gm):
    arcs = gm.random_arcs(9, n=50)
    ctx = gm.context(rays=gm.random_rays(9))
    rays = dm.doi_rays(arcs, kind="fixed", context=ctx, angle=0.0)
    assert rays.kind == "fixed"
    assert np.allclose(rays.angles, 0.0)
    config = configure(dm.DM(), {"doi": "fixed", "angle_deg": "0"})
    assert config.angle == 0.0
    grid = dm.DM().build(arcs, config, context=ctx).grid
    assert np.bincount(np.nonzero(grid)[0], minlength=gm.SMALL.shape[0]).max() <= 1


@pytest.mark.parametrize("kind", ["wall", "los"])
def test_dm_pose_rays_need_readings(gm, kind):
    arcs = gm.random_arcs(1)
    with pytest.raises(ConfigError, match=f"doi='{kind}' needs the run's readings"):
        dm.DM().build(arcs, dm.DMConfig(doi=kind), context=gm.context())


@pytest.mark.parametrize("kind", ["wall", "los"])
def test_dm_pose_rays_come_from_the_readings(gm, kind):
    readings = gm.wall_readings()
    spec = GridSpec.from_bounds((-1.0, -0.2, 1.0, 1.4), 0.01)
    arcs = sm.arcs_from_readings(readings)
    ctx = sm.MethodContext(spec=spec, readings=readings)
    result = dm.DM().build(arcs, dm.DMConfig(doi=kind, threshold=2), context=ctx)
    assert result.grid.any()
    assert np.array_equal(
        dm.doi_rays(arcs, kind=kind, context=ctx),
        make_rays(kind, spec=spec, readings=readings, arcs=arcs),
    )


def test_dm_rejects_bad_parameters():
    with pytest.raises(ConfigError, match="doi"):
        configure(dm.DM(), {"doi": "sideways"})
    with pytest.raises(ConfigError, match="threshold"):
        configure(dm.DM(), {"threshold": "1.5"})
    with pytest.raises(ConfigError, match="tie"):
        configure(dm.DM(), {"tie": "first"})
    assert dm.DM().default_config() == dm.DMConfig(threshold=4, doi="auto", tie="median")


def test_dm_registers_through_its_hook(gm):
    method = gm.registered(dm, "dm")
    assert isinstance(method, dm.DM)
    assert method.kind == "grid"
    assert isinstance(sm.load_registries().methods["dm"], dm.DM)


#: MAE is measured to run.truth (paper section 3.8), and the curved-surface reference spans
#: only what the structured light saw (x from -1.18 to 1.25 m), narrower than the five sonars'
#: reach: DM keeps a cell in every column where the surface was heard, and those beyond the
#: reference's ends are charged their distance to it.
SPAN_DEVIATION = (
    "measured on curved-surface (effective common beam from the 6500 receiver, the Sensus "
    "200's range scale, the facets' physical-optics amplitude), MAE to run.truth: VT/DM "
    "8.69/18.06, 5.42/5.86, 3.97/4.43, 2.67/3.29 cm at thresholds 1-4 (DM charged for cells "
    "beyond the reference's ends); to the environment DM 1.76 / VT 1.97 cm at threshold 4"
)


@pytest.mark.slow
@pytest.mark.parametrize(
    "name",
    [
        pytest.param("curved-surface", marks=pytest.mark.xfail(strict=True, reason=SPAN_DEVIATION)),
        "room",
    ],
)
def test_dm_is_at_least_as_accurate_as_vt_at_thresholds_1_to_4(gm, name):
    """Paper Table 2 and section 4.3: DM's MAE is at most VT's for thresholds 1-4."""
    arcs, run = gm.scenario(name)
    ctx = gm.scenario_context(run)
    for threshold in (1, 2, 3, 4):
        by_dm = dm.DM().build(arcs, dm.DMConfig(threshold=threshold), context=ctx)
        by_vt = vt.VT().build(arcs, vt.VTConfig(threshold=threshold), context=ctx)
        s_dm, s_vt = evaluate(by_dm, run), evaluate(by_vt, run)
        assert s_dm.mae <= s_vt.mae, (threshold, s_dm.mae, s_vt.mae)
        assert s_dm.cdr_o == s_vt.cdr_o


def test_dm_looks_along_a_ray_only_as_far_as_it_reaches():
    # Four arcs cross at (0.55, 2.0), six at (0.55, 4.0), on one ray up from (0.55, 0).
    # To the grid edge DM keeps the far crossing; with the reference sensor's 3.05 m it keeps
    # the near one, and its CDR equals VT's either way (paper section 4.3).
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(60, 12))

    def crossing(x: float, y: float, n: int) -> ArcSet:
        centres = np.column_stack([x + np.linspace(-0.3, 0.3, n), np.zeros(n)])
        d = np.array([x, y]) - centres
        at = np.arctan2(d[:, 1], d[:, 0])
        return ArcSet.from_arrays(
            tx_xy=centres, path=2 * np.hypot(d[:, 0], d[:, 1]), phi_lo=at - 0.04, phi_hi=at + 0.04
        )

    near, far = crossing(0.55, 2.0, 4), crossing(0.55, 4.0, 6)
    arcs = ArcSet.from_arrays(
        tx_xy=np.vstack([near.tx_xy, far.tx_xy]),
        path=np.concatenate([near.path, far.path]),
        phi_lo=np.concatenate([near.phi_lo, far.phi_lo]),
        phi_hi=np.concatenate([near.phi_hi, far.phi_hi]),
    )
    ray = sm.Rays(origins=[(0.55, 0.0)], angles=[math.pi / 2], kind="wall")
    wall = shapely.LineString([(0.0, 2.0), (1.2, 2.0)])
    for reach, want_y in ((math.inf, 4.0), (3.05, 2.0)):
        rays = ray.with_reach(reach)
        ctx = sm.MethodContext(spec=spec, rays=rays, seed=0)
        got = dm.DM().build(arcs, dm.DMConfig(threshold=4), context=ctx)
        rows, cols = np.nonzero(got.grid)
        assert rows.size == 1
        assert spec.xy(rows, cols)[1][0] == pytest.approx(want_y, abs=0.1)
        run = sm.Run(
            name="hand", readings=sm.Readings.empty(sm.SensorArray.preset("nomad200-front3")),
            grid=spec, doi=rays, truth=wall,
        )  # fmt: skip
        by_vt = vt.VT().build(arcs, vt.VTConfig(threshold=4), context=ctx)
        assert evaluate(got, run).cdr_o == evaluate(by_vt, run).cdr_o
    # DM's own rays: doi="wall" from the readings would reach 3.05 m; reach= overrides
    with pytest.raises(ConfigError, match="reach"):
        dm.DMConfig(reach=0.0)
    assert dm.DMConfig(reach=np.float64(2)).reach == 2.0


def test_dm_default_fixed_doi_is_the_papers_plus_y():
    # the paper's fixed DOI points along +y (section 3.3), used when doi="fixed"
    assert dm.DM().default_config().angle == math.pi / 2


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, True, "1.0", None])
def test_dm_angle_must_be_a_finite_number(bad):
    with pytest.raises(ConfigError, match="dm: angle must be "):
        dm.DMConfig(angle=bad)


@pytest.mark.parametrize("angle", [-2 * math.pi, -4.0, 5.0, 2 * math.pi])
def test_dm_angle_accepts_a_turn_either_way(angle):
    assert dm.DMConfig(angle=angle).angle == angle


@pytest.mark.parametrize("angle", [-2 * math.pi - 0.01, 2 * math.pi + 0.01])
def test_dm_angle_refuses_more_than_a_turn(angle):
    with pytest.raises(ConfigError, match="dm: angle must be in"):
        dm.DMConfig(angle=angle)


def test_dm_online_re_ranks_a_one_cell_ray_added_since_the_last_index():
    """On-line DM with los rays: the second reading's ray starts in the last column facing out
    (one cell, (8, 9), the only entry of the index's tail); the third reading's arc, off its own
    axis, votes there, so that ray keeps (8, 9) as in the batch map."""
    from sonarmap.methods import MethodContext
    from sonarmap.readings import Readings, SensorArray

    sensors = SensorArray.preset("nomad200-front3")
    mount = 0.2305  # transducer 1 sits 0.2305 m ahead of the robot, facing ahead
    tx = [(0.05, 0.25), (0.95, 0.85), (0.35, 0.75)]
    readings = Readings.from_robot(
        sensors=sensors, t=[0.0, 0.04, 0.08], tx=[1, 1, 1], rx=[1, 1, 1],
        pose=[(x - mount, y, 0.0) for x, y in tx],
        path=[1.0, 1.0, 2 * math.hypot(0.6, 0.1)],  # the third: 9.5 degrees to (0.95, 0.85)
    )  # fmt: skip
    np.testing.assert_allclose(readings.tx_pose[:, :2], tx, atol=1e-12)
    spec = GridSpec.from_bounds((0.0, 0.0, 1.0, 1.0), 0.1)
    ctx = MethodContext(spec=spec, readings=readings, seed=0)
    batch = sm.build_map(dm.DM(), sm.arcs_from_readings(readings), context=ctx, threshold=1,
                         doi="los")  # fmt: skip
    mapper = sm.online("dm", sensors=sensors, grid=spec, seed=0, threshold=1, doi="los")
    for k in range(3):
        mapper.update(readings.take([k]))
    got = mapper.map()
    assert batch.grid[8, 9]
    np.testing.assert_array_equal(got.grid, batch.grid)


def test_dm_online_auto_needs_the_rays_and_other_kinds_refuse_them():
    """On-line, doi="auto" means the run's rays, so it needs them given; a kind that needs the
    whole run is refused even when rays are given."""
    from sonarmap.readings import SensorArray

    sensors = SensorArray.preset("nomad200-front3")
    spec = GridSpec.from_bounds((0.0, 0.0, 1.0, 1.0), 0.1)
    given = sm.Rays(origins=[(0.05, 0.05)], angles=[math.pi / 2], kind="wall")
    assert sm.online("dm", sensors=sensors, grid=spec, rays=given, doi="auto") is not None
    with pytest.raises(ConfigError, match="rays in advance"):
        sm.online("dm", sensors=sensors, grid=spec, doi="auto")
    for doi in ("estimated", "wall"):
        with pytest.raises(ConfigError, match="rays in advance"):
            sm.online("dm", sensors=sensors, grid=spec, rays=given, doi=doi)


def test_doi_rays_fixed_default_to_the_papers_plus_y():
    from sonarmap.methods import MethodContext

    spec = GridSpec.from_bounds((0.0, 0.0, 1.0, 1.0), 0.1)
    arcs = ArcSet.from_arrays(tx_xy=[[0.5, 0.1]], path=[1.0], phi_lo=[1.4], phi_hi=[1.7])
    rays = dm.doi_rays(arcs, kind="fixed", context=MethodContext(spec=spec))
    assert len(rays) == 10 and np.allclose(rays.angles, math.pi / 2)  # the ten columns


def test_dm_online_keeps_the_cell_a_column_ray_keeps_in_batch():
    """On-line DM on the columns (fixed +y rays given at the start): one arc just above the
    bottom edge votes only in row 0, so each column it crosses keeps its row-0 cell, (0, 1)
    among them, as the batch map does."""
    from sonarmap.methods import MethodContext
    from sonarmap.readings import Readings, SensorArray

    sensors = SensorArray.preset("nomad200-front3")
    # transducer 1 (0.2305 m ahead of the robot) at (0.15, 0.35), facing -y
    pose = [(0.15, 0.35 + 0.2305, -math.pi / 2)]
    readings = Readings.from_robot(sensors=sensors, t=[0.0], tx=[1], rx=[1], pose=pose, path=[0.6])
    np.testing.assert_allclose(readings.tx_pose[0, :2], [0.15, 0.35], atol=1e-12)
    spec = GridSpec.from_bounds((0.0, 0.0, 1.0, 1.0), 0.1)
    params = {"threshold": 1, "doi": "fixed", "angle": math.pi / 2}
    ctx = MethodContext(spec=spec, readings=readings, seed=0)
    batch = sm.build_map(dm.DM(), sm.arcs_from_readings(readings), context=ctx, **params)
    mapper = sm.online("dm", sensors=sensors, grid=spec, seed=0, **params)
    mapper.update(readings)
    assert batch.grid[0, 1] and not batch.grid[1:].any()
    np.testing.assert_array_equal(mapper.map().grid, batch.grid)


def test_doi_rays_report_a_bad_ray_as_a_config_error_naming_the_kind():
    from sonarmap.methods import MethodContext

    spec = GridSpec.from_bounds((0.0, 0.0, 1.0, 1.0), 0.1)
    arcs = ArcSet.from_arrays(tx_xy=[[0.5, 0.1]], path=[1.0], phi_lo=[1.4], phi_hi=[1.7])
    with pytest.raises(ConfigError, match="dm: doi='fixed': DOI reach must be positive"):
        dm.doi_rays(arcs, kind="fixed", context=MethodContext(spec=spec), reach=-1.0)
