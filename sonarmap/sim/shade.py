"""A slatted window shade as geometry: what sound and light do at its slats.

The paper's room had "a window shade with vertical slats of 15 cm width"
along one wall (section 4.2, Fig. 10). Seen from above, a vertical-slat shade
is a row of short flat slats, each turned by the same angle from the line of
the shade, hanging in front of the window glass. :func:`shade_slats` lays the
slats out as line segments, so the simulator's ordinary physics applies to
them: a slat face reflects specularly (towards the sensor only when its
normal points there), a slat's two free edges diffract weakly, and sound
passes between the slats to the glass behind and back, where no slat blocks
either leg. The structured light (``run.truth``) sees the slat faces and
passes through the gaps to the glass, which it does not see (mark the glass
``invisible`` in the scenario's ``[truth]``).

:func:`open_fraction` is the closed form of how much of a plane wave passes
the row of slats at a given incidence, what the geometry gives ray by ray (a
test checks one against the other).

Lengths are in metres and angles in radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

__all__ = ["Shade", "open_fraction", "shade_slats"]


@dataclass(frozen=True, slots=True, kw_only=True)
class Shade:
    """A row of slats between two points.

    Attributes
    ----------
    start, end : tuple of float
        End points of the line the slat centres lie on, in metres.
    slat_width : float
        Width of one slat, in metres (0.15 in the paper's room).
    pitch : float
        Distance between neighbouring slat centres, in metres.
    angle : float
        Angle of every slat from the shade's line, in radians (0 = closed, a
        flat wall when ``pitch <= slat_width``; pi/2 = fully open).
    """

    start: tuple[float, float]
    end: tuple[float, float]
    slat_width: float
    pitch: float
    angle: float

    def __post_init__(self) -> None:
        if not (self.slat_width > 0 and self.pitch > 0):
            raise ValueError("slat_width and pitch must be > 0")
        if math.dist(self.start, self.end) < self.pitch:
            raise ValueError("a shade must be at least one pitch long")
        if not 0.0 <= self.angle <= math.pi:
            raise ValueError(f"angle must be in [0, pi], got {self.angle!r}")


def shade_slats(shade: Shade) -> shapely.MultiLineString:
    """The slats of a shade, one line segment each.

    Slat centres are spaced ``pitch`` apart along ``start -> end``, the row
    centred on the line's midpoint; each slat is ``slat_width`` long and
    turned by ``angle`` (counter-clockwise) from the line's direction.

    Examples
    --------
    >>> import math
    >>> s = Shade(start=(0.0, 0.0), end=(1.0, 0.0), slat_width=0.15, pitch=0.25, angle=math.pi / 2)
    >>> len(shade_slats(s).geoms)
    4
    >>> round(shade_slats(s).geoms[0].length, 3)
    0.15
    """
    a = np.asarray(shade.start, dtype=np.float64)
    b = np.asarray(shade.end, dtype=np.float64)
    length = float(np.hypot(*(b - a)))
    u = (b - a) / length
    n = math.floor(length / shade.pitch + 1e-9)
    centres_along = (np.arange(n) - (n - 1) / 2.0) * shade.pitch + length / 2.0
    centres = a[None, :] + centres_along[:, None] * u[None, :]
    heading = math.atan2(u[1], u[0]) + shade.angle
    half = 0.5 * shade.slat_width * np.array([math.cos(heading), math.sin(heading)])
    return shapely.MultiLineString([[tuple(c - half), tuple(c + half)] for c in centres])


def open_fraction(slat_width: float, pitch: float, angle: float, incidence: float) -> float:
    """Fraction of a plane wave that passes an infinite row of thin slats.

    Each slat casts a shadow ``w |cos(angle - incidence)| / cos(incidence)``
    long on the shade's line (``w`` the slat width), one per ``pitch``; the
    rest of the wave passes between the slats to the glass behind. A wave
    that reaches the glass and returns the same way passes twice, so a
    monostatic echo from the glass keeps ``open_fraction**2`` of its energy.

    Parameters
    ----------
    slat_width, pitch : float
        In metres.
    angle : float
        Slat angle from the shade's line, in radians.
    incidence : float
        Direction of travel, in radians (``|incidence| < pi/2``): in the frame
        where the shade runs along +x, its slats turned counter-clockwise by
        ``angle`` and the wave coming from +y, the wave travels along
        ``(sin(incidence), -cos(incidence))``.

    Returns
    -------
    float
        In [0, 1].

    Examples
    --------
    >>> import math
    >>> round(open_fraction(0.15, 0.14, math.radians(45), 0.0), 3)  # head-on
    0.242
    >>> round(open_fraction(0.15, 0.14, math.radians(45), math.radians(-45)), 9)  # along the slats
    1.0
    """
    if not abs(incidence) < math.pi / 2:
        raise ValueError(f"incidence must be in (-pi/2, pi/2), got {incidence!r}")
    shadow = slat_width * abs(math.cos(angle - incidence)) / math.cos(incidence)
    return float(min(1.0, max(0.0, 1.0 - shadow / pitch)))
