"""The one place qdesign defers imports: its heavy third-party packages, loaded on first use.

Why. On the two-core reference machine ``import control`` takes about 4 s (it loads
scipy.signal), cvxpy and matplotlib about 2 s each, numba about 1 s; numpy takes 0.3 s.
Reading and checking a problem file, the registry of costs and the command line's door need
none of them, and answer before any of them loads (``tests/test_structure.py`` checks it,
``benchmarks/`` times ``--help`` and a refused file). So every module of qdesign imports what
it uses at its top, its own modules included, and takes these packages from here::

    from .heavy import ct, sla          # reads as: import control as ct; import scipy.linalg as sla

A name below is a stand-in for the module that imports it the first time one of its
attributes is used (``ct.tf(...)``); after that it only forwards. Setting an attribute on it
sets it on the module (``monkeypatch.setattr(ct, "linfnorm", ...)`` patches python-control).
numba is taken here too: the simulator's modules compile their functions when they are
imported (:mod:`qdesign.sim.jit`), so numba loads with the simulator, not with the problem.

The optional packages of ``qdesign[experiments]`` (joblib, dask) are reached through
:func:`optional`, which says ``None`` when the package is missing.
"""

from __future__ import annotations

import importlib

__all__ = ["Deferred", "optional", "load", "ct", "cp", "clarabel", "slycot", "sla", "sp",
           "signal", "optimize", "plt", "numba", "flint"]


class Deferred:
    """A module imported the first time one of its attributes is used.

    Parameters
    ----------
    name : str
        The module's import name (``"scipy.linalg"``).
    before : callable, optional
        Called once just before the import (matplotlib's backend is chosen there).
    """

    __slots__ = ("_name", "_module", "_before")

    def __init__(self, name: str, before=None):
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_module", None)
        object.__setattr__(self, "_before", before)

    def _load(self):
        module = self._module
        if module is None:
            if self._before is not None:
                self._before()
            module = importlib.import_module(self._name)
            object.__setattr__(self, "_module", module)
        return module

    def __getattr__(self, attr):
        return getattr(self._load(), attr)

    def __setattr__(self, attr, value):
        setattr(self._load(), attr, value)

    def __delattr__(self, attr):
        delattr(self._load(), attr)

    def __dir__(self):
        return dir(self._load())

    def __repr__(self) -> str:
        state = "loaded" if self._module is not None else "not loaded yet"
        return f"<deferred module {self._name!r} ({state})>"


def load(*modules: Deferred) -> None:
    """Import the given deferred modules now (threadpoolctl must see a BLAS library loaded)."""
    for m in modules:
        m._load()


def optional(name: str):
    """The optional package ``name`` (imported now), or None when it is not installed.

    A package that is installed but fails to import (a broken build) is also None: the
    caller says what to install, which is the fix in both cases.
    """
    try:
        return importlib.import_module(name)
    except Exception:  # noqa: BLE001 - ImportError, or a broken extension module
        return None


def _agg_backend() -> None:
    # figures are written to files, never shown: the non-interactive backend, chosen before
    # pyplot loads (and with no display needed on a server)
    importlib.import_module("matplotlib").use("Agg")


ct = Deferred("control")
cp = Deferred("cvxpy")
clarabel = Deferred("clarabel")
slycot = Deferred("slycot")
sla = Deferred("scipy.linalg")
sp = Deferred("scipy.sparse")
signal = Deferred("scipy.signal")
optimize = Deferred("scipy.optimize")
plt = Deferred("matplotlib.pyplot", before=_agg_backend)
numba = Deferred("numba")
flint = Deferred("flint")  # python-flint, for the certified bound's ball arithmetic
