"""Tables and exports of the command line: the metrics table of ``run``/``show``, the per-group
summary of ``show --group-by`` and CSV/JSON output.

Every header and cell is a plain ``rich.text.Text`` (units like ``[s]`` are never read as
markup). A table never truncates a number: when the columns do not fit the console width, whole
columns are left out (and named) instead of squeezing cells into ``…``.
"""

from __future__ import annotations

import math
from typing import Any

from purevfh.model.errors import ConfigError

FORMATS = ("table", "csv", "json")

#: Column -> header of the metrics table (with units); the default columns, in order.
HEADERS = {
    "label": "run", "outcome": "outcome", "sim_time_s": "time [s]",
    "path_length_ratio": "path ratio", "cte_rms_m": "CTE rms [m]", "cte_max_m": "CTE max [m]",
    "min_clearance_m": "min clear. [m]", "ang_accel_rms_radps2": "ang.acc rms [rad/s²]",
    "omega_sign_reversals": "ω reversals", "recovery_time_s": "recovery [s]",
    "time_to_goal_s": "to goal [s]", "path_length_m": "path [m]", "cte_mean_m": "CTE mean [m]",
    "heading_error_rms_rad": "heading err rms [rad]", "jerk_rms_mps3": "jerk rms [m/s³]",
    "jerk_rms_tracking_mps3": "jerk trk rms [m/s³]",
    "curvature_rate_rms_pm_s": "κ rate rms [1/(m s)]", "curvature_integral_rad": "∫|κ|ds [rad]",
    "heading_change_per_m_radpm": "turn [rad/m]", "success_rate": "goal rate",
    "runs": "runs", "errors": "errors",
}
DEFAULT_COLUMNS = ("sim_time_s", "path_length_ratio", "cte_rms_m", "cte_max_m",
                   "min_clearance_m", "ang_accel_rms_radps2", "omega_sign_reversals",
                   "recovery_time_s")
#: Metric means shown per group by default (``show --group-by``).
GROUP_METRICS = ("time_to_goal_s", "cte_rms_m", "min_clearance_m", "ang_accel_rms_radps2")
OUTCOME_STYLE = {"goal": "green", "collision": "red", "stuck": "yellow", "timeout": "magenta",
                 "error": "red"}
#: Table layout cost per column (one space of padding each side and one border) and per table.
COLUMN_OVERHEAD, TABLE_OVERHEAD = 3, 1


def header(col: str) -> str:
    return HEADERS.get(col, col)


def cell(v: Any, exact: bool = False) -> str:
    """A cell as text: metrics with 3 decimals (3 significant digits below 0.0005), parameters
    (``exact``) as given (``0.0625``); '-' for missing; the rest as ``str``."""
    if v is None:
        return "-"
    if isinstance(v, float):
        if math.isnan(v):
            return "-"
        if exact:
            return f"{v:.12g}"
        return f"{v:.3g}" if 0 < abs(v) < 0.0005 else f"{v:.3f}"
    try:
        import pandas as pd

        if v is pd.NA:
            return "-"
    except ImportError:  # pragma: no cover
        pass
    return str(v)


def short_date(iso: str) -> str:
    """An ISO timestamp of the store (``2026-12-22T04:21:09+00:00``) as ``2026-12-22 04:21``
    in UTC, which fits a narrow table whole; what does not parse is returned as given."""
    from datetime import UTC, datetime

    try:
        t = datetime.fromisoformat(iso)
    except (TypeError, ValueError):
        return iso or "-"
    if t.tzinfo is not None:
        t = t.astimezone(UTC)
    return t.strftime("%Y-%m-%d %H:%M")


def split_list(values: list[str] | None) -> list[str]:
    """Repeatable options that also take comma lists: ``--columns a,b --columns c``."""
    out: list[str] = []
    for v in values or []:
        out.extend(x.strip() for x in v.split(",") if x.strip())
    return out


