"""Scenario files: loading, validation messages, the built-in replicas."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

import sonarmap
from sonarmap.errors import ScenarioError
from sonarmap.sim import Scenario, load_scenario
from sonarmap.sim.builtin import BUILTIN_SCENARIOS, builtin_path
from sonarmap.sim.motion import RotateMotion, StraightMotion, WallFollowMotion

MINIMAL = """
name = "tiny"
[environment]
surfaces = ["LINESTRING (-2 1, 2 1)"]
[motion]
kind = "straight"
start = [-0.1, 0.0]
end = [0.1, 0.0]
step_m = 0.05
heading_deg = 90.0
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_minimal_file_loads_with_defaults(tmp_path):
    sc = load_scenario(write(tmp_path, MINIMAL))
    assert sc.name == "tiny" and sc.seed == 0
    assert sc.sensors.name == "nomad200-front3"
    assert isinstance(sc.motion, StraightMotion)
    assert sc.motion.heading == pytest.approx(math.pi / 2)
    assert sc.doi_kind == "fixed" and sc.doi_direction == pytest.approx(math.pi / 2)
    assert sc.physics.mode == "cone" and sc.noise.spurious_rate == 0.0
    assert sc.grid.resolution == 0.01


@pytest.mark.parametrize(
    ("patch", "key", "what"),
    [
        ('[motion]\nkind = "straight"', "motion.bogus", "unknown key"),
        ("step_m = 0.05", "motion.step_m", "expected a number"),
        ("heading_deg = 90.0", "motion.heading_deg", "is required"),
        ('name = "tiny"', "colour", "unknown key"),
        ('surfaces = ["LINESTRING (-2 1, 2 1)"]', "environment.surfaces[0]", "not valid WKT"),
        ("[environment]", "environment.cylinders[0].radius", "must be > 0"),
    ],
)
def test_bad_key_names_the_file_and_the_key(tmp_path, patch, key, what):
    replacement = {
        '[motion]\nkind = "straight"': '[motion]\nkind = "straight"\nbogus = 1',
        "step_m = 0.05": 'step_m = "fast"',
        "heading_deg = 90.0": "",
        'name = "tiny"': 'name = "tiny"\ncolour = "red"',
        'surfaces = ["LINESTRING (-2 1, 2 1)"]': 'surfaces = ["LINESTRING (-2 1, 2"]',
        "[environment]": "[environment]\ncylinders = [{center = [0, 2], radius = -1}]",
    }[patch]
    path = write(tmp_path, MINIMAL.replace(patch, replacement))
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: {key}: ") and what in msg
    assert "\n" not in msg


def test_invalid_toml_names_the_file_and_line(tmp_path):
    path = write(tmp_path, MINIMAL + "\n[grid\n")
    with pytest.raises(ScenarioError, match=rf"^{path}: invalid TOML: .*line"):
        load_scenario(path)


def test_missing_file_is_a_scenario_error(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read scenario"):
        load_scenario(tmp_path / "nope.toml")


def test_choices_and_ranges_are_checked(tmp_path):
    for text, key in [
        ('[doi]\nkind = "sideways"', "doi.kind"),
        ("[noise]\ndropout_rate = 1.5", "noise.dropout_rate"),
        ("[noise]\nmultipath_order = 4", "noise.multipath_order"),
        ("[grid]\nbounds = [1, 0, 0, 1]", "grid.bounds"),
        ('[physics]\nmodel = "laser"', "physics.model"),
        ('[array]\npreset = "nomad300"', "array.preset"),
    ]:
        with pytest.raises(ScenarioError, match=rf": {key}: "):
            load_scenario(write(tmp_path, MINIMAL + text))


def test_custom_sensors_and_method_tables(tmp_path):
    text = (
        MINIMAL
        + """
[array]
sensors = [{x = 0.2, y = 0.0, heading_deg = 0.0}, {x = 0.2, y = 0.05, heading_deg = 10.0}]
[methods.atm_mod]
min_angle_deg = 5.0
[methods.dm]
threshold = 3
"""
    )
    sc = load_scenario(write(tmp_path, text))
    assert len(sc.sensors) == 2 and sc.sensors.mounts[1, 2] == pytest.approx(math.radians(10))
    assert sc.methods == {"atm_mod": {"min_angle_deg": 5.0}, "dm": {"threshold": 3}}


def test_every_builtin_scenario_loads():
    kinds = {}
    for name in BUILTIN_SCENARIOS:
        sc = load_scenario(builtin_path(name))
        assert sc.name == name and sc.description
        assert sc.physics.mode == "amplitude" and sc.physics.roughness > 0
        kinds[name] = type(sc.motion)
    assert kinds["curved-surface"] is StraightMotion
    assert kinds["corner-60"] is RotateMotion
    assert kinds["room"] is WallFollowMotion and kinds["room-cylinder"] is WallFollowMotion
    room, cyl = load_scenario(builtin_path("room")), load_scenario(builtin_path("room-cylinder"))
    assert room.grid.shape == (525, 525) and room.sensors.name == "nomad200-front3"
    assert cyl.environment.n_cylinders == 1 and cyl.environment.cylinders[0, 2] == 0.15
    # the cylinder's surface is 0.30 m from the right wall (x = 5)
    assert 5.0 - (cyl.environment.cylinders[0, 0] + 0.15) == pytest.approx(0.30)
    curved = load_scenario(builtin_path("curved-surface"))
    assert curved.grid.shape == (300, 300) and curved.sensors.name == "nomad200-front5"
    assert float(curved.environment.geometry().length) == pytest.approx(3.65, abs=0.01)
    assert curved.methods["tbf"] == {"min_triangulations": 4}
    assert load_scenario(builtin_path("corner-90")).methods["dm"] == {"threshold": 25}


def test_builtins_register_through_the_scenario_hook():
    reg = sonarmap.load_registries()
    for name in BUILTIN_SCENARIOS:
        item = reg.scenarios[name]
        assert item.description and isinstance(item.load(), Scenario)
        assert reg.scenarios.provider(name) == "plugin 'builtin-scenarios'"


def test_import_sonarmap_does_not_import_the_simulator():
    code = (
        "import sys, sonarmap; print('sonarmap.sim' in sys.modules); "
        "sonarmap.simulate; print('sonarmap.sim' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"]


def test_an_unknown_top_level_key_is_named_before_what_it_left_missing(tmp_path):
    # "enviroment" misspelt: the file has no environment, but the typo is the error to report
    text = MINIMAL.replace("[environment]", "[enviroment]")
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError, match=r": enviroment: unknown key \(expected one of: name"):
        load_scenario(path)
