"""Which runs to record: the rules of ``--record`` (``missed[:N]``, ``failed``, ``best:N``,
``all``, ...) over an experiment's metrics, and run ids (or unique prefixes) given by the user.
"""

from __future__ import annotations

import difflib
import random

import pandas as pd

from purevfh.model.errors import (
    ConfigError,
    StoreError,  # noqa: F401 - re-exported
)
from purevfh.store.experiment import Experiment, open_experiment  # noqa: F401 - re-exported

from .viewer import rerun_binary  # noqa: E402,F401 - the viewer binary, re-exported


def check_rule(rule: str) -> None:
    """Raise ConfigError if ``rule`` is not a valid selection rule (see :func:`select_runs`)."""
    select_runs(pd.DataFrame({"run_id": ["x"], "success": [True], "status": ["ok"],
                              "time_to_goal_s": [1.0], "cte_rms_m": [0.0]}), rule)


def select_runs(metrics: pd.DataFrame, rule: str, seed: int = 0) -> list[str]:
    """Run ids to record. ``rule``: ``missed`` (all runs that did not reach the goal, errors
    included; ``failed`` is an alias) | ``missed:N`` (N of them, seeded sample) | ``all`` |
    ``none`` | ``sample:N`` (N random runs, seeded) | ``best:N`` (the N successful runs with the
    smallest ``time_to_goal_s``, ties by ``cte_rms_m``), or several joined with ``+`` (union,
    e.g. ``missed+sample:3``). Order follows the metrics rows."""
    if metrics is None or len(metrics) == 0:
        return []
    ids = list(metrics["run_id"])
    chosen: set[str] = set()
    for part in str(rule).strip().lower().split("+"):
        name, _, arg = part.strip().partition(":")
        if name in ("all", "none") and arg:
            raise ConfigError(f"--record {rule}: {name} takes no argument")
        if name == "none":
            continue
        if name == "all":
            chosen.update(ids)
        elif name in ("missed", "failed"):
            bad = ~metrics["success"].astype(bool)
            if "status" in metrics:
                bad |= metrics["status"] != "ok"
            failed = list(metrics.loc[bad, "run_id"])
            if arg:
                try:
                    k = int(arg)
                    if k < 0:
                        raise ValueError
                except ValueError:
                    raise ConfigError(f"--record {rule}: {name}:N needs an integer N >= 0"
                                      ) from None
                failed = random.Random(seed).sample(failed, min(k, len(failed)))
            chosen.update(failed)
        elif name in ("sample", "best"):
            try:
                k = int(arg)
                if k < 0:
                    raise ValueError
            except ValueError:
                raise ConfigError(f"--record {rule}: {name}:N needs an integer N >= 0") from None
            if name == "sample":
                chosen.update(random.Random(seed).sample(ids, min(k, len(ids))))
            else:
                ok = metrics[metrics["success"].astype(bool)]
                order = ok.sort_values(["time_to_goal_s", "cte_rms_m"], kind="stable")
                chosen.update(order["run_id"].head(k))
        else:
            raise ConfigError(f"--record {rule}: expected missed, missed:N (alias failed), all, "
                              f"none, sample:N or best:N (joined with +)")
    return [i for i in ids if i in chosen]


def resolve_run_ids(metrics: pd.DataFrame, wanted: list[str], experiment: str = "") -> list[str]:
    """Full run ids for ids, unique id prefixes or labels; StoreError with close matches."""
    ids = [] if metrics is None or len(metrics) == 0 else list(metrics["run_id"])
    labels = {} if not ids else dict(zip(metrics["label"], metrics["run_id"], strict=False))
    label_count = {} if not ids else metrics["label"].value_counts().to_dict()
    out = []
    for w in wanted:
        if w in ids:
            out.append(w)
            continue
        pre = [i for i in ids if i.startswith(w)]
        if len(pre) == 1:
            out.append(pre[0])
            continue
        if len(pre) > 1:
            raise StoreError(f"run id prefix {w!r} is ambiguous in {experiment}: "
                             f"{', '.join(pre[:5])}")
        if w in labels and label_count[w] == 1:
            out.append(labels[w])
            continue
        if label_count.get(w, 0) > 1:
            same = list(metrics.loc[metrics["label"] == w, "run_id"])
            raise StoreError(f"label {w!r} is ambiguous in {experiment}: {len(same)} runs have "
                             f"it ({', '.join(i[:8] for i in same[:5])}"
                             f"{', ...' if len(same) > 5 else ''}); give a run id")
        near = difflib.get_close_matches(w, ids + list(labels), n=3, cutoff=0.3)
        hint = f"; close matches: {', '.join(near)}" if near else ""
        raise StoreError(f"no run {w!r} in experiment {experiment} ({len(ids)} runs){hint}")
    return out
