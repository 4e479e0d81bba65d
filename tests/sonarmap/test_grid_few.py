"""arc_cells_few: the few-arcs path of the supercover, bit-identical to arc_cells (and so
is its compiled form for the on-line mappers, _online_jit.FiringCells)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from numba_mode import numba_mode

from sonarmap import _online_jit
from sonarmap.arcs import ArcSet
from sonarmap.grid import GridSpec, arc_cells, arc_cells_few


def assert_same(arcs: ArcSet, spec: GridSpec) -> None:
    want = arc_cells(arcs, spec)
    got = arc_cells_few(arcs, spec)
    for name, arr in zip(("arc", "row", "col"), got, strict=True):
        assert arr.dtype == np.int64
        np.testing.assert_array_equal(arr, getattr(want, name), err_msg=name)
    # the on-line mappers' compiled form of the same (sonarmap._online_jit), when numba is in
    with numba_mode("1"):
        fast = _online_jit.FiringCells(spec)(arcs) if _online_jit.enabled() else None
    if fast is not None:  # (None: the numpy code decides this input)
        np.testing.assert_array_equal(fast[0], want.arc)
        np.testing.assert_array_equal(fast[1], want.row * spec.shape[1] + want.col)


@st.composite
def one_arc(draw: st.DrawFn, res: float) -> tuple[float, ...]:
    """A circle or ellipse from floats; sometimes snapped to the grid (vertex, tangent)."""
    snap = draw(st.sampled_from(["free", "vertex", "tangent"]))
    if snap == "free":
        tx = (draw(st.floats(-0.6, 0.6)), draw(st.floats(-0.6, 0.6)))
        r = draw(st.floats(0.005, 1.5))
    else:  # centre on a grid vertex, radius a whole number of cells: through vertices
        tx = (draw(st.integers(-10, 10)) * res, draw(st.integers(-10, 10)) * res)
        r = draw(st.integers(1, 30)) * res
    if draw(st.booleans()):
        rx, path = tx, 2.0 * r
    else:
        dist = draw(st.floats(0.001, 0.4))
        ang = draw(st.floats(-math.pi, math.pi))
        rx = (tx[0] + dist * math.cos(ang), tx[1] + dist * math.sin(ang))
        path = dist + r
    if snap == "tangent":  # centred on an axis direction: tangent to a grid line there
        lo = draw(st.sampled_from([0.0, math.pi / 2, math.pi, -math.pi / 2])) - 0.2
        span = 0.4
    else:
        lo = draw(st.floats(-math.pi, math.pi))
        span = draw(st.one_of(st.just(0.0), st.floats(0.0, 0.99 * math.pi)))
    return (*tx, *rx, path, lo, lo + span)


@st.composite
def scenes(draw: st.DrawFn) -> tuple[ArcSet, GridSpec]:
    """1-6 arcs (circles, ellipses or both) on a dyadic or a float grid around them."""
    res = draw(st.one_of(st.sampled_from([0.0625, 0.125, 0.03125]), st.floats(0.01, 0.25)))
    ox = draw(st.one_of(st.just(-1.0), st.floats(-2.3, -0.2)))
    oy = draw(st.one_of(st.just(-1.0), st.floats(-2.3, -0.2)))
    spec = GridSpec(
        origin=(ox, oy),
        resolution=res,
        shape=(draw(st.integers(1, 150)), draw(st.integers(1, 150))),
    )
    rows = np.array(draw(st.lists(one_arc(res), min_size=1, max_size=6)))
    arcs = ArcSet.from_arrays(
        tx_xy=rows[:, 0:2], rx_xy=rows[:, 2:4], path=rows[:, 4], phi_lo=rows[:, 5],
        phi_hi=rows[:, 6],
    )  # fmt: skip
    return arcs, spec


@settings(max_examples=120, deadline=None)
@given(scenes())
@example(  # a circle through the vertex (2, 1) (radius sqrt(5)) and one just past it
    (
        ArcSet.from_arrays(
            tx_xy=[[0.0, 0.0]] * 2,
            path=[2 * math.sqrt(5.0), 2 * 2.24],
            phi_lo=[0.3] * 2,
            phi_hi=[0.6] * 2,
        ),
        GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(4, 4)),
    )
)
@example(  # tangent to x = 2 at phi = 0 (the stretch's middle is on the line) and y = 2
    (
        ArcSet.from_arrays(
            tx_xy=[[1.0, 0.5], [1.5, 1.0]], path=[2.0, 2.0], phi_lo=[-0.2, 1.2], phi_hi=[0.2, 1.9]
        ),
        GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(4, 4)),
    )
)
def test_arc_cells_few_equals_arc_cells(scene: tuple[ArcSet, GridSpec]) -> None:
    assert_same(*scene)


def test_arc_cells_few_on_firings_of_a_run() -> None:
    import sonarmap as sm

    run = sm.simulate("corner-90")
    arcs = sm.arcs_from_readings(run.readings)
    spec = GridSpec.from_bounds(run.grid.bounds, 0.01)
    for lo in range(0, len(arcs), 3):  # each firing's arcs, and all at once
        assert_same(arcs.take(np.arange(lo, min(lo + 3, len(arcs)))), spec)
    assert_same(arcs, spec)


def test_arc_cells_few_hands_large_sets_to_arc_cells(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(5)
    m = 80  # above _FEW_ARCS
    tx = rng.uniform(-1, 1, (m, 2))
    lo = rng.uniform(-3, 3, m)
    rx = tx + rng.uniform(-0.1, 0.1, (m, 2))
    path = rng.uniform(0.5, 2.0, m)
    arcs = ArcSet.from_arrays(tx_xy=tx, rx_xy=rx, path=path, phi_lo=lo, phi_hi=lo + 0.4)
    spec = GridSpec.from_bounds((-2.0, -2.0, 2.0, 2.0), 0.02)
    assert_same(arcs, spec)
    assert_same(arcs.take(np.arange(5)), spec)
    monkeypatch.setattr("sonarmap.grid._CHUNK_CROSSINGS", 300)  # several chunks: arc_cells's
    assert_same(arcs.take(np.arange(5)), spec)
    empty = arc_cells_few(arcs.take(np.zeros(0, dtype=np.int64)), spec)
    assert [a.shape for a in empty] == [(0,)] * 3
