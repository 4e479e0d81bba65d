"""Bayesian update of occupancy grids, Elfes' model (paper section 3.5)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sonarmap_plugins import bu

import sonarmap as sm
from sonarmap.arcs import ArcKind, ArcSet, effective_half_beamwidth
from sonarmap.grid import GridSpec
from sonarmap.methods import ConfigError, configure


def _reference(arcs, spec, *, theta0, r_min, r_eps, bistatic="ellipse", sector="common"):
    """Elfes' update reading by reading and cell by cell, from the paper's eqs. (1)-(8).

    Elliptical arcs follow the documented choice: the elliptical range
    (|P - T| + |P - R|) / 2 against path / 2, in the transmitter's sector and,
    with ``sector="common"``, also within theta0 of the receiver's heading;
    with ``sector="effective"`` both with theta0 widened to the path's
    effective half beamwidth (the arcs' own rule).
    """
    rows, cols = spec.shape
    p_e = [[0.0] * cols for _ in range(rows)]
    p_o = [[0.0] * cols for _ in range(rows)]
    for i in range(len(arcs)):
        if bistatic == "skip" and arcs.kind[i] != int(ArcKind.CIRCLE):
            continue
        tx, ty = arcs.tx_xy[i]
        rx, ry = arcs.rx_xy[i]
        psi = float(arcs.tx_heading[i])
        r = float(arcs.path[i]) / 2.0
        ell = arcs.kind[i] == int(ArcKind.ELLIPSE)
        th0 = theta0
        if sector == "effective" and ell:
            th0 = float(effective_half_beamwidth([arcs.path[i]], theta0)[0])
        for row in range(rows):
            y = spec.origin[1] + (row + 0.5) * spec.resolution
            for col in range(cols):
                x = spec.origin[0] + (col + 0.5) * spec.resolution
                theta = math.atan2(y - ty, x - tx) - psi
                theta = (theta + math.pi) % (2.0 * math.pi) - math.pi
                if abs(theta) > th0:
                    continue
                if sector in ("common", "effective") and ell:
                    theta_r = math.atan2(y - ry, x - rx) - float(arcs.rx_heading[i])
                    if abs((theta_r + math.pi) % (2.0 * math.pi) - math.pi) > th0:
                        continue
                sigma = (math.hypot(x - tx, y - ty) + math.hypot(x - rx, y - ry)) / 2.0
                angular = 1.0 - (theta / th0) ** 2  # eqs. (3), (6)
                if r_min <= sigma <= r - r_eps:  # eqs. (1)-(2), update (7)
                    q = (1.0 - ((sigma - r_min) / (r - r_eps - r_min)) ** 2) * angular
                    p_e[row][col] = p_e[row][col] + q - p_e[row][col] * q
                if r - r_eps <= sigma <= r + r_eps:  # eqs. (4)-(5), update (8)
                    q = (1.0 - ((sigma - r) / r_eps) ** 2) * angular
                    p_o[row][col] = p_o[row][col] + q - p_o[row][col] * q
    occ = [
        [((p_o[j][c] if p_o[j][c] >= p_e[j][c] else -p_e[j][c]) + 1.0) / 2.0 for c in range(cols)]
        for j in range(rows)
    ]
    return np.array(p_e), np.array(p_o), np.array(occ)


SPEC = GridSpec(origin=(-0.5, -0.1), resolution=0.01, shape=(80, 100))


@pytest.fixture(scope="module")
def small(gm):
    """Readings of a wall 0.6 m away, monostatic and bistatic, and their arcs."""
    readings = gm.wall_readings(n=12, wall_y=0.6, noise=0.003, seed=4)
    arcs = sm.arcs_from_readings(readings)
    assert np.any(arcs.kind == int(ArcKind.ELLIPSE)) and np.any(arcs.kind == int(ArcKind.CIRCLE))
    return readings, arcs


@pytest.mark.parametrize(
    ("bistatic", "sector"),
    [
        ("ellipse", "effective"),
        ("ellipse", "common"),
        ("ellipse", "transmitter"),
        ("skip", "common"),
    ],
)
def test_bu_equals_a_per_reading_per_cell_reference(small, bistatic, sector):
    readings, arcs = small
    config = bu.BUConfig(bistatic=bistatic, bistatic_sector=sector, threshold=0.6)
    result = bu.BU().build(arcs, config, context=sm.MethodContext(spec=SPEC, readings=readings))
    r_min = bu.near_field_limit(readings.sensors.transducer)
    ref_e, ref_o, ref_p = _reference(
        arcs, SPEC, theta0=readings.sensors.half_beamwidth, r_min=r_min, r_eps=0.02,
        bistatic=bistatic, sector=sector,
    )  # fmt: skip
    p_e, p_o = bu.elfes_grids(
        arcs if bistatic == "ellipse" else arcs.take(arcs.kind == int(ArcKind.CIRCLE)),
        SPEC,
        half_beamwidth=readings.sensors.half_beamwidth,
        r_min=r_min,
        bistatic_sector=sector,
    )
    assert np.max(np.abs(p_e - ref_e)) < 1e-9
    assert np.max(np.abs(p_o - ref_o)) < 1e-9
    occupancy = result.layers["occupancy"]
    assert np.max(np.abs(occupancy - ref_p)) < 1e-9
    assert ref_p.max() > 0.6 and ref_p.min() < 0.4  # the test exercises both regions
    assert np.array_equal(result.grid, (ref_p >= 0.6) & (ref_p > 0.5))


def test_bu_bistatic_reading_updates_only_the_common_beam():
    # Transmitter at the origin looking up (+y); receiver 0.2 m to its right, turned
    # 15 degrees towards it (left). Half-beamwidth 12.5 degrees: the receiver's beam
    # leaves out the left part of the transmitter's sector (and its near part).
    theta0 = math.radians(12.5)
    tx, rx = np.array([0.0, 0.0]), np.array([0.2, 0.0])
    psi_t, psi_r = math.pi / 2, math.pi / 2 + math.radians(15.0)
    path = 1.2
    arcs = ArcSet.from_arrays(
        tx_xy=[tx], rx_xy=[rx], path=[path], phi_lo=[psi_t - theta0], phi_hi=[psi_t + theta0],
        tx_heading=[psi_t], rx_heading=[psi_r],
    )  # fmt: skip
    kw = {"half_beamwidth": theta0, "r_min": 0.05}
    common = bu.elfes_grids(arcs, SPEC, **kw, bistatic_sector="common")
    old = bu.elfes_grids(arcs, SPEC, **kw, bistatic_sector="transmitter")
    x, y = (a.ravel() for a in np.moveaxis(SPEC.cell_centers(), -1, 0))
    bearing_t = np.arctan2(y - tx[1], x - tx[0]) - psi_t
    bearing_r = np.arctan2(y - rx[1], x - rx[0]) - psi_r
    in_t = np.abs(bearing_t) < theta0 - 1e-6
    in_r = np.abs(bearing_r) < theta0 - 1e-6
    out_r = np.abs(bearing_r) > theta0 + 1e-6
    for p_new, p_old in zip(common, old):
        p_new, p_old = p_new.ravel(), p_old.ravel()
        # Inside both beams: as before; in the transmitter's beam only: untouched now.
        np.testing.assert_array_equal(p_new[in_t & in_r], p_old[in_t & in_r])
        assert np.all(p_new[in_t & out_r] == 0.0)
        assert np.any(p_old[in_t & out_r] > 0.0)  # the old rule did update them
        assert np.any(p_new[in_t & in_r] > 0.0)
    # A hand-picked cell on the ellipse, left of the transmitter's line of sight
    # (outside the receiver's beam), and one on the ellipse inside both beams.
    occ_new = bu.occupancy_from_grids(*common)
    occ_old = bu.occupancy_from_grids(*old)
    left = SPEC.rowcol(-0.1, 0.557)  # |P - T| + |P - R| = 1.2 m
    a, f = path / 2, 0.1
    y_mid = math.sqrt(a * a - f * f)  # the ellipse above the midpoint of T and R
    mid = SPEC.rowcol(0.1, y_mid)
    assert occ_new[left] == 0.5 and occ_old[left] != 0.5
    assert occ_new[mid] > 0.5 and occ_new[mid] == occ_old[mid]
    # The default, both beams widened to the effective half beamwidth of the 1.2 m path
    # (the arcs' own clipping): a cell within theta_e of both lines of sight but more
    # than theta0 off the receiver's is updated; one beyond theta_e of it is not.
    theta_e = float(effective_half_beamwidth([path], theta0)[0])
    assert theta_e > theta0
    eff = bu.elfes_grids(arcs, SPEC, **kw)
    bearing_t_e = np.abs(bearing_t) < theta_e - 1e-6
    wide = bearing_t_e & (np.abs(bearing_r) > theta0 + 1e-6) & (np.abs(bearing_r) < theta_e - 1e-6)
    beyond = np.abs(bearing_r) > theta_e + 1e-6
    for p_eff in eff:
        assert np.any(p_eff.ravel()[wide] > 0.0)
        assert np.all(p_eff.ravel()[beyond] == 0.0)


def test_bu_without_readings_uses_the_arcs_span_and_the_polaroid_near_field(gm):
    arcs = gm.random_arcs(2, n=6, spec=SPEC, ellipses=0.0)
    result = bu.BU().build(arcs, bu.BUConfig(r_eps=0.03), context=sm.MethodContext(spec=SPEC))
    r_min = bu.near_field_limit(sm.TransducerModel.preset("polaroid-6500"))
    *_, ref_p = _reference(arcs, SPEC, theta0=gm.HALF_BEAM, r_min=r_min, r_eps=0.03)
    assert np.max(np.abs(result.layers["occupancy"] - ref_p)) < 1e-9


def test_bu_regions_of_a_single_reading():
    arcs = ArcSet.from_arrays(
        tx_xy=[[0.0, 0.0]], path=[1.0], phi_lo=[math.pi / 2 - 0.2], phi_hi=[math.pi / 2 + 0.2]
    )
    ctx = sm.MethodContext(spec=SPEC)
    p = bu.BU().build(arcs, bu.BUConfig(r_min=0.05), context=ctx).layers["occupancy"]
    rows, cols = SPEC.rowcol([0.0, 0.0, 0.0, 0.3, 0.0], [0.3, 0.5, 0.6, 0.3, 0.02])
    empty, band, behind, outside, near = p[rows, cols]
    assert empty < 0.5  # inside the cone, nearer than r - r_eps
    assert band > 0.9  # on the line of sight at the measured range
    assert behind == 0.5 and outside == 0.5 and near == 0.5  # never updated
    assert np.all((p >= 0.0) & (p <= 1.0))


def test_bu_marks_a_wall_seen_many_times_as_occupied(gm):
    readings = gm.wall_readings(n=400, wall_y=0.6)
    readings = readings.take(readings.monostatic)
    arcs = sm.arcs_from_readings(readings)
    result = bu.BU().build(
        arcs, bu.BUConfig(), context=sm.MethodContext(spec=SPEC, readings=readings)
    )
    rows, cols = np.nonzero(result.grid)
    assert rows.size > 0
    _, y = SPEC.xy(rows, cols)
    assert np.all(np.abs(y - 0.6) <= 0.025)


def test_bu_higher_thresholds_keep_fewer_cells(small):
    readings, arcs = small
    ctx = sm.MethodContext(spec=SPEC, readings=readings)
    grids = [
        bu.BU().build(arcs, bu.BUConfig(threshold=t), context=ctx).grid for t in (0.0, 0.6, 0.9)
    ]
    assert not np.any(grids[1] & ~grids[0]) and not np.any(grids[2] & ~grids[1])
    assert grids[0].sum() > grids[2].sum()
    p = bu.BU().build(arcs, bu.BUConfig(), context=ctx).layers["occupancy"]
    assert np.array_equal(grids[0], p > 0.5)  # unknown cells (0.5) are never occupied


def test_near_field_limit_is_the_papers_r_min():
    r_min = bu.near_field_limit(sm.TransducerModel.preset("polaroid-6500"))
    assert r_min == pytest.approx(0.057, abs=0.001)  # paper section 2: r_min = 5.7 cm


def test_occupancy_from_grids_maps_the_elfes_combination_to_0_1():
    p = bu.occupancy_from_grids(np.array([0.0, 0.3, 0.9, 1.0]), np.array([0.0, 0.3, 0.2, 0.0]))
    assert p.tolist() == pytest.approx([0.5, 0.65, 0.05, 0.0])


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"threshold": 1.5}, "threshold"),
        ({"r_eps": 0}, "r_eps"),
        ({"r_min": -0.1}, "r_min"),
        ({"bistatic": "both"}, "bistatic"),
        ({"bistatic_sector": "both"}, "bistatic_sector"),
    ],
)
def test_bu_rejects_bad_parameters(overrides, match):
    with pytest.raises(ConfigError, match=match):
        configure(bu.BU(), overrides)


def test_bu_defaults_are_the_papers_choices():
    config = bu.BU().default_config()
    assert (config.threshold, config.r_eps, config.r_min) == (0.999, 0.02, None)
    assert configure(bu.BU(), {"r_eps_cm": "3"}).r_eps == pytest.approx(0.03)


def test_bu_registers_through_its_hook(gm):
    method = gm.registered(bu, "bu")
    assert isinstance(method, bu.BU)
    assert method.kind == "grid"
    assert isinstance(sm.load_registries().methods["bu"], bu.BU)


def test_bu_parameters_accept_numpy_numbers_as_float():
    config = bu.BUConfig(threshold=np.float32(0.5), r_eps=np.float64(0.03), r_min=0)
    assert type(config.threshold) is float and type(config.r_min) is float
    assert config.r_eps == 0.03


def test_bu_result_does_not_depend_on_the_chunk_size(small, monkeypatch):
    readings, arcs = small
    kw = {"half_beamwidth": readings.sensors.half_beamwidth, "r_min": 0.05}
    whole = bu.elfes_grids(arcs, SPEC, **kw)
    monkeypatch.setattr(bu, "_CHUNK", 37)
    chunked = bu.elfes_grids(arcs, SPEC, **kw)
    for a, b in zip(whole, chunked):
        assert np.max(np.abs(a - b)) < 1e-12


def test_bu_readings_whose_sectors_miss_the_grid_change_nothing():
    """A sector wholly below, above, left or right of the grid updates no cell: the map with
    them equals the map without them (issue 16: the row range of a sector below the grid)."""
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.05, shape=(20, 20))  # 1 m x 1 m
    up, down, left, right = math.pi / 2, -math.pi / 2, math.pi, 0.0
    hb = 0.2
    inside = ArcSet.from_arrays(tx_xy=[[0.5, 0.1]], path=[1.0], phi_lo=[up - hb], phi_hi=[up + hb])
    outside = ArcSet.from_arrays(
        tx_xy=[[0.5, -0.3], [0.5, 1.3], [-0.3, 0.5], [1.3, 0.5], [0.5, -0.05]],
        path=[0.6, 0.6, 0.6, 0.6, 0.6],
        phi_lo=[down - hb, up - hb, left - hb, right - hb, down - hb],
        phi_hi=[down + hb, up + hb, left + hb, right + hb, down + hb],
    )
    ctx = sm.MethodContext(spec=spec)
    config = bu.BUConfig(r_min=0.02)
    alone = bu.BU().build(inside, config, context=ctx).layers["occupancy"]
    assert np.any(alone != 0.5)
    nothing = bu.BU().build(outside, config, context=ctx).layers["occupancy"]
    assert np.all(nothing == 0.5)
    both = ArcSet.from_arrays(
        tx_xy=np.concatenate([outside.tx_xy, inside.tx_xy]),
        path=np.concatenate([outside.path, inside.path]),
        phi_lo=np.concatenate([outside.phi_lo, inside.phi_lo]),
        phi_hi=np.concatenate([outside.phi_hi, inside.phi_hi]),
    )
    np.testing.assert_array_equal(
        bu.BU().build(both, config, context=ctx).layers["occupancy"], alone
    )


def _sums_by_engine(monkeypatch, engine, arcs, spec, **kw):
    monkeypatch.setenv("SONARMAP_NUMBA", engine)
    return bu.elfes_grids(arcs, spec, **kw)


@pytest.mark.parametrize("sector", ["effective", "common", "transmitter"])
def test_bu_numba_kernels_give_the_numpy_maps_bit_for_bit(small, gm, monkeypatch, sector):
    """The optional compiled loop (``_bu_jit``) adds the very fixed-point terms numpy does."""
    pytest.importorskip("numba")
    readings, arcs = small
    wide = gm.random_arcs(7, n=40, spec=SPEC, ellipses=0.5)  # any heading, sectors off the grid
    kw = {"half_beamwidth": readings.sensors.half_beamwidth, "r_min": 0.05, "r_eps": 0.03}
    for case in (arcs, wide):
        numpy_maps = _sums_by_engine(monkeypatch, "0", case, SPEC, **kw, bistatic_sector=sector)
        jit_maps = _sums_by_engine(monkeypatch, "1", case, SPEC, **kw, bistatic_sector=sector)
        assert np.any(numpy_maps[0] > 0) and np.any(numpy_maps[1] > 0)
        for a, b in zip(numpy_maps, jit_maps):
            assert np.array_equal(a, b)


def test_bu_numba_kernels_wait_for_enough_cells_by_default(monkeypatch):
    """Unset (``auto``), the kernels start at ``MIN_CELLS``; ``0`` never runs them."""
    from sonarmap_plugins import _bu_jit

    monkeypatch.delenv("SONARMAP_NUMBA", raising=False)
    assert not _bu_jit.wanted(_bu_jit.MIN_CELLS - 1)
    monkeypatch.setenv("SONARMAP_NUMBA", "0")
    assert not _bu_jit.wanted(10**12)


def test_bu_elliptical_sector_is_cut_to_the_receivers_beam():
    """Under ``common`` an ellipse's terms cover no cell outside the receiver's beam (they
    would be zero), and every cell inside both beams and the band is still there."""
    theta0 = math.radians(12.5)
    tx, rx = np.array([0.0, 0.0]), np.array([0.2, 0.0])
    psi_t, psi_r = math.pi / 2, math.pi / 2 + math.radians(15.0)
    arcs = ArcSet.from_arrays(
        tx_xy=[tx], rx_xy=[rx], path=[1.2], phi_lo=[psi_t - theta0], phi_hi=[psi_t + theta0],
        tx_heading=[psi_t], rx_heading=[psi_r],
    )  # fmt: skip
    kw = {"half_beamwidth": theta0, "r_min": 0.05}
    (flat, _, _, _), *more = bu.elfes_terms(arcs, SPEC, **kw, bistatic_sector="common")
    assert not more
    (flat_t, _, _, _), *_ = bu.elfes_terms(arcs, SPEC, **kw, bistatic_sector="transmitter")
    x, y = (a.ravel() for a in np.moveaxis(SPEC.cell_centers(), -1, 0))
    off_r = np.abs(np.arctan2(y - rx[1], x - rx[0]) - psi_r)
    assert np.all(off_r[flat] <= theta0 + 1e-6)
    inside = np.intersect1d(flat_t, np.flatnonzero(off_r < theta0 - 1e-6))
    assert inside.size > 100 and np.all(np.isin(inside, flat))
    assert flat.size < 0.8 * flat_t.size


@pytest.mark.parametrize("sector", ["effective", "transmitter"])
def test_bu_compiled_sector_pairs_are_numpys(small, gm, monkeypatch, sector):
    """The kernel's (arc, row, interval) pairs equal numpy's, edges along the axes included."""
    pytest.importorskip("numba")
    monkeypatch.setenv("SONARMAP_NUMBA", "1")
    readings, arcs = small
    theta0 = readings.sensors.half_beamwidth
    wide = gm.random_arcs(11, n=40, spec=SPEC, ellipses=0.5)
    # an edge exactly along +x (sin(psi - theta0) == 0) and one along -x
    heading = np.array([theta0, -theta0, math.pi - theta0, math.pi / 2])
    edge = ArcSet.from_arrays(
        tx_xy=[[0.0, 0.3]] * 4, path=[0.8] * 4, phi_lo=heading - theta0, phi_hi=heading + theta0,
        tx_heading=heading,
    )  # fmt: skip
    kw = {"half_beamwidth": theta0, "r_eps": 0.02, "bistatic_sector": sector}
    for case in (arcs, wide, edge):
        want = bu._sectors(case, SPEC, **kw)
        got = bu._sectors(case, SPEC, **kw, compiled=True)
        assert got.fast and not want.fast and want.n.size > 0
        for name in ("arc", "row", "c_lo", "j0", "n"):
            assert np.array_equal(getattr(want, name), getattr(got, name)), name
