"""The report's output directory: stale files of an earlier report removed (and nothing else),
-o checked before any work (an existing file, under a file, not writable, someone else's
index.html), atomic writes that leave an earlier report intact on failure, and the progress
callback. Experiments are the synthetic ones of test_report."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.report import output
from purevfh.report.build import build_report
from purevfh.report.errors import ReportError

from .test_report import LA, make_experiment

REPO = Path(__file__).resolve().parents[1]
runner = CliRunner()


def _one_line(r) -> str:
    msg = (r.output + (r.stderr if hasattr(r, "stderr") else "")).strip()
    assert "Traceback" not in msg
    assert len(set(msg.splitlines())) == 1, msg
    return msg


def _linked(out: Path) -> set[str]:
    """The figures and tables the report's Markdown links (with each table's Parquet twin)."""
    md = (out / "report.md").read_text()
    links = set(re.findall(r"\((figures/[^)]+\.png|tables/[^)]+\.csv)\)", md))
    return links | {f[:-4] + ".parquet" for f in links if f.endswith(".csv")}


def _on_disk(out: Path) -> set[str]:
    return {str(p.relative_to(out)) for d in ("figures", "tables") for p in (out / d).iterdir()}


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    root = tmp_path_factory.mktemp("files")
    # "wide" sweeps lookahead x speed (heat map, two-parameter tables); "narrow" only the
    # lookahead, so its report has fewer figures and tables under other names. Small on
    # purpose: one layout, one waypoint set, one seed.
    kw = {"lookaheads": (0.5, 1.0), "seeds": 1, "layouts": ("open",), "paths": ("wp1",),
          "trajectories": False}
    make_experiment(root, "wide", **kw)
    make_experiment(root, "narrow", speeds=(0.5,), **kw)
    make_experiment(root, "narrow2", speeds=(0.5,), **kw)
    build_report(["wide"], root, root / "wide_report")
    return root


def _wide_report(store: Path, tmp_path: Path) -> Path:
    """A copy of the report of "wide" (built once per module)."""
    return Path(shutil.copytree(store / "wide_report", tmp_path / "rep"))


def test_stale_files_of_an_earlier_report_are_removed_user_files_kept(store, tmp_path):
    out = _wide_report(store, tmp_path)
    first = _on_disk(out)
    assert first == _linked(out)
    (out / "figures" / "my_sketch.png").write_bytes(b"not ours")
    (out / "notes.txt").write_text("mine")
    res = build_report(["narrow"], store, out)
    # on disk: exactly what the new report links, plus the user's files
    assert _on_disk(out) == _linked(out) | {"figures/my_sketch.png"}
    assert "figures/heatmap_lookahead_m_speed_mps.png" in first - _on_disk(out)
    assert (out / "notes.txt").read_text() == "mine"
    removed = {str(p.relative_to(out)) for p in res["removed"]}
    assert removed == first - _linked(out) and removed
    listed = json.loads((out / output.MANIFEST).read_text())["files"]
    assert set(listed) == _linked(out) | {"index.html", "report.md"}


def test_a_report_without_manifest_is_cleaned_from_its_markdown(store, tmp_path):
    """A report written before report-files.json existed: its report.md links every figure and
    table it wrote, and those are what the next report removes."""
    out = _wide_report(store, tmp_path)
    first = _on_disk(out)
    (out / output.MANIFEST).unlink()
    build_report(["narrow"], store, out)
    assert _on_disk(out) == _linked(out)
    assert first - _on_disk(out)


def test_manifest_entries_outside_the_report_are_never_removed(store, tmp_path):
    out = _wide_report(store, tmp_path)
    keep = tmp_path / "precious.txt"
    keep.write_text("x")
    (out / "figures" / "old.png").write_bytes(b"stale")
    m = json.loads((out / output.MANIFEST).read_text())
    m["files"] += ["../precious.txt", "/etc/hostname", "figures/../../precious.txt",
                   "figures/old.png", "notes.txt"]
    (out / output.MANIFEST).write_text(json.dumps(m))
    build_report(["narrow"], store, out)
    assert keep.read_text() == "x" and not (out / "figures" / "old.png").exists()


def test_out_onto_an_existing_file_is_one_line(store, tmp_path):
    target = tmp_path / "README.md"
    target.write_text("# my readme\n")
    r = runner.invoke(app, ["report", "narrow", "--root", str(store), "-o", str(target)])
    assert r.exit_code == 2
    msg = _one_line(r)
    assert f"-o {target}: exists and is not a directory" in msg
    assert target.read_text() == "# my readme\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["README.md"]
    # under a file: the same one line, before any work
    with pytest.raises(ReportError, match="is a file, not a directory"):
        build_report(["narrow"], store, target / "sub")


def test_out_onto_an_existing_file_real_process(store, tmp_path):
    """The same through a real `purevfh report` process: exit code 2, one line on stderr."""
    target = tmp_path / "README.md"
    target.write_text("# my readme\n")
    env = dict(os.environ, PYTHONPATH=str(REPO))
    r = subprocess.run([sys.executable, "-m", "purevfh.cli", "report", "narrow", "--root",
                        str(store), "-o", str(target)], capture_output=True, text=True,
                       timeout=120, env=env)
    assert r.returncode == 2, r.stderr
    assert r.stdout == "" and len(r.stderr.strip().splitlines()) == 1
    assert "exists and is not a directory" in r.stderr and "Traceback" not in r.stderr
    assert target.read_text() == "# my readme\n"


def test_someone_elses_index_html_is_not_overwritten(store, tmp_path):
    out = tmp_path / "site"
    out.mkdir()
    (out / "index.html").write_text("<html>my site</html>")
    with pytest.raises(ReportError, match="is not a purevfh report"):
        build_report(["narrow"], store, out)
    assert (out / "index.html").read_text() == "<html>my site</html>"
    assert sorted(p.name for p in out.iterdir()) == ["index.html"]


def test_out_not_writable_is_one_line_and_writes_nothing(store, tmp_path, monkeypatch):
    """A read-only directory (emulated: the tests run as root, who may write anywhere): the
    write probe fails, so the report stops with one line before computing anything."""
    def refuse(*a, **k):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(output, "temporary_for", refuse)  # the write probe's temporary
    out = tmp_path / "ro" / "rep"
    (tmp_path / "ro").mkdir()
    r = runner.invoke(app, ["report", "narrow", "--root", str(store), "-o", str(out)])
    assert r.exit_code == 2
    msg = _one_line(r)
    assert f"-o {out}: cannot write in {tmp_path / 'ro'}: Permission denied" in msg
    assert list((tmp_path / "ro").iterdir()) == []


def test_a_failed_write_leaves_the_earlier_report_whole(store, tmp_path, monkeypatch):
    out = _wide_report(store, tmp_path)
    before = {p: p.read_bytes() for p in (out / "index.html", out / "report.md",
                                         out / output.MANIFEST)}
    real, calls = output.atomic_write_bytes, []

    def flaky(path, data):
        calls.append(path)
        if len(calls) == 4:  # a few figures are through, then the disk refuses
            raise OSError(28, "No space left on device")
        real(path, data)

    monkeypatch.setattr(output, "atomic_write_bytes", flaky)
    with pytest.raises(ReportError, match="No space left on device"):
        build_report(["narrow"], store, out)
    # the earlier report's pages and manifest are untouched, no temporary file is left over
    assert {p: p.read_bytes() for p in before} == before
    assert not [p for p in out.rglob("*") if p.name.startswith(".")]


def test_progress_callback_counts_to_the_end(store, tmp_path):
    seen = []
    build_report(["narrow", "narrow2"], store, tmp_path / "rep", metrics=["cte_rms_m"],
                 progress=lambda step, done, total: seen.append((step, done, total)))
    totals = {t for _, _, t in seen}
    assert len(totals) == 1
    total = totals.pop()
    # loading + comparison + 6 sections per experiment + writing
    assert total == 1 + 1 + 6 * 2 + 1
    done = [d for _, d, _ in seen]
    assert done == sorted(done) and done[0] == 0 and seen[-1] == ("done", total, total)
    steps = [s for s, _, _ in seen]
    assert "narrow: trade-offs" in steps and "narrow2: trajectory overlays" in steps
    assert steps.index("writing the files") == len(steps) - 2


def test_cli_report_with_progress_writes_and_lists(store, tmp_path):
    out = tmp_path / "rep"
    r = runner.invoke(app, ["report", "narrow", "--root", str(store), "-o", str(out),
                            "--by", LA, "--metric", "cte_rms_m"])
    assert r.exit_code == 0, r.output
    assert "Traceback" not in r.output and (out / output.MANIFEST).exists()
