"""A sweep's plan: the runs of a config, those already stored, and the batches still to run.

Planning is read-only; :func:`plan` refuses (one line, :class:`SweepError`) an experiment written
from another config or model version unless ``force`` replaces it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from purevfh.engine.batching import group_into_batches
from purevfh.model.errors import ConfigError, SweepError
from purevfh.model.spec import MODEL_VERSION, RunSpec
from purevfh.store.experiment import Experiment, ExperimentLock, config_diff, config_hash
from purevfh.store.parts import completed_ids
from purevfh.store.salvage import stamped

from . import config as cfgmod
from .space import SweepSpace, expand

#: Grids larger than this need an explicit yes (``--yes``).
MAX_RUNS_WITHOUT_CONFIRM = 10_000


def check_run_count(n_runs: int, yes: bool, command: str = "sweep") -> None:
    """Refuse more than :data:`MAX_RUNS_WITHOUT_CONFIRM` runs without ``yes`` (``--yes``), in
    one line, before anything runs or is written: a mistyped axis should not start hours of
    work. Read when called (tests lower the limit)."""
    if n_runs > MAX_RUNS_WITHOUT_CONFIRM and not yes:
        raise ConfigError(f"--yes: the config expands to {n_runs} runs (limit "
                          f"{MAX_RUNS_WITHOUT_CONFIRM} without --yes); pass --yes to {command} "
                          f"them, or inspect the grid with purevfh sweep CONFIG --dry-run")


#: Upper bound of lanes per batch (memory: ~0.1 MB per lane and 1,000 steps in the reference).
MAX_LANES = 256


MIN_LANES = 8


@dataclass
class Plan:
    """What a sweep would do: all runs, the ones still to run, and their batches."""

    experiment: Experiment
    specs: list[RunSpec]
    todo: list[RunSpec]
    skipped: int
    space: SweepSpace
    batches: list[list[RunSpec]]
    #: Why the stored runs are replaced as a whole ("" = they are kept): another model
    #: version, or a changed config, with force.
    replace: str = ""
    config_hash: str = ""
    overrides: dict[str, Any] = field(default_factory=dict)
    force: bool = False
    workers: int = 1
    batch_lanes: int | None = None
    min_task_s: float = 0.0  # seconds of simulation an automatic batch carries at least
    lock_entry: object = None  # the lock hold this plan was made under (None: no lock)


def choose_batch_lanes(n_runs: int, workers: int, min_lanes: int = 0) -> int:
    """Lanes per batch: enough batches to keep every worker busy (about 4 each, for load balance
    and a useful progress bar), at least MIN_LANES and at most MAX_LANES; then at least
    ``min_lanes`` (an executor's per-task overhead, see :func:`lanes_for_seconds`)."""
    per = math.ceil(n_runs / max(1, 4 * workers))
    return int(max(min(MAX_LANES, max(MIN_LANES, per)), min_lanes))


#: CPU seconds a lane costs per step of its time limit (``sim.max_time_s / sim.dt_s``), end to
#: end in a worker (kernel, metrics, tables): the seed study took 21.4 CPU-s for 8,640 lanes of
#: 2,400 steps each (most end early at the goal or a collision). An estimate for sizing tasks,
#: never for results.
SECONDS_PER_LANE_STEP = 1.0e-6


def lanes_for_seconds(seconds: float, specs: list[RunSpec]) -> int:
    """Lanes whose simulation takes about ``seconds`` (SECONDS_PER_LANE_STEP times the mean
    step limit of ``specs``); 0 when ``seconds`` is 0. The recorded arrays of such a batch stay
    near 0.05 GB per second of simulation (~104 bytes per lane-step)."""
    if seconds <= 0 or not specs:
        return 0
    steps = sum(s.params["sim.max_time_s"] / s.params["sim.dt_s"] for s in specs) / len(specs)
    return max(1, math.ceil(seconds / (max(1.0, steps) * SECONDS_PER_LANE_STEP)))


#: The model version of stored runs whose manifest is lost and whose parts carry no stamp.
UNKNOWN = "unknown"


def known_manifest(exp: Experiment, man: dict | None = None) -> dict:
    """The manifest, or as much of it as the parts tell when it holds no config (lost, or
    rebuilt by ``check --repair``): the model version and config hash stamped in every part
    (:func:`purevfh.store.salvage.stamped`)."""
    man = exp.read_manifest() if man is None else man
    return man if "config" in man else {**stamped(exp), **man}


def stored_model_version(exp: Experiment, man: dict | None = None) -> str | None:
    """The model version of the runs stored in ``exp`` (None when it stores none): the
    manifest's; ``1`` for a manifest without the field that holds its config (written before
    version 2); :data:`UNKNOWN` when neither the manifest nor the parts say."""
    if not (exp.parts("metrics") or exp.parts("errors")):
        return None
    man = known_manifest(exp, man)
    if "model_version" in man:
        return str(man["model_version"])
    return "1" if "config" in man else UNKNOWN


def stored_run_ids(exp: Experiment) -> set[str]:
    """Every run id with a row in ``metrics/`` or ``errors/``."""
    return completed_ids(exp) | {r for df in exp.frames("errors", True, columns=["run_id"])
                                 for r in df["run_id"]}


def _lost_identity(exp: Experiment, man: dict, specs: list[RunSpec], force: bool) -> str:
    """For stored runs whose model version or config is unknown (the manifest lost, parts
    without stamps): "" when some of them are runs of this config (a run id hashes the model
    version and the resolved config, so an equal id is the same run); else a SweepError, or
    with ``force`` the reason to replace them."""
    ids = stored_run_ids(exp)
    if ids & {s.run_id for s in specs}:
        return ""
    lost = "was rebuilt without it" if "manifest_rebuilt" in man else "is lost"
    if not force:
        raise SweepError(f"experiment {exp.dir}: its manifest {lost} and none of its {len(ids)} "
                         f"stored runs is a run of this config, so their model version and "
                         f"config are unknown: sweep into a new --name, or add --force to "
                         f"replace them")
    return "runs of an unknown model version and config (the manifest was lost)"


def _config_change(exp: Experiment, man: dict, cfg: cfgmod.Config, new_hash: str,
                   force: bool) -> str:
    """"" when the stored config is ``cfg``'s (by hash); else a SweepError naming the
    difference, or with ``force`` the reason to replace the stored runs."""
    old_hash = man.get("config_hash") or config_hash(man["config"])
    if old_hash == new_hash:
        return ""
    if "config" in man:
        diff = config_diff(man["config"], cfg.raw) or "content differs"
    else:
        diff = ("content differs; the manifest that held the config was lost or rebuilt "
                "without it, so the difference cannot be named")
    if not force:
        raise SweepError(f"experiment {exp.dir} was written from another config ({diff}): "
                         f"sweep into a new --name to keep both, or add --force to replace "
                         f"its runs")
    return f"config changed ({diff})"


def plan(cfg: cfgmod.Config, overrides: dict[str, Any] | None, exp: Experiment,
         workers: int = 1, force: bool = False, batch_lanes: int | None = None,
         expanded: tuple[list[RunSpec], SweepSpace] | None = None, min_task_s: float = 0.0) -> Plan:
    """The plan of a sweep of ``cfg`` into ``exp``. Read-only; call it with ``exp.lock()``
    held when the plan will be run (:func:`run_sweep` re-plans otherwise).

    Raises a one-line SweepError when the experiment has damaged parts, holds runs of another
    model version or of a config whose non-axis content differs (unless ``force``).
    ``expanded``: the config's ``expand(cfg, overrides)`` when the caller validated it already
    (before taking the lock, so a bad config writes nothing). ``min_task_s``: seconds of
    simulation each automatic batch should carry at least (the executor's per-task overhead,
    see :func:`choose_batch_lanes`; 0 = the local pool's batches)."""
    if batch_lanes is not None and batch_lanes < 1:
        raise SweepError(f"--batch-lanes: must be >= 1 (or 0 for automatic), got {batch_lanes}")
    specs, space = expanded if expanded is not None else expand(cfg, overrides)
    damaged = exp.damaged()
    if damaged:
        raise SweepError(damaged[0].line(exp.name))
    man = known_manifest(exp)
    replace = ""
    stored = stored_model_version(exp, man)
    if stored == UNKNOWN or (stored is not None and not {"config", "config_hash"} & set(man)):
        replace = _lost_identity(exp, man, specs, force)
    elif stored is not None and stored != MODEL_VERSION:
        if not force:
            raise SweepError(f"experiment {exp.dir} holds runs of model version {stored}, this "
                             f"purevfh simulates model version {MODEL_VERSION}: sweep into a new "
                             f"--name, or add --force to replace them")
        replace = f"model version {stored}"
    new_hash = config_hash(cfg.raw)
    if stored is not None and not replace and {"config", "config_hash"} & set(man):
        replace = _config_change(exp, man, cfg, new_hash, force)
    done = set() if (force or replace) else completed_ids(exp)
    todo = [s for s in specs if s.run_id not in done]
    lanes = batch_lanes or choose_batch_lanes(len(todo), workers,
                                              lanes_for_seconds(min_task_s, todo))
    return Plan(exp, specs, todo, len(specs) - len(todo), space, group_into_batches(todo, lanes),
                replace=replace, config_hash=new_hash, overrides=dict(overrides or {}),
                force=force, workers=workers, batch_lanes=batch_lanes, min_task_s=min_task_s,
                lock_entry=ExperimentLock.hold_of(exp))
