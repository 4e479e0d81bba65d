"""Echo physics: which echo comes back first, and after how long.

For one *ray* (a transmitter ``T`` with heading ``psi_T`` and a receiver ``R``
with heading ``psi_R``; ``R == T`` for a monostatic reading) every candidate
acoustic path ``T -> surface(s) -> R`` is enumerated, each candidate is
tested for detectability (beam pattern, spreading, detection threshold, or
the ideal cone) and for occlusion of every leg, and the shortest detectable,
unoccluded path inside a listening window is the reading (paper section 2:
"only the very first echo is processed"). Candidates
(research/algorithms.md section 2.3):

``PLANE``
    Image method: mirror ``T`` in the segment's line to ``T'``; the echo
    exists where segment ``T'R`` crosses the segment; path ``|T' - R|``
    (``2 d`` monostatic).
``MULTIPATH``
    The same, through a sequence of 2 or 3 segments. Ordered pairs of
    segments meeting at a sharp vertex are always included: they are the
    two-bounce retro-reflection of a concave corner (path ``2 |T - V|`` for a
    monostatic reading in a 90 degree corner). Other sequences only up to
    ``multipath_order``.
``SMOOTH``
    A smooth polyline vertex reflects specularly where the bisector of the
    rays to ``T`` and ``R`` lies between its two normals.
``EDGE``
    Diffraction at a sharp vertex (convex edge, free end, corner tip): path
    ``|T - E| + |E - R|``, weak (``edge_gain``) or, in the ideal-cone mode,
    visible only within ``edge_half_angle`` and ``edge_max_range``.
``CYLINDER``
    The exact specular point: ``2 (|T - C| - rho)`` monostatic, the point
    minimising ``|T - Q| + |Q - R|`` (golden-section search) bistatic.
``ROUGH``
    Surface roughness: every surface is cut into facets of ``facet_spacing``;
    a facet whose normal is ``delta`` away from the bisector of the rays to
    ``T`` and ``R`` reflects with gain ``exp(-delta**2 / (2 roughness**2))``,
    times, with ``facet_echo="strip"``, the part of the first Fresnel zone a
    facet of its length covers (:func:`strip_fraction`).

Detectability
-------------
``mode="cone"`` (ideal): a candidate is heard when the departure and arrival
directions are within the half beamwidth ``theta0`` of the two boresights.
``mode="amplitude"``: the echo amplitude is::

    A = gain * B(theta_T) * B(theta_R) * 10**(-absorption * L / 20) / L

with ``B`` the one-way beam pattern (baffled circular piston
``|2 J1(k a sin theta) / (k a sin theta)|`` or Gaussian
``exp(-theta**2 / theta0**2)``), and it is heard when ``A`` reaches the
amplitude of a perpendicular plane on axis at ``detect_range``. The effective
cone therefore widens for strong, near echoes, as with real Polaroid
transducers.

Lengths are in metres and angles in radians.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sonarmap.readings import TransducerModel
from sonarmap.receiver import Receiver, crossing_delay, spreading, tvg_threshold
from sonarmap.sim.environment import Environment, occluded

__all__ = [
    "SPEED_OF_SOUND",
    "EchoKind",
    "EchoModel",
    "EchoResult",
    "beam_pattern",
    "crossing_delay",
    "spreading",
    "strip_fraction",
    "trace",
    "tvg_threshold",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Speed of sound in air at 20 degrees Celsius, in m/s (paper section 2, footnote 1).
SPEED_OF_SOUND = 343.3

_CHUNK_ELEMENTS = 600_000  # rays x candidates per block evaluated at once
_FRONT_MARGIN = 1e-6  # m: a segment this far behind a transducer is out of its beam


class EchoKind(IntEnum):
    """What produced an echo."""

    NONE = 0
    PLANE = 1
    MULTIPATH = 2
    SMOOTH = 3
    EDGE = 4
    CYLINDER = 5
    ROUGH = 6
    SPURIOUS = 7
    CROSSTALK = 8


@dataclass(frozen=True, slots=True, kw_only=True)
class EchoModel:
    """How echoes are detected.

    Attributes
    ----------
    mode : {"cone", "amplitude"}
        Ideal binary cone of the nominal half beamwidth, or the amplitude model.
    beam : {"piston", "gaussian"}
        One-way beam pattern of the amplitude model.
    detect_range : float or None
        Range, in metres, at which a perpendicular plane on axis is just
        detected (amplitude model); the transducer's maximum range when None.
    absorption : float
        Atmospheric absorption, in dB per metre of path (amplitude model;
        about 1.6 dB/m at 49.4 kHz, 20 degrees Celsius, 50 % humidity).
    roughness : float
        Standard deviation of the facet normals, in radians; 0 = perfect mirrors.
    facet_spacing : float
        Facet length of the roughness model, in metres.
    edge_gain : float
        Amplitude gain of a diffracting vertex (amplitude model).
    edge_half_angle : float or None
        Visibility half-angle of a diffracting vertex in the cone model, in
        radians; ``0.6 * half_beamwidth`` when None.
    edge_max_range : float
        Farthest range, in metres, at which a vertex diffracts in the cone model.
    reflectivity : float
        Amplitude gain of every bounce after the first (amplitude model).
    multipath_order : int
        Highest number of specular bounces (1 = direct echoes only; corner
        retro-reflections are always included).
    receiver : {"fixed", "tvg"}
        Amplitude model: one detection threshold for the whole listening
        period, or the Polaroid 6500's time-varying gain (:func:`tvg_threshold`).
    tvg_steps : int
        Number of gain steps of the ``"tvg"`` receiver (the TL851's 4-bit gain
        counter: at most 16).
    tvg_exponent : float
        The gain at the end of each step is ``(path / L_f)**tvg_exponent``
        times the full gain (1: the spherical spreading of the on-axis plane).
    blanking : float
        Receiver blanking after the transmission, in seconds (2.38 ms on the
        6500): echoes of a shorter path than ``c * blanking`` are not heard.
        0: the transducer's ``min_range`` alone.
    rise_time : float
        Time constant, in seconds, of the received envelope's rise
        (amplitude model): an echo of amplitude ``A`` crosses the threshold
        ``A_th`` after ``-rise_time * ln(1 - A_th / A)`` and the reading is
        that much late (:func:`crossing_delay`); 0 = at its onset.
    pulse_cycles : int
        Cycles of the transmitted burst (16 on the 6500): the envelope rises
        only while the burst lasts, so an echo whose envelope has not crossed
        the threshold by then is not heard (with ``rise_time > 0``).
    margin_db : float
        Receiver sensitivity above the just-detected plane, in dB (amplitude
        model): every threshold ``10**(-margin_db / 20)`` times lower, so the
        on-axis plane at ``detect_range`` is heard with this margin at full
        gain (:attr:`sonarmap.receiver.Receiver.margin_db`); 0 by default.
    facet_echo : {"mirror", "strip"}
        Amplitude of a roughness facet's echo (amplitude model). ``"mirror"``:
        as loud as a mirror plane at the same path, times the slope gain.
        ``"strip"``: the physical-optics echo of a strip of the facet's length
        ``w``, the part of the first Fresnel zone it covers,
        ``min(1, w sqrt((1/l_T + 1/l_R) / lambda))`` of the mirror's
        (:func:`strip_fraction`; ``l_T``, ``l_R`` the legs, ``lambda`` the
        wavelength).
    """

    mode: Literal["cone", "amplitude"] = "cone"
    beam: Literal["piston", "gaussian"] = "piston"
    detect_range: float | None = None
    absorption: float = 1.6
    roughness: float = 0.0
    facet_spacing: float = 0.02
    edge_gain: float = 0.1
    edge_half_angle: float | None = None
    edge_max_range: float = 3.0
    reflectivity: float = 1.0
    multipath_order: int = 1
    receiver: Literal["fixed", "tvg"] = "fixed"
    tvg_steps: int = 16
    tvg_exponent: float = 1.0
    blanking: float = 0.0
    rise_time: float = 0.0
    pulse_cycles: int = 16
    margin_db: float = 0.0
    facet_echo: Literal["mirror", "strip"] = "mirror"

    def __post_init__(self) -> None:
        if self.mode not in ("cone", "amplitude"):
            raise ValueError(f"mode must be 'cone' or 'amplitude', got {self.mode!r}")
        if self.beam not in ("piston", "gaussian"):
            raise ValueError(f"beam must be 'piston' or 'gaussian', got {self.beam!r}")
        if not 1 <= self.multipath_order <= 3:
            raise ValueError(f"multipath_order must be 1, 2 or 3, got {self.multipath_order!r}")
        for name in ("absorption", "roughness", "edge_gain", "edge_max_range", "reflectivity"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if self.facet_spacing <= 0:
            raise ValueError(f"facet_spacing must be > 0, got {self.facet_spacing!r}")
        if self.detect_range is not None and self.detect_range <= 0:
            raise ValueError(f"detect_range must be > 0, got {self.detect_range!r}")
        if self.receiver not in ("fixed", "tvg"):
            raise ValueError(f"receiver must be 'fixed' or 'tvg', got {self.receiver!r}")
        if not 1 <= self.tvg_steps <= 16:
            raise ValueError(f"tvg_steps must be 1-16, got {self.tvg_steps!r}")
        if self.facet_echo not in ("mirror", "strip"):
            raise ValueError(f"facet_echo must be 'mirror' or 'strip', got {self.facet_echo!r}")
        if self.pulse_cycles < 1:
            raise ValueError(f"pulse_cycles must be >= 1, got {self.pulse_cycles!r}")
        if not (math.isfinite(self.margin_db) and abs(self.margin_db) <= 120):
            raise ValueError(f"margin_db must be in [-120, 120], got {self.margin_db!r}")
        for name in ("tvg_exponent", "blanking", "rise_time"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")

    def listen_from(self, transducer: TransducerModel) -> float:
        """Shortest path heard, in metres: the blanking's or ``2 min_range``."""
        return max(2.0 * transducer.min_range, SPEED_OF_SOUND * self.blanking)

    def receiver_model(self, transducer: TransducerModel) -> Receiver:
        """The amplitude model's detector (:class:`sonarmap.receiver.Receiver`) on ``transducer``.

        The same object the map builder's effective beam uses
        (:func:`sonarmap.arcs.effective_half_beamwidth`): the built-in
        replicas' physics gives :data:`sonarmap.receiver.POLAROID_6500`.
        """
        rng = transducer.max_range if self.detect_range is None else self.detect_range
        full = 2.0 * rng
        return Receiver(
            kind=self.receiver,
            full=full,
            start=min(self.listen_from(transducer), 0.999 * full),
            steps=self.tvg_steps,
            exponent=self.tvg_exponent,
            absorption=self.absorption,
            rise_time=self.rise_time,
            pulse=self.pulse_cycles / transducer.frequency,
            margin_db=self.margin_db,
        )


