"""The compiled time loop (purevfh.sim.simulate semantics): every lane of a batch, every step, in
one nopython call, returning the same :class:`~purevfh.model.interface.SimResult` as the reference.

Layout as in the reference: :func:`simulate_lanes` is the driver (scratch set up once, lanes
one after another), :func:`run_lane` sets up one lane and runs its time loop, each step calling
the stage functions by name: clearance (geometry.clearance, occupancy_geometry.grid_distance),
path following (follow.follower.pursue), :func:`outcome_code`, sensing (geometry.ray_cast_fan,
occupancy_geometry.cast_grid_fan, sense.lidar.ranges_from_raw), predictive avoidance
(track.prediction.predict), the recovery mode
(navigate.recovery.plan), avoidance (avoid.avoidance.avoid), the navigator law
(navigate.navigator.navigate), the recovery's command (navigate.recovery.command), the
follower's override (follow.follower.override), command limits and integration (motion.robot)
and :func:`record`. A stage with an algorithm choice is that one call: its dispatch branches on
the lane's variant code, so the loop names no variant. :func:`simulate_numba` packs the batch
(:mod:`..pack`), calls the driver and unpacks.

Performance rules the loop follows (each measured on ``purevfh bench``, 400 lanes): the lane's
arrays are taken out of the input NamedTuples once per lane, before the time loop (a NamedTuple
field read per step costs ~35 % of the speed: reference counting, and LLVM no longer sees that
the arrays do not alias); the hot stage functions are called from the loop's compiled code, not
through a composing wrapper (a scan or histogram function calling them cost ~5-10 % each): the
stage dispatch is the one layer between the loop and them; and that dispatch borrows the
loop's arrays (common.stage: no reference counting, which cost ~20 % for the avoidance
dispatch's ~30 array arguments).

Lanes are computed one after another with private state, so a lane's numbers never depend on the
other lanes of the batch. Scratch arrays are allocated once per call and reused.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from purevfh.kernels import localization
from purevfh.kernels.avoid import avoidance
from purevfh.kernels.avoid.vfh import (
    MAX_WIN_BEAMS,
    free_buffer,
    make_scratch,
    return_weight,
    sector_of_angle,
    vfh_scratch,
    window_table,
)
from purevfh.kernels.follow import follower
from purevfh.kernels.follow.pure_pursuit import distance_to_path, segment_at, segment_headings
from purevfh.kernels.motion.robot import integrate_arc, limit_command, wrap_angle
from purevfh.kernels.navigate import recovery
from purevfh.kernels.navigate.navigator import navigate, speed_command
from purevfh.kernels.sense.lidar import ranges_from_raw
from purevfh.kernels.track import prediction
from purevfh.model.interface import COLLISION, GOAL, RUNNING, STUCK, TIMEOUT, TRAJ_FIELDS, SimResult
from purevfh.sim.simulate import track_capture_rows

from .capture import capture_step, capture_tracks, empty_capture, held, lane_views
from .common import jit, length
from .geometry import clearance, ray_cast_fan
from .layout import N_REC, P, R, Records
from .occupancy_geometry import cast_grid_fan, grid_distance, grid_scratch
from .pack import pack
from .world import has_movers, lane_circles


class LoopScratch(NamedTuple):
    """Per-call scratch of the loop, allocated once and reused lane after lane: circles at time
    t (rows x, y, r and a clearance row), the world-frame beam directions c, s and raw
    distances (padded beam count), the ranges (B,), the segment headings of the lane's path,
    the histogram's hash (make_scratch), window table and lists, the smoothing buffers
    (vfh_scratch), a histogram buffer for windows wider than the circle, the free sectors and
    the flat cell-table distances."""

    circ: np.ndarray
    c: np.ndarray
    s: np.ndarray
    raw: np.ndarray
    ranges: np.ndarray
    seg_head: np.ndarray
    hkey: np.ndarray
    hstamp: np.ndarray
    hslot: np.ndarray
    slot_cnt: np.ndarray
    slot_sec: np.ndarray
    slot_d: np.ndarray
    win: np.ndarray
    cell: np.ndarray
    tl: np.ndarray
    hp: np.ndarray
    pa: np.ndarray
    pb: np.ndarray
    acc: np.ndarray
    h_own: np.ndarray
    free: np.ndarray
    td_flat: np.ndarray


@jit
def loop_scratch(lanes, world, paths, beams, tables, S):
    """The LoopScratch of a batch (inputs as in :func:`simulate_lanes`)."""
    n = lanes.params.shape[0]
    nb = beams.n
    mc = world.circles.shape[1] + world.bounce.shape[1] + world.patrol.shape[1]
    window_w = np.empty(n, dtype=np.int64)
    for i in range(n):
        window_w[i] = int(lanes.params[i, P.vfh_smoothing_window])
    hkey, hstamp, hslot, slot_cnt, slot_sec, slot_d = make_scratch(nb, S, tables.hash_size)
    hp, pa, pb, acc = vfh_scratch(S, window_w)
    cells = tables.dist.shape[1] * tables.dist.shape[2]
    return LoopScratch(
        np.empty((4, max(mc, 1))), np.empty_like(beams.cos), np.empty_like(beams.cos),
        np.empty_like(beams.cos), np.empty(nb), np.zeros(max(paths.points.shape[1] - 1, 1)),
        hkey, hstamp, hslot, slot_cnt, slot_sec, slot_d, np.zeros(cells, dtype=np.int32),
        np.zeros(nb + 1, dtype=np.int64), np.zeros(nb + 1, dtype=np.int64), hp, pa, pb, acc,
        np.zeros(S), free_buffer(S), tables.dist.reshape(tables.dist.shape[0], cells))


@jit
def table_extent(tables, tab, nb):
    """Extent of cell table ``tab`` when the histogram uses its window table, else -1 (no table,
    or more beams than a window-table cell counts: certainty_histogram computes the cells)."""
    return tables.extent[tab] if nb <= MAX_WIN_BEAMS else -1


@jit
def outcome_code(clr, goal_dist, remaining, rec_run, t, last_imp, p):
    """sim.simulate.outcome_codes for one lane at time t (``p`` its parameter row): the first
    of collision, goal, stuck and timeout that holds, else RUNNING."""
    if clr < 0.0:
        return COLLISION
    if goal_dist <= p[P.pure_pursuit_goal_radius_m] and remaining <= (
            p[P.pure_pursuit_lookahead_m] + p[P.pure_pursuit_goal_radius_m]):
        return GOAL
    if rec_run > recovery.recovery_limit(p) or (
            t - last_imp > p[P.navigator_stall_timeout_s]):
        return STUCK
    if t >= p[P.sim_max_time_s] - 1e-9:
        return TIMEOUT
    return RUNNING


@jit
def record(rec, i, k, t, x, y, theta, v, omega, cte, steer, target, clearance, progress,
           recovering, heading_error, est_err_xy, est_err_heading):
    """Write lane i's recorded fields of step k (purevfh.model.interface.FIELDS, rows layout.R)."""
    rec[R.t, i, k] = t
    rec[R.x, i, k] = x
    rec[R.y, i, k] = y
    rec[R.theta, i, k] = theta
    rec[R.v, i, k] = v
    rec[R.omega, i, k] = omega
    rec[R.cte, i, k] = cte
    rec[R.steer, i, k] = steer
    rec[R.target, i, k] = target
    rec[R.clearance, i, k] = clearance
    rec[R.progress, i, k] = progress
    rec[R.recovering, i, k] = 1.0 if recovering else 0.0
    rec[R.heading_error, i, k] = heading_error
    rec[R.est_err_xy, i, k] = est_err_xy
    rec[R.est_err_heading, i, k] = est_err_heading


