"""The Python examples in the README and the docs run as written and print what the docs say."""

from __future__ import annotations

import itertools
import math
import re
from pathlib import Path

import pytest
from simulated import serve_simulated

ROOT = Path(__file__).resolve().parents[2]


def _python_blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(encoding="utf-8"), flags=re.S)


@pytest.mark.parametrize(
    "doc", ["README.md", "docs/tutorial.md", "docs/features.md", "docs/embedding.md"]
)
def test_python_examples_run(doc, capsys, monkeypatch):
    # the README's sm.simulate("room") is the session's run of it (tests/simulated.py): the
    # example is what is done with the run; the simulator has tests of its own
    serve_simulated(monkeypatch, "room")
    blocks = _python_blocks(ROOT / doc)
    assert blocks, f"{doc} has no python example"
    for i, code in enumerate(blocks):
        exec(compile(code, doc, "exec"), {"__name__": "__doc_example__"})
        out = capsys.readouterr().out
        assert out, f"{doc} example {i + 1} prints nothing"
        for check in CLAIMS.get((doc, i), ()):
            check(out)


def _readme_arcs(out: str) -> None:
    # "a target 3 m ahead gives one circular and two elliptical arcs" / "# 3 arcs"
    first = out.splitlines()[0]
    assert re.fullmatch(r"3 ArcStats\(readings=3, arcs=3, no_echo=0, .*\)", first), first
    assert "invalid=0" in first and "no_common_beam=0" in first


def _table_of_every_paper_method(out: str) -> None:
    # "every method scored on it": a row per method of the paper's tables
    for name in ("pm", "vt", "dm", "mp", "bu", "atm_org", "atm_mod", "tbf"):
        assert re.search(rf"^\s*{name}\b", out, flags=re.M), name


def _tutorial_scores(out: str) -> None:
    # sm.evaluate prints the DM map's Scores, then the table of every method
    got = re.search(
        r"Scores\(mae=([0-9.e-]+), cdr_o=([0-9.]+), cdr_f=([0-9.]+), cdr_e=([0-9.]+)", out
    )
    assert got, out[:300]
    mae, *rates = (float(v) for v in got.groups())
    assert 0 < mae < 0.1 and all(0 <= r <= 1 for r in rates)
    _table_of_every_paper_method(out)


def _hough_wall(out: str) -> None:
    # "a wall 2 m ahead, seen perpendicularly": one segment, its normal at 90 deg, 2 m away (the
    # poses are at y = 0.2, the ranges 1.8 m with 2 mm noise), within a few standard deviations
    got = re.fullmatch(
        r"\{'segment': 1, 'point': 0, 'circle': 0\}: alpha ([0-9.]+) deg, rho ([0-9.]+) m, "
        r"sd \[([0-9.]+) +([0-9.]+)\]\n",
        out,
    )
    assert got, out
    alpha, rho, sd_alpha, sd_rho = (float(v) for v in got.groups())
    assert abs(alpha - 90.0) <= max(0.5, 4 * math.degrees(sd_alpha))
    assert abs(rho - 2.0) <= max(0.005, 4 * sd_rho)


def _online_equals_batch(out: str) -> None:
    # "bit-identical to the batch map, whatever the batch sizes" (vt fed one firing at a time)
    assert re.fullmatch(r"[1-9]\d* firings; on-line == batch: True\n", out), out


def _tiles(out: str) -> None:
    # "growing tiles": 64 x 64-cell tiles allocated where the arcs fall; the map's box is a
    # whole number of tiles and holds at least the allocated ones
    got = re.fullmatch(
        r"(\d+) tiles of 64 x 64 cells \(([0-9.]+) MB\) for 3 m of corridor; "
        r"map box (\d+) x (\d+) cells\n",
        out,
    )
    assert got, out
    tiles, rows, cols = int(got[1]), int(got[3]), int(got[4])
    assert rows % 64 == 0 and cols % 64 == 0
    assert 0 < tiles <= (rows // 64) * (cols // 64)


def _snapshots(out: str) -> None:
    # snapshots(every=2.0): one line per 2 s of recorded time, from the first reading
    got = re.findall(r"^t = +([0-9.]+) s: (\d+) occupied cells$", out, flags=re.M)
    assert got and len(got) == len(out.splitlines())
    stamps = [float(t) for t, _ in got]
    assert stamps[0] == 0.0 and all(b - a == 2.0 for a, b in itertools.pairwise(stamps))
    assert int(got[-1][1]) > 0


def _subscriber(out: str) -> None:
    # "the subscriber's map" rebuilt from the deltas equals the full map
    assert out == "subscriber's map == full map: True\n", out


#: What each example prints, as the docs say, by (doc, block index).
CLAIMS = {
    ("README.md", 0): (_readme_arcs, _table_of_every_paper_method),
    ("docs/tutorial.md", 0): (_tutorial_scores,),
    ("docs/features.md", 0): (_hough_wall,),
    ("docs/embedding.md", 0): (_online_equals_batch,),
    ("docs/embedding.md", 1): (_tiles,),
    ("docs/embedding.md", 2): (_snapshots,),
    ("docs/embedding.md", 3): (_subscriber,),
}


def test_every_claimed_example_exists():
    """A claim names an example that is there (an example removed or moved breaks this)."""
    for doc, i in CLAIMS:
        assert i < len(_python_blocks(ROOT / doc)), (doc, i)
