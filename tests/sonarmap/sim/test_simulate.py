"""simulate(): firing sequence, readings, truth, DOIs, noise, seeds, the CLI."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import shapely
from in_process import run_cli

import sonarmap
from sonarmap.cli import main
from sonarmap.errors import ScenarioError
from sonarmap.io import read
from sonarmap.sim import Environment, NoiseModel, load_scenario, reference_profile
from sonarmap.sim.builtin import builtin_path
from sonarmap.sim.echoes import SPEED_OF_SOUND


@pytest.fixture(scope="module")
def corner():
    return sonarmap.simulate("corner-90")


def test_same_seed_same_readings_other_seed_differs(corner):
    again = sonarmap.simulate("corner-90")
    assert again.readings == corner.readings
    assert again.readings.path.tobytes() == corner.readings.path.tobytes()
    other = sonarmap.simulate("corner-90", seed=2)
    assert other.meta["seed"] == 2
    assert not np.array_equal(other.readings.path, corner.readings.path, equal_nan=True)


def test_seed_must_be_a_natural_number():
    with pytest.raises(ScenarioError, match="seed"):
        sonarmap.simulate("corner-90", seed=-1)


def test_every_firing_is_heard_by_every_transducer(corner):
    r = corner.readings
    n = len(r.sensors)
    assert n == 5 and len(r) == 61 * n * n
    firing = np.arange(len(r)) // n
    np.testing.assert_allclose(r.t, firing * 0.04)
    np.testing.assert_array_equal(r.tx, np.tile(np.repeat(np.arange(n), n), 61))
    np.testing.assert_array_equal(r.rx, np.tile(np.arange(n), n * 61))
    assert np.sum(r.monostatic) == 61 * n
    # rotation in place from 60 to 120 degrees in 1 degree steps
    np.testing.assert_allclose(np.degrees(r.pose[::25, 2]), np.arange(60, 121), atol=1e-9)
    # the los DOI of every reading is its transmitter's line of sight
    np.testing.assert_allclose(r.doi, r.tx_pose[:, 2])
    assert corner.doi.kind == "los" and len(corner.doi) > 0


def test_corner_arcs_concentrate_on_the_corner(corner):
    arcs = sonarmap.arcs_from_readings(corner.readings)
    assert len(arcs) == corner.meta["arcs"] > 100
    mono = corner.readings.valid & corner.readings.monostatic
    ranges = corner.readings.range[mono]
    vertex = math.hypot(0.0, 1.25)
    # most monostatic echoes come from near the corner: the walls next to it or the vertex
    assert np.mean(ranges < vertex + 0.05) > 0.9
    assert corner.meta["echoes"]["multipath"] > 0  # the retro-reflection


def test_truth_is_the_part_of_the_environment_the_structured_light_saw(corner):
    truth, env = corner.truth, corner.environment
    assert truth.length > 0 and truth.length <= env.length + 1e-9
    assert shapely.hausdorff_distance(truth, truth.intersection(env.buffer(1e-6))) < 1e-6
    pts = shapely.get_coordinates(truth)
    d = np.hypot(pts[:, 0], pts[:, 1])  # the robot rotates at the origin
    assert d.min() >= 0.305 - 0.006 and d.max() <= 3.05 + 0.006
    bearing = np.degrees(np.arctan2(pts[:, 1], pts[:, 0]))
    assert bearing.min() >= 60 - 30 - 0.5 and bearing.max() <= 120 + 30 + 0.5


def test_reference_profile_respects_occlusion():
    env = Environment.from_wkt(["LINESTRING (-2 2, 2 2)", "LINESTRING (-0.3 1, 0.3 1)"])
    truth = reference_profile(env, np.array([[0.0, 0.0, math.pi / 2]]))
    far = shapely.LineString([(-2, 2), (2, 2)])
    seen_far = truth.intersection(far.buffer(1e-6)).length
    # the near screen hides x in [-0.6, 0.6] of the far wall; +/-30 deg reaches x = +/-1.155
    assert seen_far == pytest.approx(2 * (2 * math.tan(math.radians(30)) - 0.6), abs=0.02)


def test_curved_surface_replica():
    run = sonarmap.simulate("curved-surface")
    assert run.grid.shape == (300, 300) and run.grid.resolution == 0.01
    assert run.meta["poses"] == 61 and len(run.readings.sensors) == 5
    np.testing.assert_allclose(run.readings.pose[:, 1], 0.0)
    np.testing.assert_allclose(run.readings.pose[[0, -1], 0], [-0.75, 0.75])
    np.testing.assert_allclose(run.readings.doi, math.pi / 2)
    assert run.doi.kind == "fixed" and len(run.doi) == 300
    np.testing.assert_allclose(run.doi.angles, math.pi / 2)
    assert run.methods["dm"] == {"threshold": 4} and run.methods["bu"] == {"threshold": 0.999}
    # the paper collected 350 arcs; the replica is of that order
    assert 150 <= run.meta["arcs"] <= 700
    assert run.meta["arcs_per_m"] == pytest.approx(run.meta["arcs"] / run.truth.length, rel=1e-5)


def test_crosstalk_brings_late_echoes_into_the_next_firing(tmp_path):
    sc = load_scenario(builtin_path("corner-90"))
    wall = Environment.from_wkt(["LINESTRING (-3 1.5, 3 1.5)"])
    quick = NoiseModel(crosstalk=True, firing_interval=0.005)  # c dt = 1.72 m < 3 m path
    # one fixed threshold, no crossing delay: the stray's path is then exactly the previous
    # firing's less c dt (with the time-varying gain it meets the next cycle's threshold,
    # tests/sonarmap/sim/test_receiver.py)
    fixed = dataclasses.replace(sc.physics, receiver="fixed", rise_time=0.0)
    base = dataclasses.replace(sc, environment=wall, noise=NoiseModel(), physics=fixed)
    run0 = sonarmap.simulate(base)
    run1 = sonarmap.simulate(dataclasses.replace(base, noise=quick))
    assert run1.meta["echoes"]["crosstalk"] > 0
    hit = np.isfinite(run0.readings.path) & (run1.readings.path < run0.readings.path - 1e-9)
    assert hit.any()
    # the stray echo is the previous firing's (same receiver) shortened by c dt
    n = len(sc.sensors)
    prev = np.flatnonzero(hit) - n
    expected = run0.readings.path[prev] - SPEED_OF_SOUND * 0.005
    np.testing.assert_allclose(run1.readings.path[hit], expected, atol=1e-9)


def test_noise_rates_quantisation_and_drop_outs():
    sc = load_scenario(builtin_path("corner-90"))
    clean = sonarmap.simulate(dataclasses.replace(sc, noise=NoiseModel()))
    noisy = sonarmap.simulate(
        dataclasses.replace(
            sc,
            noise=NoiseModel(
                range_sigma=0.003, quantum=0.00254, dropout_rate=0.2, spurious_rate=0.1
            ),
        )
    )
    r = noisy.readings.range[np.isfinite(noisy.readings.path)]
    np.testing.assert_allclose(r / 0.00254, np.round(r / 0.00254), atol=1e-6)
    echoes = np.isfinite(clean.readings.path)
    spurious = noisy.meta["echoes"]["spurious"] / len(noisy.readings)
    assert 0.07 < spurious < 0.13
    lost = echoes & np.isinf(noisy.readings.path)
    assert 0.12 < lost.sum() / echoes.sum() < 0.28
    both = echoes & np.isfinite(noisy.readings.path)
    err = noisy.readings.range[both] - clean.readings.range[both]
    small = np.abs(err) < 0.05  # spurious replacements aside
    assert 0.002 < np.std(err[small]) < 0.0045


@pytest.mark.parametrize(
    "name", ["curved-surface", "room", "room-cylinder", "corner-90", "corner-60", "corner-30"]
)
def test_paper_replicas_range_scale_is_the_sensus_200s_one_percent(name):
    """Paper section 4.1: the Sensus 200 ranges "with +/-1 % accuracy"; the replicas take it as
    the bound of one systematic scale per run (the speed of sound the ranger assumes), not as
    reading-to-reading jitter, which stays 0.2 % (2 mm at the least)."""
    from sonarmap.sim.echoes import EchoKind
    from sonarmap.sim.noise import apply_noise

    sc = load_scenario(builtin_path(name))
    noise = dataclasses.replace(sc.noise, spurious_rate=0.0, dropout_rate=0.0, quantum=0.0)
    r = np.linspace(1.0, 3.0, 2000)
    kind = np.full(r.shape, EchoKind.PLANE, dtype=np.int8)
    kappas, jitter = [], []
    for seed in range(100):
        path, _ = apply_noise(
            2.0 * r, kind, noise, sc.sensors.transducer, np.random.default_rng(seed)
        )
        rel = path / (2.0 * r) - 1.0
        kappas.append(np.median(rel))
        jitter.append(np.std(rel))
    kappas = np.asarray(kappas)
    assert np.all(np.abs(kappas) <= 0.0101)
    assert kappas.min() < -0.008 and kappas.max() > 0.008  # the whole +/-1 % is used
    assert 0.0015 < np.median(jitter) < 0.0025  # repeatability: 0.2 % of the range


def test_simulate_accepts_name_path_or_scenario():
    by_path = sonarmap.simulate(builtin_path("corner-60"))
    by_obj = sonarmap.simulate(load_scenario(builtin_path("corner-60")))
    by_name = sonarmap.simulate("corner-60")
    assert by_path.readings == by_obj.readings == by_name.readings
    with pytest.raises(ScenarioError, match="no scenario named 'corner-45'"):
        sonarmap.simulate("corner-45")


def test_cli_simulate_writes_a_lossless_run(tmp_path, capsys, corner):
    out = tmp_path / "c.run.npz"
    assert main(["simulate", "corner-90", "-o", str(out)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "corner-90" in err[0] and f"{corner.meta['arcs']} arcs" in err[0]
    back = read(out)
    assert back.readings == corner.readings and back.doi == corner.doi
    assert back.truth.equals(corner.truth) and dict(back.meta) == dict(corner.meta)
    assert main(["simulate", "corner-90", "--seed", "5", "-o", str(out)]) == 0
    assert read(out).meta["seed"] == 5


def test_cli_bad_scenario_file_is_one_line_and_exit_1(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        'name = "x"\n[environment]\nsurfaces = ["LINESTRING (0 1, 1 1)"]\n'
        '[motion]\nkind = "straight"\nstart = [0, 0]\nend = [1, 0]\nstep_m = "fast"\n',
        encoding="utf-8",
    )
    proc = run_cli("simulate", bad, "-o", tmp_path / "x.run.npz")
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0] and "motion.step_m" in lines[0]
    assert not (tmp_path / "x.run.npz").exists()


@pytest.mark.parametrize("kind", ["fixed", "wall", "los", "estimated"])
def test_every_doi_kind_gives_rays_of_that_kind(kind):
    sc = load_scenario(builtin_path("corner-90"))
    direction = math.pi / 2 if kind == "fixed" else None
    run = sonarmap.simulate(dataclasses.replace(sc, doi_kind=kind, doi_direction=direction))
    assert run.doi.kind == kind and len(run.doi) > 0
    assert np.all(np.isfinite(run.readings.doi))
