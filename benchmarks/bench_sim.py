"""Simulator timings: the vectorised echo tracer against one ray at a time, and each replica.

Run from the repository root: ``python benchmarks/bench_sim.py``. The baseline is the same
physics (:func:`sonarmap.sim.trace`) called ray by ray, measured on a sample of the rays of
the ``room`` replica in the same run; the ratio is the speed-up of tracing them in one call.
"""

from __future__ import annotations

import time

import numpy as np

import sonarmap
from sonarmap.sim import load_scenario, trace
from sonarmap.sim.builtin import BUILTIN_SCENARIOS, builtin_path


def main() -> None:
    sc = load_scenario(builtin_path("room"))
    run = sonarmap.simulate(sc)
    r = run.readings
    rng = np.random.default_rng(0)
    sample = rng.choice(len(r), size=300, replace=False)
    tx, rx = r.tx_pose[sample], r.rx_pose[sample]
    tr = sc.sensors.transducer
    t0 = time.perf_counter()
    batch = trace(sc.environment, sc.physics, tr, tx, rx)[0].path
    t_batch = time.perf_counter() - t0
    t0 = time.perf_counter()
    single = np.array(
        [
            trace(sc.environment, sc.physics, tr, tx[i : i + 1], rx[i : i + 1])[0].path[0]
            for i in range(300)
        ]
    )
    t_single = time.perf_counter() - t0
    assert np.array_equal(batch, single)
    print(
        f"trace, 300 rays of 'room': one call {t_batch * 1e3:.1f} ms, ray by ray "
        f"{t_single * 1e3:.1f} ms, speed-up x{t_single / t_batch:.1f}"
    )
    for name in BUILTIN_SCENARIOS:
        t0 = time.perf_counter()
        run = sonarmap.simulate(name)
        dt = time.perf_counter() - t0
        m = run.meta
        print(
            f"simulate {name:15s} {dt:6.2f} s  {m['readings']:5d} readings  "
            f"{m['readings'] / dt:8.0f} readings/s  {m['arcs']} arcs"
        )


if __name__ == "__main__":
    main()
