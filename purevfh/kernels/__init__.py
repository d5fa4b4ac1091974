"""Compiled (numba) kernels of the simulation: the fast path of purevfh.sim.

``simulate_numba(batch)`` runs a whole batch - every lane, every step - in one nopython call
(:func:`purevfh.kernels.simulate.simulate_lanes`) and returns the same
:class:`purevfh.model.interface.SimResult` as the NumPy reference ``simulate_reference``.

The modules mirror :mod:`purevfh.sim` file by file and function by function, one lane at a time
(``sense/lidar.py``, ``avoid/`` (``avoidance.py``, ``vfh.py``, ``vfh_plus.py``), ``follow/``
(``follower.py``, ``pure_pursuit.py`` and the variants), ``navigate/`` (``navigator.py``,
``recovery.py``), ``motion/robot.py``, ``geometry.py``, ``occupancy_geometry.py``, ``world.py``,
``noise.py``, ``simulate.py``; each function names the reference function it mirrors; a stage
with an algorithm choice has one dispatch function per hook, branching on the lane's variant
code, where the reference has its table), plus ``common.py`` (the jit and stage decorators,
scalar helpers), ``layout.py`` (the data layout derived from the schema) and
``pack.py`` (a batch into that layout). Arithmetic is float64 and follows the reference
expression by expression (same operation order) wherever that is cheap, so most intermediate
values are bit-identical; the known exceptions are libm ``sin``/``cos``/``atan2`` against
NumPy's SIMD implementations (last-ulp differences), e.g. in the heading's cos/sin that rotate
the fixed beam vectors (both engines compute beam directions that way:
purevfh.sim.geometry.fan_directions). How closely the engines agree is what tests/test_kernels.py
asserts (README, "Speed").

Loops that should vectorize avoid ``a[k + offset]`` with a runtime offset (numba's
negative-index wrap-around check defeats the vectorizer; shifted views are used instead) and run
over arrays padded to a multiple of 32 so no scalar remainder loop runs.

Compiled code is cached on disk (``cache=True``), so only the first run on a machine pays the
JIT compilation.
"""

from __future__ import annotations

import hashlib
from pathlib import Path


def source_digest(root: Path, signature: str, extra: tuple[Path, ...] = ()) -> str:
    """sha256 of every kernel source under ``root`` and the ``extra`` source trees (subpackages
    included, by relative path) and of ``signature`` (the frozen data layout:
    kernels.layout.layout_signature)."""
    digest = hashlib.sha256(signature.encode())
    for tree in (root, *extra):
        for src in sorted(tree.rglob("*.py")):
            digest.update(str(src.relative_to(tree.parent)).encode() + src.read_bytes())
    return digest.hexdigest()


def invalidate_stale_cache(root: Path, signature: str, extra: tuple[Path, ...] = ()) -> bool:
    """Drop numba's on-disk cache under ``root`` when any kernel source changed; True when it
    was dropped.

    numba keys a cached function on its own file's timestamp only, so a change in a module it
    calls (e.g. ``avoid/vfh.py`` called from ``simulate.py``) would otherwise keep running the
    old machine code; nor when a value it froze as a constant changed (the parameter columns,
    record rows and variant codes of :mod:`purevfh.kernels.layout`, derived from the schema). A
    hash of all kernel sources and of that layout, kept next to the cache, catches both. The
    ``extra`` trees are hashed too: the kernels freeze constants they import from the reference
    (``sim/``: the noise polynomial's coefficients, stream numbers, recovery cones)."""
    digest = source_digest(root, signature, extra)
    cache = root / "__pycache__"
    stamp = cache / "kernels-source.sha256"
    try:
        if stamp.exists() and stamp.read_text() == digest:
            return False
        for f in list(root.rglob("*.nbi")) + list(root.rglob("*.nbc")):
            f.unlink(missing_ok=True)
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:  # a read-only install: numba then does not cache there either
        return False
    return True


def _invalidate_stale_cache() -> None:
    from .layout import layout_signature

    here = Path(__file__).resolve().parent
    invalidate_stale_cache(here, layout_signature(), (here.parent / "sim",))


_invalidate_stale_cache()

def simulate_numba(batch, max_steps=None, capture=False):
    from .simulate import simulate_numba as _sim

    return _sim(batch, max_steps=max_steps, capture=capture)


__all__ = ["simulate_numba"]
