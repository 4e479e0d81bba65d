"""Readings and SensorArray: presets, validation, REP 117 semantics."""

from __future__ import annotations

import math

import numpy as np
import pytest

import sonarmap as sm
from sonarmap.readings import wrap_angle


def _readings(path, tx=None, rx=None):
    sensors = sm.SensorArray.preset("nomad200-front3")
    n = len(path)
    return sm.Readings.from_robot(
        sensors=sensors,
        t=np.arange(n) * 0.04,
        tx=np.ones(n, int) if tx is None else tx,
        rx=np.ones(n, int) if rx is None else rx,
        pose=np.zeros((n, 3)),
        path=path,
    )


def test_polaroid_preset_matches_the_datasheet():
    t = sm.TransducerModel.preset("polaroid-6500")
    assert t.half_beamwidth == pytest.approx(math.radians(12.5))
    assert (t.min_range, t.max_range) == (0.15, 10.7)


def test_ring16_geometry():
    ring = sm.SensorArray.preset("nomad200-ring16")
    assert len(ring) == 16
    radii = np.hypot(ring.mounts[:, 0], ring.mounts[:, 1])
    np.testing.assert_allclose(radii, 0.2305)
    np.testing.assert_allclose(ring.mounts[0], [0.2305, 0.0, 0.0])  # sensor 0 faces forward
    # counter-clockwise numbering, 22.5 degrees apart, boresights radial
    np.testing.assert_allclose(np.degrees(wrap_angle(np.diff(ring.mounts[:, 2]))), 22.5)
    np.testing.assert_allclose(ring.mounts[:, 2], np.arctan2(ring.mounts[:, 1], ring.mounts[:, 0]))
    chord = np.hypot(*(ring.mounts[1, :2] - ring.mounts[0, :2]))
    assert chord == pytest.approx(0.0899, abs=1e-4)  # "approximately 9 cm" (paper section 2)


@pytest.mark.parametrize(
    ("name", "headings"),
    [
        ("nomad200-front3", [-22.5, 0.0, 22.5]),
        ("nomad200-front5", [-45.0, -22.5, 0.0, 22.5, 45.0]),
    ],
)
def test_front_arrays_are_the_front_of_the_ring(name, headings):
    arr = sm.SensorArray.preset(name)
    np.testing.assert_allclose(np.degrees(arr.mounts[:, 2]), headings, atol=1e-12)


def test_world_poses_rotate_mounts_with_the_robot():
    arr = sm.SensorArray.preset("nomad200-front3")
    w = arr.world_poses([[1.0, 2.0, math.pi / 2]], [1])
    np.testing.assert_allclose(w[0], [1.0, 2.2305, math.pi / 2], atol=1e-12)


def test_range_is_half_the_path_and_rep117_statuses_are_counted():
    r = _readings([2.0, math.inf, -math.inf, math.nan, 30.0, 0.1])
    np.testing.assert_array_equal(r.range[:1], [1.0])
    assert r.valid.tolist() == [True, False, False, False, False, False]
    assert r.status_counts() == {
        "valid": 1,
        "no_echo": 1,
        "too_close": 1,
        "invalid": 1,
        "out_of_limits": 2,
    }


def test_negative_path_is_rejected_with_its_index():
    with pytest.raises(sm.ReadingsError, match=r"path\[1\] = -1.0 is negative"):
        _readings([1.0, -1.0])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"tx": np.array([0, 7])}, r"tx\[1\] = 7 is not a transducer index"),
        ({"t": np.zeros(3)}, r"same number of rows; got t 3, tx 2, rx 2"),
        ({"pose": np.zeros((2, 2))}, r"pose must have shape \(2, 3\)"),
        ({"path": np.zeros(3)}, r"rows; got t 2, .* path 3"),
        ({"path": np.array([1 + 2j, 1])}, "path must hold real numbers, got dtype complex"),
        ({"path": np.array(["a", "b"])}, "path must hold real numbers, got dtype <U1"),
        ({"tx_pose": np.full((2, 3), -1e300)}, r"tx_pose\[0\] = .* lies beyond"),
        ({"tx": np.array([0.5, 1.0])}, "integer transducer indices"),
    ],
)
def test_construction_says_what_is_wrong(kwargs, message):
    sensors = sm.SensorArray.preset("nomad200-front3")
    base = {
        "sensors": sensors,
        "t": np.zeros(2),
        "tx": np.array([0, 1]),
        "rx": np.array([0, 1]),
        "pose": np.zeros((2, 3)),
        "tx_pose": np.zeros((2, 3)),
        "rx_pose": np.zeros((2, 3)),
        "path": np.ones(2),
        "doi": np.full(2, np.nan),
    }
    base.update(kwargs)
    with pytest.raises(sm.ReadingsError, match=message):
        sm.Readings(**base)


def test_arrays_are_read_only_and_equality_is_by_value():
    a = _readings([2.0, math.nan])
    b = _readings([2.0, math.nan])
    assert a == b
    with pytest.raises(ValueError):
        a.path[0] = 3.0
    assert a.take([0]) == _readings([2.0])
    both = sm.Readings.concatenate([a.take([0]), a.take([1])])
    assert both == a


def test_unknown_presets_list_the_choices():
    with pytest.raises(sm.ReadingsError, match="choose from: nomad200-front3"):
        sm.SensorArray.preset("pioneer")


def test_readings_never_share_memory_with_the_callers_arrays():
    sensors = sm.SensorArray.preset("nomad200-front3")
    t, path, pose = np.zeros(2), np.ones(2), np.zeros((2, 3))
    tx, doi = np.array([0, 1]), np.zeros(2)
    r = sm.Readings(
        sensors=sensors,
        t=t,
        tx=tx,
        rx=tx,
        pose=pose,
        tx_pose=pose,
        rx_pose=pose,
        path=path,
        doi=doi,
    )
    t[0], path[0], pose[0, 0], tx[0], doi[0] = 5.0, 9.0, 3.0, 2, 1.0
    assert r.t[0] == 0.0 and r.path[0] == 1.0 and r.pose[0, 0] == 0.0
    assert r.tx[0] == 0 and r.doi[0] == 0.0
    assert pose.flags.writeable and tx.flags.writeable  # the caller's arrays stay writable
