"""The on-line mapper's contract: opting in, changes, snapshots (sonarmap.mapper)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import sonarmap as sm
from sonarmap.mapper import Changes, snapshots
from sonarmap.readings import Readings, SensorArray

SENSORS = SensorArray.preset("nomad200-front3")
SPEC = sm.GridSpec(origin=(-1.0, -1.0), resolution=0.05, shape=(60, 60))


@dataclasses.dataclass(frozen=True)
class _Config:
    pass


class _Counting:
    """A method whose on-line form counts readings (and records what it was given)."""

    name, kind = "counting", "grid"

    def default_config(self):
        return _Config()

    def build(self, arcs, config, *, context):
        raise AssertionError("the batch form is not used on-line")

    def online(self, config, *, context):
        return _CountingState(context)


class _CountingState:
    def __init__(self, context):
        self.context, self.n = context, 0

    def update(self, readings):
        self.n += len(readings)
        return Changes(rows=[0, 0, 1], cols=[2, 2, 3])

    def map(self):
        grid = np.zeros(SPEC.shape, dtype=bool)
        grid.ravel()[: self.n] = True
        return sm.Map(grid=grid, spec=SPEC, provenance=sm.Provenance(method="counting"))


def _readings(times):
    n = len(times)
    return Readings.from_robot(sensors=SENSORS, t=times, tx=np.arange(n) % 3,
                               rx=np.arange(n) % 3, pose=np.zeros((n, 3)),
                               path=np.full(n, 2.0))  # fmt: skip


def test_a_method_opts_in_through_online_and_gets_the_context():
    mapper = sm.online(_Counting(), sensors=SENSORS, grid=SPEC, seed=7)
    assert not mapper.regional and mapper.state.context.seed == 7
    assert mapper.state.context.canvas.spec == SPEC
    mapper.update(_readings([0.0, 0.1]))
    mapper.update(_readings([0.2]))
    assert mapper.map().grid.sum() == 3 and mapper.n_readings == 3
    changed = mapper.changed
    assert changed.rows.tolist() == [0, 1] and changed.cols.tolist() == [2, 3]  # each cell once
    assert len(mapper.changed) == 0


def test_an_online_form_without_update_is_an_error_naming_the_method():
    class Broken(_Counting):
        def online(self, config, *, context):
            return object()

    with pytest.raises(sm.SonarmapError, match="'counting': online\\(\\) returned object"):
        sm.online(Broken(), sensors=SENSORS, grid=SPEC)


def test_unknown_parameters_are_refused_before_any_reading():
    with pytest.raises(sm.methods.ConfigError, match="unknown parameter 'thresh'"):
        sm.online("vt", sensors=SENSORS, grid=SPEC, thresh=3)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.floats(0.0, 20.0), min_size=1, max_size=40),
    st.floats(0.05, 7.0),
)
def test_snapshots_come_at_the_period_and_the_last_holds_every_reading(times, every):
    readings = _readings(sorted(times))
    mapper = sm.online(_Counting(), sensors=SENSORS, grid=SPEC)
    fed = []
    shots = list(snapshots(mapper, readings, every=every, chunk=3, progress=fed.append))
    stamps = np.array([s for s, _ in shots])
    t0, t1 = readings.t.min(), readings.t.max()
    assert np.allclose(stamps, t0 + every * np.arange(len(stamps)), rtol=0, atol=1e-9)
    assert stamps[-1] >= t1 - 1e-9 and (len(stamps) == 1 or stamps[-2] < t1)
    assert sum(fed) == len(readings) and max(fed) <= 3
    for k, (stamp, m) in enumerate(shots):  # each map holds exactly the readings up to its stamp
        expected = len(readings) if k == len(shots) - 1 else int(np.sum(readings.t <= stamp))
        assert m.grid.sum() == expected


def test_snapshots_need_a_positive_period():
    mapper = sm.online(_Counting(), sensors=SENSORS, grid=SPEC)
    with pytest.raises(ValueError, match="every must be a positive"):
        list(snapshots(mapper, _readings([0.0]), every=0.0))


def test_readings_out_of_time_order_are_refused():
    mapper = sm.online(_Counting(), sensors=SENSORS, grid=SPEC)
    mapper.update(_readings([1.0, 2.0]))
    mapper.update(_readings([2.0]))  # the same firing's time may repeat
    with pytest.raises(sm.ReadingsError, match=r"time order: got t = 1\.5 s after t = 2\.0 s"):
        mapper.update(_readings([1.5]))
    assert mapper.n_readings == 3
