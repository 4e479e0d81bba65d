"""`sonarmap replay`: the growing map as OccupancyGrid messages, read back with rosbags."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from sonarmap_formats.replay import ReplayFormat, grid_values
from sonarmap_formats.rosbag import read_bag

import sonarmap as sm
from sonarmap.cli import main
from sonarmap.compare import context_for
from sonarmap.io import write


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    run = sm.simulate("corner-90")
    path = tmp_path_factory.mktemp("replay") / "corner.run.npz"
    write(run, path)
    return run, path


def _grids(path: Path):
    """(stamp ns, values (rows, cols), resolution, origin) of every /map message."""
    store = get_typestore(Stores.ROS2_HUMBLE) if path.suffix != ".bag" else None
    out = []
    with AnyReader([path], default_typestore=store) as reader:
        conns = [c for c in reader.connections if c.topic == "/map"]
        assert conns and conns[0].msgtype == "nav_msgs/msg/OccupancyGrid"
        for conn, stamp, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            info = msg.info
            values = np.asarray(msg.data, dtype=np.int8).reshape(info.height, info.width)
            st = msg.header.stamp
            assert stamp == st.sec * 1_000_000_000 + st.nanosec
            out.append((stamp, values, info.resolution,
                        (info.origin.position.x, info.origin.position.y)))  # fmt: skip
    return out


@pytest.mark.parametrize(("method", "suffix", "every"), [("vt", ".mcap", 1.5), ("bu", ".bag", 2.0),
                                                        ("dm", ".db3", 4.0)])  # fmt: skip
def test_replay_writes_the_map_at_the_period_and_ends_at_the_batch_map(
    run_file, tmp_path, capsys, method, suffix, every
):
    run, path = run_file
    out = tmp_path / f"out{suffix}"
    assert (
        main(["replay", str(path), "--method", method, "--every", str(every), "-o", str(out)]) == 0
    )
    assert "maps every" in capsys.readouterr().err
    grids = _grids(out)
    stamps = np.array([g[0] for g in grids])
    t0 = round(float(run.readings.t.min()) * 1e9)
    assert np.all(np.abs(stamps - (t0 + np.arange(len(stamps)) * round(every * 1e9))) <= 1)
    assert stamps[-1] >= round(float(run.readings.t.max()) * 1e9)
    assert len(grids) == 1 + int(np.ceil((run.readings.t.max() - run.readings.t.min()) / every))
    # the last map is the batch map, cell for cell
    mth = sm.load_registries().methods[method]
    batch = sm.build_map(mth, sm.arcs_from_readings(run.readings), context=context_for(run),
                         **run.methods.get(method, {}))  # fmt: skip
    _, last, res, origin = grids[-1]
    assert last.shape == run.grid.shape and res == pytest.approx(run.grid.resolution)
    assert origin == pytest.approx(run.grid.origin)
    assert np.array_equal(last, grid_values(batch))
    if method == "bu":  # probabilities, 0 to 100
        assert np.array_equal(last, np.rint(batch.layers["occupancy"] * 100).astype(np.int8))
        assert last.min() < 50 < last.max()
    else:  # trinary: occupied or unknown (votes say nothing about free space)
        assert set(np.unique(last)) <= {-1, 100} and np.array_equal(last == 100, batch.grid)
    # the maps grow
    assert (grids[0][1] == 100).sum() <= (grids[len(grids) // 2][1] == 100).sum()
    # the readings and poses are there too, as the rosbag format writes them
    back = read_bag(out)
    assert len(back) == len(run.readings)


def test_replay_of_a_bag_maps_its_readings(run_file, tmp_path):
    run, _ = run_file
    bag = tmp_path / "in.mcap"
    write(run.readings, bag)
    out = tmp_path / "out.mcap"
    assert main(["replay", str(bag), "--method", "pm", "--every", "5", "-o", str(out)]) == 0
    grids = _grids(out)
    readings = read_bag(bag)
    spec = sm.Run.from_readings(readings, bounds="path").grid  # the CLI's grid for recorded data
    batch = sm.build_map(sm.load_registries().methods["pm"], sm.arcs_from_readings(readings),
                         context=sm.MethodContext(spec=spec))  # fmt: skip
    assert np.array_equal(grids[-1][1] == 100, batch.grid)


def test_replay_of_a_vector_method_rasterizes_on_the_run_grid(run_file, tmp_path):
    run, path = run_file
    out = tmp_path / "tbf.mcap"
    assert main(["replay", str(path), "--method", "tbf", "--every", "3", "-o", str(out)]) == 0
    assert _grids(out)[-1][1].shape == run.grid.shape


@pytest.mark.parametrize(
    ("args", "code", "message"),
    [
        (["--every", "0"], 2, "--every must be a positive number"),
        (["--every", "nan"], 2, "--every must be a positive number"),
        (["--method", "nope"], 2, "no method named 'nope'"),
        (["--encoding", "probability", "--method", "vt"], 1, "gives no occupancy probabilities"),
    ],
)
def test_replay_errors_are_one_line_and_leave_no_output(
    run_file, tmp_path, capsys, args, code, message
):
    _, path = run_file
    out = tmp_path / "out.mcap"
    argv = ["replay", str(path), "-o", str(out), *args]
    if "--method" not in args:
        argv += ["--method", "vt"]
    assert main(argv) == code
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_replay_refuses_other_suffixes_before_mapping(run_file, tmp_path, capsys):
    _, path = run_file
    assert main(["replay", str(path), "--method", "vt", "-o", str(tmp_path / "x.npz")]) == 1
    assert "replay writes .bag, .db3 or .mcap" in capsys.readouterr().err


def test_the_replay_format_is_never_picked_by_suffix():
    reg = sm.load_registries().formats
    assert isinstance(reg["rosbag-replay"], ReplayFormat)
    assert [f.name for f in reg.for_suffix(".mcap", mode="write")] == ["rosbag"]