def check_columns(option: str, wanted: list[str], available) -> list[str]:
    """``wanted`` if every name is a column, else a ConfigError naming the closest column."""
    from purevfh.model.params import closest

    known = list(available)
    for c in wanted:
        if c not in known:
            raise ConfigError(f"{option}: unknown column {c}{closest(c, known)}")
    return list(dict.fromkeys(wanted))


#: Where a header or a text cell may break besides spaces: after these characters (never
#: inside ``[...]``, a unit): ``straight/`` ``corridor``, ``pure_`` ``pursuit.`` ``lookahead_m``.
BREAK_AFTER = "/_.-"
#: The widest unbreakable piece a column makes room for; a longer one is folded (cut where
#: the column ends), the one case a word is broken inside.
MAX_PIECE = 20


def _words(text: str) -> list[str]:
    """``text`` split at spaces, a ``[...]`` group kept whole (``[1/(m s)]``)."""
    words, cur, depth = [], "", 0
    for ch in text:
        depth = depth + 1 if ch == "[" else max(depth - 1, 0) if ch == "]" else depth
        if ch.isspace() and depth == 0:
            if cur:
                words.append(cur)
            cur = ""
        else:
            cur += ch
    return [*words, cur] if cur else words


def _pieces(word: str) -> list[str]:
    """``word`` split after each :data:`BREAK_AFTER` character outside ``[...]``."""
    out, cur, depth = [], "", 0
    for ch in word:
        cur += ch
        depth = depth + 1 if ch == "[" else max(depth - 1, 0) if ch == "]" else depth
        if depth == 0 and ch in BREAK_AFTER:
            out.append(cur)
            cur = ""
    return [*out, cur] if cur else out


def longest_piece(text: str) -> int:
    """Width of the widest piece ``text`` cannot be broken inside (see :func:`wrap`)."""
    return max((len(p) for w in _words(text) for p in _pieces(w)), default=0)


def wrap(text: str, width: int) -> str:
    """``text`` in lines of at most ``width`` characters, broken at spaces, else after
    :data:`BREAK_AFTER` characters, and inside a piece only when it alone is wider."""
    lines, line = [], ""
    for word in _words(text):
        joined = f"{line} {word}" if line else word
        if len(joined) <= width:
            line = joined
            continue
        if line:
            lines.append(line)
            line = ""
        for piece in _pieces(word):
            while len(piece) > width:  # wider than the column: folded
                if line:
                    lines.append(line)
                    line = ""
                lines.append(piece[:width])
                piece = piece[width:]
            if len(line) + len(piece) <= width:
                line += piece
            else:
                lines.append(line)
                line = piece
    return "\n".join([*lines, line] if line else lines)


def _needed_width(head: str, cells: list[str], text: bool) -> int:
    """Narrowest width of a column: its widest cell (a text column: its widest unbreakable
    piece, it wraps) and its header's widest unbreakable piece (both up to MAX_PIECE)."""
    words = min(longest_piece(head), MAX_PIECE)
    if text:
        widest = min(max((longest_piece(c) for c in cells), default=0), MAX_PIECE)
    else:
        widest = max((len(c) for c in cells), default=0)
    return max(words, widest, 1)


def _ideal_width(head: str, cells: list[str]) -> int:
    return max(len(head), *(len(c) for c in cells)) if cells else len(head)


