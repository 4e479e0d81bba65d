"""sonarmap: 2-D maps from ultrasonic arc maps.

The pipeline (docs/explanation/architecture.md)::

    Readings --arcs_from_readings--> ArcSet
        --vote_grid / intersection_graph--> method --> Map --evaluate--> Scores

Importing sonarmap has no side effects; plugins load on :func:`load_registries`.
"""

from typing import TYPE_CHECKING, Any

from sonarmap._version import __version__
from sonarmap.arcs import Arc, ArcKind, ArcSamples, ArcSet, ArcStats, arcs_from_readings
from sonarmap.doi import Rays, estimated_rays, fixed_rays, los_rays, make_rays, pose_rays
from sonarmap.errors import (
    FormatError,
    GridError,
    PluginLoadError,
    ReadingsError,
    RegistryError,
    ScenarioError,
    SonarmapError,
    UnknownNameError,
    UsageError,
)
from sonarmap.extractors import Extractor, ExtractorContext, extract
from sonarmap.feature_scores import FeatureScores, evaluate_features
from sonarmap.features import Circles, FeatureProvenance, FeatureSet, Points, Segments
from sonarmap.grid import ArcCells, GridSpec, RayCells, arc_cells, ray_cells, vote_grid
from sonarmap.hookspecs import hookimpl
from sonarmap.mapper import Changes, Mapper, OnlineContext, OnlineMap, online
from sonarmap.maps import Landmarks, Map, Provenance, points_to_grid
from sonarmap.methods import MapMethod, MethodContext, build_map, configure
from sonarmap.metrics import Scores, evaluate
from sonarmap.readings import Readings, SensorArray, TransducerLabel, TransducerModel, wrap_angle
from sonarmap.registry import (
    ExtractorRegistry,
    FormatRegistry,
    MethodRegistry,
    Registries,
    ScenarioRegistry,
    load_registries,
    plugin_manager,
)
from sonarmap.run import Run

__all__ = [
    "Arc",
    "ArcCells",
    "ArcIntersections",
    "ArcKind",
    "ArcSamples",
    "ArcSet",
    "ArcStats",
    "Changes",
    "Circles",
    "Extractor",
    "ExtractorContext",
    "ExtractorRegistry",
    "FeatureProvenance",
    "FeatureScores",
    "FeatureSet",
    "FormatError",
    "FormatRegistry",
    "GridError",
    "GridSpec",
    "IntersectionTable",
    "Landmarks",
    "Map",
    "MapMethod",
    "Mapper",
    "MethodContext",
    "MethodRegistry",
    "OnlineContext",
    "OnlineMap",
    "PluginLoadError",
    "Points",
    "Provenance",
    "RayCells",
    "Rays",
    "Readings",
    "ReadingsError",
    "Registries",
    "RegistryError",
    "Run",
    "Scenario",
    "ScenarioError",
    "ScenarioRegistry",
    "Scores",
    "Segments",
    "SensorArray",
    "SonarmapError",
    "TransducerLabel",
    "TransducerModel",
    "UnknownNameError",
    "UsageError",
    "__version__",
    "arc_cells",
    "arc_intersections",
    "arcs_from_readings",
    "build_map",
    "candidate_pairs",
    "configure",
    "estimated_rays",
    "evaluate",
    "evaluate_features",
    "extract",
    "fixed_rays",
    "hookimpl",
    "intersection_graph",
    "load_registries",
    "load_scenario",
    "los_rays",
    "make_rays",
    "online",
    "plugin_manager",
    "points_to_grid",
    "pose_rays",
    "ray_cells",
    "read",
    "simulate",
    "vote_grid",
    "wrap_angle",
    "write",
]

if TYPE_CHECKING:
    from sonarmap.graph import (
        ArcIntersections,
        IntersectionTable,
        arc_intersections,
        candidate_pairs,
        intersection_graph,
    )
    from sonarmap.io import read, write
    from sonarmap.sim import Scenario, load_scenario, simulate

#: Public names whose module is imported on first use (the simulator).
_LAZY = {"Scenario": "sonarmap.sim", "load_scenario": "sonarmap.sim", "simulate": "sonarmap.sim"}
#: ... and the arc intersection graph (networkx takes a tenth of a second to import).
_LAZY.update(
    dict.fromkeys(
        [
            "ArcIntersections",
            "IntersectionTable",
            "arc_intersections",
            "candidate_pairs",
            "intersection_graph",
        ],
        "sonarmap.graph",
    )
)

#: ... and reading and writing files (:mod:`sonarmap.io`, which finds the format plugins).
_LAZY.update(dict.fromkeys(["read", "write"], "sonarmap.io"))


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'sonarmap' has no attribute {name!r}")
