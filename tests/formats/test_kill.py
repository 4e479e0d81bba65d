"""Killing a conversion with SIGKILL leaves nothing but the input (issue 11).

A large ``sonarmap convert`` is killed at random moments (seeded): half of the
kills at a uniformly random time of the process's life, half while it is
writing (its output's anonymous file or temporary directory is open). Afterwards
the directory holds the input, byte for byte, and nothing else (or the complete
output, when the kill came after the output got its name) -- except, for
outputs that must be built under a name (ROS bags), a recognisable temporary
that the next write to the directory removes.
"""

from __future__ import annotations

import hashlib
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

from sonarmap import io
from sonarmap.io import TEMP_PATTERN

pytest.importorskip("rosbags")

#: Output suffix -> readings in the input (a conversion of one to two seconds here).
CASES = {".npz": 40_000, ".csv": 20_000, ".mcap": 6_000, ".bag": 6_000}
KILLS_PER_CASE = 3
#: Kills come within this many seconds of the start (a conversion here takes 1-3 s), or
#: within a quarter of it once the writing has begun.
SPAN_S = 1.2
SEED = 11


def _writing(pid: int, directory: Path) -> bool:
    """Whether process ``pid`` holds a file open in ``directory`` or its temporaries."""
    try:
        fds = os.listdir(f"/proc/{pid}/fd")
    except OSError:
        return False
    for fd in fds:
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith(str(directory)) and (
            "(deleted)" in target or "sonarmap-tmp" in target or "/#" in target
        ):
            return True
    return False


def _run_and_kill(src: Path, out: Path, rnd: random.Random, span: float, mid_write: bool) -> str:
    proc = subprocess.Popen(
        [sys.executable, "-m", "sonarmap", "convert", src.name, out.name],
        cwd=src.parent,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    start = time.monotonic()
    if mid_write:
        while proc.poll() is None and not _writing(proc.pid, src.parent):
            if time.monotonic() - start > 120:
                break
            time.sleep(0.005)
        time.sleep(rnd.uniform(0.0, span / 4))
    else:
        time.sleep(rnd.uniform(0.0, span))
    if proc.poll() is not None:
        return "finished"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    return "killed"


@pytest.mark.parametrize("suffix", list(CASES))
def test_a_killed_conversion_leaves_only_its_input(
    suffix: str, tmp_path: Path, fx: SimpleNamespace
) -> None:
    rnd = random.Random(f"{SEED}{suffix}")
    src = tmp_path / "in.npz"
    io.write(fx.make_readings(CASES[suffix]), src)
    digest = hashlib.sha256(src.read_bytes()).hexdigest()
    out = tmp_path / f"out{suffix}"
    span = SPAN_S
    outcomes = []
    for k in range(KILLS_PER_CASE):
        outcome = _run_and_kill(src, out, rnd, span, mid_write=k % 2 == 1)
        outcomes.append(outcome)
        names = sorted(p.name for p in tmp_path.iterdir())
        stale = [n for n in names if TEMP_PATTERN.match(n)]
        assert suffix in (".mcap", ".bag") or not stale  # single files leave nothing
        assert all(n.startswith(f".{out.name}.sonarmap-tmp-") for n in stale)
        if out.name in names:  # finished, or killed after the output got its name: complete
            # a bag is built in a scratch directory: a kill between the rename of the bag
            # into place and the removal of the (hidden) scratch directory leaves the latter
            assert sorted(set(names) - set(stale)) == sorted(["in.npz", out.name]), names
            assert len(io.read(out)) == CASES[suffix]
            out.unlink()
        else:
            assert sorted(set(names) - set(stale)) == ["in.npz"], names
        assert hashlib.sha256(src.read_bytes()).hexdigest() == digest
    assert "killed" in outcomes
    # the next write to the directory removes what a killed writer left
    io.write(fx.make_readings(10), tmp_path / "next.csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.npz", "next.csv"]


def test_concurrent_conversions_to_one_output_leave_one_whole_file(
    tmp_path: Path, fx: SimpleNamespace
) -> None:
    """Four writers race for ``out.csv``: each succeeds, one wins whole, nothing else is left."""
    src = tmp_path / "in.npz"
    io.write(fx.make_readings(5_000), src)
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "sonarmap", "convert", src.name, "out.csv"],
            cwd=tmp_path,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(4)
    ]
    for proc in procs:
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.npz", "out.csv"]
    assert len(io.read(tmp_path / "out.csv")) == 5_000
