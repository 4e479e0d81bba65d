"""native: sonarmap's own lossless, versioned file format (``.npz`` with a JSON header).

One file holds one object: a :class:`~sonarmap.Run`, :class:`~sonarmap.Readings`,
:class:`~sonarmap.ArcSet` or :class:`~sonarmap.Map`. The file is an ordinary
NumPy ``.npz`` archive (open it with ``numpy.load(path)``):

- member ``header``: UTF-8 JSON as a ``uint8`` array, e.g.
  ``{"format": "sonarmap-native", "version": 1, "kind": "run", ...}`` with every
  scalar (names, transducer model, grid spec, arc statistics, provenance,
  per-method parameters, meta data). Non-finite floats are written as
  ``{"$float": "inf"}`` so the header is standard JSON.
- one ``.npy`` member per array, named ``<part>/<field>`` (``readings/t``,
  ``readings/pose``, ``arcs/phi_lo``, ``map/grid``, ``map/layers/votes``...),
  stored with their dtype, so a round trip is bit-exact.
- geometry (a run's ``truth`` and ``environment``) as WKB bytes in ``uint8``
  members ``run/truth_wkb`` and ``run/environment_wkb`` (WKB keeps every float64
  coordinate exactly; WKT would not).

Reading never unpickles anything (``allow_pickle=False``). A file written by a
newer version of the format than this reader knows is refused with a message
saying so. Registered as ``native = "sonarmap_formats.native"``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from sonarmap._version import __version__
from sonarmap.arcs import ArcSet, ArcStats
from sonarmap.doi import Rays
from sonarmap.errors import FormatError
from sonarmap.grid import GridSpec
from sonarmap.hookspecs import hookimpl
from sonarmap.io import atomic_output
from sonarmap.maps import Landmarks, Map, Provenance
from sonarmap.readings import Readings, SensorArray, TransducerModel
from sonarmap.run import Run
from sonarmap_formats._common import from_json, kind_to_write, reading, to_json

__all__ = ["FORMAT_ID", "VERSION", "NativeFormat"]

#: Identifies a sonarmap native file (the header's ``format`` value).
FORMAT_ID = "sonarmap-native"
#: The newest version of the native format this module reads and the one it writes.
VERSION = 1

_READINGS_FIELDS = ("t", "tx", "rx", "pose", "tx_pose", "rx_pose", "path", "doi")
_INT_FIELDS = frozenset({"tx", "rx", "kind", "source", "hits"})
_ARC_FIELDS = (
    "kind", "tx_xy", "rx_xy", "path", "phi_lo", "phi_hi",
    "tx_heading", "rx_heading", "tx", "rx", "source",
)  # fmt: skip


# ============================================================================ writing
class _Writer:
    """Collects the arrays of one file; parts return their header entries."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.arrays: dict[str, NDArray[Any]] = {}

    def put(self, key: str, value: Any) -> None:
        a = np.asarray(value)
        if a.dtype.kind not in "biuf":
            raise FormatError(
                f"{self.path}: cannot store {key!r}: dtype {a.dtype} is not bool, integer or float"
            )
        self.arrays[key] = a

    def geometry(self, key: str, geom: Any) -> bool:
        if geom is None:
            return False
        self.arrays[key] = np.frombuffer(shapely.to_wkb(geom), dtype=np.uint8)
        return True

    def readings(self, r: Readings, prefix: str) -> dict[str, Any]:
        for f in _READINGS_FIELDS:
            self.put(f"{prefix}/{f}", getattr(r, f))
        self.put(f"{prefix}/mounts", r.sensors.mounts)
        return {
            "rows": len(r),
            "sensors": {
                "name": r.sensors.name,
                "transducer": dataclasses.asdict(r.sensors.transducer),
            },
        }

    def arcs(self, a: ArcSet, prefix: str) -> dict[str, Any]:
        for f in _ARC_FIELDS:
            self.put(f"{prefix}/{f}", getattr(a, f))
        return {"rows": len(a), "stats": dataclasses.asdict(a.stats)}

    def map(self, m: Map, prefix: str) -> dict[str, Any]:
        head: dict[str, Any] = {
            "provenance": {
                "method": m.provenance.method,
                "params": dict(m.provenance.params),
                "version": m.provenance.version,
            },
            "spec": _spec_json(m.spec) if m.spec is not None else None,
            "coords": m.coords is not None,
            "grid": m.grid is not None,
            "layers": list(m.layers),
            "landmarks": m.landmarks is not None,
        }
        if m.coords is not None:
            self.put(f"{prefix}/coords", m.coords)
        if m.grid is not None:
            self.put(f"{prefix}/grid", m.grid)
        for i, layer in enumerate(m.layers.values()):
            self.put(f"{prefix}/layers/{i}", layer)  # by position: names may hold any character
        if m.landmarks is not None:
            for f in ("xy", "cov", "hits"):
                self.put(f"{prefix}/landmarks/{f}", getattr(m.landmarks, f))
        return head

    def run(self, run: Run, prefix: str) -> dict[str, Any]:
        self.put(f"{prefix}/doi_origins", run.doi.origins)
        self.put(f"{prefix}/doi_angles", run.doi.angles)
        self.put(f"{prefix}/doi_reach", run.doi.reach)
        return {
            "name": run.name,
            "grid": _spec_json(run.grid),
            "doi_kind": run.doi.kind,
            "truth": self.geometry(f"{prefix}/truth_wkb", run.truth),
            "environment": self.geometry(f"{prefix}/environment_wkb", run.environment),
            "methods": {str(k): dict(v) for k, v in run.methods.items()},
            "meta": dict(run.meta),
            "readings": self.readings(run.readings, "readings"),
        }


