"""The map-building method contract, and running a method.

A method is an object with a ``name``, a ``kind`` (``"grid"`` or ``"vector"``),
``default_config()`` returning a frozen dataclass, and
``build(arcs, config, *, context) -> Map``. Methods are registered by plugins
(see :mod:`sonarmap.hookspecs`); :func:`build_map` runs one.

A method may also offer an on-line form, ``online(config, *, context)`` returning a
:class:`sonarmap.mapper.OnlineMap` (``update(readings)`` and ``map()``); it is optional
and not part of :class:`MapMethod`, so plugins without it keep working (they run on-line
as a :class:`sonarmap.mapper.RegionalMap`). See :func:`sonarmap.online`.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal, Protocol, runtime_checkable

from sonarmap.arcs import ArcSet
from sonarmap.doi import Rays
from sonarmap.errors import SonarmapError
from sonarmap.grid import GridSpec
from sonarmap.maps import Map
from sonarmap.readings import Readings

__all__ = [
    "ConfigError",
    "MapMethod",
    "MethodContext",
    "build_map",
    "configure",
    "parameter_name",
    "parse_assignments",
]


class ConfigError(SonarmapError, ValueError):
    """A method parameter is unknown or has a value of the wrong type."""


@dataclass(frozen=True, slots=True, kw_only=True)
class MethodContext:
    """What a method may use besides the arcs.

    Attributes
    ----------
    spec : GridSpec
        The raster of the run (grid methods draw on it; vector maps are scored on it).
    rays : Rays, optional
        Directions of interest (used by DM); ``None`` when the run carries none.
    readings : Readings, optional
        The readings the arcs came from (``arcs.source`` indexes them).
    seed : int
        Seed for methods that break ties at random.
    """

    spec: GridSpec
    rays: Rays | None = None
    readings: Readings | None = None
    seed: int = 0


@runtime_checkable
class MapMethod(Protocol):
    """A way of turning arcs into a map."""

    @property
    def name(self) -> str:
        """Registered name, e.g. ``"dm"``."""
        ...

    @property
    def kind(self) -> Literal["grid", "vector"]:
        """``"grid"`` for occupancy-grid output, ``"vector"`` for points."""
        ...

    def default_config(self) -> Any:
        """The method's parameters with the paper's defaults, as a frozen dataclass."""
        ...

    def build(self, arcs: ArcSet, config: Any, /, *, context: MethodContext) -> Map:
        """Build a map from ``arcs``."""
        ...


def _coerce(name: str, value: Any, annotation: Any, method: str) -> Any:
    """Convert ``value`` (possibly a string from the command line) to ``annotation``."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin is Literal:
        for choice in args:
            if value == choice or str(value) == str(choice):
                return choice
        raise ConfigError(f"{method}: {name} must be one of {list(args)}, got {value!r}")
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        errors = []
        for arg in args:
            if arg is type(None):
                if value is None or (isinstance(value, str) and value.lower() in ("none", "null")):
                    return None
                continue
            try:
                return _coerce(name, value, arg, method)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(f"{method}: {name} cannot take {value!r}")
    if annotation is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "yes", "1", "on"):
            return True
        if isinstance(value, str) and value.lower() in ("false", "no", "0", "off"):
            return False
        raise ConfigError(f"{method}: {name} must be true or false, got {value!r}")
    if annotation is int:
        if isinstance(value, bool):
            raise ConfigError(f"{method}: {name} must be an integer, got {value!r}")
        try:
            f = float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{method}: {name} must be an integer, got {value!r}") from None
        if not f.is_integer():
            raise ConfigError(f"{method}: {name} must be an integer, got {value!r}")
        return int(f)
    if annotation is float:
        if isinstance(value, bool):
            raise ConfigError(f"{method}: {name} must be a number, got {value!r}")
        try:
            f = float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{method}: {name} must be a number, got {value!r}") from None
        if math.isnan(f):
            raise ConfigError(f"{method}: {name} must not be NaN")
        return f
    if annotation is str:
        return str(value)
    return value


#: Unit suffixes a parameter key may carry that its config field lacks, and their conversion.
_UNIT_SUFFIXES: tuple[tuple[str, Callable[[float], float] | None], ...] = (
    ("_deg", math.radians),
    ("_m", None),
    ("_cm", lambda v: v / 100),
)


def _field_of(key: str, fields: set[str]) -> tuple[str, Callable[[float], float] | None]:
    """The config field a parameter key sets, and the unit conversion its suffix asks for."""
    if key not in fields:
        for suffix, conv in _UNIT_SUFFIXES:
            if key.endswith(suffix) and key[: -len(suffix)] in fields:
                return key[: -len(suffix)], conv
    return key, None


def parameter_name(method: MapMethod, key: str) -> str:
    """The config field of ``method`` that ``key`` sets (``min_angle_deg`` -> ``min_angle``).

    Keys naming no field come back unchanged (:func:`configure` rejects them).
    """
    fields = {f.name for f in dataclasses.fields(method.default_config())}
    return _field_of(key, fields)[0]


def configure(method: MapMethod, overrides: Mapping[str, Any] | None = None) -> Any:
    """The method's default config with ``overrides`` applied and type-checked.

    Keys may carry a unit suffix the config lacks: ``min_angle_deg=5`` sets the
    radian field ``min_angle`` to ``radians(5)``; ``_m`` and ``_cm`` suffixes
    are accepted for metre fields.

    Raises
    ------
    ConfigError
        For an unknown key (naming the method and its parameters) or a bad value.
    """
    config = method.default_config()
    if not overrides:
        return config
    hints = typing.get_type_hints(type(config))
    fields = {f.name for f in dataclasses.fields(config)}
    changes: dict[str, Any] = {}
    for key, value in overrides.items():
        name, scale = _field_of(key, fields)
        if name not in fields:
            known = ", ".join(sorted(fields)) or "none"
            raise ConfigError(f"{method.name}: unknown parameter {key!r}; parameters: {known}")
        coerced = _coerce(key, value, hints.get(name, Any), method.name)
        if scale is not None and isinstance(coerced, int | float) and not isinstance(coerced, bool):
            coerced = float(scale(float(coerced)))
        changes[name] = coerced
    try:
        return dataclasses.replace(config, **changes)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{method.name}: {exc}") from exc


def parse_assignments(items: list[str] | None) -> dict[str, str]:
    """Parse ``["key=value", ...]`` (the CLI's ``--set``) into a dict.

    Raises
    ------
    ConfigError
        For an item without ``=``.
    """
    out: dict[str, str] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"expected key=value, got {item!r}")
        out[key.strip()] = value.strip()
    return out


def build_map(
    method: MapMethod,
    arcs: ArcSet,
    *,
    context: MethodContext,
    config: Any | None = None,
    **overrides: Any,
) -> Map:
    """Run ``method`` on ``arcs``.

    Parameters
    ----------
    method : MapMethod
        A registered method (see ``load_registries().methods``).
    arcs : ArcSet
        The ultrasonic arc map.
    context : MethodContext
        Grid, DOI rays, readings and seed.
    config : dataclass, optional
        A complete config; the method's defaults when omitted.
    **overrides
        Parameters to change (type-checked, see :func:`configure`).
    """
    if config is None:
        config = configure(method, overrides)
    elif overrides:
        config = dataclasses.replace(config, **overrides)
    result = method.build(arcs, config, context=context)
    if not isinstance(result, Map):
        raise SonarmapError(f"method {method.name!r} returned {type(result).__name__}, not a Map")
    return result
