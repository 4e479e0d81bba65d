"""Store every map method's output on the replica runs: the equivalence guard's reference.

Run from the repository root **only when a result is meant to change** (a new definition,
a fixed bug), never to make an optimisation pass::

    python tests/data/replicas/regenerate.py          # outputs of the stored runs
    python tests/data/replicas/regenerate.py --runs   # also re-simulate the runs

The run files are stored (not simulated in the test), so the guard does not move when the
simulator does. ``outputs.npz`` holds each method's occupied grid (grid methods), points
(vector methods) and layers per run, and the shared kernels' outputs; ``scores.json``
the MAE and CDRs.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RUNS = ("room", "curved-surface")


def outputs() -> tuple[dict[str, np.ndarray], dict[str, dict[str, float]]]:
    """Every method's map and scores on every stored run (one build each)."""
    from sonarmap import io
    from sonarmap.compare import compare
    from sonarmap.registry import load_registries

    methods = load_registries().methods
    arrays: dict[str, np.ndarray] = {}
    scores: dict[str, dict[str, float]] = {}
    for name in RUNS:
        run = io.read(HERE / f"{name}.run.npz")
        for r in compare(run, methods, repeats=1):
            key = f"{name}/{r.method}"
            if r.map.grid is not None:
                arrays[f"{key}/grid"] = np.asarray(r.map.grid)
            if r.map.coords is not None:
                arrays[f"{key}/points"] = np.asarray(r.map.points())
            for layer, values in r.map.layers.items():
                arrays[f"{key}/layer/{layer}"] = np.asarray(values)
            s = r.scores
            scores[key] = {
                "mae": s.mae, "cdr_o": s.cdr_o, "cdr_f": s.cdr_f, "cdr_e": s.cdr_e,
                "n_points": s.n_points, "n_full": s.n_full, "n_empty": s.n_empty,
            }  # fmt: skip
        arrays.update(kernels(name, run))
    return arrays, scores


def kernels(name: str, run: object) -> dict[str, np.ndarray]:
    """The shared kernels' outputs on a run: vote grids (both rules), the DOI ray cells."""
    from sonarmap.arcs import arcs_from_readings
    from sonarmap.grid import ray_cells, vote_grid

    arcs = arcs_from_readings(run.readings)  # type: ignore[attr-defined]
    spec = run.grid  # type: ignore[attr-defined]
    cells = ray_cells(spec, run.doi)  # type: ignore[attr-defined]
    return {
        f"{name}/kernel/vote_grid/supercover": vote_grid(arcs, spec),
        f"{name}/kernel/vote_grid/chain": vote_grid(arcs, spec, cells="chain"),
        f"{name}/kernel/ray_cells/row": cells.row,
        f"{name}/kernel/ray_cells/col": cells.col,
        f"{name}/kernel/ray_cells/offsets": cells.offsets,
    }


def main() -> None:
    if "--runs" in sys.argv[1:]:
        from sonarmap import io
        from sonarmap.sim import simulate

        for name in RUNS:
            io.write(simulate(name), HERE / f"{name}.run.npz")
    arrays, scores = outputs()
    np.savez_compressed(HERE / "outputs.npz", **arrays)
    (HERE / "scores.json").write_text(json.dumps(scores, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    main()
