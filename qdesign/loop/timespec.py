"""Time-domain specifications as exact convex constraints: a load step, the command noise.

A step of load's peak and recovery, and the rms of the noise the DOB puts on the command.

**Why they are convex.** With the DOB's model matching the sampled nominal loop
(``F_y = Q_d (z^-d P_nd)^-1``, :mod:`qdesign.core.discrete`), the loop's response to a disturbance
is affine in Q_d. A step of size ``a`` at the plant input gives at the samples

    y = S (1 - Q_d) P_nd a / (1 - z^-1),    S = 1 / (1 + C_d z^-d P_nd),

(at the plant output: ``S (1 - Q_d) a / (1 - z^-1)``), and white sensor noise of rms
``sigma`` gives the command ``u = -S (C_d + F_y) n`` (the plant output ``y = -S (C_d G + Q_d)
n``). With Q_d a fixed-pole basis expansion ``sum theta_k phi_k`` every sample of the step
response is an affine function of theta, so ``|y_n| <= bound_n`` is a pair of linear
inequalities (a cone of dimension 2 here), and the noise's rms is
``sigma ||Gamma^(1/2) [1; -theta]||``, ``Gamma`` the Gram matrix of the impulse responses of
the Q-independent part and of every basis function's part, computed from the discrete
Lyapunov equation (not a grid): one second-order cone (Boyd & Barratt, *Linear Controller
Design: Limits of Performance*, 1991, ch. 8 and 15). This module builds those cones for the
convex route in z (:func:`spec_terms`) and names a step spec that no admissible Q can meet
(:func:`infeasibility_reason`): the first samples of the response come before Q_d's delay
and do not depend on Q at all.

**Certified after the solve, in the loop that runs.** :func:`judge` closes the filters a
design ships (:meth:`qdesign.Design.discretize`) with the problem's controller, delays and
sensor (:func:`qdesign.sim.sampled.build_loop`), on ``P_n`` and on every ``[[plants]]``
entry, independently of the design-side model above. The step response is the loop's exact
state-space iteration at the samples up to a horizon ``N``; beyond it the closed loop's
error state ``e`` decays as ``e+ = A e``, and every later sample obeys
``|y_n - y_inf| <= sqrt(e_N' W_o e_N)``, ``W_o`` the observability Gramian of ``(A, c)``
(the tail's l2 norm bounds each of its samples; the Lyapunov residual is checked and added).
The horizon is doubled until that bound leaves the band (at most
:data:`MAX_HORIZON_SAMPLES`). The noise
rms is the H2 norm of the closed loop from noise to command (``control.norm(sys, 2)``,
a Gramian). Each spec's value is reported as its ratio to the bound (at most 1: met).

What is and is not imposed: the cones hold the DOB's own nominal model (``z^-d P_nd``, the
delay the DOB carries, no sensor dynamics) for the nominal plant; a loop with more delay or
a sensor is judged by :func:`judge`, not imposed. On a ``[[plants]]`` entry the response is
not affine in Q: the route imposes the step there by rounds, each linearising every plant's
response about the last round's Q (:func:`plant_step_rows`, exact at that Q; without sensor
dynamics), the judge deciding whether it is met; the noise there is judged only. The step is
judged at the samples, not between them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..core.cone import HARD_LEVEL, Term
from ..core.discrete import delay_line, loop_model
from ..core.errors import ProblemError
from ..core.heavy import ct, flint, load, sla
from ..core.lti import diagonal_scaling, freqresp, ss_response
from ..problem.settings import NoiseSpec, QPolesSpec, StepSpec, TimeSpecs
from ..sim.controllers import make_controller
from ..sim.record import Disturbance
from ..sim.sampled import build_loop
from .diskspec import DISK, judge_disk

__all__ = ["StepSpec", "NoiseSpec", "QPolesSpec", "TimeSpecs", "STEP", "NOISE", "Q_POLES",
           "q_poles_certificate", "spec_terms",
           "infeasibility_reason", "judge", "MAX_HORIZON_SAMPLES", "response_model",
           "step_certificate", "noise_certificate", "term_values", "imposes_plants",
           "plant_step_rows", "plant_step_ratio", "with_step_reference"]

STEP = "td:step"
NOISE = "td:noise"
Q_POLES = "td:q_poles"
# the design's horizon ends when the slowest mode of the nominal response has decayed this far
HORIZON_DECAY = 1e-4
# longest horizon, in samples, of the design's cones and of the certificate's iteration
MAX_HORIZON_SAMPLES = 20_000
# the tail's Gramian is refused when its Lyapunov residual exceeds this share of its size
GRAMIAN_RTOL = 1e-8

# --- the design side: the response of the DOB's nominal model, affine in theta ----------------

def _one(T):
    return ct.ss([], [], [], [[1.0]], T)


def _responses(sys, n: int, u=None) -> np.ndarray:
    """Outputs of discrete ``sys`` over ``n`` samples for input ``u`` (a step when None)."""
    sys = ct.ss(sys)
    u = np.ones(n) if u is None else u
    A, B, C, D = (np.asarray(M, float) for M in (sys.A, sys.B, sys.C, sys.D))
    # a direct iteration: control.forced_response allocates the state trajectory
    x = np.zeros(A.shape[0])
    out = np.empty((C.shape[0], n))
    for k in range(n):
        out[:, k] = C @ x + D[:, 0] * u[k]
        x = A @ x + B[:, 0] * u[k]
    return out


@dataclass(frozen=True)
class ResponseModel:
    """The nominal model's pieces at one sample time (:func:`response_model`)."""

    T: float
    P_nd: object
    G: object
    S: object
    K0: object
    inverse: object
    radius: float
    delay: object


