"""Goal 6: the simulator on `room` against the code before the goal's work, and `compare --figure`.

*Simulator*: CPU seconds of one ``simulate("room")`` in a fresh process, this tree against
``BEFORE`` (main at ``b5f75c8``, the last commit before the simulator's speed work of
branches perfs5 and tbf6), exported by ``git archive`` and run with its own code
(``benchmarks/bench_sim_against.py``'s child). The physics must be the same on both sides,
so this tree simulates the scenario with ``[physics] facet_echo = "mirror"``, the facet
model ``BEFORE`` had (fid6 made ``"strip"`` the replicas' default after it, a change of
physics, not of speed). The two alternate, round by round; the speed-up is the median of
the rounds' ratios (before / this tree; goal >= 3). The readings of the two trees are
compared array by array (bit for bit).

*Parts*: this tree's ``simulate("room")`` by stage, in one process: the wall follower
(556 sequential traces of its 16-sonar ring), the firing pass of the mapping sensors and
the reference profile.

*Figure*: CPU seconds (process time, in one process each) of ``sonarmap compare room -q``
and of the same with ``--figure``; goal: the figure's run under 1.5 times the other.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks._common import ROOT, peak_rss_mb, table

TITLE = "Goal 6: the simulator and `compare --figure` on `room`"

#: main before the simulator's speed work (perfs5's merge is its child), same physics
BEFORE = "b5f75c8"


def tasks(smoke: bool) -> list[dict[str, Any]]:
    if smoke:  # CI: this tree only, a small scenario, no other commit, no figure
        scenario = "corner-90"
        return [
            {"item": "simulate", "tree": "this", "scenario": scenario, "round": 0},
            {"item": "parts", "scenario": scenario},
            {"item": "compare", "scenario": scenario, "figure": False},
        ]
    scenario = "room"
    sims = [
        {"item": "simulate", "tree": tree, "scenario": scenario, "round": r}
        for r in range(3)
        for tree in (BEFORE, "this")
    ]
    return [
        *sims,
        {"item": "parts", "scenario": scenario},
        {"item": "compare", "scenario": scenario, "figure": False},
        {"item": "compare", "scenario": scenario, "figure": True},
    ]


def _digest(npz: Path) -> str:
    """SHA-256 over the readings' arrays (names, dtypes, shapes and bytes), sorted by name."""
    h = hashlib.sha256()
    with np.load(npz) as z:
        for k in sorted(z.files):
            a = np.ascontiguousarray(z[k])
            h.update(f"{k}:{a.dtype.str}:{a.shape}".encode())
            h.update(a.tobytes())
    return h.hexdigest()


def _before_physics(name: str, tmp: Path) -> str:
    """A copy of the built-in scenario ``name`` with ``BEFORE``'s facet model; its path."""
    src = ROOT / "sonarmap" / "sim" / "scenarios" / f"{name}.toml"
    lines = src.read_text().splitlines(keepends=True)
    text = "".join(
        'facet_echo = "mirror"\n' if ln.split("=")[0].strip() == "facet_echo" else ln
        for ln in lines
    )
    path = tmp / f"{name}.toml"
    path.write_text(text)
    return str(path)


def _simulate(task: dict[str, Any]) -> dict[str, Any]:
    from benchmarks.bench_sim_against import _simulate as run_child

    with tempfile.TemporaryDirectory() as tmp:
        tree, scenario = ROOT, task["scenario"]
        if task["tree"] != "this":
            tree = Path(tmp) / "tree"
            tree.mkdir()
            archive = subprocess.run(
                ["git", "-C", str(ROOT), "archive", task["tree"]], capture_output=True, check=True
            ).stdout
            with tarfile.open(fileobj=io.BytesIO(archive)) as t:
                t.extractall(tree, filter="data")
        else:
            scenario = _before_physics(task["scenario"], Path(tmp))
        out = Path(tmp) / "readings.npz"
        cpu = run_child(tree, scenario, out)
        return {**task, "cpu_s": cpu, "readings": _digest(out)}


