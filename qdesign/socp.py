"""The convex route: Q as a basis expansion, the weighted constraints as an SOCP on a grid.

Q itself is the free, stable parameter of the DOB, and every cost of the paper is affine in
Q at each frequency, so eq. (35) and its relatives are second-order cones there; no pseudo
open loop (eq. 26) is needed. The grid solution is certified off the grid (exact norms of
the realised Q) and the grid is refined at the peaks until grid and certificate agree.
"""

from __future__ import annotations

import time

import numpy as np

from .basis import fir_basis, kautz_basis, laguerre_basis, poles_basis
from .convex import Term, solve_socp
from .errors import ProblemError
from .grid import band_rad_s, log_grid, refine
from .lti import freqresp, is_stable, relative_degree
from .result import INFEASIBLE, SOLUTION_PRESENT, Design
from .verify import certify, gamma_lower_bound

__all__ = ["design_socp", "make_basis", "FORMULATIONS", "BASES", "DEFAULT_ORDER",
           "DEFAULT_GRID_POINTS"]

BASES = ("poles", "laguerre", "kautz", "fir")
# eq35: the stacked cost (default); separate: eqs. (29) and (34) each <= gamma or hard <= 1;
# closed_loop: eqs. (27) and (30)-(31) directly, with L fixed (S_clo, T_clo affine in Q).
FORMULATIONS = ("eq35", "separate", "closed_loop")
DEFAULT_ORDER = {"poles": 24, "laguerre": 32, "kautz": 32, "fir": 64}
DEFAULT_GRID_POINTS = 400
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
        Sample time (s) for a discrete design (``fir`` always is; ``laguerre`` may be).
    pole : float, optional
        Laguerre / Kautz pole modulus in rad/s (default: the geometric mean of the corners).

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
    r = max(problem.relative_degree, -relative_degree(problem.W_MD), 1)
    lo, hi = _corners(problem)
    if family == "fir":
        if dt is None:
            raise ProblemError("the fir basis is discrete: give --dt SECONDS")
        return fir_basis(n, dt)
    if dt is not None and family != "laguerre":
        raise ProblemError(f"the {family} basis is continuous; discrete designs use fir or "
                           "laguerre")
    a = pole if pole is not None else float(np.sqrt(lo * hi))
    if family == "poles":
        return poles_basis(lo / 10**POLE_DECADES_LO, hi * 10**POLE_DECADES_HI, n, r)
    if family == "laguerre":
        if dt is not None:
            return laguerre_basis(float(np.exp(-a * dt)), n, 1, dt)
        return laguerre_basis(a, n, r)
    return kautz_basis(a, 0.5, n, r)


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
    elif formulation == "closed_loop":
        L = problem.L
        if L is None or "W_P" not in problem.weights or "W_M" not in problem.weights:
            raise ProblemError("the closed_loop formulation needs a controller (or [loop]) and "
                               "the weights W_P and W_M")
        lw = freqresp(L, omega)
        s_cl = 1.0 / (1.0 + lw)
        wp = freqresp(problem.weights["W_P"], omega) * s_cl
        wm = freqresp(problem.weights["W_M"], omega) * s_cl
        # eq. (27): W_P (1 - Q)/(1 + L); eq. (31): W_M (L + Q)/(1 + L), affine in Q
        terms = [Term("eq27", [wp], [-wp[:, None] * phi], hard="eq27" in hard),
                 Term("eq30", [wm * lw], [wm[:, None] * phi], hard="eq30" in hard)]
    else:
        raise ProblemError(f"unknown formulation {formulation!r}; choose from "
                           f"{', '.join(FORMULATIONS)}")
    if "W_T" in problem.weights:
        wt = freqresp(problem.weights["W_T"], omega)
        terms.append(Term("eq18", [zero], [wt[:, None] * phi], hard=True))
    return terms


def _infeasibility_reason(problem, terms, lb) -> str | None:
    """Name a hard constraint that no strictly proper Q can meet, from the asymptotes."""
    for t in terms:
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
        (eqs. (29) and (34)) or ``closed_loop`` (eqs. (27) and (30) with L fixed).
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
    ``Q^-1``, which is not it. It is imposed whenever the problem has ``W_T``.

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
    probe = _terms(problem, b.evaluate(omega[:2]), omega[:2], formulation, hard)
    reason = _infeasibility_reason(problem, probe, lb)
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


