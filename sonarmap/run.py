"""A simulated or recorded run: readings plus everything needed to score maps of it."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from shapely.geometry.base import BaseGeometry

from sonarmap.doi import Rays
from sonarmap.grid import GridSpec
from sonarmap.readings import Readings

__all__ = ["Run"]


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Run:
    """One data set: readings, ground truth, the evaluation grid and the DOI rays.

    Attributes
    ----------
    name : str
        Scenario (or data set) name.
    readings : Readings
        The sonar readings.
    grid : GridSpec
        The raster every grid method and metric uses for this run.
    doi : Rays
        Directions of interest for DM and CDR.
    truth : shapely geometry, optional
        The reference profile (what the paper's structured-light system saw, docs/glossary.md).
    environment : shapely geometry, optional
        The whole environment (all surfaces, cylinder outlines).
    methods : mapping
        Per-method parameter overrides ``{method: {key: value}}`` (a scenario's
        ``[methods.NAME]`` tables), in the units of the method's config.
    meta : mapping
        Free-form JSON-compatible facts (seed, scenario file, arc counts...).
    """

    name: str
    readings: Readings
    grid: GridSpec
    doi: Rays
    truth: BaseGeometry | None = None
    environment: BaseGeometry | None = None
    methods: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    meta: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def from_readings(
        cls,
        readings: Readings,
        *,
        name: str = "readings",
        resolution: float = 0.01,
        margin: float = 0.1,
        bounds: tuple[float, float, float, float] | str | None = None,
        quantile: float = 0.95,
    ) -> Run:
        """A run for recorded readings: no truth, a grid around the arcs, estimated DOIs.

        Parameters
        ----------
        readings : Readings
            Recorded readings (e.g. from a CSV file or a ROS bag).
        name : str
            Name of the run.
        resolution : float
            Cell size of the grid, in metres.
        margin : float
            Space added around the arcs' bounding box, in metres.
        bounds : (xmin, ymin, xmax, ymax) or "path", optional
            The grid's extent in metres. ``"path"``: the transducers' path
            grown by a range limit, the ``quantile`` of the valid ranges (never
            more than the longest ``max_range``), so that a few stray far echoes
            do not blow the grid up; always within the arcs' box plus ``margin``.
            ``None`` (default): the arcs' bounding box plus ``margin``. The run's
            ``meta["grid"]`` says which was used.
        quantile : float
            The range quantile of ``bounds="path"``.

        Raises
        ------
        ReadingsError
            If no reading gives an arc (there is nothing to map).
        """
        from sonarmap.arcs import arcs_from_readings
        from sonarmap.doi import estimated_rays
        from sonarmap.errors import ReadingsError

        arcs = arcs_from_readings(readings)
        if len(arcs) == 0:
            raise ReadingsError(f"{name}: no reading gives an arc ({arcs.stats})")
        xmin, ymin, xmax, ymax = arcs.bounds
        box = (xmin - margin, ymin - margin, xmax + margin, ymax + margin)
        how = "the arcs' bounding box"
        if isinstance(bounds, str):
            if bounds != "path":
                raise ReadingsError(f"{name}: bounds must be 'path' or 4 numbers, got {bounds!r}")
            valid = readings.valid
            reach = min(
                float(np.quantile(readings.range[valid], quantile)),
                float(readings.sensors.max_ranges.max()),
            )
            xy = np.concatenate([readings.tx_pose[valid, :2], readings.rx_pose[valid, :2]])
            lo, hi = xy.min(axis=0) - reach - margin, xy.max(axis=0) + reach + margin
            box = (
                max(box[0], float(lo[0])),
                max(box[1], float(lo[1])),
                min(box[2], float(hi[0])),
                min(box[3], float(hi[1])),
            )
            how = f"the sensor path + {reach:.2f} m (the {quantile:g} quantile of the ranges)"
        elif bounds is not None:
            box = tuple(float(v) for v in bounds)  # type: ignore[assignment]
            if len(box) != 4 or not (box[0] < box[2] and box[1] < box[3]):
                raise ReadingsError(f"{name}: bounds must be xmin < xmax, ymin < ymax: {bounds!r}")
            how = "the given bounds"
        spec = GridSpec.from_bounds(box, resolution)
        return cls(
            name=name,
            readings=readings,
            grid=spec,
            doi=estimated_rays(arcs, spec),
            meta={"grid": how},
        )
