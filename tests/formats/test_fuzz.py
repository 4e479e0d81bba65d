"""A seeded mutation fuzzer over every reader (issue 11), outside hypothesis's shrinking budget.

Seed files of every format (written by sonarmap itself) are mutated -- bytes
flipped, set to edge values, cut, duplicated, spliced; text lines and numbers
replaced by NaN, huge, empty or non-ASCII values; ``.npz`` members rewritten
one at a time -- and each mutant is read in-process by its format's reader
(fast), a few through ``sonarmap convert`` as well. Every read must
either succeed or raise one :class:`~sonarmap.FormatError` whose single line
starts with the path and names no temporary file; no warning may be emitted,
no read may take longer than a few seconds, and the input must be unchanged.
"""

from __future__ import annotations

import hashlib
import io as _io
import os
import random
import signal
import time
import warnings
import zipfile
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from in_process import run_cli

from sonarmap import io
from sonarmap.errors import FormatError

pytest.importorskip("rosbags")

#: Mutants per seed file (suffix -> count); the total is what one CI run reads.
PLAN = {
    "readings.npz": 250,
    "run.run.npz": 150,
    "map.map.npz": 150,
    "arcs.npz": 100,
    "r.csv": 300,
    "r.tsv": 150,
    "r.log": 300,
    "m.geojson": 300,
    "m.yaml": 150,
    "m.pgm": 150,
    "r.bag": 30,
    "r.mcap": 30,
    "r.db3": 15,
}
SEED = int(os.environ.get("SONARMAP_FUZZ_SEED", "20261215"))
EDGE_BYTES = [0x00, 0xFF, 0x7F, 0x80, 0x20, 0x0A, 0x22, 0x2C, 0x2D, 0x30, 0x39, 0x65]
EDGE_TOKENS = [
    "nan", "inf", "-inf", "1e309", "-1e300", "1e300", "0", "-1", "", "\u0663", "1" * 400,
    "null", "[", "{", "}", '"', ",", "true", "9" * 30, "0.0000001", "-0", "x" * 5000,
    '{"$float": "nan"}', "[[[[[[[[[[", "4294967296", "18446744073709551617",
]  # fmt: skip


# ------------------------------------------------------------------------ mutators
def mutate_bytes(data: bytes, rnd: random.Random, pool: list[bytes]) -> bytes:
    b = bytearray(data)
    for _ in range(rnd.choice((1, 1, 2, 3, 8))):
        op = rnd.randrange(7)
        if not b:
            b.extend(rnd.randbytes(rnd.randint(1, 16)))
            continue
        i = rnd.randrange(len(b))
        if op == 0:
            b[i] ^= 1 << rnd.randrange(8)
        elif op == 1:
            b[i] = rnd.choice(EDGE_BYTES)
        elif op == 2:
            del b[i : i + rnd.randint(1, 64)]
        elif op == 3:
            j = min(len(b), i + rnd.randint(1, 64))
            b[i:i] = b[i:j]
        elif op == 4:
            b[i:i] = rnd.randbytes(rnd.randint(1, 16))
        elif op == 5:
            del b[rnd.randrange(len(b)) :]
        else:
            other = rnd.choice(pool)
            if other:
                k = rnd.randrange(len(other))
                b[i : i + 32] = other[k : k + 32]
    return bytes(b)


def mutate_text(data: bytes, rnd: random.Random, pool: list[bytes]) -> bytes:
    if rnd.random() < 0.25:
        return mutate_bytes(data, rnd, pool)
    lines = data.decode("utf-8", "replace").split("\n")
    for _ in range(rnd.choice((1, 1, 2, 4))):
        i = rnd.randrange(len(lines))
        op = rnd.randrange(6)
        if op <= 1:  # replace a token (a number, a word) by an edge value
            tokens = lines[i].replace(",", " , ").replace("\t", " \t ").split(" ")
            if tokens:
                tokens[rnd.randrange(len(tokens))] = rnd.choice(EDGE_TOKENS)
            lines[i] = " ".join(tokens).replace(" , ", ",").replace(" \t ", "\t")
        elif op == 2:
            del lines[i]
        elif op == 3:
            lines.insert(i, lines[rnd.randrange(len(lines))])
        elif op == 4:
            j = rnd.randrange(len(lines))
            lines[i], lines[j] = lines[j], lines[i]
        else:
            cut = rnd.randrange(len(lines[i]) + 1)
            lines[i] = lines[i][:cut] + rnd.choice(EDGE_TOKENS) + lines[i][cut:]
        if not lines:
            lines = [""]
    return "\n".join(lines).encode("utf-8", "surrogatepass")