def response_model(problem, T: float) -> ResponseModel:
    """``P_nd``, ``G = z^-d P_nd``, ``S = 1/(1 - G K0)`` (``u = K0 y`` the sampled C).

    Every product with ``S`` is realised as a closed loop (``control.feedback``), never as a
    series with S: a series would keep the controller's integrator (or the plant's) as a mode
    at z = 1 that S's zero cancels only in exact arithmetic, where a Gramian does not exist.
    ``radius`` is the C loop's spectral radius on this model (its slowest mode).
    """
    model = loop_model(problem, T)
    Pd = ct.c2d(ct.ss(problem.plant), T, "zoh")
    delay = delay_line(model.delay_samples, T) if model.delay_samples else _one(T)
    G = ct.series(delay, Pd)
    K0 = make_controller("C", problem, T).as_lti(T)
    S = ct.feedback(_one(T), ct.series(G, K0), sign=1)
    poles = np.linalg.eigvals(np.asarray(ct.ss(S).A, float)) if ct.ss(S).nstates else [0.0]
    return ResponseModel(T, Pd, G, S, K0, model.inverse, float(np.max(np.abs(poles))),
                         delay)


def _horizon(problem, spec: StepSpec, basis, rm: ResponseModel) -> int:
    """Samples the design imposes: until the nominal response's envelope has decayed.

    A basis pole ``p`` of multiplicity ``m`` (a Laguerre basis repeats one pole ``size``
    times) decays as ``C(n + m - 1, m - 1) |p|^n``, which peaks only after ``(m - 1) /
    -ln |p|`` samples: the horizon is where that envelope, and the C loop's ``radius^n``,
    are below :data:`HORIZON_DECAY`.
    """
    T = basis.dt
    if spec.horizon_s is not None:
        return int(min(max(math.ceil(spec.horizon_s / T), 10), MAX_HORIZON_SAMPLES))
    if rm.radius >= 1.0:
        raise ProblemError(f"the controller's sampled loop is unstable at dt = {T:g} s "
                           f"(spectral radius {rm.radius:.6g}): a step spec cannot be met")
    mods = np.abs(basis.poles)
    rho = float(mods.max(initial=0.0))
    m = int(np.sum(mods >= rho * (1 - 1e-9))) if rho > 0 else 1
    n = int(math.ceil(math.log(HORIZON_DECAY) / math.log(max(rm.radius, 1e-3))))
    k = 1
    while rho > 0 and k < MAX_HORIZON_SAMPLES and \
            math.lgamma(k + m) - math.lgamma(k + 1) - math.lgamma(m) + k * math.log(rho) > \
            math.log(HORIZON_DECAY):
        k = max(k + 1, int(k * 1.1))
    n = max(n, k)
    if spec.recovery_time_s is not None:
        n = max(n, int(math.ceil(2 * spec.recovery_time_s / T)))
    return int(min(max(n, 10), MAX_HORIZON_SAMPLES))


def first_sign(y) -> float:
    """The sign of a step response's first deviation, 1 if none.

    Its first sample beyond 1e-9 of its largest: the direction the load pushes the output
    before the loop acts.
    """
    y = np.asarray(y, float)
    top = float(np.max(np.abs(y), initial=0.0))
    nz = np.flatnonzero(np.abs(y) > 1e-9 * top) if top > 0 else np.array([], int)
    return float(np.sign(y[nz[0]])) if nz.size else 1.0


def band_rows(spec: StepSpec, t, s: float):
    """``(c, h)``: the band ``-lower <= s y <= upper`` at ``t`` as ``|s y - c| <= h``.

    Without an undershoot bound the band is symmetric (``c = 0``, ``h`` the bound).
    """
    upper, lower = spec.bounds(t), spec.lower_bounds(t)
    if spec.undershoot_max is None:
        return np.zeros(t.shape), upper
    return 0.5 * (upper - lower), 0.5 * (upper + lower)


