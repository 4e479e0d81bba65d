"""Built-in scenarios simulated once per test session, shared by every test directory.

Simulating ``room`` takes 6-9 CPU seconds; the plugin tests, the wall-following tests and the
ROS bag round trip each used to simulate it again. A simulation is deterministic (the scenario
fixes its seed) and a :class:`~sonarmap.run.Run` holds read-only arrays, so one run per
scenario can serve them all. Tests must not change a shared run's ``meta`` dict.
"""

from __future__ import annotations

import functools

import pytest

import sonarmap as sm

__all__ = ["serve_simulated", "simulated"]


@functools.cache
def simulated(name: str) -> sm.Run:
    """The built-in scenario ``name``, simulated on first use and then shared."""
    from sonarmap.sim import simulate  # the simulator is imported only by tests that need it

    return simulate(name)


def serve_simulated(monkeypatch: pytest.MonkeyPatch, *names: str) -> None:
    """``sonarmap.simulate(NAME)`` of the built-in ``names`` (no seed) returns :func:`simulated`'s
    run for the rest of the test, for a test whose subject is what is done with the run (the
    command line and the examples call the simulator themselves); other calls simulate."""
    from sonarmap import sim

    real = sim.simulate
    runs = {name: simulated(name) for name in names}  # simulated before the patch

    def simulate(scenario: object, *args: object, **kwargs: object) -> sm.Run:
        if scenario in runs and not args and kwargs.get("seed") is None:
            return runs[str(scenario)]
        return real(scenario, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(sim, "simulate", simulate)
    monkeypatch.setattr(sm, "simulate", simulate)
