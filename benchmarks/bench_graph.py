"""Scaling of the arc intersection graph (sonarmap.graph).

Times ``candidate_pairs`` + ``arc_intersections`` + ``intersection_graph`` on
simulated-like arc maps of 500, 5,000 and 50,000 arcs at a fixed spatial
density (the robot path grows with the count), prints the log-log growth
exponent, and compares with a naive baseline measured in the same run: the
same closed-form intersection applied to *all* pairs of the circular arcs (no
spatial index).

Run: ``python benchmarks/bench_graph.py [--sizes 500 5000 50000] [--naive 500 5000]``
"""

from __future__ import annotations

import argparse
import math
import resource
import time

import numpy as np

from sonarmap.arcs import ArcSet
from sonarmap.graph import arc_intersections, candidate_pairs, intersection_graph

STEP = 0.025  # robot step along the path, metres
HEADINGS = np.deg2rad([-45.0, -22.5, 0.0, 22.5, 45.0])  # Nomad 200 front five
MOUNT_RADIUS = 0.23
HALF_BEAM = np.deg2rad(12.5)
ARCS_PER_STEP = 6  # five echoes and one cross echo


def layout(m: int, seed: int = 0) -> ArcSet:
    """``m`` arcs from a robot moving along a gently winding path beside a wavy wall.

    Each step of 2.5 cm fires the five front transducers (circular arcs of
    0.3-3 m radius) and records one cross echo between neighbours (an
    elliptical arc), so about one arc in six is elliptical.
    """
    rng = np.random.default_rng(seed)
    n = math.ceil(m / ARCS_PER_STEP)
    x = np.arange(n) * STEP
    y = 0.15 * np.sin(x / 1.3)
    theta = np.pi / 2 + 0.2 * np.sin(x / 2.1)
    wall = 1.6 + 1.2 * np.sin(x / 2.0 + 1.0) * np.sin(x / 5.3)  # distance ahead, metres
    psi = theta[:, None] + HEADINGS[None, :]  # (n, 5) sensor headings
    mounts = np.stack(
        [x[:, None] + MOUNT_RADIUS * np.cos(psi), y[:, None] + MOUNT_RADIUS * np.sin(psi)], axis=-1
    )
    ranges = wall[:, None] / np.cos(HEADINGS)[None, :] + rng.normal(0.0, 0.01, psi.shape)
    ranges = np.clip(ranges, 0.3, 3.0)
    k = rng.integers(0, 4, n)  # cross echo from sensor k to k + 1
    rows = np.arange(n)
    tx = np.concatenate([mounts.reshape(-1, 2), mounts[rows, k]])
    rx = np.concatenate([mounts.reshape(-1, 2), mounts[rows, k + 1]])
    path = np.concatenate(
        [2.0 * ranges.reshape(-1), ranges[rows, k] + ranges[rows, k + 1] + rng.normal(0, 0.01, n)]
    )
    mid = np.concatenate([psi.reshape(-1), psi[rows, k] + (HEADINGS[1] - HEADINGS[0]) / 2.0])
    sel = np.sort(rng.permutation(path.shape[0])[:m])
    return ArcSet.from_arrays(
        tx_xy=tx[sel],
        rx_xy=rx[sel],
        path=path[sel],
        phi_lo=mid[sel] - HALF_BEAM,
        phi_hi=mid[sel] + HALF_BEAM,
    )


def pipeline(arcs: ArcSet) -> tuple[float, float, float, int, int, int]:
    """Seconds for the three stages on fresh arcs (geometry not cached), and the counts."""
    t0 = time.perf_counter()
    pairs = candidate_pairs(arcs)
    t1 = time.perf_counter()
    table = arc_intersections(arcs, pairs)
    t2 = time.perf_counter()
    graph = intersection_graph(arcs, table=table)
    t3 = time.perf_counter()
    return t1 - t0, t2 - t1, t3 - t2, len(pairs), len(table), graph.number_of_edges()


