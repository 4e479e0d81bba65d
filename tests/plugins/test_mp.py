"""Morphological processing: thinning of the binary arc map (paper section 3.4)."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_strategies import arc_sets
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from sonarmap_plugins import mp, vt

import sonarmap as sm
from sonarmap.grid import vote_grid
from sonarmap.methods import ConfigError, configure

images = hnp.arrays(bool, hnp.array_shapes(min_dims=2, max_dims=2, min_side=1, max_side=12))


def _reference_thin(image, m):
    """One thinning pass, pixel by pixel, straight from the paper's description."""
    rows, cols = image.shape
    out = image.copy()
    for r in range(rows):
        for c in range(cols):
            if not image[r, c]:
                continue
            n = 0
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    rr, cc = r + dr, c + dc
                    if (dr or dc) and 0 <= rr < rows and 0 <= cc < cols and image[rr, cc]:
                        n += 1
            if n < m:
                out[r, c] = False
    return out


@settings(max_examples=80, deadline=None)
@given(image=images, m=st.integers(0, 8))
def test_thin_matches_a_pixel_by_pixel_reference(image, m):
    assert np.array_equal(mp.thin(image, m), _reference_thin(image, m))


@settings(max_examples=40, deadline=None)
@given(image=images, m=st.integers(0, 8), k=st.integers(1, 4))
def test_repeated_thinning_is_the_pass_applied_again(image, m, k):
    expected = image
    for _ in range(k):
        expected = _reference_thin(expected, m)
    assert np.array_equal(mp.thin(image, m, iterations=k), expected)


def test_erosion_keeps_only_cells_with_full_support():
    image = np.zeros((9, 9), dtype=bool)
    image[2:7, 2:7] = True
    expected = np.zeros_like(image)
    expected[3:6, 3:6] = True
    assert np.array_equal(mp.thin(image, 8), expected)
    assert np.array_equal(
        mp.thin(image, 8, iterations=2), expected & (mp.neighbour_counts(expected) == 8)
    )


def test_pruning_removes_only_isolated_cells():
    image = np.zeros((6, 6), dtype=bool)
    image[0, 0] = True  # isolated
    image[3, 3] = image[4, 4] = True  # a diagonal pair supports each other
    expected = image.copy()
    expected[0, 0] = False
    assert np.array_equal(mp.thin(image, 1), expected)


@settings(max_examples=30, deadline=None)
@given(arcs=arc_sets(max_arcs=30))
def test_mp_with_m_0_and_vt_with_threshold_1_both_return_the_binary_arc_map(gm, arcs):
    ctx = gm.context()
    uam = vote_grid(arcs, gm.SMALL) > 0
    by_mp = mp.MP().build(arcs, mp.MPConfig(m=0), context=ctx)
    by_vt = vt.VT().build(arcs, vt.VTConfig(threshold=1), context=ctx)
    assert np.array_equal(by_mp.grid, uam)
    assert np.array_equal(by_vt.grid, uam)


@settings(max_examples=30, deadline=None)
@given(arcs=arc_sets(max_arcs=60), m=st.integers(0, 8), k=st.integers(1, 3))
def test_mp_thins_the_binary_arc_map(gm, arcs, m, k):
    result = mp.MP().build(arcs, mp.MPConfig(m=m, iterations=k), context=gm.context())
    votes = vote_grid(arcs, gm.SMALL)
    assert np.array_equal(result.layers["votes"], votes)
    assert np.array_equal(result.grid, mp.thin(votes > 0, m, iterations=k))
    assert not np.any(result.grid & (votes == 0))


def test_mp_defaults_are_the_papers_single_pass_of_order_7():
    assert mp.MP().default_config() == mp.MPConfig(m=7, iterations=1)


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"m": 9}, "m must be in \\[0, 8\\]"),
        ({"m": -1}, "m must be in \\[0, 8\\]"),
        ({"iterations": 0}, "iterations"),
    ],
)
def test_mp_rejects_bad_parameters(overrides, match):
    with pytest.raises(ConfigError, match=match):
        configure(mp.MP(), overrides)


def test_mp_registers_through_its_hook(gm):
    method = gm.registered(mp, "mp")
    assert isinstance(method, mp.MP)
    assert method.kind == "grid"
    assert isinstance(sm.load_registries().methods["mp"], mp.MP)


def test_mp_parameters_accept_numpy_integers_as_int():
    config = mp.MPConfig(m=np.int32(5), iterations=np.int64(2))
    assert (config.m, config.iterations) == (5, 2)
    assert type(config.m) is int and type(config.iterations) is int


@pytest.mark.parametrize(
    ("field", "value"), [("m", 6.5), ("m", 7.0), ("iterations", 1.5), ("m", True), ("m", "7")]
)
def test_mp_parameters_must_be_integers_not_floats_bools_or_strings(field, value):
    """A float (even a whole one), a bool or a string is refused by name, not truncated."""
    with pytest.raises(ConfigError, match=f"mp: {field} must be an integer"):
        mp.MPConfig(**{field: value})


def test_mp_iterations_go_up_to_100():
    assert mp.MPConfig(iterations=100).iterations == 100
    with pytest.raises(ConfigError, match="iterations"):
        mp.MPConfig(iterations=101)
