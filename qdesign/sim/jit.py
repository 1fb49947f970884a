"""numba's ``njit`` for the simulator's inner loop, with the on-disk cache.

numba is a dependency of qdesign; the simulator's physics (friction, rigid body) and loop are
plain functions of floats and arrays, compiled here once and cached.
"""

from __future__ import annotations

__all__ = ["jit", "AVAILABLE"]

try:
    from numba import njit as _njit
except Exception:  # noqa: BLE001 - ImportError or a broken llvmlite
    _njit = None

AVAILABLE = _njit is not None


def jit(fn):
    """``numba.njit(cache=True, nogil=True)(fn)``; ``fn`` itself if numba is missing."""
    return _njit(cache=True, nogil=True)(fn) if _njit is not None else fn
