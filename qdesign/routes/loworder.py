"""Certified low-order Q from the convex route: pole relocation around residues re-solved.

With its poles fixed, Q is linear in its residues and every cost is a cone again
(:func:`qdesign.routes.basis.fixed_pole_basis`), so the low-order problem is a convex problem inside
a search over a few pole locations (variable projection):

1. the default high-order design (order 46 on the paper) is solved and certified;
2. its balanced truncations to each order ``k <= K`` (python-control's ``balred``, slycot
   ab09ad) give pole sets; each is scored by the grid optimum of the residues with those
   poles fixed and the relative degree held;
3. the best are relocated by Nelder-Mead on the log-poles (each step one small SOCP), and the
   result is solved, certified and its grid refined like every socp design (a score is solved
   by exchange from the last score's working sets, :class:`_Scorer`);
4. while the certified cost falls, the grid is refined at the certificate's peaks and the
   poles relocated again.

Every iterate is stable and certified; the best certified one is returned, with the
iterations in ``info["low_order"]``.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from dataclasses import dataclass

import numpy as np

from ..certified.result import Design
from ..certified.status import SOLUTION_PRESENT, SOLVER_ERROR
from ..core.discrete import loop_model
from ..core.errors import ProblemError
from ..core.grid import band_rad_s, refine
from ..core.heavy import ct, optimize
from ..core.lti import pair_roots, relative_degree, ss_from_dict, zpk_data
from ..core.options import SocpOptions, check_count, options_of
from ..core.reduce import _cancellations
from ..core.threads import blas_threads
from ..loop.loopcheck import checked, checks_loop
from ..loop.timespec import MAX_HORIZON_SAMPLES
from .basis import fixed_pole_basis, fixed_pole_basis_discrete, prefixed
from .hinf import design_hinf
from .nehari import design_nehari
from .socp import (
    SCORE_SPEC_ROWS,
    GridSOCP,
    _design_grid,
    design_domain,
    design_on_basis,
    design_socp,
    make_basis,
    spec_objective,
)

__all__ = ["design_low_order", "MAX_LOW_ORDER"]

MAX_LOW_ORDER = 64
# grid points of the relocation's scoring SOCPs
SCORE_POINTS = 160


def _encode(poles):
    """Log-parameters of a pole set.

    ``log a`` per real pole, ``(log w_n, logit zeta)`` per pair (the structure stays as it is).
    """
    x, kinds = [], []
    for g in pair_roots(poles):
        if g.size == 1:
            x.append(np.log(-g[0].real))
            kinds.append(1)
        else:
            wn = abs(g[0])
            zeta = min(max(-g[0].real / wn, 1e-6), 1 - 1e-9)
            x += [np.log(wn), np.log(zeta / (1 - zeta))]
            kinds.append(2)
    return np.array(x), kinds


def _decode(x, kinds, band=(-np.inf, np.inf)):
    """Poles of the log-parameters.

    Moduli are held inside ``band`` (log rad/s): a pole far beyond every corner of the problem
    buys nothing a user can implement.
    """
    x = np.array(x, float)
    poles, i = [], 0
    for k in kinds:
        x[i] = min(max(x[i], band[0]), band[1])
        if k == 1:
            poles.append(complex(-np.exp(x[i]), 0.0))
            i += 1
        else:
            wn = np.exp(x[i])
            zeta = 1.0 / (1.0 + np.exp(-x[i + 1]))
            wd = wn * np.sqrt(max(1 - zeta * zeta, 0.0))
            poles += [complex(-zeta * wn, wd), complex(-zeta * wn, -wd)]
            i += 2
    return np.array(poles)


# the score's exchange (:class:`_Scorer`): points beyond the working sets' optimum by more than
# this (relative) join them; points within SCORE_KEEP of it are kept for the next pole set
SCORE_EXCHANGE_RTOL = 1e-8
SCORE_KEEP = 0.98
SCORE_MAX_ROUNDS = 30


class _Scorer:
    """The grid optimum of the residues for a pole set (one small SOCP), remembered.

    Solved by exchange (active sets): each cost's cones on a working set of its points, the
    points the optimum violates added until none exceeds it by :data:`SCORE_EXCHANGE_RTOL`
    (the working sets' optimum is at most the grid's, so the score is the grid's optimum to
    that tolerance). Nelder-Mead moves the poles a little from one call to the next, and the
    binding points move less: the sets of the last call start the next one, and most scores
    are one or two solves of a few dozen cones instead of one of every grid point (the
    continuous search on the paper at order 4: 2.9 s, 6.5 s with every score on the whole
    coarse grid).
    """

    def __init__(self, problem, omega, formulation, hard, q0, options, make=None):
        self.args = (problem, omega, formulation, hard, q0, options)
        self.make = make or (lambda poles: fixed_pole_basis(poles, problem.q_relative_degree))
        self.evaluations = 0
        self.working: dict = {}  # (position, cost, points) -> indices kept from the last score

    def __call__(self, poles) -> float:
        problem, omega, formulation, hard, q0, options = self.args
        self.evaluations += 1
        try:
            b = self.make(poles)
            # a score: a step spec's samples and the disk margin's points thinned as in
            # auto_pole (the certify rounds impose them whole)
            grid = GridSOCP(problem, b, omega, formulation, hard, q0, options,
                            spec_rows=SCORE_SPEC_ROWS)
            res = self._exchange(grid, grid.terms())
        except (ValueError, np.linalg.LinAlgError, ProblemError):
            return np.inf
        if res.status not in SOLUTION_PRESENT or res.gamma is None:
            return np.inf
        return float(res.gamma)

    def _exchange(self, grid, terms):
        """The optimum of ``terms`` by exchange from the last call's working sets."""
        pinned = len(grid.keep) + 1  # an optimum of k coefficients is pinned by k + 1 points
        keys = [(i, t.name, t.n_points) for i, t in enumerate(terms)]
        working = {}
        for key, t in zip(keys, terms):
            spread = np.linspace(0, t.n_points - 1, min(t.n_points, 2 * pinned)).astype(int)
            working[key] = np.union1d(spread, self.working.get(key, spread))
        res = ratios = None
        for _ in range(SCORE_MAX_ROUNDS):
            res = grid.solve_terms([t.select(working[k]) for k, t in zip(keys, terms)])
            if res.status not in SOLUTION_PRESENT or res.gamma is None:
                return grid.solve_terms(terms)  # the whole grid, as without the exchange
            ratios = {k: t.values(res.theta) / (t.level if t.hard else res.gamma)
                      for k, t in zip(keys, terms)}
            grown = False
            for k, r in ratios.items():
                out = r > 1.0 + SCORE_EXCHANGE_RTOL
                out[working[k]] = False
                if out.any():
                    idx = np.flatnonzero(out)
                    working[k] = np.union1d(working[k], idx[np.argsort(-r[idx])[:pinned]])
                    grown = True
            if not grown:
                break
        else:  # not converged: the whole grid
            return grid.solve_terms(terms)
        self.working = {k: w[ratios[k][w] >= SCORE_KEEP] for k, w in working.items()}
        return res


