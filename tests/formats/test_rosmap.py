"""ROS map_server files: trinary round trips (a BU map), Nav2 loading semantics, bad files."""

from __future__ import annotations

import tempfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sonarmap_formats.rosmap import FREE, OCCUPIED, UNKNOWN, RosMapFormat, occupancy_values

import sonarmap.io as io
from sonarmap.arcs import arcs_from_readings
from sonarmap.errors import FormatError
from sonarmap.grid import GridSpec
from sonarmap.maps import Map, Provenance
from sonarmap.methods import MethodContext, build_map
from sonarmap.registry import load_registries

FMT = RosMapFormat()
YAML = (
    "image: {image}\nresolution: 0.5\norigin: [1.0, -2.0, 0.0]\nnegate: {negate}\n"
    "occupied_thresh: 0.65\nfree_thresh: {free}\nmode: {mode}\n"
)


def _pgm(pixels: np.ndarray, maxval: int = 255) -> bytes:
    h, w = pixels.shape
    dtype = np.uint8 if maxval < 256 else np.dtype(">u2")
    return f"P5\n# test\n{w} {h}\n{maxval}\n".encode() + pixels.astype(dtype).tobytes()


def test_bu_map_reloads_to_the_same_trinary_grid(tmp_path: Path, fx: SimpleNamespace) -> None:
    run = fx.make_run(600)
    bu = load_registries().methods["bu"]
    spec = GridSpec(origin=(-1.5, -0.5), resolution=0.02, shape=(120, 150))
    m = build_map(
        bu,
        arcs_from_readings(run.readings),
        context=MethodContext(spec=spec, readings=run.readings),
    )
    cells = occupancy_values(m)
    counts = {v: int(np.sum(cells == v)) for v in (OCCUPIED, FREE, UNKNOWN)}
    assert all(c > 0 for c in counts.values()), counts  # all three kinds of cell present
    io.write(m, tmp_path / "bu.yaml")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bu.pgm", "bu.yaml"]
    back = io.read(tmp_path / "bu.yaml")
    assert isinstance(back, Map) and back.spec == spec
    assert np.array_equal(occupancy_values(back), cells)
    assert np.array_equal(back.grid, m.grid)
    # and writing the reloaded map again gives the very same files
    io.write(back, tmp_path / "again.yaml")
    assert (tmp_path / "again.pgm").read_bytes() == (tmp_path / "bu.pgm").read_bytes()


def test_written_files_follow_map_saver(tmp_path: Path) -> None:
    spec = GridSpec(origin=(0.25, -1.0), resolution=0.1, shape=(2, 3))
    p = np.array([[0.1, 0.5, 0.9], [0.5, 0.2, 1.0]])
    m = Map(provenance=Provenance(method="bu"), grid=p > 0.95, spec=spec, layers={"occupancy": p})
    FMT.write(m, tmp_path / "m.yaml")
    yaml = (tmp_path / "m.yaml").read_text()
    for line in ("image: m.pgm", "mode: trinary", "resolution: 0.1", "origin: [0.25, -1.0, 0.0]",
                 "negate: 0", "occupied_thresh: 0.65", "free_thresh: 0.196"):  # fmt: skip
        assert line in yaml.splitlines()
    data = (tmp_path / "m.pgm").read_bytes()
    assert data.startswith(b"P5\n")
    pixels = np.frombuffer(data[-6:], dtype=np.uint8).reshape(2, 3)
    # top image row is the highest grid row (y up); 0.9 is not occupied (grid says so)
    assert pixels.tolist() == [[205, 254, 0], [254, 205, 205]]


def test_vector_map_and_map_without_occupancy(tmp_path: Path) -> None:
    spec = GridSpec(origin=(0.0, 0.0), resolution=1.0, shape=(2, 2))
    m = Map(provenance=Provenance(method="pm"), coords=[[1.5, 0.5]], spec=spec)
    FMT.write(m, tmp_path / "v.yaml")
    cells = occupancy_values(FMT.read(tmp_path / "v.yaml"))
    assert cells.tolist() == [[UNKNOWN, OCCUPIED], [UNKNOWN, UNKNOWN]]
    with pytest.raises(FormatError, match="rasterize it"):
        FMT.write(Map(provenance=Provenance(method="pm"), coords=[[0, 0]]), tmp_path / "x.yaml")
    assert not (tmp_path / "x.yaml").exists() and not (tmp_path / "x.pgm").exists()


