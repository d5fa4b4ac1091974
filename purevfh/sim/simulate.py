"""The time loop of one batch: sense, pursue, avoid, command, integrate, check outcomes.

Reset/step/done semantics (in the spirit of Gymnasium's vector environments):

* **reset**: every lane starts at its first waypoint, heading along the first path segment, at
  rest, progress 0, time 0.
* **step k** (time ``t = k * dt``) for every lane still running: measure clearance to every
  obstacle at time t; update the forward-only path projection; end the lane if it collided
  (clearance < 0), reached the goal, is stuck or timed out (checked in that order of precedence);
  otherwise sense (range scan at time t), run VFH toward the Pure Pursuit lookahead point,
  compute and limit the command and integrate the pose to ``t + dt``.
* **done**: a lane that ended keeps its final pose and zero command forever; the batch stops when
  every lane has ended. Lanes are fully independent: a lane's numbers do not depend on which
  other lanes share its batch.

Recorded per lane and step (arrays (N, T+1), valid up to ``end_step``): the fields of
:data:`purevfh.model.interface.FIELDS` (time, pose, applied command, cross-track error, steering and
target directions, clearance, progress, recovery flag, heading error). ``capture=True`` also
keeps the scans and smoothed polar histograms (:data:`purevfh.model.interface.CAPTURE_FIELDS`, for
recordings).

Layout: :func:`reset` and :func:`working_set` set up, :func:`step` advances the working set by
one step calling each stage (clearance, path following, :func:`outcome_codes`, sensing, the
recovery mode, avoidance, navigator law, the recovery's command, the follower's override,
command limits, integration; a stage with an algorithm choice is one call that runs each lane's
variant, :mod:`purevfh.sim.variants`), :func:`simulate_reference` drives the loop (recording,
shrinking the working set, holding ended lanes). The compiled kernels
(:mod:`purevfh.kernels.simulate`) have the same layout, one lane at a time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from purevfh.model.interface import (
    CAPTURE_FIELDS,
    COLLISION,
    GOAL,
    OUTCOMES,
    RUNNING,
    STUCK,
    TIMEOUT,
    TRAJ_FIELDS,
    SimResult,
)
from purevfh.sim.avoid import avoidance
from purevfh.sim.avoid.avoidance import AvoidState
from purevfh.sim.follow import follower
from purevfh.sim.follow.pure_pursuit import PathBatch, distance_to_path, point_at
from purevfh.sim.motion.robot import integrate_arc, limit_command, wrap_angle
from purevfh.sim.navigate import recovery
from purevfh.sim.navigate.navigator import NavInputs, goal_clear, navigate, speed_command

from . import localization
from .batch import Batch
from .geometry import clearance_all, length
from .sense import lidar
from .track import prediction
from .track.tracker import MAX_TRACKS, TrackState, initial_tracks
from .variants import take
from .world import WorldBatch, all_circles, mover_circles

__all__ = ["COLLISION", "GOAL", "OUTCOMES", "RUNNING", "STUCK", "TIMEOUT", "LaneState",
           "WorkingSet", "beam_angles", "outcome_codes", "reset", "simulate_reference", "step",
           "working_set"]

#: The working set of lanes shrinks to the running ones when fewer than this fraction run.
COMPACT_BELOW = 0.8


def beam_angles(batch: Batch) -> np.ndarray:
    """The batch's robot-frame beam angles [rad] (B,) (sensor.beams, sensor.fov_deg)."""
    fov = math.radians(float(batch["sensor.fov_deg"][0]))
    return lidar.beam_angles(batch.beams, fov)


def max_steps_of(batch: Batch) -> int:
    """Steps of the batch's time grid: its longest run (purevfh.model.budget.steps_per_run)."""
    return int(np.ceil(np.max(batch.lanes["sim.max_time_s"]) / batch.dt_s - 1e-9))