def _relocate(score, poles, max_evals: int, band):
    """Nelder-Mead on the log-poles from ``poles``; ``(poles, grid gamma)``."""
    x0, kinds = _encode(poles)
    poles = _decode(x0, kinds, band)
    x0, kinds = _encode(poles)
    f0 = score(poles)
    simplex = x0 + np.vstack([np.zeros(x0.size), 0.3 * np.eye(x0.size)])
    res = optimize.minimize(lambda x: score(_decode(x, kinds, band)), x0, method="Nelder-Mead",
                            options={"maxfev": max_evals, "xatol": 1e-4,
                                     "fatol": 1e-9 * max(f0, 1e-9), "initial_simplex": simplex})
    if res.fun < f0:
        return _decode(res.x, kinds, band), float(res.fun)
    return np.asarray(poles), f0


def _route_seeds(problem, formulation, max_order, pole_limit=np.inf) -> list:
    """Pole sets of the other routes' Qs (hinf, Nehari) of at most ``max_order`` states.

    Each route's Q itself when it has at most ``max_order`` states, else its balanced
    truncation to ``max_order`` (the route's own order-K Q) when that keeps Q's relative
    degree and stability. Balanced truncations of the high-order socp Q can miss a low-order
    optimum another route finds: on rd2_resonant_weight the search from them ended at order 5
    and 1.728 where the hinf route's order-4 Q certifies 0.5002; on the paper the Nehari Q cut
    to three states certifies 5.051094 where the search stopped at 5.051358. The fixed-pole
    basis of such a Q's poles holds that Q itself, so its best residues are at most its cost:
    ``--max-order K`` is never worse than either route's order-K Q (eq. (35)). The Nehari
    Q's roll-off pole, which its construction places far above the band (3.8e8 rad/s on the
    paper), is brought down to ``pole_limit`` (:func:`_seed_pole_limit`).
    """
    if formulation != "eq35":
        return []
    out = []
    for route in (design_hinf, design_nehari):
        limit = np.inf if route is design_hinf else pole_limit
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                d = route.__wrapped__(problem)
                if d.Q is None or d.status not in SOLUTION_PRESENT:
                    continue
                Q = ct.ss(d.Q)
                if Q.nstates > max_order:
                    Q = ct.balred(Q, max_order, method="truncate")
        except (ProblemError, ValueError, np.linalg.LinAlgError, ct.ControlArgument,
                ct.ControlSlycot):
            continue
        except Exception:  # noqa: BLE001 - a truncation slycot refuses is skipped
            continue
        p = np.linalg.eigvals(Q.A)
        if p.size and np.all(p.real < 0) and \
                relative_degree(Q) >= problem.q_relative_degree:
            fast = np.abs(p) > limit
            p[fast] = p[fast] * (limit / np.abs(p[fast]))
            out.append(p)
    return out