@pytest.mark.parametrize(
    ("mode", "negate", "free", "expected"),
    [
        # pixels: 0 (black), 205 (map_saver grey), 254, 100
        ("trinary", 0, 0.196, [OCCUPIED, UNKNOWN, FREE, UNKNOWN]),
        ("trinary", 0, 0.25, [OCCUPIED, FREE, FREE, UNKNOWN]),  # Nav2's default turns grey free
        ("trinary", 1, 0.196, [FREE, OCCUPIED, OCCUPIED, UNKNOWN]),  # negate: occ = shade
        # scale: rint((occ - free) / (occ_th - free) * 100) between the thresholds
        ("scale", 0, 0.196, [OCCUPIED, 0, FREE, 91]),
        ("raw", 0, 0.196, [0, UNKNOWN, UNKNOWN, 100]),
    ],
)
def test_loading_follows_nav2(
    tmp_path: Path, mode: str, negate: int, free: float, expected: list[int]
) -> None:
    (tmp_path / "img.pgm").write_bytes(_pgm(np.array([[0, 205, 254, 100]])))
    (tmp_path / "m.yaml").write_text(
        YAML.format(image="img.pgm", negate=negate, free=free, mode=mode)
    )
    m = FMT.read(tmp_path / "m.yaml")
    assert m.spec == GridSpec(origin=(1.0, -2.0), resolution=0.5, shape=(1, 4))
    got = np.where(m.layers["occupancy"] == 0.5, -1, np.rint(m.layers["occupancy"] * 100))
    assert got[0].tolist() == expected
    assert m.grid[0].tolist() == [v == OCCUPIED for v in expected]


def test_plain_and_16_bit_pgm(tmp_path: Path) -> None:
    (tmp_path / "a.pgm").write_text("P2\n# plain\n2 2\n15\n0 15\n15 0\n")
    (tmp_path / "a.yaml").write_text(
        YAML.format(image="a.pgm", negate=0, free=0.196, mode="trinary")
    )
    assert FMT.read(tmp_path / "a.yaml").grid.tolist() == [[False, True], [True, False]]
    (tmp_path / "b.pgm").write_bytes(_pgm(np.array([[0, 65535]]), maxval=65535))
    (tmp_path / "b.yaml").write_text(
        YAML.format(image="b.pgm", negate=0, free=0.196, mode="trinary")
    )
    assert occupancy_values(FMT.read(tmp_path / "b.yaml")).tolist() == [[OCCUPIED, FREE]]


GOOD_PGM = _pgm(np.array([[0, 205], [254, 0]]))


