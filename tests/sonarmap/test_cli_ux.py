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


# ----------------------------------------------------------------- item 9: the README tour
ROOT = Path(__file__).resolve().parents[2]


def _tour_lines() -> list[str]:
    import re

    text = (ROOT / "README.md").read_text(encoding="utf-8")
    tour = text.split("## A tour", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```sh\n(.*?)```", tour, flags=re.S)
    return [line for block in blocks for line in block.splitlines() if line.strip()]


def test_readme_tour_names_the_ros_extra_before_any_bag() -> None:
    lines = _tour_lines()
    bag = [k for k, line in enumerate(lines) if any(s in line for s in (".db3", ".bag", ".mcap"))]
    assert bag, "the tour converts to a bag"
    extra = next(k for k, line in enumerate(lines) if "'.[ros]'" in line)
    assert extra < min(bag)


def test_readme_tour_conversion_runs_in_the_core_install(tmp_path: Path) -> None:
    """The tour's simulate-and-convert line, as written, with the core dependencies only."""
    line = next(x for x in _tour_lines() if x.startswith("sonarmap simulate"))
    assert ".csv" in line  # the core-only conversion
    for command in line.split("&&"):
        words = command.split()
        assert words[0] == "sonarmap"
        code = (
            "import sys; sys.modules['rosbags'] = None  # as if the ros extra were missing\n"
            "from sonarmap.cli import main; sys.exit(main(sys.argv[1:]))"
        )
        out = subprocess.run(
            [sys.executable, "-c", code, *words[1:]],
            capture_output=True,
            text=True,
            cwd=tmp_path,
            timeout=300,
            check=False,
        )
        assert out.returncode == 0, out.stderr
    assert (tmp_path / "room.csv").stat().st_size > 0
    # ... and without the extra, the bag line fails in one line naming it
    code = (
        "import sys; sys.modules['rosbags'] = None\n"
        "from sonarmap.cli import main; sys.exit(main(['convert', 'room.run.npz', 'room.db3']))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, check=False
    )
    assert out.returncode == 1
    assert "sonarmap[ros]" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "room.db3").exists()
