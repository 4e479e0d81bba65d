"""Figures: UAMs, maps over the truth, comparison panels and sweep curves.

Everything draws with matplotlib's object API on the non-interactive Agg
backend; figures are written atomically (a failure leaves no partial file).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from sonarmap.arcs import ArcSet
from sonarmap.features import FeatureSet
from sonarmap.grid import GridSpec
from sonarmap.io import atomic_output
from sonarmap.maps import Map

__all__ = [
    "draw_arcs",
    "draw_features",
    "draw_map",
    "draw_truth",
    "save_compare_figure",
    "save_figure",
    "save_map_figure",
    "save_run_figure",
    "save_sweep_figure",
]


def _figure(nrows: int, ncols: int, size: float = 3.2) -> tuple[Any, Any]:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(size * ncols, size * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def draw_truth(ax: Any, truth: BaseGeometry | None, **style: Any) -> None:
    """Draw the reference profile (lines and points) in light grey."""
    if truth is None or truth.is_empty:
        return
    kw = {"color": "0.6", "lw": 2.5, "zorder": 1, **style}
    for part in shapely.get_parts(truth):
        if part.geom_type in ("LineString", "LinearRing"):
            x, y = np.asarray(part.coords).T
            ax.plot(x, y, solid_capstyle="round", **kw)
        elif part.geom_type == "Polygon":
            x, y = np.asarray(part.exterior.coords).T
            ax.plot(x, y, **kw)
        elif part.geom_type == "Point":
            ax.plot([part.x], [part.y], "o", color=kw["color"], ms=3, zorder=1)
        else:
            draw_truth(ax, part, **style)


def draw_arcs(ax: Any, arcs: ArcSet, *, resolution: float = 0.01, **style: Any) -> None:
    """Draw arcs as thin lines (the ultrasonic arc map)."""
    from matplotlib.collections import LineCollection

    if len(arcs) == 0:
        return
    s = arcs.sample(resolution)
    same = s.arc[1:] == s.arc[:-1]
    segs = np.stack([s.points[:-1][same], s.points[1:][same]], axis=1)
    kw = {"colors": "k", "linewidths": 0.4, "alpha": 0.7, **style}
    ax.add_collection(LineCollection(list(segs), **kw))


def draw_map(ax: Any, map_: Map, spec: GridSpec) -> None:
    """Draw a map: occupied cells as a black image, or points as dots."""
    if map_.coords is not None and map_.grid is None:
        p = map_.coords
        ax.plot(p[:, 0], p[:, 1], ".", color="k", ms=2.0, zorder=3)
    else:
        grid = map_.to_grid(spec)
        rgba = np.zeros((*grid.shape, 4))
        rgba[grid] = (0.0, 0.0, 0.0, 1.0)
        ax.imshow(rgba, origin="lower", extent=spec.extent, interpolation="nearest", zorder=3)
    if map_.landmarks is not None and len(map_.landmarks):
        lm = map_.landmarks.xy
        ax.plot(lm[:, 0], lm[:, 1], "+", color="tab:red", ms=6, zorder=4)


def _frame(ax: Any, spec: GridSpec, title: str) -> None:
    xmin, ymin, xmax, ymax = spec.bounds
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    ax.tick_params(labelsize=7)


def image_suffixes() -> tuple[str, ...]:
    """The suffixes (with the dot) of the image formats figures can be saved as."""
    from matplotlib.backend_bases import FigureCanvasBase

    return tuple(sorted(f".{s}" for s in FigureCanvasBase.get_supported_filetypes()))


def check_image_path(path: str | os.PathLike[str]) -> None:
    """Refuse, before any drawing, an image path that cannot be written.

    Raises
    ------
    UsageError
        When the suffix names no image format (the message lists the known ones).
    FormatError
        When the directory does not exist or is not writable, or the path is a directory.
    """
    from sonarmap.errors import UsageError
    from sonarmap.io import check_writable

    p = Path(path)
    known = image_suffixes()
    if p.suffix.lower() not in known:
        raise UsageError(
            f"{p}: {p.suffix or 'no suffix'!r} is no image format; use one of {', '.join(known)}"
        )
    check_writable(p)


def save_figure(fig: Any, path: str | os.PathLike[str], *, dpi: int = 110) -> None:
    """Write a matplotlib figure atomically; the format follows the suffix.

    Raises
    ------
    UsageError
        For a suffix that names no image format (see :func:`check_image_path`).
    """
    p = Path(path)
    check_image_path(p)
    fmt = p.suffix.lstrip(".").lower()
    with atomic_output(p) as tmp:
        fig.savefig(tmp, format=fmt, dpi=dpi)


def save_compare_figure(
    path: str | os.PathLike[str],
    *,
    spec: GridSpec,
    arcs: ArcSet,
    truth: BaseGeometry | None,
    maps: Sequence[tuple[str, Map]],
) -> None:
    """The UAM and one panel per method, each map over the truth (paper Figs. 11-12)."""
    n = len(maps) + 1
    ncols = min(3, n)
    nrows = math.ceil(n / ncols)
    fig, axes = _figure(nrows, ncols)
    flat = axes.ravel()
    draw_truth(flat[0], truth)
    draw_arcs(flat[0], arcs)
    _frame(flat[0], spec, f"UAM ({len(arcs)} arcs)")
    for ax, (title, m) in zip(flat[1:], maps, strict=False):
        draw_truth(ax, truth)
        draw_map(ax, m, spec)
        _frame(ax, spec, title)
    for ax in flat[n:]:
        ax.set_axis_off()
    save_figure(fig, path)


def save_sweep_figure(
    path: str | os.PathLike[str],
    *,
    key: str,
    values: Sequence[float],
    mae_m: Sequence[float],
    cdr_o: Sequence[float],
    title: str,
) -> None:
    """MAE (cm) and CDR_O against a parameter (paper Figs. 13-15)."""
    fig, axes = _figure(1, 2, size=3.6)
    mae_cm = [m * 100 if m is not None and math.isfinite(m) else np.nan for m in mae_m]
    axes[0, 0].plot(values, mae_cm, "o-", ms=3)
    axes[0, 0].set_xlabel(key)
    axes[0, 0].set_ylabel("MAE (cm)")
    axes[0, 1].plot(values, cdr_o, "o-", ms=3, color="tab:orange")
    axes[0, 1].set_xlabel(key)
    axes[0, 1].set_ylabel("CDR$_O$")
    axes[0, 1].set_ylim(0, 1.02)
    fig.suptitle(title, fontsize=10)
    save_figure(fig, path)


def save_run_figure(
    path: str | os.PathLike[str],
    *,
    spec: GridSpec,
    arcs: ArcSet,
    truth: BaseGeometry | None,
    environment: BaseGeometry | None,
    poses: np.ndarray | None,
    title: str,
) -> None:
    """Environment, path and UAM of a run in one panel."""
    fig, axes = _figure(1, 1, size=5.0)
    ax = axes[0, 0]
    draw_truth(ax, environment, color="0.8", lw=1.0)
    draw_truth(ax, truth, color="tab:green", lw=2.0)
    draw_arcs(ax, arcs)
    if poses is not None and len(poses):
        ax.plot(poses[:, 0], poses[:, 1], "-", color="tab:blue", lw=1.0)
    _frame(ax, spec, title)
    save_figure(fig, path)


def save_map_figure(
    path: str | os.PathLike[str],
    *,
    map_: Map,
    spec: GridSpec,
    truth: BaseGeometry | None = None,
    features: FeatureSet | None = None,
) -> None:
    """One map (over the truth when given; the features over it when given)."""
    fig, axes = _figure(1, 1, size=5.0)
    draw_truth(axes[0, 0], truth)
    draw_map(axes[0, 0], map_, spec)
    title = map_.method
    if features is not None:
        draw_features(axes[0, 0], features)
        title += f" + {features.provenance.extractor}"
    _frame(axes[0, 0], spec, title)
    save_figure(fig, path)


def draw_features(ax: Any, fs: FeatureSet) -> None:
    """Segments as red lines, corners as blue squares, edges as green triangles, points of
    unknown subtype as grey dots, circles as magenta outlines."""
    from matplotlib.collections import LineCollection

    s = fs.segments
    if len(s):
        segs = np.stack([s.a, s.b], axis=1)
        ax.add_collection(LineCollection(list(segs), colors="tab:red", linewidths=1.6, zorder=4))
    p = fs.points
    for code, marker, color in ((0, "o", "0.4"), (1, "^", "tab:green"), (2, "s", "tab:blue")):
        sel = p.subtype == code
        if sel.any():
            ax.plot(p.xy[sel, 0], p.xy[sel, 1], marker, color=color, ms=5, ls="none", zorder=5)
    for ring in fs.circles.geometry().tolist():
        xy = np.asarray(ring.coords)
        ax.plot(xy[:, 0], xy[:, 1], color="tab:purple", lw=1.4, zorder=4)