# on a problem whose loop is sampled, the Nehari seed's roll-off is kept within this multiple
# of Nyquist (or the search band's top): sampled by Tustin, a pole far above Nyquist lands
# next to z = -1 and the Q's sections lose digits (at 1e5 x Nyquist, 1.4e-5 on the paper:
# export refuses above 1e-5), for a cost below 1e-5 of eq. (35)
SEED_NYQUIST_FACTOR = 1e2


def _seed_pole_limit(problem, band) -> float:
    """The largest |pole| of the Nehari seed (rad/s): unlimited without a sample time."""
    if problem.loop_dt_s is None:
        return np.inf
    return max(float(np.exp(band[1])), SEED_NYQUIST_FACTOR * np.pi / problem.loop_dt_s)


def _seeds(Q, max_order, r):
    """Pole sets from balanced truncations of the high-order Q, orders max_order down to r."""
    out = []
    for k in range(min(max_order, Q.nstates), r - 1, -1):

        try:
            with warnings.catch_warnings():  # "order above the minimal one": k is capped
                warnings.simplefilter("ignore")
                Qk = ct.balred(Q, k, method="truncate")
        except Exception:  # noqa: BLE001 - a truncation slycot refuses is skipped
            continue
        p = np.linalg.eigvals(Qk.A)
        if p.size == k and np.all(p.real < 0):
            out.append(p)
    return out


def _drop_cancelling_poles(problem, design, formulation, hard, q0, opt, omega, log):
    """Re-solve without the poles a zero cancels (to 1e-3); kept if the certified cost holds."""
    z, p, _ = zpk_data(design.Q)
    cands = _cancellations(list(z), list(p), 1e-3)
    if not cands:
        return design
    gone = [r for _, ps, _ in cands[:1] for r in ps]
    poles = list(p)
    for r in gone:
        poles.pop(int(np.argmin([abs(x - r) for x in poles])))
    if len(poles) < problem.q_relative_degree:
        return design
    d = design_on_basis(problem, fixed_pole_basis(np.array(poles), problem.q_relative_degree),
                        formulation=formulation, hard=hard, q0=q0, options=opt, omega=omega)
    keep = d.status in SOLUTION_PRESENT and d.verified_gamma <= design.verified_gamma * (1 + 1e-5)
    log["iterations"].append({"step": "drop cancelling poles", "order": d.order,
                              "status": d.status, "verified_gamma": d.verified_gamma,
                              "kept": bool(keep)})
    return d if keep else design


def _peaks(design):
    certs = design.info.get("certificates", {})
    return [c["peak_omega_rad_s"] for c in certs.values() if c.get("peak_omega_rad_s")]


