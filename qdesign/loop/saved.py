"""A saved design judged again: its Q re-certified and re-checked on a problem, exactly as saved.

``qdesign simulate P --design D.json`` and ``qdesign compare P --design NAME=D.json`` run the Q
a user exported (continuous, or designed in z with its structure), not a fresh design: the
costs are certified again on ``P`` (which may differ from the problem it was designed for; the
result says so), its status earned again from those numbers, and the sampled loop checked.
"""

from __future__ import annotations

import dataclasses

from ..certified.result import Design
from ..certified.status import OPTIMAL, UNCERTIFIED, UNSTABLE, VIOLATED
from ..certified.verify import certify
from ..core.errors import ProblemError
from ..problem import as_problem
from ..problem.costs import costs_for
from .loopcheck import checked

__all__ = ["judge_saved", "load_saved"]


def load_saved(path) -> Design:
    """A design JSON (``qdesign design --json``) as a :class:`Design`, or a one-line error."""
    return Design.from_json(path)


def judge_saved(problem, design: Design, label: str | None = None) -> Design:
    """``design``'s Q judged on ``problem``: certified again, its status earned again.

    Raises
    ------
    ProblemError
        If the design holds no Q, or a Q designed in z at another sample time than the
        problem's.
    """
    problem = as_problem(problem)
    if design.Q is None:
        raise ProblemError(f"the saved design holds no Q (status {design.status})")
    if design.dt is not None and problem.loop_dt_s is not None and \
            abs(design.dt - problem.loop_dt_s) > 1e-12 * design.dt:
        raise ProblemError(f"the saved Q was designed in z at dt = {design.dt:g} s; this "
                           f"problem's loop runs at {problem.loop_dt_s:g} s")
    # a Q in z is judged with the measurement filter it ships (its [[plants]] conditions in
    # the sampled loop, qdesign.certified.verify._sampled_plant_certificate)
    Fy = design.discretize(problem=problem).Q_Pn_inv if design.dt is not None else None
    certs = certify(problem, design.Q, measurement_filter=Fy)
    costs = costs_for(problem)
    notes = [f"saved design ({design.method}, order {design.order}) judged again"]
    if design.problem_data and design.problem_data != problem.data:
        notes.append(f"designed for problem '{design.problem}', judged on '{problem.name}'")
    info = {**design.info, "certificates": {k: c.to_dict() for k, c in certs.items()},
            "notes": [*design.info.get("notes", []), *notes], "saved": True}
    if not all(c.stable for c in certs.values()):
        status = UNSTABLE
    elif any(costs[k].condition and c.norm is not None and c.norm > 1.0
             for k, c in certs.items()):
        status = VIOLATED
        info["status_reason"] = "the problem's condition fails: " + ", ".join(
            f"{k} = {c.norm:.6g} > 1" for k, c in certs.items()
            if costs[k].condition and c.norm is not None and c.norm > 1.0)
    elif not all(c.certified for c in certs.values()):
        status = UNCERTIFIED
        info["status_reason"] = "a reported cost is a grid value, not certified"
    else:
        status = OPTIMAL
        info.pop("status_reason", None)
    objective = design.info.get("objective") or ["eq35"]
    vals = [certs[k].norm for k in objective if k in certs and certs[k].norm is not None]
    d = dataclasses.replace(design, problem=problem.name, status=status,
                            method=label or design.method,
                            verified_gamma=max(vals) if vals else None,
                            constraints={k: c.norm for k, c in certs.items()},
                            certified=all(c.certified for c in certs.values()),
                            gamma_lower_bound=None, info=info, problem_data=problem.data)
    return checked(problem, d)