def _spec_json(spec: GridSpec) -> dict[str, Any]:
    return {"origin": list(spec.origin), "resolution": spec.resolution, "shape": list(spec.shape)}


# ============================================================================ reading
class _Reader:
    """Typed access to the members and header of an opened native file."""

    def __init__(self, path: Path, npz: Any) -> None:
        self.path = path
        self.npz = npz
        self.names = set(npz.files)

    def fail(self, where: str, message: str) -> FormatError:
        return FormatError(f"{self.path}: {where}: {message}")

    def array(self, key: str, kinds: str = "biuf") -> NDArray[Any]:
        if key not in self.names:
            raise self.fail(f"member {key!r}", "missing")
        with reading(self.path, f"member {key!r}"):
            a = self.npz[key]
        if not isinstance(a, np.ndarray) or a.dtype.kind not in kinds:
            raise self.fail(f"member {key!r}", f"dtype {getattr(a, 'dtype', '?')} is not {kinds!r}")
        return a

    def float_array(self, key: str) -> NDArray[np.float64]:
        return self.array(key, "fiu").astype(np.float64, copy=False)

    def int_array(self, key: str) -> NDArray[np.int64]:
        return self.array(key, "iub").astype(np.int64, copy=False)

    def geometry(self, key: str) -> Any:
        raw = self.array(key, "u").tobytes()
        with reading(self.path, f"member {key!r}"):
            return shapely.from_wkb(raw)

    def readings(self, head: Mapping[str, Any], prefix: str) -> Readings:
        where = f"header {prefix}"
        sensors = _field(self, head, "sensors", Mapping, where)
        model = _field(self, sensors, "transducer", Mapping, f"{where}.sensors")
        with reading(self.path, f"{where}.sensors"):
            tm = TransducerModel(**dict(model))
            array = SensorArray(
                mounts=self.float_array(f"{prefix}/mounts"),
                transducer=tm,
                name=_field(self, sensors, "name", str, f"{where}.sensors"),
            )
        cols: dict[str, Any] = {
            f: (self.int_array if f in _INT_FIELDS else self.float_array)(f"{prefix}/{f}")
            for f in _READINGS_FIELDS
        }
        with reading(self.path, f"member {prefix}"):
            return Readings(sensors=array, **cols)

    def arcs(self, head: Mapping[str, Any], prefix: str) -> ArcSet:
        stats = _field(self, head, "stats", Mapping, f"header {prefix}")
        cols: dict[str, Any] = {
            f: (self.int_array if f in _INT_FIELDS else self.float_array)(f"{prefix}/{f}")
            for f in _ARC_FIELDS
        }
        with reading(self.path, f"header {prefix}.stats"):
            st = ArcStats(**{k: _int(v) for k, v in dict(stats).items()})
        with reading(self.path, f"member {prefix}"):
            return ArcSet(**cols, stats=st)

    def map(self, head: Mapping[str, Any], prefix: str) -> Map:
        where = f"header {prefix}"
        prov = _field(self, head, "provenance", Mapping, where)
        provenance = Provenance(
            method=_field(self, prov, "method", str, f"{where}.provenance"),
            params=_field(self, prov, "params", Mapping, f"{where}.provenance"),
            version=_field(self, prov, "version", str, f"{where}.provenance"),
        )
        spec_head = head.get("spec")
        spec = None if spec_head is None else _spec(self, spec_head, f"{where}.spec")
        layer_names = _field(self, head, "layers", list, where)
        if not all(isinstance(n, str) for n in layer_names):
            raise self.fail(f"{where}.layers", "layer names must be strings")
        layers = {n: self.array(f"{prefix}/layers/{i}") for i, n in enumerate(layer_names)}
        coords = (
            self.float_array(f"{prefix}/coords")
            if _field(self, head, "coords", bool, where)
            else None
        )
        grid = (
            self.array(f"{prefix}/grid", "b") if _field(self, head, "grid", bool, where) else None
        )
        landmarks = None
        if _field(self, head, "landmarks", bool, where):
            with reading(self.path, f"member {prefix}/landmarks"):
                xy = self.float_array(f"{prefix}/landmarks/xy")
                cov = self.float_array(f"{prefix}/landmarks/cov")
                hits = self.int_array(f"{prefix}/landmarks/hits")
                if xy.shape != (xy.shape[0], 2) or cov.shape != (xy.shape[0], 2, 2):
                    raise ValueError(f"shapes {xy.shape}, {cov.shape} are not (L, 2), (L, 2, 2)")
                if hits.shape != (xy.shape[0],):
                    raise ValueError(f"hits has shape {hits.shape}, expected ({xy.shape[0]},)")
                landmarks = Landmarks(xy=xy, cov=cov, hits=hits)
        with reading(self.path, f"member {prefix}"):
            return Map(
                provenance=provenance,
                coords=coords,
                grid=grid,
                spec=spec,
                layers=layers,
                landmarks=landmarks,
            )

    def run(self, head: Mapping[str, Any], prefix: str) -> Run:
        where = f"header {prefix}"
        readings = self.readings(_field(self, head, "readings", Mapping, where), "readings")
        with reading(self.path, f"member {prefix}/doi"):
            # files written before DOIs had a reach score them to the grid edge
            reach_key = f"{prefix}/doi_reach"
            doi = Rays(
                origins=self.float_array(f"{prefix}/doi_origins"),
                angles=self.float_array(f"{prefix}/doi_angles"),
                kind=_field(self, head, "doi_kind", str, where),
                reach=self.float_array(reach_key) if reach_key in self.names else math.inf,
            )
        truth = (
            self.geometry(f"{prefix}/truth_wkb")
            if _field(self, head, "truth", bool, where)
            else None
        )
        env = (
            self.geometry(f"{prefix}/environment_wkb")
            if _field(self, head, "environment", bool, where)
            else None
        )
        methods = _field(self, head, "methods", Mapping, where)
        if not all(isinstance(v, Mapping) for v in methods.values()):
            raise self.fail(f"{where}.methods", "every entry must be an object")
        return Run(
            name=_field(self, head, "name", str, where),
            readings=readings,
            grid=_spec(self, _field(self, head, "grid", Mapping, where), f"{where}.grid"),
            doi=doi,
            truth=truth,
            environment=env,
            methods=methods,
            meta=_field(self, head, "meta", Mapping, where),
        )


