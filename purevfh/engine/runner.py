"""Run resolved specs: simulate a batch and turn its arrays into metric and trajectory tables.

This is what one worker does with one batch; ``purevfh run`` and ``purevfh sweep`` both call it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from purevfh.model.errors import ConfigError
from purevfh.model.interface import FIELDS, TRAJ_COLUMN_OF, SimResult
from purevfh.model.spec import RunSpec

from .barn_score import barn_columns
from .batching import make_batch
from .dispatch import simulate
from .metrics import compute_metrics

__all__ = ["TRAJ_COLUMNS", "TRAJ_COLUMN_OF", "BatchOutput", "check_trajectories", "run_batch",
           "trajectory_frame", "trajectory_mode"]

#: The trajectory Parquet columns (unit in the name, like the metrics), in file order, written
#: per step and run besides run_id and step: one per recorded field
#: (purevfh.model.interface.FIELDS).
TRAJ_COLUMNS = tuple(f.column for f in FIELDS)


@dataclass
class BatchOutput:
    metrics: pd.DataFrame
    trajectories: pd.DataFrame | None
    result: SimResult
    wall_s: float


def param_columns(specs: list[RunSpec]) -> pd.DataFrame:
    rows = []
    for s in specs:
        row = {"run_id": s.run_id, "label": s.label}
        row.update(s.params)
        row["seed"] = s.params["scenario.seed"]
        rows.append(row)
    return pd.DataFrame(rows)


def trajectory_frame(specs: list[RunSpec], res: SimResult, lanes=None, every: int = 1):
    """Per-step rows for the chosen lanes (default all), keeping every k-th step and the last.
    Built as one frame (the rows of a lane after another's, as a concatenation of per-lane
    frames would give them), gathering each field at the kept (lane, step) pairs at once."""
    lanes = list(range(len(specs)) if lanes is None else lanes)
    if not lanes:
        return None
    kept = []
    for i in lanes:
        n = int(res.end_step[i]) + 1
        steps = np.arange(0, n, every)
        if steps[-1] != n - 1:
            steps = np.append(steps, n - 1)
        kept.append(steps)
    counts = [len(k) for k in kept]
    lane = np.repeat(np.asarray(lanes, dtype=np.int64), counts)
    step = np.concatenate(kept)
    cols = {"run_id": np.repeat(np.array([specs[i].run_id for i in lanes], dtype=object), counts),
            "step": step.astype(np.int32)}
    for f in FIELDS:
        cols[f.column] = res.traj[f.name][lane, step].astype(f.stored)
    return pd.DataFrame(cols)


#: The trajectory rules besides ``every:K`` (every K-th step of every run, and its last).
TRAJECTORY_MODES = ("all", "failed", "none")


def trajectory_mode(trajectories: str) -> tuple[str, int]:
    """(mode, step stride) of a trajectory rule: ``every:K`` is mode ``all`` with stride K
    (at least 1), the others stride 1. See :func:`check_trajectories` for what is valid."""
    if trajectories.startswith("every:"):
        return "all", max(1, int(trajectories.split(":", 1)[1]))
    return trajectories, 1


def check_trajectories(value: str, option: str = "--trajectories") -> str:
    """``value`` if it is a trajectory rule (all | failed | none | every:K with K >= 1), else a
    one-line ConfigError naming ``option``."""
    k = value[6:] if value.startswith("every:") else ""
    if value not in TRAJECTORY_MODES and not (k.isdigit() and int(k) >= 1):
        raise ConfigError(f"{option}: expected all, failed, none or every:K (K >= 1), got "
                          f"{value!r}")
    return value


def run_batch(specs: list[RunSpec], trajectories: str = "all", capture: bool = False,
              engine: str | None = None) -> BatchOutput:
    """Simulate one shape-compatible batch; ``trajectories`` = all | failed | none | every:K.
    ``engine``: numba | numpy | auto (None = the process default, see purevfh.engine.dispatch)."""
    t0 = time.perf_counter()
    batch = make_batch(specs)
    res = simulate(batch, capture=capture, engine=engine)
    metrics = compute_metrics(batch, res)
    wall = time.perf_counter() - t0
    barn_cols = barn_columns(specs, metrics, res.traj, res.end_step)
    df = pd.concat([param_columns(specs), metrics, barn_cols], axis=1)
    df["status"] = "ok"
    df["error"] = ""
    df["wall_time_s"] = wall / len(specs)
    mode, every = trajectory_mode(trajectories)
    if mode == "all":
        lanes = range(len(specs))
    elif mode == "failed":
        lanes = [i for i in range(len(specs)) if not bool(metrics["success"].iloc[i])]
    else:
        lanes = []
    traj = trajectory_frame(specs, res, lanes, every) if lanes else None
    return BatchOutput(df, traj, res, wall)