def _step_rows(problem, basis, rm: ResponseModel):
    """``(t_s, v, H, bound)``: ``y_n = a (v_n - H_n theta)`` and its bound at each sample."""
    spec = problem.specs.step
    n = _horizon(problem, spec, basis, rm)
    # S P_nd = P_nd / (1 - P_nd z^-d K0), a closed loop (see response_model)
    src = ct.feedback(rm.P_nd, ct.series(rm.K0, rm.delay), sign=1) if spec.at == "input" \
        else rm.S
    v = spec.amplitude * _responses(src, n)[0]
    H = _responses(basis.network(), n, v).T  # (n, K): each basis function's part
    t = np.arange(n) * basis.dt
    return t, v, H, spec.bounds(t)


def imposes_plants(problem, T) -> bool:
    """True when a design in z at ``T`` imposes ``[specs.step]`` on the ``[[plants]]`` too.

    It does by rounds (:func:`plant_step_rows`) on a loop without sensor dynamics (its
    response to a load is then the plant's own, at the samples); with a sensor the plants
    are judged only.
    """
    specs = problem.specs
    return bool(T) and specs is not None and specs.step is not None and \
        bool(problem.plants) and problem.loop.sensor is None


def _fft_points(n: int, T: float):
    """``(w, z, N)``: ``N >= 4 n`` points on the unit circle, offset half a bin from z = 1."""
    N = 1 << max(10, int(math.ceil(math.log2(4 * n))))
    w = 2.0 * np.pi * (np.arange(N) + 0.5) / (N * T)
    return w, np.exp(1j * w * T), N


def _steps_from_spectra(H, n: int, N: int) -> np.ndarray:
    """Step responses at samples ``0..n-1`` of the spectra ``H`` (rows) on :func:`_fft_points`.

    ``h_k = (1/N) sum_j H(z_j) z_j^k`` is the impulse response up to aliasing by the samples
    beyond ``N`` (alternating in sign, the points being offset half a bin): ``N >= 4 n``
    keeps it below the decay the horizon asks (:data:`HORIZON_DECAY`).
    """
    h = np.fft.ifft(H, axis=-1) * np.exp(1j * np.pi * np.arange(N) / N)
    return np.cumsum(np.real(h), axis=-1)[..., :n]


@dataclass(frozen=True)
class _NoBasis:
    """A basis of no function at sample time ``dt``: :func:`plant_step_rows`' ``y0`` alone."""

    dt: float

    @staticmethod
    def evaluate(w):
        return np.zeros((len(w), 0), complex)


def plant_step_rows(problem, basis, n: int, Q0) -> list:
    """``[(name, y0, y_off, J), ...]``: each ``[[plants]]`` entry's step response, linearised.

    With the true plant ``p`` (sampled by ZOH, the loop's delay) and the DOB on the nominal
    model ``G = z^-d P_nd`` (``F_y = Q_d / G``), a step at the plant input gives
    ``y = a P (1 - Q_d) / (1 + p c + Q_d Delta)``, ``Delta = p / G - 1``, ``c`` the controller
    as it runs: not affine in Q_d where ``Delta`` is not zero. About ``Q0``,
    ``y ~ y_off + J theta`` with ``dy/dQ_d = -a P (1 + p c + Delta) / (1 + p c + Q0 Delta)^2``
    (at the output ``a`` for ``a P``), exact at ``Q0``: ``y0`` is the response there. The
    spectra are evaluated on :func:`_fft_points` (every factor an exact frequency response)
    and brought to the samples by an inverse FFT.
    """
    spec = problem.specs.step
    T = basis.dt
    w, z, N = _fft_points(n, T)
    Pnd = ct.ss(ct.c2d(ct.ss(problem.plant), T, "zoh"))
    G = ss_response(Pnd, z)[0, 0] * z ** (-problem.loop.dob_delay)
    c = make_controller("C", problem, T).K_eff(w, T)
    q0 = freqresp(Q0, w)
    phi = basis.evaluate(w).T  # (K, N)
    out = []
    for name, P, _ in problem.plants:
        pk = ss_response(ct.ss(ct.c2d(ct.ss(P), T, "zoh")), z)[0, 0]
        p = pk * z ** (-problem.loop.delay_samples)
        delta = p / G - 1.0
        D = 1.0 + p * c + q0 * delta
        num = spec.amplitude * (pk if spec.at == "input" else 1.0)
        H0 = num * (1.0 - q0) / D
        dH = -num * (1.0 + p * c + delta) / D ** 2
        y0, y_off = _steps_from_spectra(np.vstack([H0, H0 - q0 * dH]), n, N)
        J = _steps_from_spectra(phi * dH, n, N).T  # (n, K)
        out.append((name, y0, y_off, J))
    return out


