"""The command line as a user meets it (issue 18): subprocess runs with exit codes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest


def sonarmap(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """Run ``python -m sonarmap ARGS`` as a user would, stdout and stderr captured."""
    env = {**os.environ, "PYTHONWARNINGS": "error::DeprecationWarning"}
    return subprocess.run(
        [sys.executable, "-m", "sonarmap", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=300,
        check=False,
    )


# ----------------------------------------------------------------- item 7: --methods
def test_methods_comma_list_before_the_scenario() -> None:
    out = sonarmap("compare", "--methods", "dm,pm", "corner-90", "--repeats", "1", "--json")
    assert out.returncode == 0, out.stderr
    rows = json.loads(out.stdout)
    assert [r["method"] for r in rows] == ["dm", "pm"]
    assert "corner-90" in out.stderr  # the scenario was read as the scenario, not a method


def test_methods_after_the_scenario() -> None:
    out = sonarmap("compare", "corner-90", "--methods", "tbf", "--repeats", "1", "--json")
    assert out.returncode == 0, out.stderr
    assert [r["method"] for r in json.loads(out.stdout)] == ["tbf"]


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--methods", "dm,,pm"], "NAME[,NAME...]"),
        (["--methods", "dm,nope"], "no method named 'nope'"),
        (["--methods", "dm", "pm"], "unrecognized arguments"),  # two positionals
    ],
)
def test_methods_bad_lists_are_usage_errors(args: list[str], needle: str) -> None:
    out = sonarmap("compare", "corner-90", *args)
    assert out.returncode == 2
    assert needle in out.stderr
    assert out.stdout == ""
    assert "Traceback" not in out.stderr


def test_compare_help_documents_the_comma_list() -> None:
    out = sonarmap("compare", "--help")
    assert out.returncode == 0
    assert "--methods dm,pm" in out.stdout
