"""The convex route: Q as a basis expansion, the weighted constraints as an SOCP on a grid.

Q itself is the free, stable parameter of the DOB, and every cost of the paper is affine in
Q at each frequency (:mod:`qdesign.problem.costs`), so eq. (35) and its relatives are second-order
cones there; no pseudo open loop (eq. 26) is needed. The grid solution is certified off the
grid (exact norms of the realised Q, or a rigorous bound for a discrete one) and the grid is
refined at the peaks until grid and certificate agree.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from ..certified.result import Design
from ..certified.status import (
    INACCURATE,
    INFEASIBLE,
    OPTIMAL,
    SOLUTION_PRESENT,
    SOLVER_ERROR,
    UNCERTIFIED,
    UNSTABLE,
    VIOLATED,
)
from ..certified.verify import asymptotic_bounds, certify
from ..core.cone import HARD_LEVEL, orthonormalize
from ..core.discrete import loop_model
from ..core.errors import ProblemError, QDesignError
from ..core.grid import (
    band_rad_s,
    characteristic_frequencies,
    log_grid,
    refine,
    weight_crossover_rad_s,
)
from ..core.heavy import ct
from ..core.lti import freqresp, is_stable, relative_degree, ss_to_dict, zpk_data, zpk_to_ss
from ..core.options import SocpOptions, check_count, check_positive, options_of
from ..core.threads import blas_threads
from ..loop.diskspec import (
    DISK,
    disk_model_note,
    disk_terms,
    needs_rounds,
    peaks_on_models,
    with_points,
    with_references,
)
from ..loop.loopcheck import checks_loop
from ..loop.timespec import (
    Q_POLES,
    STEP,
    imposes_plants,
    plant_step_ratio,
    spec_model_note,
    spec_terms,
    term_values,
    with_step_reference,
)
from ..loop.timespec import infeasibility_reason as spec_infeasibility
from ..problem.costs import REGISTRY, costs_for, resolve_key
from ..problem.measurement import nyquist_refusal
from ..sim.controllers import make_controller
from .basis import (
    fir_basis,
    fixed_pole_basis_discrete,
    fixed_pole_basis_rolled,
    kautz_basis,
    kautz_basis_discrete,
    laguerre_basis,
    poles_basis,
    prefixed,
    stacked,
)
from .bound_z import discrete_lower_bound, notch_poles, optimum_poles
from .nehari import bound_applies, reference_bound
from .nehari import optimum_poles as nehari_poles
from .solvers import solve

__all__ = ["design_socp", "design_on_basis", "make_basis", "auto_pole", "GridSOCP",
           "FORMULATIONS", "BASES", "DEFAULT_ORDER", "MAX_ORDER", "MAX_FIR_ORDER", "max_order",
           "Formulation", "realize"]

BASES = ("poles", "laguerre", "laguerre_fir", "nehari", "kautz", "fir")
# nehari: the order counts its Laguerre functions; the optimum's poles come on top
DEFAULT_ORDER = {"poles": 24, "laguerre": 32, "laguerre_fir": 32, "nehari": 8, "kautz": 32,
                 "fir": 64}
# the basis of a design in z when none is asked for and no bound applies (the problem's
# conditions, hard costs, [specs], Q(0) = 1; on the paper at 1 kHz, laguerre reaches 5.3665
# with 32 functions where kautz reaches 5.413). laguerre_fir (half Laguerre functions, half
# FIR taps) comes closer to the bound in z (5.4e-5 on the paper where laguerre is 2.8e-4) but
# on the 26 kHz axis designed from sweeps measured through the loop one true plant's loop ends
# unstable with it (radius 1.008, 0.988 with laguerre): not the default (docs/routes.md)
DEFAULT_DISCRETE_BASIS = "laguerre"
# the basis of a design in z of eq. (35) alone (where the bound in z applies): the poles of
# the discrete Nehari optimum (qdesign.routes.bound_z.optimum_poles) and 8 Laguerre functions;
# within 1e-4 of the bound on every reference problem (paper 1.1e-5 in 0.7 s, where laguerre's
# 32 functions were 2.8e-4 in 1.2 s; the double integrator at 1 kHz 7.1e-5, was 3.4e-3)
OPTIMUM_BASIS = "nehari"
# Largest basis size (free coefficients). The SOCP grows with order x grid points and the
# certificate (ab13dd on the realised Q) with order^3: on the paper at 1 kHz, 2 cores, order
# 128 designs and certifies in 14 s, 256 in 92 s, 1024 in over 15 minutes; 128 keeps every
# accepted order within the documented quarter minute. An FIR basis is cheaper per function
# (160 taps at 1 kHz: 3 s, 256: 6 s, 512: 36 s): its own limit.
MAX_ORDER = 128
MAX_FIR_ORDER = 256


def max_order(family: str) -> int:
    """The largest basis size of a family (:data:`MAX_ORDER`, :data:`MAX_FIR_ORDER`)."""
    return MAX_FIR_ORDER if family == "fir" else MAX_ORDER


@dataclasses.dataclass(frozen=True)
class Formulation:
    """Which costs a formulation minimises (``<= gamma``) and which it holds (``<= 1``).

    Attributes
    ----------
    objective : tuple of str
        Cost keys bounded by gamma (the objective is the largest of them).
    hard : tuple of str
        Cost keys held ``<= 1`` by the formulation itself.
    doc : str
    """

    objective: tuple
    hard: tuple = ()
    doc: str = ""


FORMULATIONS = {
    "eq35": Formulation(("eq35",), doc="the stacked cost of eq. (35), as hinfsyn solves it"),
    "separate": Formulation(("eq29", "eq34"), doc="eqs. (29) and (34), each <= gamma or hard"),
    "closed_loop": Formulation(("eq27", "eq31"), doc="eqs. (27) and (30)-(31) directly, L "
                               "fixed: S_clo and T_clo are affine in Q"),
    "pointwise": Formulation(("eq27",), ("eq32",), doc="eq. (27) with the bound of eq. (32), "
                             "|Q| <= |W_M^-1 (1+L)| - |L|, as a frequency-wise weight"),
}


def make_basis(problem, family: str = "poles", order: int | None = None, dt: float | None = None,
               pole: float | None = None, options: SocpOptions | None = None):
    """The basis a design uses, with automatic poles from the problem's corner frequencies.

    Parameters
    ----------
    problem : Problem
    family : str
        One of :data:`BASES`.
    order : int, optional
        Number of basis functions (default :data:`DEFAULT_ORDER`), at most
        :func:`max_order` of the family.
    dt : float, optional
        Sample time (s) for a discrete design (``fir``, ``laguerre_fir`` and ``nehari``
        always are; ``laguerre`` and ``kautz`` may be). ``laguerre_fir``: ``order - order //
        2`` Laguerre functions at the pole, then ``order // 2`` FIR taps
        (:func:`qdesign.routes.basis.stacked`). ``nehari``: ``order`` Laguerre functions and
        the poles of the discrete Nehari optimum of eq. (35)
        (:func:`qdesign.routes.bound_z.optimum_poles`: 35-40 on the reference problems), a
        basis whose designs come within 1e-4 of the bound in z.
    pole : float, optional
        Laguerre / Kautz pole modulus in rad/s (default: :func:`auto_pole`).
    options : SocpOptions, optional

    Returns
    -------
    qdesign.routes.basis.Basis
        Continuous bases have the relative degree of admissible Qs
        (:attr:`Problem.q_relative_degree`). Discrete ones carry the structure the sampled
        DOB needs (:func:`qdesign.core.discrete.loop_model`): ``Q_d = z^-d B_u(z^-1) X(z)``, the
        free part X with one sample of delay, so that ``Q_d (z^-d P_nd)^-1`` is causal and
        stable whatever zeros the sampled plant has.
    """
    opt = options or problem.options.socp
    if family not in BASES:
        raise ProblemError(f"unknown basis {family!r}; choose from {', '.join(BASES)}")
    n = check_count(default_order(family, dt) if order is None else order,
                    f"order of the {family} basis", upper=max_order(family))
    if dt is not None:
        dt = check_positive(dt, "dt", upper=10.0)
    if pole is not None:
        pole = check_positive(pole, "pole (rad/s)")
    r = problem.q_relative_degree
    lo, hi = band_rad_s(problem, margin_decades=0.0)
    if family in ("fir", "laguerre_fir") and dt is None:
        raise ProblemError(f"the {family} basis is discrete: give --dt SECONDS")
    if family == "fir":
        return _in_loop(problem, fir_basis(n, dt), dt)
    decay = slowest_decay(problem, family, opt)
    if family == "poles" or family == "nehari" and dt is None:
        if family == "poles" and dt is not None:
            raise ProblemError("the poles basis is continuous; discrete designs use fir, "
                               "laguerre, laguerre_fir, nehari or kautz (a continuous design: "
                               "--continuous)")
        # [specs.q_poles] time_constant_max_s: no basis pole slower than it allows
        lo_pole = max(lo / 10**opt.pole_decades_lo, decay)
        hi_pole = max(hi * 10**opt.pole_decades_hi, 10 * lo_pole)
        b = poles_basis(lo_pole, hi_pole, n, r)
        if family == "nehari":
            # the continuous Nehari optimum's poles beside the fixed ones, rolled off at
            # NEHARI_ROLLOFF times the fastest; where they cannot be formed, the poles basis
            try:
                optimum = nehari_poles(problem)
            except QDesignError:
                return b
            return stacked("nehari", b, fixed_pole_basis_rolled(
                optimum, r, opt.nehari_rolloff * hi_pole))
        return b
    if dt is not None and pole is not None and not pole < np.pi / dt:
        raise ProblemError(f"pole {pole:g} rad/s is above Nyquist ({np.pi / dt:g} rad/s)")
    optimum = None
    if family == "nehari":
        # the discrete Nehari optimum's poles; where they cannot be formed (the two-block step
        # fails in floating point) the basis is the default Laguerre one, and the design's
        # record says laguerre
        try:
            optimum = optimum_poles(problem, dt)
        except QDesignError:
            optimum = None
        if optimum is None or not optimum.size:
            family, n = "laguerre", DEFAULT_ORDER["laguerre"] if order is None else n
    a = pole if pole is not None else auto_pole(problem, family, dt, opt)
    b = _family(family, a, n, r, dt, opt.kautz_zeta)
    if family == "nehari":
        notch = notch_poles(problem, dt, opt.notch_radius)
        b = stacked("nehari", b, fixed_pole_basis_discrete(np.concatenate([optimum, notch]), dt))
    return _in_loop(problem, b, dt) if dt else b


# the continuous nehari basis's roll-off, over the fastest fixed pole: a Q that reaches the
# infimum needs bandwidth beyond the band (rd3_triple_lag's infimum is an asymptote). Gaps of
# the default continuous design with the roll-off at 1 / 10 / 100 x the fastest pole: paper
# 2.6e-5 / 4.8e-6 / 5.6e-7, dc_motor 1.8e-4 / 2.8e-5 / 2.5e-6, rd3_triple_lag 1.0e-3 /
# 2.3e-4 / 2.5e-5, the belt axis 4.6e-5 / 6.9e-6 / 7.3e-7 (the poles basis alone: 5.9e-5,
# 4.0e-4, 1.1e-3, 1.4e-3); SocpOptions.nehari_rolloff, which --gap raises to GAP_NEHARI_ROLLOFF
NEHARI_ROLLOFF = 100.0


def default_order(family: str, dt: float | None) -> int:
    """The basis size when none is given: the continuous ``nehari`` basis counts its fixed poles."""
    return DEFAULT_ORDER["poles"] if family == "nehari" and dt is None else DEFAULT_ORDER[family]


# the relative margin by which the basis poles are kept faster than [specs.q_poles] asks
DECAY_MARGIN = 1e-6


def slowest_decay(problem, family: str, options: SocpOptions | None = None) -> float:
    """The least basis pole modulus (rad/s) ``[specs.q_poles]`` allows, 0 without it.

    With the basis poles fixed, Q's poles are the basis poles: a Laguerre pole ``a`` decays at
    ``a``, a Kautz pair at ``zeta a``, the poles basis at its slowest pole, so a longest time
    constant ``tau`` asks ``a >= 1 / tau`` (``1 / (zeta tau)`` for Kautz); a real pole has
    damping 1, a Kautz pair ``zeta``, and a ``damping_min`` above ``kautz_zeta`` is refused.
    The design's Q is judged on the spec afterwards all the same
    (:func:`qdesign.loop.timespec.q_poles_certificate`).
    """
    spec = problem.specs.q_poles if problem.specs is not None else None
    if spec is None:
        return 0.0
    opt = options or problem.options.socp
    if family == "kautz" and spec.damping_min is not None and opt.kautz_zeta < spec.damping_min:
        raise ProblemError(f"[specs.q_poles] damping_min = {spec.damping_min:g} is above the "
                           f"Kautz basis's damping {opt.kautz_zeta:g}: raise [design.socp] "
                           "kautz_zeta or use the laguerre basis (real poles)")
    if spec.time_constant_max_s is None:
        return 0.0
    zeta = opt.kautz_zeta if family == "kautz" else 1.0
    # a hair faster than the bound: a pole exactly at it is judged at 1 + rounding
    return (1.0 + DECAY_MARGIN) / (zeta * spec.time_constant_max_s)


def _in_loop(problem, b, dt):
    """The discrete basis ``b`` as the free part X of ``Q_d = z^-d B_u X`` (loop_model)."""
    m = loop_model(problem, dt)
    return prefixed(b, m.prefilter, m.delay_samples)


def _family(family, a, n, r, dt, zeta):
    if family == "nehari":  # the Laguerre part (the optimum's poles are added by make_basis)
        return laguerre_basis(float(np.exp(-a * dt)), n, 1, dt)
    if family == "laguerre_fir":  # Laguerre functions at a, then n // 2 FIR taps (in z only)
        lag = laguerre_basis(float(np.exp(-a * dt)), n - n // 2, 1, dt)
        return stacked(family, lag, fir_basis(n // 2, dt)) if n > 1 else lag
    if family == "laguerre":
        return laguerre_basis(float(np.exp(-a * dt)), n, 1, dt) if dt else laguerre_basis(a, n, r)
    if dt:
        return kautz_basis_discrete(a, zeta, n, dt)
    return kautz_basis(a, zeta, n, r)


# samples of a step spec in auto_pole's score
SCORE_SPEC_ROWS = 200


def auto_pole(problem, family: str, dt: float | None = None,
              options: SocpOptions | None = None) -> float:
    """Laguerre / Kautz pole (rad/s): the best of a few multiples of the weights' crossover.

    Candidates are ``{0.5, 1, 2, 4, 8} x`` the frequency where ``|W_PD| = |W_MD|`` (below
    Nyquist for a discrete basis); each is scored by the eq. (35) grid optimum of a 16-term
    basis on a 100-point grid (a few tens of milliseconds), and the lowest wins. A step spec
    enters the score at :data:`SCORE_SPEC_ROWS` of its samples (evenly spread: a score, not
    the design's cones; on the belt axis with its specs the pole it picks costs 5% less than
    one picked without them). With ``[specs.q_poles] time_constant_max_s`` only candidates
    at or above :func:`slowest_decay` are scored (the floor and two multiples of it where
    fewer than three multiples of the crossover are).
    """
    opt = options or problem.options.socp
    w_c = weight_crossover_rad_s(problem)
    r = problem.q_relative_degree
    lo, hi = band_rad_s(problem)
    if dt:
        hi = np.pi / dt
    omega = log_grid(lo, hi, 100)
    # [specs.q_poles]: candidates no slower than its time constant allows (the floor itself
    # and multiples of it where every multiple of the crossover is slower)
    floor = slowest_decay(problem, family, opt)
    cands = [m * w_c for m in (0.5, 1.0, 2.0, 4.0, 8.0) if m * w_c >= floor]
    if len(cands) < 3:
        cands = sorted(set(cands) | {floor * m for m in (1.0, 2.0, 4.0)})
    if dt and floor and not floor < 0.5 * np.pi / dt:
        raise ProblemError(f"[specs.q_poles] time_constant_max_s asks basis poles of at least "
                           f"{floor:.4g} rad/s, beyond half the Nyquist frequency "
                           f"({0.5 * np.pi / dt:.4g} rad/s) at dt = {dt:g} s: give a longer "
                           "time constant or the fir basis")
    spec = problem.specs.q_poles if problem.specs is not None else None
    if spec is not None and family == "kautz" and dt:
        # Tustin warps a Kautz pair toward less damping and slower decay: a ladder of faster
        # candidates, each kept only if its own poles in z meet the spec (below)
        base = max(floor, w_c / 16)
        cands = sorted(set(cands) | {base * 1.25**k for k in range(0, 40)})
    best = (np.inf, w_c if w_c >= floor else floor)
    met = False
    for a in cands:
        if dt and not a < 0.5 * np.pi / dt:
            continue
        b = _family(family, a, 16, r, dt, opt.kautz_zeta)
        if spec is not None and not basis_meets(b, spec):
            continue
        met = True
        res = GridSOCP(problem, _in_loop(problem, b, dt) if dt else b, omega,
                       options=opt, spec_rows=SCORE_SPEC_ROWS).solve()
        if res.gamma is not None and res.status in SOLUTION_PRESENT and res.gamma < best[0]:
            best = (res.gamma, a)
    if spec is not None and not met:
        raise ProblemError(f"no {family} pole below half the Nyquist frequency meets "
                           f"[specs.q_poles] ({spec.describe()}) at dt = {dt:g} s: relax it, "
                           "or use the laguerre basis (real poles)")
    return float(best[1])


def basis_meets(b, spec) -> bool:
    """Whether every pole of basis ``b`` meets ``[specs.q_poles]`` (a pole at z = 0 does).

    With the basis poles fixed these are Q's poles; the design is certified on its shipped
    sections afterwards (:func:`qdesign.loop.timespec.q_poles_certificate`).
    """
    p = np.asarray(b.poles, complex)
    if b.dt:
        p = p[np.abs(p) > 0]
        p = np.log(p) / b.dt
    if not p.size:
        return True
    sigma = -p.real
    if not np.all(sigma > 0):
        return False
    ok = True
    if spec.damping_min is not None:
        ok &= bool(np.all(sigma / np.abs(p) >= spec.damping_min * (1 + DECAY_MARGIN)))
    if spec.time_constant_max_s is not None:
        ok &= bool(np.all(1.0 / sigma <= spec.time_constant_max_s / (1 + DECAY_MARGIN)))
    return ok


def spec_objective(problem, dt) -> str | None:
    """The ``[specs]`` key a design in z at ``dt`` minimises (``[specs] objective``), or None.

    Only a design in z imposes ``[specs]`` (:mod:`qdesign.loop.timespec`); a continuous one keeps
    its formulation's objective and is judged on the specs.
    """
    specs = problem.specs
    key = specs.objective_key if specs is not None and dt else None
    return None if key == Q_POLES else key  # not a cone: a search over the basis poles


def _plan(problem, formulation: str, hard, dt=None) -> tuple[list, list]:
    """``(objective keys, hard keys)`` of a formulation with the user's ``hard`` moved over.

    Every condition of the problem (``rs:W_T``, each plant and measurement) is hard. With a
    ``[specs] objective`` in z the formulation's own objective costs are held at most 1 and
    the cost objective is empty: the spec's cone is the one bounded by gamma
    (:func:`spec_objective`, :func:`qdesign.loop.timespec.spec_terms`).
    """
    if formulation not in FORMULATIONS:
        raise ProblemError(f"unknown formulation {formulation!r}; choose from "
                           f"{', '.join(FORMULATIONS)}")
    costs = costs_for(problem)
    f = FORMULATIONS[formulation]
    requested = [resolve_key(h) for h in hard]
    for key in [*f.objective, *f.hard, *requested]:
        if key not in costs:
            c = REGISTRY.get(key)
            if c is None:
                raise ProblemError(f"--hard {key}: not a cost qdesign knows")
            raise ProblemError(f"the {formulation} formulation's {key} needs {c.needs}")
    objective = [k for k in f.objective if k not in requested]
    hard_keys = list(dict.fromkeys([*f.hard, *requested]))
    hard_keys += [k for k, c in costs.items() if c.condition and k not in hard_keys]
    bad = [k for k in requested if costs[k].condition or k == "eq35"]
    if bad:
        raise ProblemError(f"--hard {', '.join(bad)}: not a cost a formulation can hold <= 1")
    if spec_objective(problem, dt):
        return [], list(dict.fromkeys([*objective, *hard_keys]))
    return objective, hard_keys


def _terms(problem, phi, omega, objective, hard_keys, basis, levels=None, spec_rows=None):
    """The cones on the grid: objective costs ``<= gamma``, hard ones ``<= 1``.

    ``levels`` maps a hard key to the level it is held at (default
    :data:`qdesign.core.cone.HARD_LEVEL`).
    """
    terms = _terms_at_one(problem, phi, omega, objective, hard_keys, basis, spec_rows)
    levels = levels or {}
    return [dataclasses.replace(t, level=levels[t.name]) if t.hard and t.name in levels
            else t for t in terms]


def _terms_at_one(problem, phi, omega, objective, hard_keys, basis, spec_rows=None):
    costs = costs_for(problem)
    terms = [costs[k].term(problem, phi, omega, False) for k in objective]
    for k in hard_keys:
        c = costs[k]
        if c.is_data:  # measured costs live on their own frequencies, not on the grid
            w, m = c.points(problem, basis.dt)
            keep = np.abs(m) > 1e-12 * max(1.0, float(np.max(np.abs(m), initial=0.0)))
            if basis.dt:
                below = w <= np.pi / basis.dt
                if not np.any(below):  # nothing to impose the condition on: refused
                    ms = next(x for x in problem.measurements if f"rs:{x.name}" == k)
                    raise ProblemError(nyquist_refusal(ms, basis.dt))
                keep &= below
            if not np.any(keep):  # a measurement equal to P_n: |Delta Q| = 0 holds for any Q
                continue
            terms.append(c.term(problem, basis.evaluate(w), w, True, dt=basis.dt).select(
                np.flatnonzero(keep)))
        else:
            terms.append(c.term(problem, phi, omega, True, dt=basis.dt))
    # the [specs] of a design in z: samples of a step response and a noise rms, exact cones;
    # a disk margin on every loop, exact on the DOB's own model and a half plane elsewhere
    disk = disk_terms(problem, basis)
    if spec_rows is not None:  # a score: the disk on a thinned grid too
        disk = [t.select(np.unique(np.linspace(0, t.n_points - 1, 4 * spec_rows).astype(int)))
                for t in disk]
    return terms + spec_terms(problem, basis, spec_rows) + disk


def _held_eq35_reason(problem, hard_keys, dt, minimised) -> str | None:
    """Why eq. (35), held at most 1 under a ``[specs]`` objective, admits no Q in z.

    Its certified infimum over every admissible Q_d
    (:func:`qdesign.routes.bound_z.discrete_lower_bound`, the weights alone) is a lower bound under
    any further constraint: above 1, no Q meets the weights, whatever the spec minimised.
    """
    if not (minimised and dt and "eq35" in hard_keys):
        return None
    try:
        lb = discrete_lower_bound(problem, dt)
    except QDesignError:
        return None
    if lb.lo <= 1.0:
        return None
    return (f"eq35 is held at most 1 under the [specs] objective {minimised}, but its certified "
            f"infimum over every Q_d at dt = {dt:g} s is {lb.lo:.6g} > 1 (qdesign.routes.bound_z): "
            "no Q meets the weights; relax them or leave the objective out")


def _own_points(name: str, costs) -> bool:
    """A term on points of its own (data, time samples), never thinned by the exchange."""
    return name not in costs or costs[name].is_data


def _infeasibility_reason(problem, hard_keys) -> str | None:
    """A hard constraint that no strictly proper Q can meet, from the asymptotes."""
    costs = costs_for(problem)
    for k in hard_keys:
        if costs[k].infeasible is not None:
            reason = costs[k].infeasible(problem)
            if reason:
                return reason
    return None


class GridSOCP:
    """The grid SOCP of one basis on one grid, kept for fast re-solves with new weights.

    The basis is evaluated and orthonormalised once; :meth:`solve` only re-evaluates the
    weights, re-assembles the cones and calls the same solve path as :func:`design_socp`
    (with its retry). This is the tool for sweeps over weight parameters; its results are
    grid values, not certificates (certify a chosen design with :func:`qdesign.certify` or
    re-run :func:`design_socp`).

    Parameters
    ----------
    problem : Problem
    basis : qdesign.routes.basis.Basis
    omega : array_like
        Grid in rad/s.
    formulation, hard, q0 : as in :func:`design_socp`.
    options : SocpOptions, optional

    Examples
    --------
    >>> from qdesign import load_problem
    >>> p = load_problem("paper")
    >>> g = GridSOCP(p, make_basis(p), np.logspace(-3, 7, 200))
    >>> round(g.solve().gamma, 3)
    5.051
    """

    def __init__(self, problem, basis, omega, formulation: str = "eq35", hard=(), q0=False,
                 options: SocpOptions | None = None, spec_rows: int | None = None):
        self.problem, self.basis = problem, basis
        self.spec_rows = spec_rows  # at most this many samples of a step spec (a score)
        self.options = options or problem.options.socp
        self.omega = np.asarray(omega, float)
        self.objective, self.hard_keys = _plan(problem, formulation, hard, basis.dt)
        self.phi = basis.evaluate(self.omega)
        self.T, self.keep = orthonormalize(self.phi)
        self.equalities = list(basis.equalities) + ([(basis.dc_row(), 1.0)] if q0 else [])

    def solve(self, **weights):
        """Solve with some weights replaced (``W_PD=..., W_MD=...`` as transfer functions).

        Returns
        -------
        qdesign.routes.solvers.SOCPResult
        """
        return self.solve_terms(self.terms(**weights))

    def terms(self, **weights):
        """The grid's cones (:class:`qdesign.core.cone.Term`), with some weights replaced."""
        problem = self.problem
        if weights:
            unknown = set(weights) - set(problem.weights)
            if unknown:
                raise ProblemError(f"unknown weights: {', '.join(sorted(unknown))}")
            problem = dataclasses.replace(problem, weights={**problem.weights, **weights})
        return _terms(problem, self.phi, self.omega, self.objective, self.hard_keys,
                      self.basis, spec_rows=self.spec_rows)

    def solve_terms(self, terms, retry: bool = True):
        """One solve of ``terms`` (all of :meth:`terms` or a selection of their points)."""
        with blas_threads():
            return solve(terms, self.basis.size, T=self.T, keep=self.keep,
                         equalities=self.equalities, solver_options=self.options.solver_options,
                         backend=self.options.backend, retry=retry)


