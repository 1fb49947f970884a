"""Tolerances and settings of each route, as frozen option objects (no module globals).

One object per consumer, as cvxpy keeps solver settings apart from the problem:
:class:`HinfOptions` (the paper's route), :class:`SocpOptions` (the convex route),
:class:`CertifyOptions` (the certificates every route reports). A problem file sets them in
``[design.hinf]``, ``[design.socp]`` and ``[design.certify]``; the library takes them as the
``options=`` argument of each route; every design shows the options it ran with in
``info["options"]``.

Examples
--------
>>> o = SocpOptions(tol=1e-4)
>>> o.tol, o.grid_points
(0.0001, 400)
>>> SocpOptions.from_table({"grid_points": 800}, "design.socp").grid_points
800
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace

import numpy as np

from .errors import ProblemError

__all__ = ["HinfOptions", "SocpOptions", "CertifyOptions", "DesignOptions", "check_positive",
           "check_count", "options_of"]

# Largest counts accepted anywhere (grid points, iterations, samples): beyond these the
# memory or time a request implies is not what anybody meant.
MAX_GRID_POINTS = 200_000
MAX_ITERATIONS = 1000


def check_positive(value, what: str, *, upper: float = math.inf) -> float:
    """``value`` as a finite float in ``(0, upper]``, else :class:`ProblemError`."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProblemError(f"{what} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or not 0 < v <= upper:
        bound = "" if upper == math.inf else f" and at most {upper:g}"
        raise ProblemError(f"{what} must be positive and finite{bound}, got {value!r}")
    return v


def check_count(value, what: str, *, lower: int = 1, upper: int = MAX_ITERATIONS) -> int:
    """``value`` as an int in ``[lower, upper]`` (not a bool, not a float), else ProblemError."""
    if isinstance(value, np.integer):  # numpy's integers are integers (an order from arange)
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise ProblemError(f"{what} must be an integer, got {value!r}")
    if not lower <= value <= upper:
        raise ProblemError(f"{what} must lie in [{lower}, {upper}], got {value}")
    return int(value)


def _check_field(name: str, value, spec: tuple, what: str):
    kind = spec[0]
    label = f"{what}.{name}"
    if kind == "pos":
        return check_positive(value, label, upper=spec[1] if len(spec) > 1 else math.inf)
    if kind == "int":
        return check_count(value, label, lower=spec[1], upper=spec[2])
    if kind == "bool":
        if not isinstance(value, bool):
            raise ProblemError(f"{label} must be true or false, got {value!r}")
        return value
    if kind == "choice":
        if value not in spec[1]:
            raise ProblemError(f"{label} must be one of {', '.join(spec[1])}, got {value!r}")
        return value
    if kind == "pos_list":
        if not isinstance(value, (list, tuple)) or not value:
            raise ProblemError(f"{label} must be a non-empty list of numbers")
        return tuple(check_positive(v, f"{label}[{i}]") for i, v in enumerate(value))
    if kind == "table":
        if not isinstance(value, dict):
            raise ProblemError(f"{label} must be a table")
        return dict(value)
    raise AssertionError(kind)  # pragma: no cover


def options_of(options, cls, default):
    """``options`` when it is a ``cls`` (``default`` when None), else a ProblemError.

    A route given another route's options failed deep inside (``'HinfOptions' object has no
    attribute 'kautz_zeta'``); the library says which it takes.
    """
    if options is None:
        return default
    if not isinstance(options, cls):
        raise ProblemError(f"options must be a qdesign.core.options.{cls.__name__}, got a "
                           f"{type(options).__name__}")
    return options


