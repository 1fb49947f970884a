"""The design result object and its statuses (grouped as cvxpy's ``settings.py`` does).

A status is earned from the numbers: ``optimal`` only when the route converged, every
reported cost is certified (an exact norm or a rigorous upper bound), and every condition
the problem states (``rs:W_T``, each plant and measurement) holds.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field

import numpy as np

from .costs import costs_for
from .discrete import discretize
from .errors import ProblemError
from .heavy import ct
from .io import read_text
from .lti import pair_roots, ss_from_dict, ss_to_dict, zpk_data
from .problem import problem_from_dict

__all__ = [
    "Design",
    "OPTIMAL",
    "INACCURATE",
    "UNCERTIFIED",
    "VIOLATED",
    "INFEASIBLE",
    "UNSTABLE",
    "LOOP_UNSTABLE",
    "SOLVER_ERROR",
    "TIMEOUT",
    "SOLUTION_PRESENT",
    "STATUSES",
    "clean",
    "format_q",
    "status_from_certificates",
]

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


def _signed(x: float) -> str:
    return f"+ {x:.6g}" if x >= 0 else f"- {-x:.6g}"


def _fmt_root(r: complex, var: str) -> str:
    if abs(r.imag) > 1e-12 * max(1.0, abs(r)):
        return f"({var}^2 {_signed(-2 * r.real)} {var} {_signed(abs(r) ** 2)})"
    if r.real == 0:
        return var
    return f"({var} {_signed(-r.real)})"


def _wrapped(text: str, *, indent: str, cont: str, width: int = 100) -> list[str]:
    """``text`` in lines of at most ``width``, broken only between factors."""
    tokens = re.split(r" (?=[(/])|(?<=/) ", text)  # at the spaces between factors
    lines, line = [], indent
    for tok in tokens:
        if len(line) + 1 + len(tok) > width and line.strip():
            lines.append(line)
            line = cont
        line = line + ("" if line in (indent, cont) else " ") + tok
    lines.append(line)
    return lines


def _factors(roots, var) -> str:
    """The factors of the roots, conjugate pairs as quadratics, repeats as powers."""
    texts = [_fmt_root(complex(g[0]), var) for g in
             sorted(pair_roots(roots), key=lambda g: abs(g[0]))]
    out, i = [], 0
    while i < len(texts):
        j = i
        while j + 1 < len(texts) and texts[j + 1] == texts[i]:
            j += 1
        out.append(texts[i] if j == i else f"{texts[i]}^{j - i + 1}")
        i = j + 1
    return " ".join(out)


# a Q of more states than this is summarised in the text, its factors left to the JSON
SHOW_FACTORS_UP_TO = 8


def _pole_summary(Q) -> str:
    """``poles from 12.3 to 4.5e3 rad/s`` (continuous equivalents for a discrete Q)."""
    p = np.linalg.eigvals(Q.A) if Q.nstates else np.zeros(0)
    if ct.isdtime(Q, strict=True):
        delays = int(np.sum(np.abs(p) < 1e-12))
        w = np.abs(np.log(p[np.abs(p) >= 1e-12].astype(complex))) / Q.dt
        extra = f" and {delays} at z = 0" if delays else ""
    else:
        w, extra = np.abs(p), ""
    if not w.size:
        return f"poles: {delays} at z = 0" if extra else "no poles"
    if w.max() <= w.min() * (1 + 1e-6):
        return (f"{w.size} poles at {w.min():.4g} rad/s ({w.min() / (2 * np.pi):.3g} Hz)"
                f"{extra}")
    return (f"{w.size} poles from {w.min():.4g} to {w.max():.4g} rad/s "
            f"({w.min() / (2 * np.pi):.3g} to {w.max() / (2 * np.pi):.3g} Hz){extra}")


def format_q(Q) -> str:
    """Q in factored form, ``k (s - z)... / ((s - p)...)`` (z for a discrete Q)."""
    z, p, k = zpk_data(Q)
    var = "z" if ct.isdtime(Q, strict=True) else "s"
    num = _factors(z, var)
    den = _factors(p, var)
    return f"{k:.6g}{' ' + num if num else ''} / ({den or '1'})"


@dataclass(frozen=True)
class Design:
    """A Q-filter design, with everything reported about it certified or labelled.

    Attributes
    ----------
    problem : str
        Name of the problem.
    method : str
        ``"hinf"``, ``"socp"`` or ``"nehari"``.
    status : str
        One of :data:`STATUSES`; :data:`SOLUTION_PRESENT` carry a certified, admissible Q.
    Q : control.StateSpace or None
        The Q filter (continuous, or discrete with ``Q.dt``).
    gamma : float or None
        The method's own objective (hinfsyn's gamma; the SOCP's grid value).
    verified_gamma : float or None
        The objective's cost of the returned Q: an exact H-infinity norm (continuous Q) or a
        rigorous upper bound (discrete Q) when ``certified``; otherwise a grid value.
    gamma_lower_bound : float or None
        A bound no admissible Q can beat, where one applies.
    constraints : dict[str, float]
        Value of each cost (``eq29``, ``eq34``, ``eq35``, ``rs:<name>``, ...).
    stable : bool
        Q is stable.
    relative_degree : int or None
        Relative degree of Q (at least that of ``P_n`` for every design returned).
    solve_time_s : float
        Wall time of the whole design call, certification included.
    info : dict
        Method details; ``info["certificates"]`` holds each cost's certificate and method
        (``exact``, ``bound``, ``data`` or ``grid``).
    certified : bool
        Every reported cost rests on a certificate (no grid value among them).
    problem_data : dict
        The problem file as validated, so that the JSON is self-contained.
    """

    problem: str
    method: str
    status: str
    Q: object
    gamma: float | None
    verified_gamma: float | None
    gamma_lower_bound: float | None
    constraints: dict = field(default_factory=dict)
    stable: bool = False
    relative_degree: int | None = None
    solve_time_s: float = 0.0
    info: dict = field(default_factory=dict)
    certified: bool = False
    problem_data: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def order(self) -> int:
        """Number of states of Q (0 when there is none)."""
        return 0 if self.Q is None else int(self.Q.nstates)

    @property
    def dt(self) -> float | None:
        """Sample time of a Q designed in z (None for a continuous Q)."""
        if self.Q is None or not self.Q.isdtime(strict=True):
            return None
        return float(self.Q.dt)

    @property
    def gap(self) -> float | None:
        """``verified_gamma / gamma_lower_bound - 1`` where a valid bound applies."""
        if self.verified_gamma is None or not self.gamma_lower_bound or not self.certified:
            return None
        return self.verified_gamma / self.gamma_lower_bound - 1.0

    def cost_method(self, key: str) -> str | None:
        """How the value of ``key`` was obtained: ``exact``, ``bound``, ``data`` or ``grid``."""
        c = self.info.get("certificates", {}).get(key)
        return None if c is None else c.get("method")

    def _gamma_line(self) -> str:
        lb = self.gamma_lower_bound
        bound = f"lower bound = {lb:.6g}" if lb is not None else "lower bound: none applies"
        gap = f" (gap {self.gap:.3g})" if self.gap is not None else ""
        own = f"method's gamma = {self.gamma:.6g}; " if self.gamma is not None else ""
        if self.certified:
            return f"  verified gamma (certified) = {self.verified_gamma:.6g}; {own}{bound}{gap}"
        return (f"  gamma (grid value, not certified) = {self.verified_gamma:.6g}; {own}"
                f"{bound}")

    def __str__(self) -> str:

        lines = [f"{self.method} design on '{self.problem}': {self.status}"]
        if self.info.get("status_reason"):
            lines.append(f"  reason: {self.info['status_reason']}")
        if self.Q is not None:
            dt = "continuous" if not ct.isdtime(self.Q, strict=True) else f"dt = {self.Q.dt:g} s"
            lines.append(f"  Q: order {self.order}, relative degree {self.relative_degree}, "
                         f"{'stable' if self.stable else 'UNSTABLE'}, {dt}, "
                         f"Q(0) = {float(np.real(ct.dcgain(self.Q))):.6g}")
            if self.order <= SHOW_FACTORS_UP_TO:
                lines += _wrapped(f"Q = {format_q(self.Q)}", indent="  ", cont="      ")
            else:  # thirty lines of factors say less than their range; the JSON has them
                lines.append(f"  {_pole_summary(self.Q)}; factors in the JSON (q.zeros, "
                             "q.poles, q.gain)")
        if self.verified_gamma is not None:
            lines.append(self._gamma_line())
        for k, v in self.constraints.items():
            method = self.cost_method(k)
            tag = "" if method in (None, "exact", "bound", "data") else " (grid value, not " \
                                                                        "certified)"
            lines.append(f"  {k} = {v:.6g}{tag}" if v is not None else f"  {k}: n/a")
        for note in self.info.get("notes", []):
            lines.append(f"  note: {note}")
        lines.append(f"  solve time {self.solve_time_s:.3f} s")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The public JSON contract as a dict (no NaN: missing values are None).

        ``constraints`` carries every cost under its key, and for one release also under
        the former keys of :data:`JSON_ALIASES` (``eq30`` for ``eq31``, ``eq18`` for
        ``rs:W_T``); ``constraint_methods`` says how each was obtained.
        """
        q = q_ss = None
        if self.Q is not None:
            z, p, k = zpk_data(self.Q)
            dt = None if not ct.isdtime(self.Q, strict=True) else float(self.Q.dt)
            q = {"zeros": _roots(z), "poles": _roots(p), "gain": float(k), "dt": dt}
            q_ss = ss_to_dict(self.Q)
        constraints = dict(self.constraints)
        for old, new in JSON_ALIASES.items():
            if new in constraints:
                constraints[old] = constraints[new]
        return clean({
            "problem": self.problem,
            "method": self.method,
            "status": self.status,
            "certified": self.certified,
            "gamma": self.gamma,
            "verified_gamma": self.verified_gamma,
            "gamma_lower_bound": self.gamma_lower_bound,
            "gap": self.gap,
            "q": q,
            "q_ss": q_ss,
            "constraints": constraints,
            "constraint_methods": {k: self.cost_method(k) for k in self.constraints},
            "key_aliases": {old: new for old, new in JSON_ALIASES.items() if new in
                            self.constraints},
            "stable": self.stable,
            "relative_degree": self.relative_degree,
            "order": self.order,
            "solve_time_s": self.solve_time_s,
            "info": self.info,
            "problem_data": self.problem_data,
        })

    def to_json(self, **kwargs) -> str:
        """JSON text of :meth:`to_dict` (full float precision, ``allow_nan=False``)."""
        return json.dumps(self.to_dict(), allow_nan=False, **kwargs)

    @classmethod
    def from_json(cls, path) -> Design:
        """A design read back from the JSON :meth:`to_json` wrote (``qdesign design --json``).

        The problem it was designed for travels inside the JSON (``problem_data``) and is
        validated again; Q is rebuilt from ``q_ss`` at full precision.

        Raises
        ------
        ProblemError
            If the file is not a qdesign design JSON or its problem does not validate.
        """
        text = read_text(path, "design JSON")
        try:
            d = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ProblemError(f"{path} is not JSON ({exc.msg} at line {exc.lineno})") from None
        except RecursionError:
            raise ProblemError(f"{path} is nested too deeply to be a design JSON") from None
        return cls.from_dict(d, source=str(path))

    @classmethod
    def from_dict(cls, d: dict, source: str = "design", *, allow_empty: bool = False) -> Design:
        """Inverse of :meth:`to_dict` (see :meth:`from_json`).

        ``allow_empty`` accepts a design without a Q (a failed route's record, as compare's
        workers send them); a file a user gives must hold one.
        """
        need = ("method", "status", "q_ss", "q", "problem_data", "constraints")
        if not isinstance(d, dict) or any(k not in d for k in need):
            raise ProblemError(f"{source} is not a qdesign design JSON (it needs "
                               f"{', '.join(need)})")
        if d["status"] not in STATUSES:
            raise ProblemError(f"{source}: status {str(d['status'])[:40]!r} is not a qdesign "
                               "status")
        if d["q_ss"] is None and allow_empty and d["status"] not in SOLUTION_PRESENT:
            return cls(problem=d.get("problem", "problem"), method=d["method"],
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
        return cls(problem=d.get("problem", "problem"), method=d["method"], status=d["status"],
                   Q=Q, gamma=d.get("gamma"), verified_gamma=d.get("verified_gamma"),
                   gamma_lower_bound=d.get("gamma_lower_bound"), constraints=constraints,
                   stable=bool(d.get("stable")), relative_degree=d.get("relative_degree"),
                   solve_time_s=float(d.get("solve_time_s") or 0.0), info=d.get("info") or {},
                   certified=bool(d.get("certified")), problem_data=d["problem_data"])

    def problem_object(self):
        """The :class:`qdesign.Problem` this design was made for (from ``problem_data``)."""
        return problem_from_dict(self.problem_data, name=self.problem, source="design JSON")

    def discretize(self, dt: float | None = None, *, problem=None, method: str | None = None):
        """The filters the DOB runs at sample time ``dt``: see :func:`qdesign.discrete.discretize`.

        A Q designed in z runs with its own filters, unchanged, at its own sample time (the
        default); a continuous Q at ``dt``, default the problem's.

        Returns
        -------
        qdesign.discrete.DiscreteDOB

        Raises
        ------
        ProblemError
            If a Q designed in z is asked for at another sample time.
        """
        problem = problem or self.problem_object()
        if self.Q is None:
            raise ProblemError(f"the design holds no Q (status {self.status})")
        if self.dt is not None:
            if dt is not None and abs(dt - self.dt) > 1e-12 * self.dt:
                raise ProblemError(f"this Q was designed in z at dt = {self.dt:g} s and runs "
                                   f"only there, not at {dt:g} s: design it at that sample "
                                   "time (qdesign design P --dt SECONDS)")
            st = self.info.get("q_structure")
            free = ss_from_dict(st["x_ss"], self.dt) if st else None
            return discretize(problem, self.Q, self.dt, method, free=free,
                              delay_samples=st["delay_samples"] if st else None)
        return discretize(problem, self.Q, problem.dt_s if dt is None else dt, method)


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
