"""The how-to plugins, installed from the text of the docs into a fresh venv and run (issue 18).

Each how-to holds a complete package as code blocks whose first line is ``# file: NAME``. The
test writes them out, installs the package with pip into a new virtual environment (the suite's
own environment is untouched; the new one sees the suite's packages through a ``.pth`` file, so
``--no-deps`` suffices), and runs the plugin from the command line of that environment.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.slow  # two pip installs and a dozen CLI runs (in 3 processes)


def _files(doc: str) -> dict[str, str]:
    text = (ROOT / "docs" / "howto" / doc).read_text(encoding="utf-8")
    blocks = re.findall(r"```(?:python|toml)\n# file: (\S+)\n(.*?)```", text, flags=re.S)
    return dict(blocks)


@pytest.fixture(scope="module")
def venv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv with both how-to packages pip-installed from the doc text."""
    root = tmp_path_factory.mktemp("howtos")
    env = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env)], check=True)
    python = env / "bin" / "python"
    site = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True, text=True, check=True,
    ).stdout.strip()  # fmt: skip
    suite = sysconfig.get_paths()["purelib"]  # numpy, sonarmap (editable) and pip come from here
    (Path(site) / "_suite.pth").write_text(f"import site; site.addsitedir({suite!r})\n")
    for doc in ("write-a-method.md", "write-a-format.md"):
        package = root / doc.removesuffix(".md")
        package.mkdir()
        files = _files(doc)
        assert "pyproject.toml" in files and len(files) == 2, sorted(files)
        for name, code in files.items():
            (package / name).write_text(code, encoding="utf-8")
        done = subprocess.run(
            [str(python), "-m", "pip", "install", "--no-deps", "-q", str(package.resolve())],
            capture_output=True, text=True, check=False,
        )  # fmt: skip
        assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    return env


def _sonarmap(env: Path, *steps: list[str], cwd: Path) -> list[subprocess.CompletedProcess[str]]:
    """Run ``sonarmap STEP`` for each step, in order, in one process of the venv ``env``.

    The steps run in that interpreter through tests/in_process.py (the exit status, stdout and
    stderr ``python -m sonarmap STEP`` would give), so the plugins are the venv's, found by its
    entry points, and the interpreter starts once rather than once per step.
    """
    code = (
        "import json, sys\n"
        f"sys.path.insert(0, {str(Path(__file__).resolve().parents[1])!r})\n"
        "from in_process import run_cli\n"
        "print(json.dumps([vars(run_cli(*step)) for step in json.loads(sys.argv[1])]))\n"
    )
    done = subprocess.run(
        [str(env / "bin" / "python"), "-c", code, json.dumps(steps)],
        capture_output=True, text=True, cwd=cwd, check=False, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    return [subprocess.CompletedProcess(**r) for r in json.loads(done.stdout)]


def test_the_suite_environment_is_untouched(venv: Path) -> None:
    import importlib.util

    assert importlib.util.find_spec("sonarmap_majority") is None
    assert importlib.util.find_spec("sonarmap_sonarlog") is None


def test_method_howto_runs_from_compare(venv: Path, tmp_path: Path) -> None:
    listing, table, bad = _sonarmap(
        venv,
        ["methods", "--json"],
        ["compare", "corner-90", "--methods", "majority,vt", "--repeats", "1", "--json"],
        ["map", "corner-90", "--method", "majority", "--set", "fraction=2", "-o", "m.map.npz"],
        cwd=tmp_path,
    )
    assert listing.returncode == 0, listing.stderr
    row = next(r for r in json.loads(listing.stdout) if r["name"] == "majority")
    assert row["provider"] and row["description"].startswith("Majority voting")
    assert table.returncode == 0, table.stderr
    rows = {r["method"]: r for r in json.loads(table.stdout)}
    assert rows["majority"]["params"] == {"fraction": 0.5}  # a plugin default, shown in force
    assert rows["majority"]["n_points"] > 0 and rows["majority"]["mae_m"] is not None
    assert bad.returncode == 2 and "fraction must be in [0, 1]" in bad.stderr


def test_format_howto_round_trips_and_runs_from_convert(venv: Path, tmp_path: Path) -> None:
    (tmp_path / "bad.sonarlog").write_text("# sonarlog 1\n# sensors: {}\n# t_s\n")
    steps = [
        ["simulate", "corner-90", "-o", "corner.run.npz"],
        ["convert", "corner.run.npz", "corner.sonarlog"],
        ["convert", "corner.sonarlog", "corner.csv"],
        ["convert", "corner.run.npz", "direct.csv"],
    ]
    listing, *outs, table, bad = _sonarmap(
        venv,
        ["formats"],
        *steps,
        ["compare", "corner.sonarlog", "--methods", "dm,pm", "--repeats", "1"],
        ["convert", "bad.sonarlog", "bad.csv"],
        cwd=tmp_path,
    )
    assert listing.returncode == 0
    assert re.search(r"^sonarlog +\[\.sonarlog\] Sonar readings as text", listing.stdout, re.M)
    for step, out in zip(steps, outs, strict=True):
        assert out.returncode == 0, (step, out.stderr)
    # the readings that went through the plugin are the readings that did not
    code = (
        "import sonarmap as sm, numpy as np\n"
        "a, b = sm.read('corner.csv'), sm.read('direct.csv')\n"
        "assert len(a) == len(b) > 0\n"
        "for f in ('t', 'tx', 'rx', 'pose', 'tx_pose', 'rx_pose'):\n"
        "    np.testing.assert_allclose(getattr(a, f), getattr(b, f), atol=1e-9)\n"
        "np.testing.assert_array_equal(np.isinf(a.path), np.isinf(b.path))\n"
        "ok = np.isfinite(b.path)\n"
        "np.testing.assert_allclose(a.path[ok], b.path[ok])\n"
        "print(len(a))\n"
    )
    check = subprocess.run([str(venv / "bin" / "python"), "-c", code], capture_output=True,
                           text=True, cwd=tmp_path, check=False)  # fmt: skip
    assert check.returncode == 0, check.stderr
    assert table.returncode == 0, table.stderr
    assert "no reference profile" in table.stdout
    assert bad.returncode == 1 and bad.stderr.startswith("sonarmap: error: bad.sonarlog:1:")
