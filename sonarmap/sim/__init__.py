"""A specular sonar simulator with ground truth (the paper's experiments as scenarios).

Peer simulators (Stage, Gazebo, MRPT) model no specular reflection; this one
does: image-method plane echoes, two-bounce corner retro-reflection, edge
diffraction, exact cylinder specular points, optional higher-order paths,
surface roughness, an amplitude model, and the usual artefacts (noise,
quantisation, spurious readings, drop-outs, cross-talk). See ``docs/simulator.md``.

>>> import sonarmap
>>> run = sonarmap.simulate("corner-90")          # doctest: +SKIP
"""

from sonarmap.sim.echoes import SPEED_OF_SOUND, EchoKind, EchoModel, EchoResult, beam_pattern, trace
from sonarmap.sim.environment import Environment, occluded
from sonarmap.sim.light import Slats, StructuredLight
from sonarmap.sim.motion import (
    RotateMotion,
    StraightMotion,
    Trajectory,
    WallFollowMotion,
    wall_follow,
)
from sonarmap.sim.noise import NoiseModel, apply_noise
from sonarmap.sim.scenario import DOI_KINDS, Scenario, load_scenario
from sonarmap.sim.simulation import SENSUS_500, reference_profile, resolve_scenario, simulate

__all__ = [
    "DOI_KINDS",
    "SENSUS_500",
    "SPEED_OF_SOUND",
    "EchoKind",
    "EchoModel",
    "EchoResult",
    "Environment",
    "NoiseModel",
    "RotateMotion",
    "Scenario",
    "Slats",
    "StraightMotion",
    "StructuredLight",
    "Trajectory",
    "WallFollowMotion",
    "apply_noise",
    "beam_pattern",
    "load_scenario",
    "occluded",
    "reference_profile",
    "resolve_scenario",
    "simulate",
    "trace",
    "wall_follow",
]