def plant_step_ratio(problem, basis, Q) -> float:
    """The largest band ratio of the ``[[plants]]`` entries' step responses with ``Q``.

    At the samples of the design's horizon for ``basis`` (the route's check between rounds,
    on the exact frequency responses; the certificate, tail included, is :func:`judge`'s).
    """
    spec = problem.specs.step
    T = basis.dt
    n = _horizon(problem, spec, basis, response_model(problem, T))
    t = np.arange(n) * T
    worst = 0.0
    for _, y0, _, _ in plant_step_rows(problem, _NoBasis(T), n, Q):
        s = first_sign(y0)
        c, h = band_rows(spec, t, s)
        worst = max(worst, float(np.max(np.abs(s * y0 - c) / h)))
    return worst


def with_step_reference(problem, Q):
    """A copy of ``problem`` whose ``[[plants]]`` step rows linearise about ``Q`` (in z)."""
    specs = problem.specs
    step = replace(specs.step, references=Q)
    return replace(problem, specs=replace(specs, step=step))


def infeasibility_reason(problem, basis=None, dt: float | None = None) -> str | None:
    """Why no admissible Q meets the step spec: a sample before Q_d acts is beyond its bound.

    Q_d carries ``z^-(d+1)`` at least (its estimate needs one sample; a basis may carry
    more), so the first samples of the response are those of the loop without the DOB,
    whatever Q is. ``basis`` (a design in z) or ``dt`` (every admissible Q at that rate).
    """
    T = basis.dt if basis is not None else dt
    if problem.specs is None or problem.specs.step is None or not T:
        return None
    spec = problem.specs.step
    rm = response_model(problem, T)
    src = ct.feedback(rm.P_nd, ct.series(rm.K0, rm.delay), sign=1) if spec.at == "input" \
        else rm.S
    delay = basis.relative_degree if basis is not None else loop_model(problem, T).delay_samples + 1
    n = 4 * delay + 50
    v = spec.amplitude * _responses(src, n)[0]
    nz = np.flatnonzero(v != 0.0)
    if not nz.size:
        return None
    fixed = np.arange(min(int(nz[0]) + delay, n))  # before Q_d's first effect on y
    t = fixed * T
    bound = spec.bounds(t)
    bad = fixed[np.abs(v[fixed]) > bound]
    if bad.size:
        k = int(bad[np.argmax(np.abs(v[bad]) / bound[bad])])
        return (f"[specs.step] is infeasible for every admissible Q: at t = {t[k] * 1e3:.4g} ms "
                f"(sample {k}, before Q_d's {delay} samples of delay act) the response is the "
                f"loop's without the DOB, |y| = {abs(v[k]):.4g} > {bound[k]:.4g}")
    s, lower = first_sign(v), spec.lower_bounds(t)
    bad = fixed[-s * v[fixed] > lower]
    if bad.size:
        k = int(bad[np.argmax(-s * v[bad] / lower[bad])])
        return (f"[specs.step] is infeasible for every admissible Q: at t = {t[k] * 1e3:.4g} ms "
                f"(sample {k}, before Q_d's {delay} samples of delay act) the response of the "
                f"loop without the DOB swings back by {-s * v[k]:.4g} > undershoot_max "
                f"{lower[k]:.4g}")
    if imposes_plants(problem, T):  # the same on each plant the step is imposed on
        zero = ct.ss([], [], [], [[0.0]], T)
        for name, y, _, _ in plant_step_rows(problem, _NoBasis(T), n, zero):
            nz = np.flatnonzero(np.abs(y) > 1e-9 * np.max(np.abs(y), initial=0.0))  # FFT: 1e-17s
            fixed = np.arange(min(int(nz[0]) + delay, n)) if nz.size else np.arange(0)
            tk = fixed * T
            ratio = np.abs(y[fixed]) / spec.bounds(tk) if fixed.size else np.zeros(0)
            if np.any(ratio > 1.0):
                k = int(fixed[np.argmax(ratio)])
                return (f"[specs.step] is infeasible for every admissible Q on [[plants]] "
                        f"{name!r}: at t = {tk[k] * 1e3:.4g} ms (sample {k}, before Q_d's "
                        f"{delay} samples of delay act) its response is the loop's without "
                        f"the DOB, |y| = {abs(y[k]):.4g} > {spec.bounds(tk)[k]:.4g}")
    return None


def _noise_gram(problem, basis, rm: ResponseModel) -> np.ndarray:
    """Gram matrix of ``[g_0, g_1, ..., g_K]``: the signal is ``sigma (g_0 - sum theta_k g_k)``."""
    spec = problem.specs.noise
    T = basis.dt
    if spec.signal == "command":
        # u = S K0 n - S F_y n, F_y = sum theta_k (z psi_k)(z^-1 R); S K0 = K0 / (1 - G K0)
        g0 = ct.feedback(rm.K0, rm.G, sign=1)
        free = basis.free or basis
        net = ct.ss(free.A, free.B, free.C @ free.A, free.C @ free.B, T)
        gk = ct.series(rm.S, rm.inverse, net)
    else:
        g0 = ct.feedback(ct.series(rm.K0, rm.G), _one(T), sign=1)  # y = S K0 G n - S Q_d n
        gk = ct.series(rm.S, basis.network())
    g0, gk = ct.ss(g0), ct.ss(gk)
    A = sla.block_diag(g0.A, gk.A)
    B = np.vstack([g0.B, gk.B])
    C = sla.block_diag(g0.C, gk.C)
    D = np.vstack([g0.D, gk.D])
    W = sla.solve_discrete_lyapunov(A, B @ B.T)
    return C @ W @ C.T + D @ D.T


