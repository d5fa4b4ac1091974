"""`purevfh params`, `config`, `run --from`, `show` (columns, groups, formats, width), shell
completion, `--version`, the TOML writer and the helpers behind `run`'s progress."""

from __future__ import annotations

import io
import json
import math
import tomllib

import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from purevfh.cli import toml as cli_toml
from purevfh.cli.app import app
from purevfh.engine.runner import run_batch
from purevfh.store.experiment import Experiment
from purevfh.study import config, space

from .test_cli_options import words  # noqa: F401 - the shared experiment fixture
from .test_cli_output import BASE

runner = CliRunner()


# --- params ---------------------------------------------------------------------------------
def test_params_json_lists_every_parameter_with_its_default():
    r = runner.invoke(app, ["params", "--format", "json"])
    assert r.exit_code == 0, r.output
    items = json.loads(r.output)
    assert [i["name"] for i in items] == list(config.PARAMS)  # schema order, all of them
    by = {i["name"]: i for i in items}
    for name, p in config.PARAMS.items():
        assert by[name]["default"] == p.default
    # Units: the schema's own (sectors for sector counts), else the doc's [..] or the suffix.
    assert by["pure_pursuit.speed_mps"]["unit"] == "m/s"
    assert by["robot.max_angular_accel_radps2"]["unit"] == "rad/s^2"
    assert by["vfh.d_max_m"]["unit"] == "m"
    assert by["vfh.sectors"]["unit"] == "sectors"
    assert by["vfh.sectors"]["range"] == ">= 8 and <= 3600 (0.1 deg sectors)"
    assert by["sensor.fov_deg"]["range"] == "> 0 and <= 360"
    assert by["pure_pursuit.speed_mps"]["meaning"] == "cruise linear velocity"


def test_params_section_markdown_and_table():
    r = runner.invoke(app, ["params", "vfh", "--format", "markdown"])
    assert r.exit_code == 0, r.output
    lines = r.output.strip().splitlines()
    n_vfh = sum(k.startswith("vfh.") for k in config.PARAMS)
    assert len(lines) == 2 + n_vfh  # header, rule, one row per [vfh] parameter
    assert lines[0] == "| parameter | type | default | unit | range | meaning |"
    assert ("| `vfh.sectors` | int | `180` | sectors | >= 8 and <= 3600 (0.1 deg sectors) |"
            in r.output)
    r = runner.invoke(app, ["params", "vfh"])
    assert r.exit_code == 0 and f"{n_vfh} parameters of [vfh]" in r.output  # brackets kept
    r = runner.invoke(app, ["params", "vhf"])
    assert r.exit_code == 2 and "did you mean vfh?" in r.output


# --- config / run --from ----------------------------------------------------------------------
def test_config_of_a_run_reruns_to_the_same_id_and_metrics(words, tmp_path):  # noqa: F811
    root = words["root"]
    stored = Experiment("words", root).read_metrics()
    rid = stored["run_id"].iloc[1]
    r = runner.invoke(app, ["config", "words", rid[:7], "--root", str(root)])
    assert r.exit_code == 0, r.output
    doc = tomllib.loads(r.output)
    assert "sweep" not in doc and "scenarios" not in doc
    assert doc["experiment"]["name"] == f"words-{rid[:8]}"
    f = tmp_path / "one.toml"
    f.write_text(r.output)
    r = runner.invoke(app, ["run", str(f), "--root", str(tmp_path / "e"), "--record", "none"])
    assert r.exit_code == 0, r.output
    again = Experiment(f"words-{rid[:8]}", tmp_path / "e").read_metrics()
    # The same resolved run: the same id (a hash of every parameter, waypoint and obstacle) and,
    # the simulation being deterministic, exactly the same metrics.
    assert list(again["run_id"]) == [rid]
    cols = [c for c in stored.columns if c not in ("wall_time_s", "written_ns")]
    want = stored[stored["run_id"] == rid][cols].reset_index(drop=True)
    pd.testing.assert_frame_equal(again[cols].reset_index(drop=True), want)
    # run --from gives the same run without a file.
    r = runner.invoke(app, ["run", "--from", "words", rid, "--root", str(root), "--name",
                            "again", "--record", "none"])
    assert r.exit_code == 0, r.output
    assert list(Experiment("again", root).read_metrics()["run_id"]) == [rid]


def test_config_writes_a_file(words, tmp_path):  # noqa: F811
    rid = Experiment("words", words["root"]).read_metrics()["run_id"].iloc[0]
    out = tmp_path / "x.toml"
    r = runner.invoke(app, ["config", "words", rid, "--root", str(words["root"]), "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert tomllib.loads(out.read_text())["scenario"]["path"] == "p"


scalars = (st.booleans() | st.integers(-2**63, 2**63 - 1) | st.text(max_size=8)
           | st.floats(allow_nan=False))
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=3)
                      | st.dictionaries(st.text(max_size=5), inner, max_size=3), max_leaves=8)


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(st.text(max_size=6), st.dictionaries(st.text(max_size=6), values,
                                                            max_size=4), max_size=4))
def test_toml_writer_round_trips(doc):
    # The writer's contract: tomllib reads back exactly the document written, for any keys
    # (quoted when not bare), strings (escaped), ints, floats (repr: shortest exact text),
    # bools, arrays and nested tables.
    assert tomllib.loads(cli_toml.dumps(doc)) == doc


def test_toml_writer_special_values():
    text = cli_toml.dumps({"a": {"inf": math.inf, "q": 'say "hi"\n', "pure_pursuit.k": 1e-05}})
    assert tomllib.loads(text) == {"a": {"inf": math.inf, "q": 'say "hi"\n',
                                         "pure_pursuit.k": 1e-05}}
    assert '"pure_pursuit.k" = 1e-05' in text  # a dotted key is one quoted key, not a path