def _field(r: _Reader, head: Any, key: str, typ: Any, where: str) -> Any:
    if not isinstance(head, Mapping):
        raise r.fail(where, "expected a JSON object")
    if key not in head:
        raise r.fail(where, f"missing key {key!r}")
    value = head[key]
    if not isinstance(value, typ) or (typ is not bool and isinstance(value, bool)):
        name = getattr(typ, "__name__", str(typ))
        raise r.fail(f"{where}.{key}", f"expected {name}, got {type(value).__name__}")
    return value


def _int(v: Any) -> int:
    if not isinstance(v, int) or isinstance(v, bool):
        raise ValueError(f"expected an integer count, got {v!r}")
    return v


def _spec(r: _Reader, head: Any, where: str) -> GridSpec:
    origin = _field(r, head, "origin", list, where)
    res = _field(r, head, "resolution", int | float, where)
    shape = _field(r, head, "shape", list, where)
    ok = (
        len(origin) == 2
        and len(shape) == 2
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in origin)
        and all(isinstance(v, int) and not isinstance(v, bool) for v in shape)
    )
    if not ok:
        raise r.fail(where, "expected origin [x, y], resolution and shape [rows, cols]")
    with reading(r.path, where):
        return GridSpec(origin=(origin[0], origin[1]), resolution=res, shape=(shape[0], shape[1]))


