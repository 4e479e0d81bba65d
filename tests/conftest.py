"""Test-suite configuration shared by every test directory."""

from __future__ import annotations

import os

from hypothesis import settings

# tests/data holds plugin packages the tests install on a path of their own (one is broken on
# purpose); they are not test modules.
collect_ignore = ["data"]

# "X: simulating ..." status lines appear when work lasts over a second, so how many lines a
# command prints on stderr would depend on the machine's load; the suite turns them off, and
# tests/sonarmap/test_cli_ux.py turns them on where it checks them.
os.environ.setdefault("SONARMAP_STATUS_AFTER_S", "inf")

# CI runs the property tests on a fixed sequence of examples, so a submission's result does not
# depend on the draw; locally they explore new examples on every run.
settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
# scripts/mutation.py explore (or pytest --hypothesis-profile=explore --hypothesis-seed=N): many
# more examples on a random seed that the script prints; a falsifying example it finds becomes an
# @example on the test, so the derandomized CI run keeps checking it.
settings.register_profile(
    "explore", max_examples=1000, derandomize=False, database=None, print_blob=True, deadline=None
)
# scripts/mutation.py runs each mutant's tests with 10 derandomized examples per property test
# (a mutant costs seconds, not minutes; its score is a lower bound of the CI suite's).
settings.register_profile(
    "mutation", max_examples=10, derandomize=True, database=None, deadline=None
)
if os.environ.get("CI"):
    settings.load_profile("ci")


def pytest_collection_modifyitems(config, items) -> None:
    """Under ``--hypothesis-profile=explore``, raise every property test's own example count
    (``@settings(max_examples=N)`` on the test wins over any profile) to the profile's 1000, so
    the explore run explores the tests that set a count too; other profiles are left alone."""
    if config.getoption("hypothesis_profile", None) != "explore":
        return
    wanted = settings.get_profile("explore").max_examples
    for item in items:
        test = getattr(item, "obj", None)
        own = getattr(test, "_hypothesis_internal_use_settings", None)
        if own is not None and own.max_examples < wanted:
            test._hypothesis_internal_use_settings = settings(own, max_examples=wanted)
