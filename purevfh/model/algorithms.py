"""Algorithms chosen by name: the registry of variants for each choice parameter.

A *choice parameter* is a string parameter of the schema (:data:`purevfh.model.params.PARAMS`) whose
value names the algorithm of one stage: ``vfh.variant`` (obstacle avoidance),
``pure_pursuit.variant`` (path following), ``navigator.law`` (how the two become a command)
and ``navigator.recovery`` (what happens when VFH finds no way or progress stops).
Each is a lane parameter like any number, so it can be swept
(``"navigator.law" = ["blend", "pure_pursuit_only"]``).

The registry gives every variant a small integer *code*. The config refuses a name that is not
registered (one line with the closest valid name, :func:`purevfh.model.params.coerce`); a batch
carries each lane's code (:func:`purevfh.engine.batching.make_batch`); each stage with a choice
dispatches on it per lane in one module per engine (the reference's table of variants,
``purevfh.sim.variants.StageTable``, runs each variant on the lanes that use it; the kernel's
dispatch function branches on the code, via the constants of ``purevfh.kernels.layout.V``), so
one cached kernel serves every variant and lanes of different variants share a batch
(docs/architecture.md, "A new variant"). Codes are stable: a new variant takes the next free
code, an old code is never reused. Pure Python (the config imports it).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Variant:
    """One registered algorithm: its name (the config value), code and what it does."""

    name: str
    code: int
    doc: str


#: Choice parameter -> its variants; the first is the default (model version 3's; a choice
#: added after model version 2 has the one every earlier run had as its first).
REGISTRY: dict[str, tuple[Variant, ...]] = {
    "vfh.variant": (
        Variant("report", 0, "the lab report's VFH (section 6.2, as fixed in purevfh.sim.avoid."
                "vfh): certainty grid, polar histogram, moving-average smoothing, valley "
                "selection with the previous-direction hysteresis"),
        Variant("vfh_plus", 1, "VFH+ as MATLAB's controllerVFH implements Ulrich & Borenstein "
                "1998 (purevfh.sim.avoid.vfh_plus): enlarged obstacles, binary histogram with "
                "hysteresis, turning-circle mask, cost over candidate directions"),
    ),
    "vfh.prediction": (
        Variant("none", 0, "the report's VFH: the histogram of the sensed scan only"),
        Variant("swept", 1, "movers tracked from the scans (purevfh.sim.track: range-jump "
                "clusters, gated nearest-neighbour association, alpha-beta filter) enter the "
                "scan VFH reads as discs swept along their velocity over vfh.predict_horizon_s"),
        Variant("swept_oracle", 2, "the same swept discs from the simulator's true mover "
                "positions, velocities and radii: the upper bound of the tracker"),
        Variant("vo", 3, "tracked movers as a velocity obstacle truncated at vfh.predict_horizon_s "
                "(Fiorini & Shiller 1998): each beam reads the distance the robot would drive at "
                "pure_pursuit.speed_mps along it before meeting a mover (time to collision x "
                "speed)"),
        Variant("vo_oracle", 4, "the same velocity obstacle from the true movers: the upper "
                "bound of vo"),
    ),
    "pure_pursuit.variant": (
        Variant("report", 0, "the report's Pure Pursuit: the lookahead point lookahead_m ahead of "
                "the forward-only path projection, curvature 2 sin(alpha) / L, cruise speed "
                "scaled down over the last lookahead"),
        Variant("matlab", 1, "MATLAB controllerPurePursuit: closest point searched forward from "
                "the last segment, lookahead point lookahead_m along the path, omega = 2 "
                "sin(alpha) / L_d saturated at pure_pursuit_matlab.max_omega_radps, independent "
                "of v; constant speed_mps"),
        Variant("regulated", 2, "Nav2 Regulated Pure Pursuit (navigation2 a3a97043, Nav2's "
                "defaults): fixed or velocity-scaled lookahead, speed regulated by curvature, "
                "obstacle proximity and the approach to the goal, rotate to heading, optional "
                "dynamic window and reversing, zero twist when the command's projection "
                "collides (regulated.*)"),
    ),
    "navigator.law": (
        Variant("vfh_pursuit", 2, "Pure Pursuit toward VFH's direction: omega = turn gain x "
                "sin(steer) (exactly Pure Pursuit while VFH steers at the target), speed scaled "
                "by cos(steer - target) (turn first, then go)"),
        Variant("blend", 0, "Pure Pursuit's v kappa plus steer_gain_radps (sin(steer) - "
                "sin(target)): exactly Pure Pursuit while VFH steers at the target; recovery "
                "(turn in place) while VFH finds no valley"),
        Variant("pure_pursuit_only", 1, "Pure Pursuit alone, VFH's output unused (no "
                "avoidance, no speed reduction, no recovery): v = cruise speed floored at "
                "min_speed_mps, omega = v kappa"),
    ),
    "navigator.recovery": (
        Variant("boundary", 1, "Bug-style boundary following: on no valley or no progress for "
                "trap_time_s, follow the obstacle boundary toward the target's side until the "
                "path progress passed the entry's and the target direction is clear"),
        Variant("rotate", 0, "stop and turn in place toward the target while VFH finds no "
                "valley (model versions 1-2)"),
    ),
}


def names(key: str) -> tuple[str, ...]:
    """The variant names of a choice parameter, default first."""
    return tuple(v.name for v in REGISTRY[key])


def code(key: str, name: str) -> int:
    """The code of a registered variant (KeyError when it is not registered)."""
    for v in REGISTRY[key]:
        if v.name == name:
            return v.code
    raise KeyError(f"{key}: no variant {name!r}")


def codes(key: str) -> dict[str, int]:
    """Variant name -> code of a choice parameter."""
    return {v.name: v.code for v in REGISTRY[key]}


def describe(key: str) -> str:
    """The variants of a choice parameter in words (``purevfh params``)."""
    return "; ".join(f"{v.name}: {v.doc}" for v in REGISTRY[key])


def _check_registry() -> None:
    for key, variants in REGISTRY.items():
        got = [v.code for v in variants]
        assert len(set(got)) == len(got), f"{key}: two variants share a code"
        assert all(v.name.isidentifier() for v in variants), f"{key}: names must be identifiers"


_check_registry()
