"""Typed exceptions of qdesign.

Every error qdesign raises on purpose derives from :class:`QDesignError`. The CLI turns a
:class:`ProblemError` (bad input) into one line and exit status 2, and every other
:class:`QDesignError` (a run that failed: a solver, a diverging simulation) into one line and
exit status 1, never a traceback.
"""

__all__ = ["QDesignError", "ProblemError", "SolverError", "SolverTimeout", "DependencyError",
           "SimulationDiverged"]


class QDesignError(Exception):
    """Base class of every error qdesign raises on purpose."""


class ProblemError(QDesignError, ValueError):
    """A problem specification (file, table or argument) is invalid: bad input."""


class SolverError(QDesignError, RuntimeError):
    """A solver failed or returned something that does not pass verification."""


class SolverTimeout(SolverError):
    """A solver did not return within its time limit (e.g. slycot's sb10ad hanging)."""


class DependencyError(QDesignError, ImportError):
    """A required dependency (slycot, python-flint) is missing or broken."""


class SimulationDiverged(QDesignError, RuntimeError):
    """A simulated loop grew without bound: the loop is unstable (not a bad input).

    Attributes
    ----------
    t_s : float
        Simulated time at which the growth was detected.
    loop : str
        Which loop (controller, plant, disturbance) diverged.
    """

    def __init__(self, message: str, *, t_s: float = float("nan"), loop: str = ""):
        super().__init__(message)
        self.t_s = float(t_s)
        self.loop = loop
