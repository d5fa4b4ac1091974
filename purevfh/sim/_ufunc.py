"""``clip`` as the bare ufunc that ``np.clip`` calls for float arrays with both bounds given.

``np.clip`` spends a few microseconds in Python wrappers before calling it, which adds up over
the small per-lane arrays of every simulation step. Same loop, so the same bits (including the
sign of zero, which ``np.minimum(np.maximum(a, lo), hi)`` does not always match). Only for
float data with both bounds (``np.clip``'s integer special cases are not needed here).
"""

try:  # NumPy >= 2 (a private module: fall back to the public wrapper if it moves)
    from numpy._core.umath import clip
except ImportError:  # pragma: no cover - NumPy 1.x, or a NumPy that moved it
    try:
        from numpy.core.umath import clip
    except ImportError:
        from numpy import clip

__all__ = ["clip"]
