"""point_subtypes with the points' covariances: a wall ends at a point within the gap plus
three of the point's standard deviations along the wall's normal."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarmap.features import POINT_SUBTYPES
from sonarmap.fitting import point_subtypes

CORNER, EDGE = POINT_SUBTYPES.index("corner"), POINT_SUBTYPES.index("edge")


@settings(max_examples=60, deadline=None)
@given(
    turn=st.floats(-math.pi, math.pi),
    along=st.floats(-0.2, 0.2),
    across=st.floats(-0.2, 0.2),
    sd_major=st.floats(0.001, 0.08),
    sd_minor=st.floats(0.001, 0.01),
    tilt=st.floats(-math.pi, math.pi),
)
def test_walls_end_at_a_point_within_its_uncertainty(turn, along, across, sd_major, sd_minor, tilt):
    # two walls at right angles meeting at the origin (rotated by ``turn``), seen from inside
    rot = np.array([[math.cos(turn), -math.sin(turn)], [math.sin(turn), math.cos(turn)]])
    a = np.array([[0.4, 0.0], [0.0, 0.4]]) @ rot.T
    b = np.array([[2.0, 0.0], [0.0, 2.0]]) @ rot.T
    observer = np.array([1.0, 1.0]) @ rot.T
    p = np.array([along, across]) @ rot.T
    r = np.array([[math.cos(tilt), -math.sin(tilt)], [math.sin(tilt), math.cos(tilt)]])
    cov = r @ np.diag([sd_major**2, sd_minor**2]) @ r.T
    gap = 0.05
    got = point_subtypes(p, observer, a, b, gap=gap, cov=cov[None])[0]
    plain = point_subtypes(p, observer, a, b, gap=gap)[0]
    # the obviously-right reference: each wall's perpendicular distance and normal spread
    ok = []
    for k in range(2):
        u = (b[k] - a[k]) / np.linalg.norm(b[k] - a[k])
        n = np.array([-u[1], u[0]])
        perp = abs(float((p - a[k]) @ n))
        ok.append(perp <= gap + 3 * math.sqrt(float(n @ cov @ n)))
    # the point lies within the walls' ends (t <= gap: it is beyond each wall's near end)
    assert got == (CORNER if all(ok) else EDGE)
    assert plain == (CORNER if abs(along) <= gap and abs(across) <= gap else EDGE)
