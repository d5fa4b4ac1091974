"""``purevfh bench``: simulation speed on the standard scenario, both engines side by side.

Standard scenario (per lane): a 20 m x 20 m box (the boundary) with 20 random circles
(r = 0.2..0.6 m, seeded per lane, none within 1.5 m of the start), a closed square path, a
180-beam 360 deg lidar with 6 m range, VFH with 180 sectors and smoothing window 10, Pure
Pursuit with per-lane lookahead (0.6..1.5 m) and speed (0.3..0.8 m/s), dt = 0.05 s, no noise.
Stall and recovery timeouts are disabled so lanes run to the step limit unless they collide.

Figures, per lane count N; each rate twice, per second of wall and per CPU-second
(time.process_time of this process; the two-process figure: each worker's own process_time; the
end-to-end case: the CPU of the client and every process it started, pool workers included), so
speed can be compared on a busy machine. ``--scenario`` / ``--against`` / ``--irsim`` /
``--recording`` measure in fresh subprocesses instead: :mod:`purevfh.study.bench_compare`.

* robot-steps/s = sum over lanes of the steps simulated (end_step + 1) / wall time of the
  simulate call (median of repeats), for the numba engine and the NumPy reference in the same
  invocation, and their ratio. The reference runs fewer steps at large N (a robot-step budget),
  which does not change a per-robot-step rate.
* single-robot path: the same lanes simulated one at a time (make_batch + simulate per lane),
  robot-steps/s and the ratio batch / single.
* stage shares: each stage timed alone on the same inputs (poses, scans, histograms sampled
  from the run), with the functions the time loops call: for numba the per-lane stage functions
  of purevfh.kernels (through their ``*_batch`` wrappers), for NumPy the reference stage
  functions of sim.simulate.step. "other" = full step time minus the stages (clearance,
  outcomes, recording, bookkeeping). Metrics = compute_metrics on the result.
* memory: tracemalloc peak of the numba simulate call (the recorded arrays dominate) per lane,
  and per lane per recorded step.
* --workers 2: the lanes split over two processes (warm), robot-steps/s and speedup.
* ``--world grid``: the same robot (sensor, VFH, per-lane lookahead and speed) on a bundled BARN
  occupancy grid along its reference path: robot-steps/s of the numba engine and the NumPy
  reference per lane count with their ratio, and the rays/s of the grid scan alone (the compiled
  DDA kernel of purevfh.kernels.occupancy_geometry and the NumPy reference's).
* end to end: 1,008 runs of the seed study's space x 1,200 steps through
  ``purevfh.study.sweep.run_sweep`` (2 workers, Parquet metrics, no recordings), timed as a fresh
  subprocess (interpreter start-up, imports and JIT cache load included).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from purevfh.engine.batching import make_batch
from purevfh.engine.warmup import standard_params, standard_specs, warm
from purevfh.model.budget import (
    BYTES_PER_LANE_STEP,
    MAX_BATCH_BYTES,
    MAX_STEPS_PER_RUN,
    fmt_bytes,
)
from purevfh.model.errors import ConfigError
from purevfh.model.spec import RunSpec, run_id_of
from purevfh.worlds.barn import CONFIGS_DIR, DATA_DIR, MAPS_SUBDIR

NUMPY_BUDGET = 40_000  # robot-steps per NumPy measurement


SINGLE_LANES_NUMBA = 200


SINGLE_LANES_NUMPY = 4


def _sim(engine: str):
    from purevfh.engine.dispatch import simulate

    return lambda batch: simulate(batch, engine=engine)


def _rate(fn, batch, repeats: int) -> tuple[float, int, object, float]:
    """(robot-steps per wall second, robot-steps, result, robot-steps per CPU-second): medians
    of ``repeats`` calls; CPU = time.process_time (this process, all its threads)."""
    times, cpus, res = [], [], None
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        res = fn(batch)
        cpus.append(time.process_time() - c0)
        times.append(time.perf_counter() - t0)
    steps = int((res.end_step + 1).sum())
    return (steps / statistics.median(times), steps, res,
            steps / max(statistics.median(cpus), 1e-9))


def _single(engine: str, specs: list[RunSpec]) -> tuple[float, float]:
    """Robot-steps per wall second and per CPU-second of the lanes simulated one by one."""
    fn = _sim(engine)
    t0, c0 = time.perf_counter(), time.process_time()
    steps = 0
    for s in specs:
        r = fn(make_batch([s]))
        steps += int(r.end_step[0]) + 1
    return (steps / (time.perf_counter() - t0),
            steps / max(time.process_time() - c0, 1e-9))


def _timeit(fn, min_s: float = 0.05) -> float:
    fn()
    reps, t0 = 0, time.perf_counter()
    while True:
        fn()
        reps += 1
        el = time.perf_counter() - t0
        if el >= min_s:
            return el / reps


def _stage_inputs(batch, res, n: int, steps: int) -> SimpleNamespace:
    """The inputs every timed stage gets: poses, commands, progress, target and steering of
    step k of the numba run ``res`` (k = steps / 2, or the first lane's end), output buffers,
    the kernels' packed batch and the navigator's inputs at step k (Pure Pursuit's curvature
    and cruise speed, no density)."""
    from purevfh.kernels.pack import pack
    from purevfh.sim.follow import pure_pursuit as pp
    from purevfh.sim.navigate.navigator import NavInputs
    from purevfh.sim.simulate import beam_angles

    k = min(steps // 2, int(res.end_step.min()))
    tr = res.traj
    q = SimpleNamespace(**{f: np.ascontiguousarray(tr[f][:, k]) for f in (
        "x", "y", "theta", "v", "omega", "progress", "target", "steer")})
    q.kp = pack(batch)
    q.p, q.world, q.path = batch.lanes, batch.world, batch.paths
    q.angles = beam_angles(batch)
    q.cr, q.sr = np.cos(q.angles), np.sin(q.angles)
    q.z = np.zeros(n)
    q.ranges = np.zeros((n, batch.beams))
    q.h = np.zeros((n, batch.sectors))
    q.hs = np.zeros_like(q.h)
    q.free = np.zeros(q.h.shape, np.uint8)
    q.smax = q.p["vfh.s_max"].astype(np.int64)
    q.st, q.kc, q.tmp = np.zeros(n), np.zeros(n), np.zeros(n)
    q.lo, q.hi = np.zeros(n, np.int64), np.zeros(n, np.int64)
    q.prev = np.full(n, np.nan)
    q.window = q.p["pure_pursuit.lookahead_m"] + q.p["pure_pursuit.search_window_m"]
    q.pose, q.cmd, q.lim = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 2))
    q.rmax = q.p["sensor.range_max_m"]
    p, x, y, path = q.p, q.x, q.y, q.path
    tg = pp.lookahead_target(x, y, q.theta, path, q.progress, p["pure_pursuit.lookahead_m"])
    theta_t, sin_t, kappa = pp.pursuit_curvature(tg.target_rel, tg.dist_m)
    v_cruise = pp.cruise_speed(p["pure_pursuit.speed_mps"], p["pure_pursuit.lookahead_m"],
                               path.total - q.progress,
                               np.hypot(path.goal[:, 0] - x, path.goal[:, 1] - y))
    gain = pp.turn_gain(v_cruise, p["pure_pursuit.speed_mps"], p["pure_pursuit.min_speed_mps"],
                        tg.dist_m)
    no_goal = np.zeros(n, dtype=bool)  # the lookahead point is not the clear goal
    q.nav = NavInputs(v_cruise, theta_t, sin_t, kappa, tg.target_rel, q.steer, q.z, gain,
                      no_goal)
    return q


def _numba_stages(q: SimpleNamespace, batch) -> dict:
    """Each stage of the compiled loop on the inputs ``q``, through its ``*_batch`` wrapper."""
    from purevfh.kernels.avoid import vfh as kvfh
    from purevfh.kernels.follow import pure_pursuit as kpp
    from purevfh.kernels.motion import robot as krobot
    from purevfh.kernels.navigate import navigator as knav
    from purevfh.kernels.sense import lidar as klidar

    p, w, kp = q.p, q.world, q.kp
    tabs, beams, paths, fp = kp.tables, kp.beams, kp.paths, kp.lanes.params
    nav = q.nav
    return {
        "sensing": lambda: klidar.scan_batch(
            q.x, q.y, q.theta, q.cr, q.sr, beams.first, beams.spacing, beams.period, q.rmax,
            w.bounds, w.circles, w.rects, w.walls, q.z, q.z, batch.seeds, 0, q.ranges),
        "vfh histogram": lambda: kvfh.histogram_batch(
            q.ranges, q.cr, q.sr, q.rmax, p["vfh.a"], p["vfh.d_max_m"], p["vfh.cell_size_m"],
            batch.sectors, tabs.dist, tabs.sector, tabs.extent, kp.lanes.table,
            tabs.hash_size, q.h),
        "smoothing": lambda: kvfh.free_batch(q.h, p["vfh.smoothing_window"],
                                             p["vfh.valley_threshold"], q.free),
        "valley search": lambda: kvfh.steer_batch(
            q.hs, q.target, p["vfh.valley_threshold"], q.smax, q.prev,
            p["vfh.prev_direction_weight"], q.st, q.lo, q.hi, q.kc),
        "pursuit": lambda: kpp.pursuit_batch(
            q.x, q.y, q.theta, paths.points, paths.seg_len, paths.cum, paths.total,
            paths.n_points, q.progress, q.window, p["pure_pursuit.lookahead_m"], q.tmp),
        "navigator": lambda: knav.navigate_batch(
            nav.v_cruise, nav.theta_t, nav.sin_t, nav.kappa, nav.target_rel, nav.steer_rel,
            q.z, nav.turn_gain_radps, nav.goal_clear, fp, q.cmd),
        "limits": lambda: krobot.limit_batch(q.cmd[:, 0], q.cmd[:, 1], q.v, q.omega,
                                             batch.dt_s, fp, q.lim),
        "integration": lambda: krobot.integrate_batch(q.x, q.y, q.theta, q.v, q.omega,
                                                      batch.dt_s, q.pose),
    }


def _numpy_stages(q: SimpleNamespace, batch) -> dict:
    """Each stage of the reference's step on the inputs ``q`` (the functions step calls)."""
    from purevfh.sim.avoid import vfh
    from purevfh.sim.follow import pure_pursuit as pp
    from purevfh.sim.motion.robot import integrate_arc, limit_command
    from purevfh.sim.navigate.navigator import navigate
    from purevfh.sim.sense import lidar

    p, w, path = q.p, q.world, q.path
    robot = {f: p[f"robot.{f}"] for f in ("max_accel_mps2", "max_angular_accel_radps2",
                                          "max_omega_radps", "max_wheel_speed_radps",
                                          "track_width_m", "wheel_radius_m")}
    v_cmd, w_cmd, _ = navigate(q.nav, p)
    return {
        "sensing": lambda: lidar.scan(q.x, q.y, q.theta, q.angles, q.rmax, w.bounds, w.circles,
                                      w.rects, w.walls),
        "vfh histogram": lambda: vfh.certainty_histogram(
            q.ranges, q.angles, q.rmax, p["vfh.a"], p["vfh.d_max_m"], p["vfh.cell_size_m"],
            batch.sectors),
        "smoothing": lambda: vfh.smooth_histogram(q.h, p["vfh.smoothing_window"]),
        "valley search": lambda: vfh.select_steering(
            q.hs, q.target, p["vfh.valley_threshold"], p["vfh.s_max"], q.prev,
            p["vfh.prev_direction_weight"]),
        "pursuit": lambda: pp.lookahead_target(
            q.x, q.y, q.theta, path, pp.project_forward(q.x, q.y, path, q.progress, q.window),
            p["pure_pursuit.lookahead_m"]),
        "navigator": lambda: navigate(q.nav, p),
        "limits": lambda: limit_command(v_cmd, w_cmd, q.v, q.omega, batch.dt_s, **robot),
        "integration": lambda: integrate_arc(q.x, q.y, q.theta, q.v, q.omega, batch.dt_s),
    }


def _shares(stages: dict, n: int, step_s: float, metrics_s: float) -> dict:
    """Per-robot-step time [us] and share of each stage, metrics and "other" (the full step
    time ``step_s`` [s] less the stages)."""
    us = {q: _timeit(f) / n * 1e6 for q, f in stages.items()}
    us["metrics"] = metrics_s * 1e6
    us["other"] = max(step_s * 1e6 - sum(us.values()), 0.0)
    tot = sum(us.values())
    return {"step_us": step_s * 1e6, **{q: {"us": u, "share": u / tot} for q, u in us.items()}}


def stage_shares(n: int = 200, steps: int = 200) -> dict[str, dict[str, float]]:
    """Per-robot-step time [us] of each stage on the same inputs, both engines: the functions the
    time loops call (numba: the ``*_batch`` wrappers around the loop's per-lane stage functions
    of purevfh.kernels; NumPy: the stage functions sim.simulate.step calls)."""
    from purevfh.engine.metrics import compute_metrics
    from purevfh.kernels.avoid import vfh as kvfh
    from purevfh.kernels.simulate import simulate_numba
    from purevfh.sim.simulate import simulate_reference

    batch = make_batch(standard_specs(n, steps))
    res = simulate_numba(batch)
    robot_steps = int((res.end_step + 1).sum())
    full = _timeit(lambda: simulate_numba(batch), 0.2) / robot_steps
    q = _stage_inputs(batch, res, n, steps)
    nb = _numba_stages(q, batch)
    nb["sensing"]()  # inputs of the later stages: scans, histograms, smoothed histograms
    nb["vfh histogram"]()
    kvfh.smooth_batch(q.h, q.p["vfh.smoothing_window"], q.hs)
    npy = _numpy_stages(q, batch)
    met = _timeit(lambda: compute_metrics(batch, res)) / robot_steps
    ref_steps = max(10, min(steps, NUMPY_BUDGET // n))
    small = make_batch(standard_specs(n, ref_steps))
    rres = simulate_reference(small)
    t0 = time.perf_counter()
    simulate_reference(small)
    ref_full = (time.perf_counter() - t0) / int((rres.end_step + 1).sum())
    return {"numba": _shares(nb, n, full, met), "numpy": _shares(npy, n, ref_full, met)}


def memory(n: int, steps: int) -> dict[str, float]:
    from purevfh.kernels.simulate import simulate_numba

    batch = make_batch(standard_specs(n, steps))
    simulate_numba(batch)
    tracemalloc.start()
    res = simulate_numba(batch)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rows = res.traj["x"].shape[1]
    return {"peak_bytes_per_lane": peak / n, "bytes_per_lane_per_step": peak / (n * rows),
            "recorded_fields": len(res.traj)}


#: Back-to-back repeats of each worker's batch in the two-process figure (the first call in a
#: fresh process pays one-off costs; repeats keep both workers busy over the whole span).
TWO_PROCESS_REPEATS = 3


def _worker_run(args):
    n0, n1, steps, t_start = args
    from purevfh.kernels.simulate import simulate_numba

    specs = standard_specs(n1, steps)[n0:]
    batch = make_batch(specs)
    warm(None)  # this process may not have run the kernels yet: load them outside the timing
    late = time.perf_counter() > t_start
    while time.perf_counter() < t_start:  # both workers start together (CLOCK_MONOTONIC)
        time.sleep(0.001)
    t0, c0 = time.perf_counter(), time.process_time()
    done = 0
    for _ in range(TWO_PROCESS_REPEATS):
        res = simulate_numba(batch)
        done += int((res.end_step + 1).sum())
    return done, time.perf_counter() - t0, t0, late, time.process_time() - c0


def two_process(n: int, steps: int, pool) -> tuple[float, float]:
    """Both halves of the lanes at once in two warm processes: total robot-steps over the
    span from the first simulate start to the last simulate end, each worker running its half
    TWO_PROCESS_REPEATS times back to back. Each worker builds its batch first and then waits
    for a common start time, so building specs and pickling are excluded, like in the
    one-process figure. Returns (robot-steps per wall second, per CPU-second of the two workers:
    each worker's own process_time over its simulate calls)."""
    half = n // 2
    t_start = time.perf_counter() + 2.0 + n * 1e-3
    outs = list(pool.map(_worker_run, [(0, half, steps, t_start), (half, n, steps, t_start)]))
    if any(o[3] for o in outs):  # a worker missed the common start: retry with more margin
        t_start = time.perf_counter() + 5.0 + n * 5e-3
        outs = list(pool.map(_worker_run, [(0, half, steps, t_start),
                                           (half, n, steps, t_start)]))
    span = max(o[2] + o[1] for o in outs) - min(o[2] for o in outs)
    done = sum(o[0] for o in outs)
    return done / span, done / max(sum(o[4] for o in outs), 1e-9)


#: The end-to-end case: 1,008 runs of the seed study's space (42 sampled configurations x 12
#: scenarios x 2 seeds), 60 s simulated (1,200 steps) each, through ``purevfh.study.sweep``.
E2E_OVERRIDES = {"sim.max_time_s": 60.0}


E2E_SAMPLES = 42


def _e2e_config():

    from . import config as cfgmod

    study = CONFIGS_DIR / "seed_study.toml"
    cfg = cfgmod.load(study)
    cfg.sweep.update(mode="random", samples=E2E_SAMPLES, random_seed=7)
    return cfg, f"{study.name} sampled: {E2E_SAMPLES} configurations x scenarios x seeds"


def end_to_end_child(root: str, workers: int = 2) -> dict:
    """Run the end-to-end grid (no recordings, Parquet metrics); called in a fresh process."""
    from purevfh.store.experiment import Experiment

    from . import sweep as sw

    cfg, source = _e2e_config()
    p = sw.plan(cfg, dict(E2E_OVERRIDES), Experiment("bench_e2e", root), workers=workers)
    summary = sw.run_sweep(p, cfg, workers=workers, trajectories="none")
    steps = int(round(E2E_OVERRIDES["sim.max_time_s"] / cfg.base["sim.dt_s"]))
    return {"path": "purevfh.study.sweep.run_sweep", "runs": summary.total, "config": source,
            "steps_per_run_max": steps, "failed": summary.failed}


def end_to_end(workers: int = 2) -> dict:
    """The end-to-end case as a fresh process tree (study/bench_child.py ``wrap``: a child
    subreaper, so the pool workers' CPU is counted): wall, CPU of client + workers, and
    robot-steps (``steps`` + 1 summed over the stored metrics) per wall and CPU second."""
    from .bench_compare import CHILD, stored_robot_steps

    with tempfile.TemporaryDirectory() as root:
        code = ("import json, sys; from purevfh.study.bench import end_to_end_child; "
                f"print(json.dumps(end_to_end_child({root!r}, {workers})))")
        log = str(Path(root) / "child.log")
        out = subprocess.run([sys.executable, str(CHILD), "wrap", log, "--", sys.executable,
                              "-c", code], capture_output=True, text=True, check=False,
                             cwd=os.getcwd(), env={**os.environ, "PYTHONPATH": _src_root()})
        text = Path(log).read_text() if Path(log).exists() else ""
        tree = json.loads(out.stdout.strip().splitlines()[-1]) if out.returncode == 0 else {}
        if out.returncode != 0 or tree.get("returncode"):
            last = (text or out.stderr).strip().splitlines()[-1:] or ["failed"]
            return {"error": last, "wall_s": tree.get("wall_s", float("nan"))}
        _, robot_steps = stored_robot_steps(Path(root) / "bench_e2e")
    info = json.loads(text.strip().splitlines()[-1])
    info.update({"wall_s": tree["wall_s"], "cpu_s": tree["cpu_s"], "workers": workers,
                 "robot_steps": robot_steps, "robot_steps_per_s": robot_steps / tree["wall_s"],
                 "robot_steps_per_cpu_s": robot_steps / max(tree["cpu_s"], 1e-9)})
    return info


def _src_root() -> str:
    here = str(Path(__file__).resolve().parents[2])  # the directory holding purevfh/
    extra = os.environ.get("PYTHONPATH")
    return here + (os.pathsep + extra if extra else "")


def run_bench(lane_counts: list[int], steps: int, workers: int = 1,
              repeats: int = 3) -> list[dict]:
    """Robot-steps/s per lane count: each figure the median of ``repeats`` measurements (this
    VM's speed drifts by 10-20% from minute to minute, so single runs are not comparable)."""
    from purevfh.kernels.simulate import simulate_numba

    simulate_numba(make_batch(standard_specs(2, 5)))  # load / compile the kernels
    rows = []
    pool = None
    if workers >= 2:
        pool = ProcessPoolExecutor(2, mp_context=get_context("forkserver"))
        list(pool.map(warm, range(2)))
    try:
        for n in lane_counts:
            specs = standard_specs(n, steps)
            batch = make_batch(specs)
            rate, nsteps, res, cpu_rate = _rate(_sim("numba"), batch, repeats)
            ref_steps = max(10, min(steps, NUMPY_BUDGET // n))
            ref_batch = make_batch(standard_specs(n, ref_steps))
            ref_rate, _, _, ref_cpu = _rate(_sim("numpy"), ref_batch, repeats)
            single, single_cpu = _single("numba", specs[:SINGLE_LANES_NUMBA])
            ns_ref = min(n, SINGLE_LANES_NUMPY)
            single_ref, single_ref_cpu = _single("numpy", standard_specs(ns_ref, min(steps, 100)))
            row = {
                "lanes": n, "steps": steps, "robot_steps": nsteps,
                "robot_steps_per_s": rate, "robot_steps_per_cpu_s": cpu_rate,
                "numpy_robot_steps_per_s": ref_rate, "numpy_robot_steps_per_cpu_s": ref_cpu,
                "numpy_steps": ref_steps, "ratio_numba_numpy": rate / ref_rate,
                "single_robot_steps_per_s": single, "single_robot_steps_per_cpu_s": single_cpu,
                "ratio_batch_single": rate / single,
                "numpy_single_robot_steps_per_s": single_ref,
                "numpy_single_robot_steps_per_cpu_s": single_ref_cpu,
                "outcomes": np.bincount(res.outcome, minlength=5).tolist(),
            }
            if pool is not None:
                two = [two_process(n, steps, pool) for _ in range(repeats)] if n >= 2 else []
                r2 = statistics.median(t[0] for t in two) if two else float("nan")
                row["two_process_robot_steps_per_s"] = r2
                row["two_process_robot_steps_per_cpu_s"] = (statistics.median(t[1] for t in two)
                                                            if two else float("nan"))
                row["two_process_speedup"] = r2 / rate
            rows.append(row)
    finally:
        if pool is not None:
            pool.shutdown()
    return rows


#: The bundled BARN world (package data, purevfh/worlds/data/maps/barn, MIT) the grid bench
#: drives through.
GRID_WORLD = "grid_29.npy"


GRID_PATH = "path_29.npy"


def _maps_dir() -> str:
    return str(DATA_DIR / MAPS_SUBDIR)


def grid_specs(n: int, steps: int) -> list[RunSpec]:
    """n lanes of the standard scenario's robot (sensor, VFH, per-lane lookahead and speed as in
    :func:`standard_specs`) on BARN world 29 (30 x 30 cells of 0.15 m) along its reference path."""
    from .config import parse

    doc = {"paths": {"barn": {"file": GRID_PATH, "format": "barn"}},
           "layouts": {"barn": {"bounds": [-1.0, 0.0, 5.5, 4.5],
                                "grid": {"file": GRID_WORLD, "format": "barn"}}},
           "scenario": {"path": "barn", "layout": "barn"}}
    cfg = parse(doc, "bench-grid", base_dir=_maps_dir())
    wps, layout = cfg.paths["barn"], cfg.layouts["barn"]
    out = []
    for i in range(n):
        rng = np.random.default_rng([0, i])
        p = standard_params(i, steps, rng)
        p["pure_pursuit.goal_radius_m"] = 1.0
        out.append(RunSpec(run_id_of(p, wps, layout), p, wps, layout))
    return out


def _grid_poses(n: int):
    """n random free poses of the bench's grid world and its batch."""
    batch = make_batch(grid_specs(n, 1))
    g = batch.world.grids
    rng = np.random.default_rng(1)
    free = np.argwhere(~g.occ[0, : g.size[0, 0], : g.size[0, 1]])
    cell = free[rng.integers(0, len(free), n)]
    x = g.origin[0, 0] + (cell[:, 1] + rng.random(n)) * g.res[0]
    y = g.origin[0, 1] + (cell[:, 0] + rng.random(n)) * g.res[0]
    return batch, x, y, rng.uniform(-np.pi, np.pi, n)


def grid_scan_rate(n: int, beams: int = 180, range_m: float = 6.0) -> float:
    """Rays/s of the NumPy DDA scan alone (lidar.scan, grid only) for n lanes at random free
    poses of the bench's grid world."""
    from purevfh.sim.sense import lidar

    batch, x, y, th = _grid_poses(n)
    w = batch.world
    rel = lidar.beam_angles(beams, 2 * np.pi)
    rmax = np.full(n, range_m)
    sec = _timeit(lambda: lidar.scan(x, y, th, rel, rmax, w.bounds, None, None, None,
                                     grid=(w.grids, w.grid_index)))
    return n * beams / sec


def grid_scan_rate_numba(n: int, beams: int = 180, range_m: float = 6.0) -> float:
    """Rays/s of the compiled grid ray cast alone, the time loop's
    (purevfh.kernels.occupancy_geometry.cast_grid_fan_batch), on the poses of
    :func:`grid_scan_rate`."""
    from purevfh.kernels import occupancy_geometry as kgrid
    from purevfh.kernels.geometry import pad_beams
    from purevfh.kernels.pack import beam_layout, grid_arrays
    from purevfh.sim.sense import lidar

    batch, x, y, th = _grid_poses(n)
    w = batch.world
    g = grid_arrays(w.grids, w.grid_index)
    rel = lidar.beam_angles(beams, 2 * np.pi)
    crp, srp = pad_beams(np.cos(rel), np.sin(rel))
    beam0, dbeam, period = beam_layout(rel, 2 * np.pi)
    out = np.empty((n, crp.shape[0]))
    rmax = np.full(n, range_m)

    def run():
        out.fill(np.inf)
        kgrid.cast_grid_fan_batch(x, y, th, crp, srp, beams, beam0, dbeam, period, g.index,
                                  g.cells, g.gf, g.gm, g.bnd, g.nbnd, rmax, out)

    sec = _timeit(run)
    return n * beams / sec


def run_grid_bench(lane_counts: list[int], steps: int) -> list[dict]:
    from purevfh.kernels.simulate import simulate_numba

    simulate_numba(make_batch(grid_specs(2, 5)))  # load / compile the kernels
    rows = []
    for n in lane_counts:
        batch = make_batch(grid_specs(n, steps))
        rate, nsteps, res, cpu = _rate(_sim("numba"), batch, 3 if n * steps <= 400_000 else 1)
        ref_steps = max(10, min(steps, NUMPY_BUDGET // n))
        ref_rate, _, _, ref_cpu = _rate(_sim("numpy"), make_batch(grid_specs(n, ref_steps)), 1)
        rows.append({"lanes": n, "steps": steps, "robot_steps": nsteps,
                     "robot_steps_per_s": rate, "robot_steps_per_cpu_s": cpu,
                     "numpy_steps": ref_steps, "numpy_robot_steps_per_s": ref_rate,
                     "numpy_robot_steps_per_cpu_s": ref_cpu, "ratio_numba_numpy": rate / ref_rate,
                     "scan_rays_per_s": grid_scan_rate(n),
                     "numba_scan_rays_per_s": grid_scan_rate_numba(n),
                     "outcomes": np.bincount(res.outcome, minlength=5).tolist()})
    return rows


def grid_main(counts: list[int], steps: int, as_json: bool) -> int:
    rows = run_grid_bench(counts, steps)
    if as_json:
        print(json.dumps({"world": f"barn/{GRID_WORLD}", "lanes": rows}))
        return 0
    print(f"grid scenario: BARN world 29 (configs/maps/barn/{GRID_WORLD}, 30 x 30 cells of "
          f"0.15 m) along its reference path; 180 beams/360 deg, 6 m, 180 sectors, window 10, "
          f"dt 0.05 s; numba {steps} steps, NumPy reference up to {steps} steps "
          f"({NUMPY_BUDGET} robot-steps budget)")
    print(f"{'lanes':>6} {'numba':>9} {'numba cpu':>9} {'numpy':>9} {'numpy cpu':>9} "
          f"{'ratio':>7} {'scan rays/s':>12} {'np scan':>9} {'outcomes':>16}   (robot-steps "
          "per wall second | per CPU-second; scan: numba, NumPy)")
    for r in rows:
        print(f"{r['lanes']:>6} {_fmt(r['robot_steps_per_s']):>9} "
              f"{_fmt(r['robot_steps_per_cpu_s']):>9} {_fmt(r['numpy_robot_steps_per_s']):>9} "
              f"{_fmt(r['numpy_robot_steps_per_cpu_s']):>9} {r['ratio_numba_numpy']:>6.1f}x "
              f"{_fmt(r['numba_scan_rays_per_s']):>12} {_fmt(r['scan_rays_per_s']):>9} "
              f"{str(r['outcomes']):>16}")
    return 0


def _fmt(x: float) -> str:
    if x != x:
        return "-"
    return f"{x / 1e6:.2f}M" if x >= 1e6 else f"{x / 1e3:.1f}k"


def parse_lanes(text: str) -> list[int]:
    """The lane counts of ``--lanes`` (a comma list of integers >= 1); a ConfigError naming
    the option otherwise."""
    counts = []
    for v in str(text).split(","):
        v = v.strip()
        if not v:
            continue
        try:
            n = int(v)
        except ValueError:
            raise ConfigError(f"--lanes: expected a comma list of integers >= 1, got {v!r} in "
                              f"{text!r}") from None
        if n < 1:
            raise ConfigError(f"--lanes: a lane count must be >= 1, got {n}")
        counts.append(n)
    if not counts:
        raise ConfigError(f"--lanes: expected a comma list of integers >= 1, got {text!r}")
    return counts


def check_lanes(text: str) -> str:
    """``--lanes`` as given, once :func:`parse_lanes` accepts it (the CLI's check)."""
    parse_lanes(text)
    return text


def check_steps(steps: int) -> int:
    """``--steps`` within [1, budget.MAX_STEPS_PER_RUN] (the longest run a config may have)."""
    if not 1 <= steps <= MAX_STEPS_PER_RUN:
        raise ConfigError(f"--steps: must be >= 1 and <= {MAX_STEPS_PER_RUN} "
                          f"(budget.MAX_STEPS_PER_RUN), got {steps}")
    return steps


def check_size(lanes: str, steps: int) -> None:
    """Refuse a bench whose largest batch would not fit the batch memory budget: its
    ``lanes x (steps + 1)`` recorded steps at budget.BYTES_PER_LANE_STEP each."""
    n = max(parse_lanes(lanes))
    need = n * (steps + 1) * BYTES_PER_LANE_STEP
    if need > MAX_BATCH_BYTES:
        raise ConfigError(f"--lanes / --steps: {n} lanes x {steps + 1} recorded steps need "
                          f"{fmt_bytes(need)} (limit {fmt_bytes(MAX_BATCH_BYTES)} per batch, "
                          "budget.MAX_BATCH_BYTES); use fewer lanes or steps")


def main(lanes: str = "1,10,100,1000,4000", steps: int = 200, world: str = "circles",
         workers: int = 1, as_json: bool = False, e2e: bool = True, repeats: int = 3) -> int:
    if world not in ("circles", "grid"):
        print(f"purevfh bench: unknown --world {world!r} (circles | grid)", file=sys.stderr)
        return 2
    counts = parse_lanes(lanes)
    if world == "grid":
        return grid_main(counts, steps, as_json)
    if repeats < 1:
        print("purevfh bench: --repeats must be >= 1", file=sys.stderr)
        return 2
    rows = run_bench(counts, steps, workers, repeats)
    shares = stage_shares()
    mem = memory(min(max(counts), 1000), steps)
    e2e_info = end_to_end(2) if e2e else None
    machine = {"cpus": os.cpu_count(), "python": sys.version.split()[0],
               "numpy": np.__version__}
    try:
        import numba

        machine["numba"] = numba.__version__
    except ImportError:  # pragma: no cover
        pass
    if as_json:
        for r in rows:
            r.update({"memory": mem, "machine": machine})
        print(json.dumps({"lanes": rows, "stages": shares, "end_to_end": e2e_info},
                         indent=None))
        return 0
    print(f"standard scenario: 180 beams/360 deg, 6 m, 20 circles + boundary, 180 sectors, "
          f"window 10, dt 0.05 s; {steps} steps; medians of {repeats}; machine {machine}")
    hdr = (f"{'lanes':>6} {'numba':>9} {'cpu':>8} {'numpy':>9} {'cpu':>8} {'ratio':>7} "
           f"{'single':>9} {'cpu':>8} {'b/single':>8} {'np single':>9}")
    if workers >= 2:
        hdr += f" {'2 procs':>9} {'cpu':>8} {'speedup':>7}"
    print(hdr + "   (robot-steps per wall second; cpu: per CPU-second)")
    for r in rows:
        line = (f"{r['lanes']:>6} {_fmt(r['robot_steps_per_s']):>9} "
                f"{_fmt(r['robot_steps_per_cpu_s']):>8} "
                f"{_fmt(r['numpy_robot_steps_per_s']):>9} "
                f"{_fmt(r['numpy_robot_steps_per_cpu_s']):>8} {r['ratio_numba_numpy']:>6.1f}x "
                f"{_fmt(r['single_robot_steps_per_s']):>9} "
                f"{_fmt(r['single_robot_steps_per_cpu_s']):>8} {r['ratio_batch_single']:>7.2f}x "
                f"{_fmt(r['numpy_single_robot_steps_per_s']):>9}")
        if workers >= 2:
            line += (f" {_fmt(r['two_process_robot_steps_per_s']):>9} "
                     f"{_fmt(r['two_process_robot_steps_per_cpu_s']):>8} "
                     f"{r['two_process_speedup']:>6.2f}x")
        print(line)
    print("stage shares (each stage timed alone on the same inputs; us per robot-step):")
    for eng, st in shares.items():
        parts = ", ".join(f"{q} {v['share'] * 100:.0f}% ({v['us']:.2f})"
                          for q, v in st.items() if q != "step_us")
        print(f"  {eng}: step {st['step_us']:.2f} us: {parts}")
    print(f"memory (numba, {min(max(counts), 1000)} lanes): peak "
          f"{mem['peak_bytes_per_lane'] / 1e3:.1f} kB per lane = "
          f"{mem['bytes_per_lane_per_step']:.0f} B per lane per recorded step "
          f"({mem['recorded_fields']} float64 fields)")
    if e2e_info is not None and "error" not in e2e_info:
        print(f"end to end: {e2e_info['runs']} runs ({e2e_info['config']}), "
              f"{e2e_info['robot_steps']:,} robot-steps, {e2e_info['workers']} workers: wall "
              f"{e2e_info['wall_s']:.2f} s, CPU {e2e_info['cpu_s']:.2f} s (client + workers); "
              f"{_fmt(e2e_info['robot_steps_per_s'])} robot-steps per wall second, "
              f"{_fmt(e2e_info['robot_steps_per_cpu_s'])} per CPU-second")
    elif e2e_info is not None:
        print(f"end to end: {e2e_info}")
    return 0
