"""Whether a design meets its problem's specification: the verdict beside the solver's status.

A status says how the route did (``optimal``: converged, every cost certified, every
condition held). It does not say whether the weights the problem states are met: an
``optimal`` design with gamma 28 meets nothing, and one whose robust-stability condition sits
at 0.999999 on a measured plant is robust with no margin left. The verdict reads the same
certified numbers and says which:

``met``
    Every weighted requirement is at most 1 (the objective, eqs. (29) and (34) when the
    objective is eq. (35), each condition ``rs:<name>``), and every condition that asks for
    no margin of its own (``margin = 1``) is below ``1 - NO_MARGIN_RTOL``.
``no_margin``
    Met, but a condition without a margin of its own is within ``NO_MARGIN_RTOL`` of 1: the
    certificate holds with nothing to spare (give the entry a ``margin``); or, on a problem
    that states no ``[specs.margin]``, the sampled loop's disk margin on some plant or
    measurement is below :data:`qdesign.loop.diskspec.DEFAULT_DISK_MIN` (``info["disk_margin"]``).
``not_met``
    A requirement is above 1 (which, by how much, and whether any Q could meet it: the
    certified lower bound), a condition is violated, or the sampled loop is unstable.
``not_certified``
    The numbers are grid values: nothing can be said for certain.
``no_q``
    The route returned no admissible filter at all (infeasible, a solver error, unstable).

The verdict is computed from the numbers it judges each time it is asked for (the design
text, the JSON, compare's table, CSV and report.md); nothing is typed.
"""

from __future__ import annotations

from ..core.errors import ProblemError
from ..problem.costs import costs_for
from ..problem.settings import SPEC_PREFIXES
from .status import INACCURATE, LOOP_UNSTABLE, OPTIMAL, UNCERTIFIED, VIOLATED

__all__ = ["MET", "NO_MARGIN", "NOT_MET", "NOT_CERTIFIED", "NO_Q", "VERDICTS", "NO_MARGIN_RTOL",
           "spec_verdict", "condition_margins"]

MET = "met"
NO_MARGIN = "no_margin"
NOT_MET = "not_met"
NOT_CERTIFIED = "not_certified"
NO_Q = "no_q"
VERDICTS = (MET, NO_MARGIN, NOT_MET, NOT_CERTIFIED, NO_Q)
# a condition certified within 1% of 1 holds with no margin to spare
NO_MARGIN_RTOL = 0.01

# the requirement each part of eq. (35) states, for the reason of a verdict
_PARTS = {"eq35": ("eq29", "eq34")}
_HINT = {
    "eq29": "W_PD asks for more rejection than Q can give (lower its gain or bandwidth)",
    "eq34": "W_MD asks for a smaller Q than the rejection needs (lower it or move its corner)",
}


def condition_margins(data: dict) -> dict[str, float]:
    """``{rs:<name>: margin}`` of a problem's ``[[plants]]`` and ``[[measurements]]``.

    From the problem's data; 1 where an entry gives none.
    """
    out = {}
    for kind in ("plants", "measurements"):
        tables = data.get(kind, []) if isinstance(data, dict) else []
        for i, t in enumerate(tables if isinstance(tables, list) else []):
            if isinstance(t, dict):
                name = t.get("name", f"plant{i + 1}")
                out[f"rs:{name}"] = float(t.get("margin", 1.0))
    return out


def _costs(d, problem):
    """The cost registry of the design's problem.

    ``{}`` when its data do not rebuild one: then the conditions are told by their ``rs:`` keys.
    """
    if problem is None:
        try:
            problem = d.problem_object()
        except ProblemError:
            return {}
    return costs_for(problem)


def _is_condition(k, costs) -> bool:
    return costs[k].condition if k in costs else k.startswith("rs:")


def _requirements(d, costs) -> list[str]:
    """The keys whose certified value must be at most 1 for the spec to be met."""
    objective = list(d.info.get("objective") or ["eq35"])
    keys = []
    for k in objective:
        keys.append(k)
        keys += [p for p in _PARTS.get(k, ()) if p in d.constraints]
    keys += [k for k in d.constraints if _is_condition(k, costs)]
    keys += [k for k in d.info.get("hard") or [] if k in d.constraints]
    keys += [k for k in d.constraints if k.startswith(SPEC_PREFIXES)]  # [specs]
    return list(dict.fromkeys(k for k in keys if d.constraints.get(k) is not None))


