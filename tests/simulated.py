"""Built-in scenarios simulated once per test session, shared by every test directory.

Simulating ``room`` takes 6-9 CPU seconds; the plugin tests, the wall-following tests and the
ROS bag round trip each used to simulate it again. A simulation is deterministic (the scenario
fixes its seed) and a :class:`~sonarmap.run.Run` holds read-only arrays, so one run per
scenario can serve them all. Tests must not change a shared run's ``meta`` dict.
"""

from __future__ import annotations

import functools

import sonarmap as sm

__all__ = ["simulated"]


@functools.cache
def simulated(name: str) -> sm.Run:
    """The built-in scenario ``name``, simulated on first use and then shared."""
    from sonarmap.sim import simulate  # the simulator is imported only by tests that need it

    return simulate(name)