def realize(b, theta):
    """Q of the coefficients ``theta``, with a basis' equalities held exactly.

    A fixed-pole basis holds the relative degree by equalities, which the solver meets only to
    its accuracy: the coefficients are projected onto them, and the spurious zeros near
    infinity that rounding leaves are dropped (the realisation then has the relative degree
    structurally; the certificate is of this Q).
    """
    if not b.equalities:
        return b.realize(theta)

    E = np.array([row for row, _ in b.equalities])
    v = np.array([val for _, val in b.equalities])
    theta = theta - E.T @ np.linalg.lstsq(E @ E.T, E @ theta - v, rcond=None)[0]
    Q = b.realize(theta)
    z, p, _ = zpk_data(Q)
    r = b.relative_degree
    keep = np.sort_complex(z[np.argsort(np.abs(z))[:max(p.size - r, 0)]]) if z.size else z
    gain = float((Q.C @ np.linalg.matrix_power(Q.A, r - 1) @ Q.B)[0, 0])
    return zpk_to_ss(keep, p, gain)


DISCRETE_POINTS_PER_COEF = 16


def _design_grid(problem, b, n_grid, size=None):
    """The initial grid: the problem's band, widened to the basis' poles (or to Nyquist).

    ``size`` (default the basis') sets the uniform part of a grid in z: the number of
    coefficients the Q designed on it has.
    """
    lo, hi = band_rad_s(problem)
    if b.dt:
        hi = np.pi / b.dt
        lo = min(lo, hi / 1e6)
        # a discrete Q of n coefficients varies on the scale pi / (n dt) all the way to
        # Nyquist, where a log grid is sparse: a uniform grid of DISCRETE_POINTS_PER_COEF
        # points per coefficient keeps the certified bound near the grid value from the start
        n = DISCRETE_POINTS_PER_COEF * (b.size if size is None else size)
        uniform = np.linspace(hi / n, hi, n)
        return np.union1d(log_grid(lo, hi, n_grid), uniform), lo, hi
    else:
        p = np.abs(b.poles[np.abs(b.poles) > 0])
        if p.size:
            lo, hi = min(lo, p.min() / 100), max(hi, p.max() * 100)
    return log_grid(lo, hi, n_grid), lo, hi