# the last few (problem, basis) pairs' cones: a design's refinement rounds rebuild their grid
# terms on new frequencies, while the time-domain ones do not depend on the grid
_MEMO: list = []
_MEMO_SIZE = 4


def spec_terms(problem, basis, max_rows: int | None = None) -> list:
    """The cones of the problem's ``[specs]`` for a basis in z (hard, held at HARD_LEVEL).

    ``td:step``: one cone per sample of the horizon, ``|a (v_n - H_n theta)| / bound_n <= 1``;
    ``td:noise``: ``sigma ||Gamma^(1/2) [1; -theta]|| / rms_max <= 1``. The spec named by
    ``[specs] objective`` is soft instead (``<= gamma``: its ratio is minimised). ``max_rows``:
    at most that many of the step's samples, evenly spread (a quick score, not a design).
    """
    specs = problem.specs
    if specs is None or not basis.dt:
        return []
    terms = None
    for p, b, t in _MEMO:
        if p is problem and b is basis:
            terms = t
    if terms is None:
        terms = _spec_terms(problem, basis)
        _MEMO.insert(0, (problem, basis, terms))
        del _MEMO[_MEMO_SIZE:]
    # the spec a [specs] objective names is bounded by gamma, not held at its level
    minimised = specs.objective_key
    terms = [replace(t, hard=False) if t.name == minimised else t for t in terms]
    if max_rows is None:
        return terms
    return [t.select(np.unique(np.linspace(0, t.n_points - 1, max_rows).astype(int)))
            if t.name == STEP and t.n_points > max_rows else t for t in terms]


def _spec_terms(problem, basis) -> list:
    specs = problem.specs
    rm = response_model(problem, basis.dt)
    terms = []
    if specs.step is not None:
        # |s y_n - c_n| <= h_n: the band along the first deviation s (symmetric, c = 0,
        # without an undershoot bound); s is Q's to keep, not to choose: the first samples
        # come before Q_d acts
        t, v, H, _ = _step_rows(problem, basis, rm)
        s = first_sign(v)
        c, h = band_rows(specs.step, t, s)
        keep = np.isfinite(h) & np.any(H != 0.0, axis=1)
        offs, mats = [((s * v - c) / h)[keep]], [(-s * H / h[:, None])[keep]]
        if specs.step.references is not None and imposes_plants(problem, basis.dt):
            # each [[plants]] entry's response linearised about the round's Q: the same band
            # along its own first deviation (its first samples come before Q_d acts too),
            # its rows in the one td:step term (the exchange keeps one working set a name)
            for _, y0, y_off, J in plant_step_rows(problem, basis, t.size,
                                                   specs.step.references):
                sk = first_sign(y0)
                ck, hk = band_rows(specs.step, t, sk)
                keep = np.isfinite(hk)
                offs.append(((sk * y_off - ck) / hk)[keep])
                mats.append((sk * J / hk[:, None])[keep])
        terms.append(Term(STEP, [np.concatenate(offs).astype(complex)],
                          [np.vstack(mats).astype(complex)], True, level=HARD_LEVEL))
    if specs.noise is not None:
        gram = _noise_gram(problem, basis, rm)
        lam, V = np.linalg.eigh(0.5 * (gram + gram.T))
        keep = lam > 1e-14 * max(float(lam.max()), 1e-300)
        R = np.sqrt(lam[keep])[:, None] * V[:, keep].T  # R' R = Gram
        s = specs.noise.sigma(problem.loop) / specs.noise.rms_max
        terms.append(Term(NOISE, [np.array([s * r0], complex) for r0 in R[:, 0]],
                          [np.array([-s * r[1:]], complex) for r in R], True,
                          level=HARD_LEVEL))
    return terms


