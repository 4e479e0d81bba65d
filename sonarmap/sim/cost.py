"""What a simulation will cost, estimated from its scenario before anything is allocated.

:func:`estimate` counts the poses the motion gives, the readings (every
transducer listens to every firing: ``poses x sensors**2``), the echo
candidates each reading is tested against (segments and their image-method
sequences, roughness facets, cylinders), the structured-light samples of the
truth and the grid cells, and turns them into bytes and elementary operations.
:func:`check` refuses a scenario whose estimate exceeds the budget
(:mod:`sonarmap.budget`), naming the scenario file.

The constants are upper-end measurements of the arrays the pipeline holds, not
guesses tuned to a limit: a reading is stored in the readings (12 float64 and
2 int64 columns), the trace outputs, the noise stage and the arcs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sonarmap.budget import check_memory, check_work, grid_bytes
from sonarmap.sim.motion import RotateMotion, StraightMotion, WallFollowMotion
from sonarmap.sim.scenario import Scenario

__all__ = ["BYTES_PER_READING", "OPS_PER_READING", "Cost", "check", "estimate"]

#: Bytes one reading costs across readings, trace results, noise and arcs.
BYTES_PER_READING = 1200
#: Bytes per facet, truth sample or segment pair (coordinates, normals, masks).
BYTES_PER_SAMPLE = 64
#: Rays x candidates evaluated at once by the echo model, and bytes per element.
CHUNK_ELEMENTS, BYTES_PER_ELEMENT = 600_000, 160
#: Operations one reading costs besides its echo candidates (firing, noise, arcs, DOI),
#: measured: 9.8e4 readings of 296 candidates took 10.8 s, about 5e6 operations a second.
OPS_PER_READING = 300
#: Spacing of the structured-light samples along the surfaces, in metres.
TRUTH_SPACING = 0.005


@dataclass(frozen=True, slots=True)
class Cost:
    """The estimate of one simulation.

    Attributes
    ----------
    poses, readings, candidates, facets, truth_samples, cells : int or float
        The counts the estimate is made of (``candidates`` per reading).
    memory : float
        Peak bytes.
    work : float
        Elementary operations (candidate tests and truth visibility tests).
    """

    poses: float
    readings: float
    candidates: float
    facets: float
    truth_samples: float
    cells: float
    memory: float
    work: float

    def describe(self) -> str:
        """The counts, for a message."""
        return (
            f"{self.poses:.3g} poses, {self.readings:.3g} readings, "
            f"{self.candidates:.3g} echo candidates each, {self.cells:.3g} grid cells"
        )


def _poses(sc: Scenario) -> float:
    m = sc.motion
    if isinstance(m, StraightMotion):
        return max(1.0, round(math.dist(m.start, m.end) / m.step)) + 1
    if isinstance(m, RotateMotion):
        return max(1.0, round(abs(m.stop_angle - m.start_angle) / m.step)) + 1
    if isinstance(m, WallFollowMotion):
        return float(m.max_steps + 1)
    return 1.0


def estimate(sc: Scenario) -> Cost:
    """Estimate the memory and work :func:`~sonarmap.sim.simulate` will need for ``sc``."""
    env, physics = sc.environment, sc.physics
    poses = _poses(sc)
    n = len(sc.sensors)
    readings = poses * n * n
    seg_len = [float(v) for v in env.seg_len]
    radii = [float(r) for r in env.cylinders[:, 2]] if env.n_cylinders else []
    facets = 0.0
    if physics.roughness > 0:
        facets = sum(max(1.0, math.ceil(v / physics.facet_spacing)) for v in seg_len)
        facets += sum(max(8.0, math.ceil(2 * math.pi * r / physics.facet_spacing)) for r in radii)
    s = float(env.n_segments)
    order = physics.multipath_order
    sequences = s + (s * s if order >= 2 else 0.0) + (s**3 if order >= 3 else 0.0)
    candidates = max(1.0, facets + sequences + len(radii))
    length = sum(seg_len) + sum(2 * math.pi * r for r in radii)
    truth = length / TRUTH_SPACING + len(seg_len) + 8 * len(radii)
    cells = float(sc.grid.size)
    chunk = max(CHUNK_ELEMENTS, candidates) * BYTES_PER_ELEMENT
    memory = (
        readings * BYTES_PER_READING
        + (facets + truth + s * s) * BYTES_PER_SAMPLE
        + chunk
        + grid_bytes(cells)
    )
    work = readings * (candidates + OPS_PER_READING) + poses * truth
    return Cost(
        poses=poses,
        readings=readings,
        candidates=candidates,
        facets=facets,
        truth_samples=truth,
        cells=cells,
        memory=memory,
        work=work,
    )


def check(sc: Scenario) -> Cost:
    """:func:`estimate` ``sc`` and refuse it if over the budget.

    Raises
    ------
    BudgetError
        Naming the scenario's file, the counts, the estimate and the limit.
    """
    cost = estimate(sc)
    what = f"{sc.source}: simulating {sc.name!r} ({cost.describe()})"
    check_memory(cost.memory, what)
    check_work(cost.work, what)
    return cost
