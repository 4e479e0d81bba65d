"""Figures: UAMs, maps over the truth, comparison panels and sweep curves.

Everything draws with matplotlib's object API on the non-interactive Agg
backend; figures are written atomically (a failure leaves no partial file).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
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
    "DEFAULT_DPI",
    "compare_figure",
    "draw_arcs",
    "draw_features",
    "draw_map",
    "draw_truth",
    "save_compare_figure",
    "save_figure",
    "save_map_figure",
    "save_run_figure",
    "save_sweep_figure",
    "save_sweeps_figure",
]


#: Resolution of raster output (PNG) unless ``--dpi`` says otherwise; vector output (PDF, SVG)
#: keeps every line and point as a vector.
DEFAULT_DPI = 200

#: Smallest marker drawn for a map point or cell, in typographic points, so a map of one cell
#: still shows.
MIN_MARKER_PT = 1.6

#: Styles shared by every figure, so a legend entry means the same in each.
REFERENCE_STYLE = {"color": "tab:green", "lw": 0.9, "alpha": 0.9}
MAP_COLOR = "black"


def _figure(nrows: int, ncols: int, size: float = 3.2) -> tuple[Any, Any]:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(size * ncols, size * nrows + 0.5), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def draw_truth(ax: Any, truth: BaseGeometry | None, **style: Any) -> None:
    """Draw the reference profile (lines and points) as a thin line under the map.

    The first line drawn carries the legend label (``label=`` in ``style``,
    default "reference profile").
    """
    if truth is None or truth.is_empty:
        return
    label = style.pop("label", "reference profile")
    kw = {**REFERENCE_STYLE, "zorder": 1, **style}
    for part in shapely.get_parts(truth):
        if part.geom_type in ("LineString", "LinearRing", "Polygon"):
            ring = part.exterior if part.geom_type == "Polygon" else part
            x, y = np.asarray(ring.coords).T
            ax.plot(x, y, solid_capstyle="round", label=label, **kw)
            label = "_nolegend_"
        elif part.geom_type == "Point":
            ax.plot([part.x], [part.y], "o", color=kw["color"], ms=2, zorder=1, label=label)
            label = "_nolegend_"
        else:
            draw_truth(ax, part, label=label, **style)


def draw_arcs(ax: Any, arcs: ArcSet, *, resolution: float = 0.01, **style: Any) -> None:
    """Draw arcs as thin lines (the ultrasonic arc map), labelled "UAM arcs"."""
    from matplotlib.collections import LineCollection

    if len(arcs) == 0:
        return
    s = arcs.sample(resolution)
    same = s.arc[1:] == s.arc[:-1]
    segs = np.stack([s.points[:-1][same], s.points[1:][same]], axis=1)
    kw = {"colors": "0.25", "linewidths": 0.4, "alpha": 0.7, "label": "UAM arcs", **style}
    ax.add_collection(LineCollection(list(segs), **kw))


def _marker_size(ax: Any, spec: GridSpec) -> float:
    """A square marker one grid cell wide on ``ax``, in points, at least :data:`MIN_MARKER_PT`."""
    width_in = ax.get_figure().get_figwidth() * ax.get_position().width
    xmin, _, xmax, _ = spec.bounds
    cell_pt = spec.resolution / max(xmax - xmin, 1e-12) * width_in * 72.0
    return max(float(cell_pt), MIN_MARKER_PT)


def draw_map(ax: Any, map_: Map, spec: GridSpec) -> None:
    """Draw a map over whatever is on ``ax``: every occupied cell or point as a square marker.

    Markers are one cell of ``spec`` wide, but never smaller than
    :data:`MIN_MARKER_PT`, so one-cell maps and every cell of a large grid show
    (an image would drop cells when shrunk). Landmarks, when the map has them,
    are red crosses.
    """
    p = map_.points()
    ms = _marker_size(ax, spec)
    ax.plot(
        p[:, 0],
        p[:, 1],
        "s",
        ms=ms,
        mew=0,
        color=MAP_COLOR,
        zorder=3,
        label="map",
    )
    if map_.landmarks is not None and len(map_.landmarks):
        lm = map_.landmarks.xy
        ax.plot(lm[:, 0], lm[:, 1], "+", color="tab:red", ms=6, zorder=4, label="landmarks")


def _frame(ax: Any, spec: GridSpec, title: str, points: np.ndarray | None = None) -> None:
    """Limits (the grid, widened to any point outside it), equal aspect, labelled axes in metres."""
    from matplotlib.ticker import MaxNLocator

    xmin, ymin, xmax, ymax = spec.bounds
    if points is not None and len(points):
        finite = points[np.all(np.isfinite(points), axis=1)]
        if len(finite):
            pad = spec.resolution
            xmin = min(xmin, float(finite[:, 0].min()) - pad)
            xmax = max(xmax, float(finite[:, 0].max()) + pad)
            ymin = min(ymin, float(finite[:, 1].min()) - pad)
            ymax = max(ymax, float(finite[:, 1].max()) + pad)
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x (m)", fontsize=8)
    ax.set_ylabel("y (m)", fontsize=8)
    ax.xaxis.set_major_locator(MaxNLocator(nbins=4, steps=[1, 2, 2.5, 5, 10]))
    ax.yaxis.set_major_locator(MaxNLocator(nbins=4, steps=[1, 2, 2.5, 5, 10]))
    ax.tick_params(labelsize=7)


def _legend(fig: Any, axes: Sequence[Any]) -> None:
    """One legend for the figure, below the panels, with each label once."""
    seen: dict[str, Any] = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(label, handle)
    if seen:
        fig.legend(
            list(seen.values()),
            list(seen),
            loc="outside lower center",
            ncols=min(len(seen), 4),
            fontsize=8,
            frameon=False,
            markerscale=2.0,
        )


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


def save_figure(fig: Any, path: str | os.PathLike[str], *, dpi: int = DEFAULT_DPI) -> None:
    """Write a matplotlib figure atomically; the format follows the suffix.

    ``.pdf`` and ``.svg`` are vector output; ``dpi`` sets the resolution of
    raster output (``.png``), in dots per inch.

    Raises
    ------
    UsageError
        For a suffix that names no image format (see :func:`check_image_path`).
    """
    p = Path(path)
    check_image_path(p)
    fmt = p.suffix.lstrip(".").lower()
    with atomic_output(p) as tmp:
        fig.savefig(tmp, format=fmt, dpi=dpi, bbox_inches="tight", pad_inches=0.05)


def save_compare_figure(
    path: str | os.PathLike[str],
    *,
    spec: GridSpec,
    arcs: ArcSet,
    truth: BaseGeometry | None,
    maps: Sequence[tuple[str, Map]],
    dpi: int = DEFAULT_DPI,
) -> None:
    """Write :func:`compare_figure` to ``path`` (``.pdf``/``.svg``: vector; ``dpi`` for PNG)."""
    fig = compare_figure(spec=spec, arcs=arcs, truth=truth, maps=maps)
    save_figure(fig, path, dpi=dpi)


def compare_figure(
    *,
    spec: GridSpec,
    arcs: ArcSet,
    truth: BaseGeometry | None,
    maps: Sequence[tuple[str, Map]],
) -> Any:
    """The UAM and one panel per method, each map drawn over the reference (paper Figs. 11-12).

    Returns
    -------
    matplotlib.figure.Figure
        Panels with axes in metres and equal aspect, every map point inside its
        panel's limits, and one legend below them.
    """
    n = len(maps) + 1
    ncols = min(3, n)
    nrows = math.ceil(n / ncols)
    fig, axes = _figure(nrows, ncols)
    flat = axes.ravel()
    draw_truth(flat[0], truth)
    draw_arcs(flat[0], arcs)
    _frame(flat[0], spec, f"UAM ({len(arcs)} arcs)")
    for ax, (title, m) in zip(flat[1:], maps, strict=False):
        points = m.points()
        draw_truth(ax, truth)
        draw_map(ax, m, spec)
        _frame(ax, spec, f"{title} ({len(points)} points)", points)
    for ax in flat[n:]:
        ax.set_axis_off()
    _legend(fig, flat[:n])
    return fig


def save_sweep_figure(
    path: str | os.PathLike[str],
    *,
    key: str,
    values: Sequence[float],
    mae_m: Sequence[float],
    cdr_o: Sequence[float],
    title: str,
    dpi: int = DEFAULT_DPI,
) -> None:
    """MAE (cm) and CDR_O against a parameter, for one method."""
    series = {"": (values, mae_m, cdr_o)}
    save_sweeps_figure(path, key=key, series=series, title=title, dpi=dpi)


def save_sweeps_figure(
    path: str | os.PathLike[str],
    *,
    key: str,
    series: Mapping[str, tuple[Sequence[float], Sequence[float], Sequence[float]]],
    title: str,
    dpi: int = DEFAULT_DPI,
) -> None:
    """MAE (cm) and CDR_O against a parameter, several methods on shared axes (paper Figs. 13-15).

    Parameters
    ----------
    key : str
        The parameter (its unit suffix becomes the axis unit: ``min_angle_deg``).
    series : mapping
        Label -> ``(values, mae_m, cdr_o)``; MAE in metres (drawn in cm), NaN
        where undefined (no points: the curve stops). A single series may have
        the label ``""`` (no legend).
    """
    fig, axes = _figure(1, 2, size=3.6)
    label = _parameter_label(key)
    mae_ax, cdr_ax = axes[0, 0], axes[0, 1]
    for name, (values, mae_m, cdr_o) in series.items():
        mae_cm = [m * 100 if m is not None and math.isfinite(m) else np.nan for m in mae_m]
        mae_ax.plot(values, mae_cm, "o-", ms=2.5, lw=1.2, label=name or "_nolegend_")
        cdr_ax.plot(values, cdr_o, "o-", ms=2.5, lw=1.2, label=name or "_nolegend_")
    mae_ax.set_xlabel(label)
    mae_ax.set_ylabel("MAE (cm), lower is better")
    cdr_ax.set_xlabel(label)
    cdr_ax.set_ylabel("CDR$_O$, higher is better")
    cdr_ax.set_ylim(0, 1.02)
    if any(series):
        _legend(fig, [mae_ax])
    fig.suptitle(title, fontsize=10)
    save_figure(fig, path, dpi=dpi)


def _parameter_label(key: str) -> str:
    """An axis label for a parameter key: ``min_angle_deg`` -> ``min_angle (deg)``."""
    for suffix, unit in (("_deg", "deg"), ("_m2", "m²"), ("_cm", "cm"), ("_m", "m")):
        if key.endswith(suffix):
            return f"{key[: -len(suffix)]} ({unit})"
    return key


def save_run_figure(
    path: str | os.PathLike[str],
    *,
    spec: GridSpec,
    arcs: ArcSet,
    truth: BaseGeometry | None,
    environment: BaseGeometry | None,
    poses: np.ndarray | None,
    title: str,
    sensors: np.ndarray | None = None,
    dpi: int = DEFAULT_DPI,
) -> None:
    """Environment, reference profile, UAM, robot path and sensor positions of a run in one panel.

    ``poses`` are robot ``(x, y, theta)`` rows (the path); ``sensors``, the
    world ``(x, y, ...)`` of each firing transducer.
    """
    fig, axes = _figure(1, 1, size=5.0)
    ax = axes[0, 0]
    draw_truth(ax, environment, color="0.75", lw=0.8, label="environment")
    draw_truth(ax, truth)
    draw_arcs(ax, arcs)
    shown = [np.empty((0, 2))]
    if poses is not None and len(poses):
        ax.plot(poses[:, 0], poses[:, 1], "-", color="tab:blue", lw=1.0, label="robot path")
        shown.append(np.asarray(poses)[:, :2])
    if sensors is not None and len(sensors):
        xy = np.unique(np.round(np.asarray(sensors)[:, :2], 6), axis=0)
        ax.plot(xy[:, 0], xy[:, 1], ".", color="tab:orange", ms=1.2, label="sensor positions")
        shown.append(xy)
    _frame(ax, spec, title, np.concatenate(shown))
    _legend(fig, [ax])
    save_figure(fig, path, dpi=dpi)


def save_map_figure(
    path: str | os.PathLike[str],
    *,
    map_: Map,
    spec: GridSpec,
    truth: BaseGeometry | None = None,
    features: FeatureSet | None = None,
    dpi: int = DEFAULT_DPI,
) -> None:
    """One map, drawn over the reference profile when given, the features over it when given."""
    fig, axes = _figure(1, 1, size=5.0)
    points = map_.points()
    draw_truth(axes[0, 0], truth)
    draw_map(axes[0, 0], map_, spec)
    title = f"{map_.method} ({len(points)} points)"
    if features is not None:
        draw_features(axes[0, 0], features)
        title += f" + {features.provenance.extractor}"
    _frame(axes[0, 0], spec, title, points)
    _legend(fig, [axes[0, 0]])
    save_figure(fig, path, dpi=dpi)


def draw_features(ax: Any, fs: FeatureSet) -> None:
    """Segments as red lines, corners as blue squares, edges as green triangles, points of
    unknown subtype as grey dots, circles as purple outlines; each kind labelled once."""
    from matplotlib.collections import LineCollection

    s = fs.segments
    if len(s):
        segs = np.stack([s.a, s.b], axis=1)
        ax.add_collection(
            LineCollection(
                list(segs), colors="tab:red", linewidths=1.6, zorder=4, label="wall segments"
            )
        )
    p = fs.points
    styles = (
        (0, "o", "0.4", "points"),
        (1, "^", "tab:green", "edges"),
        (2, "s", "tab:blue", "corners"),
    )
    for code, marker, color, label in styles:
        sel = p.subtype == code
        if sel.any():
            ax.plot(p.xy[sel, 0], p.xy[sel, 1], marker, color=color, ms=5, ls="none", zorder=5,
                    label=label)  # fmt: skip
    for k, ring in enumerate(fs.circles.geometry().tolist()):
        xy = np.asarray(ring.coords)
        ax.plot(xy[:, 0], xy[:, 1], color="tab:purple", lw=1.4, zorder=4,
                label="circles" if k == 0 else None)  # fmt: skip
