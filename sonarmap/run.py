"""A simulated or recorded run: readings plus everything needed to score maps of it."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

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
        The reference profile (what the paper's structured-light system saw, design.md 4).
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
        spec = GridSpec.from_bounds(
            (xmin - margin, ymin - margin, xmax + margin, ymax + margin), resolution
        )
        return cls(name=name, readings=readings, grid=spec, doi=estimated_rays(arcs, spec))
