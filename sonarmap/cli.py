"""The ``sonarmap`` command line.

Data goes to stdout (or ``-o``), messages and progress bars to stderr. Exit
status: 0 success, 1 bad data or a failed run, 2 usage error. Errors are one
line, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Sequence
from typing import Any

from sonarmap._version import __version__
from sonarmap.errors import SonarmapError
from sonarmap.registry import Registries, load_registries, plugin_manager

__all__ = ["main"]

EPILOG = """\
examples:
  sonarmap compare                       every method on the built-in 'room' replica
  sonarmap compare curved-surface --json
  sonarmap simulate room -o room.run.npz
  sonarmap map room.run.npz --method dm --set threshold=5 -o dm.map.npz
  sonarmap evaluate dm.map.npz --run room.run.npz
  sonarmap convert room.run.npz readings.csv
  sonarmap methods --json
"""


class _Parser(argparse.ArgumentParser):
    """argparse, but usage errors are one line plus a hint, exit 2."""

    def error(self, message: str) -> Any:  # argparse's signature returns NoReturn
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _registries() -> Registries:
    blocked = [b.strip() for b in os.environ.get("SONARMAP_DISABLE_PLUGINS", "").split(",")]
    return load_registries(plugin_manager(blocked=[b for b in blocked if b]))


def _print_json(obj: Any) -> None:
    json.dump(obj, sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write("\n")


def _listing(kind: str) -> Callable[[argparse.Namespace], int]:
    def run(args: argparse.Namespace) -> int:
        reg = _registries()
        registry = getattr(reg, kind)
        rows = []
        for name in registry.names():
            item = registry[name]
            row: dict[str, Any] = {"name": name, "provider": registry.provider(name)}
            doc = (getattr(item, "description", None) or (type(item).__doc__ or "")).strip()
            row["description"] = doc.splitlines()[0] if doc else ""
            if kind == "methods":
                row["kind"] = item.kind
            if kind == "formats":
                row["suffixes"] = list(item.suffixes)
                row["kinds"] = list(item.kinds)
                row["read"] = hasattr(item, "read")
                row["write"] = hasattr(item, "write")
            rows.append(row)
        if args.json:
            _print_json(rows)
        else:
            width = max([len(r["name"]) for r in rows] + [4])
            for r in rows:
                extra = f"[{r['kind']}] " if kind == "methods" else ""
                if kind == "formats":
                    extra = f"[{' '.join(r['suffixes'])}] "
                print(f"{r['name']:<{width}}  {extra}{r['description']}")
        return 0

    return run


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for documentation and tests)."""
    parser = _Parser(
        prog="sonarmap",
        description="Build and compare 2-D maps from ultrasonic (sonar) arc maps.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"sonarmap {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for kind, help_ in (
        ("methods", "list installed map-building methods"),
        ("formats", "list installed file formats"),
        ("scenarios", "list built-in and plugin scenarios"),
    ):
        p = sub.add_parser(kind, help=help_, description=help_)
        p.add_argument("--json", action="store_true", help="print JSON to stdout")
        p.set_defaults(func=_listing(kind))
    # --- further commands register here (one _add_<name>(sub) call each) ---
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except SonarmapError as exc:
        print(f"sonarmap: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"sonarmap: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("sonarmap: interrupted", file=sys.stderr)
        return 130