@jit
def run_lane(i, stamp, lanes, world, grids, paths, beams, tables, S, dt, max_steps, sc, out,
             cap):
    """Simulate lane i to its end (inputs as in :func:`simulate_lanes`, ``sc`` the
    LoopScratch); writes its records, outcome, end step and recovery time into ``out`` and,
    when ``cap`` (layout.Capture) has rows, its captured steps (purevfh.kernels.capture).
    ``stamp`` numbers the histogram calls (unique across the batch); returns the next one.

    The lane's arrays are taken out of the input groups once, before the time loop (module
    docstring), so the stage functions get plain arrays and numbers. Each stage with an
    algorithm choice is one call (follower.pursue, recovery.plan, avoidance.avoid,
    navigator.navigate, recovery.command, follower.override), which branches on the lane's
    variant code (common.stage: it borrows these arrays, no reference counting per call)."""
    p = lanes.params[i]
    seed = lanes.seeds[i]
    table = lanes.table[i]
    pts = paths.points[i]
    seg_len = paths.seg_len[i]
    cum = paths.cum[i]
    total_m = paths.total[i]
    n_points = paths.n_points[i]
    bounds, circles, bounce, patrol = world.bounds, world.circles, world.bounce, world.patrol
    lane_bounds = bounds[i]
    rects = world.rects[i]
    walls = world.walls[i]
    grid_i = grids.index[i]
    g_cells, g_f, g_m, g_dist, g_feat = grids.cells, grids.gf, grids.gm, grids.dist, grids.feat
    g_bnd, g_nbnd = grids.bnd, grids.nbnd
    grid_ws = grid_scratch(beams.cos.shape[0], g_bnd.shape[2])  # the grid cast's scratch
    beam_cos, beam_sin, nb = beams.cos, beams.sin, beams.n
    beam0, dbeam, period, beam_angles = beams.first, beams.spacing, beams.period, beams.angles
    tab_d = tables.dist[table]
    tab_sec = tables.sector[table]
    td_flat = sc.td_flat[table]
    stride = tables.dist.shape[2]
    circ, beam_c, beam_s, raw, ranges = sc.circ, sc.c, sc.s, sc.raw, sc.ranges
    hkey, hstamp, hslot = sc.hkey, sc.hstamp, sc.hslot
    slot_cnt, slot_sec, slot_d = sc.slot_cnt, sc.slot_sec, sc.slot_d
    win, cell, tl = sc.win, sc.cell, sc.tl
    hp, pa, pb, acc, free = sc.hp, sc.pa, sc.pb, sc.acc, sc.free
    seg_head = sc.seg_head
    records = out.rec
    cap_hist = cap.hist
    # the lane's parameters
    range_max_m = p[P.sensor_range_max_m]
    noise_std_m, dropout_prob = p[P.sensor_noise_std_m], p[P.sensor_dropout_prob]
    offset_x_m, offset_y_m = p[P.sensor_offset_x_m], p[P.sensor_offset_y_m]
    radius_m = p[P.robot_radius_m]
    lookahead_m = p[P.pure_pursuit_lookahead_m]
    # the forward projection's arc-length window [m]
    window_m = lookahead_m + p[P.pure_pursuit_search_window_m]
    smoothing_window = int(p[P.vfh_smoothing_window])
    wgt = return_weight(dbeam, p[P.vfh_beam_spacing_weight])  # per return; 1 = the report's
    # the report's VFH: a window table unless the cells are too fine or the beams too many; the
    # histogram is written straight into the middle of its circular padding unless the
    # smoothing window is wider than S
    extent = table_extent(tables, table, nb)  # sc.win is its window table (simulate_lanes)
    h = hp[smoothing_window:smoothing_window + S] if smoothing_window <= S else sc.h_own
    k0 = sector_of_angle(0.0, S)
    # ... and without a window table, certainty_histogram's cell tables and hash
    no_table = (tab_d, tab_sec, hkey, hstamp, hslot, slot_cnt, slot_sec, slot_d)
    avoid_bufs = avoidance.lane_buffers(p, S)  # the lane's vfh.variant's buffers and state
    track_bufs = prediction.lane_buffers(circles, bounce, patrol)  # vfh.prediction's
    n_static = prediction.static_rows(i, circles)  # lane_circles' rows before the movers
    segment_headings(pts, seg_head)
    movers = has_movers(i, bounce, patrol)  # else the same circles at every step
    valley_lo = -1  # the candidate valley (capture)
    valley_hi = -1
    capturing = cap.ranges.shape[0] > 0

    # reset: at the first waypoint, heading along the first segment, at rest
    x = pts[0, 0]
    y = pts[0, 1]
    theta = math.atan2(pts[1, 1] - pts[0, 1], pts[1, 0] - pts[0, 0])
    v = 0.0
    omega = 0.0
    progress = 0.0  # arc length of the path projection [m]
    best_progress = 0.0  # the progress that last counted as progress [m]
    last_progress_t = 0.0  # time of the last progress [s]
    recovery_run_s = 0.0  # duration of the current recovery [s]
    recovery_total_s = 0.0  # total time in recovery [s]
    steer_world = math.nan  # previous steering direction, world frame [rad]
    follow = False  # boundary following (navigate.recovery)
    side = 1.0  # its side: +1 left, -1 right
    entry_s = 0.0  # the path progress at its entry [m]
    blocked = False  # VFH found no valley at the last step
    gx = pts[pts.shape[0] - 1, 0]
    gy = pts[pts.shape[0] - 1, 1]
    # localization (localization.*): the odometry pose, the true one on a lane without error
    loc_on = localization.enabled(p)
    xo = x
    yo = y
    tho = theta
    code = RUNNING
    last = max_steps
    n_circ = 0
    for k in range(max_steps + 1):
        t = k * dt
        # clearance, path following (pure_pursuit.variant), outcome
        if k == 0 or movers:
            n_circ = lane_circles(i, t, bounds, circles, bounce, patrol, circ)
        clear_m = clearance(x, y, lane_bounds, circ, n_circ, rects, walls)
        if grid_i >= 0:
            clear_m = min(clear_m, grid_distance(x, y, grid_i, g_cells, g_f, g_m, g_dist, g_feat))
        clear_m = clear_m - radius_m
        goal_dist = length(gx - x, gy - y)
        # the pose the controller sees (localization), and what it says of the goal
        xe, ye, te, goal_dist_e = x, y, theta, goal_dist
        if loc_on:
            xe, ye, te = localization.estimate(xo, yo, tho, seed, k, p)
            goal_dist_e = length(gx - xe, gy - ye)
        ct = math.cos(te)
        st = math.sin(te)
        progress, la, target, xl, yl, v_cruise, theta_t, sin_t, kappa, gain = follower.pursue(
            xe, ye, ct, st, pts, seg_len, cum, total_m, n_points, progress, window_m, v, clear_m,
            goal_dist_e, p)
        if loc_on:  # the scan is cast from the true pose
            ct = math.cos(theta)
            st = math.sin(theta)
        dist_l = length(xl, yl)
        if progress > best_progress + p[P.navigator_stall_distance_m]:
            best_progress = progress
            last_progress_t = t
        remaining = total_m - progress
        code = outcome_code(clear_m, goal_dist, remaining, recovery_run_s, t, last_progress_t, p)
        running = code == RUNNING
        # sensing, from the sensor's mounting point (purevfh.sim.sense.lidar.mount)
        sx = x + (offset_x_m * ct - offset_y_m * st)
        sy = y + (offset_x_m * st + offset_y_m * ct)
        ray_cast_fan(sx, sy, theta, ct, st, beam_cos, beam_sin, nb, beam0, dbeam, period,
                     range_max_m, lane_bounds, circ, n_circ, rects, walls, beam_c, beam_s, raw)
        if grid_i >= 0:
            cast_grid_fan(sx, sy, theta, beam_c, beam_s, nb, beam0, dbeam, period, grid_i, g_cells,
                          g_f, g_m, g_bnd, g_nbnd, range_max_m, raw, grid_ws)
        ranges_from_raw(raw[:nb], range_max_m, noise_std_m, dropout_prob, seed, k, ranges)
        # predictive avoidance (vfh.prediction): the scan later stages read, in place
        prediction.predict(ranges, nb, xe, ye, te, beam_angles, t, dt, p, track_bufs, i, bounds,
                           circles, bounce, patrol, circ, n_circ, n_static)
        # the recovery mode (navigator.recovery): boundary following aims VFH at the boundary
        follow, side, entry_s, aim = recovery.plan(
            follow, side, entry_s, blocked, t - last_progress_t, progress, ranges, beam_angles,
            nb, target, dist_l, p)
        # avoidance (vfh.variant)
        row = i * cap.rows + k if capturing else -1  # the capture's row of this step
        prev_rel = wrap_angle(steer_world - te)
        steer, density, valley_lo, valley_hi, stamp = avoidance.avoid(
            ranges, nb, beam_angles, beam_cos, beam_sin, aim, prev_rel, S, p, avoid_bufs, stamp,
            extent, stride, td_flat, win, cell, tl, h, wgt, no_table, hp, smoothing_window, pa, pb,
            acc, free, k0, cap_hist, row)
        tangent = seg_head[segment_at(seg_len, cum, total_m, n_points, progress)]
        recovering = False
        if running:
            # navigator law (navigator.law), the recovery's command, the follower's override
            final = remaining <= lookahead_m and recovery.target_clear(
                ranges, beam_angles, nb, target, dist_l, radius_m, range_max_m)
            v_c, w_c, recovering = navigate(v_cruise, theta_t, sin_t, kappa, target, steer,
                                            density, gain, final, p)
            v_c, w_c, recovering = recovery.command(
                v_c, w_c, recovering, follow, side, speed_command(v_cruise, density, p), gain,
                steer, p)
            if follow:
                last_progress_t = t  # the stall clock pauses while following
            v_c, w_c = follower.override(v_c, w_c, xe, ye, te, steer, target, dist_l, v, omega,
                                         remaining, v_cruise, kappa, dt, p,
                                         lane_bounds, circ, n_circ, rects, walls, grid_i,
                                         g_cells, g_f, g_m, g_dist, g_feat)
            steer_world = te + steer
            # command limits
            v, omega = limit_command(v_c, w_c, v, omega, dt, p)
            if recovering:
                recovery_run_s = recovery_run_s + dt
                recovery_total_s = recovery_total_s + dt
            else:
                recovery_run_s = 0.0
            blocked = not (steer == steer and abs(steer) < math.inf)
        else:
            v = 0.0
            omega = 0.0
            recovery_run_s = 0.0
            follow = False
            blocked = False
        err_xy, err_heading = 0.0, 0.0
        if loc_on:
            err_xy, err_heading = localization.estimate_error(xe, ye, te, x, y, theta)
        record(records, i, k, t, x, y, theta, v, omega, distance_to_path(x, y, pts, seg_len), steer,
               target, clear_m, progress, recovering, wrap_angle(theta - tangent), err_xy,
               err_heading)
        if capturing:
            capture_step(cap, i, k, ranges, nb, valley_lo, valley_hi, pts, seg_len, cum, total_m,
                         n_points, progress, la, circ, circles, bounce, patrol)
            capture_tracks(cap, i * cap.rows + k, p, track_bufs, circ, n_static, bounce, patrol,
                           dt)
        if not running:
            last = k
            break
        # integration to t + dt, and the odometry's
        x, y, theta = integrate_arc(x, y, theta, v, omega, dt)
        if loc_on:
            xo, yo, tho = localization.odometry_step(xo, yo, tho, v, omega, dt, p)
        else:
            xo, yo, tho = x, y, theta
    out.outcome[i] = code
    out.end_step[i] = last
    out.recovery_s[i] = recovery_total_s
    return stamp


