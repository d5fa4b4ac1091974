"""Points of a path polyline by arc length, for the generators that place obstacles on a run's
path (:mod:`.generators`' U trap, :mod:`.corridors`)."""

from __future__ import annotations

import numpy as np

__all__ = ["path_point"]


def path_point(waypoints: list[list[float]], at_m: float) -> tuple[float, float, float]:
    """``(x, y, phi)``: the point of the polyline at arc length ``at_m`` [m] from its start
    (clamped to its length) and its segment's direction [rad] (a point on a corner takes the
    segment that ends there; zero-length segments are skipped)."""
    w = np.asarray(waypoints, dtype=np.float64).reshape(-1, 2)
    seg = np.diff(w, axis=0)
    ln = np.hypot(seg[:, 0], seg[:, 1])
    keep = ln > 0.0
    seg, ln, start = seg[keep], ln[keep], w[:-1][keep]
    cum = np.concatenate([[0.0], np.cumsum(ln)])
    s = min(max(float(at_m), 0.0), float(cum[-1]))
    i = int(min(max(np.searchsorted(cum, s, side="left") - 1, 0), len(ln) - 1))
    f = (s - cum[i]) / ln[i]
    x, y = start[i] + f * seg[i]
    return float(x), float(y), float(np.arctan2(seg[i, 1], seg[i, 0]))