def spec_model_note(problem, dt) -> str | None:
    """What a design imposes of the problem's ``[specs.step]`` and ``[specs.noise]``."""
    if problem.specs.step is None and problem.specs.noise is None:
        return None
    if not dt:
        return ("[specs] are imposed only on a design in z; this continuous Q is judged on "
                "them in the sampled loop")
    loop = problem.loop
    gaps = []
    if loop.delay_samples != loop.dob_delay:
        gaps.append(f"the loop has {loop.delay_samples} samples of delay and the DOB models "
                    f"{loop.dob_delay} ([loop] dob_delay_samples = {loop.delay_samples} makes "
                    "them exact)")
    if loop.sensor is not None:
        gaps.append("the loop's sensor dynamics are not in the DOB's model")
    where = ("; the loop that runs differs: " + "; ".join(gaps) +
             "; the loop that runs is judged, not imposed") if gaps else \
        " (the loop that runs, exactly, at the samples)"
    plants = ("; [specs.step] imposed on each [[plants]] entry too, linearised about each "
              "round's Q and the rounds repeated until the plants' responses meet it (their "
              "noise judged, not imposed)" if imposes_plants(problem, dt) else
              "; [[plants]] entries are judged, not imposed" if problem.plants else "")
    return ("[specs] imposed on the DOB's nominal sampled model z^-d P_nd, sample by sample "
            "over the horizon" + where + plants)


def term_values(term: Term, theta) -> np.ndarray:
    """A term's value at each of its points for coefficients ``theta`` (:meth:`Term.values`)."""
    return term.values(theta)


# --- the certificate: the loop that runs, independently -----------------------------------

def _tail_bound(A, c, e) -> float | None:
    """``sup_k |c A^k e|``, bounded by the tail's l2 norm ``sqrt(e' W_o e)`` (None if unsound).

    ``W_o`` is the observability Gramian, ``A' W_o A - W_o = -c' c``, so ``e' W_o e`` is
    ``sum_k |c A^k e|^2``, which bounds every term. A slow mode that the output barely sees
    (a Q's pole near a zero) adds next to nothing here, where a Lyapunov function of the
    whole state would bound it by the state's condition number. The solution's residual is
    checked; above :data:`GRAMIAN_RTOL` of its size the bound is refused.
    """
    if A.size == 0:
        return 0.0
    # a diagonal similarity by powers of 2 first (exact in floating point): a loop's states
    # span ten decades of scale (a Kautz DOB on the belt axis: |W_o| = 5e11, residual 1e-8
    # of it), balanced they do not (residual 1e-14)
    scale = diagonal_scaling(A)
    A = A * scale[None, :] / scale[:, None]
    c, e = c * scale, e / scale
    cc = np.outer(c, c)
    W = sla.solve_discrete_lyapunov(A.T, cc)
    W = 0.5 * (W + W.T)
    res = np.linalg.norm(A.T @ W @ A - W + cc, 2)
    if not res <= GRAMIAN_RTOL * max(np.linalg.norm(W, 2), 1e-300):
        return None
    # the exact Gramian differs from W by sum_k A'^k R A^k (R the residual), so the residual
    # adds at most |R| sum_k |A^k e|^2 = |R| e' P e, P from A' P A - P = -I
    P = sla.solve_discrete_lyapunov(A.T, np.eye(A.shape[0]))
    v = float(e @ W @ e) + res * abs(float(e @ P @ e))
    return math.sqrt(max(v, 0.0))


