"""The size budget of runs and batches: what one run, one batch and one grid may cost.

Every limit is a named constant with its reasoning, so a config that would explode (a billion
steps, a billion-point axis) is refused before anything is allocated, and a large valid grid is
split into batches that fit (:func:`purevfh.engine.batching.group_into_batches`). Pure Python, no
NumPy: the config checks import it.

Memory of a batch is ``lanes x rows x bytes per lane and step``, ``rows = steps + 1``: both
engines allocate their recorded per-step arrays for every lane up to the batch's longest run.
"""

from __future__ import annotations

import math
import sys
from typing import Any

from .errors import ConfigError

#: Longest time loop of one run [steps] (``ceil(sim.max_time_s / sim.dt_s)``). At dt = 0.05 s it
#: is 10,000 s simulated (the seed study needs 2,400 steps). The compiled kernel runs ~0.5 M
#: robot-steps/s, so a run costs at most ~0.4 s; the NumPy reference, which re-simulates runs
#: for recordings, ~1.3 k steps/s for one lane: ~2.5 minutes.
MAX_STEPS_PER_RUN = 200_000

#: Peak bytes per lane and recorded step of simulating a batch and computing its metrics and
#: trajectory table (``purevfh.engine.runner.run_batch``). Measured with tracemalloc on batches of
#: timed-out lanes: 234 B in either engine (13 float64 recorded fields = 104 B, the reference's
#: held copy, the metric temporaries); rounded up.
BYTES_PER_LANE_STEP = 256

#: Bytes per lane and step without the captured arrays of a re-simulation for a recording
#: (reference engine: 13 recorded float64 fields, their held copy and the row index).
CAPTURE_BASE_BYTES = 216

#: Most memory one batch may take [bytes]. One batch runs per worker and the project machine has
#: 2 cores, so two workers stay within 2 GiB; a batch of 256 lanes x 2,401 steps (the seed study)
#: takes 157 MB.
MAX_BATCH_BYTES = 1 << 30

#: Most memory a sweep worker's simulation with capture may take at once when it records a
#: batch at full detail [bytes]: the worker simulates and records the batch in parts of this
#: size (lanes are independent, so the parts give the same numbers) and streams each part to the
#: batch's recording, instead of capturing all of a batch's lanes at once (256 seed-study lanes
#: captured ~1.2 GB: the capture buffers get 2 MiB transparent huge pages, so the rows a lane
#: did not run are resident too). Estimated with capture_bytes_per_lane_step: ~22 lanes of the
#: seed study's 360 sectors, ~38 of 180.
RECORD_BATCH_BYTES = 256 << 20

#: Most runs one expanded grid may hold (scenarios x axes x seeds). Expanding keeps every
#: resolved run in memory (~1.3 kB and ~36 us each, measured on the seed study), so the limit is
#: ~650 MB and ~20 s of planning before the first batch starts; at ~1 M robot-steps/s on 2
#: workers it is ~10 minutes of simulation per 1,000 steps per run.
MAX_GRID_RUNS = 500_000


def steps_per_run(max_time_s: float, dt_s: float) -> int:
    """Time steps of a run (the loop of purevfh.sim.simulate, same expression); a non-finite
    ratio counts as more than any limit."""
    q = max_time_s / dt_s - 1e-9
    return int(math.ceil(q)) if math.isfinite(q) else sys.maxsize


#: Bytes per step of the captured tracks when a run predicts (vfh.prediction != none): 8 rows
#: (the tracker's MAX_TRACKS) of 7 float64 (model.interface.CAPTURE_FIELDS["tracks"]).
CAPTURE_TRACK_BYTES = 8 * 7 * 8


def capture_bytes_per_lane_step(beams: int, sectors: int, movers: int, tracks: bool = False
                                ) -> int:
    """Bytes per lane and step of a captured re-simulation (recordings): per step the float32
    ranges and smoothed histogram, the int32 valley bounds, the lookahead point and the movers
    (3 float64 each), each held twice (recorded, then copied lane-major), plus the recorded
    fields. Measured with tracemalloc: 3,144 B for 180 beams, 180 sectors, no movers. With
    ``tracks`` the captured tracks too (CAPTURE_TRACK_BYTES, held twice the same way)."""
    per_step = (4 * beams + 4 * sectors + 2 * 4 + 2 * 8 + 3 * 8 * movers
                + (CAPTURE_TRACK_BYTES if tracks else 0))
    return CAPTURE_BASE_BYTES + 2 * per_step