# --- show -----------------------------------------------------------------------------------
def test_show_columns_csv_and_json(words):  # noqa: F811
    root = str(words["root"])
    m = Experiment("words", words["root"]).read_metrics()
    r = runner.invoke(app, ["show", "words", "--root", root, "--columns", "cte_rms_m,outcome",
                            "--format", "csv", "--by", "cte_rms_m"])
    assert r.exit_code == 0, r.output
    got = pd.read_csv(io.StringIO(r.stdout))
    assert list(got.columns) == ["run_id", "label", "cte_rms_m", "outcome"]
    want = m.sort_values("cte_rms_m", kind="stable")
    assert list(got["run_id"]) == list(want["run_id"])
    assert list(got["cte_rms_m"]) == list(want["cte_rms_m"])  # full precision, not 3 decimals
    r = runner.invoke(app, ["show", "words", "--root", root, "--columns", "sim_time_s",
                            "--format", "json", "--top", "1"])
    assert [set(x) for x in json.loads(r.stdout)] == [{"run_id", "label", "sim_time_s"}]


def test_show_group_by_gives_counts_success_rate_and_means(words):  # noqa: F811
    m = Experiment("words", words["root"]).read_metrics()
    r = runner.invoke(app, ["show", "words", "--root", str(words["root"]), "--group-by",
                            "sim.max_time_s", "--columns", "cte_rms_m", "--format", "json"])
    assert r.exit_code == 0, r.output
    rows = {g["sim.max_time_s"]: g for g in json.loads(r.stdout)}
    # Two lookaheads per time limit; 3 s always times out, 25 s always reaches the goal.
    assert rows[3.0]["runs"] == 2 and rows[3.0]["success_rate"] == 0.0
    assert rows[25.0]["runs"] == 2 and rows[25.0]["success_rate"] == 1.0
    assert rows[25.0]["errors"] == 0
    want = m[m["sim.max_time_s"] == 25.0]["cte_rms_m"].mean()
    assert rows[25.0]["cte_rms_m"] == pytest.approx(want, rel=1e-12)


def test_show_table_fits_80_columns_without_truncating_numbers(words):  # noqa: F811
    m = Experiment("words", words["root"]).read_metrics()
    r = runner.invoke(app, ["show", "words", "--root", str(words["root"])],
                      env={"COLUMNS": "80"})
    assert r.exit_code == 0, r.output
    lines = r.stdout.splitlines()
    assert max(len(ln) for ln in lines) <= 80
    assert "…" not in r.stdout
    # Every metric of the first columns appears whole, with its 3 decimals.
    for col in ("sim_time_s", "path_length_ratio", "cte_rms_m", "cte_max_m"):
        for v in m[col]:
            assert f"{v:.3f}" in r.stdout, (col, v)
    assert "columns left out at this width" in r.stdout  # and the rest are named
    r = runner.invoke(app, ["show", "words", "--root", str(words["root"]), "--group-by",
                            "pure_pursuit.lookahead_m"], env={"COLUMNS": "80"})
    assert r.exit_code == 0 and max(len(ln) for ln in r.stdout.splitlines()) <= 80


# --- completion, version --------------------------------------------------------------------
def _complete(words_line: str, cword: int):
    r = runner.invoke(app, [], prog_name="purevfh",
                      env={"_PUREVFH_COMPLETE": "complete_bash", "COMP_WORDS": words_line,
                           "COMP_CWORD": str(cword)})
    assert r.exit_code == 0, r.output
    return r.stdout.split()


def test_completion_of_experiments_and_run_ids(words):  # noqa: F811
    root = str(words["root"])
    names = _complete(f"purevfh show --root {root} wo", 4)
    assert "words" in names
    rid = Experiment("words", words["root"]).read_metrics()["run_id"].sort_values().iloc[0]
    got = _complete(f"purevfh record --root {root} words {rid[:3]}", 5)
    assert rid in got


def test_version():
    r = runner.invoke(app, ["--version"])
    assert r.exit_code == 0 and r.stdout.strip() == "purevfh 0.1.0"


# --- run's batches ----------------------------------------------------------------------------
def test_run_batches_do_not_change_results():
    # purevfh run simulates in the sweep's batches (purevfh.study.plan.choose_batch_lanes). Lanes
    # are independent, so one lane per batch must give the numbers of one big batch.
    doc = tomllib.loads(BASE)
    cfg = config.parse(doc, "t.toml")
    specs, _ = space.expand(cfg, {"pure_pursuit.lookahead_m": [0.5, 1.0, 1.5],
                                 "sim.max_time_s": 6.0})
    whole = run_batch(specs).metrics
    parts = [run_batch([s]) for s in specs]
    assert len(parts) == 3
    got = pd.concat([p.metrics for p in parts], ignore_index=True)
    pd.testing.assert_frame_equal(got.drop(columns="wall_time_s"),
                                  whole.drop(columns="wall_time_s"))


def test_docs_define_every_metric_and_readme_links_them():
    from pathlib import Path

    from purevfh.engine.metrics import METRIC_COLUMNS

    repo = Path(__file__).resolve().parents[1]
    doc = (repo / "docs" / "metrics.md").read_text()
    for col in METRIC_COLUMNS:
        assert f"| `{col}` |" in doc, col  # one table row per metric column
    readme = (repo / "README.md").read_text()
    assert "docs/metrics.md" in readme and "purevfh params" in readme
