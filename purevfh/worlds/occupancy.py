"""Occupancy-grid worlds: loaders for public benchmark map formats, all returning
:class:`OccupancyGrid`.

Conventions (every loader converts to these):

* ``occupied`` is a bool array indexed ``[row, col]`` with **row 0 at the bottom** (minimum y) and
  column 0 at the left (minimum x). Cell ``(r, c)`` is the closed square
  ``[ox + c * res, ox + (c + 1) * res] x [oy + r * res, oy + (r + 1) * res]``, where
  ``(ox, oy) = origin_xy`` is the lower-left corner of cell (0, 0) and ``res = resolution_m``.
* Everything outside the array is free space (bound it with the layout's ``bounds``).

Formats:

* **ROS map_server** (``.yaml`` + binary ``P5`` ``.pgm``): ``resolution``, ``origin [x, y, yaw]``
  (the lower-left pixel; yaw must be 0), ``negate``, ``occupied_thresh``, ``free_thresh``, optional
  ``mode`` (trinary | scale | raw). For trinary and scale, occupancy ``p = (255 - v) / 255``
  (``p = v / 255`` when ``negate``); ``p > occupied_thresh`` is occupied, ``p < free_thresh`` free,
  anything in between is *unknown* and treated as **occupied** (a robot must not drive into
  unmapped space). In raw mode ``v`` is the occupancy in percent (``v > 100`` = unknown).
  Image row 0 is the top (max y), so rows are flipped.
* **BARN** ``grid_<i>.npy`` (uint8 (30, 30), 1 = obstacle, 0.15 m cells): the world frame is
  **x along increasing column, y along increasing row**, origin (0, 0) at the lower-left corner of
  cell (0, 0), so the array is used as is (row 0 = min y). Cell (r, c) has its centre at
  ``((c + 0.5) * 0.15, (r + 0.5) * 0.15)``. (This is the Gazebo frame with x and y swapped:
  Gazebo x = -4.425 + 0.15 r, y = 5.175 + 0.15 c at the cell centres.)
  ``path_<i>.npy`` ((n, 2) int (row, col) cells) becomes the cell centres in that frame with
  duplicates removed and the staircase thinned by Douglas-Peucker (tolerance half a cell).
* **MovingAI** ``.map`` (``type``, ``height``, ``width``, ``map`` header, then H rows of W
  characters; ``.`` and ``G`` free, everything else blocked; row 0 is the top): the cell size is
  given by the user. ``.scen`` rows (bucket, map, width, height, start x, start y, goal x, goal y,
  optimal length; (0, 0) top-left) give start/goal cells; :func:`load_movingai_scen` returns the
  cell centres in metres in the same frame as the map.

Errors are :class:`purevfh.model.errors.ConfigError` naming the file.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from purevfh.model.errors import ConfigError

from .package_data import packaged
from .schema import GRID

__all__ = ["BARN_RESOLUTION_M", "FORMATS", "OccupancyGrid", "barn_path", "format_of", "load_grid",
           "load_barn_grid", "load_movingai_map", "load_movingai_scen", "load_ros_map",
           "read_pgm", "read_simple_yaml", "thin_polyline"]

BARN_RESOLUTION_M = 0.15
FORMATS = ("ros", "barn", "movingai")
MOVINGAI_FREE = frozenset(".G")


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A static occupancy grid; see the module docstring for the frame conventions."""

    occupied: np.ndarray  # bool (H, W), row 0 = min y
    resolution_m: float
    origin_xy: tuple[float, float]
    source: str = ""

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.occupied.shape)  # type: ignore[return-value]

    @property
    def extent(self) -> list[float]:
        """[xmin, ymin, xmax, ymax] of the array [m]."""
        h, w = self.occupied.shape
        ox, oy = self.origin_xy
        return [ox, oy, ox + w * self.resolution_m, oy + h * self.resolution_m]

    @property
    def sha256(self) -> str:
        """Hash of the occupancy array and its geometry (shape, resolution, origin)."""
        h = hashlib.sha256()
        h.update(f"{self.occupied.shape}|{self.resolution_m!r}|{tuple(self.origin_xy)!r}|"
                 .encode())
        h.update(np.packbits(np.ascontiguousarray(self.occupied, dtype=bool)).tobytes())
        return h.hexdigest()

    def with_origin(self, origin_xy) -> OccupancyGrid:
        return OccupancyGrid(self.occupied, self.resolution_m,
                             (float(origin_xy[0]), float(origin_xy[1])), self.source)

    def cell_center(self, row, col) -> tuple[np.ndarray, np.ndarray]:
        ox, oy = self.origin_xy
        return (ox + (np.asarray(col) + 0.5) * self.resolution_m,
                oy + (np.asarray(row) + 0.5) * self.resolution_m)


