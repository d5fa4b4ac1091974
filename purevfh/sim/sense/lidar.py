"""Simulated 2-D range sensor (lidar) for a batch of robots.

Each lane carries a planar lidar at the robot pose ``(x, y, theta)`` moved by its robot-frame
mounting offset (:func:`mount`; ``sensor.offset_x_m``, ``sensor.offset_y_m``, default 0) with
``B`` beams at fixed robot-frame angles (see :func:`beam_angles`; positive = to the left of the
heading). A scan casts every beam against the outer bounds, circles, rectangles, segments and
occupancy grid of its lane (:mod:`purevfh.sim.geometry`) and returns ranges in metres, shape
``(N, B)``:

* ranges lie in ``[0, range_max_m]``; a beam that hits nothing within range reads
  ``range_max_m`` ("no return");
* optional Gaussian range noise (std per lane) is added only to beams that hit something
  (true range ``< range_max_m``), then clipped back to ``[0, range_max_m]``;
* optional dropout (probability per lane) replaces a beam by ``range_max_m``, applied after noise.

Noise and dropout come from :mod:`purevfh.sim.noise`, keyed by (lane seed, step, beam index,
stream) with the distinct streams :data:`STREAM_RANGE_NOISE` and :data:`STREAM_DROPOUT`, so a
lane's scan never depends on the rest of the batch. The range noise is
:func:`~purevfh.sim.noise.paired_normal` (beams ``2j`` and ``2j + 1`` take the two outputs of one
Box-Muller pair; no libm call, so the compiled kernel vectorises it over the beams and gives
the same bits); here it is drawn for every beam and used on the returns (the kernel draws only
the pairs with a return: the same numbers); dropout is :func:`~purevfh.sim.noise.uniform01`.
Dynamic obstacles are passed by the caller as extra circles already concatenated to
``circles``; the scan itself knows nothing about time.
"""

from __future__ import annotations

import numpy as np

from purevfh.sim import geometry, noise
from purevfh.sim._ufunc import clip

__all__ = ["STREAM_DROPOUT", "STREAM_RANGE_NOISE", "beam_angles", "mount", "scan"]

#: noise.py stream number used for Gaussian range noise.
STREAM_RANGE_NOISE = 1
#: noise.py stream number used for beam dropout.
STREAM_DROPOUT = 2


def beam_angles(beams: int, fov_rad: float) -> np.ndarray:
    """Robot-frame beam angles [rad], shape (B,).

    Full circle (``fov_rad >= 2 pi - 1e-9``): ``-pi + 2 pi k / B`` for ``k = 0..B-1`` (no
    duplicate beam at ``+pi``). Otherwise ``linspace(-fov/2, fov/2, B)``, both ends included.
    """
    beams = int(beams)
    if beams < 1:
        raise ValueError(f"beams must be >= 1, got {beams}")
    if fov_rad >= 2.0 * np.pi - 1e-9:
        return -np.pi + 2.0 * np.pi * np.arange(beams, dtype=np.float64) / beams
    return np.linspace(-0.5 * fov_rad, 0.5 * fov_rad, beams, dtype=np.float64)


def mount(x, y, theta, offset_x_m, offset_y_m) -> tuple[np.ndarray, np.ndarray]:
    """The sensor's position [m] on robots at ``(x, y, theta)``: the pose plus the robot-frame
    mounting offset ``(offset_x_m, offset_y_m)`` (ahead, left) turned by ``theta``. A zero
    offset gives ``(x, y)`` bit for bit (``x + 0 cos - 0 sin = x``)."""
    c, s = np.cos(theta), np.sin(theta)
    return x + (offset_x_m * c - offset_y_m * s), y + (offset_x_m * s + offset_y_m * c)


def _per_lane(v, n: int, name: str) -> np.ndarray | None:
    if v is None:
        return None
    arr = np.asarray(v, dtype=np.float64)
    if arr.shape != (n,):
        arr = np.broadcast_to(arr, (n,))
    if (arr < 0.0).any():
        raise ValueError(f"{name} must be >= 0")
    return arr if (arr > 0.0).any() else None


def scan(
    x,
    y,
    theta,
    beam_angles_rel,
    range_max_m,
    bounds,
    circles,
    rects,
    segments,
    noise_std_m=None,
    dropout_prob=None,
    seed=None,
    step: int = 0,
    grid=None,
) -> np.ndarray:
    """Lidar ranges [m], shape (N, B), for robots at ``(x, y, theta)`` (each (N,)).

    ``beam_angles_rel`` (B,) robot-frame angles; ``range_max_m`` (N,); obstacle arrays as in
    :mod:`purevfh.sim.geometry` (any may be ``None``). ``noise_std_m`` and ``dropout_prob``
    are per lane (N,) or ``None``; when used, ``seed`` (uint64 (N,)) and ``step`` key the random
    numbers. When both are ``None`` or all zero, no random numbers are drawn. ``grid`` is
    ``None`` or ``(GridSet, index (N,))``: occupancy grids cast by exact cell traversal.
    """
    x = np.asarray(x, dtype=np.float64).reshape(-1)
    n = x.shape[0]
    y = np.asarray(y, dtype=np.float64).reshape(n)
    theta = np.asarray(theta, dtype=np.float64).reshape(n)
    rel = np.asarray(beam_angles_rel, dtype=np.float64).reshape(-1)
    rmax = np.broadcast_to(np.asarray(range_max_m, dtype=np.float64), (n,))[:, None]

    d = geometry.ray_cast_fan(x, y, theta, rel, bounds, circles, rects, segments,
                              max_range=rmax[:, 0], grid=grid)
    std = _per_lane(noise_std_m, n, "noise_std_m")
    drop = _per_lane(dropout_prob, n, "dropout_prob")
    hit = d < rmax if std is not None else None  # the beams that hit something
    ranges = clip(d, 0.0, rmax, out=d)  # d is a fresh array: clipped in place
    if std is None and drop is None:
        return ranges
    if seed is None:
        raise ValueError("seed is required when noise_std_m or dropout_prob is non-zero")
    seed = np.broadcast_to(np.asarray(seed, dtype=np.uint64), (n,))
    index = np.arange(rel.shape[0], dtype=np.int64)

    if std is not None:
        z = noise.paired_normal(seed, step, index, STREAM_RANGE_NOISE)
        noisy = clip(ranges + std[:, None] * z, 0.0, rmax)
        ranges = np.where(hit, noisy, ranges)
    if drop is not None:
        u = noise.uniform01(seed, step, index, STREAM_DROPOUT)
        ranges = np.where(u < drop[:, None], rmax, ranges)
    return ranges
