"""Per-transducer range models, recording labels and exact stamps on the core types."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sonarmap.arcs import arcs_from_readings
from sonarmap.errors import ReadingsError
from sonarmap.readings import (
    ARRAY_PRESETS,
    Readings,
    SensorArray,
    TransducerLabel,
    TransducerModel,
)


def _two(hb_a: float, hb_b: float, max_a: float, max_b: float) -> SensorArray:
    a = TransducerModel(half_beamwidth=hb_a, min_range=0.1, max_range=max_a)
    b = TransducerModel(half_beamwidth=hb_b, min_range=0.2, max_range=max_b)
    labels = (TransducerLabel(topic="/a", frame="fa", index=3, z=0.2),
              TransducerLabel(topic="/b", frame="fb", index=15))  # fmt: skip
    return SensorArray(mounts=[[0.2, 0, 0], [0, 0.2, 1.0]], transducer=a, models=(a, b),
                       labels=labels)  # fmt: skip


def test_single_model_presets_are_unchanged() -> None:
    s = SensorArray.preset("nomad200-ring16")
    assert s.models is None and s.labels is None
    assert s.half_beamwidth == math.radians(12.5) and s.max_range == 10.7
    assert s.max_ranges.tolist() == [10.7] * 16


def test_pioneer_presets_follow_aria() -> None:
    dx, at = ARRAY_PRESETS["pioneer-p3dx"], ARRAY_PRESETS["pioneer-p3at"]
    # ARIA p3dx-sh.p: SonarUnit 3 166 27 10; p3at-sh.p: SonarUnit 12 -241 27 170
    assert dx[3] == pytest.approx([0.166, 0.027, math.radians(10)])
    assert at[12] == pytest.approx([-0.241, 0.027, math.radians(170)])
    # the rings are mirror-symmetric about the robot's x axis: sonar k and 7 - k, 8 + k and 15 - k
    for ring in (dx, at):
        for k in range(16):
            j = 7 - k if k < 8 else 23 - k
            assert ring[j] == pytest.approx([ring[k, 0], -ring[k, 1], -ring[k, 2]], abs=1e-12)
    assert np.array_equal(ARRAY_PRESETS["pioneer-p3dx-front8"], dx[:8])
    assert SensorArray.preset("pioneer-p3at").max_range == 5.0


@given(
    hb_a=st.floats(0.05, 1.2),
    hb_b=st.floats(0.05, 1.2),
    r=st.floats(0.0, 9.0),
    tx=st.integers(0, 1),
)
def test_each_reading_uses_its_own_transducer(hb_a: float, hb_b: float, r: float, tx: int) -> None:
    s = _two(hb_a, hb_b, 3.0, 6.0)
    rd = Readings.from_robot(sensors=s, t=[0.0], tx=[tx], rx=[tx], pose=[[0.0, 0.0, 0.3]],
                             path=[2 * r])  # fmt: skip
    lo, hi = (0.1, 3.0) if tx == 0 else (0.2, 6.0)
    assert bool(rd.valid[0]) == (lo <= r <= hi)
    arcs = arcs_from_readings(rd)
    assert len(arcs) == int(lo <= r <= hi)
    if len(arcs):  # the arc spans this transducer's own beam
        hb = hb_a if tx == 0 else hb_b
        assert float(arcs.phi_hi[0] - arcs.phi_lo[0]) == pytest.approx(2 * hb, abs=1e-12)


def test_mixed_models_refuse_a_single_value_and_round_trip() -> None:
    s = _two(0.2, 0.3, 3.0, 6.0)
    with pytest.raises(ReadingsError, match="different half_beamwidth"):
        _ = s.half_beamwidth
    assert SensorArray.from_dict(s.to_dict()) == s
    assert s != _two(0.2, 0.3, 3.0, 6.5)
    with pytest.raises(ReadingsError, match="one entry per transducer"):
        SensorArray(mounts=[[0, 0, 0]], models=s.models)


def test_stamps_in_nanoseconds_are_kept_exactly() -> None:
    s = SensorArray.preset("nomad200-front3")
    ns = np.array([1_734_000_000_123_456_789, 1_734_000_000_223_456_789], dtype=np.int64)
    r = Readings.from_robot(sensors=s, t=ns / 1e9, tx=[0, 1], rx=[0, 1], pose=np.zeros((2, 3)),
                            path=[1.0, 2.0], stamp_ns=ns)  # fmt: skip
    assert r.stamp_ns.tolist() == ns.tolist()
    assert Readings.concatenate([r.take([1]), r.take([0])]).stamp_ns.tolist() == ns[::-1].tolist()
    with pytest.raises(ReadingsError, match="disagrees"):
        Readings.from_robot(sensors=s, t=[0.0, 1.0], tx=[0, 1], rx=[0, 1], pose=np.zeros((2, 3)),
                            path=[1.0, 2.0], stamp_ns=ns)  # fmt: skip