@jit
def simulate_lanes(lanes, world, grids, paths, beams, tables, S, dt, max_steps, out, cap):
    """Simulate every lane to its end (purevfh.sim.simulate.simulate_reference semantics).

    Inputs (the NamedTuples of :mod:`..layout`, built by :func:`..pack.pack`): ``lanes``
    (parameter matrix, seeds, cell-table index per lane), ``world`` (obstacle arrays),
    ``grids`` (occupancy grids), ``paths`` (reference polylines), ``beams`` (the fan),
    ``tables`` (VFH cell tables); S sectors, dt [s], max_steps steps of the time grid.

    Writes ``out`` (layout.Records): rec (N_REC, N, max_steps + 1) up to each lane's end step,
    outcome (N,) int8, end_step (N,) int64 and recovery_s (N,) (recovery time); and ``cap``
    (layout.Capture, size 0 when capture is off) as purevfh.kernels.capture describes."""
    sc = loop_scratch(lanes, world, paths, beams, tables, S)
    stamp = 0
    win_tab = -1  # the cell table and d_max sc.win was built for (lanes of a sweep share them)
    win_d_max_m = math.nan
    for i in range(lanes.params.shape[0]):
        tab = lanes.table[i]
        d_max_m = lanes.params[i, P.vfh_d_max_m]
        if table_extent(tables, tab, beams.n) >= 0 and not (
                tab == win_tab and d_max_m == win_d_max_m):
            window_table(tables.dist[tab], tables.sector[tab], d_max_m, sc.win)
            win_tab = tab
            win_d_max_m = d_max_m
        stamp = run_lane(i, stamp, lanes, world, grids, paths, beams, tables, S, dt, max_steps,
                         sc, out, cap)


