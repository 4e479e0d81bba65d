"""Draw one figure per built-in scenario: environment, path, reference profile, UAM.

Run from the repository root::

    python docs/make_simulator_figures.py            # writes docs/figures/sim-<name>.png

Each figure has two panels: left, the environment (grey), the reference profile
the structured light saw (green), the robot path (blue) and the sensor poses of
one firing; right, the ultrasonic arc map (votes per 1 cm cell) on the run's grid.
It also prints the arc counts the documentation quotes.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import shapely

import sonarmap
from sonarmap.sim.builtin import BUILTIN_SCENARIOS

PAPER_ARCS = {"curved-surface": 350, "room": 738, "room-cylinder": 702}


def _lines(ax, geom, **kw):
    for g in getattr(geom, "geoms", [geom]):
        if not g.is_empty:
            ax.plot(*np.asarray(g.coords).T, **kw)


def figure(name: str, out: Path) -> dict[str, object]:
    run = sonarmap.simulate(name)
    arcs = sonarmap.arcs_from_readings(run.readings)
    votes = sonarmap.vote_grid(arcs, run.grid)
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 5.2), constrained_layout=True)
    _lines(ax0, run.environment, color="0.55", lw=1.5)
    _lines(ax0, run.truth, color="tab:green", lw=3.5, alpha=0.6)
    pose = run.readings.pose[:: len(run.readings.sensors) ** 2]
    ax0.plot(pose[:, 0], pose[:, 1], color="tab:blue", lw=1)
    mid = len(pose) // 2
    sensors = run.readings.sensors.world_poses(
        np.repeat(pose[mid : mid + 1], len(run.readings.sensors), axis=0),
        np.arange(len(run.readings.sensors)),
    )
    ax0.quiver(
        sensors[:, 0],
        sensors[:, 1],
        np.cos(sensors[:, 2]),
        np.sin(sensors[:, 2]),
        color="tab:red",
        scale=12,
        width=0.004,
    )
    xmin, ymin, xmax, ymax = run.grid.bounds
    ax0.plot([xmin, xmax, xmax, xmin, xmin], [ymin, ymin, ymax, ymax, ymin], "k:", lw=0.8)
    ax0.set_aspect("equal")
    ax0.set_title(f"{name}: environment, reference profile, path", fontsize=10)
    ax0.set_xlabel("x (m)")
    ax0.set_ylabel("y (m)")
    shown = np.where(votes > 0, votes, np.nan)
    im = ax1.imshow(
        shown, origin="lower", extent=run.grid.extent, cmap="viridis", interpolation="nearest"
    )
    _lines(ax1, run.truth, color="w", lw=0.6, alpha=0.7)
    fig.colorbar(im, ax=ax1, shrink=0.8, label="arcs through the cell")
    m = run.meta
    ax1.set_title(
        f"UAM: {m['arcs']} arcs ({m['arcs_circular']} circular, {m['arcs_elliptical']} elliptical)",
        fontsize=10,
    )
    ax1.set_xlabel("x (m)")
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return {
        "scenario": name,
        "poses": m["poses"],
        "readings": m["readings"],
        "arcs": m["arcs"],
        "circular": m["arcs_circular"],
        "elliptical": m["arcs_elliptical"],
        "in_grid": m["arcs_in_grid"],
        "truth_m": round(float(shapely.length(run.truth)), 2),
        "in_view_m": round(m["surface_in_view_m"], 2),
        "arcs_per_m": round(m["arcs_per_m"], 1),
        "paper": PAPER_ARCS.get(name, "-"),
    }


def main(argv: list[str]) -> int:
    outdir = Path(__file__).resolve().parent / "figures"
    outdir.mkdir(exist_ok=True)
    names = argv or list(BUILTIN_SCENARIOS)
    head = (
        "| scenario | poses | readings | arcs (circ./ell.) | in grid | profile (m) | in view (m) |"
    )
    print(head + " arcs/m | paper |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in names:
        r = figure(name, outdir / f"sim-{name}.png")
        print(
            f"| {r['scenario']} | {r['poses']} | {r['readings']} | {r['arcs']} "
            f"({r['circular']}/{r['elliptical']}) | {r['in_grid']} | {r['truth_m']} | "
            f"{r['in_view_m']} | {r['arcs_per_m']} | {r['paper']} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
