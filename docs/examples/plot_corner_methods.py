"""
A corner replica and its methods
================================

Simulate the paper's 90 degree corner (Figs. 4-5), build every installed method's map and draw
each over the reference profile.
"""

import sonarmap as sm
from sonarmap.compare import compare
from sonarmap.plot import compare_figure

run = sm.simulate("corner-90")
results = compare(run, sm.load_registries().methods, repeats=1)
fig = compare_figure(
    spec=run.grid,
    arcs=sm.arcs_from_readings(run.readings),
    truth=run.truth,
    maps=[(f"{r.method} {r.label()}".strip(), r.map) for r in results],
)
