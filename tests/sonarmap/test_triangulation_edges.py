"""Edges of :mod:`sonarmap.triangulation` with hand-derived values (mutation run, issue 16)."""

from __future__ import annotations

import math

import numpy as np

from sonarmap import ArcSet, Readings, SensorArray
from sonarmap.triangulation import scan_index, triangulate_arcs


def _arcs_at(target: tuple[float, float], tx: list[list[float]], half: float = 0.2) -> ArcSet:
    """Arcs of monostatic readings of a point ``target`` from each transmitter, beam +/- half."""
    t = np.asarray(tx, dtype=np.float64)
    d = np.asarray(target) - t
    bearing = np.arctan2(d[:, 1], d[:, 0])
    return ArcSet.from_arrays(tx_xy=t, path=2.0 * np.hypot(d[:, 0], d[:, 1]),
                              phi_lo=bearing - half, phi_hi=bearing + half)  # fmt: skip


def test_a_baseline_of_exactly_the_minimum_passes_c2():
    # 0.25 m is exact in binary: b**2 == min_baseline**2 and hypot gives 0.25, so C2
    # (min_baseline <= b) holds, and the squared-baseline prefilter must not reject it.
    arcs = _arcs_at((0.1, 1.0), [[0.0, 0.0], [0.25, 0.0]])
    tri = triangulate_arcs(arcs, [[0, 1]], min_baseline=0.25)
    assert tri.ok.tolist() == [True]
    assert np.allclose(tri.points[0], [0.1, 1.0], atol=1e-12)


def test_an_obtuse_angle_at_the_point_is_measured_as_obtuse():
    # Transmitters (0, 0) and (1, 0), point (0.5, 0.1): the angle T_i P T_j is
    # 2 atan(0.5 / 0.1), above pi / 2 (the unit rays have a negative dot product).
    arcs = _arcs_at((0.5, 0.1), [[0.0, 0.0], [1.0, 0.0]])
    tri = triangulate_arcs(arcs, [[0, 1]], max_baseline=2.0)
    assert np.allclose(tri.points[0], [0.5, 0.1], atol=1e-12)
    assert math.isclose(float(tri.gamma[0]), 2.0 * math.atan(5.0), rel_tol=1e-12)


def test_scan_index_of_one_reading_and_of_none():
    arr = SensorArray.preset("nomad200-front3")
    one = Readings.from_robot(sensors=arr, t=[0.0], tx=[1], rx=[1], pose=np.zeros((1, 3)),
                              path=[1.0])  # fmt: skip
    got = scan_index(one)
    assert got.tolist() == [0] and got.dtype == np.int64
    none = Readings.from_robot(sensors=arr, t=np.zeros(0), tx=np.zeros(0, dtype=np.int64),
                               rx=np.zeros(0, dtype=np.int64), pose=np.zeros((0, 3)),
                               path=np.zeros(0))  # fmt: skip
    empty = scan_index(none)
    assert empty.shape == (0,) and empty.dtype == np.int64
