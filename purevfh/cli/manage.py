"""``purevfh rm``, ``mv``, ``tag`` and ``diff``: experiment management, printed. The changes are
the library's (:mod:`purevfh.store.manage`: under the experiment's lock, atomic), the comparison
too (:mod:`purevfh.store.diff`); this module asks, calls and formats."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from .app import EXP_ARGUMENT, ROOT_OPTION, Table, app, console, handle_errors
from .common import at_least, complete_experiment, print_error


@app.command("rm")
@handle_errors
def rm_(
    experiment: str = EXP_ARGUMENT,
    yes: bool = typer.Option(False, "--yes", "-y", help="Remove without asking."),
    root: Path = ROOT_OPTION,
) -> None:
    """Remove an experiment: its runs, recordings, manifest and tags. Refused while another
    command writes it; asks first unless --yes.

    \b
    Example: purevfh rm old_study --yes
    """
    from purevfh.model.errors import StoreError
    from purevfh.store.experiment import lock_holder, open_experiment
    from purevfh.store.manage import remove
    from purevfh.store.queries import run_counts

    exp = open_experiment(experiment, root)
    pid = lock_holder(exp)
    if pid is not None:
        raise StoreError(f"experiment {exp.dir} is being written by another command (pid "
                         f"{pid}); wait for it, then remove it")
    if not yes:
        runs = run_counts(exp)["runs"]
        try:
            ok = typer.confirm(f"remove experiment {exp.name} ({runs} runs, {exp.dir})?")
        except typer.Abort:  # no answer (end of input)
            ok = False
        if not ok:
            print_error(f"{exp.name} not removed (answer y, or add --yes)")
            raise typer.Exit(1)
    remove(exp)
    typer.echo(f"removed {exp.name} ({exp.dir})")  # plain lines: never wrapped


@app.command("mv")
@handle_errors
def mv_(
    experiment: str = EXP_ARGUMENT,
    new: str = typer.Argument(..., metavar="NEW", help="The new name (letters, digits, . _ -)."),
    root: Path = ROOT_OPTION,
) -> None:
    """Rename an experiment. Refused when NEW exists or another command writes the experiment.

    \b
    Example: purevfh mv seed_study seed_study_v2
    """
    from purevfh.store.experiment import check_name, open_experiment
    from purevfh.store.manage import rename

    check_name(new, "NEW")
    target = rename(open_experiment(experiment, root), new)
    typer.echo(f"renamed {experiment} to {target.name} ({target.dir})")


def _tag_line(name: str, tags: dict) -> str:
    note = f"; note: {tags['note']}" if tags["note"] else ""
    return f"{name}: tags {', '.join(tags['tags']) or '(none)'}{note}"


@app.command("tag")
@handle_errors
def tag_(
    experiment: str = EXP_ARGUMENT,
    tags: list[str] = typer.Argument(None, metavar="TAG", help="Tags to add."),
    note: str = typer.Option(None, "--note", help="Set the experiment's note (one line; '' "
                             "clears it)."),
    remove: list[str] = typer.Option([], "--remove", metavar="TAG",
                                     help="Tag to remove (repeatable)."),
    root: Path = ROOT_OPTION,
) -> None:
    """Add or remove tags and set a note of an experiment (shown by purevfh ls); without
    tags or options, print them.

    \b
    Example: purevfh tag seed_study baseline v3 --note "model version 3, lab-report grid"
    Example: purevfh tag seed_study --remove v3
    """
    from purevfh.store.experiment import open_experiment
    from purevfh.store.manage import read_tags, tag

    exp = open_experiment(experiment, root)
    if not tags and not remove and note is None:
        out = read_tags(exp)
    else:
        out = tag(exp, list(tags or []), list(remove), note)
    typer.echo(_tag_line(exp.name, out))


#: Longest value shown in a diff table [characters]; --json has every value whole.
MAX_VALUE_CHARS = 60


def _value(v) -> str:
    from purevfh.store.diff import MISSING

    text = v if v == MISSING else json.dumps(v, default=str)
    return text if len(text) <= MAX_VALUE_CHARS else text[:MAX_VALUE_CHARS - 1] + "…"


def _print_changes(title: str, changes, a: str, b: str, same: str) -> None:
    from rich.text import Text

    if not changes:
        typer.echo(f"{title}: {same}")
        return
    table = Table(title=Text(f"{title}: {len(changes)} differ"), title_justify="left")
    for h in ("key", a, b):
        table.add_column(Text(h), overflow="fold")
    for c in changes:
        table.add_row(Text(c.key), Text(_value(c.a)), Text(_value(c.b)))
    console().print(table)


@app.command("diff")
@handle_errors
def diff_(
    experiment_a: str = typer.Argument(..., metavar="EXP1", help="Experiment name (under "
                                       "--root).", autocompletion=complete_experiment),
    experiment_b: str = typer.Argument(..., metavar="EXP2", help="The other experiment.",
                                       autocompletion=complete_experiment),
    top: int = typer.Option(10, "--top", callback=at_least(1),
                            help="Metrics to list (most differing runs first, >= 1)."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON."),
    root: Path = ROOT_OPTION,
) -> None:
    """Compare two experiments: configs, sweep axes, versions, and the metrics of the runs
    they share (same run id = same resolved run), with the largest differences.

    \b
    Example: purevfh diff seed_study seed_study_v2
    """
    from rich.text import Text

    from purevfh.store.diff import diff
    from purevfh.store.experiment import open_experiment

    from .format import cell

    d = diff(open_experiment(experiment_a, root), open_experiment(experiment_b, root))
    if as_json:
        typer.echo(json.dumps(d.as_dict(), indent=2))
        return
    a, b = d.a, d.b
    _print_changes("config", d.config, a, b, "same")
    _print_changes("axes", d.axes, a, b, "same")
    differ = [v for v in d.versions if v.a != v.b]
    model = next(v for v in d.versions if v.key == "model_version")
    same = f"same (model version {model.a})"
    _print_changes("versions", differ, a, b, same)
    typer.echo(f"runs: {d.runs_a} in {a}, {d.runs_b} in {b}, {d.shared} shared (same run id): "
               f"{d.identical} identical, {d.differing} differ; {d.runs_a - d.shared} only in "
               f"{a}, {d.runs_b - d.shared} only in {b}")
    if not d.metrics:
        return
    table = Table(title=Text(f"metrics of the {d.differing} differing shared runs (largest "
                             f"difference per metric)"), title_justify="left")
    for h in ("metric", "runs", "max |diff|", "run", a, b):
        table.add_column(Text(h), overflow="fold")
    for m in d.metrics[:top]:
        table.add_row(Text(m.column), Text(str(m.runs_differing)),
                      Text("-" if m.max_abs_diff is None else f"{m.max_abs_diff:.6g}"),
                      Text(f"{m.run_id[:10]} {m.label}"), Text(cell(m.a, exact=True)),
                      Text(cell(m.b, exact=True)))
    console().print(table)
    if len(d.metrics) > top:
        typer.echo(f"({len(d.metrics) - top} more metrics differ: --top {len(d.metrics)} or "
                   "--json)")

