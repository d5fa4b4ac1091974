"""purevfh: parameter studies of Pure Pursuit + Vector Field Histogram robot navigation."""

__version__ = "0.1.0"
