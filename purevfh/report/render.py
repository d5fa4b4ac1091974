"""Writing a report: blocks -> self-contained ``index.html`` and ``report.md``, tables -> CSV and
Parquet, figures -> PNG. The files are written by :mod:`.output` (atomically, stale ones of an
earlier report removed).

A report is a list of blocks, each a tuple:

* ``("h2", text)`` / ``("h3", text)`` headings;
* ``("p", text)`` a paragraph; ``("note", text)`` a highlighted remark (skipped plot, warning);
* ``("kv", [(key, value), ...])`` a definition list (provenance);
* ``("table", name, display_df, caption)`` a table (``name`` is the CSV/Parquet file stem);
* ``("figure", name, png_bytes, caption)`` an image;
* ``("code", text)`` preformatted text.
"""

from __future__ import annotations

import base64
import html
import io
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from purevfh.store.atomic import SCHEMA_VERSION

from .output import write_files

CSS = """
body{font-family:-apple-system,"Segoe UI",Roboto,Helvetica,Arial,sans-serif;margin:0 auto;
max-width:1200px;padding:1em 2em;color:#111;line-height:1.4}
h1{border-bottom:2px solid #333}h2{border-bottom:1px solid #999;margin-top:2em}
.tw{max-width:100%;overflow-x:auto;margin:.5em 0 1.2em}
table{border-collapse:collapse;font-size:12.5px}
th,td{border:1px solid #bbb;padding:3px 6px;text-align:right;vertical-align:top}
td{white-space:nowrap}td .ci{display:block;color:#555;font-size:11px}
td.cmd{white-space:normal;min-width:14em}
th{background:#eee}td.t,th.t{text-align:left}
caption{caption-side:top;text-align:left;font-weight:bold;padding:4px 0}
.figs{display:flex;flex-wrap:wrap;gap:0 16px;align-items:flex-start}
figure{margin:1em 0 1.5em;flex:0 0 100%}figure.half{flex:0 0 calc(50% - 8px)}
figure img{display:block;max-width:100%;height:auto;border:1px solid #ddd}
figcaption{font-size:13px;color:#333;margin-top:4px;max-width:1120px}
@media print{.tw{overflow:visible}.figs{display:block}figure{break-inside:avoid}}
.note{background:#fff6d5;border-left:4px solid #e69f00;padding:6px 10px;margin:.6em 0}
dl{display:grid;grid-template-columns:max-content auto;gap:2px 14px;font-size:13px}
dt{font-weight:bold}dd{margin:0;font-family:monospace;word-break:break-all}
pre,code{background:#f4f4f4;font-size:12px}pre{padding:6px;overflow-x:auto}
nav ul{columns:2;font-size:14px}
"""


# --------------------------------------------------------------------------- formatting


def fmt(v, digits: int = 3) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool | np.bool_):
        return "yes" if v else "no"
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        if not math.isfinite(float(v)):
            return "—"
        return f"{float(v):.{digits}g}" if abs(float(v)) < 1e3 else f"{float(v):.0f}"
    return str(v)


def fmt_ci(mean, lo, hi, digits: int = 3, pct: bool = False) -> str:
    """``0.123 [0.1, 0.15]``; percentages for rates; ``—`` for missing."""
    s = 100.0 if pct else 1.0
    unit = " %" if pct else ""
    if mean is None or not np.isfinite(mean):
        return "—"
    if pct:
        m = f"{s * mean:.0f}"
        ci = f" [{s * lo:.0f}, {s * hi:.0f}]" if np.isfinite(lo) and np.isfinite(hi) else ""
        return f"{m}{unit}{ci}"
    ci = (f" [{fmt(lo, digits)}, {fmt(hi, digits)}]" if np.isfinite(lo) and np.isfinite(hi)
          else " (n<2)")
    return f"{fmt(mean, digits)}{ci}"


