"""``purevfh bench --scenario ... [--against PATH] [--irsim] [--recording]``: speed figures
measured in fresh subprocesses, robot-steps per CPU-second beside wall, this checkout side by
side with another.

Every measurement is one subprocess running :mod:`purevfh.study.bench_child` as a file with
PYTHONPATH set to the checkout being measured (this one, "new"; ``--against PATH``, "old"), so
both checkouts run the same measuring code. Measurements alternate old/new (new first on even
repeats, old first on odd ones); each figure is the median of ``--repeats``. CPU seconds are
what the busy shared machine cannot steal: time.process_time in the kernel child; for a sweep
the CPU of the client and of every process it started, the pool workers and their forkserver
included (the child runs the sweep as a Linux child subreaper and reaps the orphaned forkserver
itself: plain RUSAGE_CHILDREN misses the workers, whose forkserver outlives the client).

Figures:

* kernel ``standard | seed | barn`` per lane count: the scenario's runs simulated in process
  (numba, kernels loaded first; repeated within the child until 0.3 CPU-s, per pass),
  robot-steps (end_step + 1) per CPU-second and per wall second.
  ``seed``: runs of configs/seed_study.toml's expanded space on its static layouts (rectangles
  and walls, range noise and dropouts on); ``barn``: runs of configs/barn.toml (course geometry,
  720-beam 270 deg laser, occupancy grids), evenly spaced through the space.
* end to end (``--e2e``, with ``seed`` / ``barn`` in ``--scenario``): ``purevfh sweep
  configs/seed_study.toml --record none --trajectories none`` (all 8,640 runs unless
  ``--seed-set`` narrows it) and ``configs/barn.toml`` on ``--barn-worlds`` evenly spaced
  worlds (x 16 runs each; 300 = all 4,800 runs), as fresh subprocesses with ``--sweep-workers``
  workers: wall, CPU (client + workers) and robot-steps per CPU-second, the robot-steps summed
  from the stored metrics (``steps`` + 1 per run).
* recording (``--recording``): the seed study on :data:`RECORDING_SET` (360 runs; ``--seed-set``
  overrides keys) with --record none, all at --record-detail summary, all at full: bytes of
  .rrd files per recorded robot-step, the workers' peak RSS (VmHWM, max over the client's
  descendants), and the time ratios summary/none and full/none, wall and CPU.
* IR-SIM (``--irsim``): one robot with a 180-beam 360 deg 6 m lidar among 20 circles in a 20 m
  box, headless, in the interpreter of ``--irsim-python``; robot-steps per CPU-second and
  purevfh's standard-scenario figure per core divided by it.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from purevfh.model.errors import ConfigError

CHILD = Path(__file__).with_name("bench_child.py")

SCENARIOS = ("standard", "seed", "barn")

#: The recording figures' subset of the seed study: 5 lookaheads x 3 thresholds x 12 scenarios
#: x 2 seeds = 360 runs (cruise 0.5 m/s, 180 sectors, the report's valley rule).
RECORDING_SET = {"pure_pursuit.speed_mps": "0.5", "vfh.sectors": "180",
                 "vfh.prev_direction_weight": "0"}

#: --record values per recording figure: none, every run at summary detail, every run at full.
RECORD_MODES = {"none": ("none", "full"), "summary": ("all", "summary"), "full": ("all", "full")}

BARN_RUNS_PER_WORLD = 16  # 2 modes x 2 VFH variants x 2 rules x 2 speeds (configs/barn.toml)


@dataclass(frozen=True)
class Side:
    """A checkout to measure: ``root`` holds ``purevfh/`` and ``configs/``."""

    name: str
    root: str
    python: str = sys.executable


@dataclass
class Figure:
    """One measured figure: its label, what to run, and the samples of each side."""

    label: str
    kind: str  # kernel | sweep | irsim
    args: dict
    samples: dict = field(default_factory=dict)  # side name -> list of measurement dicts


def this_root() -> str:
    return str(Path(__file__).resolve().parents[2])


def check_checkout(path: str, option: str = "--against") -> str:
    """A checkout path holding purevfh/__init__.py and configs/, else a one-line ConfigError."""
    p = Path(path).expanduser()
    if not (p / "purevfh" / "__init__.py").is_file():
        raise ConfigError(f"{option} {path}: no purevfh package there ({p}/purevfh/__init__.py "
                          "missing); give the root of a purevfh checkout")
    if not (p / "configs").is_dir():
        raise ConfigError(f"{option} {path}: no configs/ directory beside purevfh/")
    return str(p.resolve())


def parse_scenarios(text: str) -> list[str]:
    """``--scenario``: a comma list of standard | seed | barn."""
    out = [s.strip() for s in str(text).split(",") if s.strip()]
    bad = [s for s in out if s not in SCENARIOS]
    if bad or not out:
        raise ConfigError(f"--scenario: expected a comma list of {' | '.join(SCENARIOS)}, got "
                          f"{text!r}")
    return out


def check_scenarios(text: str) -> str:
    parse_scenarios(text)
    return text


def check_irsim_python(python: str) -> str:
    """An interpreter that imports irsim, else a one-line ConfigError saying how to get one."""
    try:
        r = subprocess.run([python, "-c", "import irsim"], capture_output=True, text=True,
                           timeout=120, check=False)
        ok = r.returncode == 0
    except OSError:
        ok = False
    if not ok:
        raise ConfigError(f"--irsim-python {python}: cannot import irsim; install IR-SIM in its "
                          "own venv (python3 -m venv ~/irsim-venv && ~/irsim-venv/bin/pip "
                          "install ir-sim==2.12.0) and pass --irsim-python "
                          "~/irsim-venv/bin/python")
    return python


def _run_child(side: Side, args: list[str], env_root: str | None, progress,
               cwd: str | None = None) -> dict:
    """Run bench_child with PYTHONPATH=``env_root`` in ``cwd``. A sweep's ``python -m`` puts its
    working directory first on sys.path, ahead of PYTHONPATH, so sweeps run in a directory
    outside every checkout (started in this checkout, the old side would import this one)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    if env_root is not None:
        env["PYTHONPATH"] = env_root
    env.setdefault("MPLBACKEND", "Agg")
    r = subprocess.run([side.python if env_root else args[0], str(CHILD), *args[1:]],
                       capture_output=True, text=True, check=False, env=env, cwd=cwd)
    if r.returncode != 0 or not r.stdout.strip():
        last = (r.stderr.strip().splitlines() or ["no output"])[-1]
        raise ConfigError(f"bench ({side.name}, {side.root}): {args[1]} failed: {last}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def measure_kernel(side: Side, args: dict, progress=None) -> dict:
    return _run_child(side, [side.python, "kernel", json.dumps(args)], side.root, progress)


def measure_irsim(side: Side, args: dict, progress=None) -> dict:
    return _run_child(side, [args["python"], "irsim", json.dumps({"steps": args["steps"]})],
                      None, progress)


def sweep_command(side: Side, args: dict, root: str) -> list[str]:
    """``purevfh sweep`` of the figure's config in ``side``'s checkout."""
    record, detail = RECORD_MODES[args.get("record", "none")]
    cmd = [side.python, "-m", "purevfh.cli", "sweep", str(Path(side.root) / "configs" /
                                                          args["config"]),
           "--root", root, "--name", "bench", "--record", record, "--record-detail", detail,
           "--trajectories", "none", "--workers", str(args["workers"]), "--yes"]
    for k, v in args.get("set", {}).items():
        cmd += ["--set", f"{k}={v}"]
    return cmd


def stored_robot_steps(exp_dir: Path) -> tuple[int, int]:
    """(runs, robot-steps) of an experiment's metrics: sum of ``steps`` + 1 (end_step is the
    last step's index, as the kernel figure's end_step + 1)."""
    import pandas as pd

    files = sorted(p for p in exp_dir.rglob("*.parquet")  # any partitioning under metrics/
                   if "metrics" in p.relative_to(exp_dir).parts)
    if not files:
        return 0, 0
    steps = pd.concat([pd.read_parquet(f, columns=["steps"]) for f in files])["steps"].dropna()
    return len(steps), int((steps.astype("int64") + 1).sum())


def measure_sweep(side: Side, args: dict, progress=None) -> dict:
    """A sweep as a fresh subprocess tree: wall, CPU of every process, robot-steps, .rrd
    bytes, the workers' peak RSS."""
    with tempfile.TemporaryDirectory(prefix="purevfh-bench-") as tmp:
        log = str(Path(tmp) / "sweep.log")
        out = _run_child(side, [side.python, "wrap", log, "--",
                                *sweep_command(side, args, tmp)], side.root, progress, cwd=tmp)
        if out["returncode"] != 0:
            last = (Path(log).read_text().strip().splitlines() or ["no output"])[-1]
            raise ConfigError(f"bench ({side.name}, {side.root}): sweep {args['config']} "
                              f"failed: {last}")
        exp = Path(tmp) / "bench"
        out["runs"], out["robot_steps"] = stored_robot_steps(exp)
        out["rrd_bytes"] = sum(p.stat().st_size for p in exp.rglob("*.rrd"))
        out.pop("reaped", None)
    return out


MEASURE = {"kernel": measure_kernel, "sweep": measure_sweep, "irsim": measure_irsim}


def plan_figures(scenarios: list[str], lanes: list[int], steps: int, *, e2e: bool,
                 recording: bool, irsim_python: str | None, seed_set: dict, barn_worlds: int,
                 sweep_workers: int, irsim_steps: int = 400) -> list[Figure]:
    """The figures of one bench invocation, in the order they are measured and printed."""
    figs = [Figure(f"kernel {s} {n} lanes", "kernel",
                   {"scenario": s, "lanes": n, "steps": steps, "engine": "numba"})
            for s in scenarios for n in lanes]
    if e2e and "seed" in scenarios:
        figs.append(Figure("sweep seed_study", "sweep",
                           {"config": "seed_study.toml", "workers": sweep_workers,
                            "set": dict(seed_set)}))
    if e2e and "barn" in scenarios:
        worlds = sorted({i * 300 // barn_worlds for i in range(barn_worlds)})
        sets = {} if barn_worlds >= 300 else {"scenario.barn_world": ",".join(map(str, worlds))}
        figs.append(Figure(f"sweep barn ({len(worlds)} worlds)", "sweep",
                           {"config": "barn.toml", "workers": sweep_workers, "set": sets}))
    if recording:
        for mode in RECORD_MODES:
            figs.append(Figure(f"record {mode}", "sweep",
                               {"config": "seed_study.toml", "workers": sweep_workers,
                                "record": mode, "set": {**RECORDING_SET, **seed_set}}))
    if irsim_python is not None:
        figs.append(Figure("irsim standard-like 1 robot", "irsim",
                           {"python": irsim_python, "steps": irsim_steps}))
    return figs


def run_figures(figs: list[Figure], sides: list[Side], repeats: int, progress=None) -> None:
    """Measure every figure ``repeats`` times per side, alternating the sides' order."""
    total = repeats * sum(1 if f.kind == "irsim" else len(sides) for f in figs)
    done = 0
    for r in range(repeats):
        order = sides if r % 2 == 0 else sides[::-1]
        for f in figs:
            for side in (order if f.kind != "irsim" else order[:1]):
                name = side.name if f.kind != "irsim" else "irsim"  # the same for every side
                done += 1
                if progress is not None:
                    progress(f"[{done}/{total}] {f.label}: {name} (repeat {r + 1})")
                f.samples.setdefault(name, []).append(MEASURE[f.kind](side, f.args))


def summarize(f: Figure) -> dict:
    """Medians per side, robot-steps per CPU-second and per wall second, new/old ratios."""
    out = {"figure": f.label, "kind": f.kind, "args": {k: v for k, v in f.args.items()
                                                       if k != "python"}}
    for name, ss in f.samples.items():
        steps = [s["robot_steps"] for s in ss]
        med = {k: statistics.median(s[k] for s in ss) for k in ss[0]
               if isinstance(ss[0][k], (int, float)) and not isinstance(ss[0][k], bool)}
        med.update(robot_steps=steps[-1], robot_steps_equal=len(set(steps)) == 1,
                   repeats=len(ss))
        med["robot_steps_per_cpu_s"] = med["robot_steps"] / med["cpu_s"] if med["cpu_s"] else 0.0
        med["robot_steps_per_s"] = med["robot_steps"] / med["wall_s"] if med["wall_s"] else 0.0
        if f.kind == "sweep" and med["robot_steps"]:
            med["bytes_per_robot_step"] = med.get("rrd_bytes", 0) / med["robot_steps"]
        out[name] = med
    if "new" in out and "old" in out:
        for k in ("robot_steps_per_cpu_s", "robot_steps_per_s"):
            out[f"ratio_{k}"] = out["new"][k] / out["old"][k] if out["old"][k] else float("nan")
    return out


def derived(rows: list[dict], sides: list[str]) -> dict:
    """Figures computed from others: recording ratios per side (bytes per recorded robot-step,
    workers' peak RSS, summary/none and full/none time, wall and CPU) and purevfh per core
    over IR-SIM per core for every standard-scenario kernel figure."""
    by = {r["figure"]: r for r in rows}
    out: dict = {}
    if all(f"record {m}" in by for m in RECORD_MODES):
        rec = {}
        for name in sides:
            none = by["record none"][name]
            d = {}
            for m in ("summary", "full"):
                x = by[f"record {m}"][name]
                d[m] = {"bytes_per_recorded_step": x.get("bytes_per_robot_step", 0.0),
                        "workers_peak_rss_mb": x["workers_peak_rss_kb"] / 1024,
                        "wall_ratio_to_none": x["wall_s"] / none["wall_s"],
                        "cpu_ratio_to_none": x["cpu_s"] / none["cpu_s"]}
            d["none"] = {"workers_peak_rss_mb": none["workers_peak_rss_kb"] / 1024}
            rec[name] = d
        out["recording"] = rec
    ir = next((r for r in rows if r["kind"] == "irsim"), None)
    if ir is not None:
        per = ir["irsim"]["robot_steps_per_cpu_s"]
        out["irsim"] = {"robot_steps_per_cpu_s": per, "purevfh_over_irsim_per_core": {
            f"{r['figure']} ({n})": r[n]["robot_steps_per_cpu_s"] / per
            for r in rows if r["kind"] == "kernel" and r["args"]["scenario"] == "standard"
            for n in sides if n in r and per}}
    return out


def _k(x: float) -> str:
    if x != x:
        return "-"
    return f"{x / 1e6:.2f}M" if x >= 1e6 else f"{x / 1e3:.1f}k" if x >= 1e3 else f"{x:.0f}"


def print_table(rows: list[dict], extra: dict, sides: list[str], repeats: int) -> None:
    """The compact human table: per figure and side, robot-steps, wall and CPU [s] (medians),
    robot-steps per wall second and per CPU-second; then new/old."""
    two = "old" in sides
    print(f"medians of {repeats}; rates in robot-steps per second of wall | per CPU-second"
          + ("; ratio = new / old" if two else ""))
    hdr = f"{'figure':<34} {'side':<5} {'steps':>9} {'wall s':>8} {'cpu s':>8} {'/wall':>8} " \
          f"{'/cpu':>8}"
    print(hdr + (f" {'ratio/wall':>10} {'ratio/cpu':>9}" if two else ""))
    for r in rows:
        for i, n in enumerate(x for x in (*sides, "irsim") if x in r):
            m = r[n]
            line = (f"{r['figure'] if i == 0 else '':<34} {n:<5} {m['robot_steps']:>9} "
                    f"{m['wall_s']:>8.3f} {m['cpu_s']:>8.3f} {_k(m['robot_steps_per_s']):>8} "
                    f"{_k(m['robot_steps_per_cpu_s']):>8}")
            if two and n == "new" and "ratio_robot_steps_per_cpu_s" in r:
                line += (f" {r['ratio_robot_steps_per_s']:>9.2f}x "
                         f"{r['ratio_robot_steps_per_cpu_s']:>8.2f}x")
            print(line)
    for n, d in extra.get("recording", {}).items():
        for m in ("summary", "full"):
            x = d[m]
            print(f"recording {m} ({n}): {x['bytes_per_recorded_step']:.0f} B per recorded step, "
                  f"workers' peak RSS {x['workers_peak_rss_mb']:.0f} MB (none: "
                  f"{d['none']['workers_peak_rss_mb']:.0f} MB), time / none: wall "
                  f"{x['wall_ratio_to_none']:.2f}x, CPU {x['cpu_ratio_to_none']:.2f}x")
    ir = extra.get("irsim")
    if ir is not None:
        print(f"IR-SIM: {_k(ir['robot_steps_per_cpu_s'])} robot-steps per CPU-second; "
              "purevfh / IR-SIM per core: " + ", ".join(
                  f"{k} {v:,.0f}x" for k, v in ir["purevfh_over_irsim_per_core"].items()))


def compare_main(scenarios: list[str], lanes: list[int], steps: int, *, against: str | None,
                 repeats: int, e2e: bool, recording: bool, irsim_python: str | None,
                 seed_set: dict, barn_worlds: int, sweep_workers: int, as_json: bool,
                 irsim_steps: int = 400) -> int:
    """Plan, measure (progress on stderr), print the table or JSON."""
    sides = [Side("new", this_root())]
    if against is not None:
        sides.append(Side("old", check_checkout(against)))
    figs = plan_figures(scenarios, lanes, steps, e2e=e2e, recording=recording,
                        irsim_python=irsim_python, seed_set=seed_set, barn_worlds=barn_worlds,
                        sweep_workers=sweep_workers, irsim_steps=irsim_steps)
    run_figures(figs, sides, repeats, lambda m: print(m, file=sys.stderr, flush=True))
    names = [s.name for s in sides]
    rows = [summarize(f) for f in figs]
    extra = derived(rows, names)
    if as_json:
        print(json.dumps({"sides": {s.name: s.root for s in sides}, "repeats": repeats,
                          "figures": rows, **extra}))
    else:
        print_table(rows, extra, names, repeats)
    return 0
