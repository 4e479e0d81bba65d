"""The Polaroid 6500 receiver: time-varying gain, blanking, threshold crossing of weak echoes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sonarmap.errors import ScenarioError
from sonarmap.readings import TransducerModel
from sonarmap.sim import EchoModel, Environment, trace
from sonarmap.sim.echoes import SPEED_OF_SOUND, crossing_delay, spreading, tvg_threshold
from sonarmap.sim.scenario import load_scenario

POLAROID = TransducerModel.preset("polaroid-6500")
WALL = Environment.from_wkt(["LINESTRING (-30 0, 30 0)"])
TVG = EchoModel(mode="amplitude", receiver="tvg", detect_range=10.7, blanking=0.00238)
RISE = 16 / 49.4e3 / 3


def _slow_threshold(clock, start, full, steps, exponent, absorption):
    """Step by step, as the gain counter runs."""
    width = (full - start) / steps
    if clock >= full:
        return spreading(full, absorption)
    end = start + width
    while end < clock and end < full - 1e-12:
        end += width
    return spreading(full, absorption) * (full / min(end, full)) ** exponent


@settings(max_examples=80, deadline=None)
@given(
    start=st.floats(0.1, 3.0),
    span=st.floats(2.0, 30.0),
    steps=st.integers(1, 16),
    exponent=st.floats(0.0, 2.0),
    absorption=st.floats(0.0, 3.0),
    clocks=st.lists(st.floats(0.0, 40.0), min_size=1, max_size=20),
)
def test_tvg_threshold_is_the_stepped_gain(start, span, steps, exponent, absorption, clocks):
    full = start + span
    got = tvg_threshold(
        clocks, start=start, full=full, steps=steps, exponent=exponent, absorption=absorption
    )
    want = [_slow_threshold(c, start, full, steps, exponent, absorption) for c in clocks]
    np.testing.assert_allclose(got, want, rtol=1e-9)
    # the gain never falls: the threshold never rises with time
    order = np.argsort(clocks, kind="stable")
    assert np.all(np.diff(got[order]) <= 1e-12 * got[order][:-1])
    # at full gain the threshold is the on-axis plane at the module's range
    assert tvg_threshold(
        [full, full + 5], start=start, full=full, steps=steps, exponent=exponent,
        absorption=absorption,
    ) == pytest.approx([float(spreading(full, absorption))] * 2)  # fmt: skip


@settings(max_examples=60, deadline=None)
@given(path=st.floats(0.9, 21.39), steps=st.integers(1, 16), absorption=st.floats(0.0, 3.0))
def test_an_on_axis_plane_is_heard_out_to_the_module_range(path, steps, absorption):
    """Spreading compensation (exponent 1): the design reflector stays above the threshold."""
    th = tvg_threshold(
        path, start=0.82, full=21.4, steps=steps, exponent=1.0, absorption=absorption
    )
    assert spreading(path, absorption) >= th * (1 - 1e-12)


@settings(max_examples=60, deadline=None)
@given(amp=st.floats(1e-4, 10.0), ratio=st.floats(0.01, 0.999), tau=st.floats(1e-6, 1e-3))
def test_crossing_delay_is_where_the_envelope_meets_the_threshold(amp, ratio, tau):
    th = ratio * amp
    t = float(crossing_delay(amp, th, tau))
    assert amp * (1 - math.exp(-t / tau)) == pytest.approx(th, rel=1e-9)
    # weaker echoes (a larger threshold share) cross later
    assert float(crossing_delay(amp, min(0.9995, ratio * 1.01) * amp, tau)) >= t
    assert np.isinf(crossing_delay(amp, amp, tau)) and np.isinf(crossing_delay(amp, 2 * amp, tau))
    assert float(crossing_delay(amp, th, 0.0)) == 0.0


@settings(max_examples=40, deadline=None)
@given(d=st.floats(0.5, 6.0), off=st.floats(0.0, 0.3))
def test_weak_echoes_are_reported_late_by_the_crossing_delay(d, off):
    """A wall d ahead, the beam turned off its normal: the reading is 2d plus c times the delay."""
    model = EchoModel(mode="amplitude", receiver="tvg", detect_range=10.7, rise_time=RISE)
    pose = np.array([[0.0, -d, math.pi / 2 + off]])
    got = trace(WALL, model, POLAROID, pose, pose)[0].path[0]
    from sonarmap.sim.echoes import beam_pattern

    amp = beam_pattern(math.cos(off), POLAROID) ** 2 * spreading(2 * d, 1.6)
    th = tvg_threshold(2 * d, start=0.3, full=21.4, steps=16, exponent=1.0, absorption=1.6)
    delay = float(crossing_delay(amp, th, RISE))
    if delay <= 16 / 49.4e3:
        assert got == pytest.approx(2 * d + SPEED_OF_SOUND * delay, abs=1e-9)
        assert got >= 2 * d
    else:  # the envelope did not reach the threshold while the burst lasted
        assert not np.isfinite(got)


def test_blanking_hides_near_walls():
    # 2.38 ms: 0.817 m of path, a wall nearer than 0.409 m is not heard
    for d, heard in ((0.40, False), (0.42, True)):
        pose = np.array([[0.0, -d, math.pi / 2]])
        path = trace(WALL, TVG, POLAROID, pose, pose)[0].path[0]
        assert bool(np.isfinite(path)) is heard
    assert TVG.listen_from(POLAROID) == pytest.approx(SPEED_OF_SOUND * 0.00238)


@settings(max_examples=60, deadline=None)
@given(path=st.floats(13.74, 35.0))
def test_no_plane_echo_is_cross_talk_at_40_ms(path):
    """A stray of the previous firing meets the next cycle's early, high threshold (16 steps)."""
    c_dt = SPEED_OF_SOUND * 0.04
    own = tvg_threshold(path - c_dt, start=0.817, full=21.4, steps=16, exponent=1.0,
                        absorption=1.6)  # fmt: skip
    assert spreading(path, 1.6) < own
    # one fixed threshold at the module's range would hear it
    if path <= 21.4:
        assert spreading(path, 1.6) >= spreading(21.4, 1.6)


