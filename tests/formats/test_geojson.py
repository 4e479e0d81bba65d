"""GeoJSON: arcs as densified LineStrings, map points read back, landmarks, truth, bad files."""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sonarmap_formats.geojson import FRAME, GeoJSONFormat

import sonarmap.io as io
from sonarmap.errors import FormatError
from sonarmap.grid import GridSpec
from sonarmap.maps import Map, Provenance

FMT = GeoJSONFormat()


def _kinds(doc: dict) -> dict[str, int]:
    out: dict[str, int] = {}
    for f in doc["features"]:
        out[f["properties"]["kind"]] = out.get(f["properties"]["kind"], 0) + 1
    return out


def test_map_points_and_landmarks_round_trip(tmp_path: Path, fx: SimpleNamespace) -> None:
    m = fx.make_map()
    io.write(m, tmp_path / "m.geojson")
    back = io.read(tmp_path / "m.geojson")
    assert isinstance(back, Map)
    assert fx.same_bits(back.coords, m.points())  # exact: repr floats
    assert back.provenance == m.provenance and back.spec == m.spec
    for f in ("xy", "cov", "hits"):
        assert fx.same_bits(getattr(back.landmarks, f), getattr(m.landmarks, f))
    # a grid map's points are its cell centres
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.5, shape=(2, 2))
    g = Map(provenance=Provenance(method="vt"), grid=[[True, False], [False, True]], spec=spec)
    io.write(g, tmp_path / "g.geo.json")
    back = io.read(tmp_path / "g.geo.json")
    assert back.coords.tolist() == [[0.25, 0.25], [0.75, 0.75]]
    assert np.array_equal(back.to_grid(spec), g.grid)


def test_run_has_arcs_truth_environment_and_trajectory(tmp_path: Path, fx: SimpleNamespace) -> None:
    run = fx.make_run()
    FMT.write(run, tmp_path / "r.geojson")
    doc = json.loads((tmp_path / "r.geojson").read_text())
    assert doc["type"] == "FeatureCollection" and "crs" not in doc
    assert doc["sonarmap"]["frame"] == FRAME and doc["sonarmap"]["units"] == "m"
    arcs = fx.make_arcs()
    assert _kinds(doc) == {"truth": 1, "environment": 1, "arc": len(arcs), "trajectory": 1}
    for f in doc["features"]:
        assert f["properties"]["frame"] == FRAME and f["properties"]["units"] == "m"
    truth = shapely.geometry.shape(doc["features"][0]["geometry"])
    assert truth.equals(run.truth)
    env = shapely.geometry.shape(doc["features"][1]["geometry"])
    polygon = env.geoms[0]
    assert polygon.exterior.is_ccw and not polygon.interiors[0].is_ccw  # RFC 7946 winding


def test_arcs_are_densified_on_the_curve(tmp_path: Path, fx: SimpleNamespace) -> None:
    arcs = fx.make_arcs()
    GeoJSONFormat(max_gap=0.005).write(arcs, tmp_path / "a.geojson")
    doc = json.loads((tmp_path / "a.geojson").read_text())
    assert {f["properties"]["curve"] for f in doc["features"]} == {"circle", "ellipse"}
    for i, f in enumerate(doc["features"]):
        xy = np.array(f["geometry"]["coordinates"])
        assert f["geometry"]["type"] == "LineString" and xy.shape[0] >= 2
        p = f["properties"]
        assert p["path_m"] == arcs.path[i] and p["source"] == arcs.source[i]
        # every vertex lies on the arc: |P - T| + |P - R| = path
        assert np.allclose(arcs.path_residual(xy, i), 0.0, atol=1e-9)
        assert np.max(np.linalg.norm(np.diff(xy, axis=0), axis=1)) <= 0.005 + 1e-12
        phi = arcs.angle_of(xy[[0, -1]], i)
        assert np.allclose(phi, [arcs.phi_lo[i], math.remainder(arcs.phi_hi[i], 2 * math.pi)])