@pytest.mark.parametrize(
    ("yaml", "pgm", "line", "message"),
    [
        ("resolution: 0.5\n", GOOD_PGM, 1, "image: expected a file name"),
        ("image: m.pgm\norigin: [0, 0, 0]\n", GOOD_PGM, None, "missing key 'resolution'"),
        ("image: m.pgm\nresolution: -1\n", GOOD_PGM, 2, "resolution must be positive"),
        ("image: m.pgm\nresolution: abc\n", GOOD_PGM, 2, "expected a finite number"),
        ("image: m.pgm\nresolution: 1\norigin: [0, 0]\n", GOOD_PGM, 3, r"expected \[x, y, yaw\]"),
        ("image: m.pgm\nresolution: 1\norigin: [0, 0, 0.5]\n", GOOD_PGM, 3, "rotated maps"),
        ("image: m.pgm\nresolution: 1\norigin: [0, 0, 0\n", GOOD_PGM, 3, "unterminated list"),
        ("image: m.pgm\nimage: n.pgm\n", GOOD_PGM, 2, "given twice"),
        ("just text\n", GOOD_PGM, 1, "expected 'key: value'"),
        ("image: m.png\nresolution: 1\norigin: [0,0,0]\nfree_thresh: 0.2\noccupied_thresh: 0.6\n",
         GOOD_PGM, 1, "only PGM"),
        ("image: gone.pgm\nresolution: 1\norigin: [0,0,0]\nfree_thresh: 0.2\n"
         "occupied_thresh: 0.6\n",
         GOOD_PGM, 1, "not found"),
        ("image: m.pgm\nresolution: 1\norigin: [0,0,0]\nfree_thresh: 0.2\noccupied_thresh: 0.6\n"
         "mode: fancy\n", GOOD_PGM, 6, "mode 'fancy'"),
        ("image: m.pgm\nresolution: 1\norigin: [0,0,0]\nfree_thresh: 0.2\noccupied_thresh: 0.6\n"
         "negate: 2\n", GOOD_PGM, 6, "negate"),
    ],
)  # fmt: skip
def test_bad_yaml_names_the_line(
    tmp_path: Path, yaml: str, pgm: bytes, line: int | None, message: str
) -> None:
    (tmp_path / "m.pgm").write_bytes(pgm)
    (tmp_path / "m.yaml").write_text(yaml)
    with pytest.raises(FormatError, match=message) as info:
        FMT.read(tmp_path / "m.yaml")
    where = f"{tmp_path / 'm.yaml'}:" + (f"{line}: " if line else " ")
    assert str(info.value).startswith(where), str(info.value)


@pytest.mark.parametrize(
    ("pgm", "where", "message"),
    [
        (b"P6\n1 1\n255\n\x00", ":1: ", "not a PGM image"),
        (b"P5\n# c\n2 x\n255\n", ":3: ", "PGM height"),
        (b"P5\n2 2\n255\n\x00", ": ", "truncated: 2 x 2 pixels need 4 bytes, the file has 1"),
        (b"P5\n0 2\n255\n", ":3: ", "is empty"),
        (b"P5\n1 1\n70000\n\x00\x00", ":3: ", "maxval 70000"),
        (b"P2\n2 1\n10\n3 11\n", ": ", "above maxval"),
        (b"P2\n2 1\n10\n3\n", ": ", "need 2 values"),
        (b"P5\n99999999 99999999\n255\n\x00", ": ", "truncated"),
    ],
)
def test_bad_pgm(tmp_path: Path, pgm: bytes, where: str, message: str) -> None:
    (tmp_path / "m.pgm").write_bytes(pgm)
    (tmp_path / "m.yaml").write_text(YAML.format(image="m.pgm", negate=0, free=0.196, mode="raw"))
    with pytest.raises(FormatError, match=message) as info:
        FMT.read(tmp_path / "m.yaml")
    assert str(info.value).startswith(f"{tmp_path / 'm.pgm'}{where}"), str(info.value)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), damage_image=st.booleans())
def test_fuzz_damaged_files(data: st.DataObject, damage_image: bool, fx: SimpleNamespace) -> None:
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(5, 7))
    p = np.random.default_rng(0).random(spec.shape)
    m = Map(provenance=Provenance(method="bu"), grid=p > 0.8, spec=spec, layers={"occupancy": p})
    with tempfile.TemporaryDirectory() as d:
        FMT.write(m, Path(d) / "m.yaml")
        target = Path(d) / ("m.pgm" if damage_image else "m.yaml")
        damaged = data.draw(fx.mutations(target.read_bytes()))
        if damage_image:
            target.write_bytes(damaged)
            try:
                out = FMT.read(Path(d) / "m.yaml")
            except FormatError as exc:
                assert str(exc).startswith((f"{target}", f"{Path(d) / 'm.yaml'}")), str(exc)
                out = exc
        else:
            out = fx.check_reader(FMT.read, target, damaged)
        assert isinstance(out, FormatError | Map)


def test_failed_write_keeps_old_files(tmp_path: Path, fx: SimpleNamespace) -> None:
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(3, 3))
    FMT.write(
        Map(provenance=Provenance(method="vt"), grid=np.eye(3), spec=spec), tmp_path / "m.yaml"
    )
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    with pytest.raises(FormatError, match="hold maps"):
        FMT.write(fx.make_readings(3), tmp_path / "m.yaml")
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
