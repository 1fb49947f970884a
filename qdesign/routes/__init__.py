"""One entry to the design routes: ``design(problem, method, **options)``.

``socp`` is the convex route (:func:`qdesign.routes.socp.design_socp`; with ``max_order`` the
low-order search on it, :func:`qdesign.routes.loworder.design_low_order`), ``hinf`` the paper's
route (:func:`qdesign.routes.hinf.design_hinf`), ``nehari`` the exact eq. (35) optimum rolled off to
the plant's relative degree (:func:`qdesign.routes.nehari.design_nehari`).
"""

from __future__ import annotations

from ..core.errors import ProblemError
from .hinf import design_hinf
from .loworder import design_low_order
from .nehari import design_nehari
from .socp import design_socp

__all__ = ["design", "METHODS"]

METHODS = ("socp", "hinf", "nehari")


def design(problem, method: str = "socp", **kwargs):
    """Design Q by ``method`` with the route's keyword arguments.

    ``max_order=K`` with ``socp`` runs the low-order search.

    Raises
    ------
    ProblemError
        On an unknown method, or ``max_order`` with another route.
    """
    max_order = kwargs.pop("max_order", None)
    if max_order is not None:
        if method != "socp":
            raise ProblemError(f"max_order applies to the socp route, not {method}")
        return design_low_order(problem, max_order, **kwargs)
    if method == "hinf":
        return design_hinf(problem, **kwargs)
    if method == "socp":
        return design_socp(problem, **kwargs)
    if method == "nehari":
        return design_nehari(problem, **kwargs)
    raise ProblemError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
