"""The exceptions sonarmap raises.

Every error sonarmap raises on purpose derives from :class:`SonarmapError`; the
command line turns any of them into one line on stderr and exit status 1, or 2
for a :class:`UsageError` (the command asked for something that cannot be: an
unknown name, a parameter out of its range, a bad option value).
"""

from __future__ import annotations

__all__ = [
    "FormatError",
    "GridError",
    "PluginLoadError",
    "ReadingsError",
    "RegistryError",
    "ScenarioError",
    "SonarmapError",
    "UnknownNameError",
    "UnknownScenarioError",
    "UsageError",
]


class SonarmapError(Exception):
    """Root of every error sonarmap raises on purpose."""


class UsageError(SonarmapError, ValueError):
    """The caller asked for something impossible (exit status 2 on the command line)."""


class ReadingsError(SonarmapError, ValueError):
    """Sensor readings or a sensor array are malformed (wrong shape, impossible value)."""


class ScenarioError(SonarmapError, ValueError):
    """A scenario file or mapping is invalid; the message names the file and the key."""


class GridError(SonarmapError, ValueError):
    """A grid specification is impossible (the message names the field)."""


class FormatError(SonarmapError, ValueError):
    """A file cannot be read or written; the message starts ``path:line:`` (or ``path:``)."""


class RegistryError(SonarmapError):
    """A plugin registration is invalid, e.g. two plugins claim the same name."""


class UnknownNameError(RegistryError, UsageError, KeyError):
    """No method, format or scenario of that name is installed."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class PluginLoadError(RegistryError):
    """A plugin's entry point failed to import or to register."""


class UnknownScenarioError(ScenarioError, UsageError):
    """No scenario of that name is registered and no such file exists."""
