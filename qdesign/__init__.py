"""qdesign: Q-filter design for disturbance observers (DOB/DOBC).

The path of the data: a :class:`Problem` (``load_problem``) -> a design route
(``design_hinf``, the paper's eq. (36); ``design_socp``, the convex route) -> a certified
:class:`Design` -> comparison and simulation.
"""

from ._version import __version__
from .comparison import compare
from .errors import DependencyError, ProblemError, QDesignError, SolverError, SolverTimeout
from .hinf import design_hinf
from .problem import Problem, embedded_data, load_problem, problem_from_dict, problem_from_toml_text
from .result import Design
from .socp import design_socp
from .sweep import run_sweep
from .verify import certify, gamma_lower_bound, hinf_norm

__all__ = [
    "__version__",
    "Problem",
    "load_problem",
    "problem_from_toml_text",
    "problem_from_dict",
    "embedded_data",
    "run_sweep",
    "Design",
    "design_hinf",
    "design_socp",
    "compare",
    "certify",
    "hinf_norm",
    "gamma_lower_bound",
    "QDesignError",
    "ProblemError",
    "SolverError",
    "SolverTimeout",
    "DependencyError",
]
