"""The loop that runs: a design's DOB in the problem's own sampled loop, checked at design time.

Every route ends here (:func:`checked`): the filters the design ships
(:meth:`qdesign.Design.discretize`: a Q designed in z unchanged, a continuous Q sampled) are
closed with the problem's controller, sample time and delays
(:func:`qdesign.sim.sampled.build_loop`), and the closed loop's spectral radius is recorded
in ``info["sampled_loop"]``, for the nominal plant and for every ``[[plants]]`` entry. A
radius at or above 1 on any of them makes the design :data:`qdesign.certified.result.LOOP_UNSTABLE`,
with the plant and the radius in its reason: a Q that would destabilise the user's loop is
found here, not by a diverging simulation.
"""

from __future__ import annotations

import dataclasses
import functools
import math

from ..certified.status import (
    INACCURATE,
    LOOP_UNSTABLE,
    OPTIMAL,
    SOLUTION_PRESENT,
    UNCERTIFIED,
    VIOLATED,
)
from ..certified.verify import certify
from ..core.errors import ProblemError
from ..core.threads import blas_threads
from ..problem import as_problem
from ..sim.controllers import make_controller
from ..sim.sampled import build_loop
from .diskspec import DEFAULT_DISK_MIN, judge_disk
from .timespec import Q_POLES, judge

__all__ = ["sampled_loop_check", "checked", "loop_failure", "checks_loop", "implemented_costs",
           "IMPLEMENTED_MAX_ORDER"]

# a continuous Q's certified cost as it runs sampled is computed at design time up to this
# order: the rigorous discrete bound needs H-inf norms of systems of 2x and 3x Q's order (18 s
# for an order-256 Q, 0.2 s for order 48)
IMPLEMENTED_MAX_ORDER = 64
# statuses that carry a Q, which the loop check may turn into loop_unstable
HAS_Q = {OPTIMAL, INACCURATE, UNCERTIFIED, VIOLATED}


def sampled_loop_check(problem, design) -> dict:
    """The spectral radius of the problem's sampled loop with and without the design's DOB.

    Returns
    -------
    dict
        ``checked`` (bool), ``reason`` when not checked; else ``dt_s``, ``delay_samples``,
        ``dob_delay_samples``, ``dob_filters`` (how the filters were made),
        ``dob_filter_poles`` (:meth:`qdesign.core.discrete.DiscreteDOB.poles_report`),
        ``spectral_radius`` (with the DOB), ``spectral_radius_without_dob``, ``stable`` and
        ``plants`` (the radius on each ``[[plants]]`` entry, the DOB on P_n) and
        ``plants_without_dob`` (the same loops without the DOB).
    """
    if problem.controller is None:
        return {"checked": False, "reason": "the problem has no [controller]: there is no "
                                            "sampled loop to close"}
    T = design.dt or problem.dt_s
    try:
        dob = design.discretize(T, problem=problem)
        with_dob = make_controller("C+dobc", problem, T, Q=dob)
    except ProblemError as exc:
        return {"checked": False, "reason": f"the DOB cannot run at dt = {T:g} s: "
                                            f"{' '.join(str(exc).split())}", "stable": False}
    without = make_controller("C", problem, T)
    rho = build_loop(problem, with_dob, dt=T).spectral_radius()
    rho0 = build_loop(problem, without, dt=T).spectral_radius()
    plants, plants0 = {}, {}
    for name, Pi, _ in problem.plants:
        plants[name] = build_loop(problem, with_dob, plant=Pi, plant_name=name,
                                  dt=T).spectral_radius()
        plants0[name] = build_loop(problem, without, plant=Pi, plant_name=name,
                                   dt=T).spectral_radius()
    return {"checked": True, "dt_s": T, "dt_is_default": problem.dt_is_default and
            design.dt is None, "delay_samples": problem.loop.delay_samples,
            "dob_delay_samples": dob.info.get("dob_delay_samples", 0),
            "dob_filters": dob.method, "dob_filter_poles": dob.poles_report(),
            "spectral_radius": rho,
            "spectral_radius_without_dob": rho0, "stable": bool(rho < 1.0),
            "plants": plants, "plants_without_dob": plants0, "model": "the linear plant P_n" + (
                " (the [pod] model's nonlinear loop is judged by simulate and compare)"
                if problem.pod is not None else "")}