@dataclass
class LaneState:
    """The state of the working set's lanes between steps, each (N,): pose [m, m, rad],
    applied command [m/s, rad/s], progress and best progress [m], time of the last progress
    [s], current and total recovery time [s], previous steering direction (world frame [rad],
    NaN: none), running flag, outcome code and end step; the recovery's state
    (:mod:`.navigate.recovery`): boundary following, its side (+1 left, -1 right), the path
    progress at its entry [m] and whether VFH found no valley at the last step; the avoidance
    variants' own state (:class:`.avoid.avoidance.AvoidState`); the odometry pose
    ``xo, yo, tho`` [m, m, rad] (:mod:`.localization`: the true pose on lanes without
    localization error); the mover tracks
    (:class:`.track.tracker.TrackState`, vfh.prediction = swept)."""

    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    s: np.ndarray
    best_s: np.ndarray
    last_improve_t: np.ndarray
    recovery_run: np.ndarray
    recovery_total: np.ndarray
    steer_world: np.ndarray
    active: np.ndarray
    outcome: np.ndarray
    end_step: np.ndarray
    follow: np.ndarray
    side: np.ndarray
    entry_s: np.ndarray
    blocked: np.ndarray
    avoid: AvoidState
    xo: np.ndarray
    yo: np.ndarray
    tho: np.ndarray
    track: TrackState

    def take(self, keep: np.ndarray) -> LaneState:
        """The state of the lanes ``keep`` (indices into this state)."""
        return LaneState(*(take(getattr(self, f.name), keep) for f in fields(self)))


def reset(paths: PathBatch, max_steps: int, avoid_state: AvoidState) -> LaneState:
    """Every lane at its first waypoint, heading along the first segment, at rest, progress 0,
    running, its end step the last step of the grid; the avoidance variants' state at its
    start (:func:`.avoid.avoidance.initial_state`)."""
    n = paths.points.shape[0]
    d0 = paths.points[:, 1, :] - paths.points[:, 0, :]
    x0, y0 = paths.points[:, 0, 0].copy(), paths.points[:, 0, 1].copy()
    theta0 = np.arctan2(d0[:, 1], d0[:, 0])
    return LaneState(
        x=x0, y=y0, theta=theta0, v=np.zeros(n), omega=np.zeros(n), s=np.zeros(n),
        best_s=np.zeros(n), last_improve_t=np.zeros(n), recovery_run=np.zeros(n),
        recovery_total=np.zeros(n), steer_world=np.full(n, np.nan),
        active=np.ones(n, dtype=bool), outcome=np.zeros(n, dtype=np.int8),
        end_step=np.full(n, max_steps, dtype=np.int64), follow=np.zeros(n, dtype=bool),
        side=np.ones(n), entry_s=np.zeros(n), blocked=np.zeros(n, dtype=bool),
        avoid=avoid_state, xo=x0.copy(), yo=y0.copy(), tho=theta0.copy(),
        track=initial_tracks(n))


def hold(running: np.ndarray, new, old):
    """``new`` on the running lanes, ``old`` elsewhere: an array (N, ...) or a NamedTuple of
    them, field by field."""
    if isinstance(new, tuple):
        return type(new)(*(hold(running, a, b) for a, b in zip(new, old, strict=True)))
    return np.where(running.reshape(running.shape + (1,) * (np.ndim(new) - 1)), new, old)


@dataclass(frozen=True)
class WorkingSet:
    """The lanes being computed (indices into the batch) with their parameters (dotted name ->
    (N,)), paths, worlds, seeds and per-lane constants of the loop."""

    lanes: np.ndarray
    p: dict[str, np.ndarray]
    path: PathBatch
    world: WorldBatch
    seeds: np.ndarray
    grid: tuple | None  # (GridSet, index (N,)) or None
    window_m: np.ndarray  # projection search window: lookahead + search window [m]
    goal_x: np.ndarray
    goal_y: np.ndarray
    near_end_m: np.ndarray  # the goal test's remaining-path limit: lookahead + goal radius [m]
    t_end_s: np.ndarray  # timeout time (sim.max_time_s, less 1e-9 s against rounding)
    loc_on: np.ndarray | None = None  # lanes with localization error (localization.enabled;
    # None: none has)


def working_set(batch: Batch, idx: np.ndarray) -> WorkingSet:
    """The working set of the batch's lanes ``idx``."""
    p = {k: a[idx] for k, a in batch.lanes.items()}
    path = batch.paths.take(idx)
    world = batch.world.take(idx)
    return WorkingSet(
        lanes=idx, p=p, path=path, world=world, seeds=batch.seeds[idx],
        grid=(world.grids, world.grid_index) if world.has_grids else None,
        window_m=p["pure_pursuit.lookahead_m"] + p["pure_pursuit.search_window_m"],
        goal_x=path.goal[:, 0], goal_y=path.goal[:, 1],
        near_end_m=p["pure_pursuit.lookahead_m"] + p["pure_pursuit.goal_radius_m"],
        t_end_s=p["sim.max_time_s"] - 1e-9, loc_on=localization.enabled(p))


