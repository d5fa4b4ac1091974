"""The parameter schema: every parameter once, with its type, default, unit, range and scope.

Every parameter has one dotted name everywhere (``pure_pursuit.lookahead_m`` in TOML, in
``--set``, in the lane arrays and as a Parquet column). :data:`PARAMS` is the one source of the
lane arrays and the batch grouping (``Param.scope``), the compiled kernels' parameter matrix
(:mod:`purevfh.kernels.layout`), config validation (:mod:`purevfh.study.config`), sweep axes and
``purevfh params``. String parameters that name an algorithm (``vfh.variant``,
``pure_pursuit.variant``, ``navigator.law``, ...) take the names registered in
:mod:`purevfh.model.algorithms`.

Bad values are refused when a config loads, never deep in a run: every numeric parameter has a
range with a finite upper bound (``Param.low``/``high``, stated in ``Param.rule``, with its
``unit``); :func:`coerce` checks one value and names the key, and for an unknown key
:func:`suggest_key` offers a close key of the same section.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from . import algorithms
from .budget import MAX_OBSTACLES
from .errors import ConfigError


@dataclass(frozen=True)
class Param:
    """One scalar parameter: type, default, meaning, unit and valid range.

    ``check``/``rule`` test a value and say the range in words (shown in errors and by
    ``purevfh params``); ``low``/``high`` are the range's ends (None = unbounded) and
    ``low_open``/``high_open`` whether an end is excluded. ``unit`` is the unit the key's name
    ends in ("-" = dimensionless, "" = not a number).

    ``scope`` says where the value lives in a simulation: ``"lane"`` - a per-lane value of a
    batch (a lane array of every engine and a column of the compiled kernels' parameter matrix,
    :data:`LANE_KEYS`); ``"batch"`` - equal within a batch, because it fixes array shapes, the
    time grid or the beam layout (:data:`BATCH_KEYS`, the grouping of
    :func:`purevfh.engine.batching.group_into_batches`); ``"run"`` - resolved before simulating (the
    run's path, layout and seed).

    ``choices`` (a string parameter that names an algorithm, :mod:`purevfh.model.algorithms`): the
    registered variant names, default first; the batch carries the variant's code.
    ``id_when_default=False``: the key enters a run's id only when set to another value than its
    default, so runs stored before the key existed (whose behaviour is the default's) keep
    their ids (:func:`identity_params`)."""

    kind: type
    default: Any
    doc: str
    check: Callable[[Any], bool] | None = None
    rule: str = ""
    unit: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    scope: str = "lane"
    choices: tuple[str, ...] = ()
    id_when_default: bool = True


def is_number(v: Any) -> bool:
    """A finite int or float (not a bool)."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:  # an int beyond float range
        return False


def fmt_number(v: float) -> str:
    return str(v) if isinstance(v, int) else f"{v:g}"


def _in(low: float, high: float, unit: str, *, low_open: bool = False, high_open: bool = False,
        why: str = "") -> dict[str, Any]:
    """Param fields of the range low..high (an open end excludes its value); ``why`` says where
    an upper bound comes from."""
    def check(x) -> bool:
        return (x > low if low_open else x >= low) and (x < high if high_open else x <= high)

    rule = (f"must be {'>' if low_open else '>='} {fmt_number(low)} and "
            f"{'<' if high_open else '<='} {fmt_number(high)}" + (f" ({why})" if why else ""))
    return dict(check=check, rule=rule, unit=unit, low=low, high=high, low_open=low_open,
                high_open=high_open)


def _pos(high: float, unit: str, why: str = "") -> dict[str, Any]:
    return _in(0, high, unit, low_open=True, why=why)


def _nonneg(high: float, unit: str, why: str = "") -> dict[str, Any]:
    return _in(0, high, unit, why=why)


#: Longest time, in seconds, any time-like parameter may be: one day, far beyond a navigation
#: run (steps per run are bounded separately by budget.MAX_STEPS_PER_RUN).
MAX_TIME_S = 86_400.0


#: Largest length [m] of a robot dimension, range, lookahead or tolerance: a kilometre covers any
#: planar lidar (~100-200 m) and any world this tool simulates.
MAX_LENGTH_M = 1_000.0


#: Fastest linear speed [m/s] of the robot and of moving obstacles (180 km/h, beyond any ground
#: robot; keeps v * dt and v^2 far from overflow).
MAX_SPEED_MPS = 50.0


#: Most beams and sectors: 0.1 deg spacing over 360 deg, finer than planar lidars.
MAX_BEAMS = 3_600


#: Largest histogram constant a and density scales: with <= MAX_BEAMS returns per cell the
#: magnitudes c^2 (a - b d) stay < 1.3e13, exact in float64 sums.
MAX_DENSITY = 1e12


#: Largest seed: lanes and Parquet columns hold seeds as int64 (the noise streams as uint64).
MAX_SEED = 2**63 - 1


def _choice(key: str, doc: str) -> Param:
    """A lane parameter naming one of the registered algorithms of ``key`` (default: the first,
    the one every run had before the key existed, so it stays out of run ids)."""
    names = algorithms.names(key)
    return Param(str, names[0], doc, rule=f"one of {', '.join(names)}", choices=names,
                 id_when_default=False)


#: The flat parameter schema. Units are in the names (and in ``unit``); the doc says what each
#: one does.
PARAMS: dict[str, Param] = {
    # simulation
    "sim.dt_s": Param(float, 0.05, "control and integration step (<= sim.max_time_s) [s]",
                      scope="batch",
                      **_in(1e-4, 1.0, "s", why="0.1 ms, 10x a fast control loop")),
    "sim.max_time_s": Param(float, 60.0, "timeout: a lane still driving then ends as timeout [s]",
                            **_pos(MAX_TIME_S, "s", "one day")),
    # robot
    "robot.radius_m": Param(float, 0.2, "circular footprint radius for collisions [m]",
                            **_pos(10.0, "m")),
    "robot.track_width_m": Param(float, 0.3, "distance between the wheels [m]", **_pos(10.0, "m")),
    "robot.wheel_radius_m": Param(float, 0.05, "wheel radius [m]", **_pos(5.0, "m")),
    "robot.max_wheel_speed_radps": Param(float, 20.0, "max wheel angular speed [rad/s]",
                                         **_pos(1_000.0, "rad/s", "~9,500 rpm")),
    "robot.max_accel_mps2": Param(float, 1.0, "linear acceleration limit [m/s^2]",
                                  **_pos(100.0, "m/s^2", "~10 g")),
    "robot.max_angular_accel_radps2": Param(float, 4.0, "angular acceleration limit [rad/s^2]",
                                            **_pos(1_000.0, "rad/s^2")),
    "robot.max_omega_radps": Param(float, 2.0, "angular velocity limit [rad/s]",
                                   **_pos(100.0, "rad/s")),
    # range sensor
    "sensor.beams": Param(int, 180, "number of beams", scope="batch",
                          **_in(4, MAX_BEAMS, "beams", why="0.1 deg spacing")),
    "sensor.fov_deg": Param(float, 360.0, "field of view, centred on the heading [deg]",
                            scope="batch",
                            **_pos(360.0, "deg")),
    "sensor.range_max_m": Param(float, 6.0, "maximum range [m]", **_pos(MAX_LENGTH_M, "m")),
    "sensor.offset_x_m": Param(float, 0.0, "mounting offset of the sensor ahead of the robot's "
                               "centre, robot frame [m]", id_when_default=False,
                               **_in(-10.0, 10.0, "m", why="on the robot")),
    "sensor.offset_y_m": Param(float, 0.0, "mounting offset of the sensor to the left of the "
                               "robot's centre, robot frame [m]", id_when_default=False,
                               **_in(-10.0, 10.0, "m", why="on the robot")),
    "sensor.noise_std_m": Param(float, 0.0, "Gaussian range noise std on returns [m]",
                                **_nonneg(100.0, "m")),
    "sensor.dropout_prob": Param(float, 0.0, "probability a beam returns nothing",
                                 **_in(0, 1, "-", high_open=True)),
    # localization and odometry error (purevfh.sim.localization, docs/localization.md): the
    # pose the controller sees. Out of run ids at their defaults (no error: the true pose).
    "localization.pose_noise_xy_m": Param(float, 0.0, "std of the white Gaussian noise on the "
                                          "estimated x and on y, per step [m]",
                                          **_nonneg(10.0, "m"), id_when_default=False),
    "localization.pose_noise_heading_rad": Param(float, 0.0, "std of the white Gaussian noise "
                                                 "on the estimated heading, per step [rad]",
                                                 **_nonneg(3.141592653589793, "rad"),
                                                 id_when_default=False),
    "localization.odom_scale_v": Param(float, 1.0, "odometry's measured v over the applied v "
                                       "(1: exact)", **_in(0.1, 10.0, "-"),
                                       id_when_default=False),
    "localization.odom_scale_omega": Param(float, 1.0, "odometry's measured omega over the "
                                           "applied omega (1: exact)", **_in(0.1, 10.0, "-"),
                                           id_when_default=False),
    "localization.odom_bias_v_mps": Param(float, 0.0, "bias added to the odometry's v [m/s]",
                                          **_in(-1.0, 1.0, "m/s"), id_when_default=False),
    "localization.odom_bias_omega_radps": Param(float, 0.0, "bias added to the odometry's omega "
                                                "[rad/s]", **_in(-1.0, 1.0, "rad/s"),
                                                id_when_default=False),
    # pure pursuit
    "pure_pursuit.lookahead_m": Param(float, 1.0, "lookahead distance L_d [m]",
                                      **_pos(MAX_LENGTH_M, "m")),
    "pure_pursuit.speed_mps": Param(float, 0.5, "cruise linear velocity [m/s]",
                                    **_pos(MAX_SPEED_MPS, "m/s", "180 km/h")),
    "pure_pursuit.goal_radius_m": Param(float, 0.25, "stop within this distance of the goal [m]",
                                        **_pos(MAX_LENGTH_M, "m")),
    "pure_pursuit.min_speed_mps": Param(float, 0.05, "speed floor of the slow-down near the goal "
                                        "[m/s]", **_pos(MAX_SPEED_MPS, "m/s", "180 km/h")),
    "pure_pursuit.search_window_m": Param(float, 1.5, "forward arc-length window of the path "
                                          "projection [m]", **_pos(MAX_LENGTH_M, "m")),
    "pure_pursuit.variant": _choice("pure_pursuit.variant", "path-following algorithm "
                                    "(purevfh.model.algorithms)"),
    # Pure Pursuit variant "matlab" (pure_pursuit.variant; purevfh.sim.follow.matlab_pure_pursuit)
    "pure_pursuit_matlab.max_omega_radps": Param(
        float, 1.0, "MaxAngularVelocity: saturation of the matlab variant's omega [rad/s]",
        **_pos(100.0, "rad/s"), id_when_default=False),
    # Pure Pursuit variant "regulated": Nav2's Regulated Pure Pursuit with Nav2's parameter names
    # and defaults (nav2_regulated_pure_pursuit_controller/src/parameter_handler.cpp at
    # ros-navigation/navigation2 a3a97043; docs/regulated_pure_pursuit.md). Its max_linear_vel
    # is pure_pursuit.speed_mps (0.5, Nav2's default too).
    "regulated.use_velocity_scaled_lookahead_dist": Param(
        bool, False, "lookahead = |v| lookahead_time clamped to [min_lookahead_dist, "
        "max_lookahead_dist] (false: lookahead_dist)", id_when_default=False),
    "regulated.lookahead_dist": Param(float, 0.6, "fixed lookahead distance [m]",
                                      **_pos(MAX_LENGTH_M, "m"), id_when_default=False),
    "regulated.min_lookahead_dist": Param(float, 0.3, "shortest velocity-scaled lookahead "
                                          "(<= max_lookahead_dist) [m]",
                                          **_pos(MAX_LENGTH_M, "m"), id_when_default=False),
    "regulated.max_lookahead_dist": Param(float, 0.9, "longest velocity-scaled lookahead [m]",
                                          **_pos(MAX_LENGTH_M, "m"), id_when_default=False),
    "regulated.lookahead_time": Param(float, 1.5, "time of the velocity-scaled lookahead [s]",
                                      **_nonneg(MAX_TIME_S, "s", "one day"),
                                      id_when_default=False),
    "regulated.use_fixed_curvature_lookahead": Param(
        bool, False, "the curvature of the speed regulation and the command from a point "
        "curvature_lookahead_dist ahead (not the carrot)", id_when_default=False),
    "regulated.curvature_lookahead_dist": Param(float, 0.6, "lookahead of the fixed curvature "
                                                "point [m]", **_pos(MAX_LENGTH_M, "m"),
                                                id_when_default=False),
    "regulated.interpolate_curvature_after_goal": Param(
        bool, False, "the fixed curvature point continues straight past the path's end (only "
        "with use_fixed_curvature_lookahead, as Nav2)", id_when_default=False),
    "regulated.allow_reversing": Param(
        bool, False, "drive backward (v < 0) while the carrot is behind the robot (needs "
        "use_rotate_to_heading = false, as Nav2)", id_when_default=False),
    "regulated.use_rotate_to_heading": Param(bool, True, "turn in place toward the pursued "
                                             "direction when it is more than "
                                             "rotate_to_heading_min_angle off",
                                             id_when_default=False),
    "regulated.rotate_to_heading_min_angle": Param(
        float, 0.785, "direction off the heading beyond which the robot turns in place [rad]",
        **_in(0, 3.141592653589793, "rad"), id_when_default=False),
    "regulated.rotate_to_heading_angular_vel": Param(float, 1.8, "turn rate in place [rad/s]",
                                                     **_pos(100.0, "rad/s"),
                                                     id_when_default=False),
    "regulated.max_angular_accel": Param(
        float, 3.2, "angular acceleration of the turn in place (rate within +-accel dt of the "
        "current one, at most sqrt(2 accel |angle|)) and of the dynamic window [rad/s^2]",
        **_pos(1000.0, "rad/s^2"), id_when_default=False),
    "regulated.use_regulated_linear_velocity_scaling": Param(
        bool, True, "curvature regulation: v r / regulated_linear_scaling_min_radius below "
        "that turning radius", id_when_default=False),
    "regulated.regulated_linear_scaling_min_radius": Param(
        float, 0.9, "turning radius below which the curvature regulation slows [m]",
        **_nonneg(MAX_LENGTH_M, "m"), id_when_default=False),
    "regulated.regulated_linear_scaling_min_speed": Param(
        float, 0.25, "floor of the curvature and cost regulations [m/s]",
        **_nonneg(MAX_SPEED_MPS, "m/s", "180 km/h"), id_when_default=False),
    "regulated.use_cost_regulated_linear_velocity_scaling": Param(
        bool, True, "proximity regulation: v cost_scaling_gain d / cost_scaling_dist for an "
        "obstacle at d < cost_scaling_dist from the robot's centre (Nav2 recovers d from the "
        "inflation cost; here the world's distance)", id_when_default=False),
    "regulated.cost_scaling_dist": Param(float, 0.6, "obstacle distance from the robot's "
                                         "centre below which the proximity regulation slows "
                                         "[m]", **_nonneg(MAX_LENGTH_M, "m"),
                                         id_when_default=False),
    "regulated.cost_scaling_gain": Param(float, 1.0, "gain of the proximity regulation (>= 0; "
                                         "above 1 it speeds up up to pure_pursuit.speed_mps)",
                                         **_nonneg(1e6, "-"), id_when_default=False),
    "regulated.approach_velocity_scaling_dist": Param(
        float, 0.6, "remaining path length below which v scales by the straight-line distance "
        "to the path's end / this [m]", **_nonneg(MAX_LENGTH_M, "m"), id_when_default=False),
    "regulated.min_approach_linear_velocity": Param(
        float, 0.05, "floor of the approach slow-down [m/s]",
        **_nonneg(MAX_SPEED_MPS, "m/s", "180 km/h"), id_when_default=False),
    "regulated.use_collision_detection": Param(bool, True, "stop (zero twist) when the "
                                               "command's projection collides",
                                               id_when_default=False),
    "regulated.max_allowed_time_to_collision_up_to_carrot": Param(
        float, 1.0, "horizon of the collision check's projection, at most up to the carrot [s]",
        **_nonneg(100.0, "s", "a few lookaheads"), id_when_default=False),
    "regulated.min_distance_to_obstacle": Param(
        float, -1.0, "> 0: the check projects at least this far (time >= it / max(|v|, "
        "min_approach_linear_velocity)); with velocity-scaled lookahead also past the carrot "
        "up to max_lookahead_dist; <= 0: off [m]", **_in(-MAX_LENGTH_M, MAX_LENGTH_M, "m"),
        id_when_default=False),
    "regulated.allow_obstacle_checking_beyond_goal": Param(
        bool, False, "min_distance_to_obstacle also beyond the path's end", id_when_default=False),
    "regulated.costmap_resolution": Param(
        float, 0.05, "step of the collision check's projection, |v| dt (Nav2: the costmap's "
        "resolution, not an RPP parameter) [m]", **_in(1e-3, MAX_LENGTH_M, "m", why="1 mm"),
        id_when_default=False),
    "regulated.use_dynamic_window": Param(bool, False, "Dynamic Window Pure Pursuit: the "
                                          "(v, omega) nearest the curvature line within the "
                                          "accel/decel window around the last command",
                                          id_when_default=False),
    "regulated.min_linear_vel": Param(float, -0.5, "lowest v of the dynamic window [m/s]",
                                      **_in(-MAX_SPEED_MPS, 0, "m/s"), id_when_default=False),
    "regulated.max_angular_vel": Param(float, 2.5, "highest omega of the dynamic window [rad/s]",
                                       **_nonneg(100.0, "rad/s"), id_when_default=False),
    "regulated.min_angular_vel": Param(float, -2.5, "lowest omega of the dynamic window "
                                       "[rad/s]", **_in(-100.0, 0, "rad/s"),
                                       id_when_default=False),
    "regulated.max_linear_accel": Param(float, 2.5, "linear acceleration of the dynamic window "
                                        "[m/s^2]", **_nonneg(1000.0, "m/s^2"),
                                        id_when_default=False),
    "regulated.max_linear_decel": Param(float, -2.5, "linear deceleration of the dynamic window "
                                        "(negative) [m/s^2]", **_in(-1000.0, 0, "m/s^2"),
                                        id_when_default=False),
    "regulated.max_angular_decel": Param(float, -3.2, "angular deceleration of the dynamic "
                                         "window (negative) [rad/s^2]",
                                         **_in(-1000.0, 0, "rad/s^2"), id_when_default=False),
    # VFH
    "vfh.a": Param(float, 6.0, "histogram constant a (b = a / d_max)",
                   **_pos(1e6, "-", "keeps cell magnitudes finite")),
    "vfh.sectors": Param(int, 180, "number of polar sectors S", scope="batch",
                         **_in(8, MAX_BEAMS, "sectors", why="0.1 deg sectors")),
    "vfh.d_max_m": Param(float, 6.0, "active window radius d_max [m]", **_pos(MAX_LENGTH_M, "m")),
    "vfh.cell_size_m": Param(float, 0.1, "histogram grid cell size [m]",
                             **_in(1e-3, 10.0, "m", why="1 mm is finer than any lidar")),
    "vfh.valley_threshold": Param(float, 2.0, "smoothed density below which a sector is free",
                                  **_pos(MAX_DENSITY, "-")),
    "vfh.s_max": Param(int, 10, "wide-valley width s_max (<= vfh.sectors) [sectors]",
                       **_in(1, MAX_BEAMS, "sectors", why="the most sectors")),
    "vfh.smoothing_window": Param(int, 10, "moving-average half width w (2 w + 1 <= "
                                  "vfh.sectors) [sectors]",
                                  **_nonneg(MAX_BEAMS // 2, "sectors", "half the most sectors")),
    "vfh.prev_direction_weight": Param(float, 0.0, "hysteresis weight mu of the previous "
                                       "steering direction (0 = the report's rule; model "
                                       "versions 1-2 ran 0.5)",
                                       **_in(0, 1, "-", high_open=True)),
    "vfh.variant": _choice("vfh.variant",
                           "obstacle-avoidance algorithm (purevfh.model.algorithms)"),
    # predictive avoidance among movers (issue 27; purevfh.sim.track, docs/tracking.md)
    "vfh.prediction": _choice("vfh.prediction", "what VFH sees of moving obstacles: none (the "
                              "scan), swept / vo (tracked movers swept over the horizon / as a "
                              "velocity obstacle) or swept_oracle / vo_oracle (true movers)"),
    "vfh.predict_horizon_s": Param(float, 4.0, "horizon of vfh.prediction's swept discs and "
                                   "velocity obstacles [s]",
                                   **_nonneg(10.0, "s", "a few lookaheads"),
                                   id_when_default=False),
    "track.jump_m": Param(float, 0.5, "range jump between neighbouring beams that starts a new "
                          "cluster [m]", **_pos(MAX_LENGTH_M, "m"), id_when_default=False),
    "track.max_cluster_m": Param(float, 1.2, "clusters wider than this (first to last return) "
                                 "are not movers (walls, large obstacles) [m]",
                                 **_pos(MAX_LENGTH_M, "m"), id_when_default=False),
    "track.min_points": Param(int, 2, "returns a cluster needs to be a measurement",
                              **_in(1, MAX_BEAMS, "-"), id_when_default=False),
    "track.radius_m": Param(float, 0.3, "assumed mover radius: the centroid moves pi r / 4 "
                            "outward (the visible arc's mean depth) and the swept discs have it "
                            "[m]", **_nonneg(MAX_LENGTH_M, "m"), id_when_default=False),
    "track.gate_m": Param(float, 0.6, "association gate: a cluster farther than this from a "
                          "track's prediction is not its measurement [m]",
                          **_pos(MAX_LENGTH_M, "m"), id_when_default=False),
    "track.alpha": Param(float, 0.3, "alpha-beta filter position gain", **_in(0, 1, "-",
                         low_open=True), id_when_default=False),
    "track.beta": Param(float, 0.05, "alpha-beta filter velocity gain (Kalata: about alpha^2 / "
                        "(2 - alpha))", **_in(0, 2, "-", low_open=True, high_open=True),
                        id_when_default=False),
    "track.confirm_hits": Param(int, 5, "updates before a track is confirmed (predicted)",
                                **_in(1, 1_000_000, "-"), id_when_default=False),
    "track.max_misses": Param(int, 5, "steps without a measurement after which a track is "
                              "dropped", **_in(0, 1_000_000, "-"), id_when_default=False),
    "track.min_speed_mps": Param(float, 0.15, "tracks (and oracle movers) slower than this are "
                                 "not swept [m/s]", **_nonneg(MAX_SPEED_MPS, "m/s", "180 km/h"),
                                 id_when_default=False),
    # beam-density independence (issue 14; purevfh.sim.avoid.vfh.return_weight)
    "vfh.beam_spacing_weight": Param(bool, False, "each return counts beam spacing / "
                                     "(2 pi / 180) in the certainty grid instead of 1, so the "
                                     "histogram does not grow with the beam count (false = the "
                                     "report's count, tied to 180 beams over 360 deg)",
                                     id_when_default=False),
    # VFH+ (vfh.variant = "vfh_plus", purevfh.sim.avoid.vfh_plus with MATLAB controllerVFH's
    # semantics, docs/vfh_plus.md; its defaults; the robot radius is robot.radius_m, the sector
    # count vfh.sectors). Out of run ids at their defaults, so runs stored before them keep
    # their ids.
    "vfh_plus.distance_min_m": Param(float, 0.05, "VFH+: readings nearer than this are dropped "
                                     "[m]", id_when_default=False, **_nonneg(MAX_LENGTH_M, "m")),
    "vfh_plus.distance_max_m": Param(float, 2.0, "VFH+: readings farther than this are dropped; "
                                     "a reading weighs d_max - r [m]", id_when_default=False,
                                     **_pos(MAX_LENGTH_M, "m")),
    "vfh_plus.safety_distance_m": Param(float, 0.1, "VFH+: obstacles are enlarged by the robot "
                                        "radius plus this [m]", id_when_default=False,
                                        **_nonneg(MAX_LENGTH_M, "m")),
    "vfh_plus.min_turning_radius_m": Param(float, 0.1, "VFH+: radius of the turning circles of "
                                           "the masked histogram [m]", id_when_default=False,
                                           **_nonneg(MAX_LENGTH_M, "m")),
    "vfh_plus.target_weight": Param(float, 5.0, "VFH+: cost weight of the target direction",
                                    id_when_default=False, **_nonneg(1e6, "-")),
    "vfh_plus.current_weight": Param(float, 2.0, "VFH+: cost weight of the current heading",
                                     id_when_default=False, **_nonneg(1e6, "-")),
    "vfh_plus.previous_weight": Param(float, 2.0, "VFH+: cost weight of the previous direction",
                                      id_when_default=False, **_nonneg(1e6, "-")),
    "vfh_plus.threshold_low": Param(float, 3.0, "VFH+: a sector's density below this frees it "
                                    "(<= threshold_high)", id_when_default=False,
                                    **_nonneg(MAX_DENSITY, "-")),
    "vfh_plus.threshold_high": Param(float, 10.0, "VFH+: a sector's density above this blocks "
                                     "it; between the thresholds it keeps its state",
                                     id_when_default=False, **_nonneg(MAX_DENSITY, "-")),
    "vfh_plus.narrow_opening_rad": Param(float, 0.8, "VFH+: a free run narrower than this gives "
                                         "its bisector, a wider one its edges moved half this "
                                         "inward [rad]", id_when_default=False,
                                         **_pos(6.283185307179586, "rad", "a full turn")),
    # navigator
    "navigator.law": _choice("navigator.law", "how the target and steering directions become "
                             "(v, omega) (purevfh.model.algorithms)"),
    "navigator.steer_gain_radps": Param(float, 2.0, "gain k_s of the blend law's VFH correction "
                                        "[rad/s]", **_nonneg(100.0, "rad/s")),
    "navigator.follow_gain_radps": Param(float, 4.0, "gain k_f of vfh_pursuit's correction toward "
                                         "VFH's direction [rad/s]", **_nonneg(100.0, "rad/s")),
    "navigator.speed_reduction": Param(bool, False, "slow down with obstacle density ahead "
                                       "(Borenstein & Koren)"),
    "navigator.h_m": Param(float, 20.0, "density h_m at which the speed reduction stops the robot",
                           **_pos(MAX_DENSITY, "-")),
    "navigator.recovery_omega_radps": Param(float, 0.6, "turn rate in place while VFH finds no "
                                            "valley (toward the target; boundary following: "
                                            "toward its side) [rad/s]", **_pos(100.0, "rad/s")),
    "navigator.recovery_timeout_s": Param(float, 10.0, "continuous rotate-recovery longer than "
                                          "this ends the lane as stuck [s]",
                                          **_pos(MAX_TIME_S, "s", "one day")),
    "navigator.stall_timeout_s": Param(float, 20.0, "no progress along the path for this long "
                                       "ends the lane as stuck [s]",
                                       **_pos(MAX_TIME_S, "s", "one day")),
    "navigator.stall_distance_m": Param(float, 0.2, "progress that counts as progress [m]",
                                        **_pos(MAX_LENGTH_M, "m")),
    "navigator.recovery": _choice("navigator.recovery", "what the robot does when VFH finds no "
                                  "valley or progress stops (purevfh.sim.navigate.recovery)"),
    "navigator.trap_time_s": Param(float, 8.0, "no progress for this long starts boundary "
                                   "following [s]", **_pos(MAX_TIME_S, "s", "one day")),
    "navigator.follow_distance_m": Param(float, 0.6, "distance boundary following keeps from "
                                         "the obstacle [m]", **_pos(MAX_LENGTH_M, "m")),
    "navigator.follow_range_m": Param(float, 2.0, "returns within this range are the boundary "
                                      "to follow [m]", **_pos(MAX_LENGTH_M, "m")),
    "navigator.follow_timeout_s": Param(float, 60.0, "boundary following longer than this ends "
                                        "the lane as stuck [s]",
                                        **_pos(MAX_TIME_S, "s", "one day")),
    # layout generation / perturbation (see purevfh.worlds.generators)
    "layout.count": Param(int, -1, "number of generated obstacles (-1 = the layout's own)",
                          scope="run",
                          **_in(-1, MAX_OBSTACLES, "obstacles", why="the most per layout")),
    "layout.jitter_m": Param(float, 0.0, "seeded random offset of every static obstacle [m]",
                             scope="run", **_nonneg(MAX_LENGTH_M, "m")),
    "layout.width_m": Param(float, -1.0, "inner width of a corridor generator's passage "
                            "(purevfh.worlds.corridors; <= 0: the layout's own width_m) [m]",
                            scope="run", id_when_default=False,
                            **_in(-1.0, MAX_LENGTH_M, "m")),
    # scenario
    "scenario.name": Param(str, "", "label of the run", scope="run"),
    # (a trailing [...] in a doc is read as the unit: these name the tables in the text)
    "scenario.path": Param(str, "", "the path to follow: a name of the config's [paths] table",
                           scope="run"),
    "scenario.layout": Param(str, "", "the obstacles: a name of the config's [layouts] table",
                             scope="run"),
    "scenario.seed": Param(int, 0, "seed of sensor noise and layout perturbation", scope="run",
                           **_nonneg(MAX_SEED, "-", "int64")),
    # BARN benchmark (purevfh.worlds.barn): a world index replaces scenario.path and .layout
    "scenario.barn_world": Param(int, -1, "BARN world whose grid and A* path the run uses "
                                 "instead of scenario.path/layout (-1 = none)",
                                 scope="run", id_when_default=False,
                                 **_in(-1, 299, "-", why="the benchmark's 300 worlds")),
    "scenario.barn_mode": Param(str, "path", "BARN reference: path (the A* path) or goal (the "
                                "straight line start -> goal)", scope="run",
                                id_when_default=False),
    # the challenge's course and rules (purevfh.worlds.barn_course; the names are its RULES and
    # GEOMETRIES, which tests/test_barn_course.py checks against these)
    "scenario.barn_geometry": Param(str, "course", "BARN world geometry: course (the "
                                    "challenge's start, goal and pen, run.py) or field (start and "
                                    "goal on the A* path's end cells)", scope="run",
                                    id_when_default=False),
    "scenario.barn_rules": Param(str, "v2024", "BARN Challenge run.py version: v2024 (start x = "
                                 "-2.25, t clipped from 2 t_opt) or v2022 (x = -2, from 4 t_opt)",
                                 scope="run", id_when_default=False),
}


#: Numeric parameters the model never reads: not packed into a batch's lane arrays.
NOT_PACKED = ("scenario.barn_world",)


SECTIONS = sorted({k.split(".")[0] for k in PARAMS})


#: Parameters equal within a batch (array shapes, time grid, beam layout), in schema order.
BATCH_KEYS = tuple(k for k, p in PARAMS.items() if p.scope == "batch")


#: Per-lane parameters, in schema order: the lane arrays of a batch that the engines read and,
#: in this order, the columns of the compiled kernels' parameter matrix (purevfh.kernels.layout).
LANE_KEYS = tuple(k for k, p in PARAMS.items() if p.scope == "lane")


#: Keys left out of a run's id while at their default (``Param.id_when_default``) -> default.
ID_OPTIONAL = {k: p.default for k, p in PARAMS.items() if not p.id_when_default}


def identity_params(params: dict[str, Any]) -> dict[str, Any]:
    """The parameters as they enter a run's id (purevfh.model.spec.run_id_of): every key except the
    :data:`ID_OPTIONAL` ones at their default."""
    return {k: v for k, v in params.items() if not (k in ID_OPTIONAL and v == ID_OPTIONAL[k])}


#: Similarity (difflib ratio, 0..1) a name needs to be offered as "did you mean": 0.6 (difflib's
#: own default) accepts one or two typos in a word and rejects unrelated names of similar length.
SUGGEST_CUTOFF = 0.6


def closest(name: str, options) -> str:
    """' (did you mean X?)' for the option most similar to name, or '' when none is close."""
    match = difflib.get_close_matches(name, [str(o) for o in options], n=1,
                                      cutoff=SUGGEST_CUTOFF)
    return f" (did you mean {match[0]}?)" if match else ""


def closest_or_known(name: str, options) -> str:
    """The closest option as ' (did you mean X?)', else ' (known: a, b, ...)'."""
    return closest(name, options) or f" (known: {', '.join(sorted(map(str, options)))})"


def suggest_key(key: str, keys=None) -> str:
    """The hint for an unknown dotted parameter ``key``, section-aware: a close key of the same
    section, else of a close section, else the keys with the same name in other sections, else
    the section's keys (known section) or the list of sections."""
    keys = list(PARAMS if keys is None else keys)
    sections = sorted({k.split(".")[0] for k in keys if "." in k})
    section, dot, name = key.rpartition(".")
    if not dot:
        section, name = "", key
    by_section: dict[str, list[str]] = {}
    for k in keys:
        s, _, n = k.rpartition(".")
        by_section.setdefault(s, []).append(n)
    near = ([section] if section in by_section
            else difflib.get_close_matches(section, sections, n=1, cutoff=SUGGEST_CUTOFF))
    for s in near:
        match = difflib.get_close_matches(name, by_section[s], n=1, cutoff=SUGGEST_CUTOFF)
        if match:
            return f" (did you mean {s}.{match[0]}?)"
    same = [f"{s}.{name}" for s in sections if name in by_section.get(s, [])]
    if same:
        return f" (did you mean {' or '.join(same)}?)"
    if section in by_section:
        return f" ({section} has: {', '.join(by_section[section])})"
    return f" (sections: {', '.join(sections)})"


def coerce(key: str, value: Any, where: str = "") -> Any:
    """Check a value against PARAMS[key]; returns it converted (int -> float where needed)."""
    if key not in PARAMS:
        raise ConfigError(f"{where}unknown key {key}{suggest_key(key)}")
    p = PARAMS[key]
    if p.kind is float:
        ok = is_number(value)
        value = float(value) if ok else value
    elif p.kind is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    else:
        ok = isinstance(value, p.kind)
    if not ok:
        what = "a finite float" if p.kind is float else p.kind.__name__
        raise ConfigError(f"{where}{key}: expected {what}, got {value!r}")
    if p.check is not None and not p.check(value):
        raise ConfigError(f"{where}{key}: {p.rule} (got {value!r})")
    if p.choices and value not in p.choices:
        raise ConfigError(f"{where}{key}: unknown variant {value!r}"
                          f"{closest_or_known(value, p.choices)}")
    return value


def flatten(doc: dict[str, Any], where: str = "") -> dict[str, Any]:
    """Parameter sections of a TOML document as {dotted key: value}, validated."""
    out: dict[str, Any] = {}
    for section in SECTIONS:
        table = doc.get(section, {})
        if not isinstance(table, dict):
            raise ConfigError(f"{where}{section}: expected a table")
        for k, v in table.items():
            out[f"{section}.{k}"] = coerce(f"{section}.{k}", v, where)
    return out


def parse_value(text: str) -> Any:
    """A --set value as TOML (numbers, booleans, arrays, quoted strings); bare words are strings."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def check_variant_params(params: dict[str, Any], where: str = "") -> None:
    """Cross-key limits of the path-follower variants' parameters (one line naming the key and
    the closest valid value): regulated.min_lookahead_dist <= regulated.max_lookahead_dist;
    regulated.allow_reversing only with regulated.use_rotate_to_heading false."""
    lo, hi = params.get("regulated.min_lookahead_dist"), params.get("regulated.max_lookahead_dist")
    if lo is not None and hi is not None and lo > hi:
        raise ConfigError(f"{where}regulated.min_lookahead_dist: must be <= regulated."
                          f"max_lookahead_dist = {fmt_number(hi)} (got {fmt_number(lo)}; closest "
                          f"valid value {fmt_number(hi)})")
    if params.get("regulated.allow_reversing") and params.get("regulated.use_rotate_to_heading",
                                                               True):
        raise ConfigError(f"{where}regulated.allow_reversing: cannot be true while regulated."
                          f"use_rotate_to_heading is true (Nav2 refuses both; set "
                          f"use_rotate_to_heading = false)")


def check_vfh_plus_params(params: dict[str, Any], where: str) -> None:
    """VFH+'s ordered pairs: threshold_low <= threshold_high, distance_min_m < distance_max_m."""
    lo, hi = params["vfh_plus.threshold_low"], params["vfh_plus.threshold_high"]
    if lo > hi:
        raise ConfigError(f"{where}vfh_plus.threshold_low: must be <= vfh_plus.threshold_high "
                          f"= {fmt_number(hi)} (got {fmt_number(lo)}; closest valid value "
                          f"{fmt_number(hi)})")
    dmin, dmax = params["vfh_plus.distance_min_m"], params["vfh_plus.distance_max_m"]
    if dmin >= dmax:
        raise ConfigError(f"{where}vfh_plus.distance_min_m: must be < vfh_plus.distance_max_m "
                          f"= {fmt_number(dmax)} (got {fmt_number(dmin)})")


def check_vfh_params(params: dict[str, Any], where: str = "") -> None:
    """The report VFH's windows against its histogram (``vfh.variant = "report"``; VFH+ reads
    neither key): the smoothing window ``2 w + 1`` no wider than ``vfh.sectors`` (a wider one
    wraps the circle and gives every sector nearly the same mean) and ``vfh.s_max`` not beyond
    ``vfh.sectors`` (no valley could ever be wide)."""
    if params["vfh.variant"] != PARAMS["vfh.variant"].default:
        return
    sectors, w, s_max = params["vfh.sectors"], params["vfh.smoothing_window"], params["vfh.s_max"]
    if 2 * w + 1 > sectors:
        raise ConfigError(f"{where}vfh.smoothing_window: a window of 2 x {w} + 1 = {2 * w + 1} "
                          f"sectors is wider than the histogram (vfh.sectors = {sectors}); at "
                          f"most {(sectors - 1) // 2}")
    if s_max > sectors:
        raise ConfigError(f"{where}vfh.s_max: {s_max} sectors is more than the histogram has "
                          f"(vfh.sectors = {sectors}), so no valley could ever be wide; at most "
                          f"{sectors}")


def check_time_params(params: dict[str, Any], where: str = "") -> None:
    """One control step no longer than the whole run: ``sim.dt_s <= sim.max_time_s`` (else the
    run is a single step that overshoots its own time limit)."""
    dt, limit = params["sim.dt_s"], params["sim.max_time_s"]
    if dt > limit:
        raise ConfigError(f"{where}sim.dt_s: a step of {fmt_number(dt)} s is longer than the "
                          f"whole run (sim.max_time_s = {fmt_number(limit)} s); need sim.dt_s "
                          "<= sim.max_time_s")