def spec_verdict(d, problem=None) -> dict:
    """``{"verdict", "reason", "worst"}``: whether design ``d`` meets its problem's spec.

    Parameters
    ----------
    d : qdesign.Design
        A design with its certified costs (``d.constraints``) and status.
    problem : qdesign.Problem, optional
        The problem it was made for (default: rebuilt from ``d.problem_data``).

    Returns
    -------
    dict
        ``verdict`` (one of :data:`VERDICTS`), ``reason`` (one line, from the numbers) and
        ``worst`` (``{key: value}`` of the requirements that decide it).
    """
    if d.Q is None or d.status not in (OPTIMAL, INACCURATE, UNCERTIFIED, VIOLATED,
                                       LOOP_UNSTABLE):
        why = d.info.get("status_reason") or d.info.get("error") or d.status
        return {"verdict": NO_Q, "reason": f"no admissible Q ({d.status}: {why})", "worst": {}}
    costs = _costs(d, problem)
    keys = _requirements(d, costs)
    values = {k: float(d.constraints[k]) for k in keys}
    above = {k: v for k, v in values.items() if v > 1.0}
    grid = [k for k in keys if d.cost_method(k) == "grid"]
    if d.status == LOOP_UNSTABLE:
        radius = (d.info.get("sampled_loop") or {}).get("spectral_radius")
        r = f" (spectral radius {radius:.6g})" if radius is not None else ""
        return {"verdict": NOT_MET, "reason": f"the sampled loop is unstable with this DOB{r}",
                "worst": above}
    if above:
        parts = [", ".join(f"{k} = {v:.4g} > 1 (+{100 * (v - 1):.3g}%)"
                           for k, v in sorted(above.items(), key=lambda kv: -kv[1]))]
        parts += [_HINT[k] for k in ("eq29", "eq34") if k in above]
        lb = d.gamma_lower_bound
        objective = list(d.info.get("objective") or ["eq35"])
        if lb is not None and lb > 1.0:
            parts.append(f"no Q can meet {'+'.join(objective)}: its certified lower bound is "
                         f"{lb:.4g} > 1 (the weights must give up a factor {lb:.4g})")
        elif lb is not None:
            parts.append(f"a better Q could: the certified lower bound is {lb:.4g} <= 1")
        tag = " (grid values, not certified)" if grid else ""
        return {"verdict": NOT_MET, "reason": "; ".join(parts) + tag, "worst": above}
    if grid or d.status == UNCERTIFIED:
        return {"verdict": NOT_CERTIFIED, "reason": "grid values, not certified: "
                + ", ".join(grid or keys), "worst": {}}
    margins = condition_margins(d.problem_data)
    tight = {k: v for k, v in values.items() if _is_condition(k, costs)
             and margins.get(k, 1.0) == 1.0 and v >= 1.0 - NO_MARGIN_RTOL}
    reasons = []
    if tight:
        names = ", ".join(f"{k} = {v:.6g}" for k, v in tight.items())
        reasons.append(f"met with no margin left: {names} within {100 * NO_MARGIN_RTOL:g}% "
                       "of 1 (robust with nothing to spare; give the entry a margin, e.g. "
                       "margin = 1.25)")
    dm = d.info.get("disk_margin") or {}
    if dm.get("ratio") is not None and dm["ratio"] > 1.0:
        tight = {**tight, "disk_margin": dm["alpha"]}
        reasons.append(f"{'' if reasons else 'met, but '}the sampled loop's disk margin is "
                       f"{dm['alpha']:.3g} on {dm['worst']} ({dm['method']}), below "
                       f"{dm['disk_min']:g}: robust with almost nothing to spare (impose one: "
                       "[specs.margin] disk_min)")
    if reasons:
        return {"verdict": NO_MARGIN, "reason": "; ".join(reasons), "worst": tight}
    worst = max(values, key=values.get) if values else None
    return {"verdict": MET, "reason": (f"every requirement at most 1 (the largest: {worst} = "
                                       f"{values[worst]:.4g})" if worst else
                                       "the problem states no requirement"),
            "worst": {worst: values[worst]} if worst else {}}
