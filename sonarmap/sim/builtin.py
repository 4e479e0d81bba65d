"""The built-in scenarios: replicas of the paper's experiments.

Registered in pyproject.toml as ``builtin-scenarios = "sonarmap.sim.builtin"``
under the ``sonarmap`` entry point group, exactly as a third-party scenario
plugin would be. Each scenario is a TOML file in ``sonarmap/sim/scenarios``;
it is parsed only when simulated.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from typing import TYPE_CHECKING

from sonarmap.hookspecs import hookimpl
from sonarmap.sim.scenario import Scenario, load_scenario

if TYPE_CHECKING:
    from sonarmap.registry import ScenarioRegistry

__all__ = ["BUILTIN_SCENARIOS", "ScenarioFile", "sonarmap_register_scenarios"]

#: Names of the built-in replicas (paper Fig. 2, Figs. 4-5, Fig. 9a and 9c), and a long
#: corridor for on-line mapping (not in the paper).
BUILTIN_SCENARIOS = (
    "curved-surface",
    "corner-90",
    "corner-60",
    "corner-30",
    "room",
    "room-cylinder",
    "corridor",
)


@dataclass(frozen=True, slots=True, kw_only=True)
class ScenarioFile:
    """A registered scenario backed by a TOML file, loaded on demand.

    Attributes
    ----------
    name : str
        Registered name.
    description : str
        One line from the file's ``description``.
    path : str
        The scenario file.
    """

    name: str
    description: str
    path: str

    def load(self) -> Scenario:
        """Parse the file."""
        return load_scenario(self.path)


def builtin_path(name: str) -> str:
    """Path of a built-in scenario file."""
    return str(resources.files("sonarmap.sim").joinpath("scenarios", f"{name}.toml"))


@hookimpl
def sonarmap_register_scenarios(scenarios: ScenarioRegistry) -> None:
    """Register the six replicas of the paper's experiments and the corridor."""
    for name in BUILTIN_SCENARIOS:
        path = builtin_path(name)
        with open(path, "rb") as fh:
            description = str(tomllib.load(fh).get("description", ""))
        scenarios.add(ScenarioFile(name=name, description=description, path=path))
