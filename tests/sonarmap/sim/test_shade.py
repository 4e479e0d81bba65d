"""The slatted window shade: geometry, energy through the slats, scenario key."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import sonarmap as sm
from sonarmap.errors import ScenarioError
from sonarmap.sim import EchoKind, EchoModel, Environment, occluded, trace
from sonarmap.sim.shade import Shade, open_fraction, shade_slats


def _shade_env(width: float, pitch: float, angle: float, *, glass: bool = False) -> Environment:
    shade = Shade(start=(-3.0, 0.0), end=(3.0, 0.0), slat_width=width, pitch=pitch, angle=angle)
    surfaces = [shade_slats(shade)]
    if glass:
        import shapely

        surfaces.insert(0, shapely.LineString([(-3.0, -0.1), (3.0, -0.1)]))
    return Environment(surfaces=tuple(surfaces))


@settings(max_examples=40, deadline=None)
@given(
    st.floats(0.05, 0.2),
    st.floats(0.05, 0.3),
    st.floats(0.0, math.pi),
    st.floats(-1.2, 1.2),
)
# flat slats a quarter of the pitch wide, head on: a ray through a slat's end counts as
# blocked, so each of the 8 slats may take one ray more at each end (a random draw found it)
@example(0.05, 0.2, 0.0, 0.0)
def test_energy_through_the_slats_matches_the_closed_form(width, pitch, angle, incidence):
    """Parallel rays at a known angle: the share that passes between the slats is open_fraction."""
    env = _shade_env(width, pitch, angle)
    # rays crossing the shade's line evenly over 8 whole periods near its middle
    n = 4000
    x0 = (np.arange(n) + 0.5) / n * 8 * pitch - 4 * pitch
    d = np.array([math.sin(incidence), -math.cos(incidence)])
    p0 = np.column_stack([x0, np.zeros(n)]) - 0.5 * d / -d[1]
    p1 = np.column_stack([x0, np.zeros(n)]) + 0.5 * d / -d[1]
    passed = 1.0 - occluded(env, p0, p1).mean()
    # sampling error: at most one ray at each end of each of the 8 slats' shadows
    edge_rays = 2 * 8 / n
    assert passed == pytest.approx(open_fraction(width, pitch, angle, incidence), abs=edge_rays)


def test_open_fraction_known_values():
    w, p = 0.15, 0.14
    assert open_fraction(w, p, 0.0, 0.0) == 0.0  # closed and overlapping: a wall
    assert open_fraction(w, p, math.pi / 2, 0.0) == pytest.approx(1.0)  # fully open, head on
    assert open_fraction(w, p, math.radians(45), 0.0) == pytest.approx(1 - w * math.sqrt(0.5) / p)
    with pytest.raises(ValueError, match="incidence"):
        open_fraction(w, p, 0.5, math.pi / 2)


def test_glass_behind_the_shade_is_heard_only_through_the_gaps():
    """Sensors 1 m in front, facing the shade head on: the glass answers where the gap is open."""
    w, p, angle = 0.15, 0.14, math.radians(45)
    env = _shade_env(w, p, angle, glass=True)
    xs = (np.arange(2000) + 0.5) / 2000 * 10 * p - 5 * p
    pose = np.column_stack([xs, np.ones_like(xs), np.full_like(xs, -math.pi / 2)])
    tr = sm.TransducerModel.preset("polaroid-6500")
    model = EchoModel(mode="amplitude", detect_range=6.5, edge_gain=0.0)
    [res] = trace(env, model, tr, pose, pose)
    glass = (res.kind == EchoKind.PLANE) & np.isclose(res.path, 2 * 1.1)
    # the monostatic path is the straight perpendicular there and back
    assert glass.mean() == pytest.approx(open_fraction(w, p, angle, 0.0), abs=0.01)
    # elsewhere the slat faces, turned 45 degrees, send the sound away: nothing is heard
    assert np.all(res.kind[~glass] == EchoKind.NONE)


def test_scenario_key_adds_the_slats_as_one_surface(tmp_path):
    text = """
name = "shade"
[environment]
surfaces = ["LINESTRING (0 0, 2 0)"]
shades = [
    {start = [0.0, 0.07], end = [2.0, 0.07], slat_width_m = 0.15, pitch_m = 0.14, angle_deg = 45.0},
]
[motion]
kind = "straight"
start = [0.5, 1.0]
end = [1.5, 1.0]
heading_deg = -90.0
[truth]
invisible = [0]
"""
    path = tmp_path / "shade.toml"
    path.write_text(text)
    sc = sm.sim.load_scenario(path)
    assert len(sc.environment.surfaces) == 2
    assert len(sc.environment.surfaces[1].geoms) == 14
    run = sm.simulate(sc)
    # the light sees only slat faces: the truth lies within the slats' depth of their line
    ys = np.concatenate([np.asarray(g.coords)[:, 1] for g in run.truth.geoms])
    assert ys.min() >= 0.07 - 0.054 and ys.max() <= 0.07 + 0.054
    bad = path.with_name("bad.toml")
    bad.write_text(text.replace("angle_deg = 45.0", "angle_deg = 200.0"))
    with pytest.raises(ScenarioError, match=r"bad.toml: environment.shades\[0\].angle_deg"):
        sm.sim.load_scenario(bad)
