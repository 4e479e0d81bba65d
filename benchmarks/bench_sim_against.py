"""The simulator against an earlier commit: CPU time of ``simulate(SCENARIO)``, paired runs.

Run from the repository root (a git checkout)::

    python benchmarks/bench_sim_against.py REV [--scenario room] [--rounds 3]

``REV`` (a commit, tag or branch) is exported with ``git archive`` to a temporary directory;
each round simulates the scenario once in a fresh process with that tree's code and once
with this tree's, alternating, and reports both CPU times, their ratio (REV / this tree:
the speed-up), and whether the two trees' readings are bit-identical. A change of the
physics (new mechanisms) makes the readings differ; the ratio then compares unequal work.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# run in the child: simulate once, print its CPU seconds, save the readings' arrays
_CHILD = """
import sys, time, numpy as np, sonarmap
t = time.process_time()
run = sonarmap.simulate(sys.argv[1])
cpu = time.process_time() - t
r = run.readings
np.savez(sys.argv[2], **{k: getattr(r, k) for k in dir(r)
                         if isinstance(getattr(r, k, None), np.ndarray)})
print(sonarmap.__file__)
print(cpu)
"""


def _path_of(tree: Path) -> str:
    return ":".join(str(tree / d) for d in (".", "plugins", "formats"))


def _simulate(tree: Path, scenario: str, out: Path) -> float:
    """CPU seconds of one simulation with ``tree``'s code, in a fresh process."""
    # cwd=tree: ``python -c`` puts the working directory first on sys.path, ahead of
    # PYTHONPATH, so run from the repository root both children would import this tree
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, scenario, str(out)],
        cwd=tree,
        env={"PYTHONPATH": _path_of(tree), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        check=True,
    )
    where, cpu = proc.stdout.strip().splitlines()[-2:]
    if not Path(where).resolve().is_relative_to(tree.resolve()):
        raise RuntimeError(f"the child for {tree} imported sonarmap from {where}")
    return float(cpu)


def _same(a: Path, b: Path) -> bool:
    import numpy as np

    x, y = np.load(a), np.load(b)
    return set(x.files) == set(y.files) and all(
        np.array_equal(x[k], y[k], equal_nan=True) for k in x.files
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", help="the earlier commit to compare with")
    ap.add_argument("--scenario", default="room")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        old.mkdir()
        archive = subprocess.run(
            ["git", "-C", str(ROOT), "archive", args.rev], capture_output=True, check=True
        ).stdout
        tar = Path(tmp) / "old.tar"
        tar.write_bytes(archive)
        with tarfile.open(tar) as t:
            t.extractall(old, filter="data")
        t_old, t_new = [], []
        for _ in range(args.rounds):
            t_old.append(_simulate(old, args.scenario, Path(tmp) / "old.npz"))
            t_new.append(_simulate(ROOT, args.scenario, Path(tmp) / "new.npz"))
            print(f"{args.rev}: {t_old[-1]:.2f} CPU s, this tree: {t_new[-1]:.2f} CPU s")
        same = _same(Path(tmp) / "old.npz", Path(tmp) / "new.npz")
        ratio = statistics.median(a / b for a, b in zip(t_old, t_new, strict=True))
        print(
            f"simulate({args.scenario!r}): speed-up {ratio:.2f}x (median of {args.rounds} "
            f"paired rounds); readings {'bit-identical' if same else 'DIFFER'}"
        )


if __name__ == "__main__":
    main()