@dataclass(frozen=True)
class Budget:
    """How hard the pole search works: Nelder-Mead evaluations and certify rounds.

    Attributes
    ----------
    seeds : int
        Best-scored seeds relocated.
    first_evals, round_evals : int
        Evaluations per pole parameter (+1) of the first relocation and of each later one.
    stop_rtol : float
        The certify rounds stop when the certified cost falls by less than this (relative).
    fallback_seeds : int
        Seeds tried in all when the search's certified cost is more than
        :data:`TRUST_RTOL` above the grid score it was chosen by, or none certifies: each
        further seed is relocated on the refined grid and certified, the lowest certified
        cost kept.
    """

    seeds: int = 2
    first_evals: int = 25
    round_evals: int = 15
    stop_rtol: float = 1e-9
    fallback_seeds: int = 3


# continuous: the search behind the README's low-order table; in z, a search sized to cost a
# few default designs (each score is one small SOCP on the coarse grid)
CONTINUOUS_BUDGET = Budget()
Z_BUDGET = Budget(seeds=1, first_evals=8, round_evals=4, stop_rtol=1e-5)
# search = "quick": the continuous search on about half the evaluations per relocation (two
# seeds kept: one lost rd3 at order 4, 0.945 for 0.802); 291 evaluations for 755 on rd3 at
# order 6, within 2e-4 of the full search
# on the reference problems (the belt axis at order 4: 0.610376 for 0.610279; the paper at
# order 2: 5.0515 for 5.05136): compare's low-order row, where what counts is its cost
# against the default's (1% and 5%, qdesign.harness.shippable)
QUICK_BUDGET = Budget(seeds=2, first_evals=12, round_evals=6)
SEARCHES = {"full": (CONTINUOUS_BUDGET, Z_BUDGET), "quick": (QUICK_BUDGET, Z_BUDGET)}


def _search(problem, seeds, make, score_of, band, omega, coarse, formulation, hard, q0, opt,
            log, budget: Budget, keep=None):
    """Relocate the best seeds, then certify and re-relocate while the certified cost falls.

    ``make(poles)`` is the basis of a pole set, ``score_of(grid)`` a scorer on a grid,
    ``keep(grid)`` trims a grid (to Nyquist in z). Returns the best certified design or None.
    """
    keep = keep or (lambda w: w)
    score = score_of(coarse)
    best = None
    for g0, p0 in seeds[:budget.seeds]:
        poles, g = _relocate(score, p0, budget.first_evals * (p0.size + 1), band)
        log["iterations"].append({"step": "relocate", "order": int(poles.size),
                                  "grid_gamma": g, "from": g0})
        if best is None or g < best[0]:
            best = (g, poles)
    evaluations = score.evaluations
    design, omega, coarse, n = _certify_rounds(problem, best[1], make, score_of, band, omega,
                                               coarse, formulation, hard, q0, opt, log, budget,
                                               keep)
    evaluations += n
    # the coarse grid can miss what the certificate sees (a time-domain spec's peak, a
    # condition just above 1): the belt axis with [specs] at order 6 scored 0.763 and
    # certified 1.114. Then the next seeds are relocated on the refined grid and certified
    for g0, p0 in seeds[budget.seeds:budget.fallback_seeds]:
        if design is not None and design.verified_gamma <= best[0] * (1 + TRUST_RTOL):
            break
        score = score_of(coarse)
        poles, g = _relocate(score, p0, budget.first_evals * (p0.size + 1), band)
        evaluations += score.evaluations
        log["iterations"].append({"step": "relocate (fallback)", "order": int(poles.size),
                                  "grid_gamma": g, "from": g0})
        d, omega, coarse, n = _certify_rounds(problem, poles, make, score_of, band, omega,
                                              coarse, formulation, hard, q0, opt, log, budget,
                                              keep)
        evaluations += n
        if d is not None and (design is None or d.verified_gamma < design.verified_gamma):
            design, best = d, (g, poles)
    log["evaluations"] = evaluations
    return design, omega


# the search's certified cost may lie this far above the grid score it was chosen by before
# the next seeds are tried (Budget.fallback_seeds): on the reference problems without [specs]
# the two agree to 1e-4
TRUST_RTOL = 0.01


