"""Wall following in the room replicas: one lap, no collision, the perimeter covered."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from simulated import simulated

import sonarmap
from sonarmap.sim import load_scenario
from sonarmap.sim.builtin import builtin_path

ROOM_WALLS = {  # the room's own walls (the lobby beyond the doorway excluded; the bottom
    # is the window glass, which the structured light does not see, behind the shade)
    "right": [(5, 0), (5, 3.6)],
    "ledge": [(5, 3.6), (3.6, 3.6)],
    "notch": [(3.6, 3.6), (3.6, 5)],
    "top": [(3.6, 5), (0, 5)],
    "left": [(0, 0), (0, 4.1)],
}


@pytest.fixture(scope="module", params=["room", "room-cylinder"])
def run(request):
    return simulated(request.param)


def test_one_lap_without_touching_anything(run):
    motion = run.meta["motion"]
    assert motion["lap_complete"] is True
    sc = load_scenario(builtin_path(run.name))
    env = sc.environment
    centres = run.readings.pose[:, :2]
    clearance = env.clearance(centres)
    assert clearance.min() > sc.motion.robot_radius
    assert motion["min_clearance_m"] == pytest.approx(clearance.min(), abs=1e-6)
    # back where it started, and it went round: it was far from the start on the way
    start = np.asarray(sc.motion.start)
    assert np.hypot(*(centres[-1] - start)) < 0.5
    assert np.max(np.hypot(*(centres - start).T)) > 2.5
    # steps are small: the robot never jumps
    assert np.max(np.hypot(*np.diff(centres, axis=0).T)) <= sc.motion.step + 1e-9


def test_the_perimeter_is_covered(run):
    seen = run.truth.buffer(0.02)
    for name, ends in ROOM_WALLS.items():
        wall = shapely.LineString(ends)
        assert wall.intersection(seen).length / wall.length > 0.8, name
    # the shade's slat faces are seen along most of the bottom wall (head on, a quarter of the
    # line lies behind the gaps), and nothing of the glass behind them
    band = run.truth.intersection(shapely.box(0, 0.005, 5, 0.2))
    xs = shapely.union_all(
        [
            shapely.LineString([(a, 0), (b, 0)])
            for a, _, b, _ in (g.bounds for g in getattr(band, "geoms", [band]) if not g.is_empty)
        ]
    )
    assert xs.length / 5.0 > 0.6
    glass = shapely.LineString([(0.05, 0), (4.95, 0)]).buffer(0.004)
    assert run.truth.intersection(glass).length == 0


def test_mapping_sensors_face_the_followed_wall(run):
    r = run.readings
    # the turret is 90 degrees left of the direction of travel (the wall is on the left)
    centres = r.pose[:: len(r.sensors) ** 2, :2]
    travel = np.diff(centres, axis=0)
    moving = np.hypot(*travel.T) > 1e-9
    heading = np.arctan2(travel[moving, 1], travel[moving, 0])
    turret = r.pose[:: len(r.sensors) ** 2, 2][1:][moving]
    off = np.degrees(sonarmap.wrap_angle(turret - heading - math.pi / 2))
    assert np.median(np.abs(off)) < 5
    np.testing.assert_allclose(r.doi, r.pose[:, 2])
    assert run.doi.kind == "wall" and len(run.doi) > len(centres)


def test_arc_counts_are_of_the_papers_order(run):
    """Circular arcs (at most one per firing) are of the order of the paper's total; the
    elliptical arcs of the effective common beam come on top (docs/simulator.md)."""
    paper = {"room": 738, "room-cylinder": 702}[run.name]
    assert paper / 2 < run.meta["arcs_circular"] < paper * 2
    assert run.meta["arcs"] <= 3 * run.meta["firings"]  # front three: 1 circle + 2 ellipses
    if run.name == "room-cylinder":
        assert run.meta["echoes"]["cylinder"] > 0
