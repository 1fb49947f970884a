"""A disk margin as a target: ``[specs.margin]`` imposed in the convex design and certified.

The loop is the one that runs, broken at the plant input (:mod:`qdesign.loop.margins`): with the
DOB folded into the controller, ``K = (C_d + Q_d G^-1) / (1 - Q_d)`` (``G = z^-d P_nd`` the
DOB's model), and the plant as the loop meets it, ``p = z^-D F P_d`` (the ZOH of the nominal
plant, of a ``[[plants]]`` entry, or a measurement at its points; ``F`` the sensor). With
``Delta = p / G - 1`` the loop's return difference and its mirror are affine in Q_d:

    1 + p K = N / (1 - Q_d),   N = 1 + p C_d + Q_d Delta,
    1 - p K = M / (1 - Q_d),   M = 1 - p C_d - Q_d (2 + Delta),

so the balanced (skew 0) disk margin ``alpha = 1 / max |S - 1/2|`` is at least ``a`` exactly
when ``a |M| <= 2 |N|`` at every frequency (Seiler, Packard and Gahinet, *An introduction to
disk margins*, 2020, eq. (11) with sigma = 0). Where the loop is the DOB's own model
(``Delta = 0``: the nominal plant, with no delay beyond the DOB's and no sensor) ``N`` does not
depend on Q_d and the condition is one second-order cone per frequency, exact. Elsewhere
``|N| >= Re(N conj(rho)) / |rho|`` for any centre ``rho`` makes ``a |M| <= 2 Re(N / rho) |rho|``
a sufficient convex condition (a half plane, as :mod:`qdesign.problem.costs`' Nyquist condition on
data): the first round is centred on the loop without the DOB, each next on the last design
(:func:`references`), as Karimi's data-driven iteration.

Certified after the solve on the filters a design ships (:func:`judge`): on ``P_n`` and every
``[[plants]]`` entry ``max |S - 1/2|`` of the closed sampled loop is an exact H-infinity norm
(:func:`qdesign.certified.verify.hinf_norm`, the loop's stability first); on a measurement, the
value at
its points below Nyquist (method ``data``: it holds there, not between them). The spec's value
is ``disk_min / alpha`` of the worst loop: at most 1, met.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..certified.verify import hinf_norm, loop_grid
from ..core.cone import HARD_LEVEL, Term
from ..core.heavy import ct
from ..core.lti import freqresp, ss_response
from ..problem.costs import sampled_model_error
from ..problem.settings import MarginSpec
from ..sim.controllers import make_controller
from ..sim.sampled import build_loop
from .margins import _loop_response, disk_alpha, measured_loop, model_grid, sampled_open_loop

__all__ = ["DISK", "DEFAULT_DISK_MIN", "disk_terms", "needs_rounds", "exact_on_model",
           "factored_gain", "judge_disk", "loop_parts", "disk_model_note", "with_references",
           "with_points", "peaks_on_models"]

DISK = "dm:disk"
# the disk margin every design with a controller is judged on when its problem states none
# (its spec verdict says no_margin below it): 0.25 guarantees +-2.2 dB and +-14 deg at once
DEFAULT_DISK_MIN = 0.25
# frequencies of each model loop the design imposes the disk on (the exchange keeps the few
# that bind): log-spaced over five decades below Nyquist and linear up to it
GRID_LOG, GRID_LINEAR = 1200, 800


def _grid(T: float) -> np.ndarray:
    return model_grid(T, decades=5, n_log=GRID_LOG, n_linear=GRID_LINEAR)


def _sensor(problem):
    s = problem.loop.sensor
    return None if s is None else ct.ss(ct.tf(s.num, s.den))


def loop_parts(problem, T: float) -> list:
    """``[(name, omega, p, c, delta), ...]``: each loop's factors at its frequencies.

    ``p`` the plant as the loop meets it, ``c`` the controller as it runs (``C_d``, the
    simulator's), ``delta = p / G - 1``; the nominal plant and each ``[[plants]]`` entry on
    the design grid up to Nyquist, each measurement at its points below Nyquist.
    """
    C = make_controller("C", problem, T)
    extra = problem.specs.margin.extra_rad_s or {} if problem.specs and problem.specs.margin \
        else {}
    Pnd = ct.ss(ct.c2d(ct.ss(problem.plant), T, "zoh"))
    sensor = _sensor(problem)
    out = []
    for name, P in [("P_n", problem.plant)] + [(n, P) for n, P, _ in problem.plants]:
        w = np.union1d(_grid(T), extra.get(name, []))
        z = np.exp(1j * w * T)
        G = ss_response(Pnd, z)[0, 0] * z ** (-problem.loop.dob_delay)
        plant = ct.ss(P) if sensor is None else ct.series(ct.ss(P), sensor)
        p = ss_response(ct.ss(ct.c2d(plant, T, "zoh")), z)[0, 0] * \
            z ** (-problem.loop.delay_samples)
        out.append((name, w, p, C.K_eff(w, T), p / G - 1.0))
    for m in problem.measurements:
        keep = m.omega_rad_s < np.pi / T
        if not np.any(keep):
            continue
        p, delta = sampled_model_error(problem, m, T)
        wm = m.omega_rad_s[keep]
        out.append((m.name, wm, p[keep], C.K_eff(wm, T), delta[keep]))
    return out


def _parts(problem, T):
    """:func:`loop_parts` of the last problems asked (a design's rounds ask again)."""
    for key, val in _MEMO:
        if key[0] is problem and key[1] == T:
            return val
    val = loop_parts(problem, T)
    _MEMO.insert(0, ((problem, T), val))
    del _MEMO[4:]
    return val


_MEMO: list = []


def disk_terms(problem, basis) -> list:
    """The cone of ``[specs.margin]`` for a basis in z: every loop's points in one term.

    ``|(a / (2 |rho|)) M(theta)| <= level Re(N(theta) / rho)`` at each point, ``rho`` the
    round's centre: ``N`` of the loop with the DOB of
    :attr:`qdesign.problem.settings.MarginSpec.references`, default ``1 + p C_d`` (no DOB).
    """
    spec = problem.specs.margin if problem.specs is not None else None
    if spec is None or not basis.dt:
        return []
    offs, mats, r0s, Rs = [], [], [], []
    for _, w, p, c, delta in _parts(problem, basis.dt):
        phi = basis.evaluate(w)
        n_c = 1.0 + p * c
        rho = n_c if spec.references is None else n_c + freqresp(spec.references, w) * delta
        a = spec.disk_min / (2.0 * np.abs(rho))
        offs.append(a * (1.0 - p * c))
        mats.append(-(a * (2.0 + delta))[:, None] * phi)
        r0s.append(np.real(n_c / rho))
        Rs.append(np.real((delta / rho)[:, None] * phi))
    return [Term(DISK, [np.concatenate(offs)], [np.vstack(mats)], True, level=HARD_LEVEL,
                 rhs=(np.concatenate(r0s), np.vstack(Rs)))]


def disk_model_note(problem, dt) -> str | None:
    """What a design imposes of ``[specs.margin]``, and on which loops."""
    if problem.specs is None or problem.specs.margin is None:
        return None
    if not dt:
        return ("[specs.margin] is imposed only on a design in z; this continuous Q is judged "
                "on it in the sampled loop")
    n_p, n_m = len(problem.plants), len(problem.measurements)
    return (f"[specs.margin] imposed on P_n, {n_p} [[plants]] and {n_m} measurement(s) in the "
            f"loop that runs (about {GRID_LOG + GRID_LINEAR} frequencies up to Nyquist per "
            "model, each exact peak between them added; exact cones where the loop is the "
            "DOB's own model, half planes elsewhere); certified on the shipped filters")


def needs_rounds(problem, T: float) -> bool:
    """True when some loop's ``Delta`` is not zero: the half planes then move round by round."""
    if problem.specs is None or problem.specs.margin is None:
        return False
    return any(np.max(np.abs(d)) > 1e-9 for *_, d in _parts(problem, T))


def with_references(problem, Q):
    """A copy of ``problem`` whose ``[specs.margin]`` half planes centre on ``Q``'s loops.

    ``N`` of the loops with the DOB ``Q`` (in z) at every point: the next round's centres.
    """
    specs = problem.specs
    margin = dataclasses.replace(specs.margin, references=Q)
    return dataclasses.replace(problem, specs=dataclasses.replace(specs, margin=margin))


def with_points(problem, peaks: dict):
    """A copy of ``problem`` whose disk grid holds ``{loop: omega}`` too (and its neighbours)."""
    margin = problem.specs.margin
    extra = {k: np.asarray(v, float) for k, v in (margin.extra_rad_s or {}).items()}
    nyq = np.pi / problem.dt_s if problem.loop_dt_s is None else np.pi / problem.loop_dt_s
    for name, w in peaks.items():
        near = w * (1.0 + np.array([-1e-3, -1e-4, 0.0, 1e-4, 1e-3]))
        extra[name] = np.union1d(extra.get(name, []), near[near < nyq])
    margin = dataclasses.replace(margin, extra_rad_s=extra)
    return dataclasses.replace(problem, specs=dataclasses.replace(problem.specs, margin=margin))


def _return_difference(problem, controller, plant):
    """``S - 1/2`` of a sampled model loop, in state space."""
    L = sampled_open_loop(problem, controller, plant)
    one = ct.ss([], [], [], [[1.0]], L.dt)
    return ct.ss(ct.feedback(one, L)) - 0.5


def peaks_on_models(problem, controller) -> dict:
    """``{loop: (disk_min / alpha, omega_peak)}`` on ``P_n`` and each ``[[plants]]`` entry.

    slycot's ab13dd alone (no grid beside it): the route's check between its grid points,
    not a certificate (that is :func:`judge_disk`'s).
    """
    out = {}
    for name, P in [("P_n", None)] + [(n, P) for n, P, _ in problem.plants]:
        H = _return_difference(problem, controller, P)
        if H.nstates and np.max(np.abs(np.linalg.eigvals(H.A))) >= 1.0:
            out[name] = (np.inf, None)
            continue
        peak, w = ct.linfnorm(H)
        out[name] = (problem.specs.margin.disk_min * float(peak),
                     float(w) if np.isfinite(w) and w > 0 else None)
    return out


def factored_gain(loop, controller, H, w) -> np.ndarray:
    """``|S - 1/2|`` at ``w`` (rad/s) from the loop's factors.

    From ``H`` (its state space) where a factor's pole sits on a point (a DOB filter's at
    z = -1: Nyquist), or at every point where a factor's solve is singular there.
    """
    w = np.asarray(w, float)
    try:
        with np.errstate(all="ignore"):
            lv = _loop_response(loop, controller, w)
            g = np.abs(1.0 / (1.0 + lv) - 0.5)
    except np.linalg.LinAlgError:
        lv = g = np.full(w.shape, np.nan)
    # L itself must be finite: an infinite factor (a pole another factor's zero cancels in
    # the loop) would read S = 0 there
    bad = ~np.isfinite(lv) | ~np.isfinite(g)
    if bad.any():
        g[bad] = np.abs(ss_response(H, np.exp(1j * w[bad] * H.dt))[0, 0])
    return g


def exact_on_model(problem, controller, plant=None) -> dict:
    """``max |S - 1/2|`` of a sampled model loop as an exact norm (stability first).

    The grid beside ab13dd's value is the loop from its factors' responses
    (:func:`qdesign.loop.margins._loop_response`): an independent evaluation, and a tenth of
    the cost of the loop's own resolvent (a Laguerre Q in it has no modal form).
    """
    H = _return_difference(problem, controller, plant)
    loop = build_loop(problem, controller, plant=plant)
    cert = hinf_norm(H, loop_grid(H),
                     grid_gain=lambda w: factored_gain(loop, controller, H, w))
    if not cert.stable:
        return {"alpha": 0.0, "certified": True, "method": "exact",
                "reason": "the loop is unstable"}
    peak_hz = cert.peak_omega_rad_s / (2 * np.pi) if cert.peak_omega_rad_s else None
    return {"alpha": 1.0 / cert.norm, "certified": bool(cert.certified), "method": cert.method,
            "peak_hz": peak_hz}


def judge_disk(problem, design, disk_min: float | None = None) -> dict:
    """``[specs.margin]`` on the filters ``design`` ships, every loop (see the module text).

    ``disk_min``: the floor to judge against (default the problem's ``[specs.margin]``;
    :data:`DEFAULT_DISK_MIN` is what every design with a controller is judged on).

    Returns
    -------
    dict
        ``ratio`` (``disk_min / alpha`` of the worst loop), ``alpha`` (that loop's),
        ``worst``, ``certified``, ``method``, ``spec``, ``nominal`` and ``plants`` (each
        loop's ``alpha``), ``data``.
    """
    spec = problem.specs.margin if disk_min is None else MarginSpec(float(disk_min))
    T = design.dt or problem.dt_s
    dob = design.discretize(T, problem=problem)
    ctl = make_controller("C+dobc", problem, T, Q=dob)
    recs = {"P_n": exact_on_model(problem, ctl)}
    for name, Pi, _ in problem.plants:
        recs[name] = exact_on_model(problem, ctl, Pi)
    data = {}
    for m in problem.measurements:
        w, lv = measured_loop(problem, ctl, m, T, problem.loop.delay_samples)
        if w.size:
            alpha = disk_alpha(lv)
            i = int(np.argmin(alpha))
            data[m.name] = {"alpha": float(alpha[i]), "certified": True, "method": "data",
                            "peak_hz": float(w[i] / (2 * np.pi)),
                            "reach": float(w.max() / (np.pi / T))}
    every = {**recs, **data}
    for r in every.values():
        r["ratio"] = spec.disk_min / r["alpha"] if r["alpha"] > 0 else float("inf")
    worst = max(every, key=lambda k: every[k]["ratio"])
    methods = {r["method"] for r in every.values()}
    return {"ratio": float(every[worst]["ratio"]), "alpha": float(every[worst]["alpha"]),
            "disk_min": spec.disk_min, "worst": worst,
            "certified": all(r["certified"] for r in every.values()),
            "method": "exact" if methods <= {"exact"} else "data",
            "spec": spec.describe(), "nominal": recs.pop("P_n"), "plants": recs, "data": data}
