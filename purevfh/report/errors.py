"""The report's error type (import-light, so every report module can raise it)."""

from __future__ import annotations

from purevfh.model.errors import ConfigError


class ReportError(ConfigError):
    """A bad report option (unknown --by parameter or --metric, an -o that cannot hold a
    report); the CLI shows it as one line with exit code 2."""
