"""Typed exceptions of qdesign.

Every error a user can cause derives from :class:`QDesignError`, so that the CLI can
turn it into one line and exit status 2 without a traceback.
"""

__all__ = ["QDesignError", "ProblemError", "SolverError", "SolverTimeout", "DependencyError"]


class QDesignError(Exception):
    """Base class of every error qdesign raises on purpose."""


class ProblemError(QDesignError, ValueError):
    """A problem specification (file, table or argument) is invalid."""


class SolverError(QDesignError, RuntimeError):
    """A solver failed or returned something that does not pass verification."""


class SolverTimeout(SolverError):
    """A solver did not return within its time limit (e.g. slycot's sb10ad hanging)."""


class DependencyError(QDesignError, ImportError):
    """A required dependency (slycot) is missing or broken."""
