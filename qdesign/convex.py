"""SOCP assembly and solve (cvxpy + Clarabel): arrays on a grid in, coefficients out.

A constraint *term* is a list of complex affine maps ``f_j(theta) = c_j + M_j theta`` sampled
on the grid; the term asks ``||[f_1; f_2; ...](j omega_i)||_2 <= gamma`` (soft) or ``<= 1``
(hard) at every grid point, a second-order cone of dimension ``1 + 2 * len(term)`` per point.
This module alone turns such arrays into cones; the bases and weights only produce arrays.

Numerics: the basis matrix is orthonormalised on the grid (pivoted QR) and every cone is
scaled to unit size, since an unscaled power basis makes Clarabel fail at a dozen terms.

Two backends build the same problem: ``"clarabel"`` (default) assembles the cone program
``min gamma  s.t.  b - A x in K`` in numpy and calls Clarabel directly, which skips cvxpy's
canonicalisation (most of the time of a small solve, and all of a re-solve with new weight
values); ``"cvxpy"`` states it in cvxpy, readable and solver-agnostic. The tests check that
they agree.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import clarabel
import cvxpy as cp
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from .result import INACCURATE, INFEASIBLE, OPTIMAL, SOLVER_ERROR

__all__ = ["Term", "SOCPResult", "solve_socp", "orthonormalize", "conic_data", "BACKENDS"]

BACKENDS = ("clarabel", "cvxpy")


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
        comps, inv = _scaled_components(term, T, keep, scale_power)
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


def _scaled_components(term, T, keep, scale_power):
    comps = [(c, M[:, keep] @ T) for c, M in zip(term.offsets, term.matrices)]
    size = np.zeros(comps[0][0].shape[0])
    for c, Mk in comps:
        size = np.maximum(size, np.maximum(np.abs(c), np.linalg.norm(Mk, axis=1)))
    return comps, 1.0 / np.maximum(size, 1e-300) ** scale_power


def conic_data(terms, T, keep, equalities=(), scale_power: float = 1.0):
    """Clarabel's standard form of the SOCP: ``(P, q, A, b, cones)`` over ``x = [eta, gamma]``.

    Each grid point of a term gives one second-order cone ``(t, v)`` with ``t = inv gamma``
    (soft) or ``t = inv`` (hard) and ``v = inv [Re f_1; Im f_1; ...]``, ``inv`` the point's
    scale; the equalities come first as a zero cone. ``s = b - A x`` must lie in the cones.
    """
    k = len(keep)
    A_blocks, b_blocks, cones = [], [], []
    if equalities:
        A_blocks.append(np.array([np.append(row[keep] @ T, 0.0) for row, _ in equalities]))
        b_blocks.append(np.array([v for _, v in equalities], float))
        cones.append(clarabel.ZeroConeT(len(equalities)))
    for term in terms:
        comps, inv = _scaled_components(term, T, keep, scale_power)
        n, m = inv.size, 1 + 2 * len(comps)
        A = np.zeros((n, m, k + 1))
        b = np.zeros((n, m))
        if term.hard:
            b[:, 0] = inv
        else:
            A[:, 0, k] = -inv
        for j, (c, Mk) in enumerate(comps):
            A[:, 1 + 2 * j, :k] = -inv[:, None] * Mk.real
            A[:, 2 + 2 * j, :k] = -inv[:, None] * Mk.imag
            b[:, 1 + 2 * j] = inv * c.real
            b[:, 2 + 2 * j] = inv * c.imag
        A_blocks.append(A.reshape(n * m, k + 1))
        b_blocks.append(b.ravel())
        cones.extend([clarabel.SecondOrderConeT(m)] * n)
    q = np.zeros(k + 1)
    if any(not t.hard for t in terms):
        q[k] = 1.0
    P = sp.csc_matrix((k + 1, k + 1))
    return P, q, sp.csc_matrix(np.vstack(A_blocks)), np.concatenate(b_blocks), cones


_CLARABEL_STATUS = {
    "Solved": OPTIMAL,
    "AlmostSolved": INACCURATE,
    "PrimalInfeasible": INFEASIBLE,
    "AlmostPrimalInfeasible": INFEASIBLE,
}


def _solve_clarabel(terms, T, keep, equalities, scale_power, opts):
    P, q, A, b, cones = conic_data(terms, T, keep, equalities, scale_power)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    for key, value in opts.items():
        setattr(settings, key, value)
    sol = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
    status = str(sol.status).split(".")[-1]
    mapped = _CLARABEL_STATUS.get(status, SOLVER_ERROR)
    x = np.asarray(sol.x) if mapped in (OPTIMAL, INACCURATE) else None
    info = {"status": status, "iterations": int(sol.iterations),
            "solver_time_s": float(sol.solve_time)}
    return mapped, x, info


def _solve_cvxpy(terms, T, keep, equalities, scale_power, opts):
    prob, eta, gamma = _assemble(terms, T, keep, equalities, scale_power)
    try:
        prob.solve(solver=cp.CLARABEL, **opts)
        status = prob.status
    except cp.error.SolverError as exc:
        status = f"solver_error: {exc}"
    mapped = _STATUS.get(status, SOLVER_ERROR)
    x = None
    if mapped in (OPTIMAL, INACCURATE) and eta.value is not None:
        x = np.append(eta.value, gamma.value if gamma.value is not None else np.nan)
    info = {"status": status, "iterations": getattr(prob.solver_stats, "num_iters", None),
            "solver_time_s": getattr(prob.solver_stats, "solve_time", None)}
    return mapped, x, info


def solve_socp(terms, n: int, *, equalities=(), phi_for_scaling=None,
               solver_options=None, backend: str = "clarabel") -> SOCPResult:
    """Minimise gamma subject to the terms on the grid (Clarabel, directly or through cvxpy).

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
        Clarabel settings (attribute names of ``clarabel.DefaultSettings``).
    backend : str
        ``"clarabel"`` (direct) or ``"cvxpy"``.

    Returns
    -------
    SOCPResult
        Only a solved problem maps to OPTIMAL; an inaccurate one is retried once with the
        cones scaled differently and, if still inaccurate, reported as INACCURATE.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose from {', '.join(BACKENDS)}")
    t0 = time.perf_counter()
    T, keep = orthonormalize(phi_for_scaling) if phi_for_scaling is not None \
        else (np.eye(n), np.arange(n))
    opts = dict(solver_options or {})
    run = _solve_clarabel if backend == "clarabel" else _solve_cvxpy
    attempts = []
    for scale_power in (1.0, 0.5):
        mapped, x, info = run(terms, T, keep, equalities, scale_power, opts)
        attempts.append({"scale_power": scale_power, **info})
        if mapped != INACCURATE:
            break
    theta = g = None
    if x is not None:
        theta = np.zeros(n)
        theta[keep] = T @ x[:-1]
        g = float(x[-1]) if np.isfinite(x[-1]) else None
    if not any(not t.hard for t in terms):
        g = None
    return SOCPResult(mapped, theta, g, attempts[-1]["status"], time.perf_counter() - t0,
                      {"attempts": attempts, "n_kept": int(len(keep)), "n": int(n),
                       "backend": backend})
