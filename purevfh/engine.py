"""Choosing the simulation engine: the compiled numba kernels or the NumPy reference.

``auto`` (the default) means ``$PUREVFH_ENGINE`` when set, else ``numba`` when numba imports,
else ``numpy``. The CLI's ``--engine`` sets ``$PUREVFH_ENGINE`` so worker processes inherit it.
Both engines give the same outcomes; see tests/test_kernels.py for how closely they agree.
"""

from __future__ import annotations

import os

from .config import ConfigError

ENGINES = ("auto", "numpy", "numba")
ENV_VAR = "PUREVFH_ENGINE"


def resolve_engine(engine: str | None = None) -> str:
    """'numpy' or 'numba' for a requested engine name (None / 'auto' = the default)."""
    name = (engine or os.environ.get(ENV_VAR) or "auto").lower()
    if name not in ENGINES:
        raise ConfigError(f"--engine: unknown engine {name!r}; choose one of "
                          f"{', '.join(ENGINES)}")
    if name == "auto":
        from .kernels import AVAILABLE

        return "numba" if AVAILABLE else "numpy"
    if name == "numba":
        from .kernels import AVAILABLE

        if not AVAILABLE:
            raise ConfigError("--engine: numba requested but numba is not installed")
    return name


def set_default_engine(engine: str | None) -> None:
    """Make ``engine`` the default of this process and of the processes it starts."""
    if engine is None or engine == "auto":
        os.environ.pop(ENV_VAR, None)
        return
    resolve_engine(engine)  # validate
    os.environ[ENV_VAR] = engine
