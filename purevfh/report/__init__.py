"""``purevfh report``: experiments -> a self-contained HTML + Markdown report with tables.

* :mod:`.aggregate` - pure functions: Wilson / bootstrap intervals, grouped summaries, Pareto
  fronts, best and worst configurations, experiment comparison;
* :mod:`.plots` - matplotlib (Agg) figures;
* :mod:`.render` - HTML / Markdown / CSV / Parquet writing (atomic);
* :mod:`.build` - which findings go into the report.
"""

from .build import ReportError, build_report

__all__ = ["ReportError", "build_report"]