def implemented_costs(problem, design, dt: float) -> dict:
    """How a continuous Q reaches a sampled loop, and the certified costs of what runs there.

    The Q-path filter ``Q_d`` of :meth:`qdesign.Design.discretize` is certified by the
    rigorous discrete bound against the continuous weights up to Nyquist, beside the
    design's own (continuous) values.
    """
    dob = design.discretize(dt, problem=problem)
    certs = certify(problem, dob.Q_d, options=problem.options.certify,
                    measurement_filter=dob.Q_Pn_inv)
    costs = {k: c.norm for k, c in certs.items()}
    change = {k: (v / design.constraints[k] - 1.0)
              if v is not None and design.constraints.get(k) else None
              for k, v in costs.items()}
    out = {"dt_s": dt, "how": dob.method, "costs": costs, "change": change,
           "methods": {k: c.method for k, c in certs.items()},
           "certified": all(c.certified and c.norm is not None for c in certs.values())}
    unbounded = [k for k, c in certs.items() if c.norm is None]
    if unbounded:  # e.g. a [[plants]] condition whose Delta_d Q_d keeps a pole on the circle
        out["unbounded"] = {k: " ".join((certs[k].note or "not stable").split())
                            for k in unbounded}
    return out


def loop_failure(problem, rec) -> str | None:
    """Why the sampled loop of ``rec`` (:func:`sampled_loop_check`) is unstable, or None.

    The nominal loop and every ``[[plants]]`` entry count: a DOB that destabilises the loop
    on one plant the user gave is not robust, whatever the nominal radius.
    """
    if not rec.get("checked"):
        return rec["reason"] if rec.get("stable") is False else None
    where = (f"({problem.controller_name}, dt = {rec['dt_s']:g} s, {rec['delay_samples']} "
             "samples of delay)")
    if not rec["stable"]:
        return (f"the DOB destabilises the problem's sampled loop {where}: closed-loop "
                f"spectral radius {rec['spectral_radius']:.6g} >= 1 (without the DOB "
                f"{rec['spectral_radius_without_dob']:.6g})")
    bad = {k: v for k, v in rec.get("plants", {}).items() if not v < 1.0}
    if bad:
        without = rec.get("plants_without_dob", {})
        names = ", ".join(f"{k} (radius {v:.6g}" + (
            f", {without[k]:.6g} without the DOB)" if k in without else ")")
            for k, v in bad.items())
        return (f"the DOB destabilises the sampled loop {where} on "
                f"{len(bad)} of {len(rec['plants'])} [[plants]] entries: {names}")
    return None


def _may_meet(design) -> bool:
    """Every value at most 1: the spec verdict may say met, so the default disk floor counts."""
    values = [design.verified_gamma, *design.constraints.values()]
    return all(v is None or v <= 1.0 for v in values)


def checked(problem, design):
    """``design`` with ``info["sampled_loop"]``; ``loop_unstable`` when its loop is unstable.

    A continuous Q on a problem that states its sample time also gets
    ``info["implemented"]`` (:func:`implemented_costs`) and a note saying what it costs there.
    """
    if design.Q is None:
        return design
    rec = sampled_loop_check(problem, design)
    info = {**design.info, "sampled_loop": rec}
    if design.dt is None and problem.loop_dt_s is not None:
        if design.order > IMPLEMENTED_MAX_ORDER:
            imp = {"dt_s": problem.loop_dt_s, "error": (
                f"not computed at design time for a Q of order {design.order} (the bound "
                f"costs seconds above order {IMPLEMENTED_MAX_ORDER}): qdesign export "
                "certifies the sampled Q")}
        else:
            try:
                imp = implemented_costs(problem, design, problem.loop_dt_s)
            except ProblemError as exc:
                imp = {"dt_s": problem.loop_dt_s, "error": " ".join(str(exc).split())}
        info["implemented"] = imp
        if "costs" in imp and "eq35" in imp["costs"] and imp["change"].get("eq35") is not None:
            info["notes"] = [*info.get("notes", []), (
                f"a continuous Q: it runs sampled at dt = {imp['dt_s']:g} s ({imp['how']}), "
                f"where eq35 is {imp['costs']['eq35']:.6g} (certified bound, "
                f"{imp['change']['eq35']:+.2%}); the socp route designs Q_d in z for this loop")]
        for k, why in imp.get("unbounded", {}).items():
            info["notes"] = [*info.get("notes", []), (
                f"a continuous Q: sampled at dt = {imp['dt_s']:g} s, {k} has no finite bound in "
                f"the loop that runs ({why}); the socp route designs Q_d in z for this loop")]
    status = design.status
    constraints = dict(design.constraints)
    if rec.get("checked") and rec.get("stable") and (problem.specs is None or
                                                      problem.specs.margin is None) and \
            _may_meet(design):
        # no disk margin stated: judged on the default floor, for the verdict (not a status)
        try:
            info["disk_margin"] = judge_disk(problem, design, DEFAULT_DISK_MIN)
        except ProblemError as exc:
            info["disk_margin"] = {"error": " ".join(str(exc).split())}
    verified, certified = design.verified_gamma, design.certified
    if problem.specs is not None:
        status = _time_specs(problem, design, info, constraints, status)
        minimised = _minimised_spec(design)
        if minimised:  # the design's objective: its certified value on P_n, as shipped
            tds = info.get("time_specs") or {}
            verified = _objective_value(problem, minimised, tds)
            certified = certified and minimised in tds and \
                bool(tds[minimised]["nominal"]["certified"])
            if verified is None and status in SOLUTION_PRESENT:
                status = UNCERTIFIED
                info["status_reason"] = (f"the objective {minimised} could not be judged on "
                                         "the shipped filters: "
                                         + info.get("time_specs_error", "no record"))
    reason = loop_failure(problem, rec)
    if reason is not None and status in HAS_Q:
        # the loop that runs decides first: an unstable loop outranks an uncertified cost or a
        # violated condition (the certificate's own reason is kept beside it)
        if status not in SOLUTION_PRESENT and info.get("status_reason"):
            info["status_before_loop_check"] = {"status": status,
                                                "reason": info["status_reason"]}
        status = LOOP_UNSTABLE
        info["status_reason"] = reason
    return dataclasses.replace(design, status=status, info=info, constraints=constraints,
                               verified_gamma=verified, certified=certified)


