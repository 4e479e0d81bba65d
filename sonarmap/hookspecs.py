"""Hook specifications: every way a plugin can extend sonarmap.

Plugins implement these with ``@sonarmap.hookimpl`` and register a module (or
object) under the ``sonarmap`` entry point group. Hooks are called with keyword
arguments only; an implementation may accept a subset of a hook's parameters,
so parameters can be added later without breaking plugins. Hooks declare what
exists; the core decides when to use it (building a map is a plain method call).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pluggy

if TYPE_CHECKING:
    from sonarmap.registry import (
        ExtractorRegistry,
        FormatRegistry,
        MethodRegistry,
        ScenarioRegistry,
    )

__all__ = ["PROJECT", "hookimpl", "hookspec"]

PROJECT = "sonarmap"  #: pluggy project name and entry point group

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def sonarmap_register_methods(methods: MethodRegistry) -> None:
    """Register map-building methods.

    Called once per :func:`sonarmap.load_registries` call, for every plugin.

    Parameters
    ----------
    methods : MethodRegistry
        Call ``methods.add(method)`` for each :class:`~sonarmap.MapMethod` this
        plugin provides. Names are unique across all plugins.
    """


@hookspec
def sonarmap_register_formats(formats: FormatRegistry) -> None:
    """Register file formats (readers and writers).

    Called once per :func:`sonarmap.load_registries` call, for every plugin.

    Parameters
    ----------
    formats : FormatRegistry
        Call ``formats.add(fmt)`` for each :class:`~sonarmap.io.Format`.
    """


@hookspec
def sonarmap_register_scenarios(scenarios: ScenarioRegistry) -> None:
    """Register named simulation scenarios.

    Called once per :func:`sonarmap.load_registries` call, for every plugin.

    Parameters
    ----------
    scenarios : ScenarioRegistry
        Call ``scenarios.add(scenario)`` for each scenario (an object with a
        ``name`` and a ``description``).
    """


@hookspec
def sonarmap_register_extractors(extractors: ExtractorRegistry) -> None:
    """Register feature extractors (walls, corners, edges, cylinders).

    Called once per :func:`sonarmap.load_registries` call, for every plugin.

    Parameters
    ----------
    extractors : ExtractorRegistry
        Call ``extractors.add(extractor)`` for each :class:`~sonarmap.extractors.Extractor`
        this plugin provides. Names are unique across all plugins.
    """
