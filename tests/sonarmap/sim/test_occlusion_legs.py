"""Occlusion is checked on every leg of an echo's path, the return leg included."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonarmap.readings import TransducerModel
from sonarmap.sim import EchoModel, Environment, trace

POLAROID = TransducerModel.preset("polaroid-6500")
FAR = "LINESTRING (-3 2, 3 2)"
# T at the origin and R at (1, 0), both aimed at the wall's specular point (0.5, 2): the
# image method gives the path |R - T'| with T' = (0, 4).
T = [0.0, 0.0, math.atan2(2.0, 0.5)]
R = [1.0, 0.0, math.atan2(2.0, -0.5)]
NEAR_R = "LINESTRING (0.80 0.45, 0.95 0.60)"  # crosses only the leg (0.5, 2) -> R
NEAR_T = "LINESTRING (0.05 0.45, 0.20 0.60)"  # crosses only the leg T -> (0.5, 2)


def _path(surfaces: list[str], tx: list[float], rx: list[float]) -> float:
    env = Environment.from_wkt(surfaces)
    res = trace(env, EchoModel(), POLAROID, np.atleast_2d(tx), np.atleast_2d(rx))[0]
    return float(res.path[0])


def test_bistatic_wall_echo_is_the_image_path_when_nothing_is_in_the_way() -> None:
    assert _path([FAR], T, R) == pytest.approx(math.hypot(1.0, 4.0), abs=1e-9)


@pytest.mark.parametrize("screen", [NEAR_R, NEAR_T], ids=["return-leg", "outgoing-leg"])
def test_a_screen_on_either_leg_blocks_the_bistatic_echo(screen: str) -> None:
    # The screen is tilted so that it is silent itself; only its shadow matters.
    assert math.isinf(_path([FAR, screen], T, R))
    # Swapping the roles moves the screen to the other leg: still blocked.
    assert math.isinf(_path([FAR, screen], R, T))
