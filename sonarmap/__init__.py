"""sonarmap: 2-D maps from ultrasonic arc maps.

The pipeline (design.md section 3)::

    Readings --arcs_from_readings--> ArcSet
        --vote_grid / intersection_graph--> method --> Map --evaluate--> Scores

Importing sonarmap has no side effects; plugins load on :func:`load_registries`.
"""

from sonarmap._version import __version__
from sonarmap.arcs import Arc, ArcKind, ArcSamples, ArcSet, ArcStats, arcs_from_readings
from sonarmap.doi import Rays
from sonarmap.errors import (
    FormatError,
    PluginLoadError,
    ReadingsError,
    RegistryError,
    ScenarioError,
    SonarmapError,
    UnknownNameError,
)
from sonarmap.grid import GridSpec
from sonarmap.hookspecs import hookimpl
from sonarmap.maps import Landmarks, Map, Provenance, points_to_grid
from sonarmap.methods import MapMethod, MethodContext, build_map, configure
from sonarmap.readings import Readings, SensorArray, TransducerModel, wrap_angle
from sonarmap.registry import (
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
    "ArcKind",
    "ArcSamples",
    "ArcSet",
    "ArcStats",
    "FormatError",
    "FormatRegistry",
    "GridSpec",
    "Landmarks",
    "Map",
    "MapMethod",
    "MethodContext",
    "MethodRegistry",
    "PluginLoadError",
    "Provenance",
    "Rays",
    "Readings",
    "ReadingsError",
    "Registries",
    "RegistryError",
    "Run",
    "ScenarioError",
    "ScenarioRegistry",
    "SensorArray",
    "SonarmapError",
    "TransducerModel",
    "UnknownNameError",
    "__version__",
    "arcs_from_readings",
    "build_map",
    "configure",
    "hookimpl",
    "load_registries",
    "plugin_manager",
    "points_to_grid",
    "wrap_angle",
]
