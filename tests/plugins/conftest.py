"""Shared builders for the method tests (exposed through the ``gm`` fixture)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from types import ModuleType, SimpleNamespace
from typing import Any

import numpy as np
import pytest
import shapely
from geometry_strategies import HALF_BEAM, SMALL
from simulated import simulated

import sonarmap as sm
from sonarmap.arcs import ArcSet
from sonarmap.doi import Rays
from sonarmap.grid import GridSpec
from sonarmap.methods import MethodContext
from sonarmap.readings import Readings, SensorArray
from sonarmap.run import Run


def random_arcs(seed: int, *, n: int = 30, spec: GridSpec = SMALL, ellipses: float = 0.3) -> ArcSet:
    """``n`` random circular and elliptical arcs (25 degree span) whose centres lie in ``spec``."""
    rng = np.random.default_rng(seed)
    xmin, ymin, xmax, ymax = spec.bounds
    tx = np.column_stack([rng.uniform(xmin, xmax, n), rng.uniform(ymin, ymax, n)])
    heading = rng.uniform(-math.pi, math.pi, n)
    bistatic = rng.random(n) < ellipses
    offset = rng.uniform(0.05, 0.12, n)
    side = heading + math.pi / 2
    rx = np.where(
        bistatic[:, None], tx + offset[:, None] * np.column_stack([np.cos(side), np.sin(side)]), tx
    )
    focal = np.linalg.norm(rx - tx, axis=1)
    path = focal + 2.0 * rng.uniform(0.1, 0.8, n)
    half = np.where(bistatic, rng.uniform(0.05, HALF_BEAM, n), HALF_BEAM)
    return ArcSet.from_arrays(
        tx_xy=tx,
        rx_xy=rx,
        path=path,
        phi_lo=heading - half,
        phi_hi=heading + half,
        tx_heading=heading,
        rx_heading=heading,
    )


def random_rays(seed: int, *, spec: GridSpec = SMALL, n: int = 25) -> Rays:
    """``n`` rays with random origins in ``spec`` and random directions."""
    rng = np.random.default_rng(seed)
    xmin, ymin, xmax, ymax = spec.bounds
    origins = np.column_stack([rng.uniform(xmin, xmax, n), rng.uniform(ymin, ymax, n)])
    return Rays(origins=origins, angles=rng.uniform(-math.pi, math.pi, n), kind="los")


def column_rays(spec: GridSpec = SMALL) -> Rays:
    """The paper's fixed +y DOI: one ray up the middle of every grid column."""
    cols = np.arange(spec.shape[1])
    x, _ = spec.xy(np.zeros_like(cols), cols)
    origins = np.column_stack([x, np.full(cols.shape, spec.origin[1])])
    return Rays(origins=origins, angles=np.full(cols.shape, math.pi / 2), kind="fixed")


def no_readings() -> Readings:
    """No readings, from the Nomad 200's front five sensors (a run scored on drawn arcs)."""
    return Readings.empty(SensorArray.preset("nomad200-front5"))


def random_run(
    seed: int, *, spec: GridSpec = SMALL, rays: Rays | None = None
) -> tuple[ArcSet, Run]:
    """Random arcs plus a run (random polyline truth) to score maps of them."""
    rng = np.random.default_rng(seed + 10_000)
    arcs = random_arcs(seed, spec=spec, n=int(rng.integers(5, 60)))
    xmin, ymin, xmax, ymax = spec.bounds
    pts = np.column_stack([rng.uniform(xmin, xmax, 4), rng.uniform(ymin, ymax, 4)])
    run = Run(
        name=f"random-{seed}",
        readings=Readings.empty(SensorArray.preset("nomad200-front5")),
        grid=spec,
        doi=column_rays(spec) if rays is None else rays,
        truth=shapely.LineString(pts),
    )
    return arcs, run


#: Three forward-looking transducers 0.1 m apart (robot frame x, y, heading).
FRONT3 = SensorArray(mounts=[[0.2, 0.1, 0.0], [0.2, 0.0, 0.0], [0.2, -0.1, 0.0]], name="front3")


def wall_readings(
    n: int = 60, *, wall_y: float = 1.0, seed: int = 0, noise: float = 0.0
) -> Readings:
    """A robot driving along +x below a wall at ``y = wall_y``, three sensors facing it (+y).

    Each firing is heard by the transmitter (monostatic, range to the wall along
    the normal) and, every fourth firing, by a neighbouring transducer instead
    (bistatic, the mirror-image path); ranges get Gaussian ``noise`` (metres).
    """
    rng = np.random.default_rng(seed)
    sensors = FRONT3
    k = len(sensors)
    pose = np.column_stack([np.linspace(-0.5, 0.5, n), np.zeros(n), np.full(n, math.pi / 2)])
    tx = np.arange(n) % k
    neighbour = np.where(tx < k - 1, tx + 1, tx - 1)
    rx = np.where(np.arange(n) % 4 == 3, neighbour, tx)
    wt, wr = sensors.world_poses(pose, tx), sensors.world_poses(pose, rx)
    # Mirror the receiver in the wall: the specular path is |T - R'|.
    mirror = np.column_stack([wr[:, 0], 2.0 * wall_y - wr[:, 1]])
    path = np.linalg.norm(mirror - wt[:, :2], axis=1) + rng.normal(0.0, noise, n)
    return Readings.from_robot(
        sensors=sensors,
        t=np.arange(n) * 0.04,
        tx=tx,
        rx=rx,
        pose=pose,
        path=path,
        doi=np.full(n, math.pi / 2),
    )


