"""SOCP assembly and solve (cvxpy + Clarabel): arrays on a grid in, coefficients out.

A constraint *term* is a list of complex affine maps ``f_j(theta) = c_j + M_j theta`` sampled
on the grid; the term asks ``||[f_1; f_2; ...](j omega_i)||_2 <= gamma`` (soft) or ``<= 1``
(hard) at every grid point, a second-order cone of dimension ``1 + 2 * len(term)`` per point.
This module alone turns such arrays into cones; the bases and weights only produce arrays.

Numerics: the basis matrix is orthonormalised on the grid (pivoted QR) and every cone is
scaled to unit size, since an unscaled power basis makes Clarabel fail at a dozen terms.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from .result import INACCURATE, INFEASIBLE, OPTIMAL, SOLVER_ERROR

__all__ = ["Term", "SOCPResult", "solve_socp", "orthonormalize"]


@dataclass(frozen=True)
class Term:
    """One weighted constraint on the grid.

    Attributes
    ----------
    name : str
        Cost label (``"eq35"``, ``"eq29"``, ...).
    offsets : list of numpy.ndarray
        ``c_j``, complex, shape ``(n_grid,)`` each.
    matrices : list of numpy.ndarray
        ``M_j``, complex, shape ``(n_grid, n)`` each.
    hard : bool
        ``<= 1`` when True, ``<= gamma`` otherwise.
    """

    name: str
    offsets: list
    matrices: list
    hard: bool = False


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
        cvxpy's status string.
    solve_time_s : float
        Wall time of assembly and solve.
    info : dict
        Clarabel iterations and timings, retries.
    """

    status: str
    theta: np.ndarray | None
    gamma: float | None
    solver_status: str
    solve_time_s: float
    info: dict = field(default_factory=dict)


def orthonormalize(phi: np.ndarray, rtol: float = 1e-10):
    """Pivoted QR of the real-stacked basis matrix: returns ``(T, keep)``.

    ``phi[:, keep] @ T`` has orthonormal real-stacked columns on the grid, and
    ``theta[keep] = T @ eta``. Columns that are numerically dependent on the grid
    (``|R_kk| < rtol |R_00|``) are dropped, their coefficient fixed at 0.
    """
    X = np.vstack([phi.real, phi.imag])
    _, R, piv = sla.qr(X, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    k = int(np.sum(d > rtol * d[0])) if d.size and d[0] > 0 else 0
    keep = piv[:k]
    T = sla.solve_triangular(R[:k, :k], np.eye(k))
    return T, keep


_STATUS = {
    cp.OPTIMAL: OPTIMAL,
    cp.OPTIMAL_INACCURATE: INACCURATE,
    cp.INFEASIBLE: INFEASIBLE,
    cp.INFEASIBLE_INACCURATE: INFEASIBLE,
}


def _assemble(terms, T, keep, eq_rows, scale_power):
    k = len(keep)
    eta = cp.Variable(k)
    gamma = cp.Variable(nonneg=True)
    cons = []
    for term in terms:
        comps = []
        for c, M in zip(term.offsets, term.matrices):
            Mk = M[:, keep] @ T
            comps.append((c, Mk))
        # per-point scale: the size of the affine map at that point
        size = np.zeros(comps[0][0].shape[0])
        for c, Mk in comps:
            size = np.maximum(size, np.maximum(np.abs(c), np.linalg.norm(Mk, axis=1)))
        inv = 1.0 / np.maximum(size, 1e-300) ** scale_power
        rows = []
        for c, Mk in comps:
            rows.append(cp.multiply(inv, c.real + (Mk.real @ eta)))
            rows.append(cp.multiply(inv, c.imag + (Mk.imag @ eta)))
        X = cp.vstack(rows)
        t = inv if term.hard else cp.multiply(inv, gamma)
        cons.append(cp.SOC(t, X, axis=0))
    for row, value in eq_rows:
        cons.append((row[keep] @ T) @ eta == value)
    has_soft = any(not t.hard for t in terms)
    return cp.Problem(cp.Minimize(gamma if has_soft else 0), cons), eta, gamma


def solve_socp(terms, n: int, *, equalities=(), phi_for_scaling=None,
               solver_options=None) -> SOCPResult:
    """Minimise gamma subject to the terms on the grid (Clarabel through cvxpy).

    Parameters
    ----------
    terms : list of Term
        Soft (``<= gamma``) and hard (``<= 1``) constraints.
    n : int
        Number of basis coefficients.
    equalities : sequence of (row, value)
        Linear equalities ``row @ theta = value`` (e.g. ``Q(0) = 1``).
    phi_for_scaling : numpy.ndarray
        The basis matrix on the grid, orthonormalised to condition the problem.
    solver_options : dict, optional
        Passed to Clarabel.

    Returns
    -------
    SOCPResult
        Only cvxpy's ``optimal`` maps to OPTIMAL; ``optimal_inaccurate`` is retried once with
        the cones scaled differently and, if still inaccurate, reported as INACCURATE.
    """
    t0 = time.perf_counter()
    T, keep = orthonormalize(phi_for_scaling) if phi_for_scaling is not None \
        else (np.eye(n), np.arange(n))
    opts = dict(solver_options or {})
    attempts = []
    result = None
    for scale_power in (1.0, 0.5):
        prob, eta, gamma = _assemble(terms, T, keep, equalities, scale_power)
        try:
            prob.solve(solver=cp.CLARABEL, **opts)
            status = prob.status
        except cp.error.SolverError as exc:
            status = f"solver_error: {exc}"
        attempts.append({"scale_power": scale_power, "status": status,
                         "iterations": getattr(prob.solver_stats, "num_iters", None),
                         "solver_time_s": getattr(prob.solver_stats, "solve_time", None)})
        mapped = _STATUS.get(status, SOLVER_ERROR)
        theta = None
        if mapped in (OPTIMAL, INACCURATE) and eta.value is not None:
            theta = np.zeros(n)
            theta[keep] = T @ eta.value
        g = float(gamma.value) if gamma.value is not None else None
        result = (mapped, theta, g, status)
        if mapped != INACCURATE:
            break
    mapped, theta, g, status = result
    return SOCPResult(mapped, theta, g, status, time.perf_counter() - t0,
                      {"attempts": attempts, "n_kept": int(len(keep)), "n": int(n)})
