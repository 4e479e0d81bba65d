"""How much memory and work sonarmap may spend, checked before it allocates.

Everything that scales with its input (a simulation's readings and facets, a
grid's cells, a method's working arrays, a sweep's values) is estimated
*before* the arrays exist, and refused with :class:`BudgetError` when the
estimate exceeds the budget, so that no input can exhaust the machine.

The limits
----------
memory
    Bytes. ``SONARMAP_MEMORY_BUDGET`` (e.g. ``2G``, ``512M``, ``1e9``), the
    command line's ``--memory-budget`` or :func:`set_limits`; default half of
    the physical memory.
work
    Elementary operations (one echo candidate tested for one reading, one cell
    visited by a method pass). ``SONARMAP_WORK_BUDGET`` or :func:`set_limits`;
    default ``1e9``, about three minutes of CPU at the simulator's measured
    5e6 operations a second.
sweep values
    ``SONARMAP_MAX_SWEEP_VALUES`` or :func:`set_limits`; default 1000.

Examples
--------
>>> from sonarmap.budget import check_memory, set_limits
>>> previous = set_limits(memory=10**9)
>>> check_memory(80 * 10**6, "a grid of 10000000 cells")
>>> try:  # doctest: +ELLIPSIS
...     check_memory(8 * 10**9, "a grid of 1000000000 cells")
... except BudgetError as exc:
...     print(exc)
a grid of 1000000000 cells needs about 8.0 GB, over the memory budget of 1.0 GB (...)
>>> _ = set_limits(**previous)
"""

from __future__ import annotations

import math
import os
import re

from sonarmap.errors import SonarmapError, UsageError

__all__ = [
    "GRID_BYTES_PER_CELL",
    "BudgetError",
    "Limits",
    "check_memory",
    "check_method",
    "check_work",
    "format_bytes",
    "grid_bytes",
    "limits",
    "max_sweep_values",
    "memory_budget",
    "parse_size",
    "set_limits",
    "work_budget",
]

#: Bytes a grid costs per cell in a typical pipeline stage (a float64 layer,
#: an int32 vote count, masks and the DOI indexing) -- the unit of :func:`grid_bytes`.
GRID_BYTES_PER_CELL = 32

_DEFAULT_WORK = 1e9
_DEFAULT_SWEEP = 1000
_MEMORY_FRACTION = 0.5

Limits = dict[str, float | None]

_override: Limits = {"memory": None, "work": None, "sweep_values": None}


class BudgetError(SonarmapError):
    """A computation would need more memory or work than the budget allows."""


def parse_size(text: str, what: str = "size") -> float:
    """Bytes in ``text``: a number with an optional ``K``, ``M``, ``G`` or ``T`` suffix.

    The suffixes are powers of 1000, or of 1024 with an ``i`` (``Gi``); a ``B`` may follow.

    Raises
    ------
    UsageError
        When ``text`` is no positive size.

    Examples
    --------
    >>> parse_size("2G"), parse_size("512Mi"), parse_size("1e9")
    (2000000000.0, 536870912.0, 1000000000.0)
    """
    m = re.fullmatch(r"\s*([0-9.]+(?:[eE][+-]?[0-9]+)?)\s*([kKmMgGtT]i?)?[bB]?\s*", text)
    if m is None:
        raise UsageError(f"{what}: expected a size such as 2G or 512M, got {text[:40]!r}")
    value = float(m.group(1))
    unit = (m.group(2) or "").upper().replace("I", "")
    base = 1024.0 if (m.group(2) or "").endswith("i") else 1000.0
    value *= base ** ("KMGT".index(unit) + 1) if unit else 1.0
    if not (math.isfinite(value) and value > 0):
        raise UsageError(f"{what}: must be a positive size, got {text[:40]!r}")
    return value


def format_bytes(n: float) -> str:
    """``n`` bytes for a message, e.g. ``'8.0 GB'``."""
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n:.0f} B"


def _physical_memory() -> float:
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 8e9


def _env(name: str) -> float | None:
    text = os.environ.get(name, "").strip()
    return parse_size(text, name) if text else None


def memory_budget() -> float:
    """The memory budget, in bytes (see the module notes)."""
    if _override["memory"] is not None:
        return float(_override["memory"])
    env = _env("SONARMAP_MEMORY_BUDGET")
    return env if env is not None else _MEMORY_FRACTION * _physical_memory()


