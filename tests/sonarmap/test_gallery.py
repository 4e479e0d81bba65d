"""The gallery's examples (docs/examples, run by sphinx-gallery at build time) run as tests."""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest
from matplotlib.figure import Figure

EXAMPLES = sorted((Path(__file__).resolve().parents[2] / "docs" / "examples").glob("plot_*.py"))


def test_there_are_examples() -> None:
    assert len(EXAMPLES) >= 3


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.stem)
def test_example_runs_and_draws(script: Path, capsys: pytest.CaptureFixture[str]) -> None:
    namespace = runpy.run_path(str(script), run_name="__gallery__")
    figures = [v for v in namespace.values() if isinstance(v, Figure)]
    assert figures, f"{script.name} draws no figure"
    for fig in figures:
        panels = [ax for ax in fig.axes if ax.axison]
        assert panels and all(ax.get_xlabel() == "x (m)" for ax in panels)
