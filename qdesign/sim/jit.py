"""numba's ``njit`` for the simulator's inner loop, with the on-disk cache.

numba is a dependency of qdesign; the simulator's physics (friction, rigid body) and loop are
plain functions of floats and arrays, compiled here once and cached. numba loads when the
first simulator module is imported (decorating a function needs it), not before.
"""

from __future__ import annotations

from ..core.heavy import load, numba

__all__ = ["jit", "available"]


def available() -> bool:
    """True when numba imports (missing, or a broken llvmlite: False)."""
    try:
        load(numba)
    except Exception:  # noqa: BLE001 - ImportError or a broken llvmlite
        return False
    return True


def jit(fn):
    """``numba.njit(cache=True, nogil=True)(fn)``; ``fn`` itself if numba is missing."""
    return numba.njit(cache=True, nogil=True)(fn) if available() else fn
