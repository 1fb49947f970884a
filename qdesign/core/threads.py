"""BLAS threads under control: one thread for the small matrices qdesign works with.

numpy's OpenBLAS starts one thread per core for matrices of a few dozen rows; with any other
load on the machine those threads spin against each other and a design takes ten times as
long (``benchmarks/`` measures it). Every solve path of the library runs inside
:func:`blas_threads`, which limits BLAS to ``QDESIGN_BLAS_THREADS`` threads (default 1)
through threadpoolctl, the library made for this; the CLI sets the libraries' own variables
before anything loads (:func:`limit_by_environment`). A user who wants more sets the
variable (``all``: no limit). Forked workers (:mod:`qdesign.core.parallel`) inherit the limit.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys

from threadpoolctl import ThreadpoolController

from .errors import ProblemError
from .heavy import load, sla, slycot

__all__ = ["blas_threads", "limit_blas", "limit_by_environment", "configured_threads", "ENV",
           "BLAS_ENV", "env_count"]

ENV = "QDESIGN_BLAS_THREADS"
MAX_COUNT = 4096  # threads or workers: no machine qdesign runs on has more cores
_depth = 0


def env_count(var: str, default: str, *, unlimited=()) -> int | None:
    """A positive whole number from the environment variable ``var`` (None for ``unlimited``).

    Raises
    ------
    ProblemError
        On anything else, naming the variable.
    """
    text = os.environ.get(var, "").strip().lower() or default
    if text in unlimited:
        return None
    what = f"a positive integer up to {MAX_COUNT}" + (f" or '{unlimited[0]}'" if unlimited
                                                      else "")
    try:
        n = int(text) if len(text) <= 6 else MAX_COUNT + 1  # 30 digits is no thread count
    except ValueError:
        raise ProblemError(f"{var} must be {what}, got {text[:40]!r}") from None
    if not 1 <= n <= MAX_COUNT:
        raise ProblemError(f"{var} must be {what}, got {text!r}")
    return n


def configured_threads() -> int | None:
    """Threads asked for by ``QDESIGN_BLAS_THREADS`` (default 1); ``0`` or ``all``: no limit."""
    return env_count(ENV, "1", unlimited=("all", "0"))


# modules that bring a BLAS library of their own (slycot's and scs's wheels bundle OpenBLAS)
BLAS_MODULES = ("numpy", "scipy.linalg", "slycot", "scs")
_cache: dict = {}


def _controller():
    """A threadpoolctl controller over every BLAS library loaded, rebuilt when one is added.

    threadpoolctl limits only the libraries already loaded, and scanning them costs ~3 ms; so
    numpy's, scipy's and slycot's are loaded first (the CLI may get here before any numerics
    are imported) and the scan is kept until another BLAS-bringing module appears.
    """
    load(sla)
    try:
        load(slycot)
    except Exception:  # noqa: BLE001 - missing or broken: require_slycot says so where needed
        pass
    key = tuple(m in sys.modules for m in BLAS_MODULES)
    if _cache.get("key") != key:
        _cache.update(key=key, controller=ThreadpoolController())
    return _cache["controller"]


@contextlib.contextmanager
def blas_threads(n: int | None = None):
    """Limit BLAS to ``n`` threads (default :func:`configured_threads`) inside the block.

    Nested uses cost nothing: only the outermost one talks to threadpoolctl.
    """
    global _depth
    limit = configured_threads() if n is None else n
    if _depth or limit is None:
        _depth += 1
        try:
            yield
        finally:
            _depth -= 1
        return
    _depth += 1
    try:
        with _controller().limit(limits=limit, user_api="blas"):
            yield
    finally:
        _depth -= 1


BLAS_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
            "BLIS_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")


def limit_by_environment() -> None:
    """Set the BLAS libraries' own thread variables before they load (the CLI's first step).

    Costs nothing (no import), holds for every BLAS library loaded later and for every
    process started from this one; a variable the user has set is left as it is.
    """
    n = configured_threads()
    if n is None:
        return
    for var in BLAS_ENV:
        os.environ.setdefault(var, str(n))


def limit_blas(fn):
    """Decorator: run ``fn`` inside :func:`blas_threads`."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with blas_threads():
            return fn(*args, **kwargs)

    return wrapper
