"""BARN benchmark metrics of a run (Perille et al. 2020): its score and its world's measures.

The benchmark's rules, with the outcome semantics of :mod:`purevfh.engine.metrics`:

* **success** = the run's ``success`` (outcome ``goal``: within ``pure_pursuit.goal_radius_m``
  of the goal without collision before ``sim.max_time_s``; ``configs/barn.toml`` sets the
  benchmark's 1 m and 100 s);
* **score** ``barn_score = 1[success] * t_opt / clip(t, 2 t_opt, 8 t_opt)`` [-], with ``t`` the
  time to goal (``time_to_goal_s``) and ``t_opt = L / v_max`` (``barn_t_opt_s``): ``L`` the
  length of the world's A* reference path through its cell centres (``barn_path_length_m``) and
  ``v_max`` = :data:`BARN_MAX_SPEED_MPS`, the benchmark's fixed 2 m/s (the Jackal's top speed),
  so the yardstick stays the same whatever robot parameters a sweep varies. A success scores
  0.5 at best (t <= 2 t_opt) and 0.125 at worst (t >= 8 t_opt); a failure scores 0.

The world's difficulty measures (:func:`purevfh.worlds.barn.difficulty`) follow as
``barn_<measure>`` columns. All names are undotted: they are outcomes of the world, not swept
parameters (the world index itself is the parameter column ``scenario.barn_world``). Runs that
are not on a BARN world have NaN there; a batch without any BARN run adds no column at all.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from purevfh.worlds import barn

#: The benchmark's maximum speed for t_opt [m/s] (the Jackal's, jackal_control's control.yaml).
BARN_MAX_SPEED_MPS = 2.0
#: t is clipped to [CLIP_LOW t_opt, CLIP_HIGH t_opt] before t_opt / t.
CLIP_LOW, CLIP_HIGH = 2.0, 8.0

#: The metric columns this module adds, in order.
COLUMNS = ("barn_score", "barn_t_opt_s", "barn_path_length_m",
           *(f"barn_{m}" for m in barn.MEASURES))


def barn_score(success, time_s, t_opt_s) -> np.ndarray:
    """``1[success] * t_opt / clip(t, 2 t_opt, 8 t_opt)`` elementwise [-] (0 for a failure,
    whatever its time)."""
    ok = np.asarray(success, dtype=bool)
    t = np.asarray(time_s, dtype=np.float64)
    t_opt = np.asarray(t_opt_s, dtype=np.float64)
    clipped = np.clip(np.where(ok, t, t_opt), CLIP_LOW * t_opt, CLIP_HIGH * t_opt)
    return np.where(ok, t_opt / clipped, 0.0)


def t_opt_s(path_length_m: float) -> float:
    """The benchmark's optimal time [s]: the reference length over 2 m/s."""
    return path_length_m / BARN_MAX_SPEED_MPS


def barn_columns(specs, metrics: pd.DataFrame) -> pd.DataFrame:
    """The :data:`COLUMNS` of a batch's runs (``specs`` in the order of ``metrics``' rows),
    indexed like ``metrics``; no columns when no run is on a BARN world."""
    lanes = [i for i, s in enumerate(specs) if s.params.get("scenario.barn_world", -1) >= 0]
    if not lanes:
        return pd.DataFrame(index=metrics.index)
    n = len(specs)
    cols = {c: np.full(n, np.nan) for c in COLUMNS}
    for i in lanes:
        w = barn.load_world(specs[i].params["scenario.barn_world"])
        length = barn.path_length_m(w.cells, w.resolution_m)
        cols["barn_path_length_m"][i] = length
        cols["barn_t_opt_s"][i] = t_opt_s(length)
        for m, v in barn.world_difficulty(w).items():
            cols[f"barn_{m}"][i] = v
    on = np.zeros(n, dtype=bool)
    on[lanes] = True
    score = barn_score(metrics["success"].to_numpy(dtype=bool) & on,
                       metrics["time_to_goal_s"].to_numpy(dtype=np.float64),
                       np.where(on, cols["barn_t_opt_s"], 1.0))
    cols["barn_score"] = np.where(on, score, np.nan)
    return pd.DataFrame(cols, index=metrics.index)