def _check_certified(certs, objective, hard_keys, gamma, tol, costs):
    """Costs whose certificate exceeds the grid value beyond ``tol`` (objective) or 1 (hard).

    A hard cost is held at :data:`qdesign.core.cone.HARD_LEVEL` on the grid; above 1 off it, the
    grid is refined (a condition above 1 is never called met).
    """
    def cert_of(k):
        return certs[costs[k].certified_by or k]

    excess = [k for k in objective if cert_of(k).norm > gamma * (1 + tol)]
    excess += [k for k in hard_keys if cert_of(k).norm > 1.0]
    return excess


def _solve_on(problem, b, omega, objective, hard_keys, eqs, opt, levels=None):
    """One SOCP on the grid ``omega``; returns the result and the basis on the grid."""
    phi = b.evaluate(omega)
    terms = _terms(problem, phi, omega, objective, hard_keys, b, levels)
    T, keep = orthonormalize(phi)
    return solve(terms, b.size, T=T, keep=keep, equalities=eqs,
                 solver_options=opt.solver_options, backend=opt.backend), phi


def _peaks_of(ratio, mask):
    """Indices of the local maxima of ``ratio`` among the points of ``mask``."""
    r = np.where(mask, ratio, -np.inf)
    left = np.concatenate([[-np.inf], r[:-1]])
    right = np.concatenate([r[1:], [-np.inf]])
    return np.flatnonzero(mask & (r >= left) & (r >= right))