def test_cross_talk_window_uses_the_next_cycle_clock():
    """The same far wall: heard in its own cycle, not as a stray 40 ms later."""
    d = 7.5  # path 15 m > c * 40 ms
    pose = np.array([[0.0, -d, math.pi / 2]])
    c_dt = SPEED_OF_SOUND * 0.04
    own, stray = trace(
        WALL, TVG, POLAROID, pose, pose,
        windows=[(0.8, 21.4), (c_dt, c_dt + 21.4)], clock_offsets=[0.0, c_dt],
    )  # fmt: skip
    assert own.path[0] == pytest.approx(15.0) and not np.isfinite(stray.path[0])
    fixed = EchoModel(mode="amplitude", detect_range=10.7)
    stray_fixed = trace(
        WALL, fixed, POLAROID, pose, pose, windows=[(c_dt, c_dt + 21.4)], clock_offsets=[c_dt]
    )[0]
    assert stray_fixed.path[0] == pytest.approx(15.0)  # one threshold: the stray is heard


def test_fixed_receiver_without_delay_is_unchanged():
    pose = np.array([[0.0, -1.0, math.pi / 2 + 0.1]])
    old = EchoModel(mode="amplitude", detect_range=6.5)
    assert trace(WALL, old, POLAROID, pose, pose)[0].path[0] == pytest.approx(2.0)


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ('receiver = "agc"', "physics.receiver"),
        ("tvg_steps = 17", "physics.tvg_steps: must be <= 16"),
        ("rise_time_s = -1.0", "physics.rise_time_s"),
        ("margin_db = 200.0", "physics.margin_db"),
        ('facet_echo = "lambert"', "physics.facet_echo"),
    ],
)
def test_bad_receiver_keys_name_the_key(tmp_path, line, message):
    f = tmp_path / "s.toml"
    f.write_text(
        'name = "x"\n[environment]\nsurfaces = ["LINESTRING (-3 1, 3 1)"]\n'
        '[motion]\nkind = "straight"\nstart = [0, 0]\nend = [1, 0]\n'
        f'heading_deg = 90\n[physics]\nmodel = "amplitude"\n{line}\n'
    )
    with pytest.raises(ScenarioError, match=message):
        load_scenario(f)


