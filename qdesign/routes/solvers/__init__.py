"""Solver interfaces of the convex route, one module per backend, one status map.

:func:`solve` is the one solve path (the design loop and :class:`qdesign.routes.socp.GridSOCP` both
use it): it assembles the cone program (:mod:`qdesign.core.cone`), calls the backend, retries an
inaccurate solve once with the cones scaled differently, and maps the solver's status through
:data:`STATUS`. Only a solved problem counts as success.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ...certified.status import INACCURATE, INFEASIBLE, OPTIMAL, SOLVER_ERROR
from ...core.errors import ProblemError
from . import clarabel_backend, cvxpy_backend

__all__ = ["solve", "SOCPResult", "STATUS", "BACKENDS", "STALLED"]

BACKENDS = ("clarabel", "cvxpy")
# the one status map: each backend's own status strings -> qdesign statuses
STATUS = {
    # Clarabel (direct)
    "Solved": OPTIMAL, "AlmostSolved": INACCURATE,
    "PrimalInfeasible": INFEASIBLE, "AlmostPrimalInfeasible": INFEASIBLE,
    # cvxpy
    "optimal": OPTIMAL, "optimal_inaccurate": INACCURATE,
    "infeasible": INFEASIBLE, "infeasible_inaccurate": INFEASIBLE,
}
# scalings of the cones tried in turn while a solve ends inaccurate or stalls
SCALE_POWERS = (1.0, 0.5)
# a solve that stopped for lack of progress: a solver error if it is the last attempt, but
# the other scaling is tried first (the belt axis with a step envelope and an rms bound
# stalled Clarabel at 34 iterations on one machine's BLAS, and solved at the other scaling)
STALLED = ("InsufficientProgress",)


@dataclass(frozen=True)
class SOCPResult:
    """Outcome of one SOCP solve.

    Attributes
    ----------
    status : str
        qdesign status (OPTIMAL, INACCURATE, INFEASIBLE, SOLVER_ERROR).
    theta : numpy.ndarray or None
        Basis coefficients.
    gamma : float or None
        Grid value of the objective (the solver's, not certified).
    solver_status : str
        The backend's own status string.
    solve_time_s : float
        Wall time of assembly and solve.
    info : dict
        Iterations and timings of each attempt.
    """

    status: str
    theta: np.ndarray | None
    gamma: float | None
    solver_status: str
    solve_time_s: float
    info: dict = field(default_factory=dict)


def _backend(name):
    if name not in BACKENDS:
        raise ProblemError(f"unknown backend {name!r}; choose from {', '.join(BACKENDS)}")
    return {"clarabel": clarabel_backend, "cvxpy": cvxpy_backend}[name]


def solve(terms, n: int, *, T, keep, equalities=(), solver_options=None,
          backend: str = "clarabel", retry: bool = True,
          after: SOCPResult | None = None) -> SOCPResult:
    """Minimise gamma subject to the terms, in the orthonormal coordinates ``(T, keep)``.

    Parameters
    ----------
    terms : list of qdesign.core.cone.Term
    n : int
        Number of basis coefficients (``theta`` has this length).
    T, keep : from :func:`qdesign.core.cone.orthonormalize`
    equalities : sequence of (row, value)
        Linear equalities ``row @ theta = value`` (e.g. ``Q(0) = 1``).
    solver_options : dict, optional
        Backend settings.
    backend : str
        ``"clarabel"`` (direct) or ``"cvxpy"``.
    retry : bool
        Retry an inaccurate or stalled (:data:`STALLED`) solve with the other cone scaling
        (off for the intermediate rounds of the exchange scheme, which only pick points).
    after : SOCPResult, optional
        An earlier solve of these same terms: the retry goes on from the scalings it tried
        (the same solve again would end where it did), and its attempts are kept in ``info``.
        Returned unchanged when it tried every scaling or was neither inaccurate nor stalled.

    Returns
    -------
    SOCPResult
        Only a solved problem maps to OPTIMAL; an inaccurate or stalled one is retried with
        the cones scaled differently and, if still inaccurate, reported as INACCURATE (still
        stalled: SOLVER_ERROR).
    """
    mod = _backend(backend)
    t0 = time.perf_counter()
    opts = dict(solver_options or {})
    attempts, mapped, x = [], SOLVER_ERROR, None
    scales = SCALE_POWERS if retry else SCALE_POWERS[:1]
    if after is not None:
        if after.status != INACCURATE and after.solver_status not in STALLED:
            return after
        attempts = list(after.info.get("attempts", []))
        tried = {a["scale_power"] for a in attempts}
        scales = [s for s in scales if s not in tried]
        if not scales:
            return after
    for scale_power in scales:
        raw, x, info = mod.solve(terms, T, keep, equalities, scale_power, opts)
        mapped = STATUS.get(raw, SOLVER_ERROR)
        if mapped not in (OPTIMAL, INACCURATE):
            x = None
        attempts.append({"scale_power": scale_power, "status": raw, **info})
        if mapped != INACCURATE and raw not in STALLED:
            break
    theta = g = None
    if x is not None:
        theta = np.zeros(n)
        theta[keep] = T @ x[:-1]
        g = float(x[-1]) if np.isfinite(x[-1]) else None
    if all(t.hard for t in terms):
        g = None
    spent = time.perf_counter() - t0 + (after.solve_time_s if after is not None else 0.0)
    return SOCPResult(mapped, theta, g, attempts[-1]["status"], spent,
                      {"attempts": attempts, "n_kept": int(len(keep)), "n": int(n),
                       "backend": backend})
