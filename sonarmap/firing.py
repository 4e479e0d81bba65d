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

from sonarmap import _online_jit
from sonarmap.arcs import ArcSet, ArcStats, _bistatic_interval, effective_half_beamwidth
from sonarmap.errors import ReadingsError
from sonarmap.readings import Readings, SensorArray
from sonarmap.receiver import POLAROID_6500, spreading

__all__ = ["FiringArcs", "stack_arcs", "take_arcs"]

FloatArray = NDArray[np.float64]

_FIELDS = ("kind", "tx_xy", "rx_xy", "path", "phi_lo", "phi_hi", "tx_heading", "rx_heading",
           "tx", "rx", "source")  # fmt: skip


def _trusted(
    stats: ArcStats, arrays: dict[str, NDArray[Any]], *, read_only: bool = False
) -> ArcSet:
    """An :class:`ArcSet` of arrays already of the right types, shapes and ranges.

    The caller guarantees what ``ArcSet.__post_init__`` would check (finite,
    within limits, ``phi_lo <= phi_hi < phi_lo + pi``, path beyond the focal
    distance); the arrays are made read-only, as ArcSet's own are (``read_only``:
    they are already, views of read-only arrays).
    """
    arcs = object.__new__(ArcSet)
    for name in _FIELDS:
        a = arrays[name]
        if not read_only:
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
        # With numba (sonarmap._online_jit): the same arithmetic in compiled calls, the
        # transcendental functions still numpy's; the receiver's constants as
        # effective_half_beamwidth computes them.
        self._fast = _online_jit.enabled()
        #: After a compiled call (``compiled``): each arc's half beam, in radians, the
        #: effective one (``effective_half_beamwidth`` of its path) for a bistatic arc, the
        #: transmitter's nominal one for a circle; a view the next call replaces.
        self.beams: FloatArray | None = None
        rec = self.receiver
        self._hbs_or_none = np.zeros(0) if self._hbs is None else self._hbs
        # valid's limits for the kernel: one pair, or one per receiver
        none = np.zeros(0)
        uniform = self._hbs is None
        self._lo = float(self._min) if uniform else 0.0
        self._hi = float(self._max) if uniform else 0.0
        self._mins = none if uniform else np.asarray(self._min, dtype=np.float64)
        self._maxs = none if uniform else np.asarray(self._max, dtype=np.float64)
        self._counted: tuple[Readings, NDArray[np.bool_], NDArray[np.int64]] | None = None
        self._rec = (
            float(rec.absorption), rec.kind == "tvg", float(rec.start), float(rec.full),
            (rec.full - rec.start) / rec.steps, int(rec.steps),
        )  # fmt: skip
        self._spread_full = float(spreading(rec.full, rec.absorption))
        self._margin = (10.0 ** (-rec.margin_db / 20.0), rec.margin_db != 0, rec.burst_fraction)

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

    @property
    def compiled(self) -> bool:
        """Whether calls run the compiled kernels (and set :attr:`beams`)."""
        return self._fast

    def valid(self, readings: Readings) -> NDArray[np.bool_]:
        """``readings.valid`` (finite range within the receiver's limits)."""
        r = readings.path / 2.0
        lo, hi = (self._min, self._max) if self._hbs is None else (
            self._min[readings.rx], self._max[readings.rx])  # fmt: skip
        return np.asarray(np.isfinite(r) & (r >= lo) & (r <= hi))  # (NaN compares silently)

    def echoes(self, readings: Readings) -> NDArray[np.bool_] | None:
        """:meth:`valid`, or None when no reading is valid (nothing to draw).

        Compiled, the REP 117 counts are taken in the same pass and kept for the
        next call on these ``readings`` with this mask.
        """
        if not self._fast:
            ok = self.valid(readings)
            return ok if ok.any() else None
        n = readings.path.shape[0]
        ok = np.empty(n, dtype=np.bool_)
        counts = np.empty(4, dtype=np.int64)
        anyone = _online_jit.KERNELS["valid"](readings.path, readings.rx, self._mins, self._maxs,
                                              self._lo, self._hi, ok, counts)  # fmt: skip
        self._counted = (readings, ok, counts)
        return ok if anyone else None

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
        if self._fast:
            got = self._counted
            if got is not None and got[0] is readings and got[1] is ok:
                c = got[2].tolist()
                counts = (c[0], c[1], c[2], c[3])
            else:
                counts = _status_counts(path, ok)
            self._counted = None
            return self._compiled(readings, ok, counts)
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

    def _compiled(
        self, readings: Readings, ok: NDArray[np.bool_], counts: tuple[int, int, int, int]
    ) -> ArcSet:
        """:meth:`__call__` by the kernels of :mod:`sonarmap._online_jit` (the same arcs)."""
        k = _online_jit.KERNELS
        path, tx, rx = readings.path, readings.tx, readings.rx
        tp, rp = readings.tx_pose, readings.rx_pose
        n = path.shape[0]
        absorption, tvg, start, full, width, steps = self._rec
        idx = np.empty((2, n), dtype=np.int64)
        v = np.empty((3, n))
        degenerate, nc, nb = k["candidates"](
            path, tx, rx, tp, rp, ok, self._hbs_or_none, self._hb, absorption, tvg, start,
            full, width, steps, idx, v,
        )  # fmt: skip
        cand, bi = idx[0, :nc], idx[1, :nb]
        s = np.empty((13, nb))
        if nb:  # effective_half_beamwidth and _receiver_edges, numpy's transcendentals
            e10 = 10.0 ** v[1, :nb]
            pw = (full / v[2, :nb]) ** self.receiver.exponent if tvg else e10
            margin, has_margin, burst = self._margin
            k["ratio"](e10, pw, path, cand, bi, self._spread_full, margin, has_margin, burst,
                       tvg, s)  # fmt: skip
            k["edges"](np.log(s[8]), v, path, tp, rp, cand, bi, s)
            alpha_r = np.arctan2(s[4], s[5])
            chi = s[6:8]
            cos4 = np.cos(np.concatenate((chi - alpha_r, chi)))
            k["arc_ends"](cos4, np.sin(chi), tp, rp, cand, bi, s)
            ang = np.arctan2(s[9:11], s[11:13])
        else:
            ang = s[:2]
        fout = np.empty((6, nc))
        iout = np.empty((3, nc), dtype=np.int64)
        xy = np.empty((2, nc, 2))
        kind = np.empty(nc, dtype=np.int8)
        m = k["select"](ang, s, v, cand, bi, tx, rx, path, tp, rp, fout, iout, xy, kind)
        self.beams = fout[5, :m]
        for base in (fout, iout, xy, kind):  # the arcs' views: read-only
            base.flags.writeable = False
        no_echo, too_close, invalid, out = counts
        stats = ArcStats(
            readings=int(n),
            arcs=int(m),
            no_echo=no_echo,
            too_close=too_close,
            invalid=invalid,
            out_of_limits=out,
            degenerate=int(degenerate),
            no_common_beam=int(nc - m),
        )
        return _trusted(
            stats,
            {
                "kind": kind[:m],
                "tx_xy": xy[0, :m],
                "rx_xy": xy[1, :m],
                "path": fout[0, :m],
                "phi_lo": fout[1, :m],
                "phi_hi": fout[2, :m],
                "tx_heading": fout[3, :m],
                "rx_heading": fout[4, :m],
                "tx": iout[1, :m],
                "rx": iout[2, :m],
                "source": iout[0, :m],
            },
            read_only=True,
        )