def paired_cells(c: pd.DataFrame) -> dict[str, list[str]]:
    """The readable cells of a paired comparison (rows of ``aggregate.paired_compare``):
    ``measure`` (success rate in %, else the metric's label), ``baseline``, ``other``,
    ``difference [95% CI]`` (success rates scaled to %), ``exceeds seed noise``, ``paired``."""
    from .aggregate import metric_label

    scale = np.where(c["metric"].eq("success_rate").to_numpy(), 100.0, 1.0)
    return {
        "measure": ["success rate [%]" if m == "success_rate" else metric_label(m)
                    for m in c["metric"]],
        "baseline": [fmt(v * k) for v, k in zip(c["baseline_value"], scale, strict=True)],
        "other": [fmt(v * k) for v, k in zip(c["other_value"], scale, strict=True)],
        "difference [95% CI]": [fmt_ci(v * k, lo * k, hi * k) for v, lo, hi, k in zip(
            c["difference"], c["diff_ci_lo"], c["diff_ci_hi"], scale, strict=True)],
        "exceeds seed noise": ["YES" if e else "no" for e in c["exceeds_seed_noise"]],
        "paired": [f"yes ({n})" if v else "no"
                   for v, n in zip(c["paired"], c["n_pairs"], strict=True)]}


def _is_text_col(s: pd.Series) -> bool:
    return not pd.api.types.is_numeric_dtype(s) or pd.api.types.is_bool_dtype(s)


# --------------------------------------------------------------------------- writers


def table_files(name: str, df: pd.DataFrame) -> dict[str, bytes]:
    """A table as ``tables/<name>.csv`` and ``tables/<name>.parquet`` (contents)."""
    pqdf = df.copy()
    for c in pqdf.columns:  # mixed object columns -> strings so Arrow accepts them
        if pqdf[c].dtype == object:
            pqdf[c] = pqdf[c].map(lambda v: v if v is None or isinstance(v, str) else str(v))
    table = pa.Table.from_pandas(pqdf, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta.update({b"purevfh.schema_version": SCHEMA_VERSION.encode(),
                 b"purevfh.kind": b"report-table", b"purevfh.table": name.encode()})
    buf = io.BytesIO()
    pq.write_table(table.replace_schema_metadata(meta), buf, compression="zstd")
    return {f"tables/{name}.csv": df.to_csv(index=False).encode(),
            f"tables/{name}.parquet": buf.getvalue()}


_CI = re.compile(r"^(\S+(?: %)?) (\[[^\]]+\]|\(n<2\))$")


def _html_cell(s: str) -> str:
    """``mean [lo, hi]`` as the mean with the interval on a second, smaller line, so wide
    tables of intervals stay narrow and every row has the same shape."""
    m = _CI.match(s)
    if m:
        return f"{html.escape(m.group(1))}<span class=\"ci\">{html.escape(m.group(2))}</span>"
    return html.escape(s)


def _html_table(df: pd.DataFrame, caption: str) -> str:
    out = ["<div class=\"tw\"><table>"]
    if caption:
        out.append(f"<caption>{html.escape(caption)}</caption>")
    text_cols = {c for c in df.columns if _is_text_col(df[c])}
    out.append("<thead><tr>" + "".join(
        f"<th class=\"{'t' if c in text_cols else ''}\">{html.escape(str(c))}</th>"
        for c in df.columns) + "</tr></thead><tbody>")
    for _, r in df.iterrows():
        cells = []
        for c in df.columns:
            v = r[c]
            s = fmt(v) if not isinstance(v, str) else v
            if isinstance(v, str) and v.startswith("purevfh "):
                cells.append(f"<td class=\"t cmd\"><code>{html.escape(s)}</code></td>")
            else:
                cells.append(f"<td class=\"{'t' if c in text_cols else ''}\">"
                             f"{_html_cell(s)}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</tbody></table></div>")
    return "\n".join(out)


def _md_cell(v) -> str:
    s = fmt(v) if not isinstance(v, str) else v
    s = s.replace("|", "\\|").replace("\n", " ")
    return f"`{s}`" if s.startswith("purevfh ") else s


def _md_table(df: pd.DataFrame, caption: str) -> str:
    lines = [f"**{caption}**", ""] if caption else []
    cols = [str(c) for c in df.columns]
    lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cols) + " |")
    lines.append("|" + "|".join(
        " --- " if _is_text_col(df[c]) else " ---: " for c in df.columns) + "|")
    for _, r in df.iterrows():
        lines.append("| " + " | ".join(_md_cell(r[c]) for c in df.columns) + " |")
    return "\n".join(lines)


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() else "-" for ch in text.lower()).strip("-")


