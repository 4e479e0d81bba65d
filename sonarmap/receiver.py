"""The ranging module's receiver: when an echo of a given amplitude and path is heard.

One model for the simulator and the map builder. The simulator
(:mod:`sonarmap.sim.echoes`) decides with it which echoes a transducer
hears and how late; the arcs (:func:`sonarmap.arcs.effective_half_beamwidth`)
and BU derive from it how far off axis a reflector can be and still be
heard. Both use :class:`Receiver`: a detection threshold as an echo
amplitude (fixed, or the Polaroid 6500's stepped time-varying gain,
:func:`tvg_threshold`) and an envelope that rises over the burst
(:func:`crossing_delay`), so an echo must exceed
:meth:`Receiver.required` to be heard at all.

Amplitudes are in the units of :func:`spreading` (a perpendicular plane on
axis at path ``L`` returns ``spreading(L)``); lengths in metres, times in
seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "POLAROID_6500",
    "Receiver",
    "crossing_delay",
    "spreading",
    "tvg_threshold",
]

FloatArray = NDArray[np.float64]


def spreading(path: ArrayLike, absorption: float) -> FloatArray:
    """Spreading and absorption of a path, ``10**(-absorption L / 20) / L`` (L in metres)."""
    p = np.asarray(path, dtype=np.float64)
    with np.errstate(divide="ignore"):
        return np.asarray(10.0 ** (-absorption * p / 20.0) / p)


def tvg_threshold(
    clock: ArrayLike,
    *,
    start: float,
    full: float,
    steps: int,
    exponent: float,
    absorption: float,
) -> FloatArray:
    """Detection threshold of a stepped time-varying-gain receiver, as an echo amplitude.

    The gain rises in ``steps`` equal steps of time from the end of the
    blanking (path ``start``) to the full gain at ``full`` (the path of the
    module's maximum range) and stays there. Over step ``k``, ending at path
    ``L_(k+1) = start + (k + 1) (full - start) / steps``, the threshold is
    ``s(full) (full / L_(k+1))**exponent``, ``s`` the spreading of
    :func:`spreading`: with exponent 1 the gain of every step brings an on-axis
    perpendicular plane at the step's end up to its level at full gain less
    the extra absorption, so the plane is heard out to ``full / 2``, and the
    margin of near echoes is smaller than under one fixed threshold at
    ``s(full)``.

    Parameters
    ----------
    clock : array_like
        Path, in metres, that sound has travelled since this receiver's
        cycle began (``c`` times the time since its transducer fired).
    start, full : float
        Paths at which the stepping begins and ends, in metres (``0 < start < full``).
    steps : int
    exponent, absorption : float

    Examples
    --------
    >>> th = tvg_threshold([1.0, 12.0, 30.0], start=0.8, full=21.4, steps=16,
    ...                    exponent=1.0, absorption=1.6)
    >>> [round(float(v / spreading(21.4, 1.6)), 3) for v in th]
    [10.251, 1.728, 1.0]
    """
    c = np.asarray(clock, dtype=np.float64)
    width = (full - start) / steps
    k = np.clip(np.floor((c - start) / width), 0, steps - 1)
    end = np.where(c >= full, full, start + (k + 1.0) * width)
    return np.asarray(spreading(full, absorption) * (full / end) ** exponent)


def crossing_delay(amplitude: ArrayLike, threshold: ArrayLike, rise_time: float) -> FloatArray:
    """When an echo's rising envelope ``A (1 - exp(-t / rise_time))`` crosses the threshold.

    Returns ``-rise_time * ln(1 - threshold / amplitude)`` in seconds, ``+inf``
    where the amplitude does not exceed the threshold; 0 with ``rise_time = 0``
    where it reaches it.

    Examples
    --------
    >>> [round(float(t) * 1e6, 1) for t in crossing_delay([2.0, 1.0, 0.5], 0.5, 100e-6)]
    [28.8, 69.3, inf]
    """
    a = np.asarray(amplitude, dtype=np.float64)
    th = np.asarray(threshold, dtype=np.float64)
    if rise_time == 0:
        return np.asarray(np.where(a >= th, 0.0, np.inf))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -rise_time * np.log1p(-th / a)
    return np.asarray(np.where(a > th, t, np.inf))


@dataclass(frozen=True, slots=True, kw_only=True)
class Receiver:
    """A ranging module's detector: threshold law and envelope rise.

    Attributes
    ----------
    kind : {"fixed", "tvg"}
        One threshold ``spreading(full)`` for the whole listening period, or
        the stepped time-varying gain of :func:`tvg_threshold`.
    full : float
        Path, in metres, of the just-detected on-axis perpendicular plane
        (twice the module's detection range); full gain from there on.
    start : float
        Path, in metres, where listening (and the gain stepping) begins.
    steps : int
        Gain steps of the ``"tvg"`` receiver.
    exponent : float
        Gain law of the steps (:func:`tvg_threshold`).
    absorption : float
        Atmospheric absorption, in dB per metre of path.
    rise_time : float
        Time constant, in seconds, of the envelope's rise (0: instantaneous).
    pulse : float
        Duration of the transmitted burst, in seconds: an envelope that has
        not crossed the threshold by its end is not heard (``rise_time > 0``).
    margin_db : float
        Sensitivity above the threshold law, in dB: every threshold is
        ``10**(-margin_db / 20)`` times lower, so at full gain the on-axis
        plane at ``full / 2`` is heard with this margin (0: just heard).
    """

    kind: Literal["fixed", "tvg"] = "tvg"
    full: float
    start: float = 0.0
    steps: int = 16
    exponent: float = 1.0
    absorption: float = 1.6
    rise_time: float = 0.0
    pulse: float = 16 / 49.4e3
    margin_db: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("fixed", "tvg"):
            raise ValueError(f"receiver kind must be 'fixed' or 'tvg', got {self.kind!r}")
        if not (math.isfinite(self.full) and self.full > 0):
            raise ValueError(f"receiver full must be > 0, got {self.full!r}")
        if not 0 <= self.start < self.full:
            raise ValueError(f"receiver start must be in [0, full), got {self.start!r}")
        if self.steps < 1:
            raise ValueError(f"receiver steps must be >= 1, got {self.steps!r}")
        if not (math.isfinite(self.margin_db) and abs(self.margin_db) <= 120):
            raise ValueError(f"receiver margin_db must be in [-120, 120], got {self.margin_db!r}")
        for name in ("exponent", "absorption", "rise_time", "pulse"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"receiver {name} must be >= 0, got {getattr(self, name)!r}")

    @classmethod
    def fixed(cls, detect_range: float, absorption: float = 1.6) -> Receiver:
        """One threshold: an on-axis plane just heard at ``detect_range`` metres."""
        if not detect_range > 0:
            raise ValueError(f"detect_range must be > 0, got {detect_range!r}")
        return cls(kind="fixed", full=2.0 * detect_range, absorption=absorption)

    def threshold(self, clock: ArrayLike) -> FloatArray:
        """Threshold amplitude at ``clock`` metres of path since the cycle began."""
        c = np.asarray(clock, dtype=np.float64)
        if self.kind == "fixed":
            th = np.broadcast_to(spreading(self.full, self.absorption), c.shape).copy()
        else:
            th = tvg_threshold(
                c,
                start=self.start,
                full=self.full,
                steps=self.steps,
                exponent=self.exponent,
                absorption=self.absorption,
            )
        if self.margin_db == 0:
            return th
        return np.asarray(th * 10.0 ** (-self.margin_db / 20.0))

    @property
    def burst_fraction(self) -> float:
        """Fraction of its amplitude an envelope reaches by the end of the burst."""
        if self.rise_time == 0:
            return 1.0
        return -math.expm1(-self.pulse / self.rise_time)

    def required(self, path: ArrayLike) -> FloatArray:
        """Smallest amplitude heard at ``path`` (metres) in the receiver's own cycle.

        The echo's envelope must cross :meth:`threshold` before the burst
        ends: ``threshold(path) / (1 - exp(-pulse / rise_time))``.

        Examples
        --------
        >>> r = Receiver.fixed(6.5)
        >>> bool(r.required(2.0) == spreading(13.0, 1.6))
        True
        """
        return np.asarray(self.threshold(path) / self.burst_fraction)


#: The Polaroid 6500 ranging module as the paper's Sensus 200 ran it (paper
#: section 4.1: 15 cm to 10.7 m) and as the built-in replicas simulate it
#: (docs/simulator.md, *The receiver*): 16 gain steps from 0.30 m of path (2 x
#: 15 cm, no blanking) to full gain at 2 x 10.7 m, spreading compensated,
#: 1.6 dB/m absorption, an envelope rising with 108 us over the 16-cycle burst
#: at 49.4 kHz.
POLAROID_6500 = Receiver(
    kind="tvg",
    full=21.4,
    start=0.30,
    steps=16,
    exponent=1.0,
    absorption=1.6,
    rise_time=108e-6,
    pulse=16 / 49.4e3,
)
