"""Edge cases of graph.py that its mutation run on the merged code showed untested."""

from __future__ import annotations

import numpy as np
import pytest

from sonarmap.arcs import ArcSet
from sonarmap.graph import _intersect, _Pairs, _refine_roots


@pytest.mark.parametrize("closed_form", [True, False], ids=["closed-form", "numeric"])
def test_crossings_at_the_ends_of_both_arcs_keep_their_end_angles(closed_form: bool) -> None:
    # Unit circles about (0, 0) and (1, 1) cross at (1, 0) and (0, 1). Arc 0 runs from 0 to
    # pi / 2, so it starts at (1, 0) and ends at (0, 1); arc 1 runs from pi to 3 pi / 2, so it
    # starts at (0, 1) and ends at (1, 0). A point at an arc's start has phi = phi_lo (not
    # phi_lo + 2 pi, which lies outside [phi_lo, phi_hi]), and points_at gives it back.
    arcs = ArcSet.from_arrays(
        tx_xy=[[0.0, 0.0], [1.0, 1.0]],
        path=[2.0, 2.0],
        phi_lo=[0.0, np.pi],
        phi_hi=[np.pi / 2, 1.5 * np.pi],
    )
    table = _intersect(arcs, np.array([[0, 1]]), 1e-6, closed_form=closed_form)
    assert np.allclose(table.points, [[1.0, 0.0], [0.0, 1.0]], atol=1e-12)
    assert np.allclose(table.phi_i, [0.0, np.pi / 2], atol=1e-12)
    assert np.allclose(table.phi_j, [1.5 * np.pi, np.pi], atol=1e-12)
    for phi, k in ((table.phi_i, table.i), (table.phi_j, table.j)):
        assert np.allclose(arcs.points_at(phi, k), table.points, atol=1e-12)


def test_root_refinement_starts_at_the_secant_point_of_the_bracket() -> None:
    # A circle of radius 1 and an ellipse with foci (0.6, -0.2), (1.1, 0.1) and path 1.6 cross
    # between phi = 0.7 and 0.8 of the circle. The first point refined is where the chord
    # through (lo, g(lo)) and (hi, g(hi)) meets zero (the regula falsi point), not the
    # bracket's middle: for a smooth crossing that is already close to the root.
    a = np.array([(0, 0, 0, 0, 2.0, 0.0, 1.5), (0.6, -0.2, 1.1, 0.1, 1.6, 1.2, 3.0)], dtype=float)
    arcs = ArcSet.from_arrays(
        tx_xy=a[:, 0:2], rx_xy=a[:, 2:4], path=a[:, 4], phi_lo=a[:, 5], phi_hi=a[:, 6]
    )
    lo, hi = np.array([0.7]), np.array([0.8])
    g_lo, g_hi = (arcs.path_residual(arcs.points_at(x, [0]), [1]) for x in (lo, hi))
    assert g_lo[0] * g_hi[0] < 0
    geom = _Pairs(arcs, np.array([0]), np.array([1]))
    seen: list[float] = []

    class Recording:
        def g(self, x: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            seen.append(float(x[0]))
            return geom.g(x, k)

    root = _refine_roots(Recording(), lo, hi, g_lo, g_hi, np.array([0]))  # type: ignore[arg-type]
    secant = 0.7 - g_lo[0] * 0.1 / (g_hi[0] - g_lo[0])
    assert seen[0] == pytest.approx(secant, abs=1e-12)
    assert abs(seen[0] - 0.75) > 1e-3  # so it is not the middle
    assert abs(arcs.path_residual(arcs.points_at(root, [0]), [1])[0]) < 1e-11
