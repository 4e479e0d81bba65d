"""Timing and scaling of the vector methods: ATM (org, mod) and TBF.

Run with ``python benchmarks/bench_vector_methods.py [--quick]``.

Input: the ``room`` scenario when the simulator provides it, else (or with
``--synthetic``) a synthetic room of the same size: a 5.25 m square room,
front-3 sensors facing the wall being followed, 2.5 cm steps, 2 mm range
noise, 3 % spurious echoes; about 600 arcs (the paper had 697). The 10x and
100x inputs tile copies of that room side by side, 6 m apart, so the density
of arcs stays fixed while their number grows; the growth rate is the slope of
log(time) against log(arcs).

Baselines measured in the same run: ATM's median step against a per-arc
Python loop over the networkx intersection graph, and TBF's vectorised
triangulation against a per-pair Python loop with the same validity tests.
The paper's C code took 0.3-1.1 s for ATM and 0.01 s for TBF on about 700 arcs
(Tables 1, 7, 8).
"""

from __future__ import annotations

import argparse
import itertools
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from sonarmap_plugins import atm, tbf

import sonarmap as sm
from sonarmap.graph import arc_intersections, intersection_graph
from sonarmap.methods import MethodContext
from sonarmap.triangulation import scan_index, triangulate_arcs, window_pairs

ROOM = 5.25


def synthetic_room(seed: int = 1) -> sm.Readings:
    """A robot following the walls of a 5.25 m square room 0.8 m from them (a loop),
    front-3 sensors turned towards the wall on its left; specular wall echoes only."""
    rng = np.random.default_rng(seed)
    d = 0.8
    corners = np.array([[d, d], [ROOM - d, d], [ROOM - d, ROOM - d], [d, ROOM - d], [d, d]])
    path = []
    for a, b in itertools.pairwise(corners):
        n = round(float(np.linalg.norm(b - a)) / 0.025)
        s = np.linspace(0.0, 1.0, n, endpoint=False)[:, None]
        heading = math.atan2(*(b - a)[::-1])
        seg = a + s * (b - a)
        # The sensors face the wall to the right of the direction of travel.
        path.append(np.column_stack([seg, np.full(n, heading - math.pi / 2)]))
    poses = np.concatenate(path)
    sensors = sm.SensorArray.preset("nomad200-front3")
    k = len(sensors)
    pose = np.repeat(poses, k, axis=0)
    tx = np.tile(np.arange(k), poses.shape[0])
    w = sensors.world_poses(pose, tx)
    hb = sensors.half_beamwidth
    # Four walls: x = 0, x = ROOM, y = 0, y = ROOM, with inward normals.
    ranges = []
    for axis, value, normal in ((0, 0.0, 0.0), (0, ROOM, math.pi), (1, 0.0, math.pi / 2),
                                (1, ROOM, -math.pi / 2)):  # fmt: skip
        towards = normal + math.pi  # the direction from the robot to the wall
        seen = np.abs(sm.wrap_angle(towards - w[:, 2])) <= hb
        ranges.append(np.where(seen, np.abs(w[:, axis] - value), np.inf))
    r = np.min(ranges, axis=0) + 0.002 * rng.standard_normal(pose.shape[0])
    spurious = rng.random(r.shape) < 0.03
    r = np.where(spurious, rng.uniform(0.3, 3.0, r.shape), r)
    return sm.Readings.from_robot(
        sensors=sensors, t=0.04 * np.arange(tx.shape[0]), tx=tx, rx=tx, pose=pose, path=2 * r
    )


def room_readings(*, synthetic: bool = False) -> tuple[sm.Readings, str]:
    """The ``room`` scenario's readings, or the synthetic room."""
    if not synthetic:
        try:
            from sonarmap.sim import simulate

            return simulate("room").readings, "room scenario (sonarmap.sim)"
        except Exception:  # any failure means: no simulator, or no registered scenario
            pass
        try:
            from sonarmap.sim import simulate

            path = Path(sm.__file__).parent / "sim" / "scenarios" / "room.toml"
            return simulate(path).readings, f"room scenario ({path.name})"
        except Exception:
            pass
    return synthetic_room(), "synthetic room"