@jit
def forward_fill(rec, end_step, rows):
    """Lanes that ended before the batch's last step keep their final values (reference)."""
    for f in range(rec.shape[0]):
        for i in range(rec.shape[1]):
            e = end_step[i]
            val = rec[f, i, e]
            for k in range(e + 1, rows):
                rec[f, i, k] = val


def simulate_numba(batch, max_steps: int | None = None, capture: bool | str = False
                   ) -> SimResult:
    """The compiled engine: same semantics and SimResult as simulate_reference, its capture
    included (``capture=True``: the dense held arrays of CAPTURE_FIELDS, bit for bit the
    reference's but for libm-vs-NumPy last bits, tests/test_capture.py).
    ``capture="lanes"`` (sweep workers) gives views of the capture buffers instead, each lane
    valid up to its end step only, which keeps memory to the steps the lanes ran
    (purevfh.kernels.capture).

    ``max_steps`` (benchmarks only) caps the time grid below the one implied by sim.max_time_s;
    lanes still running then have outcome 'running'.
    """
    k = pack(batch)
    steps = k.max_steps if max_steps is None else min(k.max_steps, int(max_steps))
    n = batch.n
    rows = steps + 1
    out = Records(np.empty((N_REC, n, rows)), np.zeros(n, dtype=np.int8),
                  np.zeros(n, dtype=np.int64), np.zeros(n))
    cap = empty_capture(n, rows, batch.beams, k.sectors, batch.world.n_movers, bool(capture),
                        track_capture_rows(batch))
    simulate_lanes(k.lanes, k.world, k.grids, k.paths, k.beams, k.tables, k.sectors, k.dt_s,
                   steps, out, cap)
    used = int(out.end_step.max()) + 1 if n else 1
    forward_fill(out.rec, out.end_step, used)
    rec = out.rec if used == rows else np.ascontiguousarray(out.rec[:, :, :used])
    traj = {name: rec[q] for q, name in enumerate(TRAJ_FIELDS)}
    captured = {}
    if capture:
        captured = lane_views(cap, n, used)
        if capture != "lanes":
            captured = held(captured, out.end_step)
    return SimResult(outcome=out.outcome, end_step=out.end_step, traj=traj,
                     recovery_time_s=out.recovery_s, dt_s=batch.dt_s, capture=captured)