def mutate_npz(data: bytes, rnd: random.Random, pool: list[bytes]) -> bytes:
    if rnd.random() < 0.2:
        return mutate_bytes(data, rnd, pool)
    with zipfile.ZipFile(_io.BytesIO(data)) as z:
        members = {i.filename: z.read(i.filename) for i in z.infolist()}
    name = rnd.choice(sorted(members))
    raw = members[name]
    if name == "header.npy" and rnd.random() < 0.8:
        arr = np.load(_io.BytesIO(raw))
        text = mutate_text(bytes(arr), rnd, pool)
        buf = _io.BytesIO()
        np.save(buf, np.frombuffer(text, dtype=np.uint8))
        members[name] = buf.getvalue()
    elif rnd.random() < 0.5:
        members[name] = mutate_bytes(raw, rnd, pool)
    else:  # keep the .npy header, change the values: NaN, huge, negative, wrong dtype
        arr = np.load(_io.BytesIO(raw))
        value = rnd.choice([np.nan, np.inf, -1e300, -1, 2**62, 0.5])
        if arr.size and arr.dtype.kind in "fiub":
            flat = arr.astype(np.float64).reshape(-1)
            flat[rnd.randrange(flat.size)] = value
            arr = flat.reshape(arr.shape)
            if rnd.random() < 0.5:
                with warnings.catch_warnings(), np.errstate(all="ignore"):
                    warnings.simplefilter("ignore")  # NaN cast to int8, on purpose
                    arr = arr.astype(rnd.choice([np.float32, np.int8, np.complex128, np.bool_]))
        buf = _io.BytesIO()
        np.save(buf, arr)
        members[name] = buf.getvalue()
    if rnd.random() < 0.05 and len(members) > 1:
        del members[rnd.choice(sorted(members))]
    out = _io.BytesIO()
    with zipfile.ZipFile(out, "w") as z:
        for k, v in members.items():
            z.writestr(k, v)
    return out.getvalue()


def mutator_for(name: str) -> Callable[[bytes, random.Random, list[bytes]], bytes]:
    if name.endswith(".npz"):
        return mutate_npz
    if name.endswith((".csv", ".tsv", ".log", ".geojson", ".yaml")):
        return mutate_text
    return mutate_bytes


# ------------------------------------------------------------------------ the seeds
@pytest.fixture(scope="module")
def seeds(tmp_path_factory: pytest.TempPathFactory, fx: SimpleNamespace) -> dict[str, bytes]:
    d = tmp_path_factory.mktemp("seeds")
    readings = fx.make_readings(40)
    mono = readings.take(readings.monostatic)
    io.write(readings, d / "readings.npz")
    io.write(fx.make_run(40), d / "run.run.npz")
    io.write(fx.make_map(landmarks=True), d / "map.map.npz")
    io.write(fx.make_arcs(40), d / "arcs.npz")
    io.write(readings, d / "r.csv")
    io.write(readings, d / "r.tsv")
    io.write(mono, d / "r.log")
    grid_map = fx.make_map(landmarks=False)
    io.write(grid_map, d / "m.geojson")
    io.write(grid_map, d / "m.yaml")
    for suffix in (".bag", ".mcap", ".db3"):
        io.write(readings, d / f"r{suffix}")
    return {p.name: p.read_bytes() for p in d.iterdir() if p.is_file()}


class _Timeout(Exception):
    pass


def _alarm(signum: int, frame: Any) -> None:
    raise _Timeout


def _digest(paths: list[Path]) -> list[bytes]:
    return [hashlib.sha256(p.read_bytes()).digest() for p in paths]


