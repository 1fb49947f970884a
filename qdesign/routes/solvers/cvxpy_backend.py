"""The same SOCP stated in cvxpy (readable, solver-agnostic), solved with Clarabel.

The tests check that it agrees with the direct backend.
"""

from __future__ import annotations

import numpy as np

from ...core.cone import rhs_in, scaled_components
from ...core.heavy import cp

__all__ = ["solve"]


def _problem(terms, T, keep, equalities, scale_power):
    eta = cp.Variable(len(keep))
    gamma = cp.Variable(nonneg=True)
    cons = []
    for term in terms:
        comps, inv = scaled_components(term, T, keep, scale_power)
        rows = []
        for c, Mk in comps:
            rows.append(cp.multiply(inv, c.real + (Mk.real @ eta)))
            rows.append(cp.multiply(inv, c.imag + (Mk.imag @ eta)))
        if term.constant is not None:
            rows.append(inv * term.constant)
        if term.hard:
            t0, t_eta = rhs_in(term, T, keep, inv)
            t = t0 if t_eta is None else t0 + t_eta @ eta
        else:
            t = cp.multiply(inv, gamma)
        cons.append(cp.SOC(t, cp.vstack(rows), axis=0))
    for row, value in equalities:
        cons.append((row[keep] @ T) @ eta == value)
    has_soft = any(not t.hard for t in terms)
    return cp.Problem(cp.Minimize(gamma if has_soft else 0), cons), eta, gamma


def solve(terms, T, keep, equalities, scale_power, opts):
    """``(status, x, info)`` of one cvxpy solve; ``status`` is cvxpy's own string."""
    prob, eta, gamma = _problem(terms, T, keep, equalities, scale_power)
    try:
        prob.solve(solver=cp.CLARABEL, **opts)
        status = prob.status
    except cp.error.SolverError as exc:
        return f"solver_error: {' '.join(str(exc).split())}", None, {}
    x = None
    if eta.value is not None:
        x = np.append(eta.value, gamma.value if gamma.value is not None else np.nan)
    stats = prob.solver_stats
    return status, x, {"iterations": getattr(stats, "num_iters", None),
                       "solver_time_s": getattr(stats, "solve_time", None)}