def step_certificate(loop, spec: StepSpec, n0: int) -> dict:
    """The step response of a sampled loop at its samples, with a rigorous tail bound.

    Returns ``ratio`` (the largest ``|y_n| / bound_n`` over every sample, and of the swing
    back ``-s y_n`` over its bound with ``undershoot_max``, the tail included; where the tail
    bound does not fit in the band, the samples' largest, ``certified`` False),
    ``peak`` (largest ``|y|``), ``undershoot`` (largest ``-s y``, 0 when it never swings
    back; ``s`` the sign of the first deviation), ``peak_time_s``, ``recovery_time_s``
    (last sample beyond the band, where one is asked, at the samples), ``horizon_samples``,
    ``tail_bound``, ``y_inf``, ``certified`` and ``t_s``/``y`` (the samples, for figures).
    """
    dist = Disturbance("step", spec.at, spec.amplitude)
    A, _, Cy, _, _, _, x0, ng = loop.closed_loop(dist)
    n = A.shape[0]
    # the step generator's state (constant 1) sits at the end of the plant's augmented block
    na = loop.plant.nstates + (ct.ss(loop.sensor).nstates if loop.sensor is not None else 0) + ng
    g = np.arange(na - ng, na)
    rest = np.setdiff1d(np.arange(n), g)
    All, Alg = A[np.ix_(rest, rest)], A[np.ix_(rest, g)]
    c = Cy[0]
    radius = float(np.max(np.abs(np.linalg.eigvals(All)))) if rest.size else 0.0
    out = {"spectral_radius": radius, "certified": False, "ratio": math.inf}
    if not radius < 1.0:
        out["reason"] = f"the loop is unstable (spectral radius {radius:.6g})"
        return out
    xinf = np.linalg.solve(np.eye(rest.size) - All, Alg @ x0[g])
    yinf = float(c[rest] @ xinf + c[g] @ x0[g])
    N = n0
    while True:
        x = x0.copy()
        y = np.empty(N)
        for k in range(N):
            y[k] = c @ x
            x = A @ x
        t = np.arange(N) * loop.dt
        bound = spec.bounds(t)
        # beyond the samples |y_n - y_inf| <= tail: within both sides of the band's tail
        tail_limit = float(spec.lower_bounds(np.array([math.inf]))[0])
        tail = _tail_bound(All, c[rest], x[rest] - xinf)
        tail_ratio = math.inf if tail is None else (abs(yinf) + tail) / tail_limit
        if tail_ratio <= 1.0 or N >= MAX_HORIZON_SAMPLES:
            break
        N = min(2 * N, MAX_HORIZON_SAMPLES)
    if tail is None:
        out["reason"] = "the tail's Gramian failed its residual check (an ill-conditioned loop)"
    elif tail_ratio > 1.0:
        out["reason"] = (f"beyond {N} samples the tail bound {abs(yinf) + tail:.4g} is not "
                         f"within the band {tail_limit:.4g}")
    # certified: the tail bound holds within the band; a tail bound above it is an upper bound
    # too loose to say (a slow mode the output barely sees), not a violation: then the
    # samples' largest ratio is reported, labelled not certified
    out["certified"] = tail is not None and tail_ratio <= 1.0
    ratio = float(np.max(np.abs(y) / bound))
    s = first_sign(y)
    under = float(max(np.max(-s * y), 0.0))
    if spec.undershoot_max is not None:  # the swing back against the first deviation
        ratio = max(ratio, float(np.max(-s * y / spec.lower_bounds(t))))
    k_pk = int(np.argmax(np.abs(y)))
    rec = None
    if spec.recovery_band is not None:
        beyond = np.flatnonzero(np.abs(y) > spec.recovery_band)
        rec = float(t[beyond[-1] + 1]) if beyond.size and beyond[-1] + 1 < N else \
            (0.0 if not beyond.size else None)
    out.update({"ratio": max(ratio, tail_ratio) if out["certified"] else ratio,
                "samples_ratio": ratio, "peak": float(np.abs(y).max()), "undershoot": under,
                "peak_time_s": float(t[k_pk]), "recovery_time_s": rec, "horizon_samples": N,
                "tail_bound": tail, "y_inf": yinf, "t_s": t, "y": y})
    return out


def noise_certificate(loop, spec: NoiseSpec, sigma: float) -> dict:
    """The rms of the command (or output) of a sampled loop for white sensor noise (H2)."""
    A, Bn, Cy, dyn, Cu, Dk, _, _ = loop.closed_loop(None)
    rho = float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0
    if not rho < 1.0:
        return {"ratio": math.inf, "certified": False,
                "reason": f"the loop is unstable (spectral radius {rho:.6g})"}
    C, D = (Cu, Dk) if spec.signal == "command" else (Cy, dyn)
    sys = ct.ss(A, Bn, C, np.atleast_2d(D), loop.dt)
    h2 = float(ct.norm(sys, 2))
    if not math.isfinite(h2):
        # python-control's norm calls a pole within its tolerance of the unit circle unstable
        # and returns inf (a low-order DOB's loop at radius 0.99999); the Gramian exists
        scale = diagonal_scaling(A)
        Ab = A * scale[None, :] / scale[:, None]
        Bb, Cb = Bn / scale[:, None], np.atleast_2d(C) * scale
        W = sla.solve_discrete_lyapunov(Ab, Bb @ Bb.T)
        h2 = math.sqrt(max(float((Cb @ W @ Cb.T)[0, 0]) + float(np.atleast_2d(D)[0, 0]) ** 2,
                           0.0))
    rms = sigma * h2
    return {"ratio": rms / spec.rms_max, "rms": rms, "certified": True}


def _section_roots(row):
    """The poles of one section ``[b0, b1, b2, a0, a1, a2]`` as Arb balls (z = 0 left out).

    ``a0 z^2 + a1 z + a2 = 0`` solved in ball arithmetic from the section's own floats: the
    balls hold the true roots of the coefficients that ship.
    """
    arb, acb = flint.arb, flint.acb
    a0, a1, a2 = (float(x) for x in row[3:6])
    if a2 == 0.0:  # z (a0 z + a1): a root at 0 (a delay) and one at -a1/a0
        return [] if a1 == 0.0 else [acb(-arb(a1) / arb(a0))]
    disc = acb(arb(a1) * arb(a1) - 4 * arb(a0) * arb(a2)).sqrt()
    return [(-acb(a1) + sign * disc) / (2 * acb(a0)) for sign in (1, -1)]


