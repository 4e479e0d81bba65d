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
    "UnknownFormatError",
    "UnknownNameError",
    "UnknownScenarioError",
    "UsageError",
]


#: Longest word (a run of non-blank characters) an error message keeps whole; longer ones
#: (a 200 kB field echoed from a corrupt file) keep their first :data:`KEEP_CHARS`.
LONG_WORD, KEEP_CHARS = 200, 60


def _cut_long_words(message: str) -> str:
    words = message.split(" ")
    for i, word in enumerate(words[1:], start=1):  # the first word is the path: keep it
        if len(word) > LONG_WORD:
            words[i] = f"{word[:KEEP_CHARS]}...({len(word)} characters)"
    return " ".join(words)


class SonarmapError(Exception):
    """Root of every error sonarmap raises on purpose.

    Its message is one line: newlines become spaces and any word longer than
    :data:`LONG_WORD` characters (but the first, usually the path) is cut.
    """

    def __init__(self, *args: object) -> None:
        if args and isinstance(args[0], str):
            text = " ".join(args[0].splitlines())
            args = (_cut_long_words(text) if len(text) > LONG_WORD else text, *args[1:])
        super().__init__(*args)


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


class UnknownFormatError(FormatError, UsageError):
    """No installed format reads or writes this suffix, or the format name is unknown."""
