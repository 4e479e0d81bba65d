"""Edge cases of metrics.py that its mutation run showed untested, with hand-derived values."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from sonarmap import metrics
from sonarmap.doi import Rays
from sonarmap.grid import GridSpec, ray_cells
from sonarmap.metrics import ray_segments, truth_full_rays

# A 4 m x 2 m grid: x in [0, 4], y in [0, 2].
SPEC = GridSpec(origin=(0.0, 0.0), resolution=0.5, shape=(4, 8))


@pytest.mark.parametrize(
    ("origin", "angle", "want"),
    [
        ((1.0, 0.0), 0.0, [(1.0, 0.0), (4.0, 0.0)]),  # along the bottom edge
        ((1.0, 2.0), 0.0, [(1.0, 2.0), (4.0, 2.0)]),  # along the top edge
        ((0.0, 0.5), np.pi / 2, [(0.0, 0.5), (0.0, 2.0)]),  # along the left edge
        ((4.0, 0.5), np.pi / 2, [(4.0, 0.5), (4.0, 2.0)]),  # along the right edge
        ((-1.0, 2.0), 0.0, [(0.0, 2.0), (4.0, 2.0)]),  # onto the top edge from outside
    ],
    ids=["bottom", "top", "left", "right", "top-from-outside"],
)
def test_a_ray_along_an_edge_is_clipped_to_that_edge_of_the_closed_rectangle(
    origin: tuple[float, float], angle: float, want: list
) -> None:
    # Liang-Barsky on the closed grid rectangle: a ray parallel to an edge and on it lies in
    # the rectangle, whichever of the four edges it is, as a ray crossing it does.
    rays = Rays(origins=np.array([origin]), angles=np.array([angle]))
    (seg,) = ray_segments(SPEC, rays)
    assert not seg.is_empty
    assert np.allclose(shapely.get_coordinates(seg), want, atol=1e-12)


def test_a_ray_along_the_top_edge_is_full_where_a_wall_ends_on_that_edge() -> None:
    # A wall x = 2 from y = 1 up to the top edge (y = 2) and a ray along the top edge meet at
    # (2, 2); a ray along y = 2.5 (outside) does not meet the clipped truth.
    truth = shapely.LineString([(2.0, 1.0), (2.0, 3.0)])
    rays = Rays(origins=np.array([[0.5, 2.0], [0.5, 2.5]]), angles=np.array([0.0, 0.0]))
    assert truth_full_rays(truth, SPEC, rays).tolist() == [True, False]


@pytest.mark.parametrize(
    ("origin", "angle"),
    [((1.0, -0.5), 0.0), ((1.0, 2.5), 0.0), ((-0.5, 1.0), np.pi / 2), ((4.5, 1.0), np.pi / 2)],
    ids=["below", "above", "left", "right"],
)
def test_a_ray_parallel_to_an_edge_outside_the_grid_is_a_miss(
    origin: tuple[float, float], angle: float
) -> None:
    rays = Rays(origins=np.array([origin]), angles=np.array([angle]))
    (seg,) = ray_segments(SPEC, rays)
    assert seg.is_empty


def test_detected_full_rays_looked_up_a_few_cells_at_a_time(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Three rays on SPEC (4 rows x 8 columns of 0.5 m) along rows 0, 1 and 3, from x = 0.25 m
    # for 1.5 m: cells 0-3 of their row. Occupied: (1, 2) and (3, 0) only, so rays 1 and 2
    # are detected and ray 0 is not, whether the 12 entries are looked up at once or 5 at a
    # time (chunks 0-4, 5-9, 10-11: entry 6 is (1, 2), entry 8 is (3, 0), both in the second
    # chunk, so their entry numbers must be counted from its start, 5).
    rays = Rays(
        origins=np.array([[0.25, 0.25], [0.25, 0.75], [0.25, 1.75]]),
        angles=np.zeros(3),
        reach=np.full(3, 1.5),
    )
    cells = ray_cells(SPEC, rays)
    assert cells.row.tolist() == [0] * 4 + [1] * 4 + [3] * 4
    grid = np.zeros(SPEC.shape, dtype=bool)
    grid[1, 2] = grid[3, 0] = True
    assert metrics.detected_full_rays(grid, cells).tolist() == [False, True, True]
    monkeypatch.setattr(metrics, "_ENTRIES_CHUNK", 5)
    assert metrics.detected_full_rays(grid, cells).tolist() == [False, True, True]