def q_poles_certificate(sos, dt: float, spec: QPolesSpec) -> dict:
    """The least damping and longest time constant of the poles of Q_d's shipped sections.

    Every section's poles are enclosed in ball arithmetic (python-flint's Arb) from the
    section's own coefficients, mapped to ``s = ln(z) / dt`` in the same arithmetic, and
    the damping ``-Re s / |s|`` and time constant ``-1 / Re s`` reported are the worst
    within the balls: a rigorous bound for the filter that ships (a continuous Q's is its
    ZOH, the same s-plane poles). A pole at ``z = 0`` (a delay) decays in one sample and is
    left out; a ball that reaches the unit circle makes the ratio infinite.

    Returns
    -------
    dict
        ``ratio`` (the larger of ``damping_min / damping`` and ``time_constant_s /
        time_constant_max_s``: at most 1 met), ``damping``, ``time_constant_s``,
        ``least_damped_hz`` (that pole's natural frequency), ``poles`` (counted),
        ``certified``.
    """
    load(flint)
    out = {"poles": 0, "damping": 1.0, "time_constant_s": 0.0, "least_damped_hz": None,
           "certified": True, "ratio": 0.0}
    worst_d, worst_tc = math.inf, 0.0
    for row in np.asarray(sos, float):
        for z in _section_roots(row):
            out["poles"] += 1
            s = z.log() / dt
            sigma = float((-s.real).lower())
            if not (math.isfinite(sigma) and sigma > 0):
                out.update(ratio=math.inf, time_constant_s=math.inf,
                           reason=f"a pole of Q_d at |z| = {float(abs(z.mid())):.9g} is not "
                                  "certified inside the unit circle")
                return out
            damping = sigma / float(s.abs_upper())
            if damping < worst_d:
                worst_d = damping
                out["least_damped_hz"] = float(abs(complex(s.mid()))) / (2 * np.pi)
            worst_tc = max(worst_tc, 1.0 / sigma)
    if out["poles"] == 0:
        return out
    ratios = [0.0]
    if spec.damping_min is not None:
        ratios.append(spec.damping_min / worst_d)
    if spec.time_constant_max_s is not None:
        ratios.append(worst_tc / spec.time_constant_max_s)
    out.update(damping=float(min(worst_d, 1.0)), time_constant_s=worst_tc,
               ratio=float(max(ratios)))
    return out


def judge(problem, design) -> dict:
    """Every ``[specs]`` entry of the problem judged on the filters ``design`` ships.

    The disk margin of ``[specs.margin]`` by :func:`qdesign.loop.diskspec.judge_disk`.

    Returns
    -------
    dict
        ``{key: record}`` with ``ratio`` (value / bound; the worst over ``P_n`` and every
        ``[[plants]]`` entry), ``certified``, ``method`` (``"time_domain"``), ``spec``
        (what it asks), ``nominal`` and ``plants`` (each loop's record, samples dropped).
        Empty when the problem has no ``[specs]``.
    """
    specs = problem.specs
    if specs is None or design.Q is None:
        return {}
    T = design.dt or problem.dt_s
    dob = design.discretize(T, problem=problem)
    ctl = make_controller("C+dobc", problem, T, Q=dob)
    loops = {"P_n": build_loop(problem, ctl, dt=T)}
    for name, Pi, _ in problem.plants:
        loops[name] = build_loop(problem, ctl, plant=Pi, plant_name=name, dt=T)
    out = {}
    if specs.step is not None:
        n0 = int(math.ceil(specs.step.horizon_s / T)) if specs.step.horizon_s else 200
        if specs.step.recovery_time_s is not None:
            n0 = max(n0, int(math.ceil(2 * specs.step.recovery_time_s / T)))
        recs = {k: step_certificate(lp, specs.step, min(n0, MAX_HORIZON_SAMPLES))
                for k, lp in loops.items()}
        out[STEP] = _summary(recs, specs.step.describe())
    if specs.noise is not None:
        sigma = specs.noise.sigma(problem.loop)
        recs = {k: noise_certificate(lp, specs.noise, sigma) for k, lp in loops.items()}
        out[NOISE] = _summary(recs, specs.noise.describe(problem.loop))
    if specs.margin is not None:
        out[DISK] = judge_disk(problem, design)
    if specs.q_poles is not None:  # Q's own: the same on every loop
        rec = q_poles_certificate(dob.sos()["Q"], T, specs.q_poles)
        out[Q_POLES] = {"ratio": rec["ratio"], "worst": "Q", "certified": rec["certified"],
                        "method": "ball_arithmetic", "spec": specs.q_poles.describe(),
                        "nominal": rec, "plants": {}}
    return out


def _summary(recs: dict, what: str) -> dict:
    worst = max(recs, key=lambda k: recs[k]["ratio"])
    strip = {k: {f: v for f, v in r.items() if f not in ("t_s", "y")} for k, r in recs.items()}
    return {"ratio": float(recs[worst]["ratio"]), "worst": worst,
            "certified": all(r["certified"] for r in recs.values()), "method": "time_domain",
            "spec": what, "nominal": strip.pop("P_n"), "plants": strip}
