"""Clarabel called directly on the standard form of :func:`qdesign.core.cone.cone_program`.

This skips cvxpy's canonicalisation, most of the time of a small solve and all of a re-solve
with new weight values.
"""

from __future__ import annotations

import numpy as np

from ...core.cone import cone_program
from ...core.errors import ProblemError
from ...core.heavy import clarabel, sp

__all__ = ["solve"]


def _cones(spec):
    """Clarabel's cone list of a ``[(kind, size)]`` spec.

    The last few are kept: a search solves hundreds of programs of one shape, each with a
    cone per grid point.
    """
    key = tuple(spec)
    if key not in _CONES:
        if len(_CONES) >= 8:
            _CONES.pop(next(iter(_CONES)))
        _CONES[key] = [clarabel.ZeroConeT(size) if kind == "zero"
                       else clarabel.SecondOrderConeT(size) for kind, size in key]
    return _CONES[key]


_CONES: dict = {}


def solve(terms, T, keep, equalities, scale_power, opts):
    """``(status, x, info)`` of one Clarabel solve; ``status`` is Clarabel's own string."""
    cp = cone_program(terms, T, keep, equalities, scale_power)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    # Clarabel's default (0) starts a thread per core for the factorisation; on the small,
    # dense-column KKT systems of a grid SOCP they cost more than they give (a 4005-cone solve
    # on two cores: 2.6 s with the default, 1.25 s with one thread). A user may set it.
    settings.max_threads = 1
    for key, value in opts.items():
        if not hasattr(settings, key):
            raise ProblemError(f"unknown Clarabel setting {key!r}")
        try:
            setattr(settings, key, value)
        except (TypeError, ValueError, OverflowError) as exc:  # the binding checks the type
            raise ProblemError(f"Clarabel setting {key} = {value!r} is not valid "
                               f"({' '.join(str(exc).split())})") from None
    P = sp.csc_matrix((cp.q.size, cp.q.size))
    sol = clarabel.DefaultSolver(P, cp.q, cp.A, cp.b, _cones(cp.cones), settings).solve()
    status = str(sol.status).split(".")[-1]
    return status, np.asarray(sol.x, float), {"iterations": int(sol.iterations),
                                              "solver_time_s": float(sol.solve_time)}
