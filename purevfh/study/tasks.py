"""What a sweep's workers run: one batch simulated into metric and trajectory rows (and, for a
:class:`RecordingBatch`, its recording). Workers never write the store; the sweep process does.
"""

from __future__ import annotations

import hashlib
import os
import signal
import time
import traceback

import numpy as np
import pandas as pd

from purevfh.engine.metrics import METRIC_COLUMNS, METRIC_DTYPES
from purevfh.engine.runner import param_columns, run_batch
from purevfh.model.spec import RunSpec

#: Environment variable of the test suite's fault injection (see :func:`inject_fault`).
FAULT_ENV = "PUREVFH_FAULT_INJECT"


def batch_part_name(specs: list[RunSpec]) -> str:
    h = hashlib.sha256("".join(sorted(s.run_id for s in specs)).encode()).hexdigest()[:12]
    return f"{time.time_ns():020d}-{h}"


def error_rows(specs: list[RunSpec], message: str, attempt: int = 1) -> pd.DataFrame:
    """Rows for runs that raised: the parameter columns, null metrics, the error message."""
    df = param_columns(specs)
    for col in METRIC_COLUMNS:
        kind = METRIC_DTYPES.get(col, "float64")
        df[col] = pd.array([None] * len(df), dtype=kind)
    df["outcome"] = "error"
    df["success"] = False
    df["status"] = "error"
    df["error"] = message
    df["wall_time_s"] = np.nan
    df["attempt"] = np.int64(attempt)
    return df


def inject_fault(specs: list[RunSpec]) -> None:
    """Fault injection for the test suite: with ``PUREVFH_FAULT_INJECT=kill:<run id>`` a worker
    kills itself (SIGKILL) when its batch holds that run, as an out-of-memory kill would.
    Unset in normal use; costs one environment lookup per batch."""
    rule = os.environ.get(FAULT_ENV, "")
    if rule.startswith("kill:") and any(s.run_id == rule[5:] for s in specs):
        os.kill(os.getpid(), signal.SIGKILL)


def execute_batch(specs: list[RunSpec], trajectories: str, engine: str = "auto"):
    """Worker entry point: run one batch; if it raises, run its lanes one by one so only the
    failing runs are marked ``error``. Returns (metrics, trajectories or None), plus the
    overview samples of a RecordingBatch with rule ``all``."""
    inject_fault(specs)
    try:
        if isinstance(specs, RecordingBatch):
            metrics, trajs, samples = specs.run(trajectories, engine)
            if samples is not None:  # for the parent's experiment overview
                return metrics, trajs, samples
            return metrics, trajs
        out = run_batch(specs, trajectories=trajectories, engine=engine)
        return out.metrics, out.trajectories
    except Exception:  # noqa: BLE001 - any failure of a run is recorded, the sweep goes on
        if len(specs) == 1:
            msg = traceback.format_exc(limit=-1).strip().splitlines()[-1]
            return error_rows(specs, msg), None
    metrics, trajs = [], []
    for s in specs:
        m, t = execute_batch([s], trajectories, engine)
        metrics.append(m)
        if t is not None:
            trajs.append(t)
    return (pd.concat(metrics, ignore_index=True),
            pd.concat(trajs, ignore_index=True) if trajs else None)


def record_bytes(specs: list[RunSpec], detail: str = "full") -> dict[str, bytes]:
    """Worker entry point of recording: the ``.rrd`` of each run, as bytes for the client to
    write (workers never touch the store, so a cluster needs no shared filesystem)."""
    import tempfile

    from purevfh.recording.run import record_specs

    with tempfile.TemporaryDirectory(prefix="purevfh-rec-") as tmp:
        return {p.stem: p.read_bytes() for p in record_specs(specs, tmp, detail)}


