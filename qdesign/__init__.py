"""qdesign: Q-filter design for disturbance observers (DOB/DOBC).

The path of the data: a :class:`Problem` (``load_problem``) -> a design route
(``design_hinf``, the paper's eq. (36); ``design_socp``, the convex route) -> a certified
:class:`Design` -> comparison and simulation.
"""

from ._version import __version__
from .errors import DependencyError, ProblemError, QDesignError, SolverError, SolverTimeout
from .hinf import design_hinf
from .problem import Problem, load_problem, problem_from_toml_text
from .result import Design
from .socp import design_socp
from .verify import certify, gamma_lower_bound, hinf_norm

__all__ = [
    "__version__",
    "Problem",
    "load_problem",
    "problem_from_toml_text",
    "Design",
    "design_hinf",
    "design_socp",
    "certify",
    "hinf_norm",
    "gamma_lower_bound",
    "QDesignError",
    "ProblemError",
    "SolverError",
    "SolverTimeout",
    "DependencyError",
]
