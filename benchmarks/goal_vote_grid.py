"""Goal 2: ``vote_grid`` against the bare scatter-add of its own (arc, cell) indices.

Random arcs of 0.3-1 m radius (25 degree beams, one in ten elliptical) at a fixed density of
one arc per 25 cells of a 1 cm grid, 10^3 to 10^6 arcs. The *floor* is
``numpy.bincount`` of the cells of the unique (arc, cell) pairs, measured in the same process
on the same indices: the least any vote grid can cost once the pairs are known. Peak memory
is the process's peak RSS over the index array's size (8 bytes per pair).

Each size runs with the numpy code (``SONARMAP_NUMBA=0``) and with the compiled kernels
(``SONARMAP_NUMBA=1``, the ``fast`` extra; bit-identical). For the kernels, numba's import
and cache load (about 0.5 CPU s, once per process) happen before the clock and the RSS
baseline: the table shows the steady state.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from benchmarks._common import cpu_median, exponent, numba_engine, peak_rss_mb, table

TITLE = "Goal 2: `vote_grid` against the scatter-add floor"


def tasks(smoke: bool) -> list[dict[str, Any]]:
    sizes = [1_000, 10_000] if smoke else [1_000, 10_000, 100_000, 1_000_000]
    engines = ["numpy", "numba"] if _has_numba() else ["numpy"]
    return [
        {"arcs": m, "rule": rule, "engine": engine,
         "repeats": 1 if smoke else (5 if m < 10**6 else 3)}
        for engine in engines
        for rule in ("supercover", "chain")
        for m in sizes
    ]  # fmt: skip


def _has_numba() -> bool:
    import importlib.util

    return importlib.util.find_spec("numba") is not None


def measure(task: dict[str, Any]) -> dict[str, Any]:
    from sonarmap.arcs import ArcSet
    from sonarmap.grid import GridSpec, _arc_keys, vote_grid

    m = task["arcs"]
    rng = np.random.default_rng(0)
    side = math.sqrt(m * 25) * 0.01
    spec = GridSpec.from_bounds((0.0, 0.0, side, side), 0.01)
    heading = rng.uniform(-math.pi, math.pi, m)
    tx = rng.uniform(0.0, side, (m, 2))
    rx = tx + rng.uniform(-0.1, 0.1, (m, 2)) * (rng.random((m, 1)) < 0.1)
    arcs = ArcSet.from_arrays(
        tx_xy=tx, rx_xy=rx, path=np.linalg.norm(rx - tx, axis=1) + 2.0 * rng.uniform(0.3, 1.0, m),
        phi_lo=heading - math.radians(12.5), phi_hi=heading + math.radians(12.5),
    )  # fmt: skip
    rule = task["rule"]
    engine = task.get("engine", "numpy")
    with numba_engine(engine):
        if engine == "numba":  # import and load the kernels before the clock and the baseline
            vote_grid(arcs.take(slice(0, 10)), spec, cells=rule)
        base_rss = peak_rss_mb()
        t = cpu_median(lambda: vote_grid(arcs, spec, cells=rule), task["repeats"])
        rss = peak_rss_mb()
        key = _unique(_arc_keys(arcs, spec, rule, None))
    flat = key % spec.size
    floor = cpu_median(lambda: np.bincount(flat, minlength=spec.size), max(task["repeats"], 5))
    return {
        **task, "cells": spec.size, "pairs": int(key.shape[0]), "vote_s": t, "floor_s": floor,
        "rss_mb": rss, "rss_before_mb": base_rss, "index_mb": key.nbytes / 2**20,
    }  # fmt: skip


def _key(r: dict[str, Any]) -> tuple[str, str, str]:
    return (r.get("code", ""), r.get("engine", "numpy"), r["rule"])


def _unique(key: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    """``np.unique(key)`` by a sort in place (numpy's took minutes on 3.7e7 keys here)."""
    key.sort()
    first = np.empty(key.shape[0], dtype=bool)
    first[:1] = True
    np.not_equal(key[1:], key[:-1], out=first[1:])
    return key[first]


def report(results: list[dict[str, Any]]) -> str:
    """The table (a ``code`` column when some results carry one: which tree measured
    them, e.g. a baseline commit run in the same session) and the growth exponents."""
    labelled = any("code" in r for r in results)
    rows = []
    for r in results:
        rows.append([
            *([r.get("code", "")] if labelled else []),
            r.get("engine", "numpy"), r["rule"], r["arcs"], r["cells"], r["pairs"], r["vote_s"],
            r["floor_s"], r["vote_s"] / r["floor_s"], r["rss_mb"] - r["rss_before_mb"],
            r["index_mb"], (r["rss_mb"] - r["rss_before_mb"]) / r["index_mb"],
        ])  # fmt: skip
    head = [*(["code"] if labelled else []), "engine", "rule", "arcs", "cells",
            "(arc, cell) pairs", "vote_grid (s)", "floor (s)", "vote / floor",
            "RSS growth (MB)", "index array (MB)", "RSS growth / index"]  # fmt: skip
    out = [table(head, rows), ""]
    for code in dict.fromkeys(r.get("code", "") for r in results):
        for engine in ("numpy", "numba"):
            for rule in ("supercover", "chain"):
                key = (code, engine, rule)
                sel = [r for r in results if _key(r) == key]
                if len(sel) > 1:
                    e = exponent([r["arcs"] for r in sel], [r["vote_s"] for r in sel])
                    what = ", ".join(x for x in (code, engine, rule) if x)
                    out.append(f"- growth exponent, {what}: **{e:.2f}** (goal ≤ 1.1)")
    return "\n".join(out)
