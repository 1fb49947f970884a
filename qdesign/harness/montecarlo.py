"""Monte Carlo over perturbed plants: stability and worst-case rejection, vectorised.

Each sample draws (in this order, uniformly over ``[monte_carlo]``) a gain factor, a factor
on the time constant of each non-zero pole group of ``P_n`` (slowest first; a pole ``p``
becomes ``p / a``, a pair keeps its damping) and the loop's extra delay. The perturbed plant
``P_i = k P_n prod (1 - s/p) / (1 - a s/p)`` keeps P_n's zeros, integrators and DC gain
structure.

With a controller, the sampled-data loop of each sample (plant and sensor sampled exactly,
delay, controller with the DOB on the *nominal* P_n) is closed and judged by the eigenvalues
of its closed-loop matrix, all samples of one delay in one batched eigenvalue problem; the
rejection at the disturbance frequencies of the stable ones comes from the frequency
response of the same loop. Without a controller, the DOB's own loop ``1 + Delta_i Q`` of
eq. (17) is judged (continuous, ``Delta_i = P_i/P_n - 1``; the delay does not enter it).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..core.heavy import ct, sla
from ..core.lti import freqresp, zpk_data, zpk_to_ss
from ..core.parallel import in_worker
from ..core.podparams import params_for_problem
from ..problem.settings import perturbation_groups
from ..sim.linear import gyro_model

__all__ = ["Sample", "draw_samples", "perturbed_plant", "PlantBatch", "plant_batch",
           "monte_carlo", "dob_loop_monte_carlo"]


@dataclass(frozen=True)
class Sample:
    """One perturbed plant: gain factor, time-constant factor per pole group, extra delay."""

    gain: float
    scales: tuple
    extra_delay_samples: int


def draw_samples(problem, n: int | None = None, seed: int | None = None) -> list[Sample]:
    """The Monte Carlo samples of ``[monte_carlo]`` (``n`` and ``seed`` override it)."""
    mc = problem.monte_carlo
    n = mc.samples if n is None else n
    rng = np.random.default_rng(mc.seed if seed is None else seed)
    groups = perturbation_groups(np.atleast_1d(ct.poles(problem.plant)))
    ranges = mc.time_constants if len(mc.time_constants) == len(groups) else \
        mc.time_constants * len(groups)
    delay = mc.extra_delay_samples
    out = []
    for _ in range(n):
        k = rng.uniform(*mc.gain)
        scales = tuple(rng.uniform(*r) for r in ranges)
        dx = int(rng.integers(delay[0], delay[1] + 1)) if delay is not None else \
            problem.loop.extra_delay_samples
        out.append(Sample(k, scales, dx))
    return out


def perturbed_plant(problem, sample: Sample, base=None):
    """The perturbed plant ``(P_i, tau_slowest)`` of one Monte Carlo sample.

    ``P_i`` as zeros, poles and gain, and the perturbed time constant of its slowest real pole
    (None if it has none).

    ``base``: ``P_n``'s zeros, poles and gain, when the caller has them.
    """
    z, p, k = base if base is not None else zpk_of_plant(problem)
    groups = perturbation_groups(p)
    poles = [r for r in p if abs(r) == 0]
    gain = k * sample.gain
    tau = None
    for g, a in zip(groups, sample.scales):
        poles += [r / a for r in g]
        gain /= a ** len(g)
        if tau is None and len(g) == 1:
            tau = -a / g[0].real
    return (np.asarray(z), np.asarray(poles), gain), tau


def _companion(zpk):
    """A plant in controllable canonical form from its zeros, poles and gain (small orders)."""
    z, p, k = zpk
    den = np.real(np.poly(p))
    num = np.real(k * np.poly(z)) if len(z) else np.array([k])
    n = den.size - 1
    num = np.concatenate([np.zeros(n + 1 - num.size), num]) / den[0]
    den = den / den[0]
    A = np.zeros((n, n))
    A[0, :] = -den[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    D = num[0]
    C = (num[1:] - D * den[1:]).reshape(1, n)
    return A, B, C, np.array([[D]])


def _augmented_batch(zpks, sensor, T):
    """Batched exact ZOH sampling of plant (+ sensor): ``(Phi, Gamma, Cm, Dm)`` stacked."""
    mats = []
    S = sensor if sensor is not None else ct.ss([], [], [], [[1.0]])
    for zpk in zpks:
        Ap, Bp, Cp, Dp = _companion(zpk)
        n_p, n_s = Ap.shape[0], S.nstates
        A = np.block([[Ap, np.zeros((n_p, n_s))], [S.B @ Cp, S.A]])
        B = np.vstack([Bp, S.B @ Dp])
        Cm = np.hstack([S.D @ Cp, S.C])
        n = A.shape[0]
        M = np.zeros((n + 1, n + 1))
        M[:n, :n], M[:n, n:] = A, B
        mats.append((M * T, Cm, float((S.D @ Dp)[0, 0])))
    E = sla.expm(np.stack([m[0] for m in mats]))
    n = E.shape[1] - 1
    return E[:, :n, :n], E[:, :n, n:], np.stack([m[1] for m in mats]), \
        np.array([m[2] for m in mats])


def _zpk_response(zpks, s):
    """``P(s)`` of each plant at the points ``s`` (rows: plants)."""
    out = np.empty((len(zpks), s.size), complex)
    for i, (z, p, k) in enumerate(zpks):
        num = k * np.prod(s[None, :] - np.asarray(z)[:, None], axis=0) if len(z) else k
        out[i] = num / np.prod(s[None, :] - np.asarray(p)[:, None], axis=0)
    return out


def _closed_loop_batch(Phi, Gam, Cm, Dm, K, d):
    """Closed-loop matrices of a batch of sampled plants with controller K and delay d."""
    N, na = Phi.shape[0], Phi.shape[1]
    nk = K.nstates
    n = na + d + nk
    A = np.zeros((N, n, n))
    Ak, Bk, Ck, Dk = K.A, K.B[:, 0], K.C[0], float(K.D[0, 0])
    ik = slice(na + d, n)
    if d:
        last = na + d - 1
        ym = np.zeros((N, n))
        ym[:, :na] = Cm[:, 0, :]
        ym[:, last] += Dm
        cu = Dk * ym
        cu[:, ik] += Ck
        A[:, :na, :na] = Phi
        A[:, :na, last] = Gam[:, :, 0]
        A[:, na, :] = cu
        for j in range(1, d):
            A[:, na + j, na + j - 1] = 1.0
    else:
        ym = np.zeros((N, n))
        ym[:, :na] = Cm[:, 0, :]
        cu = Dk * ym
        cu[:, ik] += Ck
        A[:, :na, :] = Gam[:, :, 0][:, :, None] * cu[:, None, :]
        A[:, :na, :na] += Phi
    A[:, ik, :] = Bk[None, :, None] * ym[:, None, :]
    A[:, ik, ik] += Ak
    return A


def _spectral_radii(A, workers: int = 2):
    """Largest |eigenvalue| of each matrix of a batch, in threads (LAPACK releases the GIL).

    One thread inside a :mod:`qdesign.core.parallel` worker, whose siblings hold the other cores.
    """
    if in_worker() or workers < 2:
        return np.max(np.abs(np.linalg.eigvals(A)), axis=1)
    parts = np.array_split(np.arange(A.shape[0]), max(1, min(workers, A.shape[0])))
    with ThreadPoolExecutor(len(parts)) as pool:
        radii = pool.map(lambda i: np.max(np.abs(np.linalg.eigvals(A[i])), axis=1), parts)
    return np.concatenate(list(radii))


def _discrete_response(Phi, Gam, C, D, z):
    """``C (zI - Phi)^-1 Gam + D`` for a batch of systems at the points ``z``."""
    N, n = Phi.shape[0], Phi.shape[1]
    eye = np.eye(n)
    M = z[None, :, None, None] * eye - Phi[:, None, :, :]
    X = np.linalg.solve(M, np.broadcast_to(Gam[:, None, :, :], (N, z.size, n, 1)))
    return (C[:, None, :, :] @ X)[..., 0, 0] + D[:, None]


@dataclass(frozen=True)
class PlantBatch:
    """The perturbed plants of one Monte Carlo draw, sampled: shared by every controller.

    Attributes
    ----------
    draws : list of Sample
    zpks, taus : tuple
        Each plant's zeros, poles and gain, and its slowest time constant.
    Phi, Gam, Cm, Dm : numpy.ndarray
        The plant (and sensor) sampled exactly at ``problem.dt_s``, stacked.
    delays : numpy.ndarray
        Each sample's loop delay in samples.
    sensor : control.StateSpace or None
    """

    draws: list
    zpks: tuple
    taus: tuple
    Phi: np.ndarray
    Gam: np.ndarray
    Cm: np.ndarray
    Dm: np.ndarray
    delays: np.ndarray
    sensor: object


def plant_batch(problem, *, samples=None, seed=None, response="sampled") -> PlantBatch:
    """Draw and sample the perturbed plants once (see :func:`monte_carlo`)."""
    draws = draw_samples(problem, samples, seed)
    base = zpk_of_plant(problem)
    zpks, taus = zip(*(perturbed_plant(problem, s, base) for s in draws))
    sensor = _sensor(problem, response)
    Phi, Gam, Cm, Dm = _augmented_batch(zpks, sensor, problem.dt_s)
    delays = np.array([problem.loop.computation_delay_samples + s.extra_delay_samples
                       for s in draws])
    return PlantBatch(draws, zpks, taus, Phi, Gam, Cm, Dm, delays, sensor)


def monte_carlo(problem, controller, *, samples=None, seed=None, freqs_hz=None,
                response="sampled", plants: PlantBatch | None = None) -> dict:
    """Fraction of perturbed plants the loop keeps stable, and the worst rejection.

    Parameters
    ----------
    problem : Problem
    controller : qdesign.sim.controllers.Controller
        The loop's controller at ``problem.dt_s`` (with the DOB on the nominal P_n).
    samples, seed : int, optional
        Override ``[monte_carlo]``.
    freqs_hz : sequence of float, optional
        Disturbance frequencies (default: the problem's).
    response : str
        ``"sampled"``: the rejection at the samples of the problem's disturbance (input or
        output); ``"pod"``: the two-axes gimbal's base-rate path (:mod:`qdesign.sim.linear`).
    plants : PlantBatch, optional
        The draw of :func:`plant_batch` with the same ``samples``, ``seed`` and ``response``
        (a comparison measures every design on one draw).

    Returns
    -------
    dict
        ``fraction_stable``, ``worst_rejection_db`` per frequency, the settings.
    """
    T = problem.dt_s
    freqs = tuple(freqs_hz or problem.disturbance_freqs_hz)
    b = plants or plant_batch(problem, samples=samples, seed=seed, response=response)
    draws, zpks, taus, sensor, delays = b.draws, b.zpks, b.taus, b.sensor, b.delays
    Phi, Gam, Cm, Dm = b.Phi, b.Gam, b.Cm, b.Dm
    K = ct.ss(controller.as_lti(T))
    stable = np.zeros(len(draws), bool)
    for d in np.unique(delays):
        idx = np.flatnonzero(delays == d)
        A = _closed_loop_batch(Phi[idx], Gam[idx], Cm[idx], Dm[idx], K, int(d))
        stable[idx] = _spectral_radii(A) < 1.0
    worst = {f: -np.inf for f in freqs}
    ok = np.flatnonzero(stable)
    if ok.size and freqs:
        resp = _rejection(problem, controller, [zpks[i] for i in ok],
                          [taus[i] for i in ok], Phi[ok], Gam[ok], Cm[ok], Dm[ok],
                          delays[ok], freqs, sensor, response)
        for j, f in enumerate(freqs):
            worst[f] = float(np.max(20 * np.log10(np.abs(resp[:, j]))))
    mc = problem.monte_carlo
    return {"samples": len(draws), "fraction_stable": float(stable.mean()),
            "worst_rejection_db": {f"{f:g}": (v if np.isfinite(v) else None)
                                   for f, v in worst.items()},
            "ranges": mc.to_dict(), "seed": mc.seed if seed is None else seed,
            "loop": "sampled-data loop with the controller, the DOB on the nominal P_n"}


def _sensor(problem, response):
    if response == "pod":
        return ct.ss(gyro_model(params_for_problem(problem)))
    if problem.loop.sensor is not None:
        return ct.ss(ct.tf(problem.loop.sensor.num, problem.loop.sensor.den))
    return None


def _rejection(problem, controller, zpks, taus, Phi, Gam, Cm, Dm, delays, freqs, sensor,
               response):
    """Output over disturbance at each frequency for each (stable) sample, complex."""
    T = problem.dt_s
    w = 2 * np.pi * np.asarray(freqs, float)
    z = np.exp(1j * w * T)
    k = controller.K_eff(w, T)  # u = -K_eff y
    lag = z[None, :] ** (-delays[:, None])
    S = sensor if sensor is not None else ct.ss([], [], [], [[1.0]])
    s_c = np.array([complex(S(1j * wj)) for wj in w])[None, :]
    pi = _zpk_response(zpks, 1j * w)
    spd = _discrete_response(Phi, Gam, Cm, Dm, z)
    if response == "pod":
        # the pod's base rate couples through the viscous friction, 1/(tau_m s + 1), and the
        # held command acts through ZOH(j w) P_i(j w) (sim.linear.sampled_rate_response)
        pr = 1.0 / (1j * w[None, :] * np.asarray(taus, float)[:, None] + 1.0)
        zoh = ((1 - 1 / z) / (1j * w * T))[None, :]
        return pr - pi * zoh * lag * k * s_c * pr / (1 + k * spd * lag)
    g_dy = pi if problem.disturbance.at == "input" else np.ones_like(pi)
    if sensor is not None:  # the output at the samples: P_d alone, without the sensor
        P0, G0, C0, D0 = _augmented_batch(zpks, None, T)
        pd = _discrete_response(P0, G0, C0, D0, z)
    else:
        pd = spd
    ym = s_c * g_dy / (1.0 + spd * lag * k)
    return g_dy - pd * lag * k * ym


def dob_loop_monte_carlo(problem, Q, *, samples=None, seed=None) -> dict:
    """Fraction of perturbed plants for which the DOB's loop ``1 + Delta_i Q`` is stable.

    Eq. (17): with the DOB alone (no controller) the loop is stable iff ``1 + Delta_i Q`` has
    no zero in the closed right half plane; both factors are stable, so the closed loop of Q
    and ``Delta_i`` is judged by its poles. The delay of ``[monte_carlo]`` does not enter.
    """
    Q = ct.ss(Q)
    if ct.isdtime(Q, strict=True):
        return {"samples": 0, "fraction_stable": None,
                "note": "the DOB-loop Monte Carlo is defined for a continuous Q"}
    draws = draw_samples(problem, samples, seed)

    z0, p0, k0 = zpk_of_plant(problem)
    stable = []
    max_gain = []
    for s in draws:
        (z, p, k), _ = perturbed_plant(problem, s, (z0, p0, k0))
        # Delta_i = P_i / P_n - 1: the shared zeros and integrators cancel exactly
        keep_old = [r for r in p0 if abs(r) > 0]
        keep_new = [r for r in p if abs(r) > 0]
        ratio = zpk_to_ss(np.array(keep_old), np.array(keep_new), k / k0)
        Delta = ct.parallel(ratio, ct.ss([], [], [], [[-1.0]]))
        cl = ct.feedback(Q, Delta)
        poles = np.linalg.eigvals(cl.A) if cl.nstates else np.zeros(0)
        stable.append(bool(np.all(poles.real < 0)))
        w = np.logspace(-3, 7, 400)

        max_gain.append(float(np.max(np.abs(freqresp(Delta, w) * freqresp(Q, w)))))
    return {"samples": len(draws), "fraction_stable": float(np.mean(stable)),
            "worst_delta_q_on_grid": float(np.max(max_gain)),
            "loop": "1 + Delta_i Q of eq. (17) (DOB alone; the delay does not enter)",
            "ranges": problem.monte_carlo.to_dict()}


def zpk_of_plant(problem):
    """Zeros, poles and gain of ``P_n``."""
    return zpk_data(ct.ss(problem.plant))
