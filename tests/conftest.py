"""Test-suite configuration shared by every test directory."""

from __future__ import annotations

import os

from hypothesis import settings

# tests/data holds plugin packages the tests install on a path of their own (one is broken on
# purpose); they are not test modules.
collect_ignore = ["data"]

# CI runs the property tests on a fixed sequence of examples, so a submission's result does not
# depend on the draw; locally they explore new examples on every run.
settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
