"""The statuses of a design, and how a route earns one from its certificates.

A status is earned from the numbers: ``optimal`` only when the route converged, every
reported cost is certified (an exact norm or a rigorous upper bound), and every condition
the problem states (``rs:W_T``, each plant and measurement) holds. Every route and the
solver interfaces take their statuses from here (grouped as cvxpy's ``settings.py`` does).
"""

from __future__ import annotations

from ..problem.costs import costs_for

__all__ = ["OPTIMAL", "INACCURATE", "UNCERTIFIED", "VIOLATED", "INFEASIBLE", "UNSTABLE",
           "LOOP_UNSTABLE", "SOLVER_ERROR", "TIMEOUT", "SOLUTION_PRESENT", "STATUSES",
           "status_from_certificates"]

OPTIMAL = "optimal"
INACCURATE = "optimal_inaccurate"  # certified Q; the route itself did not fully converge
UNCERTIFIED = "uncertified"  # a Q, but a reported cost rests on a grid value only
VIOLATED = "constraint_violated"  # a Q that breaks a condition the problem states
INFEASIBLE = "infeasible"
UNSTABLE = "unstable"
LOOP_UNSTABLE = "loop_unstable"  # a certified Q whose DOB destabilises the problem's sampled loop
SOLVER_ERROR = "solver_error"
TIMEOUT = "timeout"
STATUSES = {OPTIMAL, INACCURATE, UNCERTIFIED, VIOLATED, INFEASIBLE, UNSTABLE, LOOP_UNSTABLE,
            SOLVER_ERROR, TIMEOUT}
SOLUTION_PRESENT = {OPTIMAL, INACCURATE}  # a certified Q that meets the problem's conditions

def status_from_certificates(problem, certs, converged, info, route: str = "hinf",
                             why_not: str | None = None) -> str:
    """The status a continuous route earns from its certificates and its own convergence.

    ``violated`` when a condition of the problem is above 1, ``uncertified`` when a cost is a
    grid value, ``optimal_inaccurate`` when the route did not converge, else ``optimal``; the
    reason goes into ``info["status_reason"]`` (``route`` names the route in it; ``why_not``
    says why the route did not converge).
    """
    costs = costs_for(problem)
    violated = [k for k, c in certs.items() if costs[k].condition and c.norm is not None
                and c.norm > 1.0]
    if violated:
        parts = [f"{k} = {certs[k].norm:.6g} > 1" for k in violated]
        data = [k for k in violated if costs[k].is_data]
        # the flag that picks the route: --method in design, --q-method in simulate
        hint = (f"; the {route} route cannot impose measured data: the socp route does "
                "(design --method socp, simulate --q-method socp)" if data
                else "; the socp route imposes it exactly (design --method socp, simulate "
                     "--q-method socp)")
        info["status_reason"] = "the problem's condition fails: " + ", ".join(parts) + hint
        return VIOLATED
    if not all(c.certified for c in certs.values()):
        info["status_reason"] = "a reported cost is a grid value, not certified: " + \
            ", ".join(k for k, c in certs.items() if not c.certified)
        return UNCERTIFIED
    if not converged:
        info["status_reason"] = why_not or (
            "the rho sweep stopped before hinfsyn's gamma converged (the recovered Q broke "
            "down at small rho): the design may be above the eq. (35) optimum")
        return INACCURATE
    return OPTIMAL