class RecordingBatch(list):
    """A batch of specs whose worker also records the lanes that rule ``rule`` surely chooses
    (``all``; ``missed``/``failed`` without N) right after simulating them, from the batch's own
    result (no re-simulation), into one batch recording (:mod:`purevfh.recording.batch`): at
    ``full`` detail the batch runs with the compiled engine's capture (``capture="lanes"``: each
    lane's captured steps, no held copy), in parts streamed to the file one after the other
    (:meth:`run`). Files are written atomically (temporary + rename) into ``out_dir``, one
    writer per batch. A failure to record is left to :func:`record_chosen`,
    which records whatever is still missing."""

    def __init__(self, specs, out_dir: str, rule: str, detail: str = "summary"):
        super().__init__(specs)
        self.out_dir = out_dir
        self.rule = rule
        self.detail = detail
        self.capture = "lanes" if detail == "full" else False

    def parts(self) -> list[list[RunSpec]]:
        """The lanes simulated together, in the batch's order: at full detail parts of at most
        :data:`purevfh.model.budget.RECORD_BATCH_BYTES` of capture (by the batch's costliest
        run), else the whole batch."""
        from purevfh.model import budget

        if not self.capture or not len(self):
            return [list(self)]
        per_lane = max(budget.run_bytes(s.params, len(s.layout.get("movers", [])), capture=True)
                       for s in self)
        k = max(1, budget.RECORD_BATCH_BYTES // per_lane)
        return [list(self[i:i + k]) for i in range(0, len(self), k)]

    def run(self, trajectories: str, engine: str = "auto"):
        """Simulate the batch part by part (:meth:`parts`) and stream each part's chosen lanes
        to the batch recording (:class:`purevfh.recording.batch.BatchWriter`) before the next
        part runs, so a worker holds one part's capture. Returns (metrics, trajectories or None,
        overview samples or None); a failure to record drops the recording (left to
        :func:`record_chosen`), a failure to simulate raises (the file is not kept)."""
        from purevfh.recording.batch import BatchWriter

        everything = "all" in {q.strip() for q in self.rule.lower().split("+")}
        metrics, trajs, samples = [], [], []
        writer = BatchWriter(list(self), self.out_dir, self.detail)
        try:
            writer.open()
        except Exception:  # noqa: BLE001 - results matter more; record_chosen retries
            writer = None
        try:
            for part in self.parts():
                out = run_batch(part, trajectories=trajectories, engine=engine,
                                capture=self.capture)
                metrics.append(out.metrics)
                if out.trajectories is not None:
                    trajs.append(out.trajectories)
                if everything and samples is not None:
                    samples = _with_samples(samples, part, out.result)
                missed = ~out.metrics["success"].astype(bool).to_numpy()
                lanes = [i for i in range(len(part)) if everything or missed[i]]
                if writer is not None and lanes:
                    try:
                        writer.add(part, out.result, lanes)
                    except Exception:  # noqa: BLE001 - as above
                        writer.abort()
                        writer = None
                del out
        except BaseException:
            if writer is not None:
                writer.abort()
            raise
        if writer is not None:
            try:
                writer.close()
            except Exception:  # noqa: BLE001 - as above
                writer.abort()
        return (pd.concat(metrics, ignore_index=True),
                pd.concat(trajs, ignore_index=True) if trajs else None,
                _merged_samples(samples) if everything else None)


def _with_samples(samples: list | None, part: list[RunSpec], result) -> list | None:
    """``samples`` plus the overview samples of ``part`` (None once one part has none)."""
    try:  # what the experiment overview shows of the batch (purevfh.recording.overview)
        from purevfh.recording.overview import lane_samples

        return samples + [lane_samples(part, result)]
    except Exception:  # noqa: BLE001 - record_chosen simulates what has none
        return None


def _merged_samples(samples: list | None) -> dict | None:
    """The overview samples of several parts as those of one batch (lane_samples' layout)."""
    if not samples:
        return None
    if len(samples) == 1:
        return samples[0]
    out = {"run_id": [r for s in samples for r in s["run_id"]]}
    for key in samples[0].keys() - {"run_id", "offsets"}:  # the per-lane and per-point arrays
        out[key] = np.concatenate([s[key] for s in samples])
    shift = np.cumsum([0] + [s["offsets"][-1] for s in samples[:-1]])
    out["offsets"] = np.concatenate([samples[0]["offsets"][:1]] + [
        s["offsets"][1:] + k for s, k in zip(samples, shift, strict=True)])
    return out
