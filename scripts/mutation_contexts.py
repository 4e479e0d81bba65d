"""A pytest plugin for ``scripts/mutation.py``: labels coverage's data with the running test.

What pytest-cov's ``--cov-context=test`` records (``"<node id>|setup"``, ``|run``,
``|teardown``; ``""`` outside any test), without needing pytest-cov: the script runs
``coverage run -m pytest -p mutation_contexts ...`` with this directory on the path.
"""

from __future__ import annotations

from collections.abc import Generator

import coverage
import pytest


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
