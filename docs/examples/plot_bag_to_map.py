"""
From a ROS bag to a map
=======================

Write a simulated run to a ROS 2 bag (as a robot would record it), read the bag back as recorded
readings, build the DM map on a grid around the sensor path and draw it over the arcs.
Needs the ``ros`` extra (rosbags).
"""

import tempfile
from pathlib import Path

import sonarmap as sm
from sonarmap.compare import context_for
from sonarmap.plot import compare_figure

run = sm.simulate("corner-60")
with tempfile.TemporaryDirectory() as tmp:
    bag = Path(tmp) / "corner.db3"
    sm.write(run, bag)
    readings = sm.read(bag)

recorded = sm.Run.from_readings(readings, name="corner.db3", resolution=0.01, bounds="path")
arcs = sm.arcs_from_readings(recorded.readings)
dm = sm.load_registries().methods["dm"]
dm_map = sm.build_map(dm, arcs, context=context_for(recorded), threshold=4)
print(f"{len(readings)} readings from the bag, {len(arcs)} arcs, {len(dm_map.points())} DM cells")
fig = compare_figure(spec=recorded.grid, arcs=arcs, truth=None, maps=[("dm threshold=4", dm_map)])