def _err(path, msg: str) -> ConfigError:
    return ConfigError(f"{path}: {msg}")


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as e:
        raise _err(path, f"cannot read ({e.strerror})") from None


def _read_text(path: Path) -> str:
    try:
        return _read_bytes(path).decode("utf-8")
    except UnicodeDecodeError:
        raise _err(path, "not a text file") from None


# --------------------------------------------------------------------------------------------
# ROS map_server
# --------------------------------------------------------------------------------------------


def read_pgm(path: str | Path) -> np.ndarray:
    """A binary (P5) PGM image as an integer array (rows, cols), row 0 = the image's top."""
    path = Path(path)
    data = _read_bytes(path)
    fields: list[bytes] = []
    i, n = 0, len(data)
    while len(fields) < 4:  # magic, width, height, maxval; '#' comments to end of line
        while i < n and data[i : i + 1].isspace():
            i += 1
        if i >= n:
            raise _err(path, "truncated PGM header")
        if data[i : i + 1] == b"#":
            while i < n and data[i : i + 1] not in (b"\n", b"\r"):
                i += 1
            continue
        j = i
        while j < n and not data[j : j + 1].isspace() and data[j : j + 1] != b"#":
            j += 1
        fields.append(data[i:j])
        i = j
    if fields[0] != b"P5":
        raise _err(path, f"not a binary PGM (magic {fields[0][:4]!r}, expected b'P5')")
    try:
        width, height, maxval = (int(f) for f in fields[1:])
    except ValueError:
        raise _err(path, "malformed PGM header") from None
    if width < 1 or height < 1 or not 0 < maxval < 65536:
        raise _err(path, f"bad PGM size {width}x{height} or maxval {maxval}")
    i += 1  # exactly one whitespace byte after maxval
    dtype = np.dtype(np.uint8) if maxval < 256 else np.dtype(">u2")
    need = width * height * dtype.itemsize
    if n - i < need:
        raise _err(path, f"PGM pixel data truncated ({n - i} of {need} bytes)")
    img = np.frombuffer(data, dtype=dtype, count=width * height, offset=i)
    return img.reshape(height, width).astype(np.int64)


