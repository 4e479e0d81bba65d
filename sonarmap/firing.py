"""Arcs of a few readings at a time, for the on-line mappers' per-firing path.

:func:`sonarmap.arcs_from_readings` is written for whole runs: it validates
its output (:class:`~sonarmap.ArcSet`'s checks), counts every REP 117 status
with its own pass and derives each transducer's constants anew. For one
firing (three readings of the Nomad's front three) that fixed work is most
of the cost of an on-line update. :class:`FiringArcs` holds the sensor
array's constants once and builds the same arcs with the same arithmetic
(bit-identical arrays, the same :class:`~sonarmap.arcs.ArcStats`), skipping
the checks that cannot fail for arcs made from validated
:class:`~sonarmap.Readings`.

``tests/sonarmap/test_firing.py`` checks the equality on random readings
(hypothesis) and on every firing of a simulated run.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sonarmap.arcs import ArcSet, ArcStats, _bistatic_interval, effective_half_beamwidth
from sonarmap.errors import ReadingsError
from sonarmap.readings import Readings, SensorArray
from sonarmap.receiver import POLAROID_6500

__all__ = ["FiringArcs", "stack_arcs", "take_arcs"]

FloatArray = NDArray[np.float64]

_FIELDS = ("kind", "tx_xy", "rx_xy", "path", "phi_lo", "phi_hi", "tx_heading", "rx_heading",
           "tx", "rx", "source")  # fmt: skip


def _trusted(stats: ArcStats, arrays: dict[str, NDArray[Any]]) -> ArcSet:
    """An :class:`ArcSet` of arrays already of the right types, shapes and ranges.

    The caller guarantees what ``ArcSet.__post_init__`` would check (finite,
    within limits, ``phi_lo <= phi_hi < phi_lo + pi``, path beyond the focal
    distance); the arrays are made read-only, as ArcSet's own are.
    """
    arcs = object.__new__(ArcSet)
    for name in _FIELDS:
        a = arrays[name]
        a.flags.writeable = False
        object.__setattr__(arcs, name, a)
    object.__setattr__(arcs, "stats", stats)
    object.__setattr__(arcs, "_cache", {})
    return arcs


def stack_arcs(parts: list[ArcSet]) -> ArcSet:
    """The arcs of ``parts`` in order, without re-validating them (``stats`` summed)."""
    stats = ArcStats(**{name: sum(getattr(p.stats, name) for p in parts)
                        for name in ArcStats.__slots__})  # fmt: skip
    return _trusted(stats, {n: np.concatenate([getattr(p, n) for p in parts]) for n in _FIELDS})


def take_arcs(arcs: ArcSet, index: NDArray[np.int64]) -> ArcSet:
    """``arcs.take(index)`` for an integer index, without re-validating the arcs."""
    return _trusted(arcs.stats, {n: getattr(arcs, n)[index] for n in _FIELDS})


#: Up to this many readings the REP 117 counts are taken in plain Python (cheaper than numpy).
_FEW = 16


def _status_counts(path: FloatArray, valid: NDArray[np.bool_]) -> tuple[int, int, int, int]:
    """``no_echo, too_close, invalid, out_of_limits`` as :meth:`Readings.status_counts`."""
    if path.shape[0] > _FEW:
        finite = np.isfinite(path)
        return (int(np.count_nonzero(np.isposinf(path))), int(np.count_nonzero(np.isneginf(path))),
                int(np.count_nonzero(np.isnan(path))),
                int(np.count_nonzero(finite & ~valid)))  # fmt: skip
    no_echo = too_close = invalid = out = 0
    for p, v in zip(path.tolist(), valid.tolist(), strict=True):
        if p == math.inf:
            no_echo += 1
        elif p == -math.inf:
            too_close += 1
        elif p != p:
            invalid += 1
        elif not v:
            out += 1
    return no_echo, too_close, invalid, out


class FiringArcs:
    """``arcs_from_readings(readings)`` (default arguments) for a fixed sensor array, lean.

    Parameters
    ----------
    sensors : SensorArray
        The array every reading passed in comes from.

    Examples
    --------
    >>> import sonarmap as sm
    >>> run = sm.simulate("corner-90")
    >>> firing = run.readings.take([0, 1, 2])
    >>> FiringArcs(run.readings.sensors)(firing) == sm.arcs_from_readings(firing)
    True
    """

    #: ``arcs_from_readings``' default receiver, which this class reproduces.
    receiver = POLAROID_6500

    def __init__(self, sensors: SensorArray) -> None:
        self.sensors = sensors
        self._hbs: FloatArray | None
        if sensors.models is not None:
            self._hbs = np.asarray(sensors.half_beamwidths, dtype=np.float64)
            self._min: Any = np.asarray(sensors.min_ranges)
            self._max: Any = np.asarray(sensors.max_ranges)
            self._hb = math.nan
        else:
            hb = float(sensors.transducer.half_beamwidth)
            if not 0 < hb < math.pi / 2:
                raise ReadingsError(f"half_beamwidth must be in (0, pi/2), got {hb!r}")
            self._hbs, self._hb = None, hb
            self._min = sensors.transducer.min_range
            self._max = sensors.transducer.max_range

    def _bistatic(
        self,
        tx_pose: FloatArray,
        rx_pose: FloatArray,
        path: FloatArray,
        psi_t: FloatArray,
        psi_r: FloatArray,
        hb: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """``_bistatic_interval`` of ``effective_half_beamwidth`` (arcs.py), as
        ``arcs_from_readings`` computes them."""
        half = effective_half_beamwidth(path, hb, self.receiver)
        return _bistatic_interval(tx_pose, rx_pose, path, psi_t, psi_r, half)

    def valid(self, readings: Readings) -> NDArray[np.bool_]:
        """``readings.valid`` (finite range within the receiver's limits)."""
        r = readings.path / 2.0
        lo, hi = (self._min, self._max) if self._hbs is None else (
            self._min[readings.rx], self._max[readings.rx])  # fmt: skip
        return np.asarray(np.isfinite(r) & (r >= lo) & (r <= hi))  # (NaN compares silently)

    def __call__(self, readings: Readings, valid: NDArray[np.bool_] | None = None) -> ArcSet:
        """The arcs of ``readings``, equal to ``arcs_from_readings(readings)``.

        Parameters
        ----------
        readings : Readings
            Readings of this array (not checked).
        valid : numpy.ndarray of bool, optional
            ``self.valid(readings)``, when the caller has it already.
        """
        ok = self.valid(readings) if valid is None else valid
        path = readings.path
        no_echo, too_close, invalid, out = _status_counts(path, ok)
        tx_pose, rx_pose = readings.tx_pose, readings.rx_pose
        bistatic = readings.tx != readings.rx
        cand_mask = ok
        n_degenerate = 0
        if bistatic.any():
            d = rx_pose[:, :2] - tx_pose[:, :2]
            focal = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])  # np.linalg.norm's sum
            degenerate = ok & bistatic & ~(path > focal)  # (comparisons with NaN do not warn)
            n_degenerate = int(degenerate.sum())
            cand_mask = ok & ~degenerate
        cand = cand_mask.nonzero()[0]
        psi_t = tx_pose[cand, 2]
        psi_r = rx_pose[cand, 2]
        if self._hbs is None:
            hb_c = np.full(cand.shape[0], self._hb)
        else:
            hb_c = self._hbs[readings.tx[cand]]
        lo, hi = -hb_c, hb_c.copy()
        bi = bistatic[cand]
        keep_all = True
        if bi.any():
            rows = cand[bi]
            blo, bhi = self._bistatic(
                tx_pose[rows], rx_pose[rows], path[rows], psi_t[bi], psi_r[bi], hb_c[bi]
            )
            lo[bi], hi[bi] = blo, bhi
            keep_all = bool((blo <= bhi).all())
        if keep_all:
            sel, n_keep = cand, cand.shape[0]
            start = np.pi - np.mod(np.pi - (psi_t + lo), 2.0 * np.pi)  # wrap_angle
            width = hi - lo
            head_t, head_r = psi_t, psi_r
        else:
            keep = lo <= hi
            sel = cand[keep]
            n_keep = sel.shape[0]
            start = np.pi - np.mod(np.pi - (psi_t[keep] + lo[keep]), 2.0 * np.pi)
            width = hi[keep] - lo[keep]
            head_t, head_r = psi_t[keep], psi_r[keep]
        stats = ArcStats(
            readings=int(path.shape[0]),
            arcs=int(n_keep),
            no_echo=no_echo,
            too_close=too_close,
            invalid=invalid,
            out_of_limits=out,
            degenerate=n_degenerate,
            no_common_beam=int(cand.shape[0] - n_keep),
        )
        return _trusted(
            stats,
            {
                "kind": bistatic[sel].astype(np.int8),
                "tx_xy": tx_pose[sel, :2],
                "rx_xy": rx_pose[sel, :2],
                "path": path[sel],
                "phi_lo": start,
                "phi_hi": start + width,
                "tx_heading": head_t,
                "rx_heading": head_r,
                "tx": readings.tx[sel],
                "rx": readings.rx[sel],
                "source": sel,
            },
        )
