"""The detail levels of a recording (``--record-detail``) and their check.

A module of its own so that checking the option costs no Rerun import (~1 CPU-s): the CLI checks
it before every ``run`` and ``sweep``, also with ``--record none``, where nothing is recorded.
"""

from __future__ import annotations

from purevfh.model.errors import ConfigError

#: Detail levels (``--record-detail``): ``full`` needs a captured run (scans, histograms,
#: guidance; either engine's ``capture``); ``summary`` only a batch's 13 trajectory fields.
DETAILS = ("full", "summary")


def check_detail(detail: str) -> str:
    """The detail level, or ConfigError naming the option and its choices."""
    if detail not in DETAILS:
        raise ConfigError(f"--record-detail: expected {' or '.join(DETAILS)}, got {detail!r}")
    return detail
