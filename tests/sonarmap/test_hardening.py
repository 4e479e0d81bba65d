"""Issue 11: no input crashes the command line, overwrites data, or exhausts the machine.

Every probe of the issue runs here once per session as ``sonarmap ARGS`` in its own
directory, and each test checks its run: the exit status, exactly one line on
stderr (no traceback, no warning), no output left behind, and every file that
was there before byte for byte as it was. The probes run in the test process
(tests/in_process.py: what ``python -m sonarmap`` would answer, warnings and
tracebacks included); the few in ``IN_A_PROCESS``, one of each kind, also run
as a separate ``python -m sonarmap`` process under ``PYTHONWARNINGS=default``
and are checked the same way.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from in_process import run_cli
from simulated import simulated

import sonarmap as sm
from sonarmap import io
from sonarmap.budget import BudgetError, set_limits
from sonarmap.errors import GridError, ReadingsError, ScenarioError

CURVED = Path(sm.__file__).parent / "sim" / "scenarios" / "curved-surface.toml"
STRAIGHT = (
    'kind = "straight"\nstart = [-0.75, 0.0]\nend = [0.75, 0.0]\nstep_m = 0.025\nheading_deg = 90.0'
)


def _curved(*pairs: tuple[str, str]) -> str:
    text = CURVED.read_text()
    for old, new in pairs:
        assert old in text, old
        text = text.replace(old, new)
    return text


def _rotate(lo: str, hi: str, step: str = "1.0") -> tuple[str, str]:
    return STRAIGHT, (
        f'kind = "rotate"\nposition = [0.0, 0.0]\nfrom_deg = {lo}\nto_deg = {hi}\nstep_deg = {step}'
    )


_SENSORS_300 = ", ".join(
    f"{{x = 0.2, y = 0.0, heading_deg = {-60 + 120 * i / 299:.4f}}}" for i in range(300)
)
_WALL_FOLLOW_INSIDE = """name = "inside"
[environment]
surfaces = ["POLYGON ((0 0, 4 0, 4 4, 0 4, 0 0))"]
[motion]
kind = "wall-follow"
start = [0.1, 2.0]
heading_deg = 90.0
"""

SCENARIOS = {
    "nan-in-wkt": _curved(("LINESTRING (-1.6000 1.0987", "LINESTRING (NaN 1.0987")),
    "nan-in-polygon": _curved(
        ('surfaces = ["LINESTRING', 'surfaces = ["POLYGON ((0 2, 1 2, nan 3, 0 2))", "LINESTRING')
    ),
    "rotate-1e300": _curved(_rotate("-1e300", "1e300")),
    "step-deg-1e-9": _curved(_rotate("0.0", "360.0", "1e-9")),
    "step-deg-budget": _curved(_rotate("0.0", "3600.0", "0.001")),
    "step-m-1e-9": _curved(("step_m = 0.025", "step_m = 1e-9")),
    "step-m-budget": _curved(
        ("step_m = 0.025", "step_m = 0.0001"), ("end = [0.75, 0.0]", "end = [2000.0, 0.0]")
    ),
    "facet-1e-7": _curved(("roughness_deg = 8.0", "roughness_deg = 8.0\nfacet_m = 1e-7")),
    "wall-2000-km": _curved(
        ('surfaces = ["LINESTRING', 'surfaces = ["LINESTRING (-1e6 3, 1e6 3)", "LINESTRING')
    ),
    "300-sensors": _curved(('preset = "nomad200-front5"', f"sensors = [{_SENSORS_300}]")),
    "heading-1e300": _curved(("heading_deg = 90.0", "heading_deg = 1e300")),
    "resolution-1e6": _curved(("resolution_m = 0.01", "resolution_m = 1e6")),
    "inside-a-wall": _WALL_FOLLOW_INSIDE,
}


@dataclass
class Case:
    """One probe: files to create, the command, what it must do."""

    argv: list[str]
    code: int
    needle: str
    files: dict[str, bytes | str] = field(default_factory=dict)
    stderr_lines: int = 1
    must_not_exist: tuple[str, ...] = ()
    result: subprocess.CompletedProcess[str] | None = None
    dir: Path | None = None


def _native_with(header_edit: Callable[[dict], None], base: Path) -> bytes:
    """A copy of the native file ``base`` with its JSON header edited."""
    out = Path(str(base) + ".edit.npz")
    with zipfile.ZipFile(base) as zin, zipfile.ZipFile(out, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "header.npy":
                arr = np.load(__import__("io").BytesIO(data))
                head = json.loads(bytes(arr).decode())
                header_edit(head)
                buf = __import__("io").BytesIO()
                np.save(buf, np.frombuffer(json.dumps(head).encode(), dtype=np.uint8))
                data = buf.getvalue()
            zout.writestr(item, data)
    content = out.read_bytes()
    out.unlink()
    return content


def _native_with_array(name: str, change: Callable[[np.ndarray], np.ndarray], base: Path) -> bytes:
    members = dict(np.load(base))
    members[name] = change(members[name])
    out = Path(str(base) + ".arr.npz")
    np.savez(out, **members)
    content = out.read_bytes()
    out.unlink()
    return content


def _set(path: list[str], value: object) -> Callable[[dict], None]:
    def edit(head: dict) -> None:
        d = head
        for k in path[:-1]:
            d = d[k]
        d[path[-1]] = value

    return edit


@pytest.fixture(scope="session")
def base_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    """A run and a map of the curved surface (native, ROS map_server, CSV)."""
    d = tmp_path_factory.mktemp("base")
    run = simulated("curved-surface")
    io.write(run, d / "c.run.npz")
    arcs = sm.arcs_from_readings(run.readings)
    reg = sm.load_registries()
    from sonarmap.compare import context_for

    built = sm.build_map(reg.methods["vt"], arcs, context=context_for(run))
    io.write(built, d / "m.map.npz")
    io.write(built, d / "victim.yaml")
    io.write(run.readings, d / "c.csv")
    files = {p.name: p.read_bytes() for p in d.iterdir()}
    files["tx_pose.run.npz"] = _native_with_array(
        "readings/tx_pose", lambda a: np.full_like(a, -1e300), d / "c.run.npz"
    )
    files["freq.run.npz"] = _native_with(
        _set(["run", "readings", "sensors", "transducer", "frequency"], ""), d / "c.run.npz"
    )
    files["origin.map.npz"] = _native_with(
        _set(["map", "spec", "origin"], [2**70, 0]), d / "m.map.npz"
    )
    return files


def _cases(base: dict[str, bytes]) -> dict[str, Case]:
    run, csv_lines = "c.run.npz", base["c.csv"].decode().splitlines(keepends=True)
    cases: dict[str, Case] = {}
    # 1. data loss: the output's image is the input's image (and other clashes)
    cases["1-yaml-image-is-the-input"] = Case(
        ["convert", "in.yaml", "victim.yaml"],
        1,
        "refusing to overwrite",
        {"in.yaml": base["victim.yaml"], "victim.pgm": base["victim.pgm"]},
    )
    cases["1-same-file"] = Case(["convert", run, run], 1, "refusing to overwrite the input file")
    cases["1-symlinked-output"] = Case(
        ["convert", run, "link.run.npz"], 1, "refusing to overwrite", {"@link.run.npz": run}
    )
    # 3. scenario files: one line, exit 1, naming the file and the key or the budget
    needles = {
        "nan-in-wkt": "environment.surfaces[0]: has a NaN",
        "nan-in-polygon": "environment.surfaces[0]: has a NaN",
        "rotate-1e300": "motion.from_deg: must be >= -3600",
        "step-deg-1e-9": "motion.step_deg: must be >= 0.001",
        "step-deg-budget": "simulating 'curved-surface' (3.6e+06 poses",
        "step-m-1e-9": "motion.step_m: must be >= 0.0001",
        "step-m-budget": "simulating 'curved-surface' (2e+07 poses",
        "facet-1e-7": "physics.facet_m: must be >= 0.0001",
        "wall-2000-km": "simulating 'curved-surface' (61 poses, 1.52e+03 readings, 1e+08 echo",
        "300-sensors": "simulating 'curved-surface' (61 poses, 5.49e+06 readings",
        "heading-1e300": "motion.heading_deg: must be <= 3600",
        "resolution-1e6": "grid.resolution_m: must be <= 1",
        "inside-a-wall": "inside.toml: motion: wall following failed",
    }
    for name, text in SCENARIOS.items():
        toml = "inside.toml" if name == "inside-a-wall" else f"{name}.toml"
        needle = needles[name] if name == "inside-a-wall" else f"{toml}: {needles[name]}"
        cases[f"3-{name}"] = Case(
            ["simulate", toml, "-o", "out.run.npz"],
            1,
            needle,
            {toml: text},
            must_not_exist=("out.run.npz",),
        )
    cases["3-method-over-the-budget"] = Case(
        ["--memory-budget", "5M", "map", run, "--method", "vt", "-o", "x.map.npz"],
        1,
        "vt: building a map (90000 cells",
        must_not_exist=("x.map.npz",),
    )
    # 4. sweep ranges
    for rng, needle in (
        ("threshold=1:inf", "must be finite numbers"),
        ("threshold=nan:3", "must be finite numbers"),
        ("threshold=1:1e308:1e-308", "more than the 1000 a sweep may take"),
        ("threshold=1:1e9", "more than the 1000 a sweep may take"),
        ("threshold=0:3", "dm: threshold must be in [1, inf), got 0"),
    ):
        cases[f"4-sweep-{rng}"] = Case(["sweep", run, "--method", "dm", "--param", rng], 2, needle)
    # 5. output suffixes and directories, checked before work
    cases["5-plot-unknown-suffix"] = Case(["plot", run, "-o", "x.unknownext"], 2, "no image format")
    cases["5-compare-figure"] = Case(
        ["compare", run, "--figure", "x.bad", "--repeats", "1"], 2, "no image format"
    )
    cases["5-sweep-figure"] = Case(
        ["sweep", run, "--method", "vt", "--param", "threshold=1:2", "--figure", "f.bad"],
        2,
        "no image format",
    )
    cases["5-map-output-suffix"] = Case(
        ["map", run, "--method", "vt", "-o", "x.unknownext"], 2, "no installed format can write"
    )
    cases["5-output-directory-missing"] = Case(
        ["map", run, "--method", "vt", "-o", "nowhere/x.map.npz"], 1, "does not exist"
    )
    cases["5-map-over-its-own-run"] = Case(
        ["map", run, "--method", "vt", "-o", run], 1, "refusing to overwrite the input file"
    )
    cases["5-simulate-output-is-a-directory"] = Case(
        ["simulate", "curved-surface", "-o", "adir.run.npz"],
        1,
        "is a directory",
        {"adir.run.npz/keep": "x"},
    )
    # 6. native header fields validated on read, naming the file
    cases["6-frequency-empty-string"] = Case(
        ["convert", "freq.run.npz", "f.csv"], 1, "freq.run.npz: ", must_not_exist=("f.csv",)
    )
    cases["6-grid-origin-2**70"] = Case(
        ["evaluate", "origin.map.npz", "--run", run], 1, "origin.map.npz: "
    )
    cases["6-tx-pose-1e300"] = Case(
        ["convert", "tx_pose.run.npz", "t.csv"], 1, "tx_pose.run.npz: ", must_not_exist=("t.csv",)
    )
    # 7. parameter ranges are usage errors naming the parameter and the range
    for method, setting, needle in (
        ("mp", "iterations=1000000", "mp: iterations must be in [1, 100]"),
        ("dm", "threshold=-1", "dm: threshold must be in [1, inf)"),
        ("dm", "threshold=0", "dm: threshold must be in [1, inf)"),
        ("vt", "threshold=-3", "vt: threshold must be in [1, inf)"),
        ("mp", "m=9", "mp: m must be in [0, 8]"),
        ("dm", "angle=inf", "dm: angle must be in"),
    ):
        cases[f"7-{method}-{setting}"] = Case(
            ["map", run, "--method", method, "--set", setting, "-o", "x.map.npz"],
            2,
            needle,
            must_not_exist=("x.map.npz",),
        )
    # 8. usage errors exit 2 before any simulation
    for name, argv, needle in (
        (
            "unknown-method",
            ["map", "curved-surface", "--method", "nope", "-o", "x.map.npz"],
            "nope",
        ),
        ("unknown-scenario", ["compare", "no-such-scenario"], "no-such-scenario"),
        ("unknown-format", ["convert", run, "x.csv", "--to", "nosuch"], "nosuch"),
        ("from-nosuch", ["convert", run, "x.csv", "--from", "nosuch"], "nosuch"),
        (
            "unknown-parameter",
            ["map", run, "--method", "vt", "--set", "colour=1", "-o", "x.map.npz"],
            "unknown parameter",
        ),
        (
            "set-without-equals",
            ["map", run, "--method", "dm", "--set", "threshold", "-o", "x.map.npz"],
            "expected key=value",
        ),
        ("repeats-0", ["compare", "curved-surface", "--repeats", "0"], "--repeats"),
        ("seed-minus-1", ["compare", "curved-surface", "--seed", "-1"], "--seed"),
        (
            "bad-methods-before-simulating",
            ["compare", "step-m-budget.toml", "--methods", "nope"],
            "nope",
        ),
        ("memory-budget", ["--memory-budget", "lots", "compare"], "--memory-budget"),
    ):
        files = {"step-m-budget.toml": SCENARIOS["step-m-budget"]} if "budget" in name else {}
        cases[f"8-{name}"] = Case(argv, 2, needle, files)
    # 9. no warning text, on success either
    cases["9-thin-cylinders"] = Case(
        ["simulate", "thin.toml", "-o", "thin.run.npz"],
        0,
        "thin (seed 0)",
        {
            "thin.toml": 'name = "thin"\n[environment]\nsurfaces = ["LINESTRING (-2 2, 2 2)"]\n'
            "cylinders = [{center = [0.0, 1.0], radius = 0.05}, "
            "{center = [0.4, 1.3], radius = 0.02}]\n"
            '[physics]\nmodel = "amplitude"\nroughness_deg = 5.0\n'
            '[motion]\nkind = "straight"\nstart = [-1.0, 0.0]\nend = [1.0, 0.0]\n'
            "step_m = 0.1\nheading_deg = 90.0\n"
        },
    )
    # 10. reader messages: PATH:LINE, words, long values cut, no temporary names
    bad_digit = [*csv_lines[:4], csv_lines[4].replace("0.0,", "\u0663,", 1), *csv_lines[5:]]
    cases["10-csv-arabic-digit"] = Case(
        ["convert", "digit.csv", "d.run.npz"],
        1,
        "digit.csv:5: column t_s: '\u0663' is not a number",
        {"digit.csv": "".join(bad_digit)},
    )
    no_mounts = csv_lines[1].replace('"mounts"', '"mountz"')
    cases["10-csv-sensors-without-mounts"] = Case(
        ["convert", "mounts.csv", "d.run.npz"],
        1,
        "mounts.csv:2: sensors: sensor array: missing key 'mounts'",
        {"mounts.csv": "".join([csv_lines[0], no_mounts, *csv_lines[2:]])},
    )
    long_line = [*csv_lines[:4], "9" * 200_000 + "x," + csv_lines[4], *csv_lines[5:]]
    cases["10-long-line-is-cut"] = Case(
        ["convert", "long.csv", "d.run.npz"], 1, "long.csv:5:", {"long.csv": "".join(long_line)}
    )
    cases["10-directory-as-output"] = Case(
        ["convert", run, "somedir.csv"], 1, "somedir.csv: is a directory", {"somedir.csv/keep": "x"}
    )
    return cases


# One probe of each exit status also runs as a real process: a data error naming a file and a
# key, a refusal over the budget (1), a usage error from argparse (2), and a success that must
# print no warning (0).
IN_A_PROCESS = ("3-nan-in-wkt", "3-step-m-budget", "8-memory-budget", "9-thin-cylinders")


def _probe_dir(root: Path, name: str, case: Case, base_files: dict[str, bytes]) -> Path:
    d = root / name.replace("/", "_").replace(":", "_").replace("=", "_")
    d.mkdir()
    for fname, content in base_files.items():
        (d / fname).write_bytes(content)
    for fname, content in case.files.items():
        if fname.startswith("@"):
            (d / fname[1:]).symlink_to(d / str(content))
            continue
        target = d / fname
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(content if isinstance(content, bytes) else content.encode())
    return d


@pytest.fixture(scope="session")
def probes(tmp_path_factory: pytest.TempPathFactory, base_files: dict[str, bytes]):
    """Run every probe in its own directory in-process; those of ``IN_A_PROCESS`` also as
    ``python -m sonarmap`` processes (started first, so they run alongside)."""
    root = tmp_path_factory.mktemp("probes")
    cases = _cases(base_files)
    env = {"SONARMAP_MEMORY_BUDGET": "4G"}
    penv = {**os.environ, **env, "PYTHONWARNINGS": "default"}
    snapshots: dict[str, dict[str, bytes]] = {}
    procs: dict[str, tuple[Case, subprocess.Popen[str]]] = {}
    again = _cases(base_files)  # the same probes, as separate objects
    for name in IN_A_PROCESS:
        case = again[name]
        case.dir = _probe_dir(root, f"process-{name}", case, base_files)
        snapshots[f"process-{name}"] = _snapshot(case.dir)
        argv = [sys.executable, "-m", "sonarmap", *case.argv]
        pipe = subprocess.PIPE
        proc = subprocess.Popen(argv, cwd=case.dir, env=penv, stdout=pipe, stderr=pipe, text=True)
        procs[name] = (case, proc)
    for name, case in cases.items():
        case.dir = _probe_dir(root, name, case, base_files)
        snapshots[name] = _snapshot(case.dir)
        case.result = run_cli(*case.argv, cwd=case.dir, env=env)
    in_a_process: dict[str, Case] = {}
    for name, (case, proc) in procs.items():
        out, err = proc.communicate(timeout=240)
        case.result = subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
        in_a_process[f"process-{name}"] = case
    return {**cases, **in_a_process}, snapshots


def _snapshot(d: Path) -> dict[str, bytes]:
    out = {}
    for p in sorted(d.rglob("*")):
        rel = str(p.relative_to(d))
        out[rel] = (
            b"<link>" + os.readlink(p).encode()
            if p.is_symlink()
            else (p.read_bytes() if p.is_file() else b"<dir>")
        )
    return out


CASE_NAMES = list(_cases({"c.csv": b"a\nb\nc\nd\ne\nf\n", "victim.yaml": b"", "victim.pgm": b""}))
assert set(IN_A_PROCESS) <= set(CASE_NAMES)


@pytest.mark.parametrize("name", CASE_NAMES + [f"process-{n}" for n in IN_A_PROCESS])
def test_probe(name: str, probes) -> None:
    cases, snapshots = probes
    case = cases[name]
    proc = case.result
    assert proc is not None
    # "... simulating ..." is progress shown when work lasts (cli.STATUS_AFTER_S), not a message
    status = re.compile(r"^\S+: (simulating|reading)( \(seed \d+\))? \.\.\.$")
    err = [line for line in proc.stderr.splitlines() if not status.match(line)]
    assert proc.returncode == case.code, proc.stderr[-2000:]
    assert len(err) == case.stderr_lines, proc.stderr[-2000:]
    line = err[0]
    assert "Traceback" not in proc.stderr and "Warning" not in proc.stderr
    assert case.needle in line, line
    if "simulating" in case.needle:
        assert "needs about" in line and "budget of" in line
    assert len(line) < 600  # long values are cut
    assert "sonarmap-tmp" not in line and "/proc/self" not in line  # no temporary names
    assert case.dir is not None
    after = _snapshot(case.dir)
    before = snapshots[name]
    if case.code != 0:
        assert after == before  # nothing written, nothing changed, no temporary left
    else:
        assert {k: v for k, v in after.items() if k in before} == before
        assert not [k for k in after if "sonarmap-tmp" in k]
    for missing in case.must_not_exist:
        assert missing not in after


# ---------------------------------------------------------------- 11. public constructors
def _readings_kwargs() -> dict:
    return {
        "sensors": sm.SensorArray.preset("nomad200-front3"),
        "t": np.zeros(2),
        "tx": np.array([0, 1]),
        "rx": np.array([0, 1]),
        "pose": np.zeros((2, 3)),
        "tx_pose": np.zeros((2, 3)),
        "rx_pose": np.zeros((2, 3)),
        "path": np.ones(2),
        "doi": np.full(2, np.nan),
    }


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"t": np.zeros(1)}, r"same number of rows; got t 1, tx 2"),
        ({"path": np.array([1j, 2j])}, "path must hold real numbers"),
        ({"path": np.array(["1", "2"])}, "path must hold real numbers"),
        ({"pose": [[0, 0, 0], [0, 0]]}, "pose must be an array of numbers"),
        ({"tx_pose": np.full((2, 3), -1e300)}, "lies beyond"),
    ],
)
def test_readings_name_the_field_at_fault(change: dict, message: str) -> None:
    with pytest.raises(ReadingsError, match=message):
        sm.Readings(**{**_readings_kwargs(), **change})


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"shape": (5.5, 10)}, GridError, "shape must hold integers"),
        ({"shape": (10**9, 10**9)}, BudgetError, "over the memory budget"),
        ({"resolution": 0.0}, GridError, "resolution must be positive"),
        ({"resolution": "1"}, GridError, "resolution must be a number"),
        ({"origin": (2.0**70, 0.0)}, GridError, "origin must lie within"),
        ({"origin": "ab"}, GridError, "origin must be two numbers"),
    ],
)
def test_gridspec_raises_the_projects_errors(kwargs: dict, error: type, message: str) -> None:
    base = {"origin": (0.0, 0.0), "resolution": 0.1, "shape": (4, 4)}
    with pytest.raises(error, match=message):
        sm.GridSpec(**{**base, **kwargs})
    assert issubclass(error, sm.SonarmapError)


@pytest.mark.parametrize(
    ("field_", "value", "message"),
    [
        ("frequency", "", "frequency must be a number"),
        ("aperture_radius", -1.0, "aperture_radius must be > 0"),
        ("max_range", float("inf"), "max_range must be finite"),
    ],
)
def test_transducer_fields_are_checked(field_: str, value: object, message: str) -> None:
    with pytest.raises(ReadingsError, match=message):
        sm.TransducerModel.preset("polaroid-6500", **{field_: value})


def test_a_robot_starting_inside_a_wall_names_the_scenario_file(tmp_path: Path) -> None:
    p = tmp_path / "inside.toml"
    p.write_text(_WALL_FOLLOW_INSIDE)
    with pytest.raises(ScenarioError, match=r"inside\.toml: motion: wall following failed"):
        sm.simulate(p)


def test_the_budget_is_settable_and_restorable() -> None:
    previous = set_limits(memory=1e6)
    try:
        with pytest.raises(BudgetError, match=r"a grid of 1000 x 1000 cells needs about 32\.0 MB"):
            sm.GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(1000, 1000))
    finally:
        set_limits(**previous)
    sm.GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(1000, 1000))


def test_outputs_honour_the_umask(tmp_path: Path) -> None:
    old = os.umask(0o027)
    try:
        io.write(simulated("curved-surface").readings, tmp_path / "r.csv")
    finally:
        os.umask(old)
    assert (tmp_path / "r.csv").stat().st_mode & 0o777 == 0o640


def test_stale_temporaries_of_dead_processes_are_removed(tmp_path: Path) -> None:
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    pid = int(dead.stdout)
    stale_dir = tmp_path / f".x.mcap.sonarmap-tmp-{pid}-0a1b2c3d"
    stale_dir.mkdir()
    (stale_dir / "x.mcap").write_bytes(b"partial")
    stale_file = tmp_path / f".y.csv.sonarmap-tmp-{pid}-deadbeef"
    stale_file.write_bytes(b"partial")
    alive = tmp_path / f".z.csv.sonarmap-tmp-{os.getpid()}-00000000"
    alive.write_bytes(b"mine")
    io.write(simulated("curved-surface").readings, tmp_path / "r.csv")
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == sorted(["r.csv", alive.name])
    alive.unlink()
    shutil.rmtree(tmp_path, ignore_errors=True)


def test_the_default_budget_refuses_a_300_sensor_array_before_simulating(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    for name in ("SONARMAP_MEMORY_BUDGET", "SONARMAP_WORK_BUDGET"):
        monkeypatch.delenv(name, raising=False)
    p = tmp_path / "many.toml"
    p.write_text(SCENARIOS["300-sensors"])
    from sonarmap.sim.cost import estimate
    from sonarmap.sim.scenario import load_scenario

    cost = estimate(load_scenario(p))
    assert cost.readings == 61 * 300**2
    with pytest.raises(BudgetError, match=r"many\.toml: simulating .* over the work budget"):
        sm.simulate(p)


def test_the_estimate_covers_what_a_small_run_holds() -> None:
    """The readings the estimate counts are the readings the simulation makes."""
    from sonarmap.sim.cost import estimate
    from sonarmap.sim.simulation import resolve_scenario

    sc = resolve_scenario("curved-surface")
    cost = estimate(sc)
    run = sm.simulate(sc)
    assert cost.poses == run.meta["poses"] and cost.readings == len(run.readings)
    assert cost.memory > run.readings.t.nbytes * 14  # every reading column, and more


@pytest.fixture(params=["anonymous", "named"])
def write_path(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """Both ways a single file is written: O_TMPFILE, and the named fallback."""
    if request.param == "named":
        monkeypatch.setattr(io, "_anonymous_file", lambda parent: None)
    return str(request.param)


def test_single_files_appear_whole_or_not_at_all(tmp_path: Path, write_path: str) -> None:
    target = tmp_path / "out.txt"
    with io.atomic_output(target) as tmp:
        tmp.write_text("first")
        assert not target.exists()  # no name until complete
    assert target.read_text() == "first"
    with pytest.raises(RuntimeError), io.atomic_output(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("the writer failed")
    assert target.read_text() == "first"  # the old output stays
    with io.atomic_output(target) as tmp:
        tmp.write_text("second")  # replacing an existing output
    assert target.read_text() == "second"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]
    old = os.umask(0o077)
    try:
        with io.atomic_output(tmp_path / "private.txt") as tmp:
            tmp.write_text("x")
    finally:
        os.umask(old)
    assert (tmp_path / "private.txt").stat().st_mode & 0o777 == 0o600


def test_directories_appear_whole_or_not_at_all(tmp_path: Path) -> None:
    target = tmp_path / "bag"
    with pytest.raises(RuntimeError), io.atomic_output(target, directory=True) as tmp:
        tmp.mkdir()
        (tmp / "part.db3").write_text("half")
        raise RuntimeError("the writer failed")
    assert list(tmp_path.iterdir()) == []
    for content in ("one", "two"):  # the second replaces the first
        with io.atomic_output(target, directory=True) as tmp:
            assert TEMP_PATTERN_NAME in str(tmp.parent.name)
            tmp.mkdir()
            (tmp / "data.db3").write_text(content)
    assert (target / "data.db3").read_text() == "two"
    assert [p.name for p in tmp_path.iterdir()] == ["bag"]


TEMP_PATTERN_NAME = ".bag.sonarmap-tmp-"