def _objective_value(problem, key: str, tds: dict) -> float | None:
    """The certified value of a ``[specs]`` objective on ``P_n``, as shipped.

    The spec's ratio to its bound; for ``td:q_poles`` the slowest time constant of Q's poles
    over ``time_constant_max_s`` (what its search minimises; a damping asked is held).
    """
    if key not in tds:
        return None
    rec = tds[key]["nominal"]
    if key == Q_POLES:
        tc = rec.get("time_constant_s")
        return None if tc is None else tc / problem.specs.q_poles.time_constant_max_s
    return rec["ratio"]


def _minimised_spec(design) -> str | None:
    """The ``[specs]`` key a design minimised (its ``info["objective"]``), or None."""
    objective = design.info.get("objective") or []
    return objective[0] if len(objective) == 1 and objective[0].startswith("td:") else None


def _time_specs(problem, design, info, constraints, status) -> str:
    """Judge ``[specs]`` on the shipped filters (:func:`qdesign.loop.timespec.judge`); the status.

    Each spec's ratio to its bound joins ``constraints`` and ``info["certificates"]``
    (method ``time_domain``); above 1 on ``P_n`` or on any ``[[plants]]`` entry makes a
    certified design :data:`VIOLATED`, with the loop and the value in the reason. The spec a
    design minimised (``[specs] objective``) is its objective, not a constraint: above 1 it
    is the best this basis does, and the verdict says the spec is not met.
    """
    try:
        tds = judge(problem, design)
    except ProblemError as exc:
        info["time_specs_error"] = " ".join(str(exc).split())
        return status
    info["time_specs"] = tds
    certs = dict(info.get("certificates") or {})
    above = []
    minimised = _minimised_spec(design)
    for k, r in tds.items():
        if not math.isfinite(r["ratio"]):
            continue
        constraints[k] = r["ratio"]
        certs[k] = {"stable": True, "norm": r["ratio"], "peak_omega_rad_s": None,
                    "grid_norm": None, "gap": None,
                    "method": r.get("method", "time_domain") if r["certified"] else "grid",
                    "max_pole_real": None, "note": r["spec"], "certified": r["certified"]}
        if r["ratio"] > 1.0 and k != minimised:  # an objective above 1: the verdict's
            above.append(f"{k} = {r['ratio']:.6g} > 1 on {r['worst']} ({r['spec']})")
    info["certificates"] = certs
    if above and status in SOLUTION_PRESENT:
        info["status_reason"] = "; ".join(above)
        return VIOLATED
    loose = [f"{k}: {r['nominal'].get('reason') or 'not certified'}" for k, r in tds.items()
             if not r["certified"] and math.isfinite(r["ratio"])]
    if loose and status in SOLUTION_PRESENT:
        info["status_reason"] = "a [specs] value is not certified: " + "; ".join(loose)
        return UNCERTIFIED
    if above and info.get("status_reason") and status == VIOLATED:
        info["status_reason"] += "; " + "; ".join(above)
    return status


def checks_loop(route):
    """Decorator of a route's entry: the problem resolved, the Design checked in the loop.

    A problem name or path is loaded at the door (:func:`qdesign.problem.as_problem`).
    """
    @functools.wraps(route)
    def wrapper(problem, *args, **kwargs):
        problem = as_problem(problem)
        with blas_threads():  # the loop checks too, not only the route's solves
            return checked(problem, route(problem, *args, **kwargs))

    return wrapper
