"""A mover generator for studies: movers timed to meet the run's path (issue 27).

A layout's ``generate = { kind = "movers", ... }`` table is replaced per run by patrol movers
(:mod:`purevfh.sim.world`) drawn with ``scenario.seed``::

    [layouts.crossing]
    bounds = [-3, -3, 17, 15]
    generate = { kind = "movers", crossers = 2, head_on = 1, overtaking = 0,
                 speed_mps = [0.2, 0.8], radius_m = 0.3, meet_at_m = [3, 12],
                 robot_speed_mps = 0.5, time_offset_s = [-1, 1], span_m = 3.0 }

Each mover meets the path at arc length ``s`` (drawn in ``meet_at_m``) at the time ``t = s /
robot_speed_mps + offset`` (``offset`` drawn in ``time_offset_s``): the time a robot driving
the path at its nominal speed gets there, shifted. With ``P`` the path point at ``s`` and
``phi`` the path's direction there, a mover patrols the segment of half length ``span_m``
centred on ``P`` along its direction of motion ``u``: a *crosser* moves across the path (``u =
phi +- pi / 2``, the side drawn), a *head-on* mover against the path's direction (``u = phi +
pi``), an *overtaking* one along it (``u = phi``; the robot overtakes it when it is slower, it
overtakes the robot when faster). The patrol runs from ``a = P - span u`` to ``b = P + span u``
with its phase chosen so that it passes ``P`` at time ``t``, going from a to b
(:func:`patrol_through`). Speeds and radii are drawn in ``speed_mps`` and ``radius_m``.

Draws: one stream of ``scenario.seed`` (salt :data:`SALT`); per mover, in the order crossers,
head-on, overtaking, five uniforms: ``s``, speed, radius, offset, side (crossers: left to right
below 0.5). A mover that at t = 0 would be within ``clearance_m`` plus its radius of the path's
start is drawn again (five new uniforms, at most :data:`MAX_TRIES` times; then the last draw is
kept), so no run starts in a collision.

The layout's movers are kept and the generated ones appended; the resolved layout (and so the
run id) holds the concrete movers. DynaBARN (BARN Challenge worlds 300-359) is the published
dynamic benchmark; its motions are compiled into Gazebo plugins, so this generator does not
reproduce them: it draws the situations the issue names (crossing, head-on, overtaking) at a
chosen place and time of the route.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from purevfh.model.errors import ConfigError
from purevfh.model.params import is_number

from . import schema
from .ranges import span

#: The stream salt of the generator's draws (generators.py uses 1-3).
SALT = 4
#: Redraws of a mover that would start near the path's start.
MAX_TRIES = 100
#: The keys of a ``kind = "movers"`` table, with their defaults (purevfh.worlds.schema).
DEFAULTS: dict[str, Any] = schema.generator_defaults("movers")
#: The kinds of generated movers in draw order, with the turn of their direction from the
#: path's [rad] (crossers: +- pi / 2 by the side draw).
KINDS = (("crossers", math.pi / 2), ("head_on", math.pi), ("overtaking", 0.0))


def check_movers(gen: dict[str, Any], where: str) -> None:
    """A ``kind = "movers"`` table: its keys and every value within its limits in
    :data:`purevfh.worlds.schema.GENERATORS` (ConfigError naming the key)."""
    for k in gen:
        if k not in DEFAULTS:
            raise ConfigError(f"{where}: unknown key {k} (known: {', '.join(sorted(DEFAULTS))})")
    for key in schema.GENERATORS["movers"]:
        v = gen.get(key.name, key.default)
        if key.type == "int":
            ok = (isinstance(v, int) and not isinstance(v, bool) and key.low <= v <= key.high)
        else:
            spans = key.type.startswith("number or")
            ok = is_number(v) or (spans and isinstance(v, list) and len(v) == 2
                                  and all(is_number(x) for x in v))
            if ok:
                lo, hi = span(v)
                ok = lo <= hi and hi <= key.high and (lo > key.low if key.low_open
                                                      else lo >= key.low)
        if not ok:
            raise ConfigError(f"{where}.{key.name}: expected {key.type} {key.range}"
                              f"{' ' + key.unit if key.unit else ''}, got {v!r}")


def path_pose(waypoints: list[list[float]], at_m: float) -> tuple[float, float, float]:
    """``(x, y, phi)``: the polyline's point at arc length ``at_m`` (clamped to its length) and
    its segment's direction [rad] (zero-length segments skipped). polyline.path_point's
    arithmetic with math.atan2 for the direction (its last bit differs from np.arctan2's on
    some inputs, and the movers already drawn depend on it)."""
    w = np.asarray(waypoints, dtype=np.float64).reshape(-1, 2)
    seg = np.diff(w, axis=0)
    ln = np.hypot(seg[:, 0], seg[:, 1])
    keep = ln > 0.0
    seg, ln, start = seg[keep], ln[keep], w[:-1][keep]
    cum = np.concatenate([[0.0], np.cumsum(ln)])
    s = min(max(float(at_m), 0.0), float(cum[-1]))
    i = int(min(max(np.searchsorted(cum, s, side="left") - 1, 0), len(ln) - 1))
    x, y = start[i] + (s - cum[i]) / ln[i] * seg[i]
    return float(x), float(y), float(math.atan2(seg[i, 1], seg[i, 0]))


def patrol_through(px: float, py: float, u_rad: float, speed_mps: float, radius_m: float,
                   span_m: float, t_s: float) -> dict[str, Any]:
    """The patrol mover from ``a = P - span u`` to ``b = P + span u`` that passes ``P = (px,
    py)`` at time ``t_s`` going from a to b: its arc coordinate ``phase L + speed t`` (period
    ``2 L``, ``L = 2 span``, purevfh.sim.world.mover_circles) equals ``L / 2`` at ``t_s``, so
    ``phase = ((L / 2 - speed t_s) mod 2 L) / L``."""
    ux, uy = math.cos(u_rad), math.sin(u_rad)
    length = 2.0 * span_m
    phase = ((0.5 * length - speed_mps * t_s) % (2.0 * length)) / length
    return {"kind": "patrol", "radius": round(radius_m, 6),
            "a": [round(px - span_m * ux, 6), round(py - span_m * uy, 6)],
            "b": [round(px + span_m * ux, 6), round(py + span_m * uy, 6)],
            "speed_mps": round(speed_mps, 6), "phase": round(phase, 9)}


def start_position(m: dict[str, Any]) -> tuple[float, float]:
    """Where a patrol mover of :func:`patrol_through` is at t = 0."""
    (ax, ay), (bx, by) = m["a"], m["b"]
    w = (m["phase"] % 2.0)
    f = w if w <= 1.0 else 2.0 - w
    return ax + f * (bx - ax), ay + f * (by - ay)


def generate_movers(gen: dict[str, Any], waypoints: list[list[float]], seed: int
                    ) -> list[dict[str, Any]]:
    """The seeded movers of one run (module docstring)."""
    g = {**DEFAULTS, **gen}
    rng = np.random.default_rng([int(seed), SALT])
    ranges = [span(g[k]) for k in ("meet_at_m", "speed_mps", "radius_m", "time_offset_s")]
    v_robot, half = float(g["robot_speed_mps"]), float(g["span_m"])
    sx, sy = (float(c) for c in waypoints[0])
    out = []
    for kind, turn in KINDS:
        for _ in range(int(g[kind])):
            for _ in range(MAX_TRIES):
                u = rng.random(5)
                at, speed, radius, offset = (lo + (hi - lo) * q
                                             for (lo, hi), q in zip(ranges, u[:4], strict=True))
                px, py, phi = path_pose(waypoints, at)
                side = -1.0 if (kind == "crossers" and u[4] < 0.5) else 1.0
                m = patrol_through(px, py, phi + side * turn, speed, radius, half,
                                   at / v_robot + offset)
                x0, y0 = start_position(m)
                if math.hypot(x0 - sx, y0 - sy) >= float(g["clearance_m"]) + radius:
                    break
            out.append(m)
    return out


def generated_count(gen: dict[str, Any]) -> int:
    """Movers a ``kind = "movers"`` table generates."""
    g = {**DEFAULTS, **gen}
    return sum(int(g[kind]) for kind, _ in KINDS)
