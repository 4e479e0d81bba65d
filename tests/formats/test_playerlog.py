"""Player/Stage text logs: round trips, a hand-written Player log, bad lines, fuzzing."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sonarmap_formats.playerlog import PlayerLogFormat, read_playerlog

import sonarmap.io as io
from sonarmap.errors import FormatError
from sonarmap.readings import Readings, SensorArray, TransducerModel

FMT = PlayerLogFormat()

PLAYER_LOG = """\
## Player version 3.0.2
## File version 0.3.0
## Format:
0000000000.000 16777343 6665 sonar 00 004 001 2 +0.200 +0.000 +0.0000 +0.000 +0.200 +1.5708
0000000000.000 16777343 6665 position2d 00 001 001 0.000 0.000 0.000 0.000 0.000 0.000 0
0000000000.100 16777343 6665 laser 00 001 001 0.0 1.0 2.0
0000000000.100 16777343 6665 sonar 01 001 001 1 9.0
0000000000.050 16777343 6665 sonar 00 001 001 2 1.500 inf
0000000000.100 16777343 6665 position2d 00 001 001 0.100 0.000 0.200 0.000 0.000 0.000 0
0000000000.100 16777343 6665 sonar 00 001 001 2 -inf nan
"""


def _all_firing(n_times: int = 20) -> Readings:
    """Every transducer of a ring of 16 fires at each time (Player's sonar interface)."""
    sensors = SensorArray.preset("nomad200-ring16")
    rng = np.random.default_rng(4)
    t = np.repeat(np.arange(n_times) * 0.1, 16)
    k = np.tile(np.arange(16), n_times)
    pose = np.repeat(rng.uniform(-2, 2, (n_times, 3)), 16, axis=0)
    path = rng.uniform(0.3, 9.0, t.size)
    path[::7], path[3::11], path[5::13] = np.inf, -np.inf, np.nan
    return Readings.from_robot(sensors=sensors, t=t, tx=k, rx=k, pose=pose, path=path)


def test_round_trip_is_exact(tmp_path: Path, fx: SimpleNamespace) -> None:
    r = _all_firing()
    io.write(r, tmp_path / "r.log")
    back = io.read(tmp_path / "r.log")
    fx.assert_same_readings(r, back)


def test_sparse_firing_fills_in_invalid_readings(tmp_path: Path, fx: SimpleNamespace) -> None:
    r = fx.make_readings()
    mono = r.take(r.monostatic)
    FMT.write(mono, tmp_path / "r.log")
    back = FMT.read(tmp_path / "r.log")
    n = len(mono.sensors)
    assert len(back) == n * np.unique(mono.t).size
    # every reading that was written is there, the others are NaN (REP 117: invalid)
    key = np.rint(back.t * 1e9).astype(np.int64) * n + back.tx
    orig = np.rint(mono.t * 1e9).astype(np.int64) * n + mono.tx
    hit = np.isin(key, orig)
    assert hit.sum() == len(mono) and np.all(np.isnan(back.path[~hit]))
    assert np.array_equal(back.path[hit], mono.path[np.argsort(orig)], equal_nan=True)
    assert np.array_equal(back.valid.sum(), mono.valid.sum())


def test_reads_a_player_log(tmp_path: Path) -> None:
    (tmp_path / "p.log").write_text(PLAYER_LOG)
    model = TransducerModel(half_beamwidth=math.radians(15), min_range=0.1, max_range=5.0)
    r = read_playerlog(tmp_path / "p.log", transducer=model)
    assert r.sensors.transducer == model
    assert np.allclose(r.sensors.mounts, [[0.2, 0, 0], [0, 0.2, 1.5708]])
    assert r.t.tolist() == [0.05, 0.05, 0.1, 0.1] and r.tx.tolist() == [0, 1, 0, 1]
    assert np.array_equal(r.path, [3.0, np.inf, -np.inf, np.nan], equal_nan=True)
    assert np.allclose(r.pose[0], [0.05, 0.0, 0.1]) and np.allclose(r.pose[2], [0.1, 0, 0.2])
    # sonar device 1 is another sonar; read it on its own (geometry from device 0 is not its)
    with pytest.raises(FormatError, match="no sonar geometry"):
        read_playerlog(tmp_path / "p.log", sonar_index=1)
    assert FMT.read(tmp_path / "p.log").sensors.transducer.name == "polaroid-6500"


@pytest.mark.parametrize(
    ("body", "line", "message"),
    [
        ("0.0 1 2 sonar 00\n", 1, "expected 'time host robot interface"),
        ("x.0 1 2 sonar 00 001 001 1 1.0\n", 1, "time: 'x.0' is not a number"),
        ("0.0 1 2 sonar 0a 001 001 1 1.0\n", 1, "must be integers"),
        ("0.0 1 2 sonar 00 004 001 2 0 0 0\n", 1, "count 2 needs 6 or 12 values, got 3"),
        ("0.0 1 2 sonar 00 004 001 x\n", 1, "expected a count"),
        ("0.0 1 2 sonar 00 004 001 1 0 0 abc\n", 1, "'abc' is not a number"),
        ("0.0 1 2 sonar 00 004 001 1 0 0 nan\n", 1, "finite poses"),
        ("0.0 1 2 sonar 00 004 001 1 0 0 0\n0.0 1 2 sonar 00 001 001 1 -2\n", 2, "negative"),
        ("0.0 1 2 position2d 00 001 001 1 2\n", 1, "expected px py pa"),
        ("0.0 1 2 position2d 00 001 001 1 2 inf\n", 1, "pose must be finite"),
        ("inf 1 2 position2d 00 001 001 1 2 0\n", 1, "time 'inf' is not finite"),
        ("0.0 1 2 sonar 00 004 001 2 0 0 0 1 1 1\n0.0 1 2 position2d 00 001 001 0 0 0\n"
         "0.1 1 2 sonar 00 001 001 1 2.0\n", 3, "1 ranges but the geometry has 2"),
        ("0.0 1 2 sonar 00 001 001 1 2.0\n", None, "no sonar geometry"),
        ("0.0 1 2 sonar 00 004 001 1 0 0 0\n", None, "no position2d"),
        ('## sonarmap transducer: {"half_beamwidth": 3}\n', 1, "transducer"),
    ],
)  # fmt: skip
def test_bad_lines(tmp_path: Path, body: str, line: int | None, message: str) -> None:
    p = tmp_path / "bad.log"
    p.write_text(body)
    with pytest.raises(FormatError, match=message) as info:
        FMT.read(p)
    assert str(info.value).startswith(f"{p}:" + (f"{line}: " if line else " ")), str(info.value)


def test_writer_refuses_what_player_cannot_hold(tmp_path: Path, fx: SimpleNamespace) -> None:
    with pytest.raises(FormatError, match="have tx != rx"):
        FMT.write(fx.make_readings(), tmp_path / "x.log")
    r = _all_firing(2)
    twice = Readings.concatenate([r, r])
    with pytest.raises(FormatError, match="fired twice"):
        FMT.write(twice, tmp_path / "x.log")
    moved = Readings.from_robot(
        sensors=r.sensors, t=r.t, tx=r.tx, rx=r.rx, pose=r.pose + np.arange(len(r))[:, None],
        path=r.path,
    )  # fmt: skip
    with pytest.raises(FormatError, match="different robot poses"):
        FMT.write(moved, tmp_path / "x.log")
    assert list(tmp_path.iterdir()) == []


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzz_damaged_files(data: st.DataObject, fx: SimpleNamespace) -> None:
    with tempfile.TemporaryDirectory() as d:
        FMT.write(_all_firing(3), Path(d) / "good.log")
        good = (Path(d) / "good.log").read_bytes()
        out = fx.check_reader(FMT.read, Path(d) / "bad.log", data.draw(fx.mutations(good)))
        assert isinstance(out, FormatError | Readings)


@settings(max_examples=60, deadline=None)
@given(
    lines=st.lists(
        st.lists(
            st.one_of(
                st.sampled_from(["sonar", "position2d", "00", "001", "004", "002", "nan", "inf"]),
                st.floats().map(repr),
                st.integers(-5, 10**20).map(str),
            ),
            max_size=14,
        ),
        max_size=8,
    )
)
def test_fuzz_wrong_values(lines: list[list[str]], fx: SimpleNamespace) -> None:
    text = "0 1 2 sonar 00 004 001 1 0 0 0\n" + "".join(" ".join(ln) + "\n" for ln in lines)
    with tempfile.TemporaryDirectory() as d:
        out = fx.check_reader(FMT.read, Path(d) / "x.log", text.encode())
        assert isinstance(out, FormatError | Readings)
