"""TBF's reading selection: the range-margin test (C1) and the edge-only rule.

Each test here pins one rule of :func:`sonarmap_plugins.tbf.analyse` whose
mutation the rest of the suite did not notice (issue 16).
"""

from __future__ import annotations

import numpy as np
from sonarmap_plugins import tbf

import sonarmap as sm
from sonarmap.arcs import ArcKind


def test_range_margin_drops_every_reading_beyond_max_range_minus_the_margin(gm):
    # Paper §3.7 / research/algorithms.md (TBF, C1): a reading is used only when its
    # range is below the sensor's maximum range less the margin.
    readings, _ = gm.wall_pole_pass()
    arcs = sm.arcs_from_readings(readings)
    circle = np.flatnonzero(arcs.kind == ArcKind.CIRCLE)
    ranges = arcs.path[circle] / 2.0
    limit = 0.7  # below the wall (0.77 m), inside the spread of the pole ranges
    assert np.any(ranges <= limit) and np.any(ranges > limit)
    margin = readings.sensors.max_range - limit
    result = tbf.analyse(arcs, tbf.TBFConfig(max_range_margin=margin), readings=readings)
    np.testing.assert_array_equal(np.sort(result.arc), circle[ranges <= limit])
    # And with the default margin, every reading of this short-range pass is kept.
    kept = tbf.analyse(arcs, tbf.TBFConfig(), readings=readings)
    np.testing.assert_array_equal(np.sort(kept.arc), circle)


def test_online_tbf_applies_the_same_range_margin(gm):
    # The on-line form's C1: with the margin that leaves only ranges up to 0.7 m, the points
    # after every reading is in are batch TBF's with that margin, which differ from the
    # default margin's (a pole reading beyond 0.7 m is dropped).
    readings, _ = gm.wall_pole_pass()
    margin = readings.sensors.max_range - 0.7
    batch = gm.tbf_batch(readings, max_range_margin=margin)
    assert batch.coords.shape != gm.tbf_batch(readings).coords.shape  # the default margin's
    gm.assert_tbf_online_matches(readings, batch, max_range_margin=margin)


def test_edges_only_keeps_only_edge_like_readings_that_triangulated_often_enough(gm):
    readings, _ = gm.wall_pole_pass()
    arcs = sm.arcs_from_readings(readings)
    config = tbf.TBFConfig(edges_only=True, min_triangulations=15)
    result = tbf.analyse(arcs, config, readings=readings)
    n_t = result.fused.n_t
    edge_like = result.fused.edge_like(config.max_deviation, measure=config.deviation)
    # The pass has edge-like readings on both sides of the count threshold ...
    assert np.any(edge_like & (n_t >= 15)) and np.any(edge_like & (n_t < 15))
    # ... and exactly the edge-like ones with enough triangulations are selected.
    np.testing.assert_array_equal(result.selected, edge_like & (n_t >= 15))
    np.testing.assert_array_equal(result.edge, result.selected)