class _Options:
    """Shared behaviour: validation from a TOML table, dict form, validated replace."""

    _SPEC: dict = {}

    def __post_init__(self):
        for f in fields(self):
            spec = self._SPEC.get(f.name)
            if spec is not None:
                object.__setattr__(self, f.name, _check_field(
                    f.name, getattr(self, f.name), spec, self._WHAT))

    @classmethod
    def from_table(cls, table, what: str | None = None):
        """Options from a ``[design.*]`` table; unknown keys and bad values are refused."""
        what = what or cls._WHAT
        if not isinstance(table, dict):
            raise ProblemError(f"[{what}] must be a table")
        known = {f.name for f in fields(cls)}
        unknown = set(table) - known
        if unknown:
            raise ProblemError(f"[{what}] has unknown keys: {', '.join(sorted(unknown))}; "
                               f"known: {', '.join(sorted(known))}")
        return cls(**table)

    def with_(self, **changes):
        """A validated copy with some fields changed (None values are ignored)."""
        changes = {k: v for k, v in changes.items() if v is not None}
        return replace(self, **changes) if changes else self

    def to_dict(self) -> dict:
        """Plain-dict form, for ``info["options"]`` and the JSON."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


@dataclass(frozen=True)
class HinfOptions(_Options):
    """Settings of the hinfsyn route (eq. 36).

    Attributes
    ----------
    rho_sweep : tuple of float
        Control weights tried, largest first; the sweep stops once gamma has converged.
    rho_converged_rtol : float
        Relative change of hinfsyn's gamma between two sweep steps that counts as converged.
    minimal_rtol : float
        A pole-zero cancellation or fast-mode removal is accepted when it raises the cost on
        a dense grid by at most this (relative; a removal that lowers it is accepted).
    gamma_margin : float
        hinfsyn's central controller is computed at ``(1 + gamma_margin)`` times its optimal
        gamma, where it is well conditioned and the same on every machine (at the optimum
        itself its digits depend on the BLAS).
    fast_factor : float
        Poles beyond this factor times the top of the problem's band are rho -> 0 artefacts.
    timeout_s : float
        Time limit of each hinfsyn (slycot sb10ad) call.
    condition_rounds : int
        Rounds of re-weighting that impose the problem's hard conditions (W_T, [[plants]])
        as extra outputs of the generalized plant.
    """

    rho_sweep: tuple = tuple(10.0 ** -k for k in range(1, 8))
    rho_converged_rtol: float = 1e-3
    minimal_rtol: float = 2e-4
    gamma_margin: float = 1e-4
    fast_factor: float = 1e3
    timeout_s: float = 60.0
    condition_rounds: int = 6

    _WHAT = "design.hinf"
    _SPEC = {"rho_sweep": ("pos_list",), "rho_converged_rtol": ("pos", 1.0),
             "minimal_rtol": ("pos", 1.0), "gamma_margin": ("pos", 1.0),
             "fast_factor": ("pos",),
             "timeout_s": ("pos", 86400.0), "condition_rounds": ("int", 1, 50)}


@dataclass(frozen=True)
class SocpOptions(_Options):
    """Settings of the convex route.

    Attributes
    ----------
    grid_points : int
        Points of the initial log grid.
    tol : float
        Largest relative excess of the certified value over the grid value.
    max_iter : int
        Grid refinements before giving up on ``tol``.
    backend : str
        ``"clarabel"`` (direct) or ``"cvxpy"``.
    solver_options : dict
        Clarabel settings (attribute names of ``clarabel.DefaultSettings``).
    kautz_zeta : float
        Damping of the Kautz basis pole pair.
    pole_decades_lo, pole_decades_hi : float
        Decades the default fixed poles extend below / above the problem's corners.
    exchange : bool
        Solve on a coarse grid first and add only the violated points (active set); the
        certificate is the same either way.
    exchange_min_points : int
        Grid size above which the exchange scheme is used.
    exchange_rtol : float
        The exchange ends when no point of the full grid exceeds the working set's gamma by
        more than this (relative): the full grid's optimum then lies within it.
    reduction_rounds : int
        Pole-relocation rounds of ``max_order`` designs.
    notch_radius : float
        The basis ``nehari`` in z puts a pole at this radius beside each zero the sampled plant
        has on the unit circle (:func:`qdesign.routes.bound_z.notch_poles`): Q_d must vanish
        there, and approaches the bound in z only through such a notch. The default stays
        outside the export's flag of poles near the circle (0.02); ``--gap`` sharpens it to
        ``GAP_NOTCH_RADIUS`` where the gap is not reached.
    nehari_rolloff : float
        The continuous basis ``nehari`` rolls the optimum's poles off at this multiple of its
        fastest fixed pole (:data:`qdesign.routes.socp.NEHARI_ROLLOFF`); ``--gap`` raises it to
        ``GAP_NEHARI_ROLLOFF`` where the gap is not reached.
    """

    grid_points: int = 400
    tol: float = 1e-3
    max_iter: int = 8
    backend: str = "clarabel"
    solver_options: dict = field(default_factory=dict)
    kautz_zeta: float = 0.7
    pole_decades_lo: float = 1.0
    pole_decades_hi: float = 3.0
    exchange: bool = True
    exchange_min_points: int = 2000
    exchange_rtol: float = 1e-6
    reduction_rounds: int = 6
    notch_radius: float = 0.975
    nehari_rolloff: float = 100.0

    _WHAT = "design.socp"
    _SPEC = {"grid_points": ("int", 8, MAX_GRID_POINTS), "tol": ("pos", 1.0),
             "max_iter": ("int", 1, 100), "backend": ("choice", ("clarabel", "cvxpy")),
             "solver_options": ("table",), "kautz_zeta": ("pos", 1.0),
             "pole_decades_lo": ("pos", 12.0), "pole_decades_hi": ("pos", 12.0),
             "exchange": ("bool",), "exchange_min_points": ("int", 8, MAX_GRID_POINTS),
             "exchange_rtol": ("pos", 0.1), "reduction_rounds": ("int", 1, 100),
             "notch_radius": ("pos", 0.9999), "nehari_rolloff": ("pos", 1e8)}

    def __hash__(self):  # solver_options is a dict
        return hash((self.grid_points, self.tol, self.max_iter, self.backend))


@dataclass(frozen=True)
class CertifyOptions(_Options):
    """Settings of the certificates.

    Attributes
    ----------
    norm_tol : float
        Relative tolerance of slycot's ab13dd in an exact norm.
    grid_excess_rtol : float
        A grid value may exceed the exact norm by this much (rounding); more is an
        inconsistency that is investigated.
    grid_points : int
        Points of the independent grid beside each exact norm.
    bound_rtol : float
        The rigorous upper bound of a discrete design is refined until it is within this of
        the best grid value (or ``bound_max_intervals`` is reached; the bound holds either way).
    bound_max_intervals : int
        Largest number of frequency intervals of the rigorous bound.
    """

    norm_tol: float = 1e-10
    grid_excess_rtol: float = 1e-5
    grid_points: int = 3000
    bound_rtol: float = 1e-6
    bound_max_intervals: int = 400_000

    _WHAT = "design.certify"
    _SPEC = {"norm_tol": ("pos", 1e-3), "grid_excess_rtol": ("pos", 1.0),
             "grid_points": ("int", 10, MAX_GRID_POINTS), "bound_rtol": ("pos", 1.0),
             "bound_max_intervals": ("int", 100, 5_000_000)}


@dataclass(frozen=True)
class DesignOptions:
    """The ``[design]`` table of a problem file: one options object per route."""

    hinf: HinfOptions = field(default_factory=HinfOptions)
    socp: SocpOptions = field(default_factory=SocpOptions)
    certify: CertifyOptions = field(default_factory=CertifyOptions)

    @classmethod
    def from_table(cls, table) -> DesignOptions:
        """Parse ``[design]`` with its sub-tables ``hinf``, ``socp`` and ``certify``."""
        if not isinstance(table, dict):
            raise ProblemError("[design] must be a table")
        unknown = set(table) - {"hinf", "socp", "certify"}
        if unknown:
            raise ProblemError(f"[design] has unknown keys: {', '.join(sorted(unknown))}; "
                               "known: certify, hinf, socp")
        return cls(hinf=HinfOptions.from_table(table.get("hinf", {})),
                   socp=SocpOptions.from_table(table.get("socp", {})),
                   certify=CertifyOptions.from_table(table.get("certify", {})))

    def to_dict(self) -> dict:
        """Plain-dict form."""
        return {"hinf": self.hinf.to_dict(), "socp": self.socp.to_dict(),
                "certify": self.certify.to_dict()}
