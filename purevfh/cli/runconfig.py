"""The resolved config of one stored run: ``purevfh config EXP RUN_ID`` and ``run --from``.

A stored run is rebuilt from its parameter columns and the manifest's config
(:func:`purevfh.study.rebuild.specs_from_metrics`, which checks the rebuilt run id). Its config is
then every parameter with its resolved value, the run's path as explicit waypoints and its
layout as written in the original config, with no ``[sweep]`` or ``[[scenarios]]``: one run.
The document is parsed and expanded again before it is returned, so a config that would not
reproduce the stored run id is never printed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from purevfh.model.errors import StoreError


def run_config(exp, wanted: str) -> tuple[dict[str, Any], Any, Any]:
    """(TOML document, its Config, RunSpec) of one stored run; ``wanted`` is a run id, a unique
    id prefix or a unique label. The Config's source is a name in the original config's
    directory (``from-<exp>-<run_id>.toml``, not a file), so relative grid files resolve there
    and the manifest of an experiment run from it points there too."""
    from purevfh.model.params import PARAMS
    from purevfh.study.rebuild import experiment_specs

    spec = experiment_specs(exp, [wanted])[0]
    manifest = exp.read_manifest()
    raw = manifest.get("config", {})
    base_dir = str(manifest.get("config_dir") or exp.dir)
    p = spec.params
    doc: dict[str, Any] = {"experiment": {
        "name": f"{exp.name}-{spec.run_id[:8]}",
        "description": f"run {spec.run_id} ({spec.label}) of experiment {exp.name}"}}
    for k in PARAMS:
        section, name = k.split(".", 1)
        doc.setdefault(section, {})[name] = p[k]
    if p["scenario.barn_world"] >= 0:  # a BARN world names its own path and layout
        doc["paths"], doc["layouts"] = {}, {}
    else:
        doc["paths"] = {p["scenario.path"]: spec.waypoints}
        layout = dict(raw.get("layouts", {}).get(p["scenario.layout"], {}))
        if isinstance(layout.get("grid"), dict) and "grid" in spec.layout:
            # The content hash makes loading the printed config check that the file is the same.
            layout["grid"] = {**layout["grid"], "sha256": spec.layout["grid"]["sha256"]}
        doc["layouts"] = {p["scenario.layout"]: layout}
    source = str(Path(base_dir) / f"from-{exp.name}-{spec.run_id}.toml")
    return doc, check_reproduces(doc, base_dir, spec.run_id, source), spec


def check_reproduces(doc: dict[str, Any], base_dir: str, run_id: str, source: str):
    """The Config of ``doc``; StoreError unless it expands to exactly the run ``run_id``."""
    from purevfh.model.errors import ConfigError
    from purevfh.study.config import parse
    from purevfh.study.space import expand

    try:
        cfg = parse(doc, source, base_dir=base_dir)
        specs, _ = expand(cfg)
    except ConfigError as e:
        raise StoreError(f"{source}: the rebuilt config does not load: {e}") from None
    if [s.run_id for s in specs] != [run_id]:
        raise StoreError(f"{source}: the rebuilt config gives run ids "
                         f"{[s.run_id for s in specs]}, not {run_id}")
    return cfg


def run_config_text(exp, wanted: str) -> str:
    """The TOML text of one run, with a header saying where it came from and how to re-run it."""
    from purevfh.model.spec import MODEL_VERSION

    from . import toml as cli_toml

    doc, cfg, spec = run_config(exp, wanted)
    base_dir = Path(cfg.source).parent
    head = [f"# Run {spec.run_id} ({spec.label}) of experiment {exp.name}, model version "
            f"{MODEL_VERSION}, written by purevfh config.",
            "# Re-run it (same run id, same metrics): purevfh run THIS_FILE"]
    layout = doc["layouts"].get(spec.params["scenario.layout"], {})
    if "grid" in layout:
        head.append(f"# Its grid file is named as in the original config, relative to {base_dir}"
                    " (the name is part of the run id): save this file there, or use "
                    f"purevfh run --from {exp.name} {spec.run_id}")
    return "\n".join(head) + "\n\n" + cli_toml.dumps(doc)


def config_from_run(exp, wanted: str):
    """The Config of one stored run, ready for ``purevfh run`` (``run --from EXP RUN_ID``)."""
    return run_config(exp, wanted)[1]