def read_simple_yaml(path: str | Path) -> dict[str, object]:
    """Flat ``key: value`` YAML as used by map_server (numbers, strings, ``[a, b, c]`` lists)."""
    path = Path(path)
    out: dict[str, object] = {}
    for ln, line in enumerate(_read_text(path).splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        if ":" not in line:
            raise _err(path, f"line {ln}: expected 'key: value'")
        key, val = (s.strip() for s in line.split(":", 1))
        out[key] = _yaml_value(val)
    return out


def _yaml_value(text: str):
    if text.startswith("[") and text.endswith("]"):
        return [_yaml_value(t.strip()) for t in text[1:-1].split(",") if t.strip()]
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
        return text[1:-1]
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def load_ros_map(yaml_path: str | Path) -> OccupancyGrid:
    """A ROS map_server map (YAML + P5 PGM); unknown cells count as occupied."""
    yaml_path = Path(yaml_path)
    meta = read_simple_yaml(yaml_path)
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise _err(yaml_path, f"missing key {key!r}")
    res = meta["resolution"]
    if not isinstance(res, int | float) or not res > 0:
        raise _err(yaml_path, f"resolution must be a number > 0, got {res!r}")
    origin = meta["origin"]
    if (not isinstance(origin, list) or len(origin) not in (2, 3)
            or not all(isinstance(v, int | float) for v in origin)):
        raise _err(yaml_path, f"origin must be [x, y, yaw], got {origin!r}")
    if len(origin) == 3 and origin[2] != 0:
        raise _err(yaml_path, f"rotated maps (origin yaw {origin[2]}) are not supported")
    occ_t = float(meta.get("occupied_thresh", 0.65))  # type: ignore[arg-type]
    free_t = float(meta.get("free_thresh", 0.196))  # type: ignore[arg-type]
    negate = bool(meta.get("negate", 0))
    mode = str(meta.get("mode", "trinary"))
    if mode not in ("trinary", "scale", "raw"):
        raise _err(yaml_path, f"unknown mode {mode!r} (trinary | scale | raw)")
    img_path = Path(str(meta["image"]))
    if not img_path.is_absolute():
        img_path = yaml_path.parent / img_path
    v = read_pgm(img_path)
    if mode == "raw":
        p = v / 100.0
        unknown = v > 100
    else:
        maxval = 255.0 if v.max(initial=0) <= 255 else 65535.0
        p = v / maxval if negate else (maxval - v) / maxval
        unknown = np.zeros(v.shape, dtype=bool)
    is_occ, is_free = p > occ_t, p < free_t
    occupied = is_occ | ~is_free | unknown  # occupied, or unknown (between the thresholds)
    return OccupancyGrid(np.ascontiguousarray(occupied[::-1]), float(res),
                         (float(origin[0]), float(origin[1])), str(yaml_path))


# --------------------------------------------------------------------------------------------
# BARN
# --------------------------------------------------------------------------------------------


def _load_npy(path: Path) -> np.ndarray:
    if not path.is_file():
        raise _err(path, "cannot read (no such file)")
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise _err(path, f"not a readable .npy array ({e})") from None


def load_barn_grid(path: str | Path, resolution_m: float = BARN_RESOLUTION_M) -> OccupancyGrid:
    """A BARN ``grid_<i>.npy``: x along columns, y along rows, origin (0, 0) (module docstring)."""
    path = Path(path)
    arr = _load_npy(path)
    if arr.ndim != 2 or arr.size == 0 or arr.dtype.kind not in "biu":
        raise _err(path, f"expected a 2-D integer grid, got {arr.dtype} {arr.shape}")
    return OccupancyGrid(np.ascontiguousarray(arr != 0), float(resolution_m), (0.0, 0.0),
                         str(path))


def thin_polyline(points: np.ndarray, tol: float) -> np.ndarray:
    """Douglas-Peucker simplification of an (n, 2) polyline (end points kept)."""
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) <= 2:
        return pts
    keep = np.zeros(len(pts), dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, len(pts) - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        a, b = pts[i], pts[j]
        ab = b - a
        seg = pts[i + 1 : j] - a
        ll = float(ab @ ab)
        if ll == 0.0:
            d = np.hypot(seg[:, 0], seg[:, 1])
        else:
            u = np.clip(seg @ ab / ll, 0.0, 1.0)
            d = np.hypot(*(seg - u[:, None] * ab).T)
        k = int(np.argmax(d))
        if d[k] > tol:
            keep[i + 1 + k] = True
            stack.extend([(i, i + 1 + k), (i + 1 + k, j)])
    return pts[keep]


def barn_path(path: str | Path, resolution_m: float = BARN_RESOLUTION_M,
              origin_xy=(0.0, 0.0)) -> list[list[float]]:
    """A BARN ``path_<i>.npy`` as waypoints [m]: cell centres, duplicates dropped, thinned by
    Douglas-Peucker with tolerance half a cell."""
    path = Path(path)
    arr = _load_npy(path)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.dtype.kind not in "iu" or len(arr) < 2:
        raise _err(path, f"expected an (n >= 2, 2) integer array of (row, col), got "
                         f"{arr.dtype} {arr.shape}")
    keep = np.ones(len(arr), dtype=bool)
    keep[1:] = np.any(arr[1:] != arr[:-1], axis=1)
    cells = arr[keep]
    if len(cells) < 2:
        raise _err(path, "path has fewer than two distinct cells")
    xy = np.stack([origin_xy[0] + (cells[:, 1] + 0.5) * resolution_m,
                   origin_xy[1] + (cells[:, 0] + 0.5) * resolution_m], axis=1)
    pts = thin_polyline(xy, 0.5 * resolution_m)
    return [[round(float(x), 9), round(float(y), 9)] for x, y in pts]


# --------------------------------------------------------------------------------------------
# MovingAI
# --------------------------------------------------------------------------------------------


def load_movingai_map(path: str | Path, cell_size_m: float, origin_xy=(0.0, 0.0)) -> OccupancyGrid:
    """A MovingAI ``.map``: ``.`` and ``G`` free, everything else blocked; row 0 = top."""
    path = Path(path)
    if not (isinstance(cell_size_m, int | float) and cell_size_m > 0):
        raise _err(path, f"a MovingAI map needs a cell size > 0 [m], got {cell_size_m!r}")
    lines = _read_text(path).splitlines()
    head: dict[str, str] = {}
    i = 0
    while i < len(lines) and lines[i].strip().lower() != "map":
        parts = lines[i].split()
        if len(parts) == 2:
            head[parts[0].lower()] = parts[1]
        elif parts:
            # the line itself is not echoed: the path may name any file (/etc/passwd)
            raise _err(path, f"line {i + 1}: not a MovingAI header line (expected 'type T', "
                             "'height H', 'width W' or 'map'); is it a MovingAI .map file?")
        i += 1
    try:
        h, w = int(head["height"]), int(head["width"])
    except (KeyError, ValueError):
        raise _err(path, "header needs 'height H', 'width W' and 'map'") from None
    rows = lines[i + 1 : i + 1 + h]
    if i >= len(lines) or len(rows) != h or any(len(r.rstrip("\r")) < w for r in rows):
        raise _err(path, f"expected {h} map rows of {w} characters after 'map'")
    chars = np.array([list(r[:w]) for r in rows])
    occupied = ~np.isin(chars, list(MOVINGAI_FREE))
    return OccupancyGrid(np.ascontiguousarray(occupied[::-1]), float(cell_size_m),
                         (float(origin_xy[0]), float(origin_xy[1])), str(path))


def load_movingai_scen(path: str | Path, row: int, cell_size_m: float,
                       origin_xy=(0.0, 0.0)) -> list[list[float]]:
    """Start and goal of row ``row`` (0 = the first row after ``version``) of a ``.scen`` file,
    as two waypoints [m] (cell centres, y flipped with the map height given in the row)."""
    path = Path(path)
    if not (isinstance(cell_size_m, int | float) and cell_size_m > 0):
        raise _err(path, f"a MovingAI scenario needs cell_size_m > 0, got {cell_size_m!r}")
    lines = [ln for ln in _read_text(path).splitlines() if ln.strip()]
    if lines and lines[0].lower().startswith("version"):
        lines = lines[1:]
    if not isinstance(row, int) or not 0 <= row < len(lines):
        raise _err(path, f"row {row!r} out of range (0..{len(lines) - 1})")
    parts = lines[row].split("\t") if "\t" in lines[row] else lines[row].split()
    try:
        _, h, sx, sy, gx, gy = (int(parts[q]) for q in (2, 3, 4, 5, 6, 7))
    except (IndexError, ValueError):
        raise _err(path, f"row {row}: not a MovingAI scenario line (expected 9 fields: bucket, "
                         "map, width, height, start x, start y, goal x, goal y, length); is it "
                         "a MovingAI .scen file?") from None
    ox, oy = float(origin_xy[0]), float(origin_xy[1])
    return [[ox + (sx + 0.5) * cell_size_m, oy + (h - sy - 0.5) * cell_size_m],
            [ox + (gx + 0.5) * cell_size_m, oy + (h - gy - 0.5) * cell_size_m]]


# --------------------------------------------------------------------------------------------
# Dispatch
# --------------------------------------------------------------------------------------------


def format_of(path: str | Path) -> str:
    """The default format for a file name: .yaml/.yml -> ros, .npy -> barn, .map -> movingai."""
    suffix = Path(path).suffix.lower()
    fmt = {".yaml": "ros", ".yml": "ros", ".npy": "barn", ".map": "movingai"}.get(suffix)
    if fmt is None:
        raise _err(path, f"cannot tell the grid format from {suffix!r}; give format = "
                         f"{' | '.join(FORMATS)}")
    return fmt


def load_grid(path: str | Path, fmt: str | None = None, resolution_m: float | None = None,
              origin=None) -> OccupancyGrid:
    """Any supported grid; ``resolution_m`` is required for MovingAI and overrides BARN's 0.15 m
    (ROS maps carry their own); ``origin`` [x, y] overrides the file's / default origin."""
    fmt = fmt or format_of(path)
    if fmt == "ros":
        g = load_ros_map(path)
        if resolution_m is not None and not math.isclose(resolution_m, g.resolution_m):
            raise _err(path, f"resolution_m {resolution_m} differs from the map's "
                             f"{g.resolution_m}")
    elif fmt == "barn":
        g = load_barn_grid(path, BARN_RESOLUTION_M if resolution_m is None else resolution_m)
    elif fmt == "movingai":
        if resolution_m is None:
            raise _err(path, "a MovingAI map needs resolution_m (the cell size [m])")
        g = load_movingai_map(path, resolution_m)
    else:
        raise _err(path, f"unknown grid format {fmt!r} ({' | '.join(FORMATS)})")
    return g if origin is None else g.with_origin(origin)


# --------------------------------------------------------------------------------------------
# Config tables: ``grid = {...}`` in a layout and ``{file = ...}`` paths
# --------------------------------------------------------------------------------------------

GRID_KEYS = {k.name for k in GRID}  # purevfh.worlds.schema
PATH_FILE_KEYS = {"file", "format", "row", "cell_size_m", "resolution_m", "origin"}


def _num(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _check_origin(v, where: str):
    if v is None:
        return None
    if not isinstance(v, list) or len(v) != 2 or not all(_num(c) for c in v):
        raise ConfigError(f"{where}.origin: expected [x, y] numbers, got {v!r}")
    return [float(v[0]), float(v[1])]


def _resolve_file(table: dict, base_dir: Path, where: str) -> Path:
    f = table.get("file")
    if not isinstance(f, str) or not f:
        raise ConfigError(f"{where}.file: missing (a path relative to the config file)")
    p = Path(f)
    return (p if p.is_absolute() else base_dir / p).resolve()


def resolve_grid_table(table, base_dir: Path, where: str) -> dict:
    """Validate a layout's ``grid`` table, load the grid and return the resolved table:
    ``file`` (as written), ``format``, ``resolution_m``, ``origin``, ``shape`` and ``sha256`` of
    the content (all in the run id) and ``path`` (absolute; not in the run id). A ``sha256``
    given in the config must match the file's content."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: expected a table {{file = ..., format = ...}}")
    for k in table:
        if k not in GRID_KEYS:
            raise ConfigError(f"{where}: unknown key {k} (known: {', '.join(sorted(GRID_KEYS))})")
    path = _resolve_file(table, base_dir, where)
    fmt = table.get("format") or format_of(path)
    if fmt not in FORMATS:
        raise ConfigError(f"{where}.format: expected {' | '.join(FORMATS)}, got {fmt!r}")
    res = table.get("resolution_m")
    if res is not None and not (_num(res) and res > 0):
        raise ConfigError(f"{where}.resolution_m: must be a number > 0, got {res!r}")
    origin = _check_origin(table.get("origin"), where)
    g = load_grid(path, fmt, None if res is None else float(res), origin)
    if "sha256" in table and table["sha256"] != g.sha256:
        raise ConfigError(f"{where}.sha256: {path} has content hash {g.sha256}, the config "
                          f"expects {table['sha256']}")
    _CACHE[(str(path), g.sha256)] = g
    return {"file": table["file"], "format": fmt, "resolution_m": g.resolution_m,
            "origin": list(g.origin_xy), "shape": list(g.shape), "sha256": g.sha256,
            "path": str(path)}


def resolve_path_table(table, base_dir: Path, where: str) -> list[list[float]]:
    """Waypoints of a ``{file = ...}`` path: a BARN ``path_<i>.npy`` (``format = "barn"``,
    optional ``resolution_m`` and ``origin``) or a MovingAI ``.scen`` row (``row``,
    ``cell_size_m``, optional ``origin``): the straight line from its start to its goal."""
    for k in table:
        if k not in PATH_FILE_KEYS:
            raise ConfigError(f"{where}: unknown key {k} (known: "
                              f"{', '.join(sorted(PATH_FILE_KEYS))})")
    path = _resolve_file(table, base_dir, where)
    fmt = table.get("format") or {".npy": "barn", ".scen": "movingai"}.get(path.suffix.lower())
    origin = _check_origin(table.get("origin"), where) or [0.0, 0.0]
    if fmt == "barn":
        res = table.get("resolution_m", BARN_RESOLUTION_M)
        if not (_num(res) and res > 0):
            raise ConfigError(f"{where}.resolution_m: must be a number > 0, got {res!r}")
        return barn_path(path, float(res), origin)
    if fmt == "movingai":
        row, cell = table.get("row"), table.get("cell_size_m")
        if not isinstance(row, int) or isinstance(row, bool):
            raise ConfigError(f"{where}.row: a .scen path needs row = <int>")
        if not (_num(cell) and cell > 0):
            raise ConfigError(f"{where}.cell_size_m: a .scen path needs cell_size_m > 0")
        return load_movingai_scen(path, row, float(cell), origin)
    raise ConfigError(f"{where}.format: expected 'barn' (.npy) or 'movingai' (.scen), got {fmt!r}")


_CACHE: dict[tuple[str, str], OccupancyGrid] = {}


def grid_from_table(table: dict) -> OccupancyGrid:
    """The grid of a resolved ``grid`` table (cached by path and content hash); the file is
    re-read when not cached and its content hash must still match. When its resolved path is
    missing (a process on another machine or install than the one that resolved it) a package
    data file of the same relative name is read instead (the BARN worlds:
    :func:`purevfh.worlds.package_data.packaged`), under the same content check."""
    key = (str(table["path"]), str(table["sha256"]))
    g = _CACHE.get(key)
    if g is None:
        path = Path(table["path"])
        if not path.is_file():
            path = packaged(str(table.get("file", ""))) or path
        g = load_grid(path, table["format"], table["resolution_m"], table["origin"])
        if g.sha256 != table["sha256"]:
            raise ConfigError(f"{table['path']}: grid content changed (sha256 {g.sha256}, the "
                              f"run expects {table['sha256']})")
        _CACHE[key] = g
    return g
