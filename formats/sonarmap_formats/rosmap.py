"""rosmap: grid maps as ROS ``map_server`` files (a YAML file plus a PGM image).

Writing ``room.yaml`` writes ``room.yaml`` and ``room.pgm`` beside it, the way
ROS 1 ``map_saver`` and Nav2 ``map_saver_cli`` do in trinary mode:

- every cell becomes one of *occupied* (pixel 0), *free* (254) or *unknown*
  (205), see :func:`occupancy_values`;
- the image is binary PGM (``P5``, maxval 255), rows from top (largest y) to
  bottom, so the image looks like the map;
- the YAML holds ``image, mode, resolution, origin [x, y, 0.0], negate: 0,
  occupied_thresh: 0.65, free_thresh: 0.196``. With ``free_thresh: 0.196``
  (not Nav2's default 0.25) the unknown grey ``205`` (occupancy 0.19608) reloads
  as unknown in ROS 1 and Nav2 alike.

Reading follows Nav2's ``map_io`` exactly (modes ``trinary``, ``scale`` and
``raw``; ``negate``; strict ``>``/``<`` thresholds; image paths relative to the
YAML file; ``P5`` and ``P2`` PGM, 8 or 16 bit). The map read back has
``grid`` = the occupied cells and layer ``"occupancy"``: 1.0 occupied, 0.0
free, 0.5 unknown (scale mode: the proportional value in between), so writing it
again gives the same files. Only PGM images are supported (no image library is
needed); rotated maps (non-zero yaw) cannot be represented by a
:class:`~sonarmap.GridSpec` and are refused. Registered as
``rosmap = "sonarmap_formats.rosmap"``.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sonarmap._version import __version__
from sonarmap.errors import FormatError
from sonarmap.grid import GridSpec
from sonarmap.hookspecs import hookimpl
from sonarmap.io import atomic_output
from sonarmap.maps import Map, Provenance
from sonarmap_formats._common import read_text, reading

__all__ = [
    "FREE",
    "OCCUPIED",
    "UNKNOWN",
    "RosMapFormat",
    "occupancy_values",
    "read_pgm",
    "write_pgm",
]

#: nav_msgs/OccupancyGrid cell values.
OCCUPIED, FREE, UNKNOWN = 100, 0, -1
#: Pixel values map_saver writes.
_PIXEL = {OCCUPIED: 0, FREE: 254, UNKNOWN: 205}
OCCUPIED_THRESH = 0.65
FREE_THRESH = 0.196  # ROS 1's value: keeps grey 205 unknown on reload (ecosystem.md 1.3)


def occupancy_values(m: Map, *, free_below: float = 0.25) -> NDArray[np.int8]:
    """The map as nav_msgs/OccupancyGrid values: 100 occupied, 0 free, -1 unknown.

    Occupied cells are the map's ``grid`` (the method's decision). A cell is
    free when the map has an ``"occupancy"`` probability layer and the cell's
    probability is at most ``free_below``; every other cell is unknown. A map
    without an occupancy layer (e.g. vote-counting methods) says nothing about
    free space, so its unoccupied cells are unknown.

    Parameters
    ----------
    m : Map
        A map with a grid and its spec (vector maps: rasterize first with
        ``Map(grid=m.to_grid(spec), spec=spec, ...)``).
    free_below : float
        Largest occupancy probability still called free (map_saver's 25 %).

    Returns
    -------
    numpy.ndarray of int8, shape ``m.spec.shape``
        Row 0 is the lowest y, as in the grid.
    """
    if m.spec is None:
        raise ValueError("the map has no grid spec (rasterize a vector map first)")
    occupied = m.to_grid(m.spec)
    cells = np.full(m.spec.shape, UNKNOWN, dtype=np.int8)
    p = m.layers.get("occupancy")
    if p is not None:
        with np.errstate(invalid="ignore"):
            cells[np.asarray(p, dtype=np.float64) <= free_below] = FREE
    cells[occupied] = OCCUPIED
    return cells


# ============================================================================ PGM
def write_pgm(pixels: NDArray[np.uint8], fh: Any, *, comment: str = "") -> None:
    """Write a binary (``P5``) 8-bit PGM; ``pixels[0]`` is the top row."""
    h, w = pixels.shape
    head = "P5\n" + (f"# {comment}\n" if comment else "") + f"{w} {h}\n255\n"
    fh.write(head.encode("ascii"))
    fh.write(np.ascontiguousarray(pixels, dtype=np.uint8).tobytes())


_TOKEN = re.compile(rb"\s*(?:#[^\n]*\n\s*)*(\S+)")


def read_pgm(path: Path) -> tuple[NDArray[np.float64], int]:
    """Read a PGM (``P5`` binary or ``P2`` plain, maxval up to 65535).

    Returns
    -------
    shade : numpy.ndarray, shape (height, width)
        Grey values divided by maxval (0 black, 1 white), top row first.
    maxval : int
        The image's maxval.

    Raises
    ------
    FormatError
        ``path:line: ...`` for a bad header, ``path: ...`` for short data.
    """
    data = path.read_bytes()
    pos = 0
    tokens: list[int] = []
    magic = data[:2]
    if magic not in (b"P5", b"P2"):
        raise FormatError(f"{path}:1: not a PGM image (magic {magic!r}, expected b'P5' or b'P2')")
    pos = 2
    for what in ("width", "height", "maxval"):
        mt = _TOKEN.match(data, pos)
        line = data.count(b"\n", 0, pos) + 1
        if mt is None or not mt.group(1).isdigit():
            found = mt.group(1)[:10] if mt else b"end of file"
            raise FormatError(f"{path}:{line}: PGM {what}: expected a number, got {found!r}")
        tokens.append(int(mt.group(1)))
        pos = mt.end()
    w, h, maxval = tokens
    line = data.count(b"\n", 0, pos) + 1
    if w < 1 or h < 1:
        raise FormatError(f"{path}:{line}: PGM size {w} x {h} is empty")
    if not 0 < maxval < 65536:
        raise FormatError(f"{path}:{line}: PGM maxval {maxval} is not in 1..65535")
    if pos >= len(data) or data[pos : pos + 1] not in (b" ", b"\t", b"\n", b"\r", b"\v", b"\f"):
        raise FormatError(f"{path}:{line}: PGM header must end with one whitespace character")
    pos += 1
    if magic == b"P5":
        depth = 1 if maxval < 256 else 2
        need = w * h * depth
        if len(data) - pos < need:
            raise FormatError(
                f"{path}: PGM data truncated: {w} x {h} pixels need {need} bytes, "
                f"the file has {len(data) - pos}"
            )
        raw = np.frombuffer(data, dtype=np.uint8 if depth == 1 else ">u2", count=w * h, offset=pos)
        values = raw.astype(np.float64).reshape(h, w)
    else:
        text = data[pos:].split()
        if len(text) < w * h:
            raise FormatError(f"{path}: PGM data truncated: need {w * h} values, found {len(text)}")
        with reading(path, "PGM data"):
            values = np.array(text[: w * h], dtype=np.float64).reshape(h, w)
    if np.any(values > maxval) or np.any(values < 0):
        raise FormatError(f"{path}: PGM data holds values above maxval {maxval}")
    return values / maxval, maxval


# ============================================================================ YAML
# A map_server YAML file is a flat mapping of scalars and one flow list; parse
# exactly that subset (no YAML library needed), reporting lines.
_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def _scalar(text: str) -> Any:
    t = text.strip()
    if len(t) >= 2 and t[0] == t[-1] and t[0] in "'\"":
        return t[1:-1]
    if t.lower() in ("true", "false"):
        return t.lower() == "true"
    if _NUMBER.match(t):
        return float(t) if any(c in t for c in ".eE") else int(t)
    if t.lower() in (".nan", ".inf", "-.inf", "+.inf"):
        return float(t.lower().replace(".", ""))
    return t


def _strip_comment(line: str) -> str:
    quote = ""
    for i, c in enumerate(line):
        if quote:
            quote = "" if c == quote else quote
        elif c in "'\"":
            quote = c
        elif c == "#" and (i == 0 or line[i - 1].isspace()):
            return line[:i]
    return line


def parse_yaml(path: Path) -> tuple[dict[str, Any], dict[str, int]]:
    """Keys and values of a map_server YAML file, and the line of each key."""
    values: dict[str, Any] = {}
    lines: dict[str, int] = {}
    for lineno, raw in enumerate(read_text(path).splitlines(), start=1):
        line = _strip_comment(raw).rstrip()
        if not line.strip() or line.strip() in ("---", "..."):
            continue
        key, sep, rest = line.partition(":")
        if not sep or not key.strip() or key != key.lstrip() or " " in key.strip():
            raise FormatError(f"{path}:{lineno}: expected 'key: value', got {raw.strip()[:40]!r}")
        key = key.strip()
        if key in values:
            raise FormatError(f"{path}:{lineno}: key {key!r} given twice")
        rest = rest.strip()
        if rest.startswith("["):
            if not rest.endswith("]"):
                raise FormatError(f"{path}:{lineno}: {key}: unterminated list")
            inner = rest[1:-1].strip()
            value: Any = [_scalar(v) for v in inner.split(",")] if inner else []
        else:
            value = _scalar(rest)
        values[key] = value
        lines[key] = lineno
    return values, lines


def _number(path: Path, values: dict[str, Any], lines: dict[str, int], key: str) -> float:
    if key not in values:
        raise FormatError(f"{path}: missing key {key!r}")
    v = values[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise FormatError(f"{path}:{lines[key]}: {key}: expected a finite number, got {v!r}")
    return float(v)


# ============================================================================ the format
class RosMapFormat:
    """ROS map_server map files: YAML + PGM, trinary (occupied, free, unknown)."""

    name = "rosmap"
    suffixes = (".yaml", ".yml")
    kinds = ("map",)
    description = "ROS map_server YAML + PGM grid maps (trinary: occupied, free, unknown)"

    def files(self, path: str | Path, *, mode: str) -> list[Path]:
        """The files reading or writing ``path`` touches: the YAML file and its image.

        On reading the image is the one the YAML's ``image:`` names (when the
        file can be parsed at all); on writing it is ``path`` with suffix ``.pgm``.
        """
        p = Path(path)
        if mode == "write":
            return [p, p.with_suffix(".pgm")]
        try:
            image = parse_yaml(p)[0].get("image")
        except (OSError, FormatError):
            return [p]
        if not isinstance(image, str) or not image:
            return [p]
        return [p, (p.parent / image) if not Path(image).is_absolute() else Path(image)]

    def write(self, obj: Any, path: str | Path) -> None:
        """Write a grid map as ``path`` (YAML) and ``path`` with suffix ``.pgm``.

        Raises
        ------
        FormatError
            If ``obj`` is not a Map or has no grid spec.
        """
        p = Path(path)
        if not isinstance(obj, Map):
            raise FormatError(f"{p}: ROS map files hold maps, not a {type(obj).__name__}")
        if obj.spec is None:
            raise FormatError(f"{p}: a vector map has no grid: rasterize it onto a GridSpec first")
        spec = obj.spec
        cells = occupancy_values(obj)
        pixels = np.full(cells.shape, _PIXEL[UNKNOWN], dtype=np.uint8)
        pixels[cells == FREE] = _PIXEL[FREE]
        pixels[cells == OCCUPIED] = _PIXEL[OCCUPIED]
        image = p.with_suffix(".pgm")
        ox, oy = spec.origin
        yaml = (
            f"image: {image.name}\n"
            "mode: trinary\n"
            f"resolution: {spec.resolution!r}\n"
            f"origin: [{ox!r}, {oy!r}, 0.0]\n"
            "negate: 0\n"
            f"occupied_thresh: {OCCUPIED_THRESH}\n"
            f"free_thresh: {FREE_THRESH}\n"
            f"# written by sonarmap {__version__} from a {obj.method!r} map\n"
        )
        comment = f"CREATOR: sonarmap {__version__} {spec.resolution:.3f} m/pix"
        with atomic_output(image) as tmp_image, atomic_output(p) as tmp_yaml:
            with open(tmp_image, "wb") as fh:
                write_pgm(np.flipud(pixels), fh, comment=comment)
            tmp_yaml.write_text(yaml, encoding="utf-8")

    def read(self, path: str | Path) -> Map:
        """Read a map_server YAML file and its image, as Nav2 does.

        Raises
        ------
        FormatError
            ``path:line: ...`` for a bad key or image header.
        """
        p = Path(path)
        with reading(p):
            values, lines = parse_yaml(p)
            image = values.get("image")
            if not isinstance(image, str) or not image:
                raise FormatError(f"{p}:{lines.get('image', 1)}: image: expected a file name")
            res = _number(p, values, lines, "resolution")
            if res <= 0:
                raise FormatError(f"{p}:{lines['resolution']}: resolution must be positive")
            origin = values.get("origin")
            if (
                not isinstance(origin, list)
                or len(origin) != 3
                or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in origin)
                or not all(math.isfinite(v) for v in origin)
            ):
                raise FormatError(
                    f"{p}:{lines.get('origin', 1)}: origin: expected [x, y, yaw], got {origin!r}"
                )
            if abs(origin[2]) > 1e-12:
                raise FormatError(
                    f"{p}:{lines['origin']}: origin yaw {origin[2]!r} is not 0; "
                    "rotated maps are not supported"
                )
            occ_th = _number(p, values, lines, "occupied_thresh")
            free_th = _number(p, values, lines, "free_thresh")
            negate = values.get("negate", 0)
            if negate not in (0, 1, True, False) or isinstance(negate, float):
                raise FormatError(f"{p}:{lines.get('negate', 1)}: negate: expected 0 or 1")
            mode = values.get("mode", "trinary")
            if mode not in ("trinary", "scale", "raw"):
                raise FormatError(
                    f"{p}:{lines['mode']}: mode {mode!r} is not trinary, scale or raw"
                )
            image_path = (p.parent / image) if not Path(image).is_absolute() else Path(image)
            if image_path.suffix.lower() != ".pgm":
                raise FormatError(
                    f"{p}:{lines['image']}: image {image!r}: only PGM images are supported"
                )
            if not image_path.is_file():
                raise FormatError(f"{p}:{lines['image']}: image {str(image_path)!r} not found")
            shade, _ = read_pgm(image_path)
            cells = _cells(shade, mode=mode, negate=bool(negate), occ_th=occ_th, free_th=free_th)
            cells = np.flipud(cells)  # image row 0 is the top: the last grid row
            occupancy = np.where(cells < 0, 0.5, cells / 100.0)
            spec = GridSpec(origin=(origin[0], origin[1]), resolution=res, shape=cells.shape)
            return Map(
                provenance=Provenance(method="rosmap", params={"image": image, "mode": mode}),
                grid=cells == OCCUPIED,
                spec=spec,
                layers={"occupancy": occupancy},
            )


def _cells(
    shade: NDArray[np.float64], *, mode: str, negate: bool, occ_th: float, free_th: float
) -> NDArray[np.int64]:
    """Nav2 ``loadMapFromFile``: pixel shade (0..1) to OccupancyGrid values."""
    if mode == "raw":
        v = np.rint(shade * 255.0)
        return np.where((v >= 0) & (v <= 100), v, UNKNOWN).astype(np.int64)
    occ = shade if negate else 1.0 - shade
    cells = np.full(shade.shape, UNKNOWN, dtype=np.int64)
    if mode == "scale":
        ratio = (occ - free_th) / (occ_th - free_th) if occ_th != free_th else occ * 0.0
        cells[:] = np.rint(ratio * 100.0).astype(np.int64)
    cells[occ > occ_th] = OCCUPIED
    cells[occ < free_th] = FREE
    if mode == "trinary":
        cells[(occ <= occ_th) & (occ >= free_th)] = UNKNOWN
    return cells


@hookimpl
def sonarmap_register_formats(formats: Any) -> None:
    """Register the rosmap format."""
    formats.add(RosMapFormat())
