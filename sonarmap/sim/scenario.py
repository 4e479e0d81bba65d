"""Scenario files: what to simulate (docs/simulator.md).

A scenario is a TOML file; lengths are in metres and angles in degrees there
(keys carry ``_m``, ``_deg``, ``_s`` suffixes), and in metres and radians once
loaded. Every key is checked: an unknown key, a value of the wrong type or
out of range is a :class:`~sonarmap.ScenarioError` whose message names the
file and the key. Sections (all optional except ``name`` and ``[motion]``):

``name``, ``description``, ``seed``
    Identity; ``seed`` (default 0) seeds every random draw.
``[sensor]``
    ``preset`` (``polaroid-6500``) and overrides ``half_beamwidth_deg``,
    ``min_range_m``, ``max_range_m``, ``frequency_hz``, ``aperture_radius_m``.
``[array]``
    ``preset`` (``nomad200-front3`` | ``nomad200-front5`` | ``nomad200-ring16``)
    or ``sensors = [{x = 0.23, y = 0.0, heading_deg = 0.0}, ...]``.
``[environment]``
    ``surfaces`` (WKT line strings and polygons), ``cylinders``
    (``[{center = [x, y], radius = r}]``), ``smooth_turn_deg`` (20),
    ``shades`` (``[{start = [x, y], end = [x, y], slat_width_m, pitch_m,
    angle_deg}]``: rows of slats, :mod:`sonarmap.sim.shade`, each appended as
    one more surface after ``surfaces``).
``[motion]``
    ``kind = "straight"``: ``start``, ``end``, ``step_m``, ``heading_deg``;
    ``kind = "rotate"``: ``position``, ``from_deg``, ``to_deg``, ``step_deg``;
    ``kind = "wall-follow"``: ``start``, ``heading_deg``, ``side``,
    ``distance_m``, ``step_m``, ``max_steps``, ``turn_step_deg``, ``gap_m``,
    ``robot_radius_m``, ``lap_tolerance_m``.
``[noise]``
    ``range_sigma_m``, ``range_sigma_rel``, ``scale_error``, ``quantum_m``,
    ``spurious_rate``, ``dropout_rate``, ``crosstalk``, ``firing_interval_s``,
    ``multipath_order``.
``[physics]``
    ``model`` (``cone`` | ``amplitude``), ``beam`` (``piston`` | ``gaussian``),
    ``detect_range_m``, ``absorption_db_per_m``, ``roughness_deg``, ``facet_m``,
    ``edge_gain``, ``edge_half_angle_deg``, ``edge_max_range_m``, ``reflectivity``;
    the receiver (docs/simulator.md): ``receiver`` (``fixed`` | ``tvg``),
    ``tvg_steps`` (16, at most 16), ``tvg_exponent`` (1), ``blanking_s``,
    ``rise_time_s``, ``pulse_cycles`` (16), ``margin_db`` (0); ``facet_echo``
    (``mirror`` | ``strip``).
``[grid]``
    ``resolution_m`` (0.01) and ``bounds = [xmin, ymin, xmax, ymax]`` (default:
    the environment's bounds plus 0.25 m).
``[doi]``
    ``kind`` (``fixed`` | ``wall`` | ``los`` | ``estimated``; default by motion:
    straight -> fixed, rotate -> los, wall-follow -> wall) and
    ``direction_deg`` (fixed only; default the straight motion's heading);
    ``reach_m``, how far each DOI is scored and inspected by DM, in metres, or
    ``"grid"`` (to the grid edge); default 3.05 m (the structured light's
    range) for rays from a sensor and the grid edge for ``fixed``.
``[truth]``
    What the reference structured light sees (it changes ``run.truth`` only,
    never the readings): ``invisible = [i, ...]``, indices into
    ``environment.surfaces`` of surfaces it does not see (glass, dark
    upholstery); ``slats = [{surface = i, period_m = 0.15, gap_m = 0.075,
    offset_m = 0.0}]``, surfaces seen only on their slat faces (a vertical
    shade: the light passes between the slats); ``reference`` (``seen`` |
    ``span``, default ``seen``): the reference profile is what the light saw,
    gaps included, or on each surface the whole stretch between the first and
    last point it saw (a profile fitted across the gaps, as the paper's
    curved-surface reference).
``[methods.NAME]``
    Parameters for method ``NAME``, passed on unchanged in ``Run.methods``.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from sonarmap.budget import BudgetError
from sonarmap.errors import ReadingsError, ScenarioError
from sonarmap.grid import MAX_COORDINATE, GridSpec
from sonarmap.readings import ARRAY_PRESETS, TRANSDUCER_PRESETS, SensorArray, TransducerModel
from sonarmap.sim.echoes import EchoModel
from sonarmap.sim.environment import Environment
from sonarmap.sim.light import Slats, StructuredLight
from sonarmap.sim.motion import Motion, RotateMotion, StraightMotion, WallFollowMotion
from sonarmap.sim.noise import NoiseModel
from sonarmap.sim.shade import Shade, shade_slats

__all__ = ["DOI_KINDS", "Scenario", "load_scenario"]

#: Where directions of interest come from (docs/simulator.md).
DOI_KINDS = ("fixed", "wall", "los", "estimated")

_MOTION_DOI = {"straight": "fixed", "rotate": "los", "wall-follow": "wall"}


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Scenario:
    """Everything a simulation needs, in metres and radians.

    Attributes
    ----------
    name : str
        Scenario name.
    description : str
        One line saying what it is.
    seed : int
        Default seed of every random draw.
    sensors : SensorArray
        The mapping sensors (their mounts are in the sensor frame, the turret).
    environment : Environment
        The surfaces and cylinders.
    motion : StraightMotion, RotateMotion or WallFollowMotion
        How the robot moves.
    noise : NoiseModel
        Noise and artefacts.
    physics : EchoModel
        Echo detection model.
    grid : GridSpec
        The raster of the run.
    doi_kind : str
        One of :data:`DOI_KINDS`.
    doi_direction : float or None
        Direction of ``fixed`` DOIs, in radians.
    doi_reach : float or None
        How far the DOIs are scored, in metres (``inf``: to the grid edge);
        ``None``: :func:`sonarmap.doi.make_rays`' default for the kind (3.05 m,
        the reference sensor's range, for rays from a sensor).
    methods : mapping
        ``{method: {key: value}}`` from the ``[methods.NAME]`` tables.
    truth : StructuredLight
        What the reference sensor sees, from the ``[truth]`` table (default: everything).
    source : str
        The file it came from, or ``"<memory>"``.
    """

    name: str
    description: str = ""
    seed: int = 0
    sensors: SensorArray
    environment: Environment
    motion: Motion
    noise: NoiseModel = field(default_factory=NoiseModel)
    physics: EchoModel = field(default_factory=EchoModel)
    grid: GridSpec
    doi_kind: str = "fixed"
    doi_direction: float | None = None
    doi_reach: float | None = None
    methods: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    truth: StructuredLight = field(default_factory=StructuredLight)
    source: str = "<memory>"

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "<memory>") -> Scenario:
        """Build a scenario from the parsed contents of a scenario file.

        Raises
        ------
        ScenarioError
            Naming ``source`` and the offending key.
        """
        return _parse(data, source)

    def with_seed(self, seed: int) -> Scenario:
        """The same scenario with another seed."""
        return replace(self, seed=int(seed))


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read a scenario file (TOML).

    Raises
    ------
    ScenarioError
        If the file cannot be read, is not TOML, or has a bad key; the
        message names the file (and the line or the key).
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot read scenario: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{p}: not a text file: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{p}: invalid TOML: {exc}") from None
    return _parse(data, str(p))


# ---------------------------------------------------------------------- parsing
#: Largest size of any number in a scenario file unless its key says otherwise.
MAX_MAGNITUDE = 1e7
#: Largest angle in degrees a scenario may give (ten turns).
MAX_DEGREES = 3600.0
#: Smallest step, facet and cell a scenario may ask for, in metres and degrees: below
#: them float64 positions and headings stop being distinct.
MIN_LENGTH_M, MIN_ANGLE_DEG = 1e-4, 1e-3
#: Largest grid cell, in metres (the paper's cells are 1 cm; arcs are accurate to a few cm).
MAX_RESOLUTION_M = 1.0


_NON_FINITE = re.compile(r"(?<![A-Za-z])(nan|inf|infinity)(?![A-Za-z])", re.IGNORECASE)


def _short(value: Any, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class _Table:
    """One table of a scenario file; every read is checked and recorded."""

    def __init__(self, data: Any, source: str, prefix: str) -> None:
        if not isinstance(data, Mapping):
            raise ScenarioError(f"{source}: {prefix or 'file'}: expected a table")
        self.data, self.source, self.prefix = data, source, prefix
        self.used: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.prefix}.{name}" if self.prefix else name

    def fail(self, name: str, what: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: {self.key(name)}: {what}")

    def raw(self, name: str) -> Any:
        self.used.add(name)
        return self.data.get(name)

    def has(self, name: str) -> bool:
        return name in self.data

    def number(
        self,
        name: str,
        default: float | None = None,
        *,
        min: float | None = None,
        max: float | None = None,
        positive: bool = False,
        required: bool = False,
    ) -> float:
        """A finite number; at most :data:`MAX_MAGNITUDE` in size unless ``max`` says otherwise."""
        v = self.raw(name)
        if v is None:
            if required or default is None:
                raise self.fail(name, "is required")
            return default
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.fail(name, f"expected a number, got {_short(v)}")
        if positive and v <= 0:
            raise self.fail(name, f"must be > 0, got {v!r}")
        if min is not None and v < min:
            raise self.fail(name, f"must be >= {min:g}, got {v!r}")
        if max is not None and v > max:
            raise self.fail(name, f"must be <= {max:g}, got {v!r}")
        if max is None and abs(v) > MAX_MAGNITUDE:
            raise self.fail(name, f"must be within +/-{MAX_MAGNITUDE:g}, got {v!r}")
        return float(v)

    def angle(self, name: str, default: float | None = None, *, required: bool = False) -> float:
        """An angle in degrees (within +/-:data:`MAX_DEGREES`), returned in radians."""
        value = self.number(name, default, min=-MAX_DEGREES, max=MAX_DEGREES, required=required)
        return math.radians(value)

    def optional_number(self, name: str, *, positive: bool = False) -> float | None:
        if self.has(name):
            return self.number(name, positive=positive)
        self.used.add(name)
        return None

    def integer(self, name: str, default: int, *, min: int | None = None) -> int:
        v = self.raw(name)
        if v is None:
            return default
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(name, f"expected an integer, got {_short(v)}")
        if min is not None and v < min:
            raise self.fail(name, f"must be >= {min}, got {v!r}")
        if abs(v) > 2**63 - 1:
            raise self.fail(name, f"must be within +/-(2**63 - 1), got {_short(v)}")
        return int(v)

    def boolean(self, name: str, default: bool) -> bool:
        v = self.raw(name)
        if v is None:
            return default
        if not isinstance(v, bool):
            raise self.fail(name, f"expected true or false, got {v!r}")
        return v

    def string(
        self, name: str, default: str | None = None, *, choices: tuple[str, ...] = ()
    ) -> str:
        v = self.raw(name)
        if v is None:
            if default is None:
                raise self.fail(name, "is required")
            return default
        if not isinstance(v, str):
            raise self.fail(name, f"expected a string, got {v!r}")
        if choices and v not in choices:
            raise self.fail(name, f"must be one of {', '.join(choices)}; got {v!r}")
        return v

    def point(self, name: str, *, size: int = 2) -> tuple[float, ...]:
        v = self.raw(name)
        if v is None:
            raise self.fail(name, "is required")
        ok = isinstance(v, list) and len(v) == size
        ok = ok and all(not isinstance(c, bool) and isinstance(c, int | float) for c in v)
        if not ok or not all(math.isfinite(c) for c in v):
            raise self.fail(name, f"expected a list of {size} numbers, got {_short(v)}")
        if any(abs(c) > MAX_COORDINATE for c in v):
            raise self.fail(name, f"coordinates must be within +/-{MAX_COORDINATE:g} m, got {v!r}")
        return tuple(float(c) for c in v)

    def sub(self, name: str) -> _Table:
        v = self.raw(name)
        return _Table({} if v is None else v, self.source, self.key(name))

    def finish(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            raise self.fail(unknown[0], "unknown key")


#: The tables and keys a scenario file may have at its top level (docs/simulator.md).
_TOP_LEVEL = (
    "name", "description", "seed", "sensor", "array", "environment", "noise", "physics",
    "motion", "grid", "doi", "truth", "methods",
)  # fmt: skip


def _parse(data: Mapping[str, Any], source: str) -> Scenario:
    top = _Table(data, source, "")
    # A misspelt table or key often causes a later "is required"; name it first.
    unknown = sorted(set(map(str, data)) - set(_TOP_LEVEL))
    if unknown:
        raise top.fail(unknown[0], f"unknown key (expected one of: {', '.join(_TOP_LEVEL)})")
    name = top.string("name")
    if not name.strip():
        raise top.fail("name", "must not be empty")
    description = top.string("description", "")
    seed = top.integer("seed", 0, min=0)
    transducer = _sensor(top.sub("sensor"))
    sensors = _array(top.sub("array"), transducer)
    env = _environment(top.sub("environment"))
    light = _truth(top.sub("truth"), env)
    noise = _noise(top.sub("noise"))
    physics = replace(_physics(top.sub("physics")), multipath_order=noise.multipath_order)
    motion = _motion(top.sub("motion"))
    grid = _grid(top.sub("grid"), env)
    doi = top.sub("doi")
    doi_kind = doi.string("kind", _MOTION_DOI[motion.kind], choices=DOI_KINDS)
    direction = None
    if doi_kind == "fixed":
        default = motion.heading if isinstance(motion, StraightMotion) else None
        if doi.has("direction_deg") or default is None:
            direction = doi.angle("direction_deg", required=True)
        else:
            direction = default
    elif doi.has("direction_deg"):
        raise doi.fail("direction_deg", f"only applies to kind = 'fixed', not {doi_kind!r}")
    reach: float | None = None
    if doi.raw("reach_m") == "grid":
        reach = math.inf
    elif doi.has("reach_m"):
        reach = doi.number("reach_m", positive=True)
    doi.finish()
    methods = top.sub("methods")
    table: dict[str, dict[str, Any]] = {}
    for mname in list(methods.data):
        params = methods.raw(mname)
        if not isinstance(params, Mapping):
            raise methods.fail(mname, "expected a table of method parameters")
        table[str(mname)] = dict(params)
    top.finish()
    return Scenario(
        name=name,
        description=description,
        seed=seed,
        sensors=sensors,
        environment=env,
        motion=motion,
        noise=noise,
        physics=physics,
        grid=grid,
        doi_kind=doi_kind,
        doi_direction=direction,
        doi_reach=reach,
        methods=table,
        truth=light,
        source=source,
    )


def _sensor(t: _Table) -> TransducerModel:
    preset = t.string("preset", "polaroid-6500", choices=tuple(sorted(TRANSDUCER_PRESETS)))
    over: dict[str, float] = {}
    for key, fieldname, scale in (
        ("half_beamwidth_deg", "half_beamwidth", math.pi / 180),
        ("min_range_m", "min_range", 1.0),
        ("max_range_m", "max_range", 1.0),
        ("frequency_hz", "frequency", 1.0),
        ("aperture_radius_m", "aperture_radius", 1.0),
    ):
        if t.has(key):
            over[fieldname] = t.number(key, min=0.0, max=1e7) * scale
    t.finish()
    try:
        return TransducerModel.preset(preset, **over)
    except ReadingsError as exc:
        raise ScenarioError(f"{t.source}: {t.prefix}: {exc}") from None


def _array(t: _Table, transducer: TransducerModel) -> SensorArray:
    if t.has("sensors"):
        if t.has("preset"):
            raise t.fail("sensors", "give either preset or sensors, not both")
        rows = t.raw("sensors")
        if not isinstance(rows, list) or not rows:
            raise t.fail("sensors", "expected a non-empty list of {x, y, heading_deg} tables")
        mounts = []
        for i, row in enumerate(rows):
            s = _Table(row, t.source, f"{t.key('sensors')}[{i}]")
            mounts.append(
                (
                    s.number("x", required=True, min=-100.0, max=100.0),
                    s.number("y", required=True, min=-100.0, max=100.0),
                    s.angle("heading_deg", required=True),
                )
            )
            s.finish()
        t.finish()
        return SensorArray(mounts=np.asarray(mounts), transducer=transducer)
    preset = t.string("preset", "nomad200-front3", choices=tuple(sorted(ARRAY_PRESETS)))
    t.finish()
    return SensorArray.preset(preset, transducer=transducer)


def _environment(t: _Table) -> Environment:
    surfaces = t.raw("surfaces")
    if surfaces is None:
        surfaces = []
    if not isinstance(surfaces, list) or not all(isinstance(s, str) for s in surfaces):
        raise t.fail("surfaces", "expected a list of WKT strings")
    cyl_rows = t.raw("cylinders")
    if cyl_rows is None:
        cyl_rows = []
    if not isinstance(cyl_rows, list):
        raise t.fail("cylinders", "expected a list of {center = [x, y], radius = r} tables")
    cylinders = []
    for i, row in enumerate(cyl_rows):
        c = _Table(row, t.source, f"{t.key('cylinders')}[{i}]")
        cx, cy = c.point("center")
        radius = c.number("radius", positive=True, required=True, min=1e-3, max=MAX_COORDINATE)
        cylinders.append((cx, cy, radius))
        c.finish()
    smooth = math.radians(t.number("smooth_turn_deg", 20.0, min=0.0, max=90.0))
    shades = _shades(t)
    t.finish()
    geoms = []
    for i, text in enumerate(surfaces):
        if _NON_FINITE.search(text):  # GEOS would warn and build a geometry with NaN in it
            raise t.fail(f"surfaces[{i}]", f"has a NaN or infinite coordinate: {_short(text)}")
        try:
            g = shapely.from_wkt(text)
        except shapely.errors.GEOSException as exc:
            raise t.fail(f"surfaces[{i}]", f"not valid WKT: {exc}") from None
        coords = shapely.get_coordinates(g)
        if not np.all(np.isfinite(coords)):
            raise t.fail(f"surfaces[{i}]", f"has a NaN or infinite coordinate: {_short(text)}")
        if coords.size and float(np.abs(coords).max()) > MAX_COORDINATE:
            raise t.fail(
                f"surfaces[{i}]", f"has a coordinate beyond +/-{MAX_COORDINATE:g} m: {_short(text)}"
            )
        if g.is_empty:
            raise t.fail(f"surfaces[{i}]", f"is empty: {_short(text)}")
        if g.geom_type not in (
            "LineString",
            "LinearRing",
            "Polygon",
            "MultiLineString",
            "MultiPolygon",
            "GeometryCollection",
        ):
            raise t.fail(
                f"surfaces[{i}]", f"a {g.geom_type} is not a surface; use line strings or polygons"
            )
        geoms.append(g)
    geoms.extend(shade_slats(sh) for sh in shades)
    try:
        env = Environment(
            surfaces=tuple(geoms),
            cylinders=np.asarray(cylinders).reshape(-1, 3),
            smooth_turn=smooth,
        )
    except ValueError as exc:
        raise ScenarioError(f"{t.source}: {t.prefix}: {exc}") from None
    if env.n_segments == 0 and env.n_cylinders == 0:
        raise t.fail("surfaces", "the environment is empty (no surfaces, no cylinders)")
    return env


#: Most slats one shade may have (each is a surface the simulator traces).
_MAX_SLATS = 10_000


def _shades(t: _Table) -> list[Shade]:
    rows = t.raw("shades")
    if rows is None:
        return []
    if not isinstance(rows, list):
        raise t.fail("shades", "expected a list of {start, end, slat_width_m, pitch_m, angle_deg}")
    out = []
    for i, row in enumerate(rows):
        s = _Table(row, t.source, f"{t.key('shades')}[{i}]")
        start, end = s.point("start"), s.point("end")
        width = s.number("slat_width_m", positive=True, required=True)
        pitch = s.number("pitch_m", positive=True, required=True)
        angle = s.number("angle_deg", required=True)
        if not 0.0 <= angle <= 180.0:
            raise s.fail("angle_deg", f"must be in [0, 180], got {angle!r}")
        if math.dist(start, end) < pitch:
            raise s.fail("end", "the shade must be at least one pitch_m long")
        if math.dist(start, end) / pitch > _MAX_SLATS:
            n = math.dist(start, end) / pitch
            raise s.fail("pitch_m", f"gives {n:.3g} slats, more than {_MAX_SLATS}")
        s.finish()
        out.append(
            Shade(
                start=(start[0], start[1]),
                end=(end[0], end[1]),
                slat_width=width,
                pitch=pitch,
                angle=math.radians(angle),
            )
        )
    return out


def _surface_index(t: _Table, name: str, value: Any, n: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise t.fail(name, f"expected a surface index (an integer), got {value!r}")
    if not 0 <= value < n:
        raise t.fail(name, f"surface index {value} out of range: environment.surfaces has {n}")
    return int(value)


def _truth(t: _Table, env: Environment) -> StructuredLight:
    n = len(env.surfaces)
    hidden = t.raw("invisible")
    if hidden is None:
        hidden = []
    if not isinstance(hidden, list):
        raise t.fail("invisible", f"expected a list of surface indices, got {hidden!r}")
    invisible = tuple(_surface_index(t, f"invisible[{i}]", v, n) for i, v in enumerate(hidden))
    rows = t.raw("slats")
    if rows is None:
        rows = []
    if not isinstance(rows, list):
        raise t.fail("slats", "expected a list of {surface, period_m, gap_m} tables")
    slats = []
    for i, row in enumerate(rows):
        s = _Table(row, t.source, f"{t.key('slats')}[{i}]")
        surface = s.raw("surface")
        if surface is None:
            raise s.fail("surface", "is required")
        index = _surface_index(s, "surface", surface, n)
        period = s.number("period_m", positive=True, required=True)
        gap = s.number("gap_m", positive=True, required=True)
        if gap >= period:
            raise s.fail("gap_m", f"must be < period_m ({period!r}), got {gap!r}")
        slats.append(Slats(surface=index, period=period, gap=gap, offset=s.number("offset_m", 0.0)))
        s.finish()
    reference = t.raw("reference")
    if reference is None:
        reference = "seen"
    if reference not in ("seen", "span"):
        raise t.fail("reference", f"expected 'seen' or 'span', got {reference!r}")
    t.finish()
    return StructuredLight(invisible=invisible, slats=tuple(slats), reference=reference)


def _noise(t: _Table) -> NoiseModel:
    rates = {k: t.number(k, 0.0, min=0.0) for k in ("spurious_rate", "dropout_rate")}
    for key, value in rates.items():
        if value > 1.0:
            raise t.fail(key, f"must be in [0, 1], got {value!r}")
    order = t.integer("multipath_order", 1, min=1)
    if order > 3:
        raise t.fail("multipath_order", f"must be 1, 2 or 3, got {order!r}")
    noise = NoiseModel(
        range_sigma=t.number("range_sigma_m", 0.0, min=0.0),
        range_sigma_rel=t.number("range_sigma_rel", 0.0, min=0.0),
        scale_error=t.number("scale_error", 0.0, min=0.0),
        quantum=t.number("quantum_m", 0.0, min=0.0),
        spurious_rate=rates["spurious_rate"],
        dropout_rate=rates["dropout_rate"],
        crosstalk=t.boolean("crosstalk", False),
        firing_interval=t.number("firing_interval_s", 0.04, positive=True),
        multipath_order=order,
    )
    t.finish()
    return noise


def _physics(t: _Table) -> EchoModel:
    steps = t.integer("tvg_steps", 16, min=1)
    if steps > 16:
        raise t.fail("tvg_steps", f"must be <= 16 (a 4-bit gain counter), got {steps!r}")
    edge_half = t.optional_number("edge_half_angle_deg", positive=True)
    if edge_half is not None and edge_half > 90.0:
        raise t.fail("edge_half_angle_deg", f"must be <= 90, got {edge_half!r}")
    model = EchoModel(
        mode=t.string("model", "cone", choices=("cone", "amplitude")),  # type: ignore[arg-type]
        beam=t.string("beam", "piston", choices=("piston", "gaussian")),  # type: ignore[arg-type]
        detect_range=t.optional_number("detect_range_m", positive=True),
        absorption=t.number("absorption_db_per_m", 1.6, min=0.0),
        roughness=math.radians(t.number("roughness_deg", 0.0, min=0.0, max=90.0)),
        facet_spacing=t.number("facet_m", 0.02, positive=True, min=MIN_LENGTH_M),
        edge_gain=t.number("edge_gain", 0.1, min=0.0),
        edge_half_angle=None if edge_half is None else math.radians(edge_half),
        edge_max_range=t.number("edge_max_range_m", 3.0, min=0.0),
        reflectivity=t.number("reflectivity", 1.0, min=0.0),
        receiver=t.string("receiver", "fixed", choices=("fixed", "tvg")),  # type: ignore[arg-type]
        tvg_steps=steps,
        tvg_exponent=t.number("tvg_exponent", 1.0, min=0.0),
        blanking=t.number("blanking_s", 0.0, min=0.0),
        rise_time=t.number("rise_time_s", 0.0, min=0.0),
        pulse_cycles=t.integer("pulse_cycles", 16, min=1),
        margin_db=t.number("margin_db", 0.0, min=-120.0, max=120.0),
        facet_echo=t.string("facet_echo", "mirror", choices=("mirror", "strip")),  # type: ignore[arg-type]
    )
    t.finish()
    return model


def _motion(t: _Table) -> Motion:
    if not t.data:
        raise ScenarioError(f"{t.source}: motion: the [motion] table is required")
    kind = t.string("kind", choices=("straight", "rotate", "wall-follow"))
    motion: Motion
    if kind == "straight":
        motion = StraightMotion(
            start=t.point("start"),  # type: ignore[arg-type]
            end=t.point("end"),  # type: ignore[arg-type]
            step=t.number("step_m", 0.025, positive=True, min=MIN_LENGTH_M),
            heading=t.angle("heading_deg", required=True),
        )
    elif kind == "rotate":
        motion = RotateMotion(
            position=t.point("position"),  # type: ignore[arg-type]
            start_angle=t.angle("from_deg", required=True),
            stop_angle=t.angle("to_deg", required=True),
            step=math.radians(t.number("step_deg", 1.0, min=MIN_ANGLE_DEG, max=360.0)),
        )
    else:
        motion = WallFollowMotion(
            start=t.point("start"),  # type: ignore[arg-type]
            heading=t.angle("heading_deg", required=True),
            side=t.string("side", "left", choices=("left", "right")),  # type: ignore[arg-type]
            distance=t.number("distance_m", 0.6, positive=True),
            step=t.number("step_m", 0.025, positive=True, min=MIN_LENGTH_M),
            max_steps=t.integer("max_steps", 2000, min=1),
            turn_step=math.radians(t.number("turn_step_deg", 10.0, min=MIN_ANGLE_DEG, max=180.0)),
            gap=t.number("gap_m", 1.2, min=0.0),
            robot_radius=t.number("robot_radius_m", 0.225, positive=True),
            lap_tolerance=t.number("lap_tolerance_m", 0.5, positive=True),
        )
    t.finish()
    return motion


def _grid(t: _Table, env: Environment) -> GridSpec:
    res = t.number("resolution_m", 0.01, min=MIN_LENGTH_M, max=MAX_RESOLUTION_M)
    if t.has("bounds"):
        xmin, ymin, xmax, ymax = t.point("bounds", size=4)
        if not (xmax > xmin and ymax > ymin):
            raise t.fail("bounds", f"needs xmax > xmin and ymax > ymin, got {t.data['bounds']!r}")
    else:
        xmin, ymin, xmax, ymax = env.bounds()
        xmin, ymin, xmax, ymax = xmin - 0.25, ymin - 0.25, xmax + 0.25, ymax + 0.25
    t.finish()
    try:
        return GridSpec.from_bounds((xmin, ymin, xmax, ymax), res)
    except BudgetError as exc:
        raise t.fail("resolution_m", str(exc)) from None