#: The specular wall and the pole of :func:`wall_pole_pass`.
WALL = shapely.LineString([(-2.0, 1.0), (0.4, 1.0)])
POLE = (1.4, 0.7)


def wall_pole_pass(
    *,
    sigma: float = 0.0,
    seed: int = 0,
    poles: Sequence[tuple[float, float]] = (POLE,),
    wall: bool = True,
) -> tuple[Readings, np.ndarray]:
    """A robot driving along +x (2.5 cm steps), front-3 sensors facing +y, past a wall at
    y = 1 (x in [-2, 0.4], specular; :data:`WALL`, left out unless ``wall``) and thin
    poles (point targets; by default one, :data:`POLE`). Ranges get Gaussian noise
    ``sigma`` (metres, seeded by ``seed``).

    Returns the readings and a label per reading: 0 no echo, 1 wall, 2 + k pole k.
    """
    xs = np.arange(-1.5, 2.5, 0.025)
    sensors = SensorArray.preset("nomad200-front3")
    n = len(sensors)
    pose = np.repeat(np.column_stack([xs, 0.0 * xs, np.full_like(xs, math.pi / 2)]), n, axis=0)
    tx = np.tile(np.arange(n), xs.shape[0])
    w = sensors.world_poses(pose, tx)
    hb = sensors.half_beamwidth
    seen = (np.abs(sm.wrap_angle(math.pi / 2 - w[:, 2])) <= hb) & (w[:, 0] >= -2.0)
    seen &= (w[:, 0] <= 0.4) & wall
    ranges = [np.where(seen, 1.0 - w[:, 1], np.inf)]
    for pole in poles:
        d = np.asarray(pole) - w[:, :2]
        pole_seen = np.abs(sm.wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - w[:, 2])) <= hb
        ranges.append(np.where(pole_seen, np.hypot(d[:, 0], d[:, 1]), np.inf))
    rs = np.stack(ranges)
    r = rs.min(axis=0)
    label = np.where(np.isinf(r), 0, 1 + np.argmin(rs, axis=0))
    r = r + sigma * np.random.default_rng(seed).standard_normal(r.shape)
    readings = Readings.from_robot(
        sensors=sensors, t=0.04 * np.arange(tx.shape[0]), tx=tx, rx=tx, pose=pose, path=2 * r
    )
    return readings, label


def context(
    spec: GridSpec = SMALL,
    *,
    rays: Rays | None = None,
    readings: Readings | None = None,
    seed: int = 0,
) -> MethodContext:
    """A method context on ``spec``."""
    return MethodContext(spec=spec, rays=rays, readings=readings, seed=seed)


def registered(module: ModuleType, name: str) -> Any:
    """The method ``name`` as registered by ``module``'s hook (no entry points involved)."""
    pm = sm.plugin_manager(entry_points=False, plugins=[module])
    return sm.load_registries(pm).methods[name]


_RUNS: dict[str, tuple[ArcSet, Run]] = {}


def scenario(name: str) -> tuple[ArcSet, Run]:
    """A built-in scenario simulated once per session, with its arcs."""
    if name not in _RUNS:
        run = simulated(name)
        _RUNS[name] = (sm.arcs_from_readings(run.readings), run)
    return _RUNS[name]


def scenario_context(run: Run) -> MethodContext:
    """The context a run gives its methods (its grid, DOI, readings)."""
    return MethodContext(spec=run.grid, rays=run.doi, readings=run.readings, seed=0)


def tbf_batch(readings: Readings, **params: Any) -> sm.Map:
    """Batch TBF's map of ``readings`` on :data:`SMALL` with ``params``."""
    method = sm.load_registries().methods["tbf"]
    ctx = context(readings=readings)
    return sm.build_map(method, sm.arcs_from_readings(readings), context=ctx, **params)


def assert_tbf_online_matches(readings: Readings, batch: sm.Map, **params: Any) -> None:
    """On-line TBF with ``params``, fed every reading, gives ``batch``'s points (to 1e-12 m)."""
    mapper = sm.online("tbf", sensors=readings.sensors, grid=SMALL, **params)
    mapper.update(readings)
    got = mapper.map()
    assert got.coords.shape == batch.coords.shape
    assert np.allclose(got.coords, batch.coords, rtol=0, atol=1e-12)


@pytest.fixture(scope="session")
def gm() -> SimpleNamespace:
    """Builders for the grid-method tests."""
    return SimpleNamespace(
        SMALL=SMALL,
        HALF_BEAM=HALF_BEAM,
        random_arcs=random_arcs,
        random_rays=random_rays,
        column_rays=column_rays,
        random_run=random_run,
        no_readings=no_readings,
        wall_readings=wall_readings,
        WALL=WALL,
        POLE=POLE,
        wall_pole_pass=wall_pole_pass,
        context=context,
        registered=registered,
        scenario=scenario,
        scenario_context=scenario_context,
        tbf_batch=tbf_batch,
        assert_tbf_online_matches=assert_tbf_online_matches,
    )
