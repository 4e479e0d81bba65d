"""The feature-extractor contract, and running an extractor (:func:`extract`).

An extractor is an object with a ``name``, an ``input`` (``"arcs"``: it works
on the arcs of a run's readings; ``"map"``: on any method's map),
``default_config()`` returning a frozen dataclass, and
``extract(data, config, *, context) -> FeatureSet``. Extractors are registered
by plugins through the ``sonarmap_register_extractors`` hook
(:mod:`sonarmap.hookspecs`), exactly as map-building methods are; parameters
are set and type-checked by :func:`sonarmap.methods.configure`.

The :class:`ExtractorContext` hands every extractor the same cached arc
intersection graph (:class:`sonarmap.graph.ArcGraph`), so plugins that group
arcs by the reflector they share use the run's one graph.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, Protocol, runtime_checkable

from sonarmap.arcs import ArcSet, arcs_from_readings
from sonarmap.errors import SonarmapError
from sonarmap.features import FeatureSet
from sonarmap.grid import GridSpec
from sonarmap.maps import Map
from sonarmap.methods import ConfigError, build_map, configure
from sonarmap.readings import Readings

if TYPE_CHECKING:
    from sonarmap.graph import ArcGraph
    from sonarmap.registry import Registries
    from sonarmap.run import Run

__all__ = ["Extractor", "ExtractorContext", "extract", "run_extractor"]


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class ExtractorContext:
    """What an extractor may use besides its input.

    Attributes
    ----------
    arcs : ArcSet, optional
        The run's arcs (also given to ``"map"`` extractors when known).
    readings : Readings, optional
        The readings the arcs came from (``arcs.source`` indexes them).
    spec : GridSpec, optional
        The run's raster.
    graph : ArcGraph, optional
        The run's arc intersection graph, built on first use and cached
        (:class:`sonarmap.graph.ArcGraph`); ``None`` without arcs.
    seed : int
        Seed for extractors that sample at random (RANSAC).
    """

    arcs: ArcSet | None = None
    readings: Readings | None = None
    spec: GridSpec | None = None
    graph: ArcGraph | None = None
    seed: int = 0

    @classmethod
    def of(
        cls,
        *,
        arcs: ArcSet | None = None,
        readings: Readings | None = None,
        spec: GridSpec | None = None,
        seed: int = 0,
    ) -> ExtractorContext:
        """A context whose graph is a lazily built :class:`~sonarmap.graph.ArcGraph` of ``arcs``."""
        graph = None
        if arcs is not None:
            from sonarmap.graph import ArcGraph

            graph = ArcGraph.of(arcs)
        return cls(arcs=arcs, readings=readings, spec=spec, graph=graph, seed=seed)


@runtime_checkable
class Extractor(Protocol):
    """A way of turning arcs or a map into features."""

    @property
    def name(self) -> str:
        """Registered name, e.g. ``"hough"``."""
        ...

    @property
    def input(self) -> Literal["arcs", "map"]:
        """What :meth:`extract` takes: ``"arcs"`` (an ArcSet) or ``"map"`` (a Map)."""
        ...

    def default_config(self) -> Any:
        """The extractor's parameters with their defaults, as a frozen dataclass."""
        ...

    def extract(self, data: Any, config: Any, /, *, context: ExtractorContext) -> FeatureSet:
        """Extract features from ``data`` (an ArcSet or a Map, as :attr:`input` says)."""
        ...


def run_extractor(
    extractor: Extractor,
    data: ArcSet | Map,
    *,
    context: ExtractorContext,
    config: Any | None = None,
    **overrides: Any,
) -> FeatureSet:
    """Run ``extractor`` on ``data`` (which must be what it declares as input).

    Raises
    ------
    SonarmapError
        If ``data`` is of the wrong kind or the extractor returns something else
        than a :class:`FeatureSet`.
    """
    want = ArcSet if extractor.input == "arcs" else Map
    if not isinstance(data, want):
        raise SonarmapError(
            f"extractor {extractor.name!r} works on {extractor.input}, got {type(data).__name__}"
        )
    if config is None:
        config = configure(extractor, overrides)  # type: ignore[arg-type]
    elif overrides:
        config = dataclasses.replace(config, **overrides)
    try:
        result = extractor.extract(data, config, context=context)
    except SonarmapError:
        raise
    except Exception as exc:  # a plugin's bug: one line naming the extractor, no traceback
        raise SonarmapError(
            f"extractor {extractor.name!r} failed: {type(exc).__name__}: {exc}"
        ) from exc
    if not isinstance(result, FeatureSet):
        raise SonarmapError(
            f"extractor {extractor.name!r} returned {type(result).__name__}, not a FeatureSet"
        )
    return result