def naive(arcs: ArcSet, chunk: int = 1_000_000) -> tuple[float, int]:
    """All-pairs closed form (no index) on ``arcs``: seconds and intersection count."""
    m = len(arcs)
    t0 = time.perf_counter()
    count = 0
    iu, ju = np.triu_indices(m, k=1)
    for s in range(0, iu.shape[0], chunk):
        pairs = np.column_stack([iu[s : s + chunk], ju[s : s + chunk]])
        count += len(arc_intersections(arcs, pairs))
    return time.perf_counter() - t0, count


def slope(sizes: list[int], times: list[float]) -> float:
    """Least-squares slope of log(time) against log(size)."""
    return float(np.polyfit(np.log(sizes), np.log(times), 1)[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[500, 5_000, 50_000])
    parser.add_argument("--naive", type=int, nargs="+", default=[500, 5_000])
    parser.add_argument("--repeat", type=int, default=3, help="best of N below 20,000 arcs")
    args = parser.parse_args()

    layout(600).take(np.arange(50))  # warm up imports
    pipeline(layout(600))
    print(f"{'arcs':>7} {'ellipses':>8} {'pairs':>9} {'points':>9} {'edges':>9} "
          f"{'cand s':>7} {'inter s':>7} {'graph s':>7} {'total s':>7}")  # fmt: skip
    totals: list[float] = []
    pairs_per_arc: list[float] = []
    for m in args.sizes:
        best = None
        for _ in range(args.repeat if m < 20_000 else 1):
            run = pipeline(layout(m))  # a fresh ArcSet: its geometry cache is empty
            if best is None or sum(run[:3]) < sum(best[:3]):
                best = run
        assert best is not None
        tc, ti, tg, n_pairs, n_points, n_edges = best
        n_ell = int((layout(m).kind == 1).sum())
        pairs_per_arc.append(n_pairs / m)
        totals.append(tc + ti + tg)
        print(f"{m:>7} {n_ell:>8} {n_pairs:>9} {n_points:>9} {n_edges:>9} "
              f"{tc:>7.3f} {ti:>7.3f} {tg:>7.3f} {totals[-1]:>7.3f}")  # fmt: skip
    print("candidate pairs per arc: " + ", ".join(f"{p:.1f}" for p in pairs_per_arc))
    if len(args.sizes) > 1:
        print(f"growth exponent (log-log slope of total time): {slope(args.sizes, totals):.2f}")
        for k in range(1, len(args.sizes)):
            a, b = args.sizes[k - 1 : k + 1]
            s = slope([a, b], totals[k - 1 : k + 1])
            print(f"  {a} -> {b} arcs: {s:.2f}")

    print("\nnaive baseline: all pairs of the circular arcs, closed form, no spatial index")
    print(f"{'circles':>7} {'naive s':>8} {'indexed s':>9} {'ratio':>7} {'pts naive':>9} "
          f"{'pts idx':>9}")  # fmt: skip
    nsizes, ntimes = [], []
    for m in args.naive:
        arcs = layout(m)
        circles = arcs.take(arcs.kind == 0)
        t_naive, c_naive = naive(circles)
        fresh = arcs.take(arcs.kind == 0)
        t0 = time.perf_counter()
        c_idx = len(arc_intersections(fresh, candidate_pairs(fresh)))
        t_idx = time.perf_counter() - t0
        nsizes.append(len(circles))
        ntimes.append(t_naive)
        print(f"{len(circles):>7} {t_naive:>8.3f} {t_idx:>9.3f} {t_naive / t_idx:>7.1f} "
              f"{c_naive:>9} {c_idx:>9}")  # fmt: skip
    if len(nsizes) > 1:
        print(f"naive growth exponent: {slope(nsizes, ntimes):.2f}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"peak resident memory: {peak:.0f} MiB")


if __name__ == "__main__":
    main()
