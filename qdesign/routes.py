"""One entry to the design routes: ``design(problem, method, **options)``.

``hinf`` is the paper's route (:func:`qdesign.hinf.design_hinf`), ``socp`` the convex route
(:func:`qdesign.socp.design_socp`), ``nehari`` the exact eq. (35) optimum rolled off to the
plant's relative degree (:func:`qdesign.nehari.design_nehari`).
"""

from __future__ import annotations

from .errors import ProblemError

__all__ = ["design", "METHODS"]

METHODS = ("hinf", "socp", "nehari")


def design(problem, method: str = "hinf", **kwargs):
    """Design Q by ``method`` with the route's keyword arguments.

    Raises
    ------
    ProblemError
        On an unknown method.
    """
    if method == "hinf":
        from .hinf import design_hinf

        return design_hinf(problem, **kwargs)
    if method == "socp":
        from .socp import design_socp

        return design_socp(problem, **kwargs)
    if method == "nehari":
        from .nehari import design_nehari

        return design_nehari(problem, **kwargs)
    raise ProblemError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