def lane_step_bytes(params: dict[str, Any], movers: int = 0, capture: bool = False) -> int:
    """Bytes per lane and step of a run with these resolved parameters."""
    if capture:
        return capture_bytes_per_lane_step(int(params["sensor.beams"]),
                                           int(params["vfh.sectors"]), movers,
                                           params.get("vfh.prediction", "none") != "none")
    return BYTES_PER_LANE_STEP


def run_bytes(params: dict[str, Any], movers: int = 0, capture: bool = False) -> int:
    """Memory of one run alone in a batch [bytes]."""
    rows = steps_per_run(params["sim.max_time_s"], params["sim.dt_s"]) + 1
    return rows * lane_step_bytes(params, movers, capture)


def fmt_bytes(n: float) -> str:
    """``1.5 GiB``-style size."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if abs(n) < 1024 or unit == "TiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TiB"  # pragma: no cover - the loop returns


def check_run_size(params: dict[str, Any], movers: int, where: str) -> str | None:
    """Why one run is too large to simulate (and to record: failed runs are re-simulated with
    capture by default), or None. Names the keys and the limit."""
    steps = steps_per_run(params["sim.max_time_s"], params["sim.dt_s"])
    if steps > MAX_STEPS_PER_RUN:
        return (f"{where}sim.max_time_s / sim.dt_s: {params['sim.max_time_s']:g} s at "
                f"{params['sim.dt_s']:g} s is {steps} steps per run (limit {MAX_STEPS_PER_RUN} "
                "steps, budget.MAX_STEPS_PER_RUN)")
    need = run_bytes(params, movers, capture=True)
    if need > MAX_BATCH_BYTES:
        return (f"{where}sensor.beams / vfh.sectors / sim.max_time_s: one run of {steps + 1} "
                f"recorded steps x {lane_step_bytes(params, movers, capture=True)} B per step "
                f"({params['sensor.beams']} beams, {params['vfh.sectors']} sectors, {movers} "
                f"movers, as recorded for replay) needs {fmt_bytes(need)} (limit "
                f"{fmt_bytes(MAX_BATCH_BYTES)} per batch, budget.MAX_BATCH_BYTES)")
    return None


#: Most worker processes of a sweep: each holds one batch of up to MAX_BATCH_BYTES, so more
#: processes than cores only add memory (64 GiB at this limit).
MAX_WORKERS = 64


def check_workers(workers: int, option: str = "--workers") -> int:
    """A sweep's worker count (0 = one per core) within [0, MAX_WORKERS]; for the CLI's
    ``sweep --workers``. Raises ConfigError naming the option and the limit."""
    if isinstance(workers, bool) or not isinstance(workers, int) or not (
            0 <= workers <= MAX_WORKERS):
        raise ConfigError(f"{option}: must be an integer >= 0 and <= {MAX_WORKERS} (0 = one per "
                          f"core; budget.MAX_WORKERS), got {workers!r}")
    return workers


def check_batch_lanes(lanes: int, option: str = "--batch-lanes") -> int:
    """Lanes per batch (0 = automatic) within [0, MAX_GRID_RUNS]; for the CLI's
    ``sweep --batch-lanes``. Larger batches than the memory budget allows are split anyway
    (purevfh.engine.batching.group_into_batches)."""
    if isinstance(lanes, bool) or not isinstance(lanes, int) or not 0 <= lanes <= MAX_GRID_RUNS:
        raise ConfigError(f"{option}: must be an integer >= 0 and <= {MAX_GRID_RUNS} (0 = "
                          f"automatic; budget.MAX_GRID_RUNS), got {lanes!r}")
    return lanes

#: Most obstacles in one layout (circles, rectangles, walls, movers and generated circles
#: together). The generator tries up to 200 candidates per circle, so its worst case stays ~1 s;
#: the per-lane obstacle arrays stay below 250 kB.
MAX_OBSTACLES = 10_000
