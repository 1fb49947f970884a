"""The certified design: a Q filter with everything reported about it certified or labelled.

What every route returns. Its statuses (:mod:`qdesign.certified.status`), text
(:mod:`qdesign.core.qformat`) and JSON record (:mod:`qdesign.certified.records`) live in modules of
their
own; the names below are re-exported from them for the routes' callers.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

from ..core.discrete import discretize
from ..core.errors import ProblemError
from ..core.io import read_text
from ..core.lti import ss_from_dict
from ..core.qformat import describe, format_q
from ..problem import problem_from_dict
from .records import JSON_ALIASES, clean, design_fields, design_record
from .spec import spec_verdict
from .status import (
    INACCURATE,
    INFEASIBLE,
    LOOP_UNSTABLE,
    OPTIMAL,
    SOLUTION_PRESENT,
    SOLVER_ERROR,
    STATUSES,
    TIMEOUT,
    UNCERTIFIED,
    UNSTABLE,
    VIOLATED,
    status_from_certificates,
)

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
    "JSON_ALIASES",
    "clean",
    "format_q",
    "status_from_certificates",
]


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

    @property
    def spec(self) -> dict:
        """Whether the problem's specification is met, from the certified numbers.

        See :func:`qdesign.certified.spec.spec_verdict` (``verdict``, ``reason``, ``worst``).
        """
        return spec_verdict(self)

    def cost_method(self, key: str) -> str | None:
        """How the value of ``key`` was obtained: ``exact``, ``bound``, ``data`` or ``grid``."""
        c = self.info.get("certificates", {}).get(key)
        return None if c is None else c.get("method")

    def __str__(self) -> str:
        return describe(self)

    def to_dict(self) -> dict:
        """The public JSON contract as a dict: see :func:`.records.design_record`."""
        return design_record(self)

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
        """Inverse of :meth:`to_dict`: see :func:`qdesign.certified.records.design_fields`."""
        return cls(**design_fields(d, source, allow_empty=allow_empty))

    def problem_object(self):
        """The :class:`qdesign.Problem` this design was made for (from ``problem_data``)."""
        return problem_from_dict(self.problem_data, name=self.problem, source="design JSON")

    def discretize(self, dt: float | None = None, *, problem=None, method: str | None = None):
        """The filters the DOB runs at sample time ``dt``: see :func:`.discrete.discretize`.

        A Q designed in z runs with its own filters, unchanged, at its own sample time (the
        default); a continuous Q at ``dt``, default the problem's.

        Returns
        -------
        qdesign.core.discrete.DiscreteDOB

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