def outcome_codes(clearance_m, goal_dist_m, remaining_m, recovery_run_s, t_s, last_improve_t_s,
                  ws: WorkingSet) -> np.ndarray:
    """Outcome code (N,) int8 at time t: the first of collision (clearance < 0), goal (within
    the goal radius and the path's end within lookahead + goal radius), stuck (recovery longer
    than its limit, :func:`.navigate.recovery.recovery_limit_s`, or no progress for
    stall_timeout_s) and timeout that holds, else
    running."""
    p = ws.p
    collided = clearance_m < 0.0
    at_goal = (goal_dist_m <= p["pure_pursuit.goal_radius_m"]) & (remaining_m <= ws.near_end_m)
    stuck = (recovery_run_s > recovery.recovery_limit_s(p)) | (
        t_s - last_improve_t_s > p["navigator.stall_timeout_s"])
    timed_out = t_s >= ws.t_end_s
    # the first that holds, in this order (np.select, written as nested np.where)
    return np.where(collided, COLLISION, np.where(at_goal, GOAL, np.where(
        stuck, STUCK, np.where(timed_out, TIMEOUT, RUNNING)))).astype(np.int8)


def step(k: int, st: LaneState, ws: WorkingSet, angles: np.ndarray, sectors: int, dt: float,
         capture: bool = False, capture_tracks: int = 0
         ) -> tuple[LaneState, dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Step ``k`` (time ``k dt``) of the working set (module docstring). Returns the state after
    the step (running lanes' poses integrated to ``t + dt``), the recorded values of step k
    (:data:`purevfh.model.interface.TRAJ_FIELDS`) and, with ``capture``, the captured arrays
    (``capture_tracks`` rows of tracks, track_capture_rows).
    Each stage with an algorithm choice is one call that runs every lane's variant on its lanes
    (purevfh.sim.variants): follower.pursue, recovery.plan, avoidance.avoid, navigator.navigate,
    recovery.command, follower.override (and recovery.recovery_limit_s in the outcome)."""
    p, path, world = ws.p, ws.path, ws.world
    t = k * dt
    x, y, theta, active = st.x, st.y, st.theta, st.active
    circles = all_circles(world, t)
    clearance = clearance_all(x, y, world.bounds, circles, world.rects, world.walls, ws.grid)
    clearance = clearance - p["robot.radius_m"]
    goal_dist = length(ws.goal_x - x, ws.goal_y - y)
    # the pose the controller sees (localization: the true one on lanes without error)
    xe, ye, the = localization.estimate(
        st.xo, st.yo, st.tho, ws.loc_on, ws.seeds, k, p["localization.pose_noise_xy_m"],
        p["localization.pose_noise_heading_rad"])
    # path following (pure_pursuit.variant): progress, lookahead point, the navigator's fields
    fol = follower.pursue(follower.PursueInputs(
        xe, ye, the, path, st.s, ws.window_m, st.v, clearance,
        length(ws.goal_x - xe, ws.goal_y - ye)), p)
    s = np.where(active, fol.s, st.s)
    improved = s > st.best_s + p["navigator.stall_distance_m"]
    best_s = np.where(improved, s, st.best_s)
    last_improve_t = np.where(improved, t, st.last_improve_t)
    remaining = path.total - s
    code = outcome_codes(clearance, goal_dist, remaining, st.recovery_run, t, last_improve_t, ws)
    ending = active & (code != RUNNING)
    running = active & ~ending

    # sensing, the recovery mode (navigator.recovery), avoidance (vfh.variant)
    sx, sy = lidar.mount(x, y, theta, p["sensor.offset_x_m"], p["sensor.offset_y_m"])
    ranges = lidar.scan(sx, sy, theta, angles, p["sensor.range_max_m"], world.bounds, circles,
                        world.rects, world.walls, noise_std_m=p["sensor.noise_std_m"],
                        dropout_prob=p["sensor.dropout_prob"], seed=ws.seeds, step=k,
                        grid=ws.grid)
    # predictive avoidance (vfh.prediction): the scan later stages read; tracks live in the
    # frame the controller believes it is in (the estimated pose, localization)
    ranges, tracks = prediction.predict(prediction.PredictInputs(
        ranges, xe, ye, the, st.track, world, t), p, angles, dt)
    rp = recovery.plan(recovery.PlanInputs(st.follow, st.side, st.entry_s, st.blocked,
                                           t - last_improve_t, s, ranges, fol.target_rel,
                                           fol.dist_m), p, angles)
    res = avoidance.avoid(avoidance.AvoidInputs(ranges, rp.aim_rel,
                                                wrap_angle(st.steer_world - the), st.avoid),
                          p, angles, sectors)
    # navigator law (navigator.law), the recovery's command, the follower's override
    final = goal_clear(remaining, p["pure_pursuit.lookahead_m"], ranges, angles, fol.target_rel,
                       fol.dist_m, p["robot.radius_m"], p["sensor.range_max_m"])
    v_cmd, w_cmd, recovering = navigate(NavInputs(
        fol.v_cruise, fol.theta_t, fol.sin_t, fol.kappa, fol.target_rel, res.steer_rel,
        res.density_ahead, fol.turn_gain_radps, final), p)
    v_cmd, w_cmd, recovering = recovery.command(recovery.CommandInputs(
        v_cmd, w_cmd, recovering, rp.follow, rp.side,
        speed_command(fol.v_cruise, res.density_ahead, p), fol.turn_gain_radps, res.steer_rel), p)
    v_cmd, w_cmd = follower.override(follower.OverrideInputs(
        v_cmd, w_cmd, xe, ye, the, fol.target_rel, fol.dist_m, res.steer_rel, world, circles,
        None if ws.grid is None else ws.grid[1], st.v, st.omega, remaining, fol.v_cruise,
        fol.kappa, dt), p,
        None if ws.grid is None else ws.grid[0])
    # command limits
    v_new, w_new = _limited(v_cmd, w_cmd, st, dt, p)
    v = np.where(running, v_new, 0.0)
    omega = np.where(running, w_new, 0.0)
    recovering = recovering & running

    _, _, tangent = point_at(path, s)
    err_xy, err_heading = localization.estimate_error(xe, ye, the, x, y, theta)
    values = {"t": t, "x": x, "y": y, "theta": theta, "v": v, "omega": omega,
              "cte": distance_to_path(x, y, path), "steer": res.steer_rel,
              "target": fol.target_rel, "clearance": clearance, "progress": s,
              "recovering": recovering, "heading_error": wrap_angle(theta - tangent),
              "est_err_xy": err_xy, "est_err_heading": err_heading}
    captured = _captured(ranges, res, fol, world, t) if capture else {}
    if capture and capture_tracks:
        captured["tracks"] = prediction.track_rows(tracks, world, t, dt, p, capture_tracks)

    # integration: the running lanes move to t + dt
    x1, y1, th1 = integrate_arc(x, y, theta, v, omega, dt)
    x1, y1, th1 = np.where(running, x1, x), np.where(running, y1, y), np.where(running, th1, theta)
    xo, yo, tho = localization.advance((st.xo, st.yo, st.tho), (x1, y1, th1), v, omega,
                                       running, ws.loc_on, dt, p)
    after = LaneState(
        x=x1, y=y1, theta=th1, v=v, omega=omega, s=s, best_s=best_s,
        last_improve_t=np.where(rp.follow & running, t, last_improve_t),
        recovery_run=np.where(recovering, st.recovery_run + dt, 0.0),
        recovery_total=st.recovery_total + np.where(recovering, dt, 0.0),
        steer_world=np.where(running, the + res.steer_rel, st.steer_world),
        active=running, outcome=np.where(ending, code, st.outcome),
        end_step=np.where(ending, k, st.end_step),
        follow=rp.follow & running, side=rp.side, entry_s=rp.entry_s,
        blocked=~np.isfinite(res.steer_rel) & running,
        avoid=hold(running, res.state, st.avoid), xo=xo, yo=yo, tho=tho,
        track=hold(running, tracks, st.track))
    return after, values, captured


def _limited(v_cmd: np.ndarray, w_cmd: np.ndarray, st: LaneState, dt: float,
             p: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The command after the robot's limits (motion.robot.limit_command) [m/s, rad/s]."""
    return limit_command(
        v_cmd, w_cmd, st.v, st.omega, dt, max_accel_mps2=p["robot.max_accel_mps2"],
        max_angular_accel_radps2=p["robot.max_angular_accel_radps2"],
        max_omega_radps=p["robot.max_omega_radps"],
        max_wheel_speed_radps=p["robot.max_wheel_speed_radps"],
        track_width_m=p["robot.track_width_m"], wheel_radius_m=p["robot.wheel_radius_m"])


def _captured(ranges: np.ndarray, res, fol, world: WorldBatch, t: float) -> dict[str, np.ndarray]:
    """The captured arrays of one step (model.interface.CAPTURE_FIELDS)."""
    captured = {"ranges": ranges, "hist": res.hist, "valley_lo": res.valley_lo,
                "valley_hi": res.valley_hi, "lookahead": np.stack([fol.x, fol.y], axis=1)}
    if world.n_movers:
        captured["movers"] = mover_circles(world, t)
    return captured


def _capture_buffers(batch: Batch, rows: int) -> dict[str, np.ndarray]:
    """Per-step capture arrays (rows, N, ...) of purevfh.model.interface.CAPTURE_FIELDS."""
    size = {"B": batch.beams, "S": batch.sectors, "M": batch.world.n_movers,
            "K": track_capture_rows(batch)}
    return {name: np.full((rows, batch.n, *(size.get(d, d) for d in shape)), fill, dtype=dtype)
            for name, (shape, dtype, fill) in CAPTURE_FIELDS.items()}


def track_capture_rows(batch: Batch) -> int:
    """Rows K of the captured tracks: the tracker's MAX_TRACKS when a lane predicts
    (vfh.prediction != none), else 0 (no cost for runs without prediction)."""
    return MAX_TRACKS if np.any(np.asarray(batch.lanes["vfh.prediction"]) != 0) else 0


def simulate_reference(batch: Batch, capture: bool = False) -> SimResult:
    """The NumPy reference time loop: every lane of the batch to its end (module docstring).

    Only the *working set* of lanes is computed: when the lanes still running are fewer than
    :data:`COMPACT_BELOW` of the working set, it shrinks to them (every array is indexed down to
    those lanes). Every operation is lane by lane, so a lane's numbers do not depend on which
    other lanes are computed alongside it. After the loop each lane's recorded values are held
    from its last step on, the captured arrays of ``capture=True`` too (a lane's captured step
    k is what it sensed and computed at step k, its end step included; the compiled engine's
    capture has the same semantics, purevfh.kernels.capture).
    """
    n, dt = batch.n, batch.dt_s
    angles = beam_angles(batch)
    max_steps = max_steps_of(batch)
    rows = max_steps + 1
    buf = {f: np.zeros((rows, n)) for f in TRAJ_FIELDS}
    cap = _capture_buffers(batch, rows) if capture else {}
    st = reset(batch.paths, max_steps,
               avoidance.initial_state(batch.lanes["vfh.variant"], batch.sectors))
    ws = working_set(batch, np.arange(n))
    # results of all lanes; the state holds the working set ``ws.lanes`` only
    out_outcome, out_end, out_recovery = st.outcome.copy(), st.end_step.copy(), np.zeros(n)
    for k in range(rows):
        st, values, captured = step(k, st, ws, angles, batch.sectors, dt, capture,
                                    track_capture_rows(batch) if capture else 0)
        # record the working set; lanes that ended before this step are overwritten below by
        # their last recorded values
        at = slice(None) if ws.lanes.size == n else ws.lanes  # all lanes: a plain row write
        for key, val in values.items():
            buf[key][k, at] = val
        for key, val in captured.items():
            cap[key][k, at] = val
        n_active = int(np.count_nonzero(st.active))
        if n_active == 0:
            rows = k + 1
            break
        if n_active < COMPACT_BELOW * ws.lanes.size:
            lanes = ws.lanes
            out_outcome[lanes], out_end[lanes], out_recovery[lanes] = (
                st.outcome, st.end_step, st.recovery_total)
            keep = np.flatnonzero(st.active)
            st = st.take(keep)
            ws = working_set(batch, lanes[keep])
    out_outcome[ws.lanes], out_end[ws.lanes], out_recovery[ws.lanes] = (
        st.outcome, st.end_step, st.recovery_total)

    last = np.minimum(out_end, rows - 1)
    hold = np.minimum(np.arange(rows)[:, None], last[None, :])  # (rows, N) row to read
    traj = {k: np.ascontiguousarray(np.take_along_axis(b[:rows], hold, axis=0).T)
            for k, b in buf.items()}
    capture_out = {k: np.ascontiguousarray(np.swapaxes(np.take_along_axis(
        c[:rows], hold.reshape(hold.shape + (1,) * (c.ndim - 2)), axis=0), 0, 1))
        for k, c in cap.items()}
    return SimResult(outcome=out_outcome, end_step=last, traj=traj,
                     recovery_time_s=out_recovery, dt_s=dt, capture=capture_out)
