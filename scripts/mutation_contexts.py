"""A pytest plugin for ``scripts/mutation.py``: labels coverage's data with the running test.

What pytest-cov's ``--cov-context=test`` records (``"<node id>|setup"``, ``|run``,
``|teardown``; ``""`` outside any test), without needing pytest-cov: the script runs
``coverage run -m pytest -p mutation_contexts ...`` with this directory on the path.

With ``MUTATION_DURATIONS`` set to a file name, it also writes each test's seconds (setup, call
and teardown) there as JSON, so the script can run a mutant's fastest tests first.
"""

from __future__ import annotations

import json
import os
from collections.abc import Generator
from pathlib import Path

import coverage
import pytest

#: Node id -> seconds of its setup, call and teardown in this run.
_SECONDS: dict[str, float] = {}


def _switch(label: str) -> None:
    cov = coverage.Coverage.current()
    if cov is not None:
        cov.switch_context(label)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_setup(item: pytest.Item) -> Generator[None, None, None]:
    """Lines run while setting the test up (fixtures) count for the test."""
    _switch(f"{item.nodeid}|setup")
    return (yield)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item: pytest.Item) -> Generator[None, None, None]:
    """Lines run by the test itself."""
    _switch(f"{item.nodeid}|run")
    return (yield)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_teardown(item: pytest.Item) -> Generator[None, None, None]:
    """Lines run while tearing the test down; then back to no test."""
    _switch(f"{item.nodeid}|teardown")
    try:
        return (yield)
    finally:
        _switch("")


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    """Add each phase's wall time to its test's seconds."""
    _SECONDS[report.nodeid] = _SECONDS.get(report.nodeid, 0.0) + report.duration


def pytest_sessionfinish(session: pytest.Session) -> None:
    """Write the tests' seconds to ``MUTATION_DURATIONS`` (when set)."""
    out = os.environ.get("MUTATION_DURATIONS")
    if out:
        Path(out).write_text(json.dumps(_SECONDS, indent=0, sort_keys=True) + "\n")