def test_foreign_file_points(tmp_path: Path) -> None:
    (tmp_path / "f.geojson").write_text(
        json.dumps(
            {
                "type": "FeatureCollection",
                "features": [
                    {"type": "Feature", "geometry": {"type": "Point", "coordinates": [1, 2, 3]},
                     "properties": None},
                    {"type": "Feature", "geometry": {"type": "MultiPoint",
                     "coordinates": [[3.5, 4], [5, 6]]}, "properties": {}},
                    {"type": "Feature", "geometry": {"type": "LineString",
                     "coordinates": [[0, 0], [1, 1]]}, "properties": {}},
                    {"type": "Feature", "geometry": None, "properties": {"x": 1}},
                ],
            }
        )
    )  # fmt: skip
    m = FMT.read(tmp_path / "f.geojson")
    assert m.coords.tolist() == [[1, 2], [3.5, 4], [5, 6]] and m.method == "geojson"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", r":1: invalid JSON"),
        ('{"type": "FeatureCollection",\n "features": [}', r":2: invalid JSON"),
        ('{"type": "Feature", "geometry": {"type": "Point", "coordinates": [NaN, 1]}}', "NaN"),
        ('{"type": "Topology"}', "expected a GeoJSON FeatureCollection or Feature, got 'Topology'"),
        ("[1, 2]", "got 'list'"),
        ('{"type": "FeatureCollection", "features": 3}', "features must be a list"),
        ('{"type": "FeatureCollection", "features": [3]}', r"features\[0\]: expected a Feature"),
        ('{"type": "FeatureCollection", "features": []}', "no map points"),
        ('{"type": "Feature", "geometry": {"type": "Point", "coordinates": [1]}}',
         r"features\[0\]\.geometry\.coordinates: position 0"),
        ('{"type": "Feature", "geometry": {"type": "MultiPoint", "coordinates": [[1, "a"]]}}',
         "must be numbers"),
        ('{"type": "Feature", "geometry": {"type": "MultiPoint", "coordinates": 5}}',
         "expected a list"),
        ('{"type": "Feature", "geometry": {"type": "Point", "coordinates": [1e999, 0]}}',
         "must be finite"),
        ('{"type": "Feature", "properties": {"kind": "landmark", "cov_m2": [1]}, '
         '"geometry": {"type": "Point", "coordinates": [0, 0]}}', "cov_m2 must be"),
        ('{"type": "Feature", "properties": {"kind": "landmark"}, '
         '"geometry": {"type": "LineString", "coordinates": [[0, 0], [1, 1]]}}', "must be a Point"),
        ('{"type": "Feature", "properties": {"kind": "map_points", "spec": {"origin_m": [0, 0], '
         '"resolution_m": -1, "shape": [2, 2]}}, "geometry": {"type": "Point", '
         '"coordinates": [0, 0]}}', "properties.spec: GridSpec resolution"),
        ('{"type": "Feature", "properties": {"kind": "map_points", "method": 3}, '
         '"geometry": {"type": "Point", "coordinates": [0, 0]}}', "bad method"),
        ('{"type": "Feature", "properties": 7, "geometry": null}', "properties: expected"),
        ("[" * 100_000, "bad.geojson: "),
    ],
)  # fmt: skip
def test_bad_files_are_format_errors(tmp_path: Path, text: str, message: str) -> None:
    p = tmp_path / "bad.geojson"
    p.write_text(text)
    with pytest.raises(FormatError, match=message) as info:
        FMT.read(p)
    assert str(info.value).startswith(f"{p}:"), str(info.value)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzz_damaged_files(data: st.DataObject, fx: SimpleNamespace) -> None:
    with tempfile.TemporaryDirectory() as d:
        FMT.write(fx.make_map(seed=1), Path(d) / "good.geojson")
        good = (Path(d) / "good.geojson").read_bytes()
        out = fx.check_reader(FMT.read, Path(d) / "bad.geojson", data.draw(fx.mutations(good)))
        assert isinstance(out, FormatError | Map)


json_values = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=False) | st.integers() | st.text(max_size=5),
    lambda kids: (
        st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=5), kids, max_size=4)
    ),
    max_leaves=20,
)


@settings(max_examples=100, deadline=None)
@given(
    geometry=json_values,
    props=json_values,
    gtype=st.sampled_from(["Point", "MultiPoint", "LineString", "Polygon"]),
    kind=st.sampled_from([None, "landmark", "map_points", "arc"]),
)
def test_fuzz_wrong_types(
    geometry: object, props: object, gtype: str, kind: str | None, fx: SimpleNamespace
) -> None:
    if isinstance(props, dict) and kind is not None:
        props["kind"] = kind
    feat = {"type": "Feature", "geometry": {"type": gtype, "coordinates": geometry},
            "properties": props}  # fmt: skip
    text = json.dumps({"type": "FeatureCollection", "features": [feat]})
    with tempfile.TemporaryDirectory() as d:
        out = fx.check_reader(FMT.read, Path(d) / "x.geojson", text.encode())
        assert isinstance(out, FormatError | Map)


def test_write_errors_leave_nothing(tmp_path: Path) -> None:
    m = Map(provenance=Provenance(method="x", params={"f": object()}), coords=[[0, 0]])
    with pytest.raises(FormatError, match=r"params\.f is a object"):
        FMT.write(m, tmp_path / "m.geojson")
    with pytest.raises(FormatError, match="cannot write a str"):
        FMT.write("nope", tmp_path / "m.geojson")
    assert list(tmp_path.iterdir()) == []
