"""The BARN Challenge's course around a BARN world, as the challenge's ``run.py`` runs and scores
it: start pose, goal, the walls the Gazebo worlds put around the field, the reference length of
t_opt and the rules of each version of ``run.py``.

**Source.** github.com/Daffan/the-barn-challenge (read at its newest commit bf5a226, 2026-03-04,
and at aa448aa, 2022-04-05, the 2022 competition's ``run.py``): ``run.py``,
``report_test.py`` and ``jackal_helper/worlds/BARN/world_<i>.world``.

* ``run.py`` puts the robot at ``INIT_POSITION`` (Gazebo x, y, yaw) and sends the goal
  ``GOAL_POSITION = [0, 10]`` relative to it (10 m along +y); it converts path cell
  ``(r, c)`` to Gazebo ``(0.15 r - 4.575, 0.15 c + 5.075)`` (``path_coord_to_gazebo_coord``:
  ``r_shift = -0.075 - 30 * 0.15``, ``c_shift = 0.075 + 5``) and takes as reference length
  the polyline start -> every converted path cell -> goal; ``t_opt`` = length / 2 m/s.
* The clock starts at the first sample at which the robot is 0.1 m or more from the start;
  success = within 1 m of the goal, no collision, under 100 s of that clock; score
  ``1[success] t_opt / clip(t, lo t_opt, 8 t_opt)``.
* The versions differ (:data:`RULES`): ``"v2022"`` (run.py from aa448aa, 2022-04-05, to d1aaf01,
  2023-03-14): start x = -2, clip low bound 4 t_opt; ``"v2024"`` (run.py from d17f00d,
  2024-02-04, unchanged at bf5a226, whose ``report_test.py`` finally clips at 2 t_opt too):
  start x = -2.25, clip low bound 2 t_opt. Goal, conversion, clock, radius and limit are the
  same in both.

**The Gazebo world.** Each ``world_<i>.world`` holds a ground plane (100 m x 100 m) and
cylinders of radius 0.075 m on a 0.15 m grid, nothing else: the field's cylinders at
``(-4.425 + 0.15 r, 5.175 + 0.15 c)`` (the grid's cells) and, the same 96 in every world, a
pen behind the field that continues its solid rows 0 and 29 from Gazebo y = 5.025 down to
0.075 and closes it with a row of 30 at y = 0.075 (x = -4.425 .. -0.075). Beyond the field
(Gazebo y > 9.6) the ground is open.

**Frame.** purevfh's BARN frame (:mod:`purevfh.worlds.occupancy`: x along increasing column, y
along increasing row, cell (r, c) centred at ``((c + 0.5) 0.15, (r + 0.5) 0.15)``) is the
Gazebo frame with its axes swapped: ``x = y_gazebo - 5.1``, ``y = x_gazebo + 4.5``
(:func:`from_gazebo`). Swapping is a reflection, so lengths and clearances are the Gazebo
world's, headings are mirrored (Gazebo yaw 1.57, +y, is purevfh heading 0, +x). Cylinders are
cells (squares of 0.15 m), as everywhere in purevfh's BARN worlds.

In that frame the ``"v2024"`` start is (-2.1, 2.25) and its goal (7.9, 2.25); ``"v2022"``'s
(-2.1, 2.5) and (7.9, 2.5); the field spans x in [0, 4.5], the pen x in [-5.1, 0] between
the walls y in [0, 0.15] and [4.35, 4.5] and the back wall x in [-5.1, -4.95].

**A run** (``scenario.barn_geometry = "course"``, the default) starts at rest at the start,
facing +x. Mode ``path`` follows start -> a point 0.5 m straight ahead (so the robot starts
facing the challenge's way) -> the A* path's cell centres (thinned as
:func:`purevfh.worlds.occupancy.barn_path`) -> goal; mode ``goal`` follows the straight line
start -> goal. The followed cells are the world's cell centres; run.py's conversion puts each
cell 0.15 m before and 0.1 m beside it (its shifts are one cylinder radius off), which only
enters t_opt, exactly as run.py computes it (:func:`reference_length_m`).
``"field"`` is purevfh's earlier geometry (:func:`purevfh.worlds.barn.barn_scenario`: first to
last path cell inside the field, t_opt from the cell-centre path, the clock from t = 0).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from purevfh.model.errors import ConfigError

from . import barn

GEOMETRIES = ("course", "field")


@dataclass(frozen=True)
class Rules:
    """One version of the challenge's ``run.py``: where it starts and how it clips t."""

    start_gazebo: tuple[float, float]  # INIT_POSITION x, y [m]
    clip_low: float  # t is clipped to [clip_low t_opt, clip_high t_opt]
    clip_high: float
    source: str  # the commits whose run.py has these values


