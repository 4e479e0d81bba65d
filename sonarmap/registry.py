"""Typed registries and the plugin manager.

Built-in methods, formats and scenarios register through the project's own
``sonarmap`` entry points exactly like third-party plugins, so one code path
loads everything. Loading is explicit (:func:`load_registries`); importing
sonarmap has no side effects.
"""

from __future__ import annotations

import importlib.metadata
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any, Generic, Protocol, TypeVar

import pluggy

from sonarmap import hookspecs
from sonarmap.errors import PluginLoadError, RegistryError, UnknownNameError
from sonarmap.hookspecs import PROJECT

__all__ = [
    "ExtractorRegistry",
    "FormatRegistry",
    "MethodRegistry",
    "Registries",
    "Registry",
    "ScenarioRegistry",
    "load_registries",
    "plugin_manager",
]


class _Named(Protocol):
    @property
    def name(self) -> str: ...


T = TypeVar("T", bound=_Named)


class Registry(Generic[T]):
    """A write-once mapping of names to plugin-provided objects.

    Parameters
    ----------
    kind : str
        What the registry holds, for messages (``"method"``, ``"format"``...).
    """

    def __init__(self, kind: str) -> None:
        self._kind = kind
        self._items: dict[str, T] = {}
        self._providers: dict[str, str] = {}
        self._current_provider = "<direct>"

    def add(self, item: T) -> None:
        """Register ``item`` under ``item.name``.

        Raises
        ------
        RegistryError
            If the name is not an identifier-like string or is already taken
            (the message names both providers).
        """
        name = item.name
        if not isinstance(name, str) or not name.replace("-", "_").isidentifier():
            raise RegistryError(
                f"{self._kind} name {name!r} (from {self._current_provider}) is invalid"
            )
        if name in self._items:
            raise RegistryError(
                f"{self._kind} {name!r} is registered twice: by {self._providers[name]} "
                f"and by {self._current_provider}"
            )
        self._items[name] = item
        self._providers[name] = self._current_provider

    def __getitem__(self, name: str) -> T:
        try:
            return self._items[name]
        except KeyError:
            known = ", ".join(sorted(self._items)) or "none installed"
            raise UnknownNameError(
                f"no {self._kind} named {name!r}; choose from: {known}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(sorted(self._items))

    def __len__(self) -> int:
        return len(self._items)

    def names(self) -> list[str]:
        """Registered names, sorted."""
        return sorted(self._items)

    def values(self) -> list[T]:
        """Registered objects, sorted by name."""
        return [self._items[n] for n in self.names()]

    def provider(self, name: str) -> str:
        """The plugin that registered ``name``."""
        self[name]
        return self._providers[name]


class MethodRegistry(Registry[Any]):
    """Registry of map-building methods (:class:`sonarmap.MapMethod`)."""

    def __init__(self) -> None:
        super().__init__("method")


class FormatRegistry(Registry[Any]):
    """Registry of file formats (:class:`sonarmap.io.Format`)."""

    def __init__(self) -> None:
        super().__init__("format")

    def for_suffix(self, suffix: str, *, mode: str) -> list[Any]:
        """Formats claiming ``suffix`` (with the dot) that can ``mode`` ("read" or "write")."""
        s = suffix.lower()
        return [f for f in self.values() if s in f.suffixes and hasattr(f, mode)]


class ScenarioRegistry(Registry[Any]):
    """Registry of named simulation scenarios."""

    def __init__(self) -> None:
        super().__init__("scenario")


class ExtractorRegistry(Registry[Any]):
    """Registry of feature extractors (:class:`sonarmap.extractors.Extractor`)."""

    def __init__(self) -> None:
        super().__init__("extractor")


@dataclass(frozen=True, slots=True, kw_only=True)
class Registries:
    """Everything the installed plugins provide."""

    methods: MethodRegistry
    formats: FormatRegistry
    scenarios: ScenarioRegistry
    plugins: tuple[str, ...]
    extractors: ExtractorRegistry = field(default_factory=ExtractorRegistry)


def plugin_manager(
    *, entry_points: bool = True, blocked: Iterable[str] = (), plugins: Iterable[Any] = ()
) -> pluggy.PluginManager:
    """A plugin manager with sonarmap's hooks and the installed plugins.

    Parameters
    ----------
    entry_points : bool
        Load every entry point of the ``sonarmap`` group.
    blocked : iterable of str
        Entry point names not to load.
    plugins : iterable
        Extra plugin objects or modules to register (e.g. in tests).

    Raises
    ------
    PluginLoadError
        If an entry point fails to import or registers a hook that does not exist;
        the message names the entry point.
    """
    pm = pluggy.PluginManager(PROJECT)
    pm.add_hookspecs(hookspecs)
    blocked = set(blocked)
    for name in blocked:
        pm.set_blocked(name)
    if entry_points:
        eps = sorted(importlib.metadata.entry_points(group=PROJECT), key=lambda e: e.name)
        seen: dict[str, str] = {}
        for ep in eps:
            if ep.name in blocked:
                continue
            dist = ep.dist.name if ep.dist is not None else "?"
            if ep.name in seen and seen[ep.name] != ep.value:
                raise PluginLoadError(
                    f"plugin name {ep.name!r} is claimed by two entry points: "
                    f"{seen[ep.name]!r} and {ep.value!r} (from {dist})"
                )
            if ep.name in seen:
                continue
            seen[ep.name] = ep.value
            try:
                obj = ep.load()
            except Exception as exc:
                raise PluginLoadError(
                    f"plugin {ep.name!r} ({ep.value}, from {dist}) failed to import: "
                    f"{type(exc).__name__}: {exc}"
                ) from exc
            try:
                pm.register(obj, name=ep.name)
            except ValueError as exc:
                raise PluginLoadError(
                    f"plugin {ep.name!r} ({ep.value}) failed to register: {exc}"
                ) from exc
    for obj in plugins:
        pm.register(obj)
    try:
        pm.check_pending()
    except pluggy.PluginValidationError as exc:
        raise PluginLoadError(f"plugin {exc.plugin!r} implements an unknown hook: {exc}") from exc
    return pm


def load_registries(pm: pluggy.PluginManager | None = None) -> Registries:
    """Ask every plugin to register its methods, formats, scenarios and extractors.

    Parameters
    ----------
    pm : pluggy.PluginManager, optional
        Defaults to :func:`plugin_manager` with all entry points.

    Raises
    ------
    RegistryError
        On a duplicate name (naming both providers).
    PluginLoadError
        If a plugin's hook raises.
    """
    pm = pm or plugin_manager()
    methods, formats, scenarios = MethodRegistry(), FormatRegistry(), ScenarioRegistry()
    extractors = ExtractorRegistry()
    calls: tuple[tuple[str, str, Registry[Any]], ...] = (
        ("sonarmap_register_methods", "methods", methods),
        ("sonarmap_register_formats", "formats", formats),
        ("sonarmap_register_scenarios", "scenarios", scenarios),
        ("sonarmap_register_extractors", "extractors", extractors),
    )
    for hook, arg, registry in calls:
        # Call each implementation ourselves (in registration order) so that a
        # duplicate name can be blamed on the plugin that registered it.
        for impl in getattr(pm.hook, hook).get_hookimpls():
            registry._current_provider = f"plugin {impl.plugin_name!r}"
            kwargs = {arg: registry} if arg in impl.argnames else {}
            try:
                impl.function(**kwargs)
            except RegistryError:
                raise
            except Exception as exc:
                raise PluginLoadError(
                    f"plugin {impl.plugin_name!r} failed in {hook}: {type(exc).__name__}: {exc}"
                ) from exc
            finally:
                registry._current_provider = "<direct>"
    names = [pm.get_name(p) or repr(p) for p in pm.get_plugins()]
    return Registries(
        methods=methods,
        formats=formats,
        scenarios=scenarios,
        plugins=tuple(sorted(names)),
        extractors=extractors,
    )
