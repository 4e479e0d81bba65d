"""Benchmark: the vote grid (UAM array) and ray cells against naive per-item loops.

Run with ``python benchmarks/bench_vote_grid.py``. Prints seconds and the ratio
naive / vectorised, both measured in this run:

- ``vote_grid``: 10,000 random circular arcs of radius 1-3 m (25 degree beams)
  on a 1 cm grid of 10 m x 10 m (1000 x 1000 cells), and 10,000 elliptical
  arcs (foci up to 30 cm apart) on the same grid. Timed for both cell rules:
  the exact supercover (the default) and the sampled 8-connected chain (the
  rule before the supercover), with the ratio supercover / chain. The naive
  baseline is a Python loop over arcs with per-arc numpy (sample, ``rowcol``,
  ``np.unique``, add), timed on the first 1,000 arcs and extrapolated linearly
  to 10,000; its votes on that subset are checked equal to the chain's.
- ``ray_cells``: 10,000 random rays on the same grid. The baseline is a pure
  Python Amanatides-Woo supercover walk, one ray at a time, timed on the first
  200 rays and extrapolated; its cells are checked equal on that subset.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from sonarmap.arcs import ArcSet
from sonarmap.doi import Rays
from sonarmap.grid import GridSpec, ray_cells, vote_grid


def timed(fn: Callable[[], Any], repeat: int) -> tuple[float, float, Any]:
    """(first call, best of ``repeat`` calls) in seconds, and the result."""
    t = time.perf_counter()
    out = fn()
    first = time.perf_counter() - t
    best = first
    for _ in range(repeat - 1):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return first, best, out


def cpu(fn: Callable[[], Any], repeat: int) -> float:
    """Best process time of ``repeat`` calls, in seconds (steadier on a shared machine)."""
    best = math.inf
    for _ in range(repeat):
        t = time.process_time()
        fn()
        best = min(best, time.process_time() - t)
    return best


def naive_votes(arcs: ArcSet, spec: GridSpec) -> np.ndarray:
    votes = np.zeros(spec.shape, dtype=np.int32)
    flat = votes.reshape(-1)
    for i in range(len(arcs)):
        s = arcs.sample(spec.resolution / 2, index=[i])
        r, c = spec.rowcol(s.points[:, 0], s.points[:, 1])
        ok = spec.inside(r, c)
        flat[np.unique(r[ok] * spec.shape[1] + c[ok])] += 1
    return votes


def naive_ray(spec: GridSpec, ox: float, oy: float, angle: float) -> list[tuple[int, int]]:
    """Pure-Python supercover walk (both side cells at exact corners)."""
    rows, cols = spec.shape
    res = spec.resolution
    u, v = (ox - spec.origin[0]) / res, (oy - spec.origin[1]) / res
    du, dv = math.cos(angle), math.sin(angle)
    du = 0.0 if abs(du) < 1e-12 else du
    dv = 0.0 if abs(dv) < 1e-12 else dv
    t0, t1 = 0.0, math.inf
    for p, d, hi in ((u, du, cols), (v, dv, rows)):
        if d == 0.0:
            if not 0 <= p < hi:
                return []
            continue
        a, b = (0 - p) / d, (hi - p) / d
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    if t0 >= t1:
        return []
    sx, sy = (du > 0) - (du < 0), (dv > 0) - (dv < 0)
    tm = t0 + 1e-9
    c, r = math.floor(u + tm * du), math.floor(v + tm * dv)
    nx = (c + (sx > 0) - u) / du if du else math.inf
    ny = (r + (sy > 0) - v) / dv if dv else math.inf
    ddx = abs(1 / du) if du else math.inf
    ddy = abs(1 / dv) if dv else math.inf
    out = []
    while (0 <= r < rows and 0 <= c < cols) or min(nx, ny) < t1:
        if 0 <= r < rows and 0 <= c < cols:
            out.append((r, c))
        if min(nx, ny) >= t1:
            break
        if abs(nx - ny) <= 1e-9 * (1 + abs(nx)):
            for rr, cc in ((r, c + sx), (r + sy, c)):
                if 0 <= rr < rows and 0 <= cc < cols:
                    out.append((rr, cc))
            c, r, nx, ny = c + sx, r + sy, nx + ddx, ny + ddy
        elif nx < ny:
            c, nx = c + sx, nx + ddx
        else:
            r, ny = r + sy, ny + ddy
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arcs", type=int, default=10_000)
    ap.add_argument("--rays", type=int, default=10_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    spec = GridSpec.from_bounds((-5.0, -5.0, 5.0, 5.0), 0.01)
    hb = math.radians(12.5)

    m = args.arcs
    heading = rng.uniform(-math.pi, math.pi, m)
    arcs = ArcSet.from_arrays(
        tx_xy=rng.uniform(-2.0, 2.0, (m, 2)),
        path=2.0 * rng.uniform(1.0, 3.0, m),
        phi_lo=heading - hb,
        phi_hi=heading + hb,
    )
    first, best, votes = timed(lambda: vote_grid(arcs, spec, cells="chain"), args.repeat)
    sub = min(1_000, m)
    t = time.perf_counter()
    ref = naive_votes(arcs[:sub], spec)
    naive = (time.perf_counter() - t) * m / sub
    assert np.array_equal(ref, vote_grid(arcs[:sub], spec, cells="chain")), "baseline disagrees"
    print(f"vote_grid: {m} arcs, radius 1-3 m, grid {spec.shape} at {spec.resolution} m")
    print(f"  chain          first {first:.3f} s   best of {args.repeat} {best:.3f} s")
    print(f"  naive per-arc  {naive:.3f} s  (timed on {sub} arcs, extrapolated)")
    print(f"  ratio naive / chain(best) = {naive / best:.1f}x; votes cast {int(votes.sum())}")
    sfirst, sbest, svotes = timed(lambda: vote_grid(arcs, spec), args.repeat)
    assert np.all(svotes >= votes), "the supercover holds every chain cell"
    print(f"  supercover     first {sfirst:.3f} s   best of {args.repeat} {sbest:.3f} s")
    print(f"  ratio supercover / chain (best) = {sbest / best:.2f}; votes cast {int(svotes.sum())}")
    c_chain = cpu(lambda: vote_grid(arcs, spec, cells="chain"), args.repeat)
    c_super = cpu(lambda: vote_grid(arcs, spec), args.repeat)
    print(f"  process time: chain {c_chain:.3f} s, supercover {c_super:.3f} s, "
          f"ratio {c_super / c_chain:.2f}")  # fmt: skip
    tx = rng.uniform(-2.0, 2.0, (m, 2))
    rx = tx + rng.uniform(-0.3, 0.3, (m, 2))
    ell = ArcSet.from_arrays(
        tx_xy=tx,
        rx_xy=rx,
        path=np.linalg.norm(rx - tx, axis=1) + 2.0 * rng.uniform(1.0, 3.0, m),
        phi_lo=heading - hb,
        phi_hi=heading + hb,
    )
    _, ebest, _ = timed(lambda: vote_grid(ell, spec, cells="chain"), args.repeat)
    _, esbest, _ = timed(lambda: vote_grid(ell, spec), args.repeat)
    print(f"vote_grid: {m} elliptical arcs, chain {ebest:.3f} s, supercover {esbest:.3f} s,")
    print(f"  ratio supercover / chain (best) = {esbest / ebest:.2f}")
    c_chain = cpu(lambda: vote_grid(ell, spec, cells="chain"), args.repeat)
    c_super = cpu(lambda: vote_grid(ell, spec), args.repeat)
    print(f"  process time: chain {c_chain:.3f} s, supercover {c_super:.3f} s, "
          f"ratio {c_super / c_chain:.2f}")  # fmt: skip

    n = args.rays
    rays = Rays(origins=rng.uniform(-5.0, 5.0, (n, 2)), angles=rng.uniform(-math.pi, math.pi, n))
    first, best, rc = timed(lambda: ray_cells(spec, rays), args.repeat)
    sub = min(200, n)
    t = time.perf_counter()
    slow = [naive_ray(spec, *rays.origins[k], rays.angles[k]) for k in range(sub)]
    naive = (time.perf_counter() - t) * n / sub
    for k in range(sub):
        got = list(zip(rc.row[rc.offsets[k] : rc.offsets[k + 1]].tolist(),
                       rc.col[rc.offsets[k] : rc.offsets[k + 1]].tolist()))  # fmt: skip
        assert got == slow[k], f"baseline disagrees on ray {k}"
    print(f"ray_cells: {n} rays, {rc.row.shape[0]} cells, grid {spec.shape}")
    print(f"  vectorised     first {first:.3f} s   best of {args.repeat} {best:.3f} s")
    print(f"  naive per-ray  {naive:.3f} s  (timed on {sub} rays, extrapolated)")
    print(f"  ratio naive / vectorised(best) = {naive / best:.1f}x")


if __name__ == "__main__":
    main()
