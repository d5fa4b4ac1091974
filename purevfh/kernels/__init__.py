"""Compiled (numba) kernels of the simulation: the fast path of purevfh.sim.

``simulate_numba(batch)`` runs a whole batch - every lane, every step - in one nopython call
(:func:`purevfh.kernels.core.simulate_lanes`) and returns the same
:class:`purevfh.sim.simulate.SimResult` as the NumPy reference ``simulate_reference``. The
kernels mirror the reference functions one to one (see :mod:`purevfh.kernels.core`); the tests
in ``tests/test_kernels.py`` hold them to the reference. Compiled code is cached on disk
(``cache=True``), so only the first run on a machine pays the JIT compilation.
"""

from __future__ import annotations

try:  # numba is a dependency, but keep the NumPy reference usable without it
    import numba  # noqa: F401

    AVAILABLE = True
except ImportError:  # pragma: no cover
    AVAILABLE = False


def simulate_numba(batch, max_steps=None):
    from .engine import simulate_numba as _sim

    return _sim(batch, max_steps=max_steps)


__all__ = ["AVAILABLE", "simulate_numba"]
