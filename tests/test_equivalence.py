"""The equivalence guard: every method's output on the stored replica runs is unchanged.

``tests/data/replicas`` holds two run files (``room``, ``curved-surface``, native format) and
every map method's output on them (``regenerate.py``). An optimisation must leave each map
identical cell for cell (points bit for bit) and each score within 1e-12; a change of result
is a deliberate regeneration, never a side effect.
"""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent / "data" / "replicas"


def _regenerate() -> Any:
    spec = importlib.util.spec_from_file_location("replica_regenerate", HERE / "regenerate.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def fresh() -> tuple[dict[str, np.ndarray], dict[str, dict[str, float]]]:
    return _regenerate().outputs()  # type: ignore[no-any-return]


def test_maps_identical_cell_for_cell(fresh: tuple[dict[str, np.ndarray], Any]) -> None:
    arrays, _ = fresh
    with np.load(HERE / "outputs.npz") as stored:
        assert sorted(arrays) == sorted(stored.files)
        for key in stored.files:
            want, got = stored[key], arrays[key]
            assert got.dtype == want.dtype and got.shape == want.shape, key
            assert np.array_equal(got, want), f"{key}: {int(np.sum(got != want))} entries differ"


def test_scores_identical(fresh: tuple[Any, dict[str, dict[str, float]]]) -> None:
    _, scores = fresh
    stored = json.loads((HERE / "scores.json").read_text())
    assert sorted(scores) == sorted(stored)
    for key, want in stored.items():
        for name, value in want.items():
            got = scores[key][name]
            if isinstance(value, float) and math.isnan(value):
                assert math.isnan(got), (key, name)
            else:
                assert abs(got - value) <= 1e-12, (key, name, got, value)


def test_guard_covers_every_method(fresh: tuple[Any, dict[str, dict[str, float]]]) -> None:
    from sonarmap.registry import load_registries

    _, scores = fresh
    for run in _regenerate().RUNS:
        for method in load_registries().methods.names():
            assert f"{run}/{method}" in scores
