"""vt: voting and thresholding (paper section 3.2).

Every cell of the vote grid counts the distinct arcs crossing it; cells with a
count below the threshold are zeroed and the rest form the map. With
threshold 1 the map is the binary ultrasonic arc map itself (paper section 4.2).

Registered in pyproject.toml as ``vt = "sonarmap_plugins.vt"`` under the
``sonarmap`` entry point group.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Literal

import sonarmap as sm
from sonarmap.methods import ConfigError, check_ranges, ranged
from sonarmap.shared import shared_vote_grid

__all__ = ["VT", "VTConfig"]


@dataclass(frozen=True, slots=True, kw_only=True)
class VTConfig:
    """Parameters of the vt method.

    Attributes
    ----------
    threshold : int, default 4
        Smallest vote count (distinct arcs through a cell) that keeps a cell;
        the paper's choice for the curved surface and the room (Tables 1, 7).
        At least 1: a cell no arc crosses is never occupied.
    """

    threshold: int = ranged(4, lo=1)

    def __post_init__(self) -> None:
        if isinstance(self.threshold, bool) or not isinstance(self.threshold, numbers.Integral):
            raise ConfigError(f"vt: threshold must be an integer, got {self.threshold!r}")
        object.__setattr__(self, "threshold", int(self.threshold))
        check_ranges(self, "vt")


class VT:
    """Voting and thresholding (paper section 3.2).

    ``build`` returns ``grid = votes >= max(threshold, 1)`` with the vote grid
    as layer ``"votes"``.
    """

    name = "vt"
    kind: Literal["grid"] = "grid"

    def default_config(self) -> VTConfig:
        """The paper's choice: threshold 4."""
        return VTConfig()

    def build(self, arcs: sm.ArcSet, config: VTConfig, /, *, context: sm.MethodContext) -> sm.Map:
        """Threshold the vote grid of ``arcs``.

        Parameters
        ----------
        arcs : ArcSet
            The ultrasonic arc map.
        config : VTConfig
            The threshold.
        context : MethodContext
            ``context.spec`` is the raster.

        Returns
        -------
        Map
            Occupied cells and layer ``"votes"`` (int32 counts) on ``context.spec``.
        """
        votes = shared_vote_grid(context.shared, arcs, context.spec)
        grid = votes >= max(config.threshold, 1)
        return sm.Map(
            grid=grid,
            spec=context.spec,
            layers={"votes": votes},
            provenance=sm.Provenance.of(self.name, config),
        )


@sm.hookimpl
def sonarmap_register_methods(methods: sm.MethodRegistry) -> None:
    """Register :class:`VT` as method ``vt``."""
    methods.add(VT())