def tiled(readings: sm.Readings, copies: int) -> sm.Readings:
    """``copies`` copies of the run, side by side 6 m apart (fixed density)."""
    side = math.ceil(math.sqrt(copies))
    parts = []
    span = float(readings.t.max() - readings.t.min()) + 1.0 if len(readings) else 1.0
    for c in range(copies):
        dx, dy = 6.0 * (c % side), 6.0 * (c // side)
        pose = np.array(readings.pose, copy=True)
        pose[:, 0] += dx
        pose[:, 1] += dy
        parts.append(
            sm.Readings.from_robot(
                sensors=readings.sensors,
                t=readings.t + c * span,
                tx=readings.tx,
                rx=readings.rx,
                pose=pose,
                path=readings.path,
            )
        )
    return sm.Readings.concatenate(parts)


def timed(fn: Callable[[], Any], repeats: int) -> float:
    """Shortest wall time of ``fn`` over ``repeats`` calls, in seconds (the least
    disturbed by other processes on a shared machine)."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


# ---------------------------------------------------------------------- naive baselines
def naive_atm_mod(arcs: sm.ArcSet, graph: Any) -> list[tuple[float, float]]:
    """ATM-mod the obvious way: a Python loop over arcs walking the intersection graph."""
    out = []
    for k in range(len(arcs)):
        phis = []
        for other in graph[k]:
            phis.extend(graph.edges[k, other]["phi"][k].tolist())
        if not phis:
            continue
        phis.sort()
        n = len(phis)
        phi = (phis[(n - 1) // 2] + phis[n // 2]) / 2.0
        p = arcs.points_at([phi], [k])[0]
        out.append((float(p[0]), float(p[1])))
    return out


def naive_tbf_pairs(arcs: sm.ArcSet, pairs: np.ndarray, cfg: tbf.TBFConfig) -> int:
    """TBF's pair triangulation with the same tests, one Python iteration per pair."""
    ok = 0
    eps = 3.0 * cfg.range_sigma
    for i, j in pairs.tolist():
        xi, yi = arcs.tx_xy[i]
        xj, yj = arcs.tx_xy[j]
        ri, rj = arcs.path[i] / 2.0, arcs.path[j] / 2.0
        b = math.hypot(xj - xi, yj - yi)
        if not cfg.min_baseline <= b <= cfg.max_baseline:
            continue
        if abs(ri - rj) > b + eps or ri + rj < b - eps:
            continue
        a = (ri * ri - rj * rj + b * b) / (2 * b)
        h = math.sqrt(max(ri * ri - a * a, 0.0))
        ux, uy = (xj - xi) / b, (yj - yi) / b
        found = []
        for s in (1.0, -1.0):
            px, py = xi + a * ux - s * h * uy, yi + a * uy + s * h * ux
            good = True
            for k in (i, j):
                bearing = math.atan2(py - arcs.tx_xy[k][1], px - arcs.tx_xy[k][0])
                half = (arcs.phi_hi[k] - arcs.phi_lo[k]) / 2.0
                off = abs(float(sm.wrap_angle(bearing - arcs.phi_mid[k])))
                good &= off <= half + cfg.beam_margin
            if good:
                found.append((px, py))
        if len(found) != 1:
            continue
        px, py = found[0]
        ang_i = math.atan2(py - yi, px - xi)
        ang_j = math.atan2(py - yj, px - xj)
        gamma = abs(float(sm.wrap_angle(ang_i - ang_j)))
        if (
            gamma < cfg.min_angle
            or math.sqrt(2) * cfg.range_sigma / math.sin(gamma) > cfg.max_sigma
        ):
            continue
        ok += 1
    return ok


def slope(ns: list[int], ts: list[float]) -> float:
    """Least-squares slope of log(t) against log(n)."""
    return float(np.polyfit(np.log(ns), np.log(ts), 1)[0])


def measure(readings: sm.Readings, scale: int, *, naive: bool) -> dict[str, Any]:
    """Time every step on one input."""
    arcs = sm.arcs_from_readings(readings)
    spec = sm.GridSpec.from_bounds(arcs.bounds, 0.01)
    ctx = MethodContext(spec=spec, readings=readings)
    reps = 5 if scale == 1 else 2
    theta = math.radians(5.0)  # the paper's choice in the rooms
    table = arc_intersections(arcs)
    cfg_atm = atm.ATMConfig(min_angle=theta)
    cfg_tbf = tbf.TBFConfig()
    row: dict[str, Any] = {
        "scale": scale,
        "arcs": len(arcs),
        "inter": len(table),
        "t_table": timed(lambda: arc_intersections(arcs), reps),
        "t_median": timed(
            lambda: atm.atm_points(arcs, table, min_angle=theta, variant="mod"), reps
        ),
        "t_org": timed(lambda: atm.ATM("org").build(arcs, cfg_atm, context=ctx), reps),
        "t_mod": timed(lambda: atm.ATM("mod").build(arcs, cfg_atm, context=ctx), reps),
        "t_tbf": timed(lambda: tbf.TBF().build(arcs, cfg_tbf, context=ctx), reps),
    }
    if naive:
        graph = intersection_graph(arcs, table=table, min_angle=theta)
        row["t_naive_median"] = timed(lambda: naive_atm_mod(arcs, graph), 1)
        used = np.flatnonzero(arcs.kind == 0)
        scans = scan_index(readings)[arcs.source[used]]
        pairs = used[window_pairs(scans, cfg_tbf.columns)]
        row["pairs"] = len(pairs)
        row["t_naive_tbf"] = timed(lambda: naive_tbf_pairs(arcs, pairs, cfg_tbf), 1)
        row["t_tri"] = timed(
            lambda: triangulate_arcs(arcs, pairs, range_sigma=cfg_tbf.range_sigma), reps
        )
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="1x and 10x only")
    parser.add_argument("--synthetic", action="store_true", help="use the synthetic room")
    args = parser.parse_args()
    base, source = room_readings(synthetic=args.synthetic)
    scales = [1, 10] if args.quick else [1, 10, 100]
    print(f"input: {source}")
    rows = [
        measure(tiled(base, scale) if scale > 1 else base, scale, naive=scale <= 10)
        for scale in scales
    ]
    head = ("scale", "arcs", "inters", "table s", "median s", "atm_org s", "atm_mod s", "tbf s")
    print(" ".join(f"{h:>9}" for h in head))
    for r in rows:
        cells = [f"{r['scale']:>9}", f"{r['arcs']:>9}", f"{r['inter']:>9}"]
        cells += [f"{r[k]:>9.4f}" for k in ("t_table", "t_median", "t_org", "t_mod", "t_tbf")]
        print(" ".join(cells))
    ns = [r["arcs"] for r in rows]
    print("growth (slope of log t against log arcs; 1 = linear, 2 = quadratic):")
    labels = {
        "t_table": "intersection table",
        "t_median": "ATM median step",
        "t_org": "atm_org build",
        "t_mod": "atm_mod build",
        "t_tbf": "tbf build",
    }
    for key, label in labels.items():
        print(f"  {label:<20} {slope(ns, [r[key] for r in rows]):.2f}")
    print("against naive baselines (same input, same run):")
    for r in rows:
        if "t_naive_median" not in r:
            continue
        print(
            f"  {r['scale']:>3}x  ATM median: vectorised {r['t_median'] * 1e3:.2f} ms, "
            f"per-arc graph loop {r['t_naive_median'] * 1e3:.1f} ms, "
            f"ratio {r['t_naive_median'] / r['t_median']:.0f}x"
        )
        print(
            f"  {r['scale']:>3}x  TBF triangulation of {r['pairs']} window pairs: vectorised "
            f"{r['t_tri'] * 1e3:.2f} ms, per-pair loop {r['t_naive_tbf'] * 1e3:.1f} ms, "
            f"ratio {r['t_naive_tbf'] / r['t_tri']:.0f}x"
        )
    one = rows[0]
    print(
        f"paper (C, Pentium 4, ~700 arcs): ATM 0.3-1.1 s, TBF 0.01 s; ours at {one['arcs']} "
        f"arcs: atm_org {one['t_org']:.3f} s, atm_mod {one['t_mod']:.3f} s, "
        f"tbf {one['t_tbf']:.4f} s"
    )


if __name__ == "__main__":
    main()
