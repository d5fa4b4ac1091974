"""Choosing the simulation engine: the compiled numba kernels or the NumPy reference.

Both implement the interface of :mod:`purevfh.model.interface` (``simulate(batch) -> SimResult``);
this module is the only one that knows both, and imports each only when it is used, so
``--help`` stays fast and neither engine depends on the other.

``auto`` (the default) means ``$PUREVFH_ENGINE`` when set, else ``numba`` when numba imports,
else ``numpy``. The CLI's ``--engine`` is resolved once and passed with every batch to the
workers (:func:`purevfh.study.tasks.execute_batch`), so they use the engine it names.
Both engines give the same outcomes; see tests/test_kernels.py for how closely they agree.
"""

from __future__ import annotations

import os

from purevfh.model.errors import ConfigError
from purevfh.model.interface import Engine, SimResult

ENGINES = ("auto", "numpy", "numba")
ENV_VAR = "PUREVFH_ENGINE"


def _numba_available() -> bool:
    """Whether numba is installed, without importing it: the CLI resolves the engine before
    every command (a sweep's client never simulates; importing numba would cost it ~0.7 CPU-s),
    and :func:`get_engine` imports the kernels where they run."""
    from importlib.util import find_spec

    return find_spec("numba") is not None


def resolve_engine(engine: str | None = None) -> str:
    """'numpy' or 'numba' for a requested engine name (None / 'auto' = the default)."""
    name = (engine or os.environ.get(ENV_VAR) or "auto").lower()
    if name not in ENGINES:
        raise ConfigError(f"--engine: unknown engine {name!r}; choose one of "
                          f"{', '.join(ENGINES)}")
    if name == "auto":
        return "numba" if _numba_available() else "numpy"
    if name == "numba" and not _numba_available():
        raise ConfigError("--engine: numba requested but numba is not installed")
    return name


def is_compiled(engine: str | None = None) -> bool:
    """Whether a requested engine resolves to the compiled kernels (a process pool that runs
    it preloads them: purevfh.study.executors.LocalPool)."""
    return resolve_engine(engine) == "numba"


def get_engine(name: str) -> Engine:
    """The engine of a resolved name ('numpy' or 'numba'), its module imported now."""
    if name == "numpy":
        from purevfh.sim.simulate import simulate_reference

        return Engine("numpy", simulate_reference, can_capture=True,
                      doc="the readable NumPy reference (purevfh.sim)")
    if name == "numba":
        from purevfh.kernels import simulate_numba

        return Engine("numba", simulate_numba, can_capture=True,
                      doc="the compiled kernels (purevfh.kernels), one call per batch")
    raise ConfigError(f"--engine: unknown engine {name!r}; choose one of {', '.join(ENGINES)}")


def simulate(batch, capture: bool | str = False, engine: str | None = None) -> SimResult:
    """Run every lane of the batch to its end with the chosen engine: ``"numba"``, ``"numpy"``
    or ``"auto"`` / ``None`` (the default, :func:`resolve_engine`). ``capture=True`` (per-step
    scans and histograms, for recordings) adds SimResult.capture; both engines capture, with
    the same semantics (purevfh.kernels.capture); ``"lanes"`` lets the compiled engine skip the
    held copy (each lane valid to its end step, what a recording reads). Occupancy grids run on
    both engines."""
    chosen = get_engine(resolve_engine(engine))
    if capture and not chosen.can_capture:
        chosen = get_engine("numpy")
    if capture:
        return chosen.simulate(batch, capture=capture)
    return chosen.simulate(batch)


