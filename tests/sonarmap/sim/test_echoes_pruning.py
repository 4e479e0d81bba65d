"""The tracer's shortcuts leave every reading as the full computation gives it, bit for bit.

The image method keeps only the (ray, sequence) pairs whose end segments reach the
half-plane in front of the transducers (``_in_front``); the rough facets compute their
lengths, cosines and bisectors only where a facet faces both transducers and lies in front
of them. Both are checked here against the computation without the shortcut.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sonarmap.readings import TransducerModel
from sonarmap.sim import EchoModel, Environment, trace
from sonarmap.sim import echoes as E

POLAROID = TransducerModel.preset("polaroid-6500")
# a room with an inner pillar and a slanted wall: every kind of segment pair
ENV = Environment.from_wkt(
    [
        "LINESTRING (0 0, 6 0, 6 4, 0 4, 0 0)",
        "LINESTRING (2 1.5, 3 1.5, 3 2.2, 2 2.2, 2 1.5)",
        "LINESTRING (4 0.5, 5.4 2.5)",
    ]
)
AMPLITUDE = EchoModel(
    mode="amplitude",
    receiver="tvg",
    rise_time=1.08e-4,
    roughness=0.07,
    facet_spacing=0.1,
    multipath_order=2,
)


def _poses(rng: np.random.Generator, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Random poses in free space, and receivers near them (bistatic) or on them."""
    xy = np.column_stack([rng.uniform(0.4, 5.6, m), rng.uniform(0.3, 3.7, m)])
    keep = ENV.clearance(xy) > 0.25
    xy = xy[keep]
    tx = np.column_stack([xy, rng.uniform(-math.pi, math.pi, xy.shape[0])])
    rx = tx.copy()
    half = xy.shape[0] // 2  # half of them bistatic: receiver 0.1-0.3 m away, own heading
    ang = rng.uniform(-math.pi, math.pi, half)
    rx[:half, :2] += rng.uniform(0.1, 0.3, half)[:, None] * np.column_stack(
        [np.cos(ang), np.sin(ang)]
    )
    rx[:half, 2] += rng.uniform(-0.5, 0.5, half)
    return tx, rx


def _trace_all(model: EchoModel, tx: np.ndarray, rx: np.ndarray) -> list[E.EchoResult]:
    windows = [(0.3, 21.4), (5.0, 26.4)]
    return trace(ENV, model, POLAROID, tx, rx, windows=windows, clock_offsets=[0.0, 5.0])


def _same(a: list[E.EchoResult], b: list[E.EchoResult]) -> None:
    for x, y in zip(a, b, strict=True):
        for f in ("path", "kind", "point"):
            u, v = getattr(x, f), getattr(y, f)
            assert u.dtype == v.dtype and u.shape == v.shape
            assert np.array_equal(u.view(np.uint8), v.view(np.uint8)), f


@pytest.mark.parametrize(
    "model",
    [
        AMPLITUDE,
        dataclasses.replace(AMPLITUDE, roughness=0.0, multipath_order=3),
        EchoModel(multipath_order=2),  # the ideal cone
    ],
    ids=["amplitude", "order-3", "cone"],
)
def test_image_method_shortcut_gives_the_full_computations_readings(model, monkeypatch):
    tx, rx = _poses(np.random.default_rng(3), 80 if model.multipath_order < 3 else 40)
    fast = _trace_all(model, tx, rx)
    # an infinite margin keeps every pair: the full (rays x sequences) computation
    monkeypatch.setattr(E, "_FRONT_MARGIN", math.inf)
    full = _trace_all(model, tx, rx)
    _same(fast, full)
    heard = np.isfinite(fast[0].path)
    assert heard.mean() > 0.25  # the comparison covers echoes, not only silence
    assert {E.EchoKind.PLANE, E.EchoKind.MULTIPATH} <= set(fast[0].kind[heard].tolist())


def test_in_front_is_false_only_for_segments_behind_the_transducer():
    rng = np.random.default_rng(5)
    tx, _ = _poses(rng, 200)
    c, s = np.cos(tx[:, 2]), np.sin(tx[:, 2])
    front = E._in_front(ENV, tx[:, :2], c, s)
    assert 0.2 < front.mean() < 0.9  # it does prune, and keeps
    # points along every segment, 1e-9 beyond its ends too, as far as the tracer accepts
    f = np.linspace(-1e-9, 1.0 + 1e-9, 201)
    pts = ENV.seg_a[:, None, :] + f[None, :, None] * (ENV.seg_b - ENV.seg_a)[:, None, :]
    off = pts[None] - tx[:, None, None, :2]  # (m, S, K, 2)
    along = off[..., 0] * c[:, None, None] + off[..., 1] * s[:, None, None]
    assert np.all(along[~front] < 0.0)  # every point of a pruned segment is behind


def _facet_block_reference(rays, dets, pts, nrm, two_sided, sigma):
    """The rough facets as computed on the full (rays x facets) arrays (``_point_block``)."""
    path, cos_t, cos_r, bx, by, dxt, dyt, dxr, dyr = E._point_block(rays, pts)
    side_t = -(dxt * nrm[None, :, 0] + dyt * nrm[None, :, 1])
    side_r = -(dxr * nrm[None, :, 0] + dyr * nrm[None, :, 1])
    facing = np.where(two_sided[None], side_t * side_r > 0, (side_t > 0) & (side_r > 0))
    live = np.flatnonzero(facing & (cos_t > 0.0) & (cos_r > 0.0))
    col = live % pts.shape[0]
    bxl, byl = bx.reshape(-1)[live], by.reshape(-1)[live]
    sign = np.where(side_t.reshape(-1)[live] >= 0, 1.0, -1.0)
    bnorm = np.maximum(np.hypot(bxl, byl), 1e-12)
    cos_d = sign * (bxl * nrm[col, 0] + byl * nrm[col, 1]) / bnorm
    delta = np.arccos(np.clip(cos_d, -1.0, 1.0))
    gain = np.exp(-0.5 * (delta / sigma) ** 2)
    ct, cr, pl = (a.reshape(-1)[live] for a in (cos_t, cos_r, path))
    out = []
    for det in dets:
        full = np.full(path.shape, np.inf)
        full.reshape(-1)[live] = det.measured(ct, cr, pl, gain)
        out.append(full)
    return out


def test_rough_facets_shortcut_gives_the_full_computations_paths():
    tx, rx = _poses(np.random.default_rng(7), 120)
    rays = E._Rays(tx[:, :2], tx[:, 2], rx[:, :2], rx[:, 2])
    dets = [E._Detector(AMPLITUDE, POLAROID, 0.0), E._Detector(AMPLITUDE, POLAROID, 5.0)]
    pts, nrm, two = ENV.facets(0.05)
    fast = E._facet_block(rays, dets, pts, nrm, two, AMPLITUDE.roughness).paths
    full = _facet_block_reference(rays, dets, pts, nrm, two, AMPLITUDE.roughness)
    for a, b in zip(fast, full, strict=True):
        assert np.array_equal(a.view(np.uint64), b.view(np.uint64))
    assert np.isfinite(fast[0]).sum() > 100


def test_segment_sequences_are_made_once_per_environment_and_read_only():
    a = E._sequences(ENV, 2)
    assert E._sequences(ENV, 2) is a
    assert [n for n, _ in a] == [1, 2]
    with pytest.raises(ValueError):
        a[1][1][0, 0] = 0