def extract(
    source: Run | ArcSet | Map,
    extractor: str | Extractor = "hough",
    *,
    from_map: str | None = None,
    registries: Registries | None = None,
    context: ExtractorContext | None = None,
    config: Any | None = None,
    method_params: Mapping[str, Any] | None = None,
    **params: Any,
) -> FeatureSet:
    """Extract features from a run, arcs or a map.

    Parameters
    ----------
    source : Run, ArcSet or Map
        A run gives its arcs to an ``"arcs"`` extractor, or its ``from_map``
        method's map to a ``"map"`` extractor.
    extractor : str or Extractor
        A registered name (see ``load_registries().extractors``) or the object.
    from_map : str, optional
        The method whose map a ``"map"`` extractor runs on, when ``source`` is
        a run (built with the run's parameters for that method and ``method_params``).
    registries : Registries, optional
        Where names are looked up; :func:`sonarmap.load_registries` by default.
    context : ExtractorContext, optional
        Built from ``source`` when omitted.
    config : dataclass, optional
        A complete extractor config.
    method_params : mapping, optional
        Overrides for the ``from_map`` method.
    **params
        Extractor parameters (type-checked).

    Examples
    --------
    >>> import numpy as np, sonarmap as sm
    >>> from sonarmap.features import Segments
    >>> class Ends:  # a one-off extractor: one segment through the map's extreme points
    ...     name, input = "ends", "map"
    ...     def default_config(self):
    ...         return None
    ...     def extract(self, m, config, *, context):
    ...         p = m.points()
    ...         seg = Segments.from_endpoints(p[:1], p[-1:])
    ...         prov = sm.FeatureProvenance(extractor=self.name, source="map", support="none")
    ...         return sm.FeatureSet(provenance=prov, segments=seg)
    >>> m = sm.Map(coords=[[0, 1], [1, 1], [2, 1]], provenance=sm.Provenance(method="demo"))
    >>> fs = sm.extract(m, Ends())
    >>> fs.segments.rho.tolist()
    [1.0]
    """
    from sonarmap.run import Run

    if isinstance(extractor, str):
        if registries is None:
            from sonarmap.registry import load_registries

            registries = load_registries()
        ex: Extractor = registries.extractors[extractor]
    else:
        ex = extractor
    if config is None and ex.default_config() is not None:
        config = configure(ex, params)  # type: ignore[arg-type]
    elif params:
        raise ConfigError(f"{ex.name}: pass either config or parameters, not both")
    data: ArcSet | Map
    if isinstance(source, Run):
        arcs = arcs_from_readings(source.readings)
        if context is None:
            context = ExtractorContext.of(arcs=arcs, readings=source.readings, spec=source.grid)
        if ex.input == "arcs":
            if from_map is not None:
                raise ConfigError(f"extractor {ex.name!r} works on arcs; it takes no map")
            data = arcs
        else:
            if from_map is None:
                raise ConfigError(
                    f"extractor {ex.name!r} works on a map: name the method that builds it "
                    "(from_map=..., --from-map METHOD)"
                )
            from sonarmap.compare import context_for

            if registries is None:
                from sonarmap.registry import load_registries

                registries = load_registries()
            method = registries.methods[from_map]
            given = {**source.methods.get(method.name, {}), **(method_params or {})}
            mconfig = configure(method, given)
            data = build_map(method, arcs, context=context_for(source), config=mconfig)
    else:
        if from_map is not None:
            raise ConfigError("from_map needs a run as the source")
        data = source
        if context is None:
            arcs_ = source if isinstance(source, ArcSet) else None
            spec = source.spec if isinstance(source, Map) else None
            context = ExtractorContext.of(arcs=arcs_, spec=spec)
    return run_extractor(ex, data, context=context, config=config)