def _parts(task: dict[str, Any]) -> dict[str, Any]:
    from sonarmap.sim.motion import WallFollowMotion, wall_follow
    from sonarmap.sim.simulation import _fire, reference_profile, resolve_scenario

    sc = resolve_scenario(task["scenario"])
    control, noise = np.random.SeedSequence(sc.seed).spawn(2)
    env, tr = sc.environment, sc.sensors.transducer
    t = time.process_time()
    if isinstance(sc.motion, WallFollowMotion):
        traj = wall_follow(sc.motion, env, sc.physics, tr, sc.noise, np.random.default_rng(control))
    else:
        traj = sc.motion.trajectory()
    t_motion = time.process_time() - t
    t = time.process_time()
    _fire(sc, traj, np.random.default_rng(noise))
    t_fire = time.process_time() - t
    t = time.process_time()
    reference_profile(env, traj.poses, light=sc.truth)
    t_ref = time.process_time() - t
    return {
        **task,
        "steps": int(traj.poses.shape[0]),
        "motion_s": t_motion,
        "fire_s": t_fire,
        "reference_s": t_ref,
        "rss_mb": peak_rss_mb(),
    }


def _compare(task: dict[str, Any]) -> dict[str, Any]:
    from sonarmap.cli import main

    with tempfile.TemporaryDirectory() as tmp:
        argv = ["compare", task["scenario"], "-q"]
        if task["figure"]:
            argv += ["--figure", str(Path(tmp) / "compare.png")]
        t = time.process_time()
        with contextlib.redirect_stdout(io.StringIO()):
            code = main(argv)
        cpu = time.process_time() - t
    if code != 0:
        raise RuntimeError(f"sonarmap {' '.join(argv)} exited {code}")
    return {**task, "cpu_s": cpu, "rss_mb": peak_rss_mb()}


def measure(task: dict[str, Any]) -> dict[str, Any]:
    item = task["item"]
    if item == "simulate":
        return _simulate(task)
    if item == "parts":
        return _parts(task)
    return _compare(task)


def _goal(ok: bool) -> str:
    return "**met**" if ok else "**not met**"


def report(results: list[dict[str, Any]]) -> str:
    out = []
    sims = [r for r in results if r["item"] == "simulate"]
    scenario = sims[0]["scenario"]
    mine = {r["round"]: r for r in sims if r["tree"] == "this"}
    before = {r["round"]: r for r in sims if r["tree"] != "this"}
    rows = []
    for k in sorted(mine):
        b = before.get(k)
        rows.append([
            k + 1,
            b["cpu_s"] if b else "–",
            mine[k]["cpu_s"],
            b["cpu_s"] / mine[k]["cpu_s"] if b else "–",
        ])  # fmt: skip
    head = ["round", f"before `{BEFORE}` (CPU s)", "this tree (CPU s)", "before / this tree"]
    out.append(f"`simulate({scenario!r})`, fresh processes, alternated:\n\n" + table(head, rows))
    if before:
        speedup = statistics.median(before[k]["cpu_s"] / mine[k]["cpu_s"] for k in before)
        same = {r["readings"] for r in sims}
        out.append(
            f"- **speed-up {speedup:.2f}x** (median of the rounds; goal >= 3: "
            f"{_goal(speedup >= 3.0)}); readings "
            + (
                "bit-identical to the before's."
                if len(same) == 1
                else "**DIFFER** from the before's."
            )
        )
    parts = next(r for r in results if r["item"] == "parts")
    total = parts["motion_s"] + parts["fire_s"] + parts["reference_s"]
    prow = [
        [name, parts[key], parts[key] / total]
        for name, key in (
            (f"motion ({parts['steps']} poses)", "motion_s"),
            ("firing pass", "fire_s"),
            ("reference profile", "reference_s"),
        )
    ]
    out.append(
        "This tree by stage (one process, CPU s):\n\n" + table(["stage", "CPU s", "share"], prow)
    )
    cmp = {r["figure"]: r for r in results if r["item"] == "compare"}
    crow = [[f"`sonarmap compare {scenario} -q`", cmp[False]["cpu_s"], cmp[False]["rss_mb"]]]
    if True in cmp:
        crow.append(
            ["the same with `--figure compare.png`", cmp[True]["cpu_s"], cmp[True]["rss_mb"]]
        )
    out.append(table(["command", "CPU s", "peak RSS (MB)"], crow))
    if True in cmp:
        ratio = cmp[True]["cpu_s"] / cmp[False]["cpu_s"]
        out.append(f"- `--figure` / without: **{ratio:.2f}** (goal < 1.5: {_goal(ratio < 1.5)}).")
    return "\n\n".join(out)


if __name__ == "__main__":
    for t in tasks("--smoke" in sys.argv):
        print(measure(t))
