"""Imported only by multiprocessing's forkserver of a pool that simulates with the compiled
engine (:class:`purevfh.study.executors.LocalPool` with ``kernels=True``): loads the numba
kernels from numba's cache (or compiles them, on a fresh clone) once, before any worker is
forked, so every worker inherits them instead of loading its own copy on its first batch.

One BARN sweep's worker spent ~0.4 CPU-s importing the kernels and ~0.6 CPU-s loading them on
its first call; forked from a warmed forkserver its first call costs ~0.02 CPU-s (measured on
the shared 2-core VM: purevfh/engine/warmup.warm in the parent, a 1-lane BARN batch in the
child). The warm-up batch is :func:`purevfh.engine.warmup.warm`'s standard scenario: every
batch calls the same compiled entry points with the same argument types, so one call loads
them all. A failure here (numba missing or broken) is left to the workers, which report it per
batch as always; multiprocessing would otherwise lose its forkserver.
"""

from __future__ import annotations


def warm_kernels() -> bool:
    """Load the compiled kernels into this process; False when that fails."""
    try:
        from purevfh.engine.warmup import warm

        warm(None)
    except Exception:  # noqa: BLE001 - the workers load (and report) it themselves
        return False
    return True


warm_kernels()
