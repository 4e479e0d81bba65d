"""Stage 0 of the pipeline: the raw echoes.

:class:`SensorArray` describes the transducers (their mounts in the robot frame
and the transducer model); :class:`Readings` holds one row per received echo
(or non-echo) as a struct of arrays.

Conventions
-----------
Lengths are in metres, angles in radians counter-clockwise from +x, wrapped to
(-pi, pi]. A reading's ``path`` is the total acoustic path transmitter ->
reflector -> receiver; ``range = path / 2`` is the monostatic-equivalent range.
Missing echoes follow REP 117: ``+inf`` means nothing detected within the
maximum range, ``-inf`` means an object too close to measure, ``NaN`` an invalid
measurement. None of them ever becomes an arc.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sonarmap._arrays import frozen
from sonarmap.errors import ReadingsError

__all__ = [
    "ARRAY_PRESETS",
    "PRESET_TRANSDUCERS",
    "TRANSDUCER_PRESETS",
    "Readings",
    "SensorArray",
    "TransducerLabel",
    "TransducerModel",
    "wrap_angle",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


#: Largest coordinate a reading's poses may have, in metres (as a grid's, see
#: :data:`sonarmap.grid.MAX_COORDINATE`): beyond it float64 keeps too few digits.
MAX_POSITION = 1e7


def _real(name: str, value: Any) -> NDArray[Any]:
    """``value`` as an array of real numbers (bool, integer or float), or a ReadingsError."""
    try:
        a = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ReadingsError(f"{name} must be an array of numbers: {exc}") from None
    if a.dtype.kind == "O":
        try:
            a = a.astype(np.float64)
        except (TypeError, ValueError):
            raise ReadingsError(f"{name} must hold real numbers, got objects") from None
    if a.dtype.kind not in "biuf":
        raise ReadingsError(f"{name} must hold real numbers, got dtype {a.dtype}")
    return a


def wrap_angle(angle: ArrayLike) -> FloatArray:
    """Wrap angles to (-pi, pi].

    Parameters
    ----------
    angle : array_like
        Angles in radians.

    Returns
    -------
    numpy.ndarray
        The same angles in (-pi, pi], as float64.
    """
    a = np.asarray(angle, dtype=np.float64)
    wrapped = np.pi - np.mod(np.pi - a, 2.0 * np.pi)
    return np.asarray(wrapped, dtype=np.float64)


@dataclass(frozen=True, slots=True, kw_only=True)
class TransducerModel:
    """The acoustic model of one kind of transducer.

    Attributes
    ----------
    name : str
        Preset name, e.g. ``"polaroid-6500"``.
    half_beamwidth : float
        Half-angle of the nominal beam, in radians; arcs span ``heading +/- half_beamwidth``.
    min_range : float
        Shortest measurable range, in metres (echoes nearer are blanked).
    max_range : float
        Longest measurable range, in metres.
    frequency : float
        Carrier frequency, in hertz (used by amplitude models only).
    aperture_radius : float
        Radius of the transducer face, in metres (used by amplitude models only).
    """

    name: str = "custom"
    half_beamwidth: float
    min_range: float
    max_range: float
    frequency: float = 49.4e3
    aperture_radius: float = 0.02

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ReadingsError(f"transducer name must be a string, got {self.name!r}"[:120])
        for key in ("half_beamwidth", "min_range", "max_range", "frequency", "aperture_radius"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int | float | np.number):
                raise ReadingsError(f"transducer {key} must be a number, got {value!r}"[:120])
            if not math.isfinite(value):
                raise ReadingsError(f"transducer {key} must be finite, got {value!r}")
        for key in ("frequency", "aperture_radius"):
            if not getattr(self, key) > 0:
                raise ReadingsError(f"transducer {key} must be > 0, got {getattr(self, key)!r}")
        if not (0.0 < self.half_beamwidth < math.pi / 2):
            deg = math.degrees(self.half_beamwidth)
            raise ReadingsError(f"half_beamwidth must be in (0, 90) degrees, got {deg:g}")
        if not (0.0 <= self.min_range < self.max_range) or not math.isfinite(self.max_range):
            raise ReadingsError(
                f"need 0 <= min_range < max_range < inf, got {self.min_range!r}, {self.max_range!r}"
            )

    @classmethod
    def preset(cls, name: str, **overrides: float) -> TransducerModel:
        """Return a named transducer model, optionally with some fields overridden.

        Parameters
        ----------
        name : str
            One of :data:`TRANSDUCER_PRESETS`.
        **overrides : float
            ``half_beamwidth`` (rad), ``min_range`` or ``max_range`` (m), ...
        """
        try:
            base = TRANSDUCER_PRESETS[name]
        except KeyError:
            known = ", ".join(sorted(TRANSDUCER_PRESETS))
            raise ReadingsError(
                f"unknown transducer preset {name!r}; choose from: {known}"
            ) from None
        fields = {
            "name": base.name,
            "half_beamwidth": base.half_beamwidth,
            "min_range": base.min_range,
            "max_range": base.max_range,
            "frequency": base.frequency,
            "aperture_radius": base.aperture_radius,
        }
        unknown = set(overrides) - set(fields)
        if unknown:
            raise ReadingsError(f"unknown transducer field(s): {', '.join(sorted(unknown))}")
        fields.update(overrides)
        return cls(**fields)  # type: ignore[arg-type]


#: Transducer presets. ``polaroid-6500``: the Polaroid 6500 series ranging module
#: of the Nomad 200's Sensus 200 (25 degree beam, 0.15-10.7 m, paper section 4.1).
#: ``pioneer-sonar``: the Pioneer 3 rings as ARIA reports them: ranges up to
#: 5 m (``ArSonarDevice``'s maximum range, 5000 mm; ARIA reports 5000 mm when
#: nothing echoes), the same 600-series electrostatic transducer beam (25
#: degrees) and a 0.1 m near limit (an assumption: ARIA publishes none).
TRANSDUCER_PRESETS: dict[str, TransducerModel] = {
    "polaroid-6500": TransducerModel(
        name="polaroid-6500",
        half_beamwidth=math.radians(12.5),
        min_range=0.15,
        max_range=10.7,
        frequency=49.4e3,
        aperture_radius=0.02,
    ),
    "pioneer-sonar": TransducerModel(
        name="pioneer-sonar",
        half_beamwidth=math.radians(12.5),
        min_range=0.1,
        max_range=5.0,
        frequency=49.4e3,
        aperture_radius=0.02,
    ),
}

_NOMAD_RING_RADIUS = 0.2305  # m, Nomad 200 sonar ring (research/algorithms.md 1.4)


def _ring(indices: Sequence[int]) -> FloatArray:
    step = 2.0 * math.pi / 16
    rows = [
        (
            _NOMAD_RING_RADIUS * math.cos(k * step),
            _NOMAD_RING_RADIUS * math.sin(k * step),
            float(wrap_angle(k * step)),
        )
        for k in indices
    ]
    return np.asarray(rows, dtype=np.float64)


#: Array presets: robot-frame mounts ``(x, y, heading)`` of the Nomad 200 ring of
#: 16 (sensor 0 forward, numbered counter-clockwise, 22.5 degrees apart on a
#: 0.2305 m ring) and its front 3 (sensors 15, 0, 1) and front 5 (14, 15, 0, 1, 2),
#: listed clockwise to counter-clockwise; and the Pioneer 3 rings (``pioneer-p3dx``,
#: ``pioneer-p3at``: 16 sonars, ARIA's numbering; ``-front8``: sonars 0-7).
ARRAY_PRESETS: dict[str, FloatArray] = {
    "nomad200-ring16": _ring(range(16)),
    "nomad200-front3": _ring([15, 0, 1]),
    "nomad200-front5": _ring([14, 15, 0, 1, 2]),
}


def _aria(units: Sequence[tuple[int, int, int]]) -> FloatArray:
    rows = [(x / 1000.0, y / 1000.0, float(wrap_angle(math.radians(h)))) for x, y, h in units]
    return np.asarray(rows, dtype=np.float64)


# ``SonarUnit <k> <x mm> <y mm> <heading deg>`` lines 0-15 of ARIA's robot parameter
# files params/p3dx-sh.p and params/p3at-sh.p (reedhedges/AriaCoda, the maintained
# fork of ARIA 2.9): sonar 0-7 the front ring left to right, 8-15 the rear ring
# right to left.
_P3DX = (
    (69, 136, 90), (114, 119, 50), (148, 78, 30), (166, 27, 10),
    (166, -27, -10), (148, -78, -30), (114, -119, -50), (69, -136, -90),
    (-157, -136, -90), (-203, -119, -130), (-237, -78, -150), (-255, -27, -170),
    (-255, 27, 170), (-237, 78, 150), (-203, 119, 130), (-157, 136, 90),
)  # fmt: skip
_P3AT = (
    (147, 136, 90), (193, 119, 50), (227, 79, 30), (245, 27, 10),
    (245, -27, -10), (227, -79, -30), (193, -119, -50), (147, -136, -90),
    (-144, -136, -90), (-189, -119, -130), (-223, -79, -150), (-241, -27, -170),
    (-241, 27, 170), (-223, 79, 150), (-189, 119, 130), (-144, 136, 90),
)  # fmt: skip
ARRAY_PRESETS.update(
    {
        "pioneer-p3dx": _aria(_P3DX),
        "pioneer-p3dx-front8": _aria(_P3DX[:8]),
        "pioneer-p3at": _aria(_P3AT),
        "pioneer-p3at-front8": _aria(_P3AT[:8]),
    }
)

#: The transducer model each array preset uses unless told otherwise.
PRESET_TRANSDUCERS: dict[str, str] = {
    name: "pioneer-sonar" if name.startswith("pioneer") else "polaroid-6500"
    for name in ARRAY_PRESETS
}


@dataclass(frozen=True, slots=True, kw_only=True)
class TransducerLabel:
    """Where one transducer's data came from in a recording (e.g. a ROS bag).

    Attributes
    ----------
    topic : str
        The topic its readings were on (``""`` when unknown).
    frame : str
        Its frame (``header.frame_id`` of its messages; ``""`` when unknown).
    index : int
        Its number in the recording (15 for ``/sonar/s15``; ``-1`` when it had none).
    z : float
        Height of its mount above the robot's base frame, in metres (kept so a
        bag written back holds the recorded 3-D mount; maps are 2-D).
    """

    topic: str = ""
    frame: str = ""
    index: int = -1
    z: float = 0.0


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class SensorArray:
    """The transducers of a robot and their acoustic models.

    Attributes
    ----------
    mounts : numpy.ndarray, shape (n, 3)
        Robot-frame ``(x, y, heading)`` of each transducer, in metres and radians.
    transducer : TransducerModel
        The model all transducers share (the nominal one when ``models`` is given).
    name : str
        Preset name or ``"custom"``.
    models : tuple of TransducerModel, optional
        One model per transducer, when they differ (e.g. a bag whose Range
        topics carry different ``field_of_view``/``min_range``/``max_range``);
        ``None``: every transducer is ``transducer``.
    labels : tuple of TransducerLabel, optional
        Where each transducer's data came from (topic, frame, original number,
        mount height), for readers of recordings; ``None`` when not known.
    """

    mounts: FloatArray
    transducer: TransducerModel = field(default_factory=lambda: TRANSDUCER_PRESETS["polaroid-6500"])
    name: str = "custom"
    models: tuple[TransducerModel, ...] | None = None
    labels: tuple[TransducerLabel, ...] | None = None

    def __post_init__(self) -> None:
        m = _real("mounts", self.mounts).astype(np.float64)
        if m.ndim != 2 or m.shape[1] != 3 or m.shape[0] < 1:
            raise ReadingsError(f"mounts must have shape (n, 3) with n >= 1, got {m.shape}")
        if not np.all(np.isfinite(m)):
            raise ReadingsError("mounts must be finite")
        m = m.copy()
        m[:, 2] = wrap_angle(m[:, 2])
        object.__setattr__(self, "mounts", frozen(m))
        for attr, cls in (("models", TransducerModel), ("labels", TransducerLabel)):
            items = getattr(self, attr)
            if items is None:
                continue
            items = tuple(items)
            if len(items) != m.shape[0]:
                raise ReadingsError(
                    f"{attr} must have one entry per transducer ({m.shape[0]}), got {len(items)}"
                )
            if not all(isinstance(x, cls) for x in items):
                raise ReadingsError(f"{attr} must hold {cls.__name__} objects")
            object.__setattr__(self, attr, items)

    @classmethod
    def preset(cls, name: str, *, transducer: TransducerModel | str | None = None) -> SensorArray:
        """Return a named array (see :data:`ARRAY_PRESETS`).

        Parameters
        ----------
        name : str
            ``nomad200-ring16``, ``nomad200-front3``, ``nomad200-front5``,
            ``pioneer-p3dx``, ``pioneer-p3dx-front8``, ``pioneer-p3at`` or
            ``pioneer-p3at-front8``.
        transducer : TransducerModel or str, optional
            The transducer model, or the name of a transducer preset; by default
            the preset's own (:data:`PRESET_TRANSDUCERS`).

        Examples
        --------
        >>> a = SensorArray.preset("pioneer-p3dx-front8")
        >>> len(a), a.transducer.name, [round(float(v), 3) for v in a.mounts[0]]
        (8, 'pioneer-sonar', [0.069, 0.136, 1.571])
        """
        try:
            mounts = ARRAY_PRESETS[name]
        except KeyError:
            known = ", ".join(sorted(ARRAY_PRESETS))
            raise ReadingsError(f"unknown array preset {name!r}; choose from: {known}") from None
        if transducer is None:
            transducer = PRESET_TRANSDUCERS[name]
        model = TransducerModel.preset(transducer) if isinstance(transducer, str) else transducer
        return cls(mounts=mounts, transducer=model, name=name)

    def __len__(self) -> int:
        return int(self.mounts.shape[0])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SensorArray):
            return NotImplemented
        return (
            self.name == other.name
            and self.transducer == other.transducer
            and np.array_equal(self.mounts, other.mounts)
            and self.models == other.models
            and self.labels == other.labels
        )

    __hash__ = None  # type: ignore[assignment]

    def model(self, k: int) -> TransducerModel:
        """The model of transducer ``k``."""
        return self.transducer if self.models is None else self.models[k]

    def _per(self, attr: str) -> FloatArray:
        if self.models is None:
            return np.full(len(self), float(getattr(self.transducer, attr)))
        return np.array([float(getattr(m, attr)) for m in self.models])

    def _shared(self, attr: str) -> float:
        values = self._per(attr)
        if np.any(values != values[0]):
            raise ReadingsError(
                f"the transducers have different {attr} values "
                f"({values.min():g}..{values.max():g}): use {attr}s"
            )
        return float(values[0])

    @property
    def half_beamwidths(self) -> FloatArray:
        """Half beamwidth of each transducer, in radians, shape (n,)."""
        return self._per("half_beamwidth")

    @property
    def min_ranges(self) -> FloatArray:
        """Minimum range of each transducer, in metres, shape (n,)."""
        return self._per("min_range")

    @property
    def max_ranges(self) -> FloatArray:
        """Maximum range of each transducer, in metres, shape (n,)."""
        return self._per("max_range")

    @property
    def half_beamwidth(self) -> float:
        """Half beamwidth of every transducer, in radians.

        Raises
        ------
        ReadingsError
            If the transducers' models differ in it (see :attr:`half_beamwidths`).
        """
        return self._shared("half_beamwidth")

    @property
    def min_range(self) -> float:
        """Minimum range, in metres (``ReadingsError`` if the transducers differ)."""
        return self._shared("min_range")

    @property
    def max_range(self) -> float:
        """Maximum range, in metres (``ReadingsError`` if the transducers differ)."""
        return self._shared("max_range")

    def to_dict(self) -> dict[str, Any]:
        """The array as plain JSON-ready values (see :meth:`from_dict`).

        Examples
        --------
        >>> a = SensorArray.preset("nomad200-front3")
        >>> SensorArray.from_dict(a.to_dict()) == a
        True
        """
        out: dict[str, Any] = {
            "name": self.name,
            "mounts": self.mounts.tolist(),
            "transducer": asdict(self.transducer),
        }
        if self.models is not None:
            out["models"] = [asdict(m) for m in self.models]
        if self.labels is not None:
            out["labels"] = [asdict(lab) for lab in self.labels]
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SensorArray:
        """The array :meth:`to_dict` wrote.

        Raises
        ------
        ReadingsError
            If a key is missing or a value is wrong (the message names it).
        """
        try:
            models = d.get("models")
            labels = d.get("labels")
            return cls(
                mounts=np.asarray(d["mounts"], dtype=np.float64),
                transducer=TransducerModel(**d["transducer"]),
                name=str(d.get("name", "custom")),
                models=None if models is None else tuple(TransducerModel(**m) for m in models),
                labels=None if labels is None else tuple(TransducerLabel(**x) for x in labels),
            )
        except ReadingsError:
            raise
        except KeyError as exc:
            raise ReadingsError(f"sensor array: missing key {exc}") from None
        except (TypeError, ValueError) as exc:
            raise ReadingsError(f"sensor array: {exc}") from None

    def world_poses(self, pose: ArrayLike, index: ArrayLike) -> FloatArray:
        """World poses of transducers at given robot poses.

        Parameters
        ----------
        pose : array_like, shape (N, 3)
            Robot ``(x, y, theta)`` in the world, metres and radians.
        index : array_like of int, shape (N,)
            Transducer index for each row.

        Returns
        -------
        numpy.ndarray, shape (N, 3)
            World ``(x, y, heading)`` of each transducer.
        """
        p = np.asarray(pose, dtype=np.float64).reshape(-1, 3)
        k = np.asarray(index, dtype=np.int64).reshape(-1)
        if np.any((k < 0) | (k >= len(self))):
            raise ReadingsError(f"transducer index out of range 0..{len(self) - 1}")
        m = self.mounts[k]
        c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
        out = np.empty((p.shape[0], 3))
        out[:, 0] = p[:, 0] + c * m[:, 0] - s * m[:, 1]
        out[:, 1] = p[:, 1] + s * m[:, 0] + c * m[:, 1]
        out[:, 2] = wrap_angle(p[:, 2] + m[:, 2])
        return out


_FIELDS = ("t", "tx", "rx", "pose", "tx_pose", "rx_pose", "path", "doi")


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Readings:
    """Sonar readings as a struct of arrays, one row per received echo or non-echo.

    Attributes
    ----------
    sensors : SensorArray
        The array the readings came from.
    t : numpy.ndarray, shape (N,)
        Firing time, in seconds.
    tx, rx : numpy.ndarray of int64, shape (N,)
        Transmitting and receiving transducer indices; monostatic rows have ``tx == rx``.
    pose : numpy.ndarray, shape (N, 3)
        Robot ``(x, y, theta)`` at firing, metres and radians.
    tx_pose, rx_pose : numpy.ndarray, shape (N, 3)
        World ``(x, y, heading)`` of the transmitter and the receiver.
    path : numpy.ndarray, shape (N,)
        Total acoustic path transmitter -> reflector -> receiver, in metres.
        ``+inf``: no echo within the maximum range; ``-inf``: too close to
        measure; ``NaN``: invalid (REP 117). Finite values must be >= 0.
    doi : numpy.ndarray, shape (N,)
        Direction of interest at firing, in radians; ``NaN`` where unknown.
    stamp_ns : numpy.ndarray of int64, shape (N,), optional
        The recorded stamps in integer nanoseconds (ROS bags), kept so that a
        recording written back has its stamps exactly; ``t`` is ``stamp_ns / 1e9``
        to within a microsecond. ``None`` when the readings were not recorded so.

    Notes
    -----
    Use :meth:`from_robot` to derive ``tx_pose``/``rx_pose`` from the mounts.
    Construction validates every shape and value and says exactly what is wrong.
    """

    sensors: SensorArray
    t: FloatArray
    tx: IntArray
    rx: IntArray
    pose: FloatArray
    tx_pose: FloatArray
    rx_pose: FloatArray
    path: FloatArray
    doi: FloatArray
    stamp_ns: IntArray | None = None

    def __post_init__(self) -> None:
        t = _real("t", self.t).astype(np.float64, copy=False)
        if t.ndim != 1:
            raise ReadingsError(f"t must be 1-D, got shape {t.shape}")
        n = t.shape[0]
        lengths = {"t": n}
        for name in ("tx", "rx", "pose", "tx_pose", "rx_pose", "path", "doi"):
            value = getattr(self, name)
            scalar = isinstance(value, np.ndarray) and value.ndim == 0
            lengths[name] = -1 if scalar or not hasattr(value, "__len__") else len(value)
        if len(set(lengths.values())) > 1:
            listed = ", ".join(f"{k} {v if v >= 0 else 'scalar'}" for k, v in lengths.items())
            raise ReadingsError(f"every column needs the same number of rows; got {listed}")
        n_sensors = len(self.sensors)
        arrays: dict[str, NDArray[Any]] = {"t": t}
        for name in ("tx", "rx"):
            raw = _real(name, getattr(self, name))
            if raw.shape != (n,):
                raise ReadingsError(f"{name} must have shape ({n},), got {raw.shape}")
            if raw.dtype.kind == "f":
                if not np.all(np.isfinite(raw)) or np.any(raw != np.round(raw)):
                    raise ReadingsError(f"{name} must hold integer transducer indices")
            elif raw.dtype.kind not in "iu" and n:
                raise ReadingsError(f"{name} must hold integer transducer indices, got {raw.dtype}")
            idx = raw.astype(np.int64)
            bad = np.flatnonzero((idx < 0) | (idx >= n_sensors))
            if bad.size:
                raise ReadingsError(
                    f"{name}[{bad[0]}] = {idx[bad[0]]} is not a transducer index "
                    f"(the array has {n_sensors})"
                )
            arrays[name] = idx
        for name in ("pose", "tx_pose", "rx_pose"):
            a = _real(name, getattr(self, name)).astype(np.float64, copy=False)
            if a.shape != (n, 3):
                raise ReadingsError(f"{name} must have shape ({n}, 3), got {a.shape}")
            bad = np.flatnonzero(~np.all(np.isfinite(a), axis=1))
            if bad.size:
                raise ReadingsError(f"{name}[{bad[0]}] is not finite: {a[bad[0]].tolist()}")
            far = np.flatnonzero(np.any(np.abs(a[:, :2]) > MAX_POSITION, axis=1))
            if far.size:
                raise ReadingsError(
                    f"{name}[{far[0]}] = {a[far[0]].tolist()} lies beyond +/-{MAX_POSITION:g} m"
                )
            a = a.copy()
            a[:, 2] = wrap_angle(a[:, 2])
            arrays[name] = a
        for name in ("path", "doi"):
            a = _real(name, getattr(self, name)).astype(np.float64, copy=False)
            if a.shape != (n,):
                raise ReadingsError(f"{name} must have shape ({n},), got {a.shape}")
            arrays[name] = a
        if not np.all(np.isfinite(t)):
            raise ReadingsError(f"t[{int(np.flatnonzero(~np.isfinite(t))[0])}] is not finite")
        neg = np.flatnonzero(np.isfinite(arrays["path"]) & (arrays["path"] < 0))
        if neg.size:
            raise ReadingsError(
                f"path[{neg[0]}] = {float(arrays['path'][neg[0]])!r} is negative "
                "(use -inf for 'too close', +inf for 'no echo', NaN for 'invalid')"
            )
        far = np.flatnonzero(np.isfinite(arrays["path"]) & (arrays["path"] > 2 * MAX_POSITION))
        if far.size:
            raise ReadingsError(
                f"path[{far[0]}] = {float(arrays['path'][far[0]])!r} is longer than "
                f"{2 * MAX_POSITION:g} m (use +inf for 'no echo')"
            )
        if np.any(np.isinf(arrays["doi"])):
            raise ReadingsError("doi must be finite or NaN")
        arrays["doi"] = np.where(np.isnan(arrays["doi"]), np.nan, wrap_angle(arrays["doi"]))
        # tx, rx (astype), the poses (copied to wrap headings) and doi (np.where) are new
        # arrays already; only t and path may still share memory with the caller's.
        fresh = {"tx", "rx", "pose", "tx_pose", "rx_pose", "doi"}
        for name, a in arrays.items():
            object.__setattr__(self, name, frozen(a, copy=None if name in fresh else True))
        if self.stamp_ns is not None:
            ns = np.asarray(self.stamp_ns)
            if ns.shape != (n,) or (n and ns.dtype.kind not in "iu"):
                raise ReadingsError(f"stamp_ns must be ({n},) integers, got {ns.shape} {ns.dtype}")
            ns = ns.astype(np.int64)
            off = np.flatnonzero(np.abs(ns / 1e9 - t) > 1e-6)
            if off.size:
                i = int(off[0])
                raise ReadingsError(
                    f"stamp_ns[{i}] = {ns[i]} ns disagrees with t[{i}] = {t[i]!r} s"
                )
            object.__setattr__(self, "stamp_ns", frozen(ns))

    @classmethod
    def from_robot(
        cls,
        *,
        sensors: SensorArray,
        t: ArrayLike,
        tx: ArrayLike,
        rx: ArrayLike,
        pose: ArrayLike,
        path: ArrayLike,
        doi: ArrayLike | None = None,
        stamp_ns: ArrayLike | None = None,
    ) -> Readings:
        """Build readings from robot poses, deriving transducer poses from the mounts.

        Parameters
        ----------
        sensors : SensorArray
        t, tx, rx, pose, path
            As the attributes of the same names.
        doi : array_like, optional
            Directions of interest; all ``NaN`` when omitted.
        stamp_ns : array_like of int, optional
            Recorded stamps in nanoseconds (see the attribute).
        """
        p = np.asarray(pose, dtype=np.float64)
        n = np.asarray(t).reshape(-1).shape[0]
        if p.shape != (n, 3):
            raise ReadingsError(f"pose must have shape ({n}, 3), got {p.shape}")
        txi, rxi = np.asarray(tx), np.asarray(rx)
        for name, idx in (("tx", txi), ("rx", rxi)):
            if idx.shape != (n,):
                raise ReadingsError(f"{name} must have shape ({n},), got {idx.shape}")
            if n and (idx.min() < 0 or idx.max() >= len(sensors)):
                raise ReadingsError(f"{name} holds an index outside 0..{len(sensors) - 1}")
        return cls(
            sensors=sensors,
            t=np.asarray(t, dtype=np.float64),
            tx=txi,
            rx=rxi,
            pose=p,
            tx_pose=sensors.world_poses(p, txi),
            rx_pose=sensors.world_poses(p, rxi),
            path=np.asarray(path, dtype=np.float64),
            doi=np.full(n, np.nan) if doi is None else np.asarray(doi, dtype=np.float64),
            stamp_ns=None if stamp_ns is None else np.asarray(stamp_ns),
        )

    @classmethod
    def empty(cls, sensors: SensorArray) -> Readings:
        """Readings with no rows."""
        z = np.zeros(0)
        z3 = np.zeros((0, 3))
        zi = np.zeros(0, dtype=np.int64)
        return cls(
            sensors=sensors, t=z, tx=zi, rx=zi, pose=z3, tx_pose=z3, rx_pose=z3, path=z, doi=z
        )

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Readings):
            return NotImplemented
        if (self.stamp_ns is None) != (other.stamp_ns is None):
            return False
        if (
            self.stamp_ns is not None
            and other.stamp_ns is not None
            and not np.array_equal(self.stamp_ns, other.stamp_ns)
        ):
            return False
        return self.sensors == other.sensors and all(
            np.array_equal(getattr(self, f), getattr(other, f), equal_nan=True) for f in _FIELDS
        )

    __hash__ = None  # type: ignore[assignment]

    @property
    def range(self) -> FloatArray:
        """Monostatic-equivalent range ``path / 2``, in metres."""
        return np.asarray(self.path / 2.0)

    @property
    def monostatic(self) -> NDArray[np.bool_]:
        """True where the transmitter also received (``tx == rx``)."""
        return np.asarray(self.tx == self.rx)

    @property
    def valid(self) -> NDArray[np.bool_]:
        """True where the reading is a usable echo (REP 117).

        A reading is valid when its path is finite and its monostatic-equivalent
        range lies in ``[min_range, max_range]`` of its receiver's model.
        Everything else (``+/-inf``, ``NaN``, finite values outside the limits)
        carries no position.
        """
        r = self.range
        s = self.sensors
        if s.models is None:
            lo: Any = s.transducer.min_range
            hi: Any = s.transducer.max_range
        else:
            lo, hi = s.min_ranges[self.rx], s.max_ranges[self.rx]
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(r) & (r >= lo) & (r <= hi)
        return np.asarray(ok)

    def status_counts(self) -> dict[str, int]:
        """Count readings by REP 117 status.

        Returns
        -------
        dict
            ``valid``, ``no_echo`` (+inf), ``too_close`` (-inf), ``invalid`` (NaN)
            and ``out_of_limits`` (finite but outside ``[min_range, max_range]``).
        """
        p = self.path
        valid = self.valid
        finite = np.isfinite(p)
        return {
            "valid": int(valid.sum()),
            "no_echo": int(np.sum(np.isposinf(p))),
            "too_close": int(np.sum(np.isneginf(p))),
            "invalid": int(np.sum(np.isnan(p))),
            "out_of_limits": int(np.sum(finite & ~valid)),
        }

    def take(self, index: ArrayLike) -> Readings:
        """Rows selected by an integer index or boolean mask, as new readings."""
        idx = np.asarray(index)
        return Readings(
            sensors=self.sensors,
            stamp_ns=None if self.stamp_ns is None else self.stamp_ns[idx],
            **{f: np.asarray(getattr(self, f))[idx] for f in _FIELDS},
        )

    @classmethod
    def concatenate(cls, parts: Sequence[Readings]) -> Readings:
        """Stack readings from the same sensor array row-wise."""
        if not parts:
            raise ReadingsError("nothing to concatenate")
        first = parts[0].sensors
        if any(p.sensors != first for p in parts[1:]):
            raise ReadingsError("cannot concatenate readings from different sensor arrays")
        stamps = [p.stamp_ns for p in parts]
        return cls(
            sensors=first,
            stamp_ns=None
            if any(ns is None for ns in stamps)
            else np.concatenate([np.asarray(ns) for ns in stamps]),
            **{f: np.concatenate([np.asarray(getattr(p, f)) for p in parts]) for f in _FIELDS},
        )
