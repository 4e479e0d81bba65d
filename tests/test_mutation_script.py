"""The pure parts of scripts/mutation.py (the mutation run itself is not in the suite)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("mutation_script", ROOT / "scripts" / "mutation.py")
assert _spec is not None and _spec.loader is not None
mutation = importlib.util.module_from_spec(_spec)
sys.modules["mutation_script"] = mutation  # dataclasses look their module up by name
_spec.loader.exec_module(mutation)


def _mutant(line: int, outcome: str, source: str = "x = a + b", **kw: str):
    return mutation.Mutant("grid", line, "core/ReplaceBinaryOperator_Add_Sub", 0, source,
                           outcome, **kw)  # fmt: skip


def _run(mutants, sample=None):
    return mutation.ModuleRun("grid", "sonarmap/grid.py", ["tests/t.py"], 100, 3, sample, 16,
                              "mutation", 1.0, "abc1234", mutants)  # fmt: skip


def test_wilson_interval_by_hand():
    # k = 9, n = 10: p = 0.9, z = 1.96; centre (0.9 + 0.19208) / 1.38416 = 0.78898,
    # half 1.95996 * sqrt(0.009 + 0.00096) / 1.38416 = 0.14134
    lo, hi = mutation.wilson(9, 10)
    assert lo == pytest.approx(0.5958, abs=1e-4) and hi == pytest.approx(0.9821, abs=1e-4)
    assert mutation.wilson(0, 0) == (0.0, 1.0)
    lo, hi = mutation.wilson(40, 40)
    assert hi == 1.0 and lo == pytest.approx(40 / (40 + 1.959963984540054**2), abs=1e-12)


def test_report_scores_count_equivalent_survivors_out_and_later_kills_in():
    mutants = [_mutant(i, "killed") for i in range(7)] + [
        _mutant(10, "timeout"),
        _mutant(20, "survived", source="y = 1  # eq"),
        _mutant(30, "survived", source="z = 2", rerun="killed by `tests/t.py::test_z`"),
        _mutant(40, "survived", source="w = 3"),
    ]
    triage = {"grid|core/ReplaceBinaryOperator_Add_Sub|y = 1  # eq": "the value is never read"}
    text = mutation.format_report([_run(mutants, sample=11)], triage)
    row = next(line for line in text.splitlines() if line.startswith("| `sonarmap/grid.py`"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    # generated, ran, killed (timeouts count), survived, equivalent
    assert cells[1:6] == ["100", "11 (sample, seed 16, at abc1234)", "8", "3", "1"]
    assert cells[6] == "80.0%"  # 8 of the 10 non-equivalent at the run
    assert cells[7] == "90.0%"  # 9 of 10 once the later test is counted
    lo, hi = mutation.wilson(9, 10)
    assert cells[8] == f"{lo:.1%} - {hi:.1%}"
    assert (
        "line 20, `ReplaceBinaryOperator_Add_Sub`: `y = 1  # eq` => `y = 1  # eq` -> equivalent"
        in text
    )
    assert "-> killed by `tests/t.py::test_z`" in text
    assert "`w = 3` => `w = 3` -> open" in text
    diff = "--- a/x.py\n+++ b/x.py\n@@ -1 +1 @@\n-x = a + b\n+x = a - b\n"
    assert mutation.mutated_line(_mutant(1, "survived", diff=diff)) == "x = a - b"


def test_report_marks_a_run_of_another_source_stale_since_its_commit():
    run = _run([_mutant(1, "killed")], sample=1)
    run.blob, run.commit = "aaaa", "abc1234+def5678"

    def ran_cell(current):
        text = mutation.format_report([run], {}, current)
        row = next(line for line in text.splitlines() if line.startswith("| `sonarmap/grid.py`"))
        return [c.strip() for c in row.strip("|").split("|")][2]

    assert "stale" not in ran_cell({"sonarmap/grid.py": "aaaa"})
    assert ran_cell({"sonarmap/grid.py": "bbbb"}).endswith(
        "**stale since def5678**: the source changed"
    )
    assert "stale" not in ran_cell({})  # today's blob unknown: no claim
    run.blob = ""
    assert "stale" not in ran_cell({"sonarmap/grid.py": "bbbb"})  # the run's blob unknown


def test_pick_sample_is_seeded_and_whole_when_small():
    ids = [f"{i:03d}" for i in range(50)]
    a, b = mutation.pick_sample(ids, 10, 16), mutation.pick_sample(ids[::-1], 10, 16)
    assert a == b and len(set(a)) == 10 and set(a) <= set(ids)
    assert mutation.pick_sample(ids, 10, 17) != a
    assert mutation.pick_sample(ids, None, 16) == ids == mutation.pick_sample(ids, 80, 16)


def test_first_failure_and_covering_tests():
    out = "F.\n=== short test summary info ===\nFAILED tests/a.py::test_b[x] - assert 1 == 2\n"
    assert mutation.first_failure(out) == "tests/a.py::test_b[x]"
    assert mutation.first_failure("1 passed\n") == ""
    contexts = {3: {"tests/a.py::test_b[x]|run", ""}, 4: {"tests/a.py::test_c|setup"}, 9: {"t|run"}}
    assert mutation.covering_tests(contexts, (3, 4)) == (
        {"tests/a.py::test_b[x]", "tests/a.py::test_c"},
        True,
    )
    assert mutation.covering_tests(contexts, (5, 8)) == (set(), False)


def test_fast_first_orders_the_same_tests_by_their_seconds_untimed_last():
    seconds = {"t.py::slow": 9.0, "t.py::quick": 0.1, "t.py::b": 0.5, "t.py::a": 0.5}
    names = {"t.py::slow", "t.py::quick", "t.py::a", "t.py::b", "t.py::untimed"}
    got = mutation.fast_first(names, seconds)
    assert got == ["t.py::quick", "t.py::a", "t.py::b", "t.py::slow", "t.py::untimed"]
    assert mutation.fast_first([], seconds) == []


def test_inert_positions_are_annotations_and_the_keyword_only_star():
    source = "def f(a: int | None, *, b: float = 1 | 2) -> list[int | str]:\n    return a | b\n"
    inert = mutation.inert_positions(source)
    assert inert((1, 13))  # the | of int | None
    assert inert((1, 21))  # the bare *
    assert not inert((1, 38))  # the | of the default 1 | 2: evaluated
    assert inert((1, 51))  # inside the return annotation
    assert not inert((2, 13))  # the | in the body


def test_statement_lines_map_a_line_to_its_statement_or_header():
    source = "x = (1 +\n     2)\nif x > 1:\n    y = 3\n"
    spans = mutation.statement_lines(source)
    assert spans[1] == spans[2] == (1, 2)
    assert spans[3] == (3, 3) and spans[4] == (4, 4)


def test_every_triage_entry_names_a_known_module_and_gives_a_reason():
    import tomllib

    entries = tomllib.loads(mutation.TRIAGE.read_text())["equivalent"]
    keys = [e["key"] for e in entries]
    assert len(keys) == len(set(keys))  # no survivor judged twice
    for e in entries:
        module, operator, line = e["key"].split("|", 2)
        assert module in mutation.MODULES and operator.startswith("core/") and line.strip()
        assert len(e["reason"]) > 20, e["key"]


def test_uncommitted_tests_are_changed_untracked_or_renamed_test_files_only():
    porcelain = (
        " M tests/sonarmap/test_grid.py\n"
        "?? tests/sonarmap/test_grid_edges.py\n"
        "R  tests/old.py -> tests/new.py\n"
        " M sonarmap/grid.py\n"
        "?? notes.txt\n"
    )
    assert mutation.uncommitted_tests(porcelain) == [
        "tests/sonarmap/test_grid.py",
        "tests/sonarmap/test_grid_edges.py",
        "tests/new.py",
    ]
    assert mutation.uncommitted_tests("") == []