def _certify_rounds(problem, poles, make, score_of, band, omega, coarse, formulation, hard, q0,
                    opt, log, budget, keep):
    """Certify, refine both grids at the peaks and re-relocate while the certified cost falls.

    Returns ``(design or None, omega, coarse, evaluations)``.
    """
    design, prev, evaluations = None, np.inf, 0
    for rnd in range(opt.reduction_rounds):
        d = _objective_judged(problem, design_on_basis(
            problem, make(poles), formulation=formulation, hard=hard, q0=q0, options=opt,
            omega=omega))
        v = d.verified_gamma if d.status in SOLUTION_PRESENT else None
        log["iterations"].append({"step": f"certify {rnd + 1}", "order": d.order,
                                  "status": d.status, "verified_gamma": v,
                                  "poles": [[float(p.real), float(p.imag)] for p in poles]})
        if v is not None and (design is None or v < design.verified_gamma):
            design = d
        if v is None or v >= prev * (1 - budget.stop_rtol):
            break
        prev = v
        omega = keep(refine(omega, _peaks(d)))
        coarse = keep(refine(coarse, _peaks(d), n=11))
        score = score_of(coarse)
        poles, _ = _relocate(score, poles, budget.round_evals * (poles.size + 1), band)
        evaluations += score.evaluations
    return design, omega, coarse, evaluations


@checks_loop
def design_low_order(problem, max_order: int, *, basis=None, order=None, dt=None,
                     continuous=False, formulation="eq35", hard=(), q0=False, pole=None,
                     options=None, search: str = "full", **socp_options):
    """A certified Q of at most ``max_order`` states from the convex route (module docstring).

    Parameters
    ----------
    problem : Problem
    max_order : int
        At most this many states.
    search : {"full", "quick"}
        How hard the pole search works (:data:`SEARCHES`): ``"quick"`` runs the continuous
        search on fewer evaluations, :data:`QUICK_BUDGET` (in z both are :data:`Z_BUDGET`).
    basis, order, dt, continuous, formulation, hard, q0, pole, options :
        Of the high-order design it starts from (:func:`qdesign.routes.socp.design_socp`); as
        there, a problem with a sample time is designed in z unless ``continuous``, and
        ``max_order`` then counts the states of Q_d but the samples of pure delay the DOB's
        model carries.
    **socp_options :
        ``n_grid``, ``tol``, ``max_iter``, ``solver_options``, ``backend``: fields of
        ``options`` overridden.

    Returns
    -------
    Design
        The best certified iterate; ``info["low_order"]`` holds the reference high-order
        design's certified cost and order, the seeds, and every iterate. When no certified Q
        of that order is found, a failed design (``solver_error``) that says so, never the
        high-order design in its place.

    Raises
    ------
    ProblemError
        If ``max_order`` is below the relative degree Q needs (continuous), or leaves no
        state beyond the sampled plant zeros Q_d must carry (in z).
    """
    unknown = set(socp_options) - {"n_grid", "tol", "max_iter", "solver_options", "backend"}
    if unknown:
        raise ProblemError(f"design_low_order got unknown options: {', '.join(sorted(unknown))}")
    n_grid = socp_options.pop("n_grid", None)
    opt = options_of(options, SocpOptions, problem.options.socp).with_(
        grid_points=n_grid, **socp_options)
    dt, basis = design_domain(problem, dt, continuous, basis, formulation=formulation,
                              hard=hard, q0=q0)
    if dt is None and basis == "nehari":
        # the continuous search certifies the Nehari route's order-K Q beside its own; its
        # seeds come from the fixed poles, as before the nehari basis: truncations of a design
        # rolled off at NEHARI_ROLLOFF x the band ended optimal_inaccurate (paper, order 4)
        basis = "poles"
    if dt is not None and problem.specs is not None and problem.specs.objective == "q_poles":
        raise ProblemError("[specs] objective = 'q_poles' searches the poles of a full-order "
                           "basis; max_order does not take it (hold [specs.q_poles] as a "
                           "constraint: leave objective out)")
    r = problem.q_relative_degree
    max_order = check_count(max_order, "max_order", upper=MAX_LOW_ORDER)
    if not (isinstance(search, str) and search in SEARCHES):
        raise ProblemError(f"search must be one of {', '.join(SEARCHES)}, got {search!r}")
    s_budget, z_budget = SEARCHES[search]
    with blas_threads():
        if dt is not None:  # in z the delay is carried aside: no relative degree to reach
            d = _design_low_order_z(problem, max_order, dt, budget=z_budget, basis=basis,
                                    order=order, formulation=formulation, hard=hard, q0=q0,
                                    pole=pole, options=opt)
        else:
            if max_order < r:
                raise ProblemError(f"max_order {max_order} is below the relative degree {r} "
                                   "an admissible Q needs")
            d = _design_low_order_s(problem, max_order, budget=s_budget, basis=basis,
                                    order=order, formulation=formulation, hard=hard, q0=q0,
                                    pole=pole, options=opt)
    if isinstance(d.info.get("low_order"), dict):
        d.info["low_order"]["search"] = search
    return d


