"""Layout generators and seeded perturbations: obstacle layouts as a sweep axis.

A layout may carry a ``generate`` table; at expansion time it is replaced by concrete obstacles,
so the resolved layout (and hence the run id) holds the actual geometry::

    [layouts.forest]
    bounds = [-3, -3, 17, 15]
    generate = { kind = "circles", count = 12, radius_m = [0.2, 0.5],
                 region = [1, 1, 13, 11], clearance_m = 1.0 }

``kind = "circles"`` draws ``count`` circles uniformly in ``region`` with radii uniform in
``radius_m``, rejecting any circle closer than ``clearance_m`` to a waypoint of the run's path (so
start, goal and corners stay free). Two parameters make generated and hand-made layouts sweepable
per run: ``layout.count`` (>= 0 overrides the generator's count) and ``layout.jitter_m``
(moves every static circle and rectangle by a uniform offset in [-jitter, jitter] per axis).
Both draw from a generator seeded by ``scenario.seed``, so ``seeds = N`` repeats a study over
N different obstacle arrangements, and the same seed always gives the same world.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np

GENERATOR_KEYS = {"circles": {"kind", "count", "radius_m", "region", "clearance_m"}}
#: Rejection sampling gives up after this many tries per circle (dense layouts get fewer).
MAX_TRIES_PER_OBSTACLE = 200


def _rng(seed: int, salt: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), salt])


def generate_circles(gen: dict[str, Any], waypoints: list[list[float]], seed: int,
                     count: int | None = None) -> list[list[float]]:
    rng = _rng(seed, 1)
    n = int(gen.get("count", 10) if count is None or count < 0 else count)
    r_lo, r_hi = gen.get("radius_m", [0.2, 0.5])
    x0, y0, x1, y1 = gen["region"]
    clear = float(gen.get("clearance_m", 1.0))
    wps = np.asarray(waypoints, dtype=np.float64)
    out: list[list[float]] = []
    tries = 0
    while len(out) < n and tries < MAX_TRIES_PER_OBSTACLE * max(n, 1):
        tries += 1
        x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
        r = rng.uniform(r_lo, r_hi)
        if np.min(np.hypot(wps[:, 0] - x, wps[:, 1] - y)) < r + clear:
            continue
        out.append([round(float(x), 6), round(float(y), 6), round(float(r), 6)])
    return out


def resolve_layout(layout: dict[str, Any], waypoints: list[list[float]], seed: int,
                   count: int = -1, jitter_m: float = 0.0) -> dict[str, Any]:
    """The concrete layout of one run: generated obstacles added, seeded jitter applied."""
    if "generate" not in layout and jitter_m == 0.0:
        return layout
    lay = copy.deepcopy(layout)
    gen = lay.pop("generate", None)
    if gen is not None:
        lay["circles"] = list(lay.get("circles", [])) + generate_circles(gen, waypoints, seed,
                                                                          count)
    if jitter_m > 0.0:
        rng = _rng(seed, 2)
        for key in ("circles", "rectangles"):
            rows = []
            for row in lay.get(key, []):
                dx, dy = rng.uniform(-jitter_m, jitter_m, size=2)
                rows.append([round(row[0] + float(dx), 6), round(row[1] + float(dy), 6),
                             *row[2:]])
            if rows:
                lay[key] = rows
    return lay


def check_generator(gen: Any, where: str) -> str | None:
    """Error message for a bad ``generate`` table, or None."""
    if not isinstance(gen, dict):
        return f"{where}: expected a table"
    kind = gen.get("kind", "circles")
    if kind not in GENERATOR_KEYS:
        return f"{where}.kind: unknown generator {kind!r} (known: {', '.join(GENERATOR_KEYS)})"
    for k in gen:
        if k not in GENERATOR_KEYS[kind]:
            return f"{where}: unknown key {k}"
    if "region" not in gen:
        return f"{where}.region: missing [xmin, ymin, xmax, ymax]"
    reg = gen["region"]
    if (not isinstance(reg, list) or len(reg) != 4 or not reg[2] > reg[0] or not reg[3] > reg[1]):
        return f"{where}.region: expected [xmin, ymin, xmax, ymax] with xmin < xmax, ymin < ymax"
    rad = gen.get("radius_m", [0.2, 0.5])
    if (not isinstance(rad, list) or len(rad) != 2 or not 0 < rad[0] <= rad[1]
            or not all(math.isfinite(v) for v in rad)):
        return f"{where}.radius_m: expected [min, max] with 0 < min <= max"
    if not isinstance(gen.get("count", 10), int) or gen.get("count", 10) < 0:
        return f"{where}.count: expected an integer >= 0"
    return None
