"""Values derived from a problem, computed once per problem object.

A :class:`qdesign.problem.Problem` is frozen: what is derived from its fields alone (its
corner frequencies, its sampled nominal model at a sample time) cannot change, and the
routes, certificates and loop checks ask for the same ones many times over. They are kept on
the object itself, so a new problem (``dataclasses.replace``, another file) starts empty.
"""

from __future__ import annotations

__all__ = ["per_problem"]

_ATTR = "_qdesign_memo"


def per_problem(problem, key, compute):
    """``compute()``, kept on ``problem`` under ``key`` (hashable) for the next caller.

    Objects that take no attribute (a stand-in without ``__dict__``) are computed each time.
    The value is shared: callers must not modify it.
    """
    store = getattr(problem, "__dict__", {}).get(_ATTR)
    if store is None:
        store = {}
        try:
            object.__setattr__(problem, _ATTR, store)
        except (AttributeError, TypeError):
            return compute()
    if key not in store:
        store[key] = compute()
    return store[key]
