"""Shared builders and comparisons for the format tests (exposed through the ``fx`` fixture)."""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
import shapely
from hypothesis import strategies as st

from sonarmap.arcs import ArcSet, arcs_from_readings
from sonarmap.doi import Rays
from sonarmap.errors import FormatError
from sonarmap.grid import GridSpec
from sonarmap.maps import Landmarks, Map, Provenance
from sonarmap.readings import Readings, SensorArray
from sonarmap.run import Run

#: Three forward-looking transducers 0.15 m apart (robot frame x, y, heading).
MOUNTS = np.array([[0.2, 0.15, 0.0], [0.2, 0.0, 0.0], [0.2, -0.15, 0.0]])


def make_readings(n: int = 240, *, seed: int = 0) -> Readings:
    """A robot driving along +x past a wall at y = 1.2, firing its sensors in turn.

    Rows are monostatic and bistatic (a neighbour hears the specular echo), with
    REP 117 specials sprinkled in (+inf, -inf, NaN) and a known direction of
    interest on half the rows.
    """
    rng = np.random.default_rng(seed)
    sensors = SensorArray(mounts=MOUNTS, name="test-front3")
    k = len(sensors)
    t = np.arange(n) * 0.05
    pose = np.column_stack([np.linspace(-0.75, 0.75, n), np.zeros(n), np.full(n, math.pi / 2)])
    tx = np.arange(n) % k
    rx = np.where(np.arange(n) % 4 == 3, (tx + 1) % k, tx)
    wt, wr = sensors.world_poses(pose, tx), sensors.world_poses(pose, rx)
    depth = 1.2 - wt[:, 1]
    path = np.hypot(2.0 * depth, wr[:, 0] - wt[:, 0]) + rng.normal(0.0, 0.002, n)
    path[rng.random(n) < 0.05] = np.inf
    path[rng.random(n) < 0.02] = -np.inf
    path[rng.random(n) < 0.02] = np.nan
    doi = np.where(np.arange(n) % 2 == 0, math.pi / 2, np.nan)
    return Readings.from_robot(sensors=sensors, t=t, tx=tx, rx=rx, pose=pose, path=path, doi=doi)


def make_run(n: int = 240, *, seed: int = 0) -> Run:
    readings = make_readings(n, seed=seed)
    spec = GridSpec(origin=(-1.5, -0.5), resolution=0.01, shape=(300, 300))
    cols = np.arange(300)
    doi = Rays(
        origins=np.column_stack([-1.5 + (cols + 0.5) * 0.01, np.full(300, -0.5)]),
        angles=np.full(300, math.pi / 2),
        kind="fixed",
    )
    truth = shapely.LineString([(-1.0, 1.2), (1.0, 1.2)])
    env = shapely.GeometryCollection(
        [
            shapely.Polygon(
                [(-1.5, -0.5), (1.5, -0.5), (1.5, 2.5), (-1.5, 2.5)],
                holes=[[(0.1, 0.1), (0.2, 0.1), (0.2, 0.2)]],
            ),
            shapely.Point(0.3, 1.0).buffer(0.15),
            shapely.LineString([(-1.0, 1.2), (1.0, 1.2)]),
        ]
    )
    return Run(
        name="wall-line",
        readings=readings,
        grid=spec,
        doi=doi,
        truth=truth,
        environment=env,
        methods={"dm": {"threshold": 4}, "atm_mod": {"min_angle": math.radians(5.0)}},
        meta={"seed": seed, "arcs": 123, "note": "hand-made", "nan": math.nan, "inf": -math.inf},
    )


def make_map(*, seed: int = 0, landmarks: bool = True) -> Map:
    rng = np.random.default_rng(seed)
    spec = GridSpec(origin=(-1.5, -0.5), resolution=0.01, shape=(300, 300))
    votes = rng.integers(0, 9, size=spec.shape).astype(np.int32)
    occ = rng.random(spec.shape)
    lm = None
    if landmarks:
        a = rng.normal(size=(5, 2, 2)) * 0.01
        lm = Landmarks(
            xy=rng.uniform(-1, 1, (5, 2)), cov=a @ a.transpose(0, 2, 1), hits=np.arange(5) + 2
        )
    return Map(
        provenance=Provenance(method="bu", params={"threshold": 0.5, "sigma": [0.01, 0.02]}),
        coords=rng.uniform(-1, 1, (40, 2)),
        grid=votes >= 6,
        spec=spec,
        layers={"votes": votes, "occupancy": occ, "odd name/with: chars": occ > 0.5},
        landmarks=lm,
    )


