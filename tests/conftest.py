"""Shared fixtures: small configs and worlds built in code."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import NamedTuple

import pytest

from purevfh.cli import toml
from purevfh.study import config, space

REPO = Path(__file__).resolve().parents[1]
SEED_CONFIG = REPO / "configs" / "seed.toml"
BOUNDS = [-6.0, -4.0, 16.0, 8.0]  # far enough that the walls do not block VFH on the path

#: The base of the TOML test configs: an 8 m straight path p (1, 2) -> (9, 2) in an open box
#: (the bounds of BOUNDS, written as integers); at 0.5 m/s the goal needs ~16 s of simulated
#: time, so 25 s always arrives.
LINE = {
    "paths": {"p": [[1, 2], [9, 2]]},
    "layouts": {"box": {"bounds": [-6, -4, 16, 8]}},
    "scenario": {"path": "p", "layout": "box"},
    "sim": {"max_time_s": 25.0},
}
#: The small sweep shared by the sweep, store, fault and Dask tests: path (1, 2) -> (6, 2) in
#: the open box and past a pillar at (3.5, 2), lookahead {0.5, 1.0} x layout {box, pillar} x 2
#: seeds (8 runs; ``sweep={"seeds": n}`` gives 4 * n), 6 s each, 2 cm lidar noise.
SWEEP = {
    **LINE,
    "paths": {"p": [[1, 2], [6, 2]]},
    "layouts": {"box": {"bounds": [-6, -4, 16, 8]},
                "pillar": {"bounds": [-6, -4, 16, 8], "circles": [[3.5, 2.0, 0.4]]}},
    "sim": {"max_time_s": 6.0},
    "sensor": {"noise_std_m": 0.02},
    "sweep": {"pure_pursuit.lookahead_m": [0.5, 1.0], "scenario.layout": ["box", "pillar"],
              "seeds": 2},
}
#: make_config's base: the same straight path as LINE, named "straight", in floats, 30 s.
STRAIGHT = {
    "paths": {"straight": [[1.0, 2.0], [9.0, 2.0]]},
    "layouts": {"box": {"bounds": BOUNDS}},
    "scenario": {"path": "straight", "layout": "box"},
    "sim": {"max_time_s": 30.0},
}


class ConfigFile(NamedTuple):
    """A test config as the dict ``config.parse`` reads and, when written, its TOML file."""

    doc: dict
    path: Path | None

    @property
    def text(self) -> str:
        """The config as TOML (``purevfh.cli.toml``, floats by ``repr``: it reads back equal)."""
        return toml.dumps(self.doc)


def config_toml(directory: Path | None = None, name: str | None = None, *, base: dict = LINE,
                file: str | None = None, **sections) -> ConfigFile:
    """The one builder of test configs: ``base`` with ``[experiment] name = name`` (when given),
    each of ``sections`` replacing the base's table whole (``None`` drops it), so a test states
    every key it changes, and ``sweep`` merged into the base's ``[sweep]`` (so ``{"seeds": 4}``
    changes the seeds alone). Written to ``directory / file`` (default ``<name or c>.toml``)
    when ``directory`` is given."""
    doc = {} if name is None else {"experiment": {"name": name}}
    doc.update(copy.deepcopy(base))
    for section, table in sections.items():
        if table is None:
            doc.pop(section, None)
        elif section == "sweep":
            doc["sweep"] = {**doc.get("sweep", {}), **copy.deepcopy(table)}
        else:
            doc[section] = copy.deepcopy(table)
    out = ConfigFile(doc, None)
    if directory is not None:
        path = Path(directory) / (file or f"{name or 'c'}.toml")
        path.write_text(out.text)
        out = out._replace(path=path)
    return out


def make_config(extra: dict | None = None, **sections) -> config.Config:
    """A one-scenario config: straight path (1, 2) -> (9, 2) in an open box (BOUNDS)."""
    doc = config_toml(base=STRAIGHT, **sections).doc
    if extra:
        for k, v in extra.items():
            doc.setdefault(k, {}).update(v) if isinstance(v, dict) else doc.__setitem__(k, v)
    return config.parse(doc, "test.toml")


@pytest.fixture(scope="session")
def seed_specs():
    cfg = config.load(SEED_CONFIG)
    specs, _ = space.expand(cfg)
    return specs


def sweep_toml(name: str, seeds: int) -> str:
    """The TOML text of the shared small sweep (SWEEP) named ``name``, ``4 * seeds`` runs."""
    return config_toml(name=name, base=SWEEP, sweep={"seeds": seeds}).text


def assert_one_line_error(result, *needles):
    """A CLI refusal as the project promises it: exit code 2, one line, no traceback, naming
    each of ``needles``."""
    assert result.exit_code == 2, result.output
    out = result.output.strip()
    assert "Traceback" not in out and len(out.splitlines()) == 1, out
    for n in needles:
        assert n in out, out
