"""qdesign's JSON: numbers made JSON-safe, and a design's record there and back.

:func:`design_record` is the public JSON contract of a :class:`qdesign.Design` (what
``qdesign design --json`` writes); :func:`design_fields` reads one back, every field checked
(a file a user gives is refused with one line naming what is wrong), Q rebuilt from ``q_ss``
at full precision.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import ProblemError
from .heavy import ct
from .lti import ss_from_dict, ss_to_dict, zpk_data
from .status import SOLUTION_PRESENT, STATUSES

__all__ = ["clean", "design_record", "design_fields", "JSON_ALIASES"]

# the JSON keys renamed in 0.2, written beside the new ones for one release
JSON_ALIASES = {"eq30": "eq31", "eq18": "rs:W_T"}


def clean(x):
    """JSON-safe copy: numpy scalars to float, NaN/inf to None, tuples to lists."""
    if isinstance(x, dict):
        return {str(k): clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return clean(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, complex):
        return [x.real, x.imag]
    return x


def _roots(r) -> list:
    return [[float(np.real(z)), float(np.imag(z))] for z in np.atleast_1d(r)]


def _roots(r) -> list:
    return [[float(np.real(z)), float(np.imag(z))] for z in np.atleast_1d(r)]


def design_record(d) -> dict:
    """The public JSON contract of a design as a dict (no NaN: missing values are None).

    ``constraints`` carries every cost under its key, and for one release also under the
    former keys of :data:`JSON_ALIASES` (``eq30`` for ``eq31``, ``eq18`` for ``rs:W_T``);
    ``constraint_methods`` says how each was obtained.
    """
    q = q_ss = None
    if d.Q is not None:
        z, p, k = zpk_data(d.Q)
        dt = None if not ct.isdtime(d.Q, strict=True) else float(d.Q.dt)
        q = {"zeros": _roots(z), "poles": _roots(p), "gain": float(k), "dt": dt}
        q_ss = ss_to_dict(d.Q)
    constraints = dict(d.constraints)
    for old, new in JSON_ALIASES.items():
        if new in constraints:
            constraints[old] = constraints[new]
    return clean({
        "problem": d.problem,
        "method": d.method,
        "status": d.status,
        # computed from the numbers below each time (read back, it is recomputed, not trusted)
        "spec": getattr(d, "spec", None),
        "certified": d.certified,
        "gamma": d.gamma,
        "verified_gamma": d.verified_gamma,
        "gamma_lower_bound": d.gamma_lower_bound,
        "gap": d.gap,
        "q": q,
        "q_ss": q_ss,
        "constraints": constraints,
        "constraint_methods": {k: d.cost_method(k) for k in d.constraints},
        "key_aliases": {old: new for old, new in JSON_ALIASES.items() if new in d.constraints},
        "stable": d.stable,
        "relative_degree": d.relative_degree,
        "order": d.order,
        "solve_time_s": d.solve_time_s,
        "info": d.info,
        "problem_data": d.problem_data,
    })


def design_fields(d: dict, source: str = "design", *, allow_empty: bool = False) -> dict:
    """The fields of a :class:`qdesign.Design` read from its record (see :func:`design_record`).

    ``allow_empty`` accepts a design without a Q (a failed route's record, as compare's
    workers send them); a file a user gives must hold one.

    Raises
    ------
    ProblemError
        If ``d`` is not a design record, naming the first thing wrong.
    """
    need = ("method", "status", "q_ss", "q", "problem_data", "constraints")
    if not isinstance(d, dict) or any(k not in d for k in need):
        raise ProblemError(f"{source} is not a qdesign design JSON (it needs "
                           f"{', '.join(need)})")
    if d["status"] not in STATUSES:
        raise ProblemError(f"{source}: status {str(d['status'])[:40]!r} is not a qdesign "
                           "status")
    if d["q_ss"] is None and allow_empty and d["status"] not in SOLUTION_PRESENT:
        return dict(problem=d.get("problem", "problem"), method=d["method"],
                    status=d["status"], Q=None, gamma=None, verified_gamma=None,
                    gamma_lower_bound=d.get("gamma_lower_bound"), constraints={},
                    stable=False, relative_degree=None,
                    solve_time_s=float(d.get("solve_time_s") or 0.0),
                    info=d.get("info") or {}, certified=False,
                    problem_data=d["problem_data"])
    if d["q_ss"] is None:
        raise ProblemError(f"{source} holds no Q (status {d['status']})")
    if not isinstance(d["q_ss"], dict) or not isinstance(d["q"], dict):
        raise ProblemError(f"{source}: q and q_ss must be tables")
    dt = d["q"].get("dt")
    if dt is not None and (isinstance(dt, bool) or not isinstance(dt, (int, float))
                           or not math.isfinite(dt) or not 0 < dt <= 10):
        raise ProblemError(f"{source}: q.dt must be a sample time in (0, 10] s")
    try:
        Q = ss_from_dict(d["q_ss"], dt)
    except (KeyError, TypeError, ValueError, RecursionError) as exc:
        raise ProblemError(f"{source}: q_ss is not a state-space system "
                           f"({' '.join(str(exc).split())[:120]})") from None
    if Q.ninputs != 1 or Q.noutputs != 1:
        raise ProblemError(f"{source}: q_ss must be SISO, it has {Q.ninputs} inputs and "
                           f"{Q.noutputs} outputs")
    if not all(np.all(np.isfinite(M)) and np.all(np.abs(M) < 1e150)
               for M in (Q.A, Q.B, Q.C, Q.D)):
        raise ProblemError(f"{source}: q_ss holds a coefficient that is not a finite "
                           "number of sane size")
    if not isinstance(d["constraints"], dict) or not all(
            v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)
                          and math.isfinite(v) and v >= 0)
            for v in d["constraints"].values()):
        raise ProblemError(f"{source}: constraints must map cost keys to finite numbers "
                           ">= 0")
    if not isinstance(d["problem_data"], dict):
        raise ProblemError(f"{source}: problem_data must be a table")
    if d.get("info") is not None and not isinstance(d["info"], dict):
        raise ProblemError(f"{source}: info must be a table")
    constraints = {k: v for k, v in d["constraints"].items() if k not in JSON_ALIASES}
    return dict(problem=d.get("problem", "problem"), method=d["method"], status=d["status"],
                Q=Q, gamma=d.get("gamma"), verified_gamma=d.get("verified_gamma"),
                gamma_lower_bound=d.get("gamma_lower_bound"), constraints=constraints,
                stable=bool(d.get("stable")), relative_degree=d.get("relative_degree"),
                solve_time_s=float(d.get("solve_time_s") or 0.0), info=d.get("info") or {},
                certified=bool(d.get("certified")), problem_data=d["problem_data"])