#: The versions of run.py that differ, by name (the default first).
RULES: dict[str, Rules] = {
    "v2024": Rules((-2.25, 3.0), 2.0, 8.0, "run.py d17f00d (2024-02-04) .. bf5a226 (2026-03-04)"),
    "v2022": Rules((-2.0, 3.0), 4.0, 8.0, "run.py aa448aa (2022-04-05) .. d1aaf01 (2023-03-14)"),
}
#: run.py's GOAL_POSITION, relative to the start [m] (Gazebo frame).
GOAL_OFFSET_GAZEBO = (0.0, 10.0)
#: The start's heading in purevfh's frame [rad] (run.py's yaw 1.57: +y in Gazebo).
START_HEADING_RAD = 0.0
#: The clock starts once the robot is this far from the start [m] (run.py).
MOTION_START_M = 0.1
SUCCESS_RADIUS_M = 1.0
TIME_LIMIT_S = 100.0
#: t_opt's speed [m/s] (run.py: optimal_time = path_length / 2).
T_OPT_SPEED_MPS = 2.0
#: Mode path's second waypoint: this far straight ahead of the start [m].
HEADING_LEG_M = 0.5
#: The pen behind the field as rectangles [cx, cy, width, height, angle_deg] in purevfh's frame:
#: the cylinders' squares of rows 0 and 29 from Gazebo y = 0.075 to 5.025 (x in [-5.1, 0]) and
#: the back row at Gazebo y = 0.075 (x in [-5.1, -4.95]), y in [0, 4.5].
PEN_RECTANGLES = [[-2.55, 0.075, 5.1, 0.15, 0.0], [-2.55, 4.425, 5.1, 0.15, 0.0],
                  [-5.025, 2.25, 0.15, 4.5, 0.0]]
#: The layout's outer bounds [m]: the pen's back at x = -5.1; elsewhere 4 m of open ground past
#: the field's sides and 4.1 m past the goal (Gazebo's plane is open there; the bounds only keep
#: purevfh's world finite, out of the robot's way).
BOUNDS = [-5.1, -4.0, 12.0, 8.5]


def check_rules(rules: Any, where: str = "") -> Rules:
    if rules not in RULES:
        raise ConfigError(f"{where}scenario.barn_rules: must be one of {', '.join(RULES)}, got "
                          f"{rules!r}")
    return RULES[rules]


def check_geometry(geometry: Any, where: str = "") -> str:
    if geometry not in GEOMETRIES:
        raise ConfigError(f"{where}scenario.barn_geometry: must be one of "
                          f"{', '.join(GEOMETRIES)}, got {geometry!r}")
    return geometry


def from_gazebo(xg: float, yg: float) -> tuple[float, float]:
    """purevfh's BARN frame of a Gazebo point [m] (module docstring)."""
    return yg - 5.1, xg + 4.5


