"""A tiny third-party feature-extractor plugin, used by the test suite.

It adds one extractor, ``nearest_demo``, exactly as an outside package would:
an entry point in the ``sonarmap`` group pointing at this module. It reports,
as one ``unknown`` point, the nearest reflector any reading saw (the middle of
the shortest arc) and takes one parameter, ``scale``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import sonarmap as sm


@dataclass(frozen=True, slots=True, kw_only=True)
class NearestConfig:
    """Parameters of nearest_demo."""

    scale: float = 1.0


class NearestDemo:
    """The nearest reflector seen, as one point (a demonstration plugin)."""

    name = "nearest_demo"
    input = "arcs"

    def default_config(self) -> NearestConfig:
        return NearestConfig()

    def extract(self, arcs, config, /, *, context):
        k = int(np.argmin(arcs.path))
        xy = arcs.midpoints()[k : k + 1] * config.scale
        points = sm.Points(xy=xy, subtype=["unknown"], cov=np.eye(2)[None] * 1e-4, support=[[k]])
        prov = sm.FeatureProvenance(extractor=self.name, source="arcs", support="none")
        return sm.FeatureSet(provenance=prov, points=points)


@sm.hookimpl
def sonarmap_register_extractors(extractors):
    extractors.add(NearestDemo())
