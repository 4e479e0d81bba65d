"""
A method plugin beside the built-ins
====================================

The ``majority`` method of :doc:`../howto/write-a-method`, added to the loaded registry (an
installed plugin gets there through its entry point) and compared with VT on the
90 degree corner replica.
"""

from dataclasses import dataclass

import sonarmap as sm
from sonarmap.compare import compare, format_table
from sonarmap.grid import vote_grid
from sonarmap.methods import ranged
from sonarmap.plot import compare_figure


@dataclass(frozen=True, slots=True, kw_only=True)
class MajorityConfig:
    """Parameters of ``majority``: ``fraction`` of the largest vote a cell needs, in [0, 1]."""

    fraction: float = ranged(0.5, lo=0.0, hi=1.0)


class Majority:
    """Majority voting: the cells crossed by at least a fraction of the most-crossed cell's arcs."""

    name = "majority"
    kind = "grid"

    def default_config(self) -> MajorityConfig:
        return MajorityConfig()

    def build(self, arcs, config, /, *, context):
        votes = vote_grid(arcs, context.spec)
        grid = votes >= config.fraction * max(int(votes.max()), 1)
        return sm.Map(grid=grid, spec=context.spec, provenance=sm.Provenance.of(self.name, config))


registries = sm.load_registries()
registries.methods.add(Majority())
run = sm.simulate("corner-90")
results = compare(run, registries.methods, names=["majority", "vt"], repeats=1)
print(format_table(results))
fig = compare_figure(
    spec=run.grid,
    arcs=sm.arcs_from_readings(run.readings),
    truth=run.truth,
    maps=[(f"{r.method} {r.label()}".strip(), r.map) for r in results],
)