def run_py_cell_gazebo(cells: np.ndarray) -> np.ndarray:
    """run.py's ``path_coord_to_gazebo_coord`` of (row, col) cells: (n, 2) Gazebo [x, y] [m]."""
    cells = np.asarray(cells, dtype=np.float64)
    return np.stack([cells[:, 0] * 0.15 - 0.075 - 30 * 0.15, cells[:, 1] * 0.15 + 0.075 + 5],
                    axis=1)


def start_goal_gazebo(rules: str) -> tuple[tuple[float, float], tuple[float, float]]:
    """(start, goal) in Gazebo [m] under ``rules``."""
    sx, sy = RULES[rules].start_gazebo
    return (sx, sy), (sx + GOAL_OFFSET_GAZEBO[0], sy + GOAL_OFFSET_GAZEBO[1])


def reference_length_m(raw_cells: np.ndarray, rules: str) -> float:
    """run.py's path length [m]: start -> every cell of the path file (as converted by run.py,
    repeats included: they add 0) -> goal."""
    start, goal = start_goal_gazebo(rules)
    pts = np.concatenate([[start], run_py_cell_gazebo(raw_cells), [goal]])
    return float(np.hypot(*np.diff(pts, axis=0).T).sum())


def t_opt_s(length_m: float) -> float:
    return length_m / T_OPT_SPEED_MPS


@functools.lru_cache(maxsize=4 * barn.WORLDS)
def _course(index: int, mode: str, rules: str) -> tuple[list[list[float]], dict[str, Any]]:
    w = barn.load_world(index)
    (sxg, syg), (gxg, gyg) = start_goal_gazebo(rules)
    start, goal = list(from_gazebo(sxg, syg)), list(from_gazebo(gxg, gyg))
    if mode == "path":
        ahead = [start[0] + HEADING_LEG_M * math.cos(START_HEADING_RAD),
                 start[1] + HEADING_LEG_M * math.sin(START_HEADING_RAD)]
        waypoints = [start, ahead, *w.reference, goal]
    else:
        waypoints = [start, goal]
    waypoints = [[round(float(x), 9), round(float(y), 9)] for x, y in waypoints]
    layout = {"bounds": list(BOUNDS), "rectangles": [list(r) for r in PEN_RECTANGLES],
              "grid": w.layout["grid"]}
    return waypoints, layout


def course_scenario(index: int, mode: str, rules: str = "v2024", where: str = ""
                    ) -> tuple[list[list[float]], dict[str, Any]]:
    """(waypoints, layout) of a run on world ``index`` on the challenge's course (module
    docstring); the same objects for every run of the same world, mode and rules."""
    barn.check_index(index, where)
    barn.check_mode(mode, where)
    check_rules(rules, where)
    return _course(index, mode, rules)


def scenario(params: dict[str, Any], where: str = "") -> tuple[list[list[float]], dict[str, Any]]:
    """(waypoints, layout) of a run's BARN world in its ``scenario.barn_geometry``."""
    index, mode = params["scenario.barn_world"], params["scenario.barn_mode"]
    if check_geometry(params.get("scenario.barn_geometry", "course"), where) == "field":
        return barn.barn_scenario(index, mode, where)
    return course_scenario(index, mode, params.get("scenario.barn_rules", "v2024"), where)


def motion_start_s(t_s: np.ndarray, x_m: np.ndarray, y_m: np.ndarray, end_step: np.ndarray,
                   radius_m: float = MOTION_START_M) -> np.ndarray:
    """(N,) time [s] of the first step at which each lane is ``radius_m`` or more from its
    position at step 0 (run.py's start of the clock); NaN when it never gets that far.
    Arrays (N, T); steps after ``end_step`` do not count."""
    d = np.hypot(x_m - x_m[:, :1], y_m - y_m[:, :1])
    moved = (d >= radius_m) & (np.arange(d.shape[1])[None, :] <= np.asarray(end_step)[:, None])
    first = np.argmax(moved, axis=1)
    lane = np.arange(d.shape[0])
    return np.where(moved.any(axis=1), t_s[lane, first], np.nan)
