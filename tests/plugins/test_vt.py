"""Voting and thresholding (paper section 3.2)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_strategies import arc_sets
from hypothesis import given, settings
from hypothesis import strategies as st
from sonarmap_plugins import vt

import sonarmap as sm
from sonarmap.arcs import ArcSet
from sonarmap.grid import GridSpec, vote_grid
from sonarmap.methods import ConfigError, configure


@settings(max_examples=40, deadline=None)
@given(arcs=arc_sets(max_arcs=30), threshold=st.integers(1, 8))
def test_vt_keeps_exactly_the_cells_with_enough_votes(gm, arcs, threshold):
    result = vt.VT().build(arcs, vt.VTConfig(threshold=threshold), context=gm.context())
    votes = vote_grid(arcs, gm.SMALL)
    assert np.array_equal(result.layers["votes"], votes)
    assert np.array_equal(result.grid, (votes >= threshold) & (votes > 0))


def test_vt_with_threshold_1_is_the_binary_arc_map(gm):
    arcs = gm.random_arcs(11, n=50)
    result = vt.VT().build(arcs, vt.VTConfig(threshold=1), context=gm.context())
    assert np.array_equal(result.grid, vote_grid(arcs, gm.SMALL) > 0)
    assert result.grid.any()


def test_vt_keeps_only_the_neighbourhood_of_a_crossing():
    spec = GridSpec(origin=(-1.0, -1.0), resolution=0.01, shape=(200, 200))
    # Two circles of radius 0.5 about (-0.3, 0) and (0.3, 0) cross at (0, 0.4).
    arcs = ArcSet.from_arrays(
        tx_xy=[[-0.3, 0.0], [0.3, 0.0]],
        path=[1.0, 1.0],
        phi_lo=[math.atan2(0.4, 0.3) - 0.2, math.atan2(0.4, -0.3) - 0.2],
        phi_hi=[math.atan2(0.4, 0.3) + 0.2, math.atan2(0.4, -0.3) + 0.2],
    )
    result = vt.VT().build(arcs, vt.VTConfig(threshold=2), context=sm.MethodContext(spec=spec))
    rows, cols = np.nonzero(result.grid)
    assert rows.size > 0
    x, y = spec.xy(rows, cols)
    assert np.max(np.hypot(x - 0.0, y - 0.4)) < 0.03


def test_vt_default_is_the_papers_threshold_4():
    assert vt.VT().default_config() == vt.VTConfig(threshold=4)


def test_vt_threshold_must_be_an_integer():
    with pytest.raises(ConfigError, match="threshold"):
        configure(vt.VT(), {"threshold": "2.5"})
    with pytest.raises(ConfigError, match="threshold"):
        vt.VTConfig(threshold=2.5)  # type: ignore[arg-type]
    assert configure(vt.VT(), {"threshold": "6"}).threshold == 6


def test_vt_registers_through_its_hook(gm):
    method = gm.registered(vt, "vt")
    assert isinstance(method, vt.VT)
    assert method.kind == "grid"
    assert isinstance(sm.load_registries().methods["vt"], vt.VT)


def test_vt_threshold_accepts_numpy_integers_as_int():
    config = vt.VTConfig(threshold=np.int64(3))
    assert config.threshold == 3 and type(config.threshold) is int


@pytest.mark.parametrize("tiled", [False, True])
def test_vt_online_keeps_cells_with_exactly_the_threshold_of_votes(tiled):
    # One sensor fires once from (0, 0) and three times from (0, 2): the first arc's cells have
    # exactly 1 vote, the second's exactly 3, so each threshold 1-4 keeps a known set (on a
    # fixed grid, updated cell by cell, and on growing tiles, thresholded when read).
    sensors = sm.SensorArray.preset("nomad200-front3")
    pose = [(0.0, 0.0, 0.0)] + [(0.0, 2.0, 0.0)] * 3
    readings = sm.Readings.from_robot(sensors=sensors, t=[0.0, 0.04, 0.08, 0.12], tx=[1] * 4,
                                      rx=[1] * 4, pose=pose, path=[2.0] * 4)  # fmt: skip
    where = {"resolution": 1 / 64, "tile": 32} if tiled else {"grid": GridSpec.from_bounds(
        (-0.5, -1.5, 3.0, 3.5), 1 / 64)}  # fmt: skip
    for threshold in (1, 2, 3, 4):
        mapper = sm.online("vt", sensors=sensors, threshold=threshold, **where)
        mapper.update(readings)
        got = mapper.map()
        votes = got.layers["votes"]
        assert np.any(votes == 1) and np.any(votes == 3) and np.all(np.isin(votes, [0, 1, 3]))
        assert np.array_equal(got.grid, votes >= threshold)


def test_vt_threshold_must_be_at_least_1():
    vt.VTConfig(threshold=1)
    with pytest.raises(ConfigError, match="threshold"):
        vt.VTConfig(threshold=0)