@dataclass(frozen=True, slots=True, kw_only=True)
class EchoResult:
    """The first echo of each ray inside one listening window.

    Attributes
    ----------
    path : numpy.ndarray, shape (M,)
        Acoustic path ``T -> ... -> R`` in metres; ``+inf`` where nothing was heard.
    kind : numpy.ndarray of int8, shape (M,)
        :class:`EchoKind` of the echo.
    point : numpy.ndarray, shape (M, 2)
        First reflection point, in metres (NaN where nothing was heard).
    """

    path: FloatArray
    kind: NDArray[np.int8]
    point: FloatArray


_TABLE_SIZE = 8192


@functools.lru_cache(maxsize=16)
def _beam_table(beam: str, ka: float, half_beamwidth: float) -> FloatArray:
    """One-way pattern tabulated over ``s = sin(theta)`` in [0, 1] (front half only)."""
    s = np.linspace(0.0, 1.0, _TABLE_SIZE + 1)
    if beam == "gaussian":
        return np.asarray(np.exp(-((np.arcsin(s) / half_beamwidth) ** 2)))
    x = ka * s
    tau = (np.arange(512) + 0.5) * (np.pi / 512)  # midpoint rule for J1's Bessel integral
    j1 = np.cos(tau[None, :] - x[:, None] * np.sin(tau[None, :])).mean(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.asarray(np.where(x > 1e-9, np.abs(2.0 * j1 / x), 1.0))


def beam_pattern(
    cos_theta: ArrayLike, transducer: TransducerModel, beam: str = "piston"
) -> FloatArray:
    """One-way amplitude beam pattern as a function of ``cos(theta)``.

    Parameters
    ----------
    cos_theta : array_like
        Cosine of the angle off the boresight.
    transducer : TransducerModel
        Half beamwidth (``"gaussian"``) or frequency and aperture (``"piston"``).
    beam : {"piston", "gaussian", "cone"}
        ``"piston"``: baffled circular piston ``|2 J1(k a sin theta) / (k a sin theta)|``
        with ``k = 2 pi f / c`` and ``a`` the aperture radius;
        ``"gaussian"``: ``exp(-theta**2 / theta0**2)``; ``"cone"``: 1 inside the
        half beamwidth, else 0. Zero behind the transducer (``theta >= 90`` degrees).
        The first two are tabulated in ``sin(theta)`` and interpolated linearly.
    """
    c = np.clip(np.asarray(cos_theta, dtype=np.float64), -1.0, 1.0)
    if beam == "cone":
        return np.where(c >= math.cos(transducer.half_beamwidth), 1.0, 0.0)
    if beam not in ("piston", "gaussian"):
        raise ValueError(f"unknown beam pattern {beam!r}")
    ka = 2 * math.pi * transducer.frequency / SPEED_OF_SOUND * transducer.aperture_radius
    table = _beam_table(beam, round(ka, 9), transducer.half_beamwidth)
    pos = np.sqrt(np.maximum(0.0, 1.0 - c * c)) * _TABLE_SIZE
    i0 = np.minimum(pos.astype(np.int64), _TABLE_SIZE - 1)
    frac = pos - i0
    val = table[i0] * (1.0 - frac) + table[i0 + 1] * frac
    return np.where(c > 0, val, 0.0)


# ---------------------------------------------------------------------- blocks
@dataclass(slots=True)
class _Block:
    """Candidates of one kind for a chunk of rays, as heard by each of the detectors.

    The geometry (candidates, legs) is computed once; only the detection differs between
    the detectors (receiver cycles of different clock offsets), so ``paths[i]`` is what
    detector ``i`` measures.
    """

    kind: EchoKind
    paths: list[FloatArray]  # each (m, C); +inf where geometrically impossible or not heard
    legs: Callable[[NDArray[np.int64], NDArray[np.int64]], list[FloatArray]]


class _Rays:
    """A chunk of rays, with the quantities every block needs."""

    def __init__(self, t: FloatArray, pt: FloatArray, r: FloatArray, pr: FloatArray) -> None:
        self.t, self.r = t, r
        self.ct, self.st = np.cos(pt), np.sin(pt)
        self.cr, self.sr = np.cos(pr), np.sin(pr)
        self.m = t.shape[0]
        self.mono = bool(np.array_equal(t, r) and np.array_equal(pt, pr))


class _Detector:
    """Turns departure/arrival cosines, path lengths and gains into measured paths."""

    def __init__(
        self, model: EchoModel, transducer: TransducerModel, clock_offset: float = 0.0
    ) -> None:
        self.model = model
        self.transducer = transducer
        self.cone = model.mode == "cone"
        self.cos0 = math.cos(transducer.half_beamwidth)
        edge = model.edge_half_angle
        self.cos_edge = math.cos(0.6 * transducer.half_beamwidth if edge is None else edge)
        self.receiver = model.receiver_model(transducer)
        self.offset = clock_offset  # the receiver's cycle began this path after the firing
        self.pulse = self.receiver.pulse

    def spread(self, path: FloatArray) -> FloatArray:
        return spreading(path, self.model.absorption)

    def threshold_at(self, path: FloatArray) -> FloatArray:
        return self.receiver.threshold(path - self.offset)

    def measured(
        self,
        cos_t: FloatArray,
        cos_r: FloatArray,
        path: FloatArray,
        gain: FloatArray | float,
        *,
        edge: bool = False,
    ) -> FloatArray:
        """The path the receiver reports (``+inf`` where the echo is not heard)."""
        if self.cone:
            c = self.cos_edge if edge else self.cos0
            ok = (cos_t >= c) & (cos_r >= c)
            if edge:
                ok &= path <= 2.0 * self.model.edge_max_range
            return np.asarray(np.where(ok & (np.asarray(gain) > 0), path, np.inf))
        bt = beam_pattern(cos_t, self.transducer, self.model.beam)
        br = beam_pattern(cos_r, self.transducer, self.model.beam)
        amp = np.asarray(gain) * bt * br * self.spread(path)
        threshold = self.threshold_at(path)
        rise = self.model.rise_time
        delay = crossing_delay(amp, threshold, rise)
        if rise > 0:
            delay = np.where(delay <= self.pulse, delay, np.inf)
        return np.asarray(path + SPEED_OF_SOUND * delay)


def _legs_fixed(
    rays: _Rays, points: FloatArray
) -> Callable[[NDArray[np.int64], NDArray[np.int64]], list[FloatArray]]:
    def legs(rows: NDArray[np.int64], cols: NDArray[np.int64]) -> list[FloatArray]:
        return [rays.t[rows], points[cols], rays.r[rows]]

    return legs


def _point_block(rays: _Rays, pts: FloatArray) -> tuple[FloatArray, ...]:
    """Path, beam cosines, bisector and offsets from each ray's T and R to fixed points.

    Returns ``(path, cos_t, cos_r, bx, by, dxt, dyt, dxr, dyr)``, each of shape (m, C).
    """
    dxt = pts[None, :, 0] - rays.t[:, None, 0]
    dyt = pts[None, :, 1] - rays.t[:, None, 1]
    dxr = pts[None, :, 0] - rays.r[:, None, 0]
    dyr = pts[None, :, 1] - rays.r[:, None, 1]
    lt = np.maximum(np.hypot(dxt, dyt), 1e-12)
    lr = np.maximum(np.hypot(dxr, dyr), 1e-12)
    cos_t = (dxt * rays.ct[:, None] + dyt * rays.st[:, None]) / lt
    cos_r = (dxr * rays.cr[:, None] + dyr * rays.sr[:, None]) / lr
    # bisector of the directions from the point back to T and to R
    bx = -(dxt / lt + dxr / lr)
    by = -(dyt / lt + dyr / lr)
    return lt + lr, cos_t, cos_r, bx, by, dxt, dyt, dxr, dyr


def strip_fraction(
    width: FloatArray, leg_t: FloatArray, leg_r: FloatArray, wavelength: float
) -> FloatArray:
    """Echo of a reflecting strip as a fraction of a mirror plane's (physical optics).

    A plane's echo is the Kirchhoff integral over its whole first Fresnel zone;
    a strip of width ``w`` at its specular orientation integrates only
    ``|x| <= w / 2`` of ``exp(-i k x**2 (1/l_T + 1/l_R) / 2)``, which for a strip
    narrower than the zone is ``w sqrt((1/l_T + 1/l_R) / lambda)`` of the
    plane's amplitude (capped at 1, the plane's).

    Parameters
    ----------
    width : numpy.ndarray
        Strip widths, in metres.
    leg_t, leg_r : numpy.ndarray
        Distances from the strip to the transmitter and to the receiver, in metres.
    wavelength : float
        Wavelength, in metres.

    Returns
    -------
    numpy.ndarray
        Amplitude fractions in ``(0, 1]``.
    """
    zone = np.sqrt((1.0 / leg_t + 1.0 / leg_r) / wavelength)
    return np.asarray(np.minimum(1.0, width * zone))


def _facet_block(
    rays: _Rays,
    dets: Sequence[_Detector],
    pts: FloatArray,
    nrm: FloatArray,
    two_sided: BoolArray,
    sigma: float,
    widths: FloatArray | None = None,
) -> _Block:
    """Echoes of the roughness facets; ``widths`` (metres): strips (``facet_echo``)."""
    # The offsets from each ray's T and R to every facet, shape (m, C), as _point_block
    dxt = pts[None, :, 0] - rays.t[:, None, 0]
    dyt = pts[None, :, 1] - rays.t[:, None, 1]
    dxr = pts[None, :, 0] - rays.r[:, None, 0]
    dyr = pts[None, :, 1] - rays.r[:, None, 1]
    side_t = -(dxt * nrm[None, :, 0] + dyt * nrm[None, :, 1])  # (T - P) . n
    side_r = -(dxr * nrm[None, :, 0] + dyr * nrm[None, :, 1])
    facing = np.where(two_sided[None], side_t * side_r > 0, (side_t > 0) & (side_r > 0))
    # Only a facing facet in front of both transducers can be heard: elsewhere the gain or
    # the beam pattern (zero from 90 degrees off the boresight; the cone's edge is nearer)
    # is 0, so is the amplitude, and every detector (its threshold is positive) measures
    # +inf. In front: cos_t = (offset . boresight) / length > 0, so the numerators' signs
    # pick a superset of the pairs on the full (m, C) arrays and the rest (lengths,
    # cosines, bisectors) runs on those alone, the same elementwise arithmetic as
    # _point_block's on the full arrays.
    num_t = dxt * rays.ct[:, None] + dyt * rays.st[:, None]
    num_r = dxr * rays.cr[:, None] + dyr * rays.sr[:, None]
    live = np.flatnonzero(facing & (num_t > 0.0) & (num_r > 0.0))
    dxt, dyt = dxt.reshape(-1)[live], dyt.reshape(-1)[live]
    dxr, dyr = dxr.reshape(-1)[live], dyr.reshape(-1)[live]
    lt = np.maximum(np.hypot(dxt, dyt), 1e-12)
    lr = np.maximum(np.hypot(dxr, dyr), 1e-12)
    ct = num_t.reshape(-1)[live] / lt
    cr = num_r.reshape(-1)[live] / lr
    front = np.flatnonzero((ct > 0.0) & (cr > 0.0))
    live, ct, cr = live[front], ct[front], cr[front]
    dxt, dyt, dxr, dyr, lt, lr = (v[front] for v in (dxt, dyt, dxr, dyr, lt, lr))
    # bisector of the directions from the point back to T and to R
    bxl = -(dxt / lt + dxr / lr)
    byl = -(dyt / lt + dyr / lr)
    pl = lt + lr
    col = live % pts.shape[0]
    nx, ny = nrm[col, 0], nrm[col, 1]
    sign = np.where(side_t.reshape(-1)[live] >= 0, 1.0, -1.0)
    bnorm = np.maximum(np.hypot(bxl, byl), 1e-12)
    cos_d = sign * (bxl * nx + byl * ny) / bnorm
    delta = np.arccos(np.clip(cos_d, -1.0, 1.0))
    if dets[0].cone:
        gain = np.where(delta <= sigma, 1.0, 0.0)
    else:
        gain = np.exp(-0.5 * (delta / sigma) ** 2)
        if widths is not None:
            lam = SPEED_OF_SOUND / dets[0].transducer.frequency
            gain = gain * strip_fraction(widths[col], lt, lr, lam)
    measured = []
    for det in dets:
        full = np.full(side_t.shape, np.inf)
        full.reshape(-1)[live] = det.measured(ct, cr, pl, gain)
        measured.append(full)
    return _Block(EchoKind.ROUGH, measured, _legs_fixed(rays, pts))


def _vertex_block(
    rays: _Rays, dets: Sequence[_Detector], env: Environment, model: EchoModel
) -> list[_Block]:
    blocks = []
    pts = env.vert_xy
    path, cos_t, cos_r, bx, by = _point_block(rays, pts)[:5]
    smooth = env.vert_smooth
    if np.any(smooth):
        n1, n2 = env.vert_n1, env.vert_n2
        turn = np.arctan2(n1[:, 0] * n2[:, 1] - n1[:, 1] * n2[:, 0], np.sum(n1 * n2, axis=1))
        in_fan = np.zeros(path.shape, dtype=bool)
        for sgn in (1.0, -1.0):
            ax, ay = sgn * n1[None, :, 0], sgn * n1[None, :, 1]
            ang = np.arctan2(ax * by - ay * bx, ax * bx + ay * by)
            lo = np.minimum(0.0, turn)[None]
            hi = np.maximum(0.0, turn)[None]
            in_fan |= (ang >= lo) & (ang <= hi)
        fan = in_fan & smooth[None]
        measured = [np.where(fan, d.measured(cos_t, cos_r, path, 1.0), np.inf) for d in dets]
        blocks.append(_Block(EchoKind.SMOOTH, measured, _legs_fixed(rays, pts)))
    sharp = ~smooth
    if np.any(sharp):
        gain = model.edge_gain
        measured = [
            np.where(sharp[None], d.measured(cos_t, cos_r, path, gain, edge=True), np.inf)
            for d in dets
        ]
        blocks.append(_Block(EchoKind.EDGE, measured, _legs_fixed(rays, pts)))
    return blocks


def _in_front(env: Environment, at: FloatArray, c: FloatArray, s: FloatArray) -> BoolArray:
    """Whether each segment reaches the half-plane in front of each transducer, shape (m, S).

    ``False`` only where both of the segment's ends lie more than :data:`_FRONT_MARGIN`
    behind the line through the transducer ``at`` (shape (m, 2)) across its boresight
    ``(c, s)``: every point of the segment (and the bounce points found on it, within
    ``1e-9`` of it) is then at least 90 degrees off the boresight.
    """
    ends = []
    for e in (env.seg_a, env.seg_b):
        ends.append((e[None, :, 0] - at[:, 0, None]) * c[:, None])
        ends[-1] += (e[None, :, 1] - at[:, 1, None]) * s[:, None]
    return np.asarray(np.maximum(ends[0], ends[1]) > -_FRONT_MARGIN)


def _image_block(
    rays: _Rays,
    dets: Sequence[_Detector],
    env: Environment,
    seq: NDArray[np.int64],
    kind: EchoKind,
) -> _Block:
    """Specular paths through the segment sequences ``seq`` (shape (Q, n)), image method.

    Only the (ray, sequence) pairs whose first segment reaches the half-plane in front of
    T and whose last reaches the one in front of R (:func:`_in_front`) are candidates:
    any other path leaves T or arrives at R 90 degrees or more off its boresight, where
    the beam pattern (and so the amplitude; the cone is narrower) is 0, and every
    detector (its threshold is positive) measures +inf. The images of T are computed for
    the candidates, the bounce points, back from R, only for the pairs whose later bounce
    points were valid: a path through a given sequence is geometrically possible for few
    pairs, so the candidates are compacted after each bounce. Each pair's arithmetic is
    the same as on the full (m, Q) arrays.
    """
    m, (q, n) = rays.m, seq.shape
    # (rays, candidates) as x and y components: a dot product of two 2-vectors is
    # x0 * y0 + x1 * y1 either way (numpy's einsum over 2 components rounds the same
    # products and the same sum)
    front_t = _in_front(env, rays.t, rays.ct, rays.st)
    front_r = front_t if rays.mono else _in_front(env, rays.r, rays.cr, rays.sr)
    rows, cols = np.nonzero(front_t[:, seq[:, 0]] & front_r[:, seq[:, n - 1]])
    tx, ty = rays.t[:, 0, None], rays.t[:, 1, None]
    rx, ry = rays.r[:, 0, None], rays.r[:, 1, None]
    # T's image in each segment, once per segment, then in the rest of each sequence
    sax, say = env.seg_a[None, :, 0], env.seg_a[None, :, 1]
    snx, sny = env.seg_n[None, :, 0], env.seg_n[None, :, 1]
    h1 = (tx - sax) * snx + (ty - say) * sny
    f2 = 2.0 * h1
    fx, fy = tx - f2 * snx, ty - f2 * sny  # (m, S)
    seg = seq[cols, 0]
    images = [(fx[rows, seg], fy[rows, seg])]
    for k in range(1, n):
        ix, iy = images[-1]
        seg = seq[cols, k]
        ax, ay = env.seg_a[seg, 0], env.seg_a[seg, 1]
        nx, ny = env.seg_n[seg, 0], env.seg_n[seg, 1]
        h2 = 2.0 * ((ix - ax) * nx + (iy - ay) * ny)
        images.append((ix - h2 * nx, iy - h2 * ny))
    # The last bounce point, back from R, for every candidate: where the line from R to
    # the last image meets the last segment's line (seg: ax, ay, nx, ny), on the segment;
    # the earlier ones only for the pairs still possible
    if n == 1:
        ax, ay = env.seg_a[seg, 0], env.seg_a[seg, 1]
        nx, ny = env.seg_n[seg, 0], env.seg_n[seg, 1]
    rxc, ryc = rx[rows, 0], ry[rows, 0]
    dx, dy = images[n - 1][0] - rxc, images[n - 1][1] - ryc
    den_all = dx * nx
    den_all += dy * ny
    # (A - R) . n depends on the ray and the last segment only: once per segment
    num = ((sax - rx) * snx + (say - ry) * sny)[rows, seg]
    with np.errstate(divide="ignore", invalid="ignore"):
        u_all = np.divide(num, den_all, out=num)
        px, py = u_all * dx, u_all * dy  # R + u d, used only where u_all is in range
        px += rxc
        py += ryc
        s_all = px - ax
        s_all *= env.seg_u[seg, 0]
        sy = py - ay
        sy *= env.seg_u[seg, 1]
        s_all += sy
    ok_all = u_all >= -1e-9
    ok_all &= u_all < 1.0 - 1e-12
    ok_all &= s_all >= -1e-9
    ok_all &= s_all <= env.seg_len[seg] + 1e-9
    keep = np.flatnonzero(ok_all)
    rows, cols = rows[keep], cols[keep]
    images = [(ix[keep], iy[keep]) for ix, iy in images]
    prev = np.stack([px[keep], py[keep]], axis=-1)
    bounce: list[FloatArray] = [prev] * n  # bounce point k of each surviving pair
    for k in range(n - 2, -1, -1):
        ak, nk = env.seg_a[seq[cols, k]], env.seg_n[seq[cols, k]]
        d = np.stack([images[k][0], images[k][1]], axis=-1) - prev
        den = np.einsum("kc,kc->k", d, nk)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.einsum("kc,kc->k", ak - prev, nk) / den
        # u == 0 is the degenerate two-bounce path of a 90 degree corner through its
        # vertex (Q1 == Q2 == V): the limit of its retro-reflection, which is kept
        ok = (u >= -1e-9) & (u < 1.0 - 1e-12)
        # a pair failing ok is dropped below: its point stays at prev, so an infinite u
        # (d parallel to the wall) never overflows (ok's u are finite, as before)
        p = prev + np.where(ok, u, 0.0)[..., None] * d
        s = np.einsum("kc,kc->k", p - ak, env.seg_u[seq[cols, k]])
        ok &= (s >= -1e-9) & (s <= env.seg_len[seq[cols, k]] + 1e-9)
        keep = np.flatnonzero(ok)
        rows, cols, prev = rows[keep], cols[keep], p[keep]
        images = [(ix[keep], iy[keep]) for ix, iy in images]
        bounce = [b[keep] for b in bounce]
        bounce[k] = prev
    # each bounce: the points before and after lie on the same side (strictly for
    # T and R; an intermediate point may lie on the line only at a shared vertex)
    valid = np.ones(rows.size, dtype=bool)
    for k in range(n):
        ak, nk = env.seg_a[seq[cols, k]], env.seg_n[seq[cols, k]]
        before = rays.t[rows] if k == 0 else bounce[k - 1]
        after = rays.r[rows] if k == n - 1 else bounce[k + 1]
        sb = np.einsum("kc,kc->k", before - ak, nk)
        sa = np.einsum("kc,kc->k", after - ak, nk)
        if k == 0:
            valid &= np.abs(sb) > 1e-12
        else:
            sb = np.where(np.abs(sb) < 1e-9, 0.0, sb)
        if k == n - 1:
            valid &= np.abs(sa) > 1e-12
        else:
            sa = np.where(np.abs(sa) < 1e-9, 0.0, sa)
        valid &= sb * sa >= 0.0
    keep = np.flatnonzero(valid)
    rows, cols = rows[keep], cols[keep]
    bounce = [b[keep] for b in bounce]
    path = np.hypot(images[-1][0][keep] - rx[rows, 0], images[-1][1][keep] - ry[rows, 0])
    dep = bounce[0] - rays.t[rows]
    arr = bounce[-1] - rays.r[rows]
    ld = np.maximum(np.hypot(dep[..., 0], dep[..., 1]), 1e-12)
    la = np.maximum(np.hypot(arr[..., 0], arr[..., 1]), 1e-12)
    cos_t = (dep[..., 0] * rays.ct[rows] + dep[..., 1] * rays.st[rows]) / ld
    cos_r = (arr[..., 0] * rays.cr[rows] + arr[..., 1] * rays.sr[rows]) / la
    gain = dets[0].model.reflectivity ** (n - 1)
    measured = []
    for det in dets:
        full = np.full((m, q), np.inf)
        full[rows, cols] = det.measured(cos_t, cos_r, path, gain)
        measured.append(full)
    flat = rows * q + cols  # increasing: np.nonzero's order, kept by every compaction

    def legs(sel_rows: NDArray[np.int64], sel_cols: NDArray[np.int64]) -> list[FloatArray]:
        at = np.searchsorted(flat, sel_rows * q + sel_cols)
        return [rays.t[sel_rows], *(b[at] for b in bounce), rays.r[sel_rows]]

    return _Block(kind, measured, legs)


def _cylinder_block(rays: _Rays, dets: Sequence[_Detector], env: Environment) -> _Block:
    c = env.cylinders[:, :2]
    rho = env.cylinders[:, 2]
    t, r = rays.t[:, None, :], rays.r[:, None, :]
    mid = 0.5 * (t + r) - c[None]
    g0 = np.arctan2(mid[..., 1], mid[..., 0])

    def total(g: FloatArray) -> FloatArray:
        q = c[None] + rho[None, :, None] * np.stack([np.cos(g), np.sin(g)], axis=-1)
        return np.asarray(
            np.hypot(*np.moveaxis(t - q, -1, 0)) + np.hypot(*np.moveaxis(r - q, -1, 0))
        )

    mono = np.all(np.abs(t - r) < 1e-12, axis=-1)
    lo, hi = g0 - np.pi / 2, g0 + np.pi / 2
    phi = (math.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = hi - phi * (hi - lo), lo + phi * (hi - lo)
    f1, f2 = total(x1), total(x2)
    for _ in range(0 if mono.all() else 60):
        left = f1 < f2
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        x2n = np.where(left, x1, lo + phi * (hi - lo))
        x1n = np.where(left, hi - phi * (hi - lo), x2)
        f1, f2 = np.where(left, total(x1n), f2), np.where(left, f1, total(x2n))
        x1, x2 = x1n, x2n
    g = 0.5 * (lo + hi)
    tc = t - c[None]
    g = np.where(mono, np.arctan2(tc[..., 1], tc[..., 0]), g)
    normal = np.stack([np.cos(g), np.sin(g)], axis=-1)
    q = c[None] + rho[None, :, None] * normal
    dt, dr = q - t, q - r
    lt, lr = np.hypot(dt[..., 0], dt[..., 1]), np.hypot(dr[..., 0], dr[..., 1])
    dist_tc = np.hypot(tc[..., 0], tc[..., 1])
    path = np.where(mono, 2.0 * (dist_tc - rho[None]), lt + lr)
    outside = (dist_tc > rho[None]) & (np.hypot(*np.moveaxis(r - c[None], -1, 0)) > rho[None])
    facing = (np.sum(-dt * normal, axis=-1) > 0) & (np.sum(-dr * normal, axis=-1) > 0)
    cos_t = (dt[..., 0] * rays.ct[:, None] + dt[..., 1] * rays.st[:, None]) / np.maximum(lt, 1e-12)
    cos_r = (dr[..., 0] * rays.cr[:, None] + dr[..., 1] * rays.sr[:, None]) / np.maximum(lr, 1e-12)
    gain = np.sqrt(rho[None] / (rho[None] + 0.5 * path))
    seen = outside & facing
    measured = [np.where(seen, d.measured(cos_t, cos_r, path, gain), np.inf) for d in dets]

    def legs(rows: NDArray[np.int64], cols: NDArray[np.int64]) -> list[FloatArray]:
        return [rays.t[rows], q[rows, cols], rays.r[rows]]

    return _Block(EchoKind.CYLINDER, measured, legs)


@functools.lru_cache(maxsize=8)
def _sequences(env: Environment, order: int) -> tuple[tuple[int, NDArray[np.int64]], ...]:
    """Segment sequences of the image method: ``((n_bounces, seq (Q, n)), ...)``.

    Cached (read-only arrays) per environment (an :class:`Environment` is immutable and
    hashed by identity) and order: the wall follower traces its ring once a step.
    """
    out = _make_sequences(env, order)
    for _, seq in out:
        seq.setflags(write=False)
    return tuple(out)


def _make_sequences(env: Environment, order: int) -> list[tuple[int, NDArray[np.int64]]]:
    s = env.n_segments
    out: list[tuple[int, NDArray[np.int64]]] = []
    if s == 0:
        return out
    out.append((1, np.arange(s, dtype=np.int64)[:, None]))
    # a bounce between two nearly collinear segments (neighbours on a smooth curve)
    # would need grazing rays; such pairs are left out, except at corners
    lim = math.sin(env.smooth_turn)
    mid = 0.5 * (env.seg_a + env.seg_b)
    sep = mid[None, :, :] - mid[:, None, :]
    offset = np.abs(np.einsum("ijk,ik->ij", sep, env.seg_n))
    cross = np.abs(
        env.seg_u[:, None, 0] * env.seg_u[None, :, 1]
        - env.seg_u[:, None, 1] * env.seg_u[None, :, 0]
    )
    ok = ~((cross < lim) & (offset <= lim * np.hypot(sep[..., 0], sep[..., 1])))
    np.fill_diagonal(ok, False)
    if len(env.corner_pairs):
        ok[env.corner_pairs[:, 0], env.corner_pairs[:, 1]] = True
    if order >= 2:
        first, second = np.nonzero(ok)
        out.append((2, np.column_stack([first, second]).astype(np.int64)))
    elif len(env.corner_pairs):
        out.append((2, np.asarray(env.corner_pairs, dtype=np.int64)))
    if order >= 3:
        i, j, k = np.meshgrid(np.arange(s), np.arange(s), np.arange(s), indexing="ij")
        keep = ok[i, j] & ok[j, k]
        out.append((3, np.column_stack([i[keep], j[keep], k[keep]]).astype(np.int64)))
    return out


def _blocks(
    rays: _Rays,
    dets: Sequence[_Detector],
    env: Environment,
    model: EchoModel,
    facets: tuple[FloatArray, FloatArray, BoolArray],
    sequences: Sequence[tuple[int, NDArray[np.int64]]],
    widths: FloatArray | None = None,
) -> list[_Block]:
    blocks: list[_Block] = []
    for n, seq in sequences:
        kind = EchoKind.PLANE if n == 1 else EchoKind.MULTIPATH
        blocks.append(_image_block(rays, dets, env, seq, kind))
    if len(env.vert_xy):
        blocks.extend(_vertex_block(rays, dets, env, model))
    if env.n_cylinders:
        blocks.append(_cylinder_block(rays, dets, env))
    if model.roughness > 0 and len(facets[0]):
        pts, nrm, two = facets
        blocks.append(_facet_block(rays, dets, pts, nrm, two.astype(bool), model.roughness, widths))
    return blocks


def _select(
    env: Environment, blocks: list[_Block], det: int, lo: FloatArray, hi: FloatArray, m: int
) -> tuple[FloatArray, NDArray[np.int8], FloatArray]:
    """Shortest unoccluded candidate per ray with ``lo <= path <= hi``, as detector ``det``
    hears it."""
    paths = [b.paths[det] for b in blocks]
    widths = [p.shape[1] for p in paths]
    offsets = np.concatenate([[0], np.cumsum(widths)]).astype(np.int64)
    full = np.concatenate(paths, axis=1) if blocks else np.full((m, 0), np.inf)
    full = np.where((full >= lo[:, None]) & (full <= hi[:, None]), full, np.inf)
    path = np.full(m, np.inf)
    kind = np.zeros(m, dtype=np.int8)
    point = np.full((m, 2), np.nan)
    todo = np.arange(m)
    kbest = min(8, full.shape[1])
    while todo.size and kbest:
        sub = full[todo]
        if kbest < sub.shape[1]:
            idx = np.argpartition(sub, kbest - 1, axis=1)[:, :kbest]
        else:
            idx = np.broadcast_to(np.arange(sub.shape[1]), sub.shape).copy()
        vals = np.take_along_axis(sub, idx, axis=1)
        # exact ties (a 90 degree corner's retro-reflection and its tip's diffraction)
        # go to the candidate listed first: specular paths before diffraction
        order = np.argsort(vals + idx * 1e-15, axis=1, kind="stable")
        idx = np.take_along_axis(idx, order, axis=1)
        vals = np.take_along_axis(vals, order, axis=1)
        finite = np.isfinite(vals)
        blocked = np.ones(vals.shape, dtype=bool)
        firstpts = np.full((*vals.shape, 2), np.nan)
        bids = np.full(vals.shape, -1)
        rr, cc = np.nonzero(finite)
        if rr.size:
            rows, cols = todo[rr], idx[rr, cc]
            bid = np.searchsorted(offsets, cols, side="right") - 1
            first = np.full((rr.size, 2), np.nan)
            # every leg of every candidate in one occlusion test (each leg's own arithmetic)
            starts, ends, owner = [], [], []
            for b in np.unique(bid):
                sel = np.flatnonzero(bid == b)
                legs = blocks[b].legs(rows[sel], cols[sel] - offsets[b])
                for p0, p1 in itertools.pairwise(legs):
                    starts.append(p0)
                    ends.append(p1)
                    owner.append(sel)
                first[sel] = legs[1]
            hit = np.zeros(rr.size, dtype=bool)
            leg_hit = occluded(env, np.concatenate(starts), np.concatenate(ends))
            hit[np.concatenate(owner)[leg_hit]] = True
            blocked[rr, cc] = hit
            firstpts[rr, cc] = first
            bids[rr, cc] = bid
        good = finite & ~blocked
        has = good.any(axis=1)
        j = np.argmax(good, axis=1)
        win = np.flatnonzero(has)
        if win.size:
            path[todo[win]] = vals[win, j[win]]
            point[todo[win]] = firstpts[win, j[win]]
            kind[todo[win]] = [blocks[b].kind for b in bids[win, j[win]]]
        # rays whose k best were all finite and blocked may have a later candidate
        again = ~has & finite.all(axis=1)
        if np.any(again):
            r_again = todo[again]
            full[r_again[:, None], idx[again]] = np.inf
        todo = todo[again]
    return path, kind, point


def trace(
    env: Environment,
    model: EchoModel,
    transducer: TransducerModel,
    tx_pose: ArrayLike,
    rx_pose: ArrayLike,
    *,
    windows: Sequence[tuple[ArrayLike, ArrayLike]] | None = None,
    clock_offsets: Sequence[float] | None = None,
) -> list[EchoResult]:
    """First echo of every ray in each listening window.

    Parameters
    ----------
    env : Environment
        The surfaces.
    model : EchoModel
        Detection model.
    transducer : TransducerModel
        Half beamwidth, frequency, aperture and range limits.
    tx_pose, rx_pose : array_like, shape (M, 3)
        World ``(x, y, heading)`` of the transmitter and the receiver of each ray.
    windows : sequence of (lo, hi), optional
        Path windows in metres (scalars or arrays of shape (M,)); the default
        is one window ``[EchoModel.listen_from(transducer), 2 max_range]``:
        earlier echoes are blanked and later ones are never heard.
    clock_offsets : sequence of float, optional
        Per window, the path (metres) sound had travelled when the listening
        receiver's own cycle began (default 0): a time-varying-gain receiver
        judges an echo by the threshold of its own cycle at the echo's
        arrival (``path - offset``), as for stray echoes of the previous
        firing (cross-talk).

    Returns
    -------
    list of EchoResult
        One result per window.
    """
    tp = np.asarray(tx_pose, dtype=np.float64).reshape(-1, 3)
    rp = np.asarray(rx_pose, dtype=np.float64).reshape(-1, 3)
    if tp.shape != rp.shape:
        raise ValueError(f"tx_pose {tp.shape} and rx_pose {rp.shape} differ")
    m_all = tp.shape[0]
    if windows is None:
        windows = [(model.listen_from(transducer), 2.0 * transducer.max_range)]
    offsets = [0.0] * len(windows) if clock_offsets is None else [float(o) for o in clock_offsets]
    if len(offsets) != len(windows):
        raise ValueError(f"{len(offsets)} clock offsets for {len(windows)} windows")
    if model.receiver == "fixed" or model.mode == "cone":
        offsets = [0.0] * len(windows)  # one threshold for the whole period: no clock
    wins = [
        (
            np.broadcast_to(np.asarray(lo, dtype=np.float64), (m_all,)),
            np.broadcast_to(np.asarray(hi, dtype=np.float64), (m_all,)),
        )
        for lo, hi in windows
    ]
    # one detector per distinct clock offset; the geometry is shared by all of them
    detectors = {o: _Detector(model, transducer, o) for o in offsets}
    which = {o: i for i, o in enumerate(detectors)}
    facets = (
        env.facets(model.facet_spacing)
        if model.roughness > 0
        else (np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, dtype=bool))
    )
    widths = (
        env.facet_lengths(model.facet_spacing)
        if model.roughness > 0 and model.facet_echo == "strip" and model.mode == "amplitude"
        else None
    )
    sequences = _sequences(env, model.multipath_order)
    n_cand = max(1, len(facets[0]) + sum(len(q) * n for n, q in sequences))
    chunk = max(1, _CHUNK_ELEMENTS // n_cand)
    out_path = [np.full(m_all, np.inf) for _ in wins]
    out_kind = [np.zeros(m_all, dtype=np.int8) for _ in wins]
    out_point = [np.full((m_all, 2), np.nan) for _ in wins]
    for start in range(0, m_all, chunk):
        sl = slice(start, min(m_all, start + chunk))
        rays = _Rays(tp[sl, :2], tp[sl, 2], rp[sl, :2], rp[sl, 2])
        blocks = _blocks(rays, list(detectors.values()), env, model, facets, sequences, widths)
        for w, (lo, hi) in enumerate(wins):
            p, k, q = _select(env, blocks, which[offsets[w]], lo[sl], hi[sl], rays.m)
            out_path[w][sl], out_kind[w][sl], out_point[w][sl] = p, k, q
    return [EchoResult(path=p, kind=k, point=q) for p, k, q in zip(out_path, out_kind, out_point)]
