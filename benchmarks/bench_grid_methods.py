"""Time the paper's grid methods (PM, VT, DM, MP, BU) on a room-sized input.

The paper (Table 7) ran them in C on a 3 GHz Pentium 4 for about 700 arcs on
a 525 x 525 grid of 1 cm cells: PM 0.004 s, VT 0.077 s, DM 0.085 s, MP 0.083 s,
BU 0.584 s. This script builds each method's map on the simulated ``room``
scenario (or, when the simulator is not installed, on a synthetic room of the
same size: a robot driving a loop 0.8 m inside a 5.25 m square room, its five
front sensors echoing off the walls) and prints the median CPU time of
``build`` over repeats, the ratio to ``vote_grid`` measured in the same run, and
the paper's time. When the input has many more arcs than the paper's, the first
700 arcs are timed as well.

Run: ``python benchmarks/bench_grid_methods.py [--repeats N]``.
"""

from __future__ import annotations

import argparse
import itertools
import math
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

import sonarmap as sm
from sonarmap.grid import vote_grid

#: The paper's t_CPU for the room of Fig. 9(a) (Table 7), seconds.
PAPER_SECONDS = {"pm": 0.004, "vt": 0.077, "dm": 0.085, "mp": 0.083, "bu": 0.584}


def _synthetic_room() -> tuple[sm.ArcSet, sm.MethodContext, str]:
    """A 5.25 m square room, robot looping 0.8 m from the walls, front-5 Nomad sensors."""
    side, margin, step = 5.25, 0.8, 0.02
    sensors = sm.SensorArray.preset("nomad200-front5")
    corners = [(margin, margin), (side - margin, margin), (side - margin, side - margin),
               (margin, side - margin), (margin, margin)]  # fmt: skip
    poses = []
    for (x0, y0), (x1, y1) in itertools.pairwise(corners):
        n = round(math.hypot(x1 - x0, y1 - y0) / step)
        u = np.arange(n) / n
        heading = math.atan2(y1 - y0, x1 - x0) - math.pi / 2  # sensors face the wall on the right
        poses.append(np.column_stack([x0 + u * (x1 - x0), y0 + u * (y1 - y0), np.full(n, heading)]))
    pose = np.repeat(np.concatenate(poses), len(sensors), axis=0)
    tx = np.tile(np.arange(len(sensors)), pose.shape[0] // len(sensors))
    world = sensors.world_poses(pose, tx)
    # Monostatic specular echo: the wall whose normal lies inside the beam, nearest first.
    half = sensors.half_beamwidth
    path = np.full(tx.shape, np.inf)
    for normal, dist in (
        (0.0, side - world[:, 0]), (math.pi, world[:, 0]),
        (math.pi / 2, side - world[:, 1]), (-math.pi / 2, world[:, 1]),
    ):  # fmt: skip
        seen = np.abs(sm.wrap_angle(world[:, 2] - normal)) <= half
        path = np.where(seen & (2 * dist < path), 2 * dist, path)
    rng = np.random.default_rng(0)
    path = path + rng.normal(0.0, 0.002, path.shape)
    readings = sm.Readings.from_robot(
        sensors=sensors, t=np.arange(tx.size) * 0.04, tx=tx, rx=tx, pose=pose, path=path
    )
    spec = sm.GridSpec(origin=(0.0, 0.0), resolution=0.01, shape=(525, 525))
    cols = np.arange(525)
    rays = sm.Rays(
        origins=np.column_stack([(cols + 0.5) * 0.01, np.zeros(525)]),
        angles=np.full(525, math.pi / 2),
        kind="fixed",
    )
    arcs = sm.arcs_from_readings(readings)
    return arcs, sm.MethodContext(spec=spec, rays=rays, readings=readings), "synthetic room"


def _room() -> tuple[sm.ArcSet, sm.MethodContext, str]:
    try:
        from sonarmap.sim import simulate
    except ImportError:
        return _synthetic_room()
    if "room" not in sm.load_registries().scenarios:
        return _synthetic_room()
    run = simulate("room")
    arcs = sm.arcs_from_readings(run.readings)
    ctx = sm.MethodContext(spec=run.grid, rays=run.doi, readings=run.readings, seed=0)
    return arcs, ctx, "simulated 'room' scenario"


def _median_seconds(fn: Callable[[], Any], repeats: int) -> float:
    """Median CPU time of ``fn()`` over ``repeats`` calls, after one warm-up call, seconds.

    CPU time of this process (``time.process_time``), as the paper's ``t_CPU``:
    on a shared machine it is steadier than wall-clock time.
    """
    fn()  # warm-up (imports, caches)
    times = []
    for _ in range(repeats):
        start = time.process_time()
        fn()
        times.append(time.process_time() - start)
    return statistics.median(times)


def _table(label: str, arcs: sm.ArcSet, ctx: sm.MethodContext, repeats: int) -> None:
    methods = sm.load_registries().methods
    n_ellipse = int(np.sum(arcs.kind == int(sm.ArcKind.ELLIPSE)))
    n_rays = 0 if ctx.rays is None else len(ctx.rays)
    print(
        f"\n{label}: {len(arcs)} arcs ({n_ellipse} elliptical), grid {ctx.spec.shape}, "
        f"{ctx.spec.resolution * 100:g} cm cells, {n_rays} DOI rays"
    )
    base = _median_seconds(lambda: vote_grid(arcs, ctx.spec), repeats)
    print(f"{'method':<10}{'cpu s':>10}{'/ vote_grid':>13}{'paper (s)':>12}{'faster':>8}")
    print(f"{'vote_grid':<10}{base:>10.4f}{1.0:>13.2f}{'':>12}{'':>8}")
    for name in ("pm", "vt", "dm", "mp", "bu"):
        if name not in methods:
            print(f"{name:<10}{'not installed':>10}")
            continue
        method = methods[name]
        config = method.default_config()
        sec = _median_seconds(lambda m=method, c=config: m.build(arcs, c, context=ctx), repeats)
        paper = PAPER_SECONDS[name]
        faster = "yes" if sec < paper else "NO"
        print(f"{name:<10}{sec:>10.4f}{sec / base:>13.2f}{paper:>12.3f}{faster:>8}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args(argv)
    arcs, ctx, source = _room()
    _table(source, arcs, ctx, args.repeats)
    if len(arcs) > 800:
        # The paper's room had about 700 arcs: also time the first 700 (in firing order).
        _table(f"{source}, first 700 arcs", arcs.take(np.arange(700)), ctx, args.repeats)


if __name__ == "__main__":
    main()