def _check_one(fmt: Any, path: Path, inputs: list[Path], limit_s: float) -> str:
    """Read one mutant; return ``"ok"`` or ``"error"``, failing the test on anything else."""
    before = _digest(inputs)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        signal.setitimer(signal.ITIMER_REAL, limit_s)
        try:
            fmt.read(path)
            outcome = "ok"
        except FormatError as exc:
            message = str(exc)
            assert "\n" not in message, message[:500]
            assert any(message.startswith(str(p)) for p in inputs), message[:300]
            assert len(message) < 600, message[:300]
            assert "sonarmap-tmp" not in message and "Traceback" not in message
            outcome = "error"
        except _Timeout:
            pytest.fail(f"reading {path.name} took more than {limit_s} s")
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
    assert not caught, (path.name, [f"{w.filename}:{w.lineno}: {w.message}" for w in caught])
    assert _digest(inputs) == before
    return outcome


def test_every_reader_survives_thousands_of_mutants(
    seeds: dict[str, bytes], tmp_path: Path
) -> None:
    rnd = random.Random(SEED)
    pool = list(seeds.values())
    previous = signal.signal(signal.SIGALRM, _alarm)
    counts: dict[str, dict[str, int]] = {}
    start = time.perf_counter()
    try:
        for name, n in PLAN.items():
            counts[name] = {"ok": 0, "error": 0}
            mutate = mutator_for(name)
            fmt = io.find_format("x.yaml" if name == "m.pgm" else name, mode="read")
            for k in range(n):
                d = tmp_path / f"{name}-{k}"
                d.mkdir()
                if name in ("m.yaml", "m.pgm"):  # a map_server pair: mutate one of the two
                    yaml, pgm = d / "m.yaml", d / "m.pgm"
                    yaml.write_bytes(seeds["m.yaml"])
                    pgm.write_bytes(seeds["m.pgm"])
                    target = yaml if name == "m.yaml" else pgm
                    target.write_bytes(mutate(target.read_bytes(), rnd, pool))
                    path, inputs = yaml, [yaml, pgm]
                else:
                    path = d / name
                    path.write_bytes(mutate(seeds[name], rnd, pool))
                    inputs = [path]
                counts[name][_check_one(fmt, path, inputs, 10.0)] += 1
                for p in inputs:
                    p.unlink()
                d.rmdir()
    finally:
        signal.signal(signal.SIGALRM, previous)
    total = sum(c["ok"] + c["error"] for c in counts.values())
    print(f"{total} mutants in {time.perf_counter() - start:.1f} s:", counts)
    elapsed = time.perf_counter() - start
    assert total >= 2000
    # the mutants reach past the first check: some of every format still read
    assert all(c["error"] > 0 for c in counts.values()), counts
    assert elapsed < 120, f"{total} mutants took {elapsed:.0f} s"


def test_mutants_through_the_command_line(seeds: dict[str, bytes], tmp_path: Path) -> None:
    """A few mutants via ``convert`` (in-process, tests/in_process.py): exit 0 or 1, one stderr
    line, nothing half-written."""
    rnd = random.Random(SEED + 1)
    pool = list(seeds.values())
    jobs = []
    for k, name in enumerate(["r.csv", "readings.npz", "r.log", "m.geojson", "r.mcap", "r.bag"]):
        d = tmp_path / f"cli-{k}"
        d.mkdir()
        src = d / name
        for _ in range(20):  # find a mutant the reader refuses, so the error path is exercised
            data = mutator_for(name)(seeds[name], rnd, pool)
            src.write_bytes(data)
            try:
                io.find_format(src, mode="read").read(src)
            except FormatError:
                break
        out = "out.map.npz" if name == "m.geojson" else "out.csv"
        jobs.append((d, src, data, out, run_cli("convert", name, out, cwd=d)))
    for d, src, data, out, proc in jobs:
        err = proc.stderr
        lines = err.splitlines()
        assert proc.returncode in (0, 1), err
        assert len(lines) == 1 and "Traceback" not in err and "Warning" not in err, err
        assert src.read_bytes() == data
        left = sorted(p.name for p in d.iterdir())
        assert left == sorted([src.name, out]) if proc.returncode == 0 else left == [src.name]
