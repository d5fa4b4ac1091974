"""BARN benchmark metrics of a run (Perille et al. 2020): its score and its world's measures.

The challenge's rules (:mod:`purevfh.worlds.barn_course`), with the outcome semantics of
:mod:`purevfh.engine.metrics`:

* **success** = the run's ``success`` (outcome ``goal``: within ``pure_pursuit.goal_radius_m``
  of the goal without collision before ``sim.max_time_s``; ``configs/barn.toml`` sets the
  challenge's 1 m and 100 s);
* **time** ``barn_time_s`` = the time to goal counted, as run.py does, from the first step at
  which the robot is 0.1 m from its start (``barn_motion_start_s``); in the old ``field``
  geometry (``scenario.barn_geometry``) from t = 0;
* **score** ``barn_score = 1[success] * t_opt / clip(t, lo t_opt, 8 t_opt)`` [-], ``lo`` = 2
  under ``scenario.barn_rules = "v2024"`` and 4 under ``"v2022"``; ``t_opt = L / v_max``
  (``barn_t_opt_s``), ``v_max`` = :data:`BARN_MAX_SPEED_MPS`, the challenge's fixed 2 m/s, and
  ``L`` (``barn_path_length_m``) run.py's reference length: start -> the A* path's cells as
  run.py converts them -> goal (:func:`purevfh.worlds.barn_course.reference_length_m`); in the
  ``field`` geometry the length of the path through its cell centres. A success scores 0.5
  (v2024) or 0.25 (v2022) at best and 0.125 at worst (t >= 8 t_opt); a failure scores 0.

The world's difficulty measures (:func:`purevfh.worlds.barn.difficulty`) follow as
``barn_<measure>`` columns. All names are undotted: they are outcomes of the world, not swept
parameters (the world index itself is the parameter column ``scenario.barn_world``). Runs that
are not on a BARN world have NaN there; a batch without any BARN run adds no column at all.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from purevfh.worlds import barn, barn_course

#: The benchmark's maximum speed for t_opt [m/s] (the Jackal's, jackal_control's control.yaml).
BARN_MAX_SPEED_MPS = barn_course.T_OPT_SPEED_MPS
#: The default rules' clip bounds: t is clipped to [CLIP_LOW t_opt, CLIP_HIGH t_opt].
CLIP_LOW, CLIP_HIGH = barn_course.RULES["v2024"].clip_low, barn_course.RULES["v2024"].clip_high

#: The metric columns this module adds, in order.
COLUMNS = ("barn_score", "barn_time_s", "barn_motion_start_s", "barn_t_opt_s",
           "barn_path_length_m", *(f"barn_{m}" for m in barn.MEASURES))


def barn_score(success, time_s, t_opt_s, clip_low=CLIP_LOW, clip_high=CLIP_HIGH) -> np.ndarray:
    """``1[success] * t_opt / clip(t, clip_low t_opt, clip_high t_opt)`` elementwise [-] (0
    for a failure, whatever its time); the bounds may be per run arrays."""
    ok = np.asarray(success, dtype=bool)
    t = np.asarray(time_s, dtype=np.float64)
    t_opt = np.asarray(t_opt_s, dtype=np.float64)
    clipped = np.clip(np.where(ok, t, t_opt), np.asarray(clip_low) * t_opt,
                      np.asarray(clip_high) * t_opt)
    return np.where(ok, t_opt / clipped, 0.0)


def t_opt_s(path_length_m: float) -> float:
    """The benchmark's optimal time [s]: the reference length over 2 m/s."""
    return path_length_m / BARN_MAX_SPEED_MPS


def barn_columns(specs, metrics: pd.DataFrame, traj=None, end_step=None) -> pd.DataFrame:
    """The :data:`COLUMNS` of a batch's runs (``specs`` in the order of ``metrics``' rows),
    indexed like ``metrics``; no columns when no run is on a BARN world. ``traj`` (the
    simulation's ``t``, ``x``, ``y`` arrays (N, T)) and ``end_step`` (N,) give the start of
    motion; without them the clock of every run starts at t = 0."""
    lanes = [i for i, s in enumerate(specs) if s.params.get("scenario.barn_world", -1) >= 0]
    if not lanes:
        return pd.DataFrame(index=metrics.index)
    n = len(specs)
    cols = {c: np.full(n, np.nan) for c in COLUMNS}
    lo, hi = np.full(n, CLIP_LOW), np.full(n, CLIP_HIGH)
    start = np.zeros(n)
    if traj is not None:
        start = barn_course.motion_start_s(traj["t"], traj["x"], traj["y"], end_step)
    for i in lanes:
        p = specs[i].params
        w = barn.load_world(p["scenario.barn_world"])
        rules = barn_course.RULES[p.get("scenario.barn_rules", "v2024")]
        lo[i], hi[i] = rules.clip_low, rules.clip_high
        if p.get("scenario.barn_geometry", "course") == "field":
            length, start[i] = barn.path_length_m(w.cells, w.resolution_m), 0.0
        else:
            # the distinct cells: run.py's repeated cells add nothing to its length
            length = barn_course.reference_length_m(w.cells, p.get("scenario.barn_rules", "v2024"))
        cols["barn_path_length_m"][i] = length
        cols["barn_t_opt_s"][i] = t_opt_s(length)
        cols["barn_motion_start_s"][i] = start[i]
        for m, v in barn.world_difficulty(w).items():
            cols[f"barn_{m}"][i] = v
    on = np.zeros(n, dtype=bool)
    on[lanes] = True
    t = metrics["time_to_goal_s"].to_numpy(dtype=np.float64) - np.where(on, start, 0.0)
    cols["barn_time_s"] = np.where(on, t, np.nan)
    score = barn_score(metrics["success"].to_numpy(dtype=bool) & on, t,
                       np.where(on, cols["barn_t_opt_s"], 1.0), lo, hi)
    cols["barn_score"] = np.where(on, score, np.nan)
    return pd.DataFrame(cols, index=metrics.index)