def _exchange_solve(problem, b, omega, objective, hard_keys, eqs, opt, step, levels=None):
    """The exchange (active-set) scheme: solve on a subset of the grid, add its violated peaks.

    The basis is evaluated and orthonormalised once on the full grid; each round solves on
    the working sets only (the cost of an interior-point iteration grows with the number of
    cones), then adds every local maximum of the violation on the full grid with its two
    neighbours. Each cost keeps a working set of its own: the points that bind one plant's
    condition are not the points that bind eq. (35), and a set shared by every cost would
    carry each cost's cones at every other cost's peaks (with ten ``[[plants]]``, ten times
    the cones). The loop ends when no point of the full grid exceeds the working sets' gamma
    by more than ``opt.exchange_rtol``: since the working sets' optimum is at most the full
    grid's, the full grid's optimum is then bracketed that tightly.
    """
    phi = b.evaluate(omega)
    terms = _terms(problem, phi, omega, objective, hard_keys, b, levels)
    T, keep = orthonormalize(phi)
    costs = costs_for(problem)
    # an optimum of k coefficients is pinned by at most k + 1 active points: start with that
    # many (at least an eighth of exchange_min_points), spread over the grid; a hard
    # condition starts from k + 1 points of its own and gains its peaks as they appear. The
    # samples of a step spec (td:step) are exchanged the same way, on their own points.
    full = {t.name: t for t in terms if t.name in (STEP, DISK)}
    sizes = {t.name: t.n_points for t in terms}
    start = min(omega.size, max(opt.exchange_min_points // 8, len(keep) + 1))
    gridded = [t.name for t in terms if not _own_points(t.name, costs) or t.name in full]
    working = {k: np.unique(np.linspace(0, sizes[k] - 1, min(sizes[k], start if k in objective
                                                             else len(keep) + 1)).astype(int))
               for k in gridded}

    def solve_on(retry, after=None):
        sub = [t.select(working[t.name]) if t.name in working else t for t in terms]
        return solve(sub, b.size, T=T, keep=keep, equalities=eqs,
                     solver_options=opt.solver_options, backend=opt.backend, retry=retry,
                     after=after)

    def ratios_of(res):
        """Each exchanged cost's ratio to its level on its full set of points."""
        q = phi @ res.theta
        return {k: (term_values(full[k], res.theta) / (full[k].level if full[k].hard else
                                                        res.gamma) if k in full else
                    costs[k].on_grid(problem, q, omega, b.dt) / (res.gamma if k in objective
                                                           else 1.0)) for k in gridded}

    res = None
    for rounds in range(1, 51):
        res = solve_on(retry=False)
        step["exchange_rounds"] = rounds
        step["working_points"] = int(sum(working[k].size for k in working))
        if res.status not in SOLUTION_PRESENT:
            res = solve_on(retry=True, after=res)  # the full solve path before giving up
        if res.status not in SOLUTION_PRESENT and len({w.size for w in working.values()}) > 1:
            # sets of very different sizes can leave the interior point method without
            # progress (ten [[plants]] on a 26 kHz axis): every cost on the union of them
            # (the grid's costs only: a step's samples and the disk's points are their own)
            grid_keys = [k for k in working if k not in full]
            shared = np.unique(np.concatenate([working[k] for k in grid_keys]
                                              or [np.zeros(0, int)]))
            working = {k: shared if k in grid_keys else v for k, v in working.items()}
            step["exchange_shared_sets"] = True
            res = solve_on(retry=True)
        if res.status not in SOLUTION_PRESENT:
            break
        ratios = ratios_of(res)
        step["exchange_excess"] = float(max(r.max() for r in ratios.values()) - 1.0) \
            if ratios else -1.0
        grown = False
        for k, ratio in ratios.items():
            viol = ratio > 1.0
            viol[working[k]] = False
            if not np.any(ratio[viol] > 1.0 + opt.exchange_rtol):
                continue
            grown = True
            # every violated peak goes in (not only those beyond the tolerance): fewer rounds
            idx = _peaks_of(ratio, viol)
            add = np.unique(np.clip(np.concatenate([idx - 1, idx, idx + 1]), 0, sizes[k] - 1))
            working[k] = np.union1d(working[k], add)
        step["exchange_converged"] = not grown
        if not grown:
            if res.status != OPTIMAL:  # an inaccurate last round gets the retry it skipped
                again = solve_on(retry=True, after=res)
                # the retry solves the working sets only: its optimum can sit elsewhere and
                # break the full grid (a step spec's samples did, by 70%): kept only if not
                if again.status in SOLUTION_PRESENT and all(
                        r.max(initial=0.0) <= 1.0 + opt.exchange_rtol
                        for r in ratios_of(again).values()):
                    res = again
                else:
                    step["exchange_retry_kept_last"] = True
            break
    return res


def _finish(problem, b, res, certs, objective, hard_keys, opt, info, t0):
    """The Design, its status earned from the certified numbers."""
    costs = costs_for(problem)
    bound = info.pop("_bound")
    elapsed = time.perf_counter() - t0
    if not all(c.stable for c in certs.values()):
        info["error"] = "the realised Q is unstable"
        return Design(problem.name, "socp", UNSTABLE, None, res.gamma, None, bound,
                      solve_time_s=elapsed, info=info, problem_data=problem.data)
    Q = info.pop("_Q")
    v = max(certs[k].norm for k in objective) if objective else None
    minimised = spec_objective(problem, b.dt)
    if minimised:  # certified on the shipped filters in the loop that runs (loopcheck)
        info["objective_grid_value"] = res.gamma
    certified = all(c.certified for c in certs.values())
    info["certificates"] = {k: c.to_dict() for k, c in certs.items()}
    for k, c in certs.items():
        if c.note and c.method not in ("bound",):
            info["notes"].append(f"{k}: {c.note}")
    info["grid_gap"] = v / res.gamma - 1.0 if (v is not None and res.gamma) else None
    excess = _check_certified(certs, objective, hard_keys, res.gamma or np.inf, opt.tol, costs)
    violated = [k for k in hard_keys if certs[costs[k].certified_by or k].norm > 1.0]
    info["within_tolerance"] = not excess
    status = res.status
    if violated:
        status = VIOLATED
        info["status_reason"] = ", ".join(
            f"{k} = {certs[costs[k].certified_by or k].norm:.6g} > 1" for k in violated)
    elif not certified:
        status = UNCERTIFIED
        info["status_reason"] = "a reported cost is a grid value, not certified: " + ", ".join(
            k for k, c in certs.items() if not c.certified)
    elif excess:
        status = INACCURATE
        info["status_reason"] = (f"certified value exceeds the grid value by more than "
                                 f"{opt.tol:g} after {info['n_iterations']} refinements"
                                 + (f" (the next refinement failed: "
                                    f"{info['refinement_failed']}; the Q of the last round "
                                    "is returned, certified)"
                                    if info.get("refinement_failed") else ""))
    elif status == INACCURATE:
        info["status_reason"] = ("the solver ended inaccurate (Clarabel 'AlmostSolved'); the "
                                 "returned Q is certified all the same")
    if v is None and not minimised:
        v = max(certs[k].norm for k in hard_keys)
    if bound and certified and v is not None and v < bound * (1.0 - BOUND_CONTRADICTED_RTOL):
        # a certified cost below the lower bound proves the bound wrong: the bound in z's
        # steps 2-3 are exact mathematics in floating point, and a fit whose denominator was of
        # higher degree once gave 0.7675 on dc_motor, above designs certified at 0.7043
        info["bound"] = (f"no bound: the lower bound {bound:.9g} lies above this design's "
                         f"certified {v:.9g}, so it is wrong (its floating-point step failed); "
                         "none is reported")
        info["notes"].append(info["bound"])
        bound = None
    return Design(
        problem=problem.name, method="socp", status=status, Q=Q, gamma=res.gamma,
        verified_gamma=v, gamma_lower_bound=bound,
        constraints={k: c.norm for k, c in certs.items()}, stable=is_stable(Q),
        relative_degree=relative_degree(Q), solve_time_s=time.perf_counter() - t0, info=info,
        certified=certified, problem_data=problem.data,
    )


@checks_loop
def design_socp(problem, *, basis: str | None = None, order: int | None = None,
                dt: float | None = None, continuous: bool = False, formulation: str = "eq35",
                hard=(), q0: bool = False,
                n_grid: int | None = None, tol: float | None = None,
                max_iter: int | None = None, pole: float | None = None, solver_options=None,
                backend: str | None = None, gap: float | None = None,
                options: SocpOptions | None = None) -> Design:
    """Design Q as a basis expansion by an SOCP on a frequency grid, certified off the grid.

    Parameters
    ----------
    problem : Problem
    basis : str, optional
        ``poles``, ``laguerre``, ``laguerre_fir``, ``nehari``, ``kautz`` or ``fir`` (see
        :func:`make_basis`). Default for a design in z: ``nehari`` (:data:`OPTIMUM_BASIS`,
        the discrete optimum's poles and 8 Laguerre functions) where the bound in z applies
        (eq. (35) alone), else ``laguerre`` (:data:`DEFAULT_DISCRETE_BASIS`); ``poles`` for a
        continuous one (``laguerre`` when the problem has measurements).
    order : int, optional
        Number of basis functions.
    dt : float, optional
        Sample time (s) of a design in z (default: the problem's ``[loop] dt_s``, when it
        states one). The Q returned is the ``Q_d`` the sampled DOB runs, with the structure
        of :func:`qdesign.core.discrete.loop_model`; every cost is certified by a rigorous bound
        up to Nyquist against the continuous weights.
    continuous : bool
        Design a continuous Q even when the problem has a sample time (today's route; its
        Q is sampled by :func:`qdesign.core.discrete.dob_filters` when it runs).
    formulation : str
        One of :data:`FORMULATIONS`: ``eq35`` (default, the problem the paper solves with
        hinfsyn), ``separate``, ``closed_loop`` or ``pointwise``.
    hard : iterable of str
        Costs to hold as ``<= 1`` instead of ``<= gamma`` (or in addition to the objective).
    q0 : bool
        Impose ``Q(0) = 1`` (exact rejection of a constant disturbance).
    n_grid, tol, max_iter, solver_options, backend :
        Override the fields of ``options`` (:class:`qdesign.core.options.SocpOptions`).
    pole : float, optional
        Laguerre / Kautz pole (rad/s).
    gap : float, optional
        Refine the basis order (doubling) and the certificate tolerance until the certified
        gap to the eq. (35) lower bound is below ``gap``, or say why it stops.
    options : SocpOptions, optional
        Default: the problem's ``[design.socp]``.

    Returns
    -------
    Design
        ``gamma`` is the grid optimum, ``verified_gamma`` the certified value of the
        objective's costs for the Q returned (the largest of them).

    Raises
    ------
    ProblemError
        On a bad argument (order, grid size, tolerance, iteration count, basis, formulation,
        a hard cost the problem cannot have).

    See Also
    --------
    qdesign.routes.loworder.design_low_order : a certified Q of at most K states on this route.

    Notes
    -----
    Eq. (35) pointwise: ``||[W_PD (1 - Phi theta); W_MD Phi theta](j omega_i)|| <= gamma``.
    The robust-stability condition of the loop ``1 + Delta Q`` of eq. (17) with
    ``|Delta| <= |W_T|`` is ``||W_T Q|| < 1`` by the small-gain theorem; eq. (18) prints
    ``Q^-1``, which is not it. It is imposed whenever the problem has ``W_T``; each extra
    plant ``P_i`` adds ``|Delta_i Q| <= 1`` with ``Delta_i = P_i/P_n - 1`` on the grid, and
    each measurement the same at its own frequencies.

    Examples
    --------
    >>> from qdesign import load_problem
    >>> d = design_socp(load_problem("paper"))  # in z at the paper's 1 kHz
    >>> d.stable, round(d.verified_gamma, 2), d.certified, d.dt
    (True, 5.37, True, 0.001)
    >>> round(design_socp(load_problem("paper"), continuous=True).verified_gamma, 2)
    5.05
    """
    opt = options_of(options, SocpOptions, problem.options.socp).with_(
        grid_points=n_grid, tol=tol, max_iter=max_iter, backend=backend,
        solver_options=solver_options)
    dt, basis = design_domain(problem, dt, continuous, basis, formulation=formulation,
                              hard=hard, q0=q0)
    if dt and problem.specs is not None and problem.specs.objective_key == Q_POLES:
        if gap is not None:
            raise ProblemError("[specs] objective = 'q_poles' searches the basis poles; "
                               "--gap does not apply to it")
        with blas_threads():
            return _q_poles_search(problem, basis, order, dt, formulation, tuple(hard), q0,
                                   pole, opt)
    if gap is not None:
        gap = check_positive(gap, "gap", upper=1.0)
        with blas_threads():
            return _refine_to_gap(problem, gap, basis, order, dt, formulation, tuple(hard), q0,
                                  pole, opt)
    with blas_threads():
        b = make_basis(problem, basis, order, dt, pole, opt)
        d = design_on_basis(problem, b, formulation=formulation, hard=tuple(hard), q0=q0,
                            options=opt)
        if b.family == "nehari" and not (d.status == OPTIMAL and d.certified):
            plain = DEFAULT_DISCRETE_BASIS if dt else "poles"
            other = design_on_basis(problem, make_basis(problem, plain, order, dt, pole, opt),
                                    formulation=formulation, hard=tuple(hard), q0=q0,
                                    options=opt)
            d = _better(d, other)  # the lower certified cost, whatever the statuses
        return d


def _rank(d):
    """Sort key of a design: a certified Q first, then the lower certified cost.

    Not the status: a certified Q whose solver ended ``optimal_inaccurate`` is as certified as
    an ``optimal`` one (rd2_resonant_weight on the optimum's poles: 0.5000005, against the
    fixed poles' optimal 0.5000244), and which of the two a solver ends with moves between
    machines; the kept design's status says what its own solver did.
    """
    value = d.verified_gamma if d.verified_gamma is not None else math.inf
    return (not (d.certified and d.Q is not None and d.status in SOLUTION_PRESENT), value)


def _better(first, second):
    """The better of a design on the optimum's poles and one on the plain basis, with a note."""
    keep, drop = (first, second) if _rank(first) <= _rank(second) else (second, first)
    g = f"{drop.verified_gamma:.9g}" if drop.verified_gamma is not None else "no Q"
    keep.info.setdefault("notes", []).append(
        f"the design on the {first.info.get('basis')} basis ended {first.status}: the "
        f"{second.info.get('basis')} basis was designed too, and the {keep.info.get('basis')} "
        f"one kept (the other: {drop.status}, {g})")
    return keep


# the q_poles objective's search ends when its bracket of basis poles is this narrow; its
# fastest probe puts the pole at this fraction of Nyquist (z = e^-3.1: nearly an FIR)
Q_POLES_SEARCH_RTOL = 0.01
Q_POLES_FASTEST_NYQUIST = 0.99


def _q_poles_search(problem, basis, order, dt, formulation, hard, q0, pole, opt) -> Design:
    """``[specs] objective = "q_poles"``: the fastest Q's poles the problem's other specs admit.

    Q's poles are the basis poles: a Laguerre pole ``a`` (rad/s) is Q's slowest mode, time
    constant ``1 / a`` (a Kautz pair's ``1 / (zeta a)``). The search starts from the design
    with the file's ``[specs.q_poles]`` as a constraint (its pole chosen as the route
    chooses it, no slower than the spec allows) and bisects, in log, the pole between it and
    :data:`Q_POLES_FASTEST_NYQUIST` of Nyquist, each probe a full design on a basis with that
    pole; a probe admits its pole when its Q is admissible and the formulation's objective is
    certified at most 1 (the SOCP holding the other specs). The probe with the fastest admitted
    pole is returned, its objective ``td:q_poles``: the certified slowest time constant of its
    shipped sections over ``time_constant_max_s`` (set by the loop check; a damping asked is held by
    the basis). Between the probes' poles eq. (35) is assumed to rise with the pole (one
    valley): what is returned is admitted and certified either way.
    """
    spec = problem.specs.q_poles
    p = dataclasses.replace(problem, specs=dataclasses.replace(problem.specs, objective=None))
    tried = []

    def admitted(d):
        return d.Q is not None and d.status in SOLUTION_PRESENT and d.certified and \
            d.verified_gamma is not None and d.verified_gamma <= 1.0

    def probe(a):
        d = design_on_basis(p, make_basis(p, family, order, dt, a, opt),
                            formulation=formulation, hard=hard, q0=q0, options=opt)
        tried.append((a, d.verified_gamma if d.Q is not None else None))
        return d

    t0 = time.perf_counter()
    b0 = make_basis(p, basis, order, dt, pole, opt)
    family = b0.family
    if family not in ("laguerre", "laguerre_fir", "kautz"):
        raise ProblemError(f"[specs] objective = 'q_poles' moves the basis pole; the {family} "
                           "basis has none to move (use laguerre, laguerre_fir or kautz)")
    lo = pole if pole is not None else auto_pole(p, family, dt, opt)
    zeta = opt.kautz_zeta if family == "kautz" else 1.0
    best = design_on_basis(p, b0, formulation=formulation, hard=hard, q0=q0, options=opt)
    tried.append((lo, best.verified_gamma if best.Q is not None else None))
    if not admitted(best):  # the file's own spec admits no Q: that design says why
        return _tag_q_poles(best, None, tried, t0)
    hi = Q_POLES_FASTEST_NYQUIST * np.pi / dt
    if hi > lo:
        d = probe(hi)
        if admitted(d):
            best, lo = d, hi
        else:
            while hi / lo > 1.0 + Q_POLES_SEARCH_RTOL:
                mid = math.sqrt(lo * hi)
                d = probe(mid)
                if admitted(d):
                    best, lo = d, mid
                else:
                    hi = mid
    # the design side's value: the pole's time constant over the spec's
    return _tag_q_poles(best, 1.0 / (zeta * lo) / spec.time_constant_max_s, tried, t0)


def _tag_q_poles(d: Design, value, tried: list, t0: float) -> Design:
    """The search's design with its objective ``td:q_poles`` and how the search went."""
    info = dict(d.info)
    info["objective"] = [Q_POLES]
    info["q_poles_search"] = [{"pole_rad_s": a, "verified_gamma": g} for a, g in tried]
    info["notes"] = [*info.get("notes", []), (
        f"[specs] objective q_poles: {len(tried)} designs bisecting the basis pole, the fastest "
        f"admitted at {max(a for a, g in tried if g is not None and g <= 1.0):.6g} rad/s"
        if value is not None else "[specs] objective q_poles: no Q admitted with the file's "
        "[specs.q_poles] itself (its design below)") + "; no bound applies to this objective"]
    return dataclasses.replace(d, gamma=value, gamma_lower_bound=None, info=info,
                               solve_time_s=time.perf_counter() - t0)


# a certified cost this far below the lower bound contradicts it (the bound in z decides its
# levels to 1e-7: bound_z.DECIDE_MARGIN)
BOUND_CONTRADICTED_RTOL = 1e-7

# A design in z whose Nyquist lies this far above the problem's fastest corner has its
# basis poles crowded at z = 1 and a certificate over [0, Nyquist] that needs ever more
# intervals: on the paper, Nyquist at 63x designs in 2 s, at 157x in 67 s (inaccurate), at
# 3142x (dt = 1e-6 s) in 200 s with a certified eq. (35) of 17908. Every problem file of the
# repository lies below 32x.
MAX_NYQUIST_RATIO = 100.0
# a hard cost certified above 1 by less than this is held lower by its excess in the next
# round (beyond it the excess is the grid's resolution, which refining the grid removes)
HARD_TIGHTEN_MAX = 1e-3


def design_domain(problem, dt=None, continuous: bool = False, basis: str | None = None, *,
                  formulation: str = "eq35", hard=(), q0: bool = False):
    """``(dt, basis)`` of a socp design: in z at the problem's sample time unless continuous.

    The default basis in z is :data:`OPTIMUM_BASIS` where the bound in z applies to the design
    (eq. (35) alone: ``formulation``, ``hard``, ``q0`` and the problem's conditions and
    ``[specs]`` decide it), else :data:`DEFAULT_DISCRETE_BASIS`.

    Raises
    ------
    ProblemError
        On ``dt`` together with ``continuous``, a continuous basis asked for in z, or a
        ``dt`` whose Nyquist is more than :data:`MAX_NYQUIST_RATIO` times the problem's
        fastest corner.
    """
    if continuous and dt is not None:
        raise ProblemError("--dt and --continuous contradict each other")
    if dt is None and not continuous:
        dt = problem.loop_dt_s
    if dt is not None:
        dt = check_positive(dt, "dt", upper=10.0)
        fast = float(characteristic_frequencies(
            problem.plant, problem.controller, problem.pseudo_plant, problem.open_loop,
            *problem.weights.values()).max(initial=0.0))
        if fast > 0 and np.pi / dt > MAX_NYQUIST_RATIO * fast:
            raise ProblemError(
                f"dt = {dt:g} s puts Nyquist ({0.5 / dt:.4g} Hz) {np.pi / dt / fast:.0f}x above "
                f"the problem's fastest corner ({fast / (2 * np.pi):.4g} Hz); a design in z is "
                f"supported to {MAX_NYQUIST_RATIO:g}x (dt >= "
                f"{np.pi / (MAX_NYQUIST_RATIO * fast):.2g} s): give a larger dt (--dt or [loop] "
                "dt_s), or --continuous")
    if basis is None:
        # continuous: the fixed poles, except with measured data, whose resonances need
        # notches the fixed poles shape poorly (on measured_axis without its dt, 1.5% above
        # an independent 60-function SOCP; Laguerre 0.5%)
        if _bound_applies(problem, formulation, hard, q0, dt):
            basis = OPTIMUM_BASIS
        elif dt is not None:
            basis = DEFAULT_DISCRETE_BASIS
        else:
            basis = "laguerre" if problem.measurements else "poles"
    elif basis == "poles" and dt is not None:
        raise ProblemError(f"the poles basis is continuous and this design is in z at dt = "
                           f"{dt:g} s (the problem's [loop] dt_s or --dt); add --continuous "
                           "for a continuous design")
    return dt, basis


def _bound_applies(problem, formulation, hard, q0, dt) -> bool:
    """Whether the bound in z judges this design (as :func:`_design_once` asks it)."""
    if formulation not in FORMULATIONS:
        return False  # refused with its message by the design itself
    try:
        objective, hard_keys = _plan(problem, formulation, tuple(hard), dt)
    except QDesignError:
        return False
    minimised = spec_objective(problem, dt)
    own = [k for k in hard_keys if not costs_for(problem)[k].condition]
    return bound_applies(problem, [minimised] if minimised else objective,
                         own + (["q0"] if q0 else []), dt) is None


# --gap stops before a round that would end past this (s); the round at twice the order is
# predicted from the last one (an interior-point iteration grows with the coefficients squared)
GAP_TIME_LIMIT_S = 300.0
GAP_ROUND_GROWTH = 3.0
# where a design in z misses the target gap, --gap first tightens its bound: the weights' fit
# of these degrees in turn (qdesign.routes.bound_z.discrete_lower_bound's fit_order; the
# default is FIT_ORDER = 16). On the paper / dc_motor / the belt axis the bound rises by
# 3.2e-6 / 1.1e-5 / 1.5e-5 (relative) with degree 24, 4.1e-6 / 1.3e-5 / 1.6e-5 with 28; the
# certificates take 0.6-1.3 s and 2-5 s
GAP_FIT_ORDERS = (24, 28)
# and where Q_d carries a zero on the unit circle, the notch beside it at this radius
# (qdesign.routes.bound_z.notch_poles; SocpOptions.notch_radius is 0.975 by default): the
# double integrators reach 8.9e-6 / 9.8e-6 at the default order with it
GAP_NOTCH_RADIUS = 0.997
# a continuous design on the nehari basis misses it by its roll-off (rd3_triple_lag's infimum is
# an asymptote: 2.5e-5 at 100x the fastest fixed pole, 2.6e-6 at 1000x, 1.0e-6 at 1e4x): --gap
# raises the roll-off to this before it doubles the basis
GAP_NEHARI_ROLLOFF = 1e4


def _judged_by(d, lb):
    """The design judged by the bound in z ``lb``, where that is tighter and below its cost.

    A bound above the certified cost is wrong and is not used (as in :func:`design_on_basis`).
    """
    if lb is None or d.gamma_lower_bound is None or not d.certified or \
            not d.gamma_lower_bound < lb.lo <= d.verified_gamma * (1.0 - BOUND_CONTRADICTED_RTOL):
        return d
    return dataclasses.replace(d, gamma_lower_bound=lb.lo,
                               info={**d.info, "bound": lb.to_dict(), "_bound": lb.lo})


def _tightened(problem, d, target, fit_orders, lb):
    """``(d, fit_orders left, lb)``: tighter bounds in z until d is within ``target`` of one.

    Each bound of ``fit_orders`` (tried in turn) is a certified lower bound of its own, step 1
    certified in Arb for that fit; ``lb`` is the tightest so far, which later rounds are
    judged by too.
    """
    bound = d.info.get("bound")
    if not (d.dt and isinstance(bound, dict) and bound.get("kind") == "nehari-z"):
        return d, fit_orders, lb
    d = _judged_by(d, lb)
    while d.gap is not None and d.gap > target and fit_orders:
        k, fit_orders = fit_orders[0], fit_orders[1:]
        try:
            new = discrete_lower_bound(problem, d.dt, fit_order=k)
        except QDesignError as exc:
            d.info.setdefault("notes", []).append(f"the bound with a fit of degree {k} failed: "
                                                  f"{' '.join(str(exc).split())}")
            continue
        if lb is None or new.lo > lb.lo:
            lb = new
        d = _judged_by(d, lb)
    return d, fit_orders, lb


def _refine_to_gap(problem, gap, basis, order, dt, formulation, hard, q0, pole, opt):
    """Double the order and tighten the tolerance until the certified gap is below ``gap``.

    Stops, with the reason in the notes and ``info["gap_refinement"]["reached"] = False``,
    when the gap cannot be measured, a round fails, doubling no longer helps, or the next
    round would pass :data:`MAX_ORDER` or :data:`GAP_TIME_LIMIT_S` (predicted from the last
    round's time, so the limit holds rather than being checked after the fact).
    """
    t0 = time.perf_counter()
    n = default_order(basis, dt) if order is None else order
    opt = opt.with_(tol=min(opt.tol, gap / 4))
    rounds, d, reached, fits, lb = [], None, False, GAP_FIT_ORDERS, None
    while True:
        t_round = time.perf_counter()
        d = design_on_basis(problem, make_basis(problem, basis, n, dt, pole, opt),
                            formulation=formulation, hard=hard, q0=q0, options=opt)
        t_round = time.perf_counter() - t_round  # the design's: the next is predicted from it
        sharpen = d.info.get("basis") == "nehari" and (
            opt.notch_radius < GAP_NOTCH_RADIUS and notch_poles(problem, dt).size > 0 if dt
            else opt.nehari_rolloff < GAP_NEHARI_ROLLOFF)
        if not (sharpen and d.gap is not None and d.gap > gap):  # a sharper notch first
            d, fits, lb = _tightened(problem, d, gap, fits, lb)
        rounds.append({"order": n, "status": d.status, "verified_gamma": d.verified_gamma,
                       "gap": d.gap, "time_s": t_round, "bound": d.gamma_lower_bound,
                       "notch_radius": opt.notch_radius, "nehari_rolloff": opt.nehari_rolloff,
                       "bound_fit_order": (d.info["bound"].get("fit_order")
                                           if isinstance(d.info.get("bound"), dict) else None)})
        elapsed = time.perf_counter() - t0
        why = None
        if d.gamma_lower_bound is None:
            why = f"{d.info.get('bound', 'no bound applies')}: the gap cannot be measured"
        elif d.status not in SOLUTION_PRESENT:
            why = f"the order-{n} design failed ({d.status})"
        elif d.gap is not None and d.gap <= gap:
            reached = True
            break
        elif sharpen and elapsed + t_round <= GAP_TIME_LIMIT_S:
            # the same order with the notch sharpened (in z) or the roll-off raised, before a
            # tighter bound or a basis twice as large (a round of the same size: its time)
            if dt:
                opt = opt.with_(notch_radius=GAP_NOTCH_RADIUS)
                rounds[-1]["next"] = f"notch radius {GAP_NOTCH_RADIUS:g}"
            else:
                opt = opt.with_(nehari_rolloff=GAP_NEHARI_ROLLOFF)
                rounds[-1]["next"] = f"roll-off {GAP_NEHARI_ROLLOFF:g}"
            continue
        elif 2 * n > max_order(basis):
            why = (f"target gap {gap:g} not reached: stopped at order {n}, gap {d.gap:.3g}; "
                   f"twice the order would pass the order limit {max_order(basis)}")
        elif elapsed + GAP_ROUND_GROWTH * t_round > GAP_TIME_LIMIT_S:
            why = (f"target gap {gap:g} not reached: stopped at order {n}, gap {d.gap:.3g}, "
                   f"after {elapsed:.0f} s; the round at order {2 * n} would end past the "
                   f"{GAP_TIME_LIMIT_S:.0f} s limit")
        elif len(rounds) > 1 and rounds[-2]["verified_gamma"] is not None and \
                d.verified_gamma >= rounds[-2]["verified_gamma"] * (1 - gap / 10):
            why = (f"target gap {gap:g} not reached: stopped at order {n}, where doubling the "
                   f"basis no longer lowers the certified cost (gap {d.gap:.3g}); try another "
                   "basis or a grid option")
        if why:
            d.info.setdefault("notes", []).append(why)
            break
        n *= 2
    d.info["gap_refinement"] = {"target": gap, "reached": reached, "rounds": rounds,
                                "time_limit_s": GAP_TIME_LIMIT_S}
    return dataclasses.replace(d, solve_time_s=time.perf_counter() - t0)


def q_structure(problem, dt, X) -> dict:
    """The record of a Q designed in z: ``Q_d = z^-d B_u X`` (JSON-ready; see Design.discretize)."""
    m = loop_model(problem, dt)
    return {"dt_s": float(dt), "delay_samples": m.delay_samples,
            "zeros": [[float(z.real), float(z.imag)] for z in m.zeros],
            "x_ss": ss_to_dict(X), "doc": m.describe()}


# rounds of the Nyquist condition on data: the half plane moves to the last design until the
# objective improves by less than NYQUIST_RTOL
NYQUIST_ROUNDS = 8
NYQUIST_RTOL = 1e-3


def design_on_basis(problem, b, *, formulation: str = "eq35", hard=(), q0: bool = False,
                    options: SocpOptions | None = None, omega=None) -> Design:
    """The convex route on a given basis (see :func:`design_socp`): solve, certify, refine.

    ``omega`` replaces the initial grid (rad/s). With ``condition = "nyquist"`` measurements
    the design is iterated (Karimi's data-driven scheme): the first round keeps the loop's
    characteristic on the data in the half plane around the loop without the DOB, each next
    round around the last design's, while the certified objective improves by more than
    :data:`NYQUIST_RTOL` (at most :data:`NYQUIST_ROUNDS`); the best design whose conditions
    are certified on the data is returned, its rounds in ``info["nyquist_rounds"]``.
    """
    kw = dict(formulation=formulation, hard=hard, q0=q0, options=options, omega=omega)
    d = _design_once(problem, b, **kw)
    nyq = [m for m in problem.measurements if m.condition == "nyquist"]
    disk = bool(b.dt) and needs_rounds(problem, b.dt)
    if imposes_plants(problem, b.dt) and d.Q is not None and d.status in SOLUTION_PRESENT:
        return _plant_step_rounds(problem, b, d, kw, disk)
    if not (nyq or disk) or d.Q is None or d.status not in SOLUTION_PRESENT:
        return d
    def value(x):  # the certified objective; the grid's while a [specs] objective awaits
        return x.verified_gamma if x.verified_gamma is not None else x.gamma  # its judge

    best, rounds = d, [value(d)]
    for _ in range(NYQUIST_ROUNDS - 1):
        refs = {}
        for m in nyq:  # N / N_c of the best design so far at the points: the new centre
            _, g = costs_for(problem)[f"rs:{m.name}"].points(problem, b.dt)
            refs[m.name] = 1.0 + g * freqresp(best.Q, m.omega_rad_s)
        moved = dataclasses.replace(problem, measurements=tuple(
            dataclasses.replace(m, reference=refs[m.name]) if m.name in refs else m
            for m in problem.measurements))
        if disk:  # the disk margin's half planes: centred on the best design's N
            moved = with_references(moved, best.Q)
        nxt = _design_once(moved, b, **kw)
        rounds.append(value(nxt) if nxt.Q is not None else None)
        if nxt.Q is None or nxt.status not in SOLUTION_PRESENT or \
                value(nxt) > value(best) * (1 - NYQUIST_RTOL):
            break
        best = nxt
    best.info["nyquist_rounds"] = rounds
    what = " and ".join(filter(None, ["Nyquist condition on data" if nyq else "",
                                      "disk margin ([specs.margin])" if disk else ""]))
    best.info.setdefault("notes", []).append(
        f"{what}: {len(rounds)} round(s) of half planes, certified gamma "
        + " -> ".join(f"{g:.6g}" if g is not None else "-" for g in rounds))
    return best


# rounds of [specs.step] on the [[plants]]: each linearises the plants' step responses about
# the last round's Q, until they meet the band (to PLANT_STEP_RTOL) or stop improving
PLANT_STEP_ROUNDS = 6
PLANT_STEP_RTOL = 1e-6


def _plant_step_rounds(problem, b, d, kw, disk: bool) -> Design:
    """:func:`design_on_basis` with ``[specs.step]`` imposed on every ``[[plants]]`` entry.

    The first round imposes the nominal model's rows only; each next one adds each plant's
    response linearised about the last round's Q (:func:`qdesign.loop.timespec.plant_step_rows`,
    exact there), and the disk margin's half planes centred on it too. The first design whose
    plants meet the band at the samples is returned, else the one nearest to it; either is
    judged exactly on its shipped filters (the status says whether the spec is met).
    """
    def entry(x):
        return plant_step_ratio(problem, b, x.Q)

    best, ratio = d, entry(d)
    rounds, cur = [ratio], d
    for _ in range(PLANT_STEP_ROUNDS - 1):
        if rounds[-1] is not None and rounds[-1] <= 1.0 + PLANT_STEP_RTOL:
            break
        moved = with_step_reference(problem, cur.Q)
        if disk:
            moved = with_references(moved, cur.Q)
        nxt = _design_once(moved, b, **kw)
        if nxt.Q is None or nxt.status not in SOLUTION_PRESENT:
            rounds.append(None)
            break
        r = entry(nxt)
        rounds.append(r)
        if r < ratio:
            best, ratio = nxt, r
        if r > rounds[-2] * (1 - 1e-3) and r > 1.0 + PLANT_STEP_RTOL:
            break  # the rounds no longer bring the plants in
        cur = nxt
    best.info["plant_step_rounds"] = rounds
    best.info.setdefault("notes", []).append(
        f"[specs.step] on the [[plants]]: {len(rounds)} round(s) of linearisation, the plants' "
        "worst band ratio at the samples " +
        " -> ".join(f"{r:.6g}" if r is not None else "-" for r in rounds))
    return best


def _round_dob(problem, Q, info):
    """The filters a round's Q would ship (:meth:`qdesign.Design.discretize`)."""
    d = Design(problem.name, "socp", OPTIMAL, Q, None, None, None,
               info={"q_structure": info.get("q_structure")}, problem_data=problem.data)
    return d.discretize(d.dt, problem=problem)


def _measurement_filter(problem, Q, info):
    """``F_y = Q_d (z^-d P_nd)^-1`` of a round's Q in z, for its [[plants]] conditions."""
    if not problem.plants or not ct.isdtime(Q, strict=True):
        return None
    return _round_dob(problem, Q, info).Q_Pn_inv


def _disk_peaks(problem, Q, info) -> dict:
    """``[specs.margin]`` on the model loops that run with a round's filters, by ab13dd."""
    dob = _round_dob(problem, Q, info)
    return peaks_on_models(problem, make_controller("C+dobc", problem, dob.dt, Q=dob))


def _design_once(problem, b, *, formulation: str = "eq35", hard=(), q0: bool = False,
                 options: SocpOptions | None = None, omega=None) -> Design:
    """One design of :func:`design_on_basis` (one round of the Nyquist condition)."""
    opt = options or problem.options.socp
    t0 = time.perf_counter()
    objective, hard_keys = _plan(problem, formulation, tuple(hard), b.dt)
    minimised = spec_objective(problem, b.dt)  # a [specs] objective: its cone <= gamma
    omega0, lo, hi = _design_grid(problem, b, opt.grid_points)
    omega = omega0 if omega is None else np.asarray(omega, float)
    lb = asymptotic_bounds(problem)

    # any constraint beyond eq. (35) (hard costs, the problem's conditions, Q(0) = 1) leaves
    # the design without a bound that applies to it
    own = [k for k in hard_keys if not costs_for(problem)[k].condition]
    bound, bound_info = reference_bound(problem, [minimised] if minimised else objective,
                                        own + (["q0"] if q0 else []), b.dt)
    info = {"basis": b.family, "backend": opt.backend, "order": b.size,
            "formulation": formulation, "objective": [minimised] if minimised else objective,
            "hard": hard_keys, "q0": q0,
            "gamma_asymptote": lb, "notes": list(lb["notes"]), "iterations": [],
            "options": opt.to_dict(), **bound_info, "_bound": bound}
    if b.dt:
        info["notes"].append(f"designed in z at dt = {b.dt:g} s: each cost is a rigorous upper "
                             "bound over [0, Nyquist] against the continuous weights at "
                             "s = j omega")
    if problem.specs is not None:
        info["notes"] += [n for n in (spec_model_note(problem, b.dt),
                                      disk_model_note(problem, b.dt)) if n]
    reason = _infeasibility_reason(problem, hard_keys) or spec_infeasibility(problem, b) or \
        _held_eq35_reason(problem, hard_keys, b.dt, minimised)
    if reason:
        info["error"] = reason
        return Design(problem.name, "socp", INFEASIBLE, None, None, None, info.pop("_bound"),
                      solve_time_s=time.perf_counter() - t0, info=info,
                      problem_data=problem.data)
    eqs = list(b.equalities) + ([(b.dc_row(), 1.0)] if q0 else [])
    costs = costs_for(problem)
    res = certs = None
    levels = {}  # hard keys held below HARD_LEVEL (see the end of the loop)
    good = None  # the last round with a certified, stable Q
    for it in range(opt.max_iter):
        step = {"grid_points": int(omega.size)}
        if levels:
            step["hard_levels"] = dict(levels)
        # the exchange pays off by the number of cones: every grid cost and every [[plants]]
        # condition has one per grid point (ten plants on 900 points: 15 s a solve in full)
        grid_terms = len(objective) + sum(1 for k in hard_keys if not costs[k].is_data)
        if opt.exchange and (omega.size * max(1, grid_terms - 1) >= opt.exchange_min_points
                             or problem.specs is not None and b.dt):
            res = _exchange_solve(problem, b, omega, objective, hard_keys, eqs, opt, step,
                                  levels)
        else:
            res, _ = _solve_on(problem, b, omega, objective, hard_keys, eqs, opt, levels)
        step.update({"status": res.status, "solver_status": res.solver_status,
                     "grid_gamma": res.gamma, "socp_time_s": res.solve_time_s, **res.info})
        info["iterations"].append(step)
        if res.status not in SOLUTION_PRESENT:
            if good is not None:
                # a refinement failed after a round gave a certified Q: that Q stands, its
                # status says the grid did not converge (never a solver_error for a Q in hand)
                res, certs, info["_Q"], structure = good
                if structure is not None:
                    info["q_structure"] = structure
                info["refinement_failed"] = (f"round {it + 1} on {omega.size} points: SOCP "
                                             f"{step['solver_status']}")
            break
        Q = realize(b, res.theta)
        info["_Q"] = Q
        if b.free is not None:
            info["q_structure"] = q_structure(problem, b.dt, b.realize_free(res.theta))
        certs = certify(problem, Q, options=problem.options.certify,
                        measurement_filter=_measurement_filter(problem, Q, info))
        if not all(c.stable for c in certs.values()):
            step["certified"] = None
            break
        step["certified"] = max(certs[k].norm for k in objective) if objective else None
        good = (res, certs, Q, info.get("q_structure"))
        excess = _check_certified(certs, objective, hard_keys, res.gamma or np.inf, opt.tol,
                                  costs)
        # the [specs] on the model are exact at the samples: a solver that ended a few 1e-5
        # above a cone's level (Clarabel's AlmostSolved) is held lower by that excess
        over = {t.name: float(term_values(t, res.theta).max(initial=0.0))
                for t in spec_terms(problem, b) + disk_terms(problem, b) if t.hard}
        if DISK in over:  # the disk between its grid points: exact on the realised filters
            peaks = _disk_peaks(problem, Q, info)
            worse = {k: w for k, (v, w) in peaks.items() if v > 1.0 and w}
            if worse:  # each loop's exact peak joins its grid (a resonance between points)
                problem = with_points(problem, worse)
                step["disk_points_added_hz"] = {k: w / (2 * np.pi) for k, w in worse.items()}
            over[DISK] = max([over[DISK]] + [v for v, _ in peaks.values()])
        over = {k: v for k, v in over.items() if v > 1.0}
        for k, v in over.items():
            if v < 1.0 + HARD_TIGHTEN_MAX:
                levels[k] = levels.get(k, HARD_LEVEL) / v * HARD_LEVEL
        if over:
            step["specs_above_level"] = over
        if not excess and not over:
            break
        if not excess:  # only a spec: the same grid, the spec held lower
            continue
        # a hard cost certified above 1: besides refining the grid, hold it lower by its
        # excess (the rigorous bound in z, or the exact norm between grid points, sits a few
        # 1e-6 above the grid's HARD_LEVEL; refining alone left rs:W_T = 1.000001 > 1). A
        # larger excess is the grid's own resolution, which refining removes.
        for k in excess:
            v = certs[costs[k].certified_by or k].norm
            if k in hard_keys and v < 1.0 + HARD_TIGHTEN_MAX:
                levels[k] = levels.get(k, HARD_LEVEL) / v * HARD_LEVEL
        peaks = [certs[costs[k].certified_by or k].peak_omega_rad_s for k in excess
                 if not costs[k].is_data]
        omega = refine(omega, [w for w in peaks if w])
        if it >= 1:  # peaks keep moving between grid points: make the whole grid denser too
            omega = np.unique(np.concatenate([omega, log_grid(lo, hi,
                                                              opt.grid_points * 2 ** it)]))
        if b.dt:
            omega = omega[omega <= np.pi / b.dt]
    info["grid_points"] = int(omega.size)
    info["n_iterations"] = len(info["iterations"])
    if res is None or res.status not in SOLUTION_PRESENT or certs is None:
        info.pop("_Q", None)
        status = res.status if res is not None else SOLVER_ERROR
        info["error"] = f"SOCP {res.solver_status if res else 'not solved'}" + (
            " (the specification is infeasible on the grid" + (
                f"; with [specs] on this basis of {b.size} functions: not a certificate "
                "that no Q meets them" if problem.specs is not None and b.dt else "")
            + ")" if status == INFEASIBLE else "")
        return Design(problem.name, "socp", status, None, None, None, info.pop("_bound"),
                      solve_time_s=time.perf_counter() - t0, info=info,
                      problem_data=problem.data)
    return _finish(problem, b, res, certs, objective, hard_keys, opt, info, t0)

