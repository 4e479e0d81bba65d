"""Benchmark: convert N CSV readings (default 1,000,000) to the native format.

Run ``python benchmarks/bench_csv_to_native.py [--rows N] [--skip-naive]``.

Prints, for the same file in the same run:

- the time to write the CSV with the tabular writer (setup, for reference);
- ``sonarmap.io.convert(csv, npz)``: wall time and peak resident memory of a
  fresh process (and its resident memory after the imports, so the increase is
  what the conversion itself needs);
- a bare lower bound, ``numpy.loadtxt`` + ``numpy.savez`` with no validation;
- a naive baseline: the ``csv`` module and ``float()`` per cell into
  ``array('d')`` columns, then ``numpy.savez``;

and the ratios naive / sonarmap and sonarmap / bare.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import subprocess
import sys
import tempfile
import time
from array import array
from pathlib import Path

import numpy as np

from sonarmap.readings import Readings, SensorArray

# ru_maxrss is inherited across fork on Linux, so the child reads its own
# high-water mark (VmHWM, reset by exec) from /proc.
CHILD = """
import json, re, sys, time
import sonarmap.io
def hwm():
    return int(re.search(r"VmHWM:\\s+(\\d+)", open("/proc/self/status").read()).group(1))
sonarmap.io.find_format(sys.argv[1], mode="read")  # load the plugins before measuring
base = hwm()
t0 = time.perf_counter()
sonarmap.io.convert(sys.argv[1], sys.argv[2])
dt = time.perf_counter() - t0
print(json.dumps({"seconds": dt, "base_kib": base, "peak_kib": hwm()}))
"""


def make_readings(n: int, seed: int = 0) -> Readings:
    """A ring-16 robot driving a square, each firing heard by its neighbours too."""
    rng = np.random.default_rng(seed)
    sensors = SensorArray.preset("nomad200-ring16")
    t = np.arange(n) * 0.01
    s = np.linspace(0.0, 40.0, n)
    pose = np.column_stack([np.cos(s / 6.0) * 3.0, np.sin(s / 6.0) * 3.0, s / 6.0 + math.pi / 2])
    tx = np.arange(n) % 16
    rx = (tx + rng.integers(-1, 2, n)) % 16
    path = rng.uniform(0.3, 8.0, n)
    path[rng.random(n) < 0.05] = np.inf
    doi = np.where(rng.random(n) < 0.5, rng.uniform(-math.pi, math.pi, n), np.nan)
    return Readings.from_robot(sensors=sensors, t=t, tx=tx, rx=rx, pose=pose, path=path, doi=doi)


def bare(src: Path, dst: Path) -> float:
    t0 = time.perf_counter()
    table = np.loadtxt(src, delimiter=",", comments="#", skiprows=3, ndmin=2)
    with open(dst, "wb") as fh:
        np.savez(fh, table=table)
    return time.perf_counter() - t0


def naive(src: Path, dst: Path) -> float:
    t0 = time.perf_counter()
    with open(src, newline="") as fh:
        rows = (r for r in csv.reader(fh) if r and not r[0].startswith("#"))
        names = next(rows)
        cols = [array("d") for _ in names]
        for row in rows:
            for col, value in zip(cols, row):
                col.append(float(value))
    with open(dst, "wb") as fh:
        np.savez(fh, **{n: np.frombuffer(c) for n, c in zip(names, cols)})
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--skip-naive", action="store_true", help="skip the slow naive baseline")
    args = ap.parse_args()
    import sonarmap.io

    with tempfile.TemporaryDirectory() as d:
        csv_path, npz_path = Path(d) / "readings.csv", Path(d) / "readings.npz"
        readings = make_readings(args.rows)
        t0 = time.perf_counter()
        sonarmap.io.write(readings, csv_path)
        t_write = time.perf_counter() - t0
        size = csv_path.stat().st_size / 1e6
        print(f"rows: {args.rows:,}   CSV: {size:.0f} MB   (tabular write: {t_write:.2f} s)")

        out = subprocess.run(
            [sys.executable, "-c", CHILD, str(csv_path), str(npz_path)],
            check=True, capture_output=True, text=True,
        )  # fmt: skip
        m = json.loads(out.stdout)
        back = sonarmap.io.read(npz_path)
        assert back == readings, "the conversion changed the readings"
        base_mb, peak_mb = m["base_kib"] / 1024, m["peak_kib"] / 1024
        print(
            f"sonarmap convert CSV -> native: {m['seconds']:.2f} s, "
            f"peak RSS (VmHWM) {peak_mb:.0f} MB ({peak_mb - base_mb:.0f} MB above the "
            f"{base_mb:.0f} MB after imports); output {npz_path.stat().st_size / 1e6:.0f} MB, "
            "identical readings"
        )
        t_bare = bare(csv_path, Path(d) / "bare.npz")
        print(f"bare loadtxt + savez (no validation):  {t_bare:.2f} s")
        print(f"ratio sonarmap / bare: {m['seconds'] / t_bare:.2f}")
        if not args.skip_naive:
            t_naive = naive(csv_path, Path(d) / "naive.npz")
            print(f"naive csv module + float() per cell: {t_naive:.2f} s")
            print(f"ratio naive / sonarmap: {t_naive / m['seconds']:.1f}x")


if __name__ == "__main__":
    main()