# ============================================================================ the format
class NativeFormat:
    """Lossless sonarmap files: a Run, Readings, ArcSet or Map in one ``.npz`` (versioned)."""

    name = "native"
    suffixes = (".npz", ".run.npz", ".map.npz")
    kinds = ("run", "readings", "arcs", "map")
    description = "sonarmap's lossless, versioned format (.npz with a JSON header)"

    def write(self, obj: Any, path: str | Path) -> None:
        """Write ``obj`` (a Run, Readings, ArcSet or Map) to ``path`` atomically.

        Raises
        ------
        FormatError
            If ``obj`` holds something the format cannot store (e.g. meta data
            that is not JSON-compatible, an object-dtype layer).
        """
        p = Path(path)
        kind = kind_to_write(obj, p)
        w = _Writer(p)
        parts: dict[str, Callable[[Any, str], dict[str, Any]]] = {
            "run": w.run, "readings": w.readings, "arcs": w.arcs, "map": w.map,
        }  # fmt: skip
        part = parts[kind]
        body = part(obj, kind)
        header = {"format": FORMAT_ID, "version": VERSION, "kind": kind, "sonarmap": __version__}
        header[kind] = body
        try:
            text = json.dumps(to_json(header, "header"), allow_nan=False, separators=(",", ":"))
        except (TypeError, ValueError) as exc:
            raise FormatError(f"{p}: cannot store {exc}") from None
        members = {"header": np.frombuffer(text.encode("utf-8"), dtype=np.uint8), **w.arrays}
        with atomic_output(p) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, allow_pickle=False, **members)

    def read(self, path: str | Path) -> Run | Readings | ArcSet | Map:
        """Read the object stored in a native file.

        Raises
        ------
        FormatError
            ``path: ...`` if the file is not a sonarmap native file, is damaged,
            or was written by a newer version of the format.
        """
        p = Path(path)
        with reading(p):
            if not zipfile.is_zipfile(p):
                raise FormatError(f"{p}: not a sonarmap native file (not an .npz/zip archive)")
            with np.load(p, allow_pickle=False) as npz:
                r = _Reader(p, npz)
                if "header" not in r.names:
                    raise FormatError(f"{p}: not a sonarmap native file (no 'header' member)")
                raw = r.array("header", "u").tobytes()
                with reading(p, "member 'header'"):
                    header = from_json(raw.decode("utf-8"))
                if not isinstance(header, dict) or header.get("format") != FORMAT_ID:
                    raise FormatError(
                        f"{p}: not a sonarmap native file (header format is not {FORMAT_ID!r})"
                    )
                version = header.get("version")
                if not isinstance(version, int) or isinstance(version, bool) or version < 1:
                    raise FormatError(
                        f"{p}: header version must be a positive integer, got {version!r}"
                    )
                if version > VERSION:
                    raise FormatError(
                        f"{p}: written with native format version {version} "
                        f"(by sonarmap {header.get('sonarmap', '?')}); this sonarmap "
                        f"({__version__}) reads versions up to {VERSION}: upgrade sonarmap"
                    )
                kind = header.get("kind")
                if kind not in self.kinds:
                    raise FormatError(
                        f"{p}: header kind {kind!r} is not one of {', '.join(self.kinds)}"
                    )
                body = _field(r, header, kind, Mapping, "header")
                readers: dict[str, Callable[[Mapping[str, Any], str], Any]] = {
                    "run": r.run, "readings": r.readings, "arcs": r.arcs, "map": r.map,
                }  # fmt: skip
                obj: Run | Readings | ArcSet | Map = readers[kind](body, kind)
                return obj


@hookimpl
def sonarmap_register_formats(formats: Any) -> None:
    """Register the native format."""
    formats.add(NativeFormat())
