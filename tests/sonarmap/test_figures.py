"""Figures fit for a paper (issue 18 item 4): labelled axes, maps over the reference, whole maps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from in_process import run_cli
from simulated import simulated

import sonarmap as sm
from sonarmap.arcs import arcs_from_readings
from sonarmap.compare import compare
from sonarmap.grid import GridSpec
from sonarmap.maps import Map
from sonarmap.plot import compare_figure, save_map_figure


@pytest.fixture(scope="module")
def corner() -> tuple[sm.Run, list]:
    run = simulated("corner-90")
    return run, compare(run, sm.load_registries().methods, repeats=1)


def _map_lines(ax):
    return [line for line in ax.get_lines() if line.get_label() == "map"]


def test_every_panel_is_labelled_and_holds_its_whole_map(corner) -> None:
    run, results = corner
    maps = [(f"{r.method} {r.label()}", r.map) for r in results]
    fig = compare_figure(spec=run.grid, arcs=arcs_from_readings(run.readings), truth=run.truth,
                         maps=maps)  # fmt: skip
    panels = [ax for ax in fig.axes if ax.axison]
    assert len(panels) == len(results) + 1
    for ax in panels:
        assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
        assert ax.get_aspect() == 1.0
        assert len(ax.get_xticks()) <= 6 and len(ax.get_yticks()) <= 6
    for ax, r in zip(panels[1:], results, strict=True):
        lines = _map_lines(ax)
        assert len(lines) == 1
        x, y = (np.asarray(v, dtype=float) for v in lines[0].get_data())
        assert len(x) == r.scores.n_points  # every point drawn
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        assert np.all((x >= x0) & (x <= x1) & (y >= y0) & (y <= y1))
        assert lines[0].get_zorder() > max(other.get_zorder() for other in ax.get_lines()
                                           if other is not lines[0])  # fmt: skip
        assert lines[0].get_markersize() >= 1.5  # a one-cell map still shows
    labels = {t.get_text() for legend in fig.legends for t in legend.get_texts()}
    assert {"reference profile", "UAM arcs", "map"} <= labels


def test_points_outside_the_grid_widen_the_panel(tmp_path: Path) -> None:
    spec = GridSpec(origin=(0.0, 0.0), shape=(10, 10), resolution=0.1)
    m = Map(coords=np.array([[0.5, 0.5], [2.5, -1.0]]), provenance=sm.Provenance(method="x"))
    out = tmp_path / "m.png"
    save_map_figure(out, map_=m, spec=spec)
    assert out.stat().st_size > 0
    fig = compare_figure(spec=spec, arcs=arcs_from_readings(simulated("corner-90").readings),
                         truth=None, maps=[("x", m)])  # fmt: skip
    ax = fig.axes[1]
    assert ax.get_xlim()[1] >= 2.5 and ax.get_ylim()[0] <= -1.0


def test_one_cell_of_a_large_grid_is_drawn() -> None:
    spec = GridSpec(origin=(0.0, 0.0), shape=(2241, 2215), resolution=0.01)
    grid = np.zeros(spec.shape, dtype=bool)
    grid[1000, 7] = True
    grid[5, 2000] = True
    m = Map(grid=grid, spec=spec, provenance=sm.Provenance(method="bu"))
    fig = compare_figure(spec=spec, arcs=arcs_from_readings(simulated("corner-90").readings),
                         truth=None, maps=[("bu", m)])  # fmt: skip
    (line,) = _map_lines(fig.axes[1])
    assert len(line.get_xdata()) == 2


@pytest.mark.parametrize(
    ("suffix", "magic"), [(".pdf", b"%PDF"), (".svg", b"<?xml"), (".png", b"\x89PNG")]
)
def test_compare_figure_by_suffix_from_the_command_line(
    tmp_path: Path, suffix: str, magic: bytes
) -> None:
    out = tmp_path / f"fig{suffix}"
    args = [
        "compare",
        "corner-90",
        "--methods",
        "dm,atm_mod",
        "--repeats",
        "1",
        "--figure",
        str(out),
    ]
    if suffix == ".png":
        args += ["--dpi", "50"]
    done = run_cli(*args)
    assert done.returncode == 0, done.stderr
    assert f"wrote {out}" in done.stderr
    assert out.read_bytes().startswith(magic)
    if suffix == ".png":
        big = tmp_path / "big.png"
        args[-3:] = [str(big)]
        assert run_cli(*args).returncode == 0
        assert big.stat().st_size > out.stat().st_size  # --dpi 200 (default) is finer than 50


def test_bad_dpi_is_a_usage_error(tmp_path: Path) -> None:
    done = run_cli("plot", "x.run.npz", "-o", tmp_path / "a.png", "--dpi", "0")
    assert done.returncode == 2 and "--dpi" in done.stderr


def test_sweeps_share_axes_with_a_legend(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import sonarmap.plot as plot

    seen = {}
    monkeypatch.setattr(plot, "save_figure", lambda fig, path, dpi: seen.update(fig=fig))
    nan = float("nan")
    plot.save_sweeps_figure(
        tmp_path / "s.png",
        key="min_angle_deg",
        series={"ATM-org": ([1, 3], [0.02, 0.03], [0.5, 0.6]), "ATM-mod": ([1, 3], [0.01, nan],
                                                                       [0.4, 0.2])},
        title="t",
    )  # fmt: skip
    fig = seen["fig"]
    mae, cdr = fig.axes[:2]
    assert mae.get_xlabel() == "min_angle (deg)" and mae.get_ylabel().startswith("MAE (cm)")
    assert cdr.get_ylabel().startswith("CDR")
    assert len(mae.get_lines()) == 2 and len(cdr.get_lines()) == 2
    assert list(mae.get_lines()[0].get_ydata()) == pytest.approx([2.0, 3.0])  # metres -> cm
    labels = {t.get_text() for legend in fig.legends for t in legend.get_texts()}
    assert labels == {"ATM-org", "ATM-mod"}
