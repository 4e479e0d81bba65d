"""The tabular (CSV/TSV) format: exact round trips, lean foreign files, bad lines."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sonarmap_formats.tabular import COLUMNS, TabularFormat

import sonarmap.io as io
from sonarmap.errors import FormatError
from sonarmap.readings import Readings, SensorArray

FMT = TabularFormat()
HEADER = "t_s,tx,x_m,y_m,theta_rad,path_m,tx_x_m,tx_y_m,tx_heading_rad\n"


@pytest.mark.parametrize("name", ["r.csv", "r.tsv", "R.CSV"])
def test_round_trip_is_exact(tmp_path: Path, fx: SimpleNamespace, name: str) -> None:
    readings = fx.make_readings()
    assert readings.status_counts()["no_echo"] > 0 and readings.status_counts()["invalid"] > 0
    io.write(readings, tmp_path / name)
    fx.assert_same_readings(readings, io.read(tmp_path / name))


def test_a_run_writes_its_readings(tmp_path: Path, fx: SimpleNamespace) -> None:
    run = fx.make_run()
    io.write(run, tmp_path / "r.csv")
    fx.assert_same_readings(run.readings, io.read(tmp_path / "r.csv"))


def test_header_names_the_units(tmp_path: Path, fx: SimpleNamespace) -> None:
    FMT.write(fx.make_readings(5), tmp_path / "r.csv")
    lines = (tmp_path / "r.csv").read_text().splitlines()
    assert lines[0] == "# sonarmap-tabular 1"
    assert lines[1].startswith("# sensors: {")
    assert lines[2].split(",") == [c for c, _, _ in COLUMNS]
    assert all(
        c in ("tx", "rx") or c.rsplit("_", 1)[1] in ("s", "m", "rad") for c in lines[2].split(",")
    )
    assert len(lines) == 3 + 5


finite = st.floats(-1e9, 1e9, allow_nan=False)
position = st.floats(-9e6, 9e6, allow_nan=False)  # within Readings' +/-1e7 m (sensor offsets)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    rows=st.lists(
        st.tuples(
            finite, position, position, finite,
            st.one_of(st.floats(0, 2e7), st.sampled_from([math.inf, -math.inf, math.nan])),
            st.one_of(finite, st.just(math.nan)),
        ),
        max_size=25,
    ),
)  # fmt: skip
def test_any_readings_round_trip(rows: list[tuple[float, ...]], fx: SimpleNamespace) -> None:
    sensors = SensorArray.preset("nomad200-ring16")
    n = len(rows)
    a = np.asarray(rows, dtype=np.float64).reshape(n, 6)
    k = np.arange(n) % 16
    r = Readings.from_robot(
        sensors=sensors, t=a[:, 0], tx=k, rx=k[::-1], pose=a[:, 1:4], path=a[:, 4], doi=a[:, 5]
    )
    with tempfile.TemporaryDirectory() as d:
        FMT.write(r, Path(d) / "r.csv")
        fx.assert_same_readings(r, FMT.read(Path(d) / "r.csv"))


def test_lean_foreign_file_with_degrees_and_ranges(tmp_path: Path) -> None:
    (tmp_path / "lean.csv").write_text(
        "# exported from a robot\n"
        "t_s,tx,x_m,y_m,theta_deg,range_m,tx_x_m,tx_y_m,tx_heading_deg\n"
        "0.0,0,1.0,2.0,90,1.5,1.0,2.2,90\n"
        "\n"
        "0.1,1,1.0,2.0,90,inf,0.9,2.2,100\n"
        "0.2,0,1.0,2.1,90,nan,1.0,2.3,90\n"
    )
    r = FMT.read(tmp_path / "lean.csv")
    assert len(r) == 3 and np.array_equal(r.rx, r.tx)
    assert np.array_equal(r.path, [3.0, np.inf, np.nan], equal_nan=True)
    assert np.allclose(r.pose[:, 2], math.pi / 2)
    assert np.all(np.isnan(r.doi))
    # the mounts were recovered from the transducer poses (robot frame: x forward)
    assert np.allclose(r.sensors.mounts, [[0.2, 0.0, 0.0], [0.2, 0.1, math.radians(10)]])


def test_sensor_line_without_transducer_poses(tmp_path: Path) -> None:
    (tmp_path / "s.csv").write_text(
        '# sensors: {"mounts": [[0.1, 0.0, 0.0], [0.0, 0.1, 1.5707963267948966]]}\n'
        "t_s,tx,rx,x_m,y_m,theta_rad,path_m\n0,0,1,0,0,0,2.0\n"
    )
    r = FMT.read(tmp_path / "s.csv")
    assert r.sensors.transducer.name == "polaroid-6500"
    assert np.allclose(r.tx_pose[0], [0.1, 0.0, 0.0]) and np.allclose(r.rx_pose[0, :2], [0.0, 0.1])


@pytest.mark.parametrize(
    ("text", "line", "message"),
    [
        ("", 1, "no header row"),
        ("# only a comment\n", 1, "no header row"),
        ("t_s,tx,bogus\n", 1, "unknown column 'bogus'"),
        ("t_s,tx,x_m\n", 1, "missing column"),
        ("t_s,tx,x_m,y_m,theta_rad,path_m,tx_x_m\n", 1, "give all of tx_x_m"),
        ("t_s,t_s,tx,x_m,y_m,theta_rad,path_m\n", 1, "given twice"),
        ("t_s,tx,x_m,y_m,theta_rad,path_m\n0,0,0,0,0,1\n", 1, "cannot place the transducers"),
        (HEADER + "0,0,0,0,0,1,0,0,0\n0,0,0,0,0,1,0,0\n", 3, "expected 9 columns, got 8"),
        (HEADER + "0,0,0,0,0,1,0,0,0\n0,0,0,zero,0,1,0,0,0\n", 3, "column y_m: 'zero'"),
        (HEADER + "0,0,0,0,nan,1,0,0,0\n", 2, "theta_rad must be finite"),
        (HEADER + "0,0,0,0,0,1,0,0,0\n# c\n\n0,0,1e400,0,0,1,0,0,0\n", 5, "x_m must be finite"),
        (HEADER + "0,0,0,0,0,-2,0,0,0\n", 2, "must be >= 0"),
        (HEADER + "0,1.5,0,0,0,1,0,0,0\n", 2, "transducer indices"),
        (HEADER + "0,-1,0,0,0,1,0,0,0\n", 2, "transducer indices"),
        ("# sensors: [1]\n" + HEADER, 1, "expected a JSON object"),
        ("# sensors: {oops\n" + HEADER, 1, "invalid JSON"),
        ('# sensors: {"mounts": [[0, 0, 0]]}\n' + HEADER + "0,3,0,0,0,1,0,0,0\n", 3,
         "has 1 transducers"),
        ('# sensors: {"mounts": "x"}\n' + HEADER, 1, "sensors"),
        ("# sonarmap-tabular 7\n" + HEADER, 1, "version 7"),
    ],
)  # fmt: skip
def test_bad_input_names_the_line(tmp_path: Path, text: str, line: int, message: str) -> None:
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(FormatError, match=message) as info:
        FMT.read(p)
    assert str(info.value).startswith(f"{p}:{line}: "), str(info.value)


def test_non_utf8_names_the_line(tmp_path: Path) -> None:
    p = tmp_path / "bad.csv"
    p.write_bytes(HEADER.encode() + b"0,0,0,0,0,1,0,0,0\n0,0,\xff\xfe,0,0,1,0,0,0\n")
    with pytest.raises(FormatError, match=rf"^{p}:3: not UTF-8"):
        FMT.read(p)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzz_damaged_files(data: st.DataObject, fx: SimpleNamespace) -> None:
    with tempfile.TemporaryDirectory() as d:
        FMT.write(fx.make_readings(8), Path(d) / "good.csv")
        good = (Path(d) / "good.csv").read_bytes()
        out = fx.check_reader(FMT.read, Path(d) / "bad.csv", data.draw(fx.mutations(good)))
        assert isinstance(out, FormatError | Readings)


@settings(max_examples=60, deadline=None)
@given(
    cells=st.lists(
        st.one_of(
            st.floats(allow_nan=True, allow_infinity=True).map(repr),
            st.integers(-(10**30), 10**30).map(str),
            st.text(alphabet=',.-+eE0123456789naif "#', max_size=8),
        ),
        min_size=0,
        max_size=30,
    )
)
def test_fuzz_wrong_values(cells: list[str], fx: SimpleNamespace) -> None:
    rows = [cells[i : i + 9] for i in range(0, len(cells), 9)]
    body = "".join(",".join(r) + "\n" for r in rows)
    with tempfile.TemporaryDirectory() as d:
        out = fx.check_reader(FMT.read, Path(d) / "x.csv", (HEADER + body).encode())
        assert isinstance(out, FormatError | Readings)


def test_failed_write_keeps_the_old_file(tmp_path: Path, fx: SimpleNamespace) -> None:
    FMT.write(fx.make_readings(5), tmp_path / "r.csv")
    before = (tmp_path / "r.csv").read_bytes()
    with pytest.raises(FormatError, match="holds readings"):
        FMT.write(fx.make_map(), tmp_path / "r.csv")
    with pytest.raises(FormatError, match="cannot hold a map"):
        io.write(fx.make_map(), tmp_path / "r.csv")
    assert (tmp_path / "r.csv").read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["r.csv"]
