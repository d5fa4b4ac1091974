"""What the parts still tell of a lost manifest, for ``purevfh check --repair`` to rebuild it.

A manifest holds the config as given (paths, layouts, the directory map files resolve from),
the axes, the model version, the run count, every invocation and the provenance (git, packages,
host, times). The parts hold, per run, every parameter (dotted columns) and the outcome, and
each part written since issue 26 is stamped with the model version and config hash of its sweep
(:func:`purevfh.store.experiment.part_stamps`). So a rebuilt manifest has:

* ``runs``: the finished runs stored;
* ``axes``: the parameters that differ between the stored runs, with their values (the grid's
  points not run yet, and whether keys were zipped, cannot be told);
* ``model_version`` and ``config_hash``: when every part carries the same stamp (parts of an
  older purevfh carry none: then the next sweep recognises its runs by their ids, which hash
  the model version and the resolved config, see :func:`purevfh.study.plan.plan`);
* ``status`` ``rebuilt`` and ``manifest_rebuilt`` saying when, from what, and what was lost.

Not rebuilt (:data:`LOST`): the config as given, so ``record``, ``replay`` and ``config``
cannot re-simulate until the experiment's config is swept again (which skips every stored run
and writes a whole manifest), and the history and provenance, which stay lost.
"""

from __future__ import annotations

from typing import Any

from purevfh import __version__
from purevfh.model.params import PARAMS

from .experiment import Experiment, part_stamps
from .provenance import now_iso

#: What a manifest holds that no part tells.
LOST = ("config", "config_path", "config_dir", "description", "mode", "invocations",
        "command", "git", "packages", "host", "platform", "python", "times")
#: The stamps a rebuilt manifest takes from the parts when all of them agree.
STAMPED = ("model_version", "config_hash")


def stamped(exp: Experiment) -> dict[str, str]:
    """Each of :data:`STAMPED` that every metrics and errors part carries with one value."""
    stamps = [part_stamps(p) for kind in ("metrics", "errors") for p in exp.parts(kind)]
    out = {}
    for key in STAMPED:
        values = {s.get(key) for s in stamps}
        if stamps and len(values) == 1 and None not in values:
            out[key] = values.pop()
    return out


def varying_parameters(frames: list) -> dict[str, list]:
    """The parameter columns with more than one value across ``frames``, their sorted values."""
    import pandas as pd

    if not frames:
        return {}
    rows = pd.concat(frames, ignore_index=True)
    out = {}
    for key in PARAMS:
        if key in rows:
            values = set(rows[key].dropna().tolist())
            if len(values) > 1:
                out[key] = sorted(values)
    return out


def manifest_from_parts(exp: Experiment, why: str) -> dict[str, Any]:
    """The manifest of ``exp`` as far as its readable parts tell it (see the module); ``why``
    the old one was lost (``damaged``, ``missing``)."""
    ok, _ = exp.scan("metrics", columns=None)
    errors, _ = exp.scan("errors")
    done = [df[df["status"] == "ok"] for _, df in ok]
    run_ids = set().union(*(set(df["run_id"]) for df in done)) if done else set()
    now = now_iso()
    return {
        "experiment": exp.name,
        "status": "rebuilt",
        "runs": len(run_ids),
        "axes": varying_parameters([*done, *(df for _, df in errors)]),
        **stamped(exp),
        "invocations": [],
        "written_at": now,
        "manifest_rebuilt": {"at": now, "why": why, "by": f"purevfh {__version__}",
                             "from": f"{len(ok)} metrics parts, {len(errors)} errors parts",
                             "lost": list(LOST)},
    }