#: Figures up to this width [px] go two to a row (scaled to half the page if needed).
HALF_MAX_PX = 760


def _png_width(png: bytes) -> int:
    """Width from the PNG header (IHDR); 0 if it is not a PNG."""
    if png[:8] != b"\x89PNG\r\n\x1a\n" or len(png) < 24:
        return 0
    return int.from_bytes(png[16:20], "big")


def render_html(title: str, blocks: list[tuple]) -> str:
    heads = [b[1] for b in blocks if b[0] == "h2"]
    body = [f"<h1>{html.escape(title)}</h1>", "<nav><b>Contents</b><ul>"]
    body += [f"<li><a href=\"#{_slug(h)}\">{html.escape(h)}</a></li>" for h in heads]
    body.append("</ul></nav>")
    prev = None
    for b in blocks:
        kind = b[0]
        if prev == "figure" and kind != "figure":
            body.append("</div>")
        if kind == "figure" and prev != "figure":
            body.append("<div class=\"figs\">")
        prev = kind
        if kind == "h2":
            body.append(f"<h2 id=\"{_slug(b[1])}\">{html.escape(b[1])}</h2>")
        elif kind == "h3":
            body.append(f"<h3>{html.escape(b[1])}</h3>")
        elif kind == "p":
            body.append(f"<p>{html.escape(b[1])}</p>")
        elif kind == "note":
            body.append(f"<p class=\"note\">{html.escape(b[1])}</p>")
        elif kind == "code":
            body.append(f"<pre>{html.escape(b[1])}</pre>")
        elif kind == "kv":
            body.append("<dl>" + "".join(f"<dt>{html.escape(str(k))}</dt>"
                                         f"<dd>{html.escape(str(v))}</dd>" for k, v in b[1])
                        + "</dl>")
        elif kind == "table":
            body.append(_html_table(b[2], b[3]))
        elif kind == "figure":
            data = base64.b64encode(b[2]).decode()
            half = " class=\"half\"" if _png_width(b[2]) <= HALF_MAX_PX else ""
            body.append(f"<figure{half}><img alt=\"{html.escape(b[3])}\" "
                        f"src=\"data:image/png;base64,{data}\">"
                        f"<figcaption>{html.escape(b[3])}</figcaption></figure>")
    if prev == "figure":
        body.append("</div>")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{CSS}</style></head><body>\n"
            + "\n".join(body) + "\n</body></html>\n")


def render_markdown(title: str, blocks: list[tuple]) -> str:
    out = [f"# {title}", ""]
    for b in blocks:
        kind = b[0]
        if kind == "h2":
            out += [f"## {b[1]}", ""]
        elif kind == "h3":
            out += [f"### {b[1]}", ""]
        elif kind == "p":
            out += [b[1], ""]
        elif kind == "note":
            out += [f"> **Note:** {b[1]}", ""]
        elif kind == "code":
            out += ["```", b[1], "```", ""]
        elif kind == "kv":
            out += [f"- **{k}**: `{v}`" for k, v in b[1]] + [""]
        elif kind == "table":
            out += [_md_table(b[2], b[3]), ""]
        elif kind == "figure":
            out += [f"![{b[3]}](figures/{b[1]}.png)", "", f"*{b[3]}*", ""]
    return "\n".join(out)


def report_files(title: str, blocks: list[tuple], tables: dict[str, pd.DataFrame]
                 ) -> dict[str, bytes]:
    """Every file of a report (relative path -> content): index.html, report.md,
    figures/*.png and tables/*.{csv,parquet}."""
    files = {f"figures/{b[1]}.png": b[2] for b in blocks if b[0] == "figure"}
    for name, df in tables.items():
        files.update(table_files(name, df))
    files["report.md"] = render_markdown(title, blocks).encode()
    files["index.html"] = render_html(title, blocks).encode()
    return files


def write_report(out_dir: Path, title: str, blocks: list[tuple],
                 tables: dict[str, pd.DataFrame]) -> dict:
    """Write the report's files into ``out_dir`` (each atomically) and remove the files of an
    earlier report there that this one no longer generates (see :mod:`.output`)."""
    out_dir = Path(out_dir)
    removed = write_files(out_dir, report_files(title, blocks, tables))
    return {"html": out_dir / "index.html", "markdown": out_dir / "report.md",
            "removed": removed}
