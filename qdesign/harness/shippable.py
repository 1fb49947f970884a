"""Which filter to ship: the lowest-order admissible Q within a stated fraction of the default.

The default design (``socp``: order 30 and more, 15-17 biquads per filter) is rarely the one to
put in a drive: a Q of four states often costs a fraction of a per cent in the certified
objective. :func:`recommend` reads a comparison's rows (their certified numbers, nothing else)
and names, for each tolerance of :data:`TOLERANCES`, the design of lowest order among those
that are as good as the default where it counts:

* an admissible Q (a status of :data:`qdesign.certified.status.SOLUTION_PRESENT`) whose sampled loop
  is stable,
* a verdict on the problem's spec no worse than the default's (met, no_margin, ...),
* a Monte Carlo fraction of stable loops no lower than the default's, where measured,
* the same objective, certified at most ``(1 + tolerance)`` times the default's, both as
  the filters run (:func:`running_gamma`: a continuous Q's sampled filter on a problem with
  a sample time, not its continuous gamma).

The first tolerance's pick is the recommendation; ``compare`` prints it under its table and
``report.md`` gives it its own section. Everything is computed from the rows each time.
"""

from __future__ import annotations

import math

from ..certified.status import SOLUTION_PRESENT

__all__ = ["recommend", "TOLERANCES", "DEFAULT_ROW", "describe", "running_gamma"]

TOLERANCES = (0.01, 0.05)
DEFAULT_ROW = "socp"
# best first: a candidate's verdict must rank at or before the default's
_VERDICT_RANK = {"met": 0, "no_margin": 1, "not_met": 2, "not_certified": 3, "no_q": 4}


def _sections(order) -> int:
    return int(math.ceil(order / 2)) if order else 0


def running_gamma(r) -> float | None:
    """The row's certified objective as its filter runs.

    A Q designed in z: its own. A continuous Q on a problem with a sample time: the certified
    bound of its sampled filter (``implemented``), since its continuous gamma is not what the
    loop gets. None where that is not known.
    """
    objective = (r.get("objective") or ["eq35"])[0]
    imp = r.get("implemented") or {}
    if r.get("dt_s") is None and imp:
        return (imp.get("costs") or {}).get(objective)
    return r.get("verified_gamma")


def _admissible(r) -> bool:
    loop = r.get("sampled_loop") or {}
    return r["status"] in SOLUTION_PRESENT and running_gamma(r) is not None and \
        loop.get("stable", True) is not False


def recommend(rows) -> dict | None:
    """The filter to ship among ``rows`` (compare.json's), or None without a default row.

    Returns
    -------
    dict or None
        ``default`` (the reference row's method, order, gamma), ``picks`` (one per
        tolerance: ``tolerance``, ``method``, ``order``, ``sections``, ``verified_gamma``,
        ``excess`` over the default's gamma, or None when none qualifies), ``method`` (the
        recommendation: the first pick) and ``rule`` (the rule, in words).
    """
    ref = next((r for r in rows if r["method"] == DEFAULT_ROW), None)
    if ref is None or not _admissible(ref):
        return None
    g0 = running_gamma(ref)
    objective = ref.get("objective") or ["eq35"]
    rank0 = _VERDICT_RANK.get(ref.get("spec"), 4)
    mc0 = (ref.get("monte_carlo") or {}).get("fraction_stable")
    picks = []
    for tol in TOLERANCES:
        ok = []
        for r in rows:
            mc = (r.get("monte_carlo") or {}).get("fraction_stable")
            if not _admissible(r) or _VERDICT_RANK.get(r.get("spec"), 4) > rank0 or \
                    (r.get("objective") or ["eq35"]) != objective:
                continue
            if mc0 is not None and (mc is None or mc < mc0):
                continue
            if running_gamma(r) <= g0 * (1 + tol) and r.get("order"):
                ok.append(r)
        best = min(ok, key=lambda r: (r["order"], running_gamma(r)), default=None)
        picks.append({"tolerance": tol, "method": None if best is None else best["method"],
                      "order": None if best is None else best["order"],
                      "sections": None if best is None else _sections(best["order"]),
                      "verified_gamma": None if best is None else running_gamma(best),
                      "excess": None if best is None else running_gamma(best) / g0 - 1.0})
    return {"default": {"method": ref["method"], "order": ref["order"],
                        "sections": _sections(ref["order"]), "verified_gamma": g0},
            "picks": picks, "method": picks[0]["method"],
            "rule": ("the lowest-order admissible Q with a stable sampled loop, a verdict and a "
                     f"Monte Carlo no worse than {DEFAULT_ROW}'s, and the same objective, "
                     "certified as the filter runs, within "
                     f"{', '.join(f'{100 * t:g}%' for t in TOLERANCES)} of it")}


def describe(rec: dict | None) -> str:
    """One line: what to ship and why (empty without a recommendation)."""
    if not rec or rec["method"] is None:
        return ""
    p, d = rec["picks"][0], rec["default"]
    more = [f"within {100 * q['tolerance']:g}%: {q['method']} (order {q['order']}, "
            f"{q['excess']:+.2%})" for q in rec["picks"][1:]
            if q["method"] is not None and q["method"] != p["method"]]
    return (f"ship {p['method']}: order {p['order']} (about {p['sections']} second-order "
            f"section(s) per filter), certified gamma {p['verified_gamma']:.6g}, "
            f"{p['excess']:+.2%} against {d['method']}'s order {d['order']} "
            f"({d['sections']} sections)" + (f"; {'; '.join(more)}" if more else "")
            + f" [{rec['rule']}]")