def fit_table(frame, title: str, width: int, text_cols: tuple[str, ...] = ("label",),
              styles: dict[str, dict[str, str]] | None = None):
    """(rich Table, left-out columns) of ``frame``'s columns in order, keeping as many as fit
    in ``width`` without truncating a number (text columns in ``text_cols`` may wrap).

    Column widths are fixed here rather than left to rich, so the table's width is known:
    each kept column gets its narrowest width, then the room left widens columns towards their
    header's length, left to right."""
    from rich.table import Table
    from rich.text import Text

    cols = list(frame.columns)
    # Dotted columns are parameters (pure_pursuit.lookahead_m): shown exactly as set.
    texts = {c: [cell(v, exact="." in c) for v in frame[c].tolist()] for c in cols}
    need = {c: _needed_width(header(c), texts[c], c in text_cols) for c in cols}
    keep: list[str] = []
    used = TABLE_OVERHEAD
    for i, c in enumerate(cols):
        if i >= 2 and used + need[c] + COLUMN_OVERHEAD > width:
            break
        keep.append(c)
        used += need[c] + COLUMN_OVERHEAD
    widths = {c: need[c] for c in keep}
    for c in keep:
        grow = min(_ideal_width(header(c), texts[c]) - widths[c], width - used)
        if grow > 0:
            widths[c] += grow
            used += grow
    # Headers and text cells are broken here, at word boundaries (rich would cut a word where
    # the column ends: "straight/corri" "dor").
    table = Table(title=Text(title) if title else None)
    for c in keep:
        left = c in text_cols
        table.add_column(Text(wrap(header(c), widths[c])),
                         justify="left" if left or c == "outcome" else "right",
                         width=widths[c], overflow="fold")
    styles = styles or {}
    for r in range(len(frame)):
        table.add_row(*[Text(wrap(texts[c][r], widths[c]) if c in text_cols else texts[c][r],
                             style=styles.get(c, {}).get(texts[c][r], "")) for c in keep])
    return table, cols[len(keep):]


def run_frame(df, columns: list[str] | None = None, with_id: bool = False):
    """The metrics table's columns of ``df``: run (``<id prefix> <label>`` with ``with_id``),
    outcome and the metric columns (default :data:`DEFAULT_COLUMNS`, those present)."""
    metrics = [c for c in (columns or DEFAULT_COLUMNS) if c in df.columns
               and c not in ("label", "outcome")]
    out = df[["label", "outcome", *metrics]].copy() if "outcome" in df.columns else \
        df[["label", *metrics]].copy()
    if with_id:
        out["label"] = df["run_id"].str[:10] + " " + df["label"]
    return out


def metrics_table(df, title: str = "", width: int = 150, columns: list[str] | None = None,
                  with_id: bool = False):
    """(Table, left-out columns) of per-run metrics; outcomes coloured."""
    return fit_table(run_frame(df, columns, with_id), title, width,
                     styles={"outcome": OUTCOME_STYLE})


def group_summary(df, by: list[str], metrics: list[str]):
    """One row per combination of ``by``: ``runs``, ``success_rate`` (runs that reached the
    goal / runs done: :func:`purevfh.model.outcomes.success_rate`, errors are not runs done),
    ``errors`` (runs that raised) and the mean of each metric over the runs that have it
    (missing values skipped: ``time_to_goal_s`` averages the runs that reached the goal)."""
    import pandas as pd

    from purevfh.model.outcomes import done_and_goals, success_rate

    g = df.groupby(by, dropna=False, sort=True)
    out = pd.DataFrame({"runs": g.size()})
    out["success_rate"] = [success_rate(goals, done) for done, goals in (
        done_and_goals(part["status"], part["success"]) for _, part in g)]
    out["errors"] = (df["status"] != "ok").groupby([df[b] for b in by], dropna=False).sum()
    for m in metrics:
        out[m] = pd.to_numeric(df[m], errors="coerce").groupby(
            [df[b] for b in by], dropna=False).mean()
    out["errors"] = out["errors"].astype(int)
    return out.reset_index()


def to_csv(frame) -> str:
    """CSV with full float precision (what ``pandas.read_csv`` reads back)."""
    return frame.to_csv(index=False)


def to_json(frame) -> str:
    return frame.to_json(orient="records", indent=2)


SHOW_HINT = "purevfh show --columns / --format csv"


def with_note(table, left_out: list[str], hint: str = SHOW_HINT):
    """The table, followed by a line naming the columns that did not fit (if any) and
    ``hint``, the command that shows them."""
    if not left_out:
        return table
    from rich.console import Group
    from rich.text import Text

    n = len(left_out)
    return Group(table, Text(f"({n} column{'s' if n > 1 else ''} left out at this width: "
                             f"{', '.join(left_out)}; widen the terminal or $COLUMNS, or use "
                             f"{hint})", style="dim"))
