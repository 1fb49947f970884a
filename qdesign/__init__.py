"""qdesign: Q-filter design for disturbance observers (DOB/DOBC).

The path of the data: a :class:`Problem` (``load_problem``) -> a design route
(``design_hinf``, the paper's eq. (36); ``design_socp``, the convex route; ``design_nehari``,
the exact optimum of eq. (35)) -> a certified :class:`Design` -> comparison and simulation.

The names below are imported when first used (PEP 562), so that ``import qdesign`` and the
command line's ``--help`` do not pay for the numerical stack.
"""

import importlib

from ._version import __version__
from .errors import (
    DependencyError,
    ProblemError,
    QDesignError,
    SimulationDiverged,
    SolverError,
    SolverTimeout,
)

_LAZY = {
    "Problem": "problem", "load_problem": "problem", "problem_from_toml_text": "problem",
    "problem_from_dict": "problem", "embedded_data": "problem",
    "Design": "result",
    "design_hinf": "hinf",
    "design_socp": "socp",
    "design_nehari": "nehari",
    "design_low_order": "loworder",
    "lower_bound": "nehari",
    "compare": "comparison",
    "certify": "verify", "hinf_norm": "verify", "gamma_lower_bound": "verify",
    "asymptotic_bounds": "verify",
    "run_sweep": "sweep",
    "COSTS": ("costs", "REGISTRY"), "costs_for": "costs",
    "HinfOptions": "options", "SocpOptions": "options", "CertifyOptions": "options",
    "from_frd": "measurement",
}

__all__ = [
    "__version__",
    "QDesignError",
    "ProblemError",
    "SolverError",
    "SolverTimeout",
    "DependencyError",
    "SimulationDiverged",
    *_LAZY,
]


def __getattr__(name):
    target = _LAZY.get(name)
    if target is None:
        try:  # a submodule (qdesign.lti, qdesign.grid, ...)
            return importlib.import_module(f".{name}", __name__)
        except ModuleNotFoundError:
            raise AttributeError(f"module 'qdesign' has no attribute {name!r}") from None
    module, attr = target if isinstance(target, tuple) else (target, name)
    value = getattr(importlib.import_module(f".{module}", __name__), attr)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
