"""The convex route: Q as a basis expansion, the weighted constraints as an SOCP on a grid.

Q itself is the free, stable parameter of the DOB, and every cost of the paper is affine in
Q at each frequency, so eq. (35) and its relatives are second-order cones there; no pseudo
open loop (eq. 26) is needed. The grid solution is certified off the grid (exact norms of
the realised Q) and the grid is refined at the peaks until grid and certificate agree.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from .basis import fir_basis, kautz_basis, kautz_basis_discrete, laguerre_basis, poles_basis
from .convex import Term, solve_socp
from .errors import ProblemError
from .grid import band_rad_s, log_grid, refine
from .lti import freqresp, is_stable, relative_degree
from .result import INFEASIBLE, SOLUTION_PRESENT, Design
from .verify import certify, gamma_lower_bound

__all__ = ["design_socp", "make_basis", "auto_pole", "GridSOCP", "FORMULATIONS", "BASES",
           "DEFAULT_ORDER", "DEFAULT_GRID_POINTS"]

BASES = ("poles", "laguerre", "kautz", "fir")
# eq35: the stacked cost (default); separate: eqs. (29) and (34) each <= gamma or hard <= 1;
# closed_loop: eqs. (27) and (30)-(31) directly, with L fixed (S_clo, T_clo affine in Q).
# pointwise: eq. (27) and the tightest W_MD that eq. (33) allows, |Q| <= |(1+L)/W_M| - |L|,
# used on the grid as a frequency-wise weight with no rational fit.
FORMULATIONS = ("eq35", "separate", "closed_loop", "pointwise")
DEFAULT_ORDER = {"poles": 24, "laguerre": 32, "kautz": 32, "fir": 64}
DEFAULT_GRID_POINTS = 400
KAUTZ_ZETA = 0.7
# Decades the default basis poles extend beyond the problem's corner frequencies.
POLE_DECADES_LO, POLE_DECADES_HI = 1.0, 3.0


def _corners(problem):
    lo, hi = band_rad_s(problem, margin_decades=0.0)
    return lo, hi


def make_basis(problem, family: str = "poles", order: int | None = None, dt: float | None = None,
               pole: float | None = None):
    """The basis a design uses, with automatic poles from the problem's corner frequencies.

    Parameters
    ----------
    problem : Problem
    family : str
        One of :data:`BASES`.
    order : int, optional
        Number of basis functions (default :data:`DEFAULT_ORDER`).
    dt : float, optional
        Sample time (s) for a discrete design (``fir`` always is; ``laguerre`` and ``kautz``
        may be).
    pole : float, optional
        Laguerre / Kautz pole modulus in rad/s (default: :func:`auto_pole`).

    Returns
    -------
    qdesign.basis.Basis
        Continuous bases have the relative degree of ``P_n`` (and of W_MD's excess);
        discrete ones one sample of delay (that of a ZOH-discretised ``P_n``).
    """
    if family not in BASES:
        raise ProblemError(f"unknown basis {family!r}; choose from {', '.join(BASES)}")
    n = int(order or DEFAULT_ORDER[family])
    if n < 1:
        raise ProblemError(f"order must be at least 1, got {n}")
    if pole is not None and not (np.isfinite(pole) and pole > 0):
        raise ProblemError(f"pole must be a positive frequency in rad/s, got {pole}")
    r = max(problem.relative_degree, -relative_degree(problem.W_MD), 1)
    lo, hi = _corners(problem)
    if family == "fir":
        if dt is None:
            raise ProblemError("the fir basis is discrete: give --dt SECONDS")
        return fir_basis(n, dt)
    if family == "poles":
        if dt is not None:
            raise ProblemError("the poles basis is continuous; discrete designs use fir, "
                               "laguerre or kautz")
        return poles_basis(lo / 10**POLE_DECADES_LO, hi * 10**POLE_DECADES_HI, n, r)
    if dt is not None and pole is not None and not pole < np.pi / dt:
        raise ProblemError(f"pole {pole:g} rad/s is above Nyquist ({np.pi / dt:g} rad/s)")
    a = pole if pole is not None else auto_pole(problem, family, dt)
    return _family(family, a, n, r, dt)


def _family(family, a, n, r, dt):
    if family == "laguerre":
        return laguerre_basis(float(np.exp(-a * dt)), n, 1, dt) if dt else laguerre_basis(a, n, r)
    if dt:
        return kautz_basis_discrete(a, KAUTZ_ZETA, n, dt)
    return kautz_basis(a, KAUTZ_ZETA, n, r)


def auto_pole(problem, family: str, dt: float | None = None) -> float:
    """Laguerre / Kautz pole (rad/s): the best of a few multiples of the weights' crossover.

    Candidates are ``{0.5, 1, 2, 4, 8} x`` the frequency where ``|W_PD| = |W_MD|`` (below
    Nyquist for a discrete basis); each is scored by the eq. (35) grid optimum of a 16-term
    basis on a 100-point grid (a few tens of milliseconds), and the lowest wins.
    """
    from .grid import weight_crossover_rad_s

    w_c = weight_crossover_rad_s(problem)
    r = max(problem.relative_degree, -relative_degree(problem.W_MD), 1)
    lo, hi = band_rad_s(problem)
    if dt:
        hi = np.pi / dt
    omega = log_grid(lo, hi, 100)
    best = (np.inf, w_c)
    for m in (0.5, 1.0, 2.0, 4.0, 8.0):
        a = m * w_c
        if dt and not a < 0.5 * np.pi / dt:
            continue
        res = GridSOCP(problem, _family(family, a, 16, r, dt), omega).solve()
        if res.gamma is not None and res.status in SOLUTION_PRESENT and res.gamma < best[0]:
            best = (res.gamma, a)
    return float(best[1])


def _terms(problem, phi, omega, formulation, hard):
    """Constraint terms of a formulation on the grid (complex affine maps of theta)."""
    wpd = freqresp(problem.W_PD, omega)
    wmd = freqresp(problem.W_MD, omega)
    zero = np.zeros_like(wpd)
    if formulation == "eq35":
        terms = [Term("eq35", [wpd, zero], [-wpd[:, None] * phi, wmd[:, None] * phi])]
    elif formulation == "separate":
        terms = [Term("eq29", [wpd], [-wpd[:, None] * phi], hard="eq29" in hard),
                 Term("eq34", [zero], [wmd[:, None] * phi], hard="eq34" in hard)]
    elif formulation in ("closed_loop", "pointwise"):
        L = problem.L
        if L is None or "W_P" not in problem.weights or "W_M" not in problem.weights:
            raise ProblemError("the closed_loop formulation needs a controller (or [loop]) and "
                               "the weights W_P and W_M")
        lw = freqresp(L, omega)
        s_cl = 1.0 / (1.0 + lw)
        wp = freqresp(problem.weights["W_P"], omega) * s_cl
        wm = freqresp(problem.weights["W_M"], omega) * s_cl
        # eq. (27): W_P (1 - Q)/(1 + L); eq. (31): W_M (L + Q)/(1 + L), affine in Q
        terms = [Term("eq27", [wp], [-wp[:, None] * phi], hard="eq27" in hard)]
        if formulation == "closed_loop":
            terms.append(Term("eq30", [wm * lw], [wm[:, None] * phi], hard="eq30" in hard))
        else:
            # eq. (32) pointwise: |Q| <= |W_M^-1 (1 + L)| - |L| implies eq. (31) <= 1
            from .dob import eq33_bound

            rhs = eq33_bound(problem.weights["W_M"], L, omega)
            w33 = np.where(rhs > 0, 1.0 / np.maximum(rhs, 1e-300), np.inf)
            terms.append(Term("eq30", [zero], [w33[:, None] * phi], hard=True))
    else:
        raise ProblemError(f"unknown formulation {formulation!r}; choose from "
                           f"{', '.join(FORMULATIONS)}")
    # closed-loop costs asked for as hard constraints of another formulation (e.g. eq35 with
    # eq. (31) held directly): S_clo and T_clo are affine in Q with L fixed
    names = {t.name for t in terms}
    for extra in [h for h in hard if h in ("eq27", "eq30") and h not in names]:
        L = problem.L
        key = "W_P" if extra == "eq27" else "W_M"
        if L is None or key not in problem.weights:
            raise ProblemError(f"--hard {extra} needs a controller (or [loop]) and {key}")
        lw = freqresp(L, omega)
        wgt = freqresp(problem.weights[key], omega) / (1.0 + lw)
        if extra == "eq27":
            terms.append(Term("eq27", [wgt], [-wgt[:, None] * phi], hard=True))
        else:
            terms.append(Term("eq30", [wgt * lw], [wgt[:, None] * phi], hard=True))
    unknown = [h for h in hard if h not in {t.name for t in terms}]
    if unknown:
        raise ProblemError(f"--hard {', '.join(unknown)}: not a cost of the {formulation} "
                           "formulation")
    if "W_T" in problem.weights:
        wt = freqresp(problem.weights["W_T"], omega)
        terms.append(Term("eq18", [zero], [wt[:, None] * phi], hard=True))
    for name, _, Delta in problem.plants:  # multi-model: |Delta_i Q| <= 1 for every plant
        dw = freqresp(Delta, omega)
        terms.append(Term(f"rs:{name}", [zero], [dw[:, None] * phi], hard=True))
    return terms


def _infeasibility_reason(problem, terms, lb, omega=None) -> str | None:
    """Name a hard constraint that no strictly proper Q can meet, from the asymptotes."""
    for t in terms:
        if t.hard and omega is not None and t.matrices and not np.all(
                np.isfinite(t.matrices[0])):
            bad = omega[~np.all(np.isfinite(t.matrices[0]), axis=1)] / (2 * np.pi)
            return (f"{t.name}: eq. (32) has no solution at {bad.min():.4g} to {bad.max():.4g} "
                    "Hz, where |W_M^-1 (1 + L)| - |L| <= 0")
        if not t.hard:
            continue
        if t.name == "eq29" and lb["eq29_asymptotic"] > 1:
            return (f"eq29 <= 1 is infeasible: every strictly proper Q has ||W_PD (1-Q)|| >= "
                    f"|W_PD(inf)| = {lb['eq29_asymptotic']:.6g}")
        if t.name == "eq27":
            wp_inf = abs(freqresp(problem.weights["W_P"], np.array([1e12]))[0])
            l_inf = abs(freqresp(problem.L, np.array([1e12]))[0])
            if wp_inf / (1 + l_inf) > 1:
                return (f"eq27 <= 1 is infeasible: |W_P(inf)| / |1 + L(inf)| = "
                        f"{wp_inf / (1 + l_inf):.6g} > 1 for every strictly proper Q")
    return None


class GridSOCP:
    """The grid SOCP of one basis on one grid, kept for fast re-solves with new weights.

    The basis is evaluated and orthonormalised once; :meth:`solve` only re-evaluates the
    weights (polynomials on the grid), re-assembles the cones and calls Clarabel. This is
    the tool for sweeps over weight parameters; its results are grid values, not
    certificates (certify a chosen design with :func:`qdesign.certify` or re-run
    :func:`design_socp`).

    Parameters
    ----------
    problem : Problem
    basis : qdesign.basis.Basis
    omega : array_like
        Grid in rad/s.
    formulation, hard, q0 : as in :func:`design_socp`.

    Examples
    --------
    >>> from qdesign import load_problem
    >>> p = load_problem("paper")
    >>> g = GridSOCP(p, make_basis(p), np.logspace(-3, 7, 200))
    >>> round(g.solve().gamma, 3)
    5.051
    """

    def __init__(self, problem, basis, omega, formulation: str = "eq35", hard=(), q0=False):
        from .convex import orthonormalize

        self.problem, self.basis = problem, basis
        self.omega = np.asarray(omega, float)
        self.formulation, self.hard = formulation, tuple(hard)
        self.phi = basis.evaluate(self.omega)
        self.T, self.keep = orthonormalize(self.phi)
        self.equalities = [(basis.dc_row(), 1.0)] if q0 else []

    def solve(self, **weights):
        """Solve with some weights replaced (``W_PD=..., W_MD=...`` as transfer functions).

        Returns
        -------
        qdesign.convex.SOCPResult
        """
        from .convex import _solve_clarabel

        problem = self.problem
        if weights:
            unknown = set(weights) - set(problem.weights)
            if unknown:
                raise ProblemError(f"unknown weights: {', '.join(sorted(unknown))}")
            problem = dataclasses.replace(problem, weights={**problem.weights, **weights})
        t0 = time.perf_counter()
        terms = _terms(problem, self.phi, self.omega, self.formulation, self.hard)
        mapped, x, info = _solve_clarabel(terms, self.T, self.keep, self.equalities, 1.0, {})
        theta = None
        if x is not None:
            theta = np.zeros(self.basis.size)
            theta[self.keep] = self.T @ x[:-1]
        gamma = float(x[-1]) if x is not None else None
        from .convex import SOCPResult

        return SOCPResult(mapped, theta, gamma, info["status"], time.perf_counter() - t0, info)


def design_socp(problem, *, basis: str = "poles", order: int | None = None,
                dt: float | None = None, formulation: str = "eq35", hard=(), q0: bool = False,
                n_grid: int = DEFAULT_GRID_POINTS, tol: float = 1e-3, max_iter: int = 8,
                pole: float | None = None, solver_options=None,
                backend: str = "clarabel") -> Design:
    """Design Q as a basis expansion by an SOCP on a frequency grid, certified off the grid.

    Parameters
    ----------
    problem : Problem
    basis : str
        ``poles`` (default), ``laguerre``, ``kautz`` or ``fir`` (see :func:`make_basis`).
    order : int, optional
        Number of basis functions.
    dt : float, optional
        Sample time (s) for a discrete design (certified on the unit circle up to Nyquist).
    formulation : str
        ``eq35`` (default, the problem the paper solves with hinfsyn), ``separate``
        (eqs. (29) and (34)), ``closed_loop`` (eqs. (27) and (30) with L fixed) or
        ``pointwise`` (eq. (27) with the bound of eq. (32) as a frequency-wise weight on Q).
    hard : iterable of str
        Costs of the formulation to hold as ``<= 1`` instead of ``<= gamma``.
    q0 : bool
        Impose ``Q(0) = 1`` (exact rejection of a constant disturbance).
    n_grid : int
        Points of the initial log grid.
    tol : float
        Largest relative excess of the certified value over the grid value (default 0.1%).
    max_iter : int
        Grid refinements before giving up on the tolerance.
    pole : float, optional
        Laguerre / Kautz pole (rad/s).
    solver_options : dict, optional
        Clarabel settings.
    backend : str
        ``"clarabel"`` (direct, default) or ``"cvxpy"`` (see :mod:`qdesign.convex`).

    Returns
    -------
    Design
        ``gamma`` is the grid optimum, ``verified_gamma`` the certified norm of the
        objective's costs for the Q returned (the largest of the soft costs).

    Notes
    -----
    Eq. (35) pointwise: ``||[W_PD (1 - Phi theta); W_MD Phi theta](j omega_i)|| <= gamma``.
    The robust-stability condition of the loop ``1 + Delta Q`` of eq. (17) with
    ``|Delta| <= |W_T|`` is ``||W_T Q|| < 1`` by the small-gain theorem; eq. (18) prints
    ``Q^-1``, which is not it. It is imposed whenever the problem has ``W_T``; each extra
    plant ``P_i`` of the problem adds ``|Delta_i Q| <= 1`` with ``Delta_i = P_i/P_n - 1``.

    Examples
    --------
    >>> from qdesign import load_problem
    >>> d = design_socp(load_problem("paper"))
    >>> d.stable, round(d.verified_gamma, 2)
    (True, 5.05)
    """
    t0 = time.perf_counter()
    hard = tuple(hard)
    b = make_basis(problem, basis, order, dt, pole)
    lo, hi = band_rad_s(problem)
    if b.dt:
        hi = np.pi / b.dt
        lo = min(lo, hi / 1e6)
    else:
        p = np.abs(b.poles[np.abs(b.poles) > 0])
        if p.size:
            lo, hi = min(lo, p.min() / 100), max(hi, p.max() * 100)
    omega = log_grid(lo, hi, n_grid)
    lb = gamma_lower_bound(problem)
    if backend not in ("clarabel", "cvxpy"):
        raise ProblemError(f"unknown backend {backend!r}; choose from clarabel, cvxpy")
    info = {"basis": b.family, "backend": backend, "order": b.size, "formulation": formulation,
            "hard": list(hard),
            "q0": q0, "gamma_lower_bound": lb, "notes": list(lb["notes"]), "iterations": []}
    if b.dt:
        info["notes"].append("discrete Q certified on a dense grid of the unit circle against "
                             "the continuous weights at s = j omega, refined at each peak")
    probe = _terms(problem, b.evaluate(omega), omega, formulation, hard)
    reason = _infeasibility_reason(problem, probe, lb, omega)
    if reason:
        info["error"] = reason
        return Design(problem.name, "socp", INFEASIBLE, None, None, None, lb["value"],
                      solve_time_s=time.perf_counter() - t0, info=info)
    soft = [t.name for t in probe if not t.hard]
    hard_names = [t.name for t in probe if t.hard]
    eqs = [(b.dc_row(), 1.0)] if q0 else []
    res = None
    Q = None
    certs = None
    for it in range(max_iter):
        phi = b.evaluate(omega)
        terms = _terms(problem, phi, omega, formulation, hard)
        res = solve_socp(terms, b.size, equalities=eqs, phi_for_scaling=phi,
                         solver_options=solver_options, backend=backend)
        step = {"grid_points": int(omega.size), "status": res.status,
                "solver_status": res.solver_status, "grid_gamma": res.gamma,
                "socp_time_s": res.solve_time_s, **res.info}
        info["iterations"].append(step)
        if res.status not in SOLUTION_PRESENT:
            break
        Q = b.realize(res.theta)
        certs = certify(problem, Q)
        if not all(c.stable for c in certs.values()):
            step["certified"] = None
            break
        v = max(certs[k].norm for k in soft) if soft else None
        step["certified"] = v
        excess = [k for k in soft if certs[k].norm > res.gamma * (1 + tol)]
        excess += [k for k in hard_names if certs[k].norm > 1 + tol]
        if not excess:
            break
        omega = refine(omega, [certs[k].peak_omega_rad_s for k in excess
                               if certs[k].peak_omega_rad_s])
        if it >= 1:  # peaks keep moving between grid points: make the whole grid denser too
            omega = np.unique(np.concatenate([omega, log_grid(lo, hi, n_grid * 2 ** it)]))
        if b.dt:
            omega = omega[omega <= np.pi / b.dt]
    elapsed = time.perf_counter() - t0
    info["grid_points"] = int(omega.size)
    info["n_iterations"] = len(info["iterations"])
    if res is None or res.status not in SOLUTION_PRESENT or Q is None or certs is None:
        info["error"] = (f"SOCP {res.solver_status}" if res else "no solve") + (
            " (the specification is infeasible on the grid)" if res and res.status == INFEASIBLE
            else "")
        return Design(problem.name, "socp", res.status if res else "solver_error", None,
                      None, None, lb["value"], solve_time_s=elapsed, info=info)
    if not all(c.stable for c in certs.values()):
        info["error"] = "the realised Q is unstable"
        return Design(problem.name, "socp", "unstable", None, res.gamma, None, lb["value"],
                      solve_time_s=elapsed, info=info)
    all_certs = certs
    v = max(all_certs[k].norm for k in soft) if soft else all_certs["eq35"].norm
    info["certificates"] = {k: c.to_dict() for k, c in all_certs.items()}
    info["grid_gap"] = v / res.gamma - 1.0 if res.gamma else None
    info["within_tolerance"] = bool(res.gamma and v <= res.gamma * (1 + tol)
                                    and all(all_certs[k].norm <= 1 + tol for k in hard_names))
    if not info["within_tolerance"]:
        info["notes"].append(f"certified value exceeds the grid value by more than {tol:g} "
                             f"after {max_iter} refinements")
    status = res.status if info["within_tolerance"] else "optimal_inaccurate"
    elapsed = time.perf_counter() - t0
    return Design(
        problem=problem.name, method="socp", status=status, Q=Q, gamma=res.gamma,
        verified_gamma=v, gamma_lower_bound=lb["value"],
        constraints={k: c.norm for k, c in all_certs.items()}, stable=is_stable(Q),
        relative_degree=relative_degree(Q), solve_time_s=elapsed, info=info,
    )


