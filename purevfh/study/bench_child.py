"""The measuring side of ``purevfh bench``'s side-by-side figures, run as a file in a fresh
interpreter: ``python bench_child.py MODE JSON`` prints one JSON line.

One file for every checkout: ``purevfh bench --against PATH`` runs it with PYTHONPATH=PATH, so
it imports only purevfh APIs that exist on main at 6dd1ad8 and since
(engine.batching.make_batch / group_into_batches, engine.dispatch.simulate,
engine.warmup.standard_specs, study.config.load, study.space.expand, worlds.barn.CONFIGS_DIR),
and nothing of purevfh at all in the ``irsim`` and ``wrap`` modes (the IR-SIM venv has no
purevfh). Modes:

* ``kernel {"scenario", "lanes", "steps", "engine", "min_cpu_s"}``: the scenario's runs
  simulated in process (kernels loaded and warmed first), again until min_cpu_s is spent:
  robot-steps of one pass (sum of end_step + 1), wall [s] and CPU [s] (time.process_time: this
  process, all its threads) per pass of the simulate calls alone.
* ``irsim {"steps", "seed"}``: IR-SIM (``irsim``) with one robot and its lidar in a world like
  the standard scenario, headless: steps, wall and CPU of the step loop.
* ``wrap LOG -- CMD...``: runs CMD as a child subreaper (Linux prctl), so the sweep's pool
  workers and forkserver, orphaned when the client exits, are reaped here and their CPU counted:
  wall, CPU of every process of the tree (RUSAGE of each reaped process), the client's CPU and
  peak RSS, and the largest peak RSS among the other processes (the workers').
"""

from __future__ import annotations

import json
import os
import sys
import time

if sys.path and os.path.abspath(sys.path[0]) == os.path.dirname(os.path.abspath(__file__)):
    sys.path.pop(0)  # run as a file: its directory (purevfh/study) must not shadow top-level names

#: The standard scenario's IR-SIM twin: 20 m box, 20 circles r 0.2..0.6 m, a 180-beam 360 deg
#: 6 m lidar, dt 0.05 s, a differential robot driving (IR-SIM's "dash" behaviour) from (2, 2)
#: toward (18, 18); collisions are detected but do not stop it ("unobstructed"), so every step
#: moves, scans and checks collisions.
IRSIM_DT_S = 0.05


