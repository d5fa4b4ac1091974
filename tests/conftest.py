"""Shared fixtures: small configs and worlds built in code."""

from __future__ import annotations

from pathlib import Path

import pytest

from purevfh.study import config, space

REPO = Path(__file__).resolve().parents[1]
SEED_CONFIG = REPO / "configs" / "seed.toml"
BOUNDS = [-6.0, -4.0, 16.0, 8.0]  # far enough that the walls do not block VFH on the path


def make_config(extra: dict | None = None, **sections) -> config.Config:
    """A one-scenario config: straight path (1, 2) -> (9, 2) in an open box (BOUNDS)."""
    doc = {
        "paths": {"straight": [[1.0, 2.0], [9.0, 2.0]]},
        "layouts": {"box": {"bounds": BOUNDS}},
        "scenario": {"path": "straight", "layout": "box"},
        "sim": {"max_time_s": 30.0},
    }
    doc.update(sections)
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
    """A small sweep config: path (1, 2) -> (6, 2) in an open box and past a pillar at
    (3.5, 2), lookahead {0.5, 1.0} x layout {box, pillar} x ``seeds`` seeds (4 * seeds runs),
    6 s each; shared by the store, fault and Dask tests."""
    return f"""
[experiment]
name = "{name}"
[paths]
p = [[1, 2], [6, 2]]
[layouts.box]
bounds = [-6, -4, 16, 8]
[layouts.pillar]
bounds = [-6, -4, 16, 8]
circles = [[3.5, 2.0, 0.4]]
[scenario]
path = "p"
layout = "box"
[sim]
max_time_s = 6.0
[sensor]
noise_std_m = 0.02
[sweep]
"pure_pursuit.lookahead_m" = [0.5, 1.0]
"scenario.layout" = ["box", "pillar"]
seeds = {seeds}
"""


def assert_one_line_error(result, *needles):
    """A CLI refusal as the project promises it: exit code 2, one line, no traceback, naming
    each of ``needles``."""
    assert result.exit_code == 2, result.output
    out = result.output.strip()
    assert "Traceback" not in out and len(out.splitlines()) == 1, out
    for n in needles:
        assert n in out, out