def work_budget() -> float:
    """The work budget, in elementary operations (see the module notes)."""
    if _override["work"] is not None:
        return float(_override["work"])
    env = _env("SONARMAP_WORK_BUDGET")
    return env if env is not None else _DEFAULT_WORK


def max_sweep_values() -> int:
    """The largest number of values a sweep may take (see the module notes)."""
    if _override["sweep_values"] is not None:
        return int(_override["sweep_values"])
    env = _env("SONARMAP_MAX_SWEEP_VALUES")
    return int(env) if env is not None else _DEFAULT_SWEEP


def limits() -> Limits:
    """The limits in force: ``{"memory": bytes, "work": operations, "sweep_values": n}``."""
    return {"memory": memory_budget(), "work": work_budget(), "sweep_values": max_sweep_values()}


def set_limits(
    *, memory: float | None = None, work: float | None = None, sweep_values: float | None = None
) -> Limits:
    """Set the limits for this process (``None`` restores the environment's or the default).

    Returns the previous settings, to pass back to :func:`set_limits` to restore them.

    Raises
    ------
    UsageError
        For a limit that is not a positive number.
    """
    previous = dict(_override)
    for name, value in (("memory", memory), ("work", work), ("sweep_values", sweep_values)):
        if value is not None and (
            isinstance(value, bool) or not isinstance(value, int | float) or not value > 0
        ):
            raise UsageError(f"{name} budget must be a positive number, got {value!r}")
    _override.update(memory=memory, work=work, sweep_values=sweep_values)
    return previous


def check_memory(nbytes: float, what: str) -> None:
    """Refuse ``what`` if it needs more than the memory budget.

    Parameters
    ----------
    nbytes : float
        The estimate, in bytes.
    what : str
        What needs it, as the start of the message (naming the file or key
        that asked for it, where there is one).

    Raises
    ------
    BudgetError
        ``"{what} needs about {estimate}, over the memory budget of {limit} (...)"``.
    """
    limit = memory_budget()
    if not nbytes <= limit:  # NaN or huge: refuse
        raise BudgetError(
            f"{what} needs about {format_bytes(nbytes)}, over the memory budget of "
            f"{format_bytes(limit)} (SONARMAP_MEMORY_BUDGET or --memory-budget)"
        )


def check_work(operations: float, what: str) -> None:
    """Refuse ``what`` if it needs more than the work budget (as :func:`check_memory`).

    Raises
    ------
    BudgetError
        ``"{what} needs about {estimate} operations, over the work budget of {limit} (...)"``.
    """
    limit = work_budget()
    if not operations <= limit:
        raise BudgetError(
            f"{what} needs about {operations:.2g} operations, over the work budget of "
            f"{limit:.2g} (SONARMAP_WORK_BUDGET)"
        )


def grid_bytes(cells: float) -> float:
    """Bytes a pipeline stage on a grid of ``cells`` cells may hold.

    ``cells`` times :data:`GRID_BYTES_PER_CELL`.
    """
    return float(cells) * GRID_BYTES_PER_CELL


#: Bytes per cell an arc's rasterisation holds (row, column and arc index).
ARC_CELL_BYTES = 24
#: Working layers a grid method holds at once (votes, probabilities, masks, output).
METHOD_LAYERS = 4


def check_method(name: str, *, cells: int, arc_cells: float, passes: int = 1) -> None:
    """Refuse building a map over the budget, before it starts.

    Parameters
    ----------
    name : str
        The method (first in the message).
    cells : int
        Cells of the run's grid.
    arc_cells : float
        Cells the arcs cover, summed over the arcs (their rasterisation).
    passes : int
        Passes over the grid (e.g. ``mp``'s ``iterations``).

    Raises
    ------
    BudgetError
        ``"{name}: building a map of ... needs about ..."``.
    """
    memory = METHOD_LAYERS * grid_bytes(cells) + ARC_CELL_BYTES * arc_cells
    what = f"{name}: building a map ({cells} cells, {arc_cells:.3g} arc cells, {passes} passes)"
    check_memory(memory, what)
    check_work(float(cells) * passes + arc_cells, what)