# ------------------------------------------- one receiver for the simulator and the arcs
GAUSS_6500 = EchoModel(
    mode="amplitude", beam="gaussian", receiver="tvg", detect_range=10.7, rise_time=108e-6
)


def test_the_replicas_receiver_is_the_map_builders():
    """Every built-in replica's detector is the one the arcs' effective beam is derived from."""
    from sonarmap.receiver import POLAROID_6500
    from sonarmap.sim.builtin import builtin_path

    for name in ("curved-surface", "room", "room-cylinder", "corner-90"):
        sc = load_scenario(builtin_path(name))
        assert sc.physics.receiver_model(sc.sensors.transducer) == POLAROID_6500, name
    assert GAUSS_6500.receiver_model(POLAROID) == POLAROID_6500


@settings(max_examples=60, deadline=None)
@given(d=st.floats(0.2, 4.5), off_deg=st.floats(0.0, 30.0))
def test_a_wall_is_heard_exactly_inside_the_effective_beam(d, off_deg):
    """The simulator (Gaussian pattern) hears a wall off_deg off both axes iff off < theta_e(2d)."""
    from hypothesis import assume

    from sonarmap.arcs import effective_half_beamwidth

    hb = POLAROID.half_beamwidth
    theta_e = math.degrees(float(effective_half_beamwidth([2 * d], hb)[0]))
    assume(theta_e > math.degrees(hb) + 1e-3)  # wider than nominal: the threshold decides
    assume(abs(off_deg - theta_e) > 0.05)  # the pattern is tabulated in sin(theta)
    pose = np.array([[0.0, -d, math.pi / 2 + math.radians(off_deg)]])
    got = trace(WALL, GAUSS_6500, POLAROID, pose, pose)[0].path[0]
    assert bool(np.isfinite(got)) is (off_deg < theta_e)


@settings(max_examples=60, deadline=None)
@given(path=st.floats(0.31, 21.0))
def test_effective_beam_meets_the_stepped_threshold(path):
    """Where wider than nominal, exp(-2 (theta_e/theta0)^2) s(L) is the step's threshold / 0.95."""
    from sonarmap.arcs import effective_half_beamwidth

    hb = POLAROID.half_beamwidth
    th_e = float(effective_half_beamwidth([path], hb)[0])
    # the step by hand: 16 steps from 0.30 m to 21.4 m, spreading compensated; the burst
    # (324 us) leaves an envelope rising with 108 us at 1 - exp(-3) of its amplitude
    step = _slow_threshold(path, 0.30, 21.4, 16, 1.0, 1.6)
    needed = step / (1 - math.exp(-(16 / 49.4e3) / 108e-6))
    if th_e > hb:
        assert math.exp(-2 * (th_e / hb) ** 2) * spreading(path, 1.6) == pytest.approx(needed)
    else:
        assert math.exp(-2) * spreading(path, 1.6) <= needed * (1 + 1e-12)


@settings(max_examples=40, deadline=None)
@given(d=st.floats(0.3, 4.0), off_deg=st.floats(0.0, 40.0), margin=st.floats(0.0, 40.0))
def test_a_margin_widens_the_heard_beam_as_the_effective_beam_says(d, off_deg, margin):
    """margin_db lowers every threshold: heard iff off < theta_e of the same receiver."""
    import dataclasses

    from hypothesis import assume

    from sonarmap.arcs import effective_half_beamwidth

    model = dataclasses.replace(GAUSS_6500, margin_db=margin)
    receiver = model.receiver_model(POLAROID)
    assert float(receiver.required(2 * d)) == pytest.approx(
        float(GAUSS_6500.receiver_model(POLAROID).required(2 * d)) * 10 ** (-margin / 20)
    )
    hb = POLAROID.half_beamwidth
    theta_e = math.degrees(float(effective_half_beamwidth([2 * d], hb, receiver)[0]))
    assume(theta_e > math.degrees(hb) + 1e-3 and abs(off_deg - theta_e) > 0.05)
    pose = np.array([[0.0, -d, math.pi / 2 + math.radians(off_deg)]])
    got = trace(WALL, model, POLAROID, pose, pose)[0].path[0]
    assert bool(np.isfinite(got)) is (off_deg < theta_e)