def make_arcs(n: int = 240, *, seed: int = 0) -> ArcSet:
    return arcs_from_readings(make_readings(n, seed=seed))


def same_bits(a: Any, b: Any) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def assert_same_readings(a: Readings, b: Readings) -> None:
    assert a.sensors == b.sensors
    for f in ("t", "tx", "rx", "pose", "tx_pose", "rx_pose", "path", "doi"):
        assert same_bits(getattr(a, f), getattr(b, f)), f


def assert_same_arcs(a: ArcSet, b: ArcSet) -> None:
    assert a.stats == b.stats
    for f in ("kind", "tx_xy", "rx_xy", "path", "phi_lo", "phi_hi", "tx_heading", "rx_heading",
              "tx", "rx", "source"):  # fmt: skip
        assert same_bits(getattr(a, f), getattr(b, f)), f


def assert_same_run(a: Run, b: Run) -> None:
    assert a.name == b.name and a.grid == b.grid and a.doi == b.doi
    assert_same_readings(a.readings, b.readings)
    for f in ("truth", "environment"):
        ga, gb = getattr(a, f), getattr(b, f)
        assert (ga is None) == (gb is None)
        if ga is not None:
            assert shapely.to_wkb(ga) == shapely.to_wkb(gb)
    assert dict(a.methods) == dict(b.methods)
    ma, mb = dict(a.meta), dict(b.meta)
    assert ma.keys() == mb.keys()
    for k in ma:
        if isinstance(ma[k], float) and math.isnan(ma[k]):
            assert math.isnan(mb[k])
        else:
            assert ma[k] == mb[k], k


def assert_same_map(a: Map, b: Map) -> None:
    assert a.provenance == b.provenance and a.spec == b.spec
    for f in ("coords", "grid"):
        assert (getattr(a, f) is None) == (getattr(b, f) is None)
        if getattr(a, f) is not None:
            assert same_bits(getattr(a, f), getattr(b, f)), f
    assert list(a.layers) == list(b.layers)
    for name in a.layers:
        assert same_bits(a.layers[name], b.layers[name]), name
    assert (a.landmarks is None) == (b.landmarks is None)
    if a.landmarks is not None and b.landmarks is not None:
        for f in ("xy", "cov", "hits"):
            assert same_bits(getattr(a.landmarks, f), getattr(b.landmarks, f)), f


def mutations(good: bytes) -> st.SearchStrategy[bytes]:
    """Damaged versions of a valid file: truncated, bytes overwritten, spliced, or random."""
    n = len(good)
    truncated = st.integers(0, max(n - 1, 0)).map(lambda k: good[:k])
    overwritten = st.tuples(st.integers(0, max(n - 1, 0)), st.binary(min_size=1, max_size=16)).map(
        lambda p: good[: p[0]] + p[1] + good[p[0] + len(p[1]) :]
    )
    spliced = st.tuples(st.integers(0, n), st.binary(max_size=64)).map(
        lambda p: good[: p[0]] + p[1] + good[p[0] :]
    )
    return st.one_of(truncated, overwritten, spliced, st.binary(max_size=512))


def check_reader(read: Any, path: Any, data: bytes) -> Any:
    """Write ``data`` to ``path`` and read it: the reader must succeed or raise a FormatError
    whose message starts with the path; any other exception fails the test."""
    path.write_bytes(data)
    try:
        return read(path)
    except FormatError as exc:
        assert str(exc).startswith(f"{path}"), str(exc)
        assert "\n" not in str(exc)
        return exc


@pytest.fixture(scope="session")
def fx() -> SimpleNamespace:
    """Builders (``make_*``) and bit-exact comparisons (``assert_same_*``)."""
    return SimpleNamespace(
        make_readings=make_readings,
        make_run=make_run,
        make_map=make_map,
        make_arcs=make_arcs,
        same_bits=same_bits,
        assert_same_readings=assert_same_readings,
        assert_same_arcs=assert_same_arcs,
        assert_same_run=assert_same_run,
        assert_same_map=assert_same_map,
        mutations=mutations,
        check_reader=check_reader,
    )
