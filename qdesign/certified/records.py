"""qdesign's JSON: numbers made JSON-safe, and a design's record there and back.

:func:`design_record` is the public JSON contract of a :class:`qdesign.Design` (what
``qdesign design --json`` writes); :func:`design_fields` reads one back, every field checked
(a file a user gives is refused with one line naming what is wrong), Q rebuilt from ``q_ss``
at full precision.
"""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np

from ..core.errors import ProblemError
from ..core.heavy import ct
from ..core.lti import ss_from_dict, ss_response, ss_to_dict, zpk_data
from .status import SOLUTION_PRESENT, STATUSES

__all__ = ["clean", "design_record", "design_fields", "problem_hash", "JSON_ALIASES"]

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
        # read back, problem_data must hash to this: a problem edited after the design (its
        # dt, the DOB's delay, a weight) is refused, not judged as if it were the design's
        "problem_sha256": problem_hash(d.problem_data),
    })


def problem_hash(data: dict) -> str:
    """SHA-256 of a problem's validated data, as canonical JSON (sorted keys, exact floats)."""
    text = json.dumps(clean(data), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _check_integrity(d: dict, Q, source: str) -> None:
    """A design record whose parts disagree is refused: it was edited, not designed.

    The problem data against their hash, Q's factors (``q``) against its state space
    (``q_ss``) at test points, an admissible status against Q's stability, and Q's sample
    time against the loop the problem states.
    """
    want = d.get("problem_sha256")
    if want is not None and want != problem_hash(d["problem_data"]):
        raise ProblemError(f"{source}: problem_data does not match its problem_sha256 (the "
                           "problem was edited after the design): design it again")
    q, dt = d["q"], d["q"].get("dt")
    try:
        z = np.array([complex(*r) for r in q["zeros"]], complex)
        p = np.array([complex(*r) for r in q["poles"]], complex)
        k = float(q["gain"])
    except (KeyError, TypeError, ValueError):
        raise ProblemError(f"{source}: q must hold zeros, poles (pairs of numbers) and "
                           "gain") from None
    if p.size != Q.nstates:
        raise ProblemError(f"{source}: q has {p.size} poles, q_ss {Q.nstates} states: the "
                           "two descriptions of Q disagree (the file was edited)")
    if p.size:
        if dt is None:
            scale = max(float(np.max(np.abs(p))), 1e-3)
            x = 1j * scale * np.logspace(-3, 3, 9)
        else:
            x = np.exp(1j * np.linspace(0.05, 3.1, 9))
        with np.errstate(all="ignore"):  # in logs: 48 factors overflow as a product
            zpk = k * np.exp(np.sum(np.log(x[:, None] - z[None, :]), axis=1)
                             - np.sum(np.log(x[:, None] - p[None, :]), axis=1))
        ss = ss_response(Q, x)[0, 0]
        ref = float(np.max(np.abs(ss)))
        if not np.all(np.isfinite(zpk)) or np.max(np.abs(zpk - ss)) > 1e-4 * max(ref, 1e-300):
            raise ProblemError(f"{source}: q (factors) and q_ss (state space) describe "
                               "different filters (the file was edited): design it again")
    if d["status"] in SOLUTION_PRESENT:
        radius = float(np.max(np.abs(np.linalg.eigvals(Q.A)))) if Q.nstates else 0.0
        real = float(np.max(np.real(np.linalg.eigvals(Q.A)))) if Q.nstates else -1.0
        if (dt is not None and radius >= 1.0) or (dt is None and real >= 0.0):
            raise ProblemError(f"{source}: status {d['status']} but its Q is unstable: a "
                               "design JSON that was edited is not a design")
    loop = d["problem_data"].get("loop") if isinstance(d["problem_data"], dict) else None
    loop_dt = loop.get("dt_s") if isinstance(loop, dict) else None
    if dt is not None and isinstance(loop_dt, (int, float)) and \
            abs(dt - loop_dt) > 1e-9 * loop_dt:
        raise ProblemError(f"{source}: Q was designed in z at dt = {dt:g} s, but its "
                           f"problem's loop runs at {loop_dt:g} s")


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
    _check_integrity(d, Q, source)
    constraints = {k: v for k, v in d["constraints"].items() if k not in JSON_ALIASES}
    return dict(problem=d.get("problem", "problem"), method=d["method"], status=d["status"],
                Q=Q, gamma=d.get("gamma"), verified_gamma=d.get("verified_gamma"),
                gamma_lower_bound=d.get("gamma_lower_bound"), constraints=constraints,
                stable=bool(d.get("stable")), relative_degree=d.get("relative_degree"),
                solve_time_s=float(d.get("solve_time_s") or 0.0), info=d.get("info") or {},
                certified=bool(d.get("certified")), problem_data=d["problem_data"])

