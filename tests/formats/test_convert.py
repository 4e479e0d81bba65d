"""``sonarmap convert`` and conversions between every pair of formats that hold readings or maps."""

from __future__ import annotations

import hashlib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import sonarmap.io as io
from sonarmap.cli import main
from sonarmap.errors import FormatError
from sonarmap.maps import Map
from sonarmap.readings import Readings, SensorArray

# readings formats and the suffix to use; the rosbag ones are float32 for ranges
READINGS = {"native": "r.npz", "tabular": "r.csv", "tsv": "r.tsv", "ros1": "r.bag",
            "ros2": "r.mcap", "playerlog": "r.log"}  # fmt: skip


def _ring_readings() -> Readings:
    """All 16 transducers fire at each of 12 times (what every readings format can hold)."""
    sensors = SensorArray.preset("nomad200-ring16")
    rng = np.random.default_rng(9)
    t = np.repeat(np.arange(12) * 0.25, 16)
    k = np.tile(np.arange(16), 12)
    pose = np.repeat(np.column_stack([np.linspace(0, 1, 12), np.zeros(12), np.zeros(12)]), 16, 0)
    path = rng.uniform(0.4, 8.0, t.size)
    path[::9], path[4::10], path[6::17] = np.inf, -np.inf, np.nan
    return Readings.from_robot(sensors=sensors, t=t, tx=k, rx=k, pose=pose, path=path)


def _close(a: Readings, b: Readings, *, float32: bool) -> None:
    assert a.sensors == b.sensors
    for f in ("t", "tx", "rx", "pose", "tx_pose", "rx_pose"):
        assert np.allclose(getattr(a, f), getattr(b, f), rtol=0, atol=1e-9), f
    if float32:
        assert np.allclose(a.path, b.path, rtol=2.0**-22, atol=0, equal_nan=True)
    else:
        assert np.array_equal(a.path, b.path, equal_nan=True)
    assert np.array_equal(a.valid, b.valid)


@pytest.mark.parametrize("src", sorted(READINGS))
@pytest.mark.parametrize("dst", sorted(READINGS))
def test_every_pair_of_readings_formats(tmp_path: Path, src: str, dst: str) -> None:
    r = _ring_readings()
    a, b = tmp_path / f"a_{READINGS[src]}", tmp_path / f"b_{READINGS[dst]}"
    io.write(r, a)
    assert main(["convert", str(a), str(b)]) == 0
    back = io.read(b)
    _close(r, back, float32="ros" in src or "ros" in dst)


def test_maps_between_native_geojson_and_rosmap(tmp_path: Path, fx: SimpleNamespace) -> None:
    m = fx.make_map(landmarks=True)
    io.write(m, tmp_path / "m.map.npz")
    assert main(["convert", str(tmp_path / "m.map.npz"), str(tmp_path / "m.geojson")]) == 0
    assert main(["convert", str(tmp_path / "m.geojson"), str(tmp_path / "g.map.npz")]) == 0
    g = io.read(tmp_path / "g.map.npz")
    assert isinstance(g, Map) and fx.same_bits(g.coords, m.points())
    assert fx.same_bits(g.landmarks.cov, m.landmarks.cov)
    assert main(["convert", str(tmp_path / "m.map.npz"), str(tmp_path / "m.yaml")]) == 0
    assert main(["convert", str(tmp_path / "m.yaml"), str(tmp_path / "r.map.npz")]) == 0
    assert np.array_equal(io.read(tmp_path / "r.map.npz").grid, m.grid)


def test_run_to_geojson_and_named_formats(
    tmp_path: Path, fx: SimpleNamespace, capsys: pytest.CaptureFixture[str]
) -> None:
    io.write(fx.make_run(), tmp_path / "x.run.npz")
    assert main(["convert", str(tmp_path / "x.run.npz"), str(tmp_path / "x.geo.json")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"{tmp_path / 'x.run.npz'} -> {tmp_path / 'x.geo.json'} (geojson): 240 readings of run"
    ]
    # --to and --from override the suffixes
    assert (
        main(["convert", str(tmp_path / "x.run.npz"), str(tmp_path / "x.txt"), "--to", "tabular"])
        == 0
    )
    back = io.read(tmp_path / "x.txt", format="tabular")
    assert len(back) == 240
    assert (
        main(["convert", str(tmp_path / "x.txt"), str(tmp_path / "y.npz"), "--from", "tabular"])
        == 0
    )


def _digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("bad.csv", b"t_s,tx\n1,2\n", "bad.csv:1: missing column"),
        ("bad.npz", b"PK\x03\x04 not really", "bad.npz: "),
        ("bad.bag", b"#ROSBAG V2.0\n\x00\x01", "bad.bag: "),
        ("bad.log", b"0 1 2 sonar 00 004 001 2 0 0 0\n", "bad.log:1: sonar geometry"),
        ("bad.yaml", b"image: [\n", "bad.yaml:1: image"),
        ("bad.geojson", b"{", "bad.geojson:1: invalid JSON"),
    ],
)
def test_bad_input_is_one_line_and_exit_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, content: bytes, message: str
) -> None:
    src = tmp_path / name
    src.write_bytes(content)
    before = _digest(src)
    (tmp_path / "out.npz").write_bytes(b"old output")
    assert main(["convert", str(src), str(tmp_path / "out.npz")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("sonarmap: error: ") and message in err, err
    assert "Traceback" not in err
    assert _digest(src) == before  # the input is never touched
    assert (tmp_path / "out.npz").read_bytes() == b"old output"  # nor an existing output
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([name, "out.npz"])


def test_failure_while_writing_leaves_no_partial_output(
    tmp_path: Path, fx: SimpleNamespace, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    io.write(fx.make_readings(), tmp_path / "in.npz")

    def explode(*args: object, **kwargs: object) -> None:
        fh = args[0]
        fh.write(b"half a file")  # type: ignore[attr-defined]
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(np, "savez", explode)
    assert main(["convert", str(tmp_path / "in.npz"), str(tmp_path / "out.npz")]) == 1
    err = capsys.readouterr().err
    out = tmp_path / "out.npz"
    assert err == f"sonarmap: error: {out}: conversion failed: RuntimeError: disk on fire\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.npz"]


def test_usage_errors_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["convert", str(tmp_path / "only-one.csv")])
    assert info.value.code == 2
    (tmp_path / "a.csv").write_text("x")
    assert main(["convert", str(tmp_path / "a.csv"), str(tmp_path / "b.csv"), "--to", "nope"]) == 2
    assert "no format named 'nope'" in capsys.readouterr().err


def test_cannot_convert_to_a_format_that_cannot_hold_it(
    tmp_path: Path, fx: SimpleNamespace
) -> None:
    io.write(fx.make_map(), tmp_path / "m.npz")
    with pytest.raises(FormatError, match="cannot hold a map"):
        io.convert(tmp_path / "m.npz", tmp_path / "m.csv")
    assert not (tmp_path / "m.csv").exists()