def _design_low_order_s(problem, max_order, *, budget, basis, order, formulation, hard, q0,
                        pole,
                        options) -> Design:
    """The continuous search: relocated s-poles seeded by balanced truncations of Q."""
    opt = options
    r = problem.q_relative_degree
    t0 = time.perf_counter()
    high = _seed_design(problem, basis=basis, order=order, formulation=formulation, hard=hard,
                        q0=q0, pole=pole, options=opt, continuous=True)
    if high.status not in SOLUTION_PRESENT:
        return _no_low_order(problem, high, max_order, {
            "error": f"the high-order design it starts from is {high.status}: "
                     f"{high.info.get('status_reason') or high.info.get('error', '')}"}, t0)
    if high.order <= max_order:
        return high
    b0 = make_basis(problem, basis, order, None, pole, opt)
    omega, _, _ = _design_grid(problem, b0, opt.grid_points)
    omega = refine(omega, _peaks(high))
    # the relocation scores on a coarser grid (each score is one SOCP); the certified design
    # at the end runs on the full one
    coarse = refine(_design_grid(problem, b0, SCORE_POINTS)[0], _peaks(high), n=11)
    lo_b, hi_b = band_rad_s(problem, margin_decades=0.0)
    band = (np.log(lo_b) - opt.pole_decades_lo * np.log(10),
            np.log(hi_b) + opt.pole_decades_hi * np.log(10))

    def make(poles):
        return fixed_pole_basis(poles, r)

    def score_of(grid):
        return _Scorer(problem, grid, formulation, tuple(hard), q0, opt, make)

    score = score_of(coarse)
    seeds = [(score(p), p) for p in _seeds(high.Q, max_order, r)]
    log = _seed_log(high, seeds)
    tried = len(seeds)
    seeds = sorted([x for x in seeds if np.isfinite(x[0])], key=lambda x: x[0])
    if not seeds:
        return _no_low_order(problem, high, max_order, {**log, "error": _no_seed(tried)}, t0)
    design, omega = _search(problem, seeds, make, score_of, band, omega, coarse, formulation,
                            hard, q0, opt, log, budget)
    log["evaluations"] += score.evaluations
    for poles in _route_seeds(problem, formulation, max_order, _seed_pole_limit(problem, band)):
        # the hinf and Nehari routes' poles, certified with their best residues: kept only if
        # lower (as seeds of the search they displaced better truncations on the coarse grid)
        d = _objective_judged(problem, design_on_basis(
            problem, make(poles), formulation=formulation, hard=hard, q0=q0, options=opt,
            omega=omega))
        v = d.verified_gamma if d.status in SOLUTION_PRESENT else None
        keep = v is not None and (design is None or v < design.verified_gamma)
        log["iterations"].append({"step": "another route's poles", "order": d.order,
                                  "status": d.status, "verified_gamma": v, "kept": bool(keep)})
        if keep:
            design = d
    if design is not None:
        design = _drop_cancelling_poles(problem, design, formulation, hard, q0, opt, omega, log)
    return _finish_low_order(problem, high, design, max_order, log, t0)


# the high-order design the search starts from, not checked in the sampled loop: it only seeds
# the poles, and the low-order design returned is checked (design_low_order's decorator)
_seed_design = design_socp.__wrapped__


# a step spec is certified over at most MAX_HORIZON_SAMPLES samples, its tail bounded by the
# closed loop's decay: a pole of Q slower than this many time constants over that horizon
# leaves a tail the certificate can not fit in the band (the search's scores, on the spec's
# samples alone, would not see it)
TAIL_TIME_CONSTANTS = 8.0


