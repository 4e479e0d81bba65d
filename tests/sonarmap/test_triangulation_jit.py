"""The optional compiled pair loop of ``triangulate_arcs`` (``_triangulation_jit``) gives the
numpy code's reasons, points, covariances and angles bit for bit (issue 13)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sonarmap import io
from sonarmap.arcs import ArcSet, arcs_from_readings
from sonarmap.triangulation import TriangulationFailure, triangulate_arcs, window_pairs

ROOM = Path(__file__).resolve().parents[1] / "data" / "replicas" / "room.run.npz"


def _by_engine(monkeypatch, engine, arcs, pairs, **kw):
    monkeypatch.setenv("SONARMAP_NUMBA", engine)
    return triangulate_arcs(arcs, pairs, **kw)


def _assert_same_bits(a, b):
    assert np.array_equal(a.reason, b.reason)
    for name in ("points", "cov", "gamma"):  # NaN where undefined: compare the bits
        x, y = getattr(a, name), getattr(b, name)
        assert np.array_equal(x.view(np.uint64), y.view(np.uint64)), name


def _edge_arcs(seed: int, n: int = 150, margin: float = 0.0) -> ArcSet:
    """Three readings of each target; two thirds with a beam edge, once widened by
    ``margin``, on the target's bearing (C4's angle fallback); some elliptical, some
    pairs at one transmitter."""
    rng = np.random.default_rng(seed)
    target = np.repeat(rng.uniform(-1.0, 1.0, (n // 3, 2)), 3, axis=0)  # 3 readings each
    away = rng.uniform(-math.pi, math.pi, n)
    tx = target + rng.uniform(0.1, 0.5, n)[:, None] * np.stack([np.cos(away), np.sin(away)], 1)
    tx[1::15] = tx[::15]  # zero baselines
    d = target - tx
    bearing = np.arctan2(d[:, 1], d[:, 0])
    noisy = rng.random(n) < 0.5
    path = 2 * np.hypot(d[:, 0], d[:, 1]) + np.where(noisy, rng.normal(0.0, 0.004, n), 0.0)
    half = rng.uniform(0.05, 1.5, n)
    side = rng.integers(0, 3, n)  # 0: inside, 1: lower edge, 2: upper edge on the bearing
    lo = np.select(
        [side == 1, side == 2],
        [bearing + margin, bearing - margin - 2 * half],
        bearing - 2 * half * rng.random(n),
    )
    hi = lo + 2 * half
    rx = np.where((rng.random(n) < 0.1)[:, None], tx + 0.1, tx)
    return ArcSet.from_arrays(tx_xy=tx, rx_xy=rx, path=path, phi_lo=lo, phi_hi=hi)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_triangulation_kernels_match_numpy_on_random_arcs(monkeypatch, seed):
    pytest.importorskip("numba")
    margin = [0.0, 0.02, 0.3][seed]
    arcs = _edge_arcs(seed, margin=margin)
    pairs = window_pairs(np.arange(len(arcs)) // 3, 4)
    kw = {"beam_margin": margin, "max_baseline": 0.8, "min_baseline": 0.05}
    from sonarmap import _triangulation_jit

    edges = []
    wrap = _triangulation_jit.wrap_angle
    monkeypatch.setattr(_triangulation_jit, "wrap_angle", lambda d: edges.append(d) or wrap(d))
    a = _by_engine(monkeypatch, "0", arcs, pairs, **kw)
    b = _by_engine(monkeypatch, "1", arcs, pairs, **kw)
    assert edges and edges[0].size > 10  # C4's angle fallback ran in the kernels' path
    # every outcome occurs, so every branch of the kernels ran
    assert set(np.unique(a.reason)) == {int(c) for c in TriangulationFailure}
    _assert_same_bits(a, b)


def test_triangulation_kernels_match_numpy_on_the_room_replica(monkeypatch):
    pytest.importorskip("numba")
    run = io.read(ROOM)
    arcs = arcs_from_readings(run.readings)
    pairs = window_pairs(np.arange(len(arcs)) // 24, 3)  # about 2 scans of 24 firings
    a = _by_engine(monkeypatch, "0", arcs, pairs)
    b = _by_engine(monkeypatch, "1", arcs, pairs)
    assert np.count_nonzero(a.ok) > 100
    _assert_same_bits(a, b)


def test_triangulation_kernels_match_numpy_across_chunks(monkeypatch):
    pytest.importorskip("numba")
    from sonarmap import triangulation

    monkeypatch.setattr(triangulation, "_CHUNK_PAIRS", 1000)
    arcs = _edge_arcs(3, n=900)
    pairs = window_pairs(np.arange(len(arcs)) // 3, 4)
    assert len(pairs) > 2500
    kw = {"max_baseline": 0.8}
    _assert_same_bits(
        _by_engine(monkeypatch, "0", arcs, pairs, **kw),
        _by_engine(monkeypatch, "1", arcs, pairs, **kw),
    )


def test_triangulation_kernels_wait_for_enough_pairs_by_default(monkeypatch):
    """Unset (``auto``), the kernels start at ``MIN_PAIRS``; ``0`` never runs them."""
    from sonarmap import _triangulation_jit

    monkeypatch.delenv("SONARMAP_NUMBA", raising=False)
    assert not _triangulation_jit.wanted(_triangulation_jit.MIN_PAIRS - 1)
    monkeypatch.setenv("SONARMAP_NUMBA", "0")
    assert not _triangulation_jit.wanted(10**12)


def test_triangulation_kernels_on_no_pairs(monkeypatch):
    pytest.importorskip("numba")
    arcs = _edge_arcs(4, n=12)
    b = _by_engine(monkeypatch, "1", arcs, np.zeros((0, 2), dtype=np.int64))
    assert len(b) == 0 and b.points.shape == (0, 2) and b.cov.shape == (0, 2, 2)


@pytest.mark.parametrize("seed", [0, 1])
def test_diameter_kernel_matches_numpy(monkeypatch, seed):
    """fuse_by_reading's per-reading maxima (``_group_diameters``) by the kernel, bit for bit:
    random groups of 1-40 points, some of them on a lattice (ties at the maximum)."""
    pytest.importorskip("numba")
    from sonarmap.triangulation import fuse_by_reading

    rng = np.random.default_rng(seed)
    n_items, n_pairs = 60, 900
    pairs = rng.integers(0, n_items, (n_pairs, 2))
    points = rng.normal(0.0, 1.0, (n_pairs, 2))
    points[::3] = np.round(points[::3] * 2) / 2  # equal lengths
    cov = rng.random((n_pairs, 2, 2))
    fused = []
    for engine in ("0", "1"):
        monkeypatch.setenv("SONARMAP_NUMBA", engine)
        fused.append(fuse_by_reading(pairs, points, cov, n_items + 3))  # 3 empty items
    for name in ("n_t", "points", "deviation", "diameter", "cov"):
        x, y = getattr(fused[0], name), getattr(fused[1], name)
        assert np.array_equal(x.view(np.uint8), y.view(np.uint8)), name
    assert np.isnan(fused[1].diameter[-1]) and np.all(fused[1].diameter[:n_items] > 0)
