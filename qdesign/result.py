"""The design result object and its statuses (grouped as cvxpy's ``settings.py`` does)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import control as ct
import numpy as np

from .lti import ss_to_dict, zpk_data

__all__ = [
    "Design",
    "OPTIMAL",
    "INACCURATE",
    "INFEASIBLE",
    "UNSTABLE",
    "SOLVER_ERROR",
    "TIMEOUT",
    "SOLUTION_PRESENT",
    "STATUSES",
]

OPTIMAL = "optimal"
INACCURATE = "optimal_inaccurate"
INFEASIBLE = "infeasible"
UNSTABLE = "unstable"
SOLVER_ERROR = "solver_error"
TIMEOUT = "timeout"
STATUSES = {OPTIMAL, INACCURATE, INFEASIBLE, UNSTABLE, SOLVER_ERROR, TIMEOUT}
SOLUTION_PRESENT = {OPTIMAL, INACCURATE}


def _clean(x):
    """JSON-safe copy: numpy scalars to float, NaN/inf to None, tuples to lists."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    return x


def _roots(r) -> list:
    return [[float(np.real(z)), float(np.imag(z))] for z in np.atleast_1d(r)]


@dataclass(frozen=True)
class Design:
    """A Q-filter design, with everything reported about it certified.

    Attributes
    ----------
    problem : str
        Name of the problem.
    method : str
        ``"hinf"`` or ``"socp"``.
    status : str
        One of :data:`STATUSES`; only :data:`SOLUTION_PRESENT` carry a Q.
    Q : control.StateSpace or None
        The Q filter (continuous, or discrete with ``Q.dt``).
    gamma : float or None
        The method's own objective (hinfsyn's gamma; the SOCP's grid value).
    verified_gamma : float or None
        Exact H-infinity norm of the returned Q's eq. (35) cost, stability checked first.
    gamma_lower_bound : float
        A bound no admissible Q can beat (:func:`qdesign.verify.gamma_lower_bound`).
    constraints : dict[str, float]
        Certified norms of each cost (``eq29``, ``eq34``, ``eq35``, ...).
    stable : bool
        Q is stable.
    relative_degree : int or None
        Relative degree of Q (at least that of ``P_n`` for every design returned).
    solve_time_s : float
        Wall time of the whole design call, certification included.
    info : dict
        Method details (rcond for hinfsyn; grid, iterations and solver status for socp).
    """

    problem: str
    method: str
    status: str
    Q: ct.StateSpace | None
    gamma: float | None
    verified_gamma: float | None
    gamma_lower_bound: float
    constraints: dict = field(default_factory=dict)
    stable: bool = False
    relative_degree: int | None = None
    solve_time_s: float = 0.0
    info: dict = field(default_factory=dict)

    @property
    def order(self) -> int:
        """Number of states of Q (0 when there is none)."""
        return 0 if self.Q is None else int(self.Q.nstates)

    def __str__(self) -> str:
        lines = [f"{self.method} design on '{self.problem}': {self.status}"]
        if self.Q is not None:
            dt = "continuous" if not ct.isdtime(self.Q, strict=True) else f"dt = {self.Q.dt:g} s"
            lines.append(f"  Q: order {self.order}, relative degree {self.relative_degree}, "
                         f"{'stable' if self.stable else 'UNSTABLE'}, {dt}, "
                         f"Q(0) = {float(np.real(ct.dcgain(self.Q))):.6g}")
        if self.verified_gamma is not None:
            lines.append(f"  verified gamma (certified) = {self.verified_gamma:.6g}; "
                         f"method's gamma = {self.gamma:.6g}; lower bound = "
                         f"{self.gamma_lower_bound:.6g}")
        for k, v in self.constraints.items():
            lines.append(f"  {k} = {v:.6g}" if v is not None else f"  {k}: n/a")
        for note in self.info.get("notes", []):
            lines.append(f"  note: {note}")
        lines.append(f"  solve time {self.solve_time_s:.3f} s")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The public JSON contract as a dict (no NaN: missing values are None)."""
        q = q_ss = None
        if self.Q is not None:
            z, p, k = zpk_data(self.Q)
            dt = None if not ct.isdtime(self.Q, strict=True) else float(self.Q.dt)
            q = {"zeros": _roots(z), "poles": _roots(p), "gain": float(k), "dt": dt}
            q_ss = ss_to_dict(self.Q)
        return _clean({
            "problem": self.problem,
            "method": self.method,
            "status": self.status,
            "gamma": self.gamma,
            "verified_gamma": self.verified_gamma,
            "gamma_lower_bound": self.gamma_lower_bound,
            "q": q,
            "q_ss": q_ss,
            "constraints": self.constraints,
            "stable": self.stable,
            "relative_degree": self.relative_degree,
            "solve_time_s": self.solve_time_s,
            "info": self.info,
        })

    def to_json(self, **kwargs) -> str:
        """JSON text of :meth:`to_dict` (full float precision, ``allow_nan=False``)."""
        return json.dumps(self.to_dict(), allow_nan=False, **kwargs)