def _no_seed(tried: int) -> str:
    """Why the search has no seed: no stable truncation, or none whose SOCP is solvable."""
    if not tried:
        return "no balanced truncation gave a stable seed"
    return (f"none of the {tried} balanced truncations' pole sets admits the problem's "
            "constraints at this order (each seed's SOCP infeasible or failed: at most "
            "max_order states may not hold them all)")


def _slowest_certifiable(problem, dt) -> float:
    """The slowest pole (rad/s) the search in z may place: 0 without a ``[specs.step]``."""
    if problem.specs is None or problem.specs.step is None:
        return 0.0
    return TAIL_TIME_CONSTANTS / (MAX_HORIZON_SAMPLES * dt)


def _objective_judged(problem, d):
    """``d`` with its value when its objective is a ``[specs]`` entry, else as it is.

    That value is certified on the shipped filters in the loop that runs
    (:func:`qdesign.loop.loopcheck.checked`), not by the frequency certificates; the search's
    other designs skip the loop check (it is the route's last step).
    """
    if d.Q is not None and spec_objective(problem, d.dt):
        return checked(problem, d)
    return d


def _seed_log(high, seeds) -> dict:
    return {"reference": {"verified_gamma": high.verified_gamma, "order": high.order},
            "seeds": [{"order": int(p.size), "grid_gamma": g} for g, p in seeds
                      if np.isfinite(g)], "iterations": []}


def _finish_low_order(problem, high, design, max_order, log, t0, delays: int = 0):
    """The best certified iterate with its log and a note, or the failed design."""
    log["time_s"] = time.perf_counter() - t0
    if design is None:
        return _no_low_order(problem, high, max_order, {**log, "error": "no certified "
                                                        "low-order iterate"}, t0)
    design.info["low_order"] = log
    if delays:
        design.info["order_without_delays"] = design.order - delays
        where = (f"order {design.order - delays} <= {max_order} in z (plus {delays} sample(s) "
                 "of pure delay the DOB's model carries)")
    else:
        where = f"order {design.order} <= {max_order}"
    ref = (f", {design.verified_gamma / high.verified_gamma - 1:+.2e} from the "
           f"order-{high.order} design ({high.verified_gamma:.6g})"
           if high.verified_gamma else f" (the order-{high.order} design is not judged)")
    design.info.setdefault("notes", []).append(
        f"{where}: certified {design.verified_gamma:.6g}{ref}")
    return dataclasses.replace(design, solve_time_s=time.perf_counter() - t0)


def _no_low_order(problem, high, max_order, log, t0) -> Design:
    """A failed design (never the high-order one in its place): no certified Q of that order."""
    ref = (f"; the order-{high.order} design certifies {high.verified_gamma:.6g}"
           if high.verified_gamma is not None else "")
    why = f"no certified Q of at most {max_order} states found ({log.get('error')}){ref}"
    return Design(problem.name, "socp", SOLVER_ERROR, None, None, None, None,
                  solve_time_s=time.perf_counter() - t0,
                  info={"error": why, "status_reason": why, "low_order": log},
                  problem_data=problem.data)


def _w_poles(X, k):
    """z-poles of a balanced truncation of the discrete X to order k.

    python-control 0.10's ``balred`` returns a discrete system unreduced (and as continuous),
    so X is mapped by the bilinear transform ``z = (1 + w)/(1 - w)``, which keeps the Hankel
    singular values, truncated there, and its poles mapped back.
    """
    A, B, C, D = X.A, X.B, X.C, X.D
    n = A.shape[0]
    M = np.linalg.inv(A + np.eye(n))
    Xw = ct.ss(M @ (A - np.eye(n)), np.sqrt(2) * M @ B, np.sqrt(2) * C @ M, D - C @ M @ B)
    with warnings.catch_warnings():  # "order above the minimal one": k is capped
        warnings.simplefilter("ignore")
        Xk = ct.balred(Xw, k, method="truncate")
    w = np.linalg.eigvals(Xk.A)
    return (1 + w) / (1 - w)


def _s_of_z(zp, dt):
    """Continuous-equivalent poles ``log(z)/dt`` (a negative real z by its modulus)."""
    zp = np.asarray(zp, complex)
    out = []
    for z in zp:
        if abs(z.imag) < 1e-12 and z.real <= 0:
            z = complex(max(abs(z.real), 1e-6), 0.0)
        out.append(np.log(z) / dt)
    return np.array(out)


