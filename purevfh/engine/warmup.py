"""The standard scenario (the benchmark's and the warm-up's) and compiling the kernels once.

``make setup`` and every sweep worker call :func:`warm_up`, so the first real batch does not pay
the ~20 s of JIT compilation; :mod:`purevfh.study.bench` measures on :func:`standard_specs`.
"""

from __future__ import annotations

import math
import os

import numpy as np

from purevfh.model.params import PARAMS
from purevfh.model.spec import RunSpec, run_id_of

from .batching import make_batch

STANDARD_PATH = [[2.0, 2.0], [18.0, 2.0], [18.0, 18.0], [2.0, 18.0], [2.0, 4.0]]


def standard_params(i: int, steps: int, rng: np.random.Generator) -> dict:
    """Lane i's parameters in the standard scenario: the sensor and VFH of the issue's setup,
    lookahead and speed drawn per lane, no stuck detection (every lane runs ``steps`` steps)."""
    p = {k: v.default for k, v in PARAMS.items()}
    p.update({
        "sim.dt_s": 0.05, "sim.max_time_s": steps * 0.05, "sensor.beams": 180,
        "sensor.fov_deg": 360.0, "sensor.range_max_m": 6.0, "vfh.sectors": 180,
        "vfh.smoothing_window": 10, "scenario.seed": i,
        "pure_pursuit.lookahead_m": float(rng.uniform(0.6, 1.5)),
        "pure_pursuit.speed_mps": float(rng.uniform(0.3, 0.8)),
        "navigator.stall_timeout_s": 1e6, "navigator.recovery_timeout_s": 1e6,
    })
    return p


def standard_specs(n: int, steps: int, seed: int = 0) -> list[RunSpec]:
    """n lanes of the standard scenario, each running at most ``steps`` steps."""
    out = []
    for i in range(n):
        rng = np.random.default_rng([seed, i])
        circles: list[list[float]] = []
        while len(circles) < 20:
            x, y = rng.uniform(0.5, 19.5, 2)
            if math.hypot(x - 2.0, y - 2.0) > 1.5:
                circles.append([float(x), float(y), float(rng.uniform(0.2, 0.6))])
        p = standard_params(i, steps, rng)
        layout = {"bounds": [0.0, 0.0, 20.0, 20.0], "circles": circles}
        out.append(RunSpec(run_id_of(p, STANDARD_PATH, layout), p, STANDARD_PATH, layout))
    return out


def warm(_):
    from purevfh.kernels.simulate import simulate_numba

    simulate_numba(make_batch(standard_specs(2, 5)))
    return os.getpid()


def warm_up() -> None:
    """Compile the kernels once and cache them on disk (``make setup`` runs this, so the first
    real command does not pay the ~20 s of JIT compilation)."""
    warm(None)