def scenario_specs(scenario: str, lanes: int, steps: int):
    """``lanes`` runs of a named scenario, each at most ``steps`` steps: ``standard`` (the bench's
    circles world), ``seed`` (configs/seed_study.toml's sweep space, its static layouts: noise on,
    rectangles and walls), ``barn`` (configs/barn.toml: course geometry, 720-beam laser, grids),
    evenly spaced through the expanded space, the i-th pick moved on by i modulo the spacing: the
    fastest-varying axes (BARN's mode, VFH variant, rules and speed: 16 runs per world) would
    otherwise take their first value in every pick."""
    if scenario == "standard":
        from purevfh.engine.warmup import standard_specs

        return standard_specs(lanes, steps)
    from purevfh.study import config as cfgmod
    from purevfh.study.space import expand
    from purevfh.worlds.barn import CONFIGS_DIR

    name = {"seed": "seed_study.toml", "barn": "barn.toml"}[scenario]
    cfg = cfgmod.load(CONFIGS_DIR / name)
    over = {"sim.max_time_s": steps * float(cfg.base["sim.dt_s"])}
    if scenario == "barn":  # only the worlds the picks need: expanding 300 grids takes seconds
        k = min(300, lanes)
        over["scenario.barn_world"] = sorted({i * 300 // k for i in range(k)})
    specs, _ = expand(cfg, over)
    if scenario == "seed":
        specs = [s for s in specs if s.layout.get("rectangles") or s.layout.get("walls")]
    if not specs:
        raise SystemExit(f"bench_child: scenario {scenario}: no runs")
    gap = max(1, len(specs) // lanes)
    return [specs[(i * len(specs) // lanes + i % gap) % len(specs)] for i in range(lanes)]


def kernel(scenario: str, lanes: int, steps: int, engine: str = "numba",
           min_cpu_s: float = 0.3) -> dict:
    """Wall and CPU seconds of simulating the scenario's runs once (one batch per shape): the
    whole set simulated again until ``min_cpu_s`` of CPU is spent (a 1-lane figure of a few
    milliseconds would be timer noise), per pass."""
    from purevfh.engine.batching import group_into_batches, make_batch
    from purevfh.engine.dispatch import simulate

    specs = scenario_specs(scenario, lanes, steps)
    batches = [make_batch(g) for g in group_into_batches(specs, max(1, len(specs)))]
    simulate(make_batch(scenario_specs(scenario, 1, 3)), engine=engine)  # load / compile
    w0, c0 = time.perf_counter(), time.process_time()
    passes = 0
    while passes == 0 or time.process_time() - c0 < min_cpu_s:
        robot_steps = 0
        for b in batches:
            robot_steps += int((simulate(b, engine=engine).end_step + 1).sum())
        passes += 1
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    return {"robot_steps": robot_steps, "wall_s": wall / passes, "cpu_s": cpu / passes,
            "passes": passes, "lanes": len(specs), "batches": len(batches)}


def irsim(steps: int, seed: int = 0) -> dict:
    """IR-SIM 2.12: one diff-drive robot with a 180-beam 360 deg 6 m lidar among 20 static
    circles in a 20 m box (drawn like the standard scenario's), headless. The world is written
    as the YAML file irsim.make reads (keys from IR-SIM's world/robot/lidar2d parameters:
    irsim/env/env_base.py, world/world.py, world/sensors/lidar2d.py of the 2.12.0 wheel)."""
    import irsim
    import numpy as np

    rng = np.random.default_rng([seed, 0])
    obstacles = []
    while len(obstacles) < 20:
        x, y = rng.uniform(0.5, 19.5, 2)
        if np.hypot(x - 2.0, y - 2.0) > 1.5:
            obstacles.append({"shape": {"name": "circle", "radius": float(rng.uniform(0.2, 0.6))},
                              "state": [float(x), float(y), 0.0]})
    world = {
        "world": {"height": 20, "width": 20, "step_time": IRSIM_DT_S, "offset": [0, 0],
                  "collision_mode": "unobstructed", "control_mode": "auto"},
        "robot": [{"kinematics": {"name": "diff"}, "shape": {"name": "circle", "radius": 0.2},
                   "state": [2, 2, 0], "goal": [18, 18, 0], "behavior": {"name": "dash"},
                   "sensors": [{"name": "lidar2d", "range_min": 0.0, "range_max": 6.0,
                                "angle_range": 2 * np.pi, "number": 180, "scan_time": IRSIM_DT_S,
                                "noise": False}]}],
        "obstacle": obstacles,
    }
    env = _irsim_env(irsim, world)
    env.step()  # first step: lazy set-up
    w0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        env.step()
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    scan = env.get_lidar_scan()
    env.end(0)
    x, y = (float(v) for v in np.asarray(env.robot.state).ravel()[:2])
    return {"robot_steps": steps, "wall_s": wall, "cpu_s": cpu, "final_xy_m": [x, y],
            "beams": len(scan["ranges"]), "irsim": getattr(irsim, "__version__", "?")}


def _irsim_env(irsim, world: dict):
    """irsim.make on the world dict, headless (no display, no plot)."""
    import tempfile

    import yaml

    with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as f:
        yaml.safe_dump(world, f)
    try:
        return irsim.make(f.name, display=False, headless=True, log_level="WARNING")
    finally:
        os.unlink(f.name)


def _tree_hwm(root: int, exclude: set[int], peaks: dict[int, int]) -> None:
    """Update ``peaks`` (pid -> VmHWM [kB], the process's peak RSS) for every descendant of
    ``root`` (from /proc) except ``exclude``."""
    children: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(d))
    todo = list(children.get(root, []))
    while todo:
        pid = todo.pop()
        todo.extend(children.get(pid, []))
        if pid in exclude:
            continue
        try:
            with open(f"/proc/{pid}/status") as f:
                hwm = next((int(x.split()[1]) for x in f if x.startswith("VmHWM:")), 0)
        except (OSError, ValueError):
            continue
        peaks[pid] = max(peaks.get(pid, 0), hwm)


def wrap(log: str, cmd: list[str]) -> dict:
    """Run ``cmd`` (output to ``log``) as a child subreaper and reap the whole tree; a thread
    samples the peak RSS (VmHWM) of the client's descendants every 0.1 s."""
    import ctypes
    import subprocess
    import threading

    libc = ctypes.CDLL(None, use_errno=True)
    subreaper = libc.prctl(36, 1, 0, 0, 0) == 0  # PR_SET_CHILD_SUBREAPER
    peaks: dict[int, int] = {}
    done = threading.Event()
    w0 = time.perf_counter()
    with open(log, "w") as out:
        p = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT)

        def sample():
            while not done.wait(0.1):
                _tree_hwm(os.getpid(), {p.pid}, peaks)

        t = threading.Thread(target=sample, daemon=True)
        t.start()
        _, status, ru = os.wait4(p.pid, 0)
        p.returncode = os.waitstatus_to_exitcode(status)
    wall_client = time.perf_counter() - w0
    others = []
    deadline = time.perf_counter() + 120.0
    while time.perf_counter() < deadline:  # the orphans (forkserver, its workers' parent)
        try:
            pid, _, r = os.wait4(-1, os.WNOHANG)
        except ChildProcessError:
            break
        if pid == 0:
            time.sleep(0.02)
            continue
        others.append({"pid": pid, "cpu_s": r.ru_utime + r.ru_stime})
    done.set()
    t.join()
    wall = time.perf_counter() - w0
    cpu = ru.ru_utime + ru.ru_stime
    return {"returncode": p.returncode, "wall_s": wall, "client_wall_s": wall_client,
            "cpu_s": cpu + sum(o["cpu_s"] for o in others), "client_cpu_s": cpu,
            "client_maxrss_kb": ru.ru_maxrss, "subreaper": subreaper,
            "workers_peak_rss_kb": max(peaks.values(), default=0), "reaped": others}


def main(argv: list[str]) -> int:
    mode = argv[0] if argv else ""
    if mode == "wrap" and len(argv) >= 4 and argv[2] == "--":
        out = wrap(argv[1], argv[3:])
    elif mode == "kernel" and len(argv) == 2:
        a = json.loads(argv[1])
        out = kernel(a["scenario"], int(a["lanes"]), int(a["steps"]), a.get("engine", "numba"),
                     float(a.get("min_cpu_s", 0.3)))
    elif mode == "irsim" and len(argv) == 2:
        a = json.loads(argv[1])
        out = irsim(int(a["steps"]), int(a.get("seed", 0)))
    else:
        print("usage: bench_child.py kernel JSON | irsim JSON | wrap LOG -- CMD...",
              file=sys.stderr)
        return 2
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