def _design_low_order_z(problem, max_order, dt, *, budget, basis, order, formulation, hard, q0,
                        pole,
                        options) -> Design:
    """The low-order search in z: ``Q_d = z^-d B_u X`` with X on relocated z-poles.

    The poles are relocated as their continuous equivalents ``log(z)/dt`` (the same
    parameters as the continuous search), inside ``[1e-6, 1] x Nyquist``. ``max_order``
    counts the states of Q_d but the d samples of pure delay the DOB's model carries
    (stated in the result); the zeros Q_d must carry take their share, X the rest.
    """
    opt = options
    t0 = time.perf_counter()
    m = loop_model(problem, dt)
    kx = max_order - m.zeros.size
    if kx < 1:
        raise ProblemError(f"max_order {max_order} leaves no state for Q_d beyond the "
                           f"{m.zeros.size} sampled plant zero(s) it must carry")
    high = _objective_judged(problem, _seed_design(
        problem, basis=basis, order=order, dt=dt, formulation=formulation, hard=hard, q0=q0,
        pole=pole, options=opt))
    if high.status not in SOLUTION_PRESENT:
        return _no_low_order(problem, high, max_order, {
            "error": f"the high-order design it starts from is {high.status}: "
                     f"{high.info.get('status_reason') or high.info.get('error', '')}"}, t0)
    if high.order - m.delay_samples <= max_order:
        return high
    X = ss_from_dict(high.info["q_structure"]["x_ss"], dt)

    def make(poles_s):  # the loop model is computed once: each score builds only the basis
        b = fixed_pole_basis_discrete(np.exp(np.asarray(poles_s) * dt), dt)
        return prefixed(b, m.prefilter, m.delay_samples)

    def keep(w):
        return w[w <= np.pi / dt]

    def score_of(grid):
        return _Scorer(problem, grid, formulation, tuple(hard), q0, opt, make)

    b0 = make_basis(problem, basis, order, dt, pole, opt)
    omega = keep(refine(_design_grid(problem, b0, opt.grid_points)[0], _peaks(high)))
    # the scores' grid in z is sized to the Q they judge (max_order + 1 coefficients), not to
    # the high-order basis: on the paper 733 points were 270, the search 2.5x cheaper
    coarse = keep(refine(_design_grid(problem, b0, SCORE_POINTS, size=max_order + 1)[0],
                         _peaks(high), n=11))
    band = (np.log(max(1e-6 * np.pi / dt, _slowest_certifiable(problem, dt))),
            np.log(np.pi / dt))
    score = score_of(coarse)
    Xs = [X]
    if basis == "nehari" and b0.family == "nehari":
        # the optimum's many poles (near Nyquist too) truncate to worse seeds than a Laguerre
        # X does on some problems (dc_motor at order 4: 0.713222 from them alone, 0.705925
        # from the Laguerre X's): the truncations of both are scored
        lag = _seed_design(problem, basis="laguerre", order=None, dt=dt,
                           formulation=formulation, hard=hard, q0=q0, pole=pole, options=opt)
        if lag.status in SOLUTION_PRESENT and "q_structure" in lag.info:
            Xs.append(ss_from_dict(lag.info["q_structure"]["x_ss"], dt))
    seeds = []
    for Xi in Xs:
        for k in range(min(kx, Xi.nstates), 0, -1):
            try:
                s = _s_of_z(_w_poles(Xi, k), dt)
            except Exception:  # noqa: BLE001 - a truncation slycot refuses is skipped
                continue
            if s.size == k and np.all(s.real < 0):
                seeds.append((score(s), s))
    log = {**_seed_log(high, seeds), "domain": f"z, dt = {dt:g} s"}
    tried = len(seeds)
    seeds = sorted([x for x in seeds if np.isfinite(x[0])], key=lambda x: x[0])
    if not seeds:
        return _no_low_order(problem, high, max_order, {**log, "error": _no_seed(tried)}, t0)
    design, _ = _search(problem, seeds, make, score_of, band, omega, coarse, formulation, hard,
                        q0, opt, log, budget, keep)
    log["evaluations"] += score.evaluations
    return _finish_low_order(problem, high, design, max_order, log, t0, m.delay_samples)
