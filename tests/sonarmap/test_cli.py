"""The command line skeleton: help, version, listings, exit codes."""

from __future__ import annotations

import json

import pytest

import sonarmap
from sonarmap.cli import main


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"sonarmap {sonarmap.__version__}"


def test_help_lists_the_commands(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for command in ("methods", "formats", "scenarios"):
        assert command in out


@pytest.mark.parametrize("argv", [[], ["nonsense"], ["methods", "--bogus"]])
def test_usage_errors_exit_2_with_one_line(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("sonarmap") and "error:" in err[-1]


@pytest.mark.parametrize("kind", ["methods", "formats", "scenarios"])
def test_listings_as_json_go_to_stdout(kind, capsys):
    assert main([kind, "--json"]) == 0
    captured = capsys.readouterr()
    rows = json.loads(captured.out)
    assert isinstance(rows, list)
    for row in rows:
        assert {"name", "provider", "description"} <= set(row)
    assert captured.err == ""


def test_a_closed_stdout_pipe_ends_quietly():
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-m", "sonarmap", "compare", "curved-surface", "--json", "--repeats", "1"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip
    assert proc.stdout is not None
    proc.stdout.close()  # the reader goes away before the table is written, like `| head -0`
    _, err = proc.communicate(timeout=120)
    assert proc.returncode in (0, 1)
    assert b"error" not in err and b"Traceback" not in err  # nothing to report: the reader left
