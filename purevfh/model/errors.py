"""The error types every layer raises, in one import-light module.

The CLI maps each of them to a one-line message and exit code 2; keeping them here (no NumPy,
pandas or model imports) lets ``purevfh --help`` start fast and breaks import cycles between the
config, the worlds and the store.
"""

from __future__ import annotations


class PurevfhError(Exception):
    """Base of the errors that are the user's to fix (shown as one line, exit code 2)."""


class ConfigError(PurevfhError, ValueError):
    """A config problem; the message names the file and the offending key."""


class StoreError(PurevfhError, RuntimeError):
    """A problem with an experiment directory (missing, locked, unreadable, not writable)."""


class SweepError(StoreError):
    """A sweep cannot start or go on (grid too large, experiment locked, config changed, a
    worker with other software, ...)."""
