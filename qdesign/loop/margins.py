"""Stability margins of the loop that runs: classical and disk margins, on models and on data.

The loop is broken at the plant input of the problem's sampled loop: with the controller as it
runs (``u = -K y``, the DOB folded into ``K = (C + Q_d P_nd^-1) / (1 - Q_d)``, or C alone),

    L(z) = K(z) z^-D P_d(z)

with ``D`` the loop's delay in samples and ``P_d`` the ZOH-sampled plant (and sensor): the
nominal P_n, a ``[[plants]]`` entry, or a ``[[measurements]]`` entry at its own points, where
``P_d(e^{j w T})`` is taken as ``P_meas(j w) (1 - e^{-j w T}) / (j w T)`` (the ZOH's response;
aliasing neglected, which holds well below Nyquist; points at or above Nyquist are left out).

For each loop:

* the classical margins (gain margin in dB, phase margin in degrees, the delay margin
  ``PM / w_c`` in seconds and samples), read from the loop's response on a dense grid up to
  Nyquist, as ``control.stability_margins`` reads them from frequency-response data;
* the disk margin of :func:`control.disk_margins` with skew 0 (the balanced sensitivity
  ``(S - T)/2``, Blight, Dailey and Gangsaas 1994; Seiler, Packard and Gahinet 2020): the
  largest ``alpha`` such that the loop stays stable for every gain perturbation in the disk of
  ``(2 - alpha)/(2 + alpha) .. (2 + alpha)/(2 - alpha)``, with the gain and phase margins it
  guarantees and its frequency. On data the same formula at the measured points: a value that
  holds there, not between them (``judged_on`` says so).

On a model the margins are of a stable closed loop only (``stable`` is checked first, from the
closed loop's spectral radius); on data stability is the measured loops' own verdict
(:func:`qdesign.harness.comparison.measured_loops`).
"""

from __future__ import annotations

import numpy as np

from ..core.errors import ProblemError
from ..core.heavy import ct
from ..core.lti import freqresp, ss_response
from ..problem import as_problem
from ..sim.controllers import Controller
from ..sim.sampled import build_loop

__all__ = ["sampled_open_loop", "margins_of_system", "margins_on_points", "loop_margins",
           "disk_alpha", "disk_gain_phase", "model_grid", "measured_loop"]


def _check_loop_args(problem, controller):
    """The problem (a name or path is loaded) with a controller, and a Controller."""
    problem = as_problem(problem)
    if not isinstance(controller, Controller):
        raise ProblemError(f"controller must be a qdesign.sim.controllers.Controller (the "
                           f"loop's C with or without the DOB), got a {type(controller).__name__}")
    if problem.controller is None:
        raise ProblemError(f"problem {problem.name!r} has no [controller]: there is no loop "
                           "whose margins to compute")
    return problem


def _check_T(T) -> float:
    if isinstance(T, bool) or not isinstance(T, (int, float, np.floating)) or \
            not np.isfinite(T) or T <= 0:
        raise ProblemError(f"the sample time T must be a positive number of seconds, got {T!r}")
    return float(T)


def _check_points(lv, omega) -> tuple[np.ndarray, np.ndarray]:
    try:
        lv, w = np.asarray(lv, complex), np.asarray(omega, float)
    except (TypeError, ValueError):
        raise ProblemError("loop values and frequencies must be arrays of numbers") from None
    if lv.ndim != 1 or w.shape != lv.shape or w.size < 2:
        raise ProblemError(f"loop values ({lv.size}) and frequencies ({w.size}) must be 1-d "
                           "arrays of one length, at least 2 points")
    if not (np.all(np.isfinite(w)) and np.all(w > 0) and np.all(np.diff(w) > 0)):
        raise ProblemError("the frequencies must be positive, finite and strictly increasing")
    return lv, w


def sampled_open_loop(problem, controller, plant=None) -> ct.StateSpace:
    """``L(z) = K(z) z^-D P_d(z)`` of the problem's sampled loop (plant: P_n or another)."""
    problem = _check_loop_args(problem, controller)
    loop = build_loop(problem, controller, plant=plant)
    T = loop.dt
    P = ct.ss(loop.plant)
    if loop.sensor is not None:
        P = ct.series(P, ct.ss(loop.sensor))
    Pd = ct.ss(ct.c2d(P, T, "zoh"))
    K = -ct.ss(controller.as_lti(T))  # as_lti is y -> u = -K y
    L = ct.series(Pd, K)
    if loop.delay:
        z = ct.tf([1.0], [1.0] + [0.0] * loop.delay, T)
        L = ct.series(ct.ss(z), L)
    return L


def disk_alpha(lv) -> np.ndarray:
    """Pointwise disk margin ``1 / |S - 1/2|`` (skew 0) of loop values ``lv``."""
    try:
        lv = np.asarray(lv, complex)
    except (TypeError, ValueError):
        raise ProblemError("loop values must be an array of numbers") from None
    with np.errstate(divide="ignore"):
        return 1.0 / np.abs(1.0 / (1.0 + lv) - 0.5)


def disk_gain_phase(alpha: float) -> tuple[float, float]:
    """``(gain margin dB, phase margin deg)`` guaranteed by a disk margin ``alpha`` (skew 0)."""
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float, np.floating)) or \
            np.isnan(alpha) or alpha < 0:
        raise ProblemError(f"a disk margin is a number >= 0, got {alpha!r}")
    if not np.isfinite(alpha) or alpha >= 2.0:
        return float("inf"), 90.0 if not np.isfinite(alpha) else float(
            np.degrees(2 * np.arctan(alpha / 2)))
    return (float(20 * np.log10((2 + alpha) / (2 - alpha))),
            float(np.degrees(2 * np.arctan(alpha / 2))))


def _classical(gm, pm, wg, wp, T) -> dict:
    def finite(x):
        return float(x) if x is not None and np.isfinite(x) else None

    pm = finite(pm)
    wp = finite(wp)
    delay = pm * np.pi / 180.0 / wp if pm is not None and wp and pm > 0 else None
    gm = finite(gm)
    return {"gain_margin_db": None if gm is None or gm <= 0 else float(20 * np.log10(gm)),
            "phase_margin_deg": pm,
            "phase_crossover_hz": None if finite(wg) is None else float(wg) / (2 * np.pi),
            "gain_crossover_hz": None if wp is None else wp / (2 * np.pi),
            "delay_margin_s": delay,
            "delay_margin_samples": None if delay is None else delay / T}


def _both_ways(gms) -> dict:
    """The upper and lower gain margins from the phase crossovers ``[(k, w)]``.

    A crossover where ``L = -1/k`` destabilises the loop at gain ``k``: ``k > 1`` is a gain
    increase (the upper margin, the smallest such ``k``, positive dB), ``k < 1`` a gain
    reduction (the lower margin, the largest such ``k``, negative dB). One number under
    "higher is better" hides which way the loop breaks; both are reported with their
    crossover frequencies (None where no crossover lies that way).
    """
    up = [(k, w) for k, w in gms if k > 1.0]
    down = [(k, w) for k, w in gms if k < 1.0]
    ku, wu = min(up) if up else (None, None)
    kd, wd = max(down) if down else (None, None)
    return {"gain_margin_upper_db": None if ku is None else float(20 * np.log10(ku)),
            "gain_margin_upper_hz": None if wu is None else wu / (2 * np.pi),
            "gain_margin_lower_db": None if kd is None else float(20 * np.log10(kd)),
            "gain_margin_lower_hz": None if wd is None else wd / (2 * np.pi)}


def model_grid(T: float, *, decades: float = 6.0, n_log: int = 3000,
               n_linear: int = 2000) -> np.ndarray:
    """A grid up to Nyquist (rad/s): log-spaced over ``decades`` and linear near Nyquist."""
    nyq = np.pi / _check_T(T)
    w = np.unique(np.concatenate([np.logspace(np.log10(nyq) - decades, np.log10(nyq), n_log),
                                  np.linspace(nyq / n_linear, nyq, n_linear)]))
    return w[w <= nyq * (1 - 1e-9)]


def margins_of_system(L, omega=None) -> dict:
    """Classical and disk margins of a discrete loop ``L`` on a dense grid up to Nyquist.

    The response is evaluated once (:func:`qdesign.core.lti.freqresp`, the block-triangular
    evaluation) and both margins are read from it (:func:`margins_on_points`): the disk
    margin is ``control.disk_margins``' formula (tests/test_margins.py holds them equal), and
    crossovers are located between grid points. python-control's own calls cost 0.65 s per
    loop here (``disk_margins`` evaluates the loop again by slycot, and
    ``stability_margins``' polynomial method finds crossings that are not there on a 70-state
    loop in z, its FRD method interpolates by splines), 16 loops for one compare.
    """
    if not isinstance(L, (ct.TransferFunction, ct.StateSpace)) or not ct.isdtime(L, strict=True):
        raise ProblemError(f"L must be a discrete control.TransferFunction or StateSpace (the "
                           f"sampled loop), got {type(L).__name__}")
    T = float(L.dt)
    omega = model_grid(T) if omega is None else _check_points(np.ones(np.size(omega)), omega)[1]
    out = margins_on_points(freqresp(L, omega), omega, T)
    out["judged_on"] = f"model, {omega.size} frequencies up to Nyquist"
    return out


def margins_on_points(lv, omega, T: float) -> dict:
    """The same margins from loop values ``lv`` at the points ``omega`` (rad/s) only.

    Every gain crossover (``|L| = 1``) and phase crossover (``L`` on the negative real axis)
    is located between neighbouring points (linear in log frequency); the phase margin is the
    smallest in magnitude, the gain margin the one nearest 0 dB (negative: a gain reduction
    destabilises). The margins hold at the points, not between them.
    """
    lv, w = _check_points(lv, omega)
    T = _check_T(T)
    mag, ph = np.abs(lv), np.unwrap(np.angle(lv))
    lw = np.log(w)
    pms, gms = [], []
    for i in range(w.size - 1):
        if (mag[i] - 1.0) * (mag[i + 1] - 1.0) <= 0 and mag[i] != mag[i + 1]:
            f = (1.0 - mag[i]) / (mag[i + 1] - mag[i])
            phase = ph[i] + f * (ph[i + 1] - ph[i])
            pm = float(np.degrees((phase + 2 * np.pi) % (2 * np.pi) - np.pi))  # 180 + angle
            pms.append((pm, float(np.exp(lw[i] + f * (lw[i + 1] - lw[i])))))
        a, b = lv[i], lv[i + 1]
        if a.imag * b.imag <= 0 and a.imag != b.imag:
            f = a.imag / (a.imag - b.imag)
            x = a.real + f * (b.real - a.real)
            if x < 0:
                gms.append((1.0 / -x, float(np.exp(lw[i] + f * (lw[i + 1] - lw[i])))))
    pm, wp = min(pms, key=lambda t: abs(t[0])) if pms else (None, None)
    gm, wg = min(gms, key=lambda t: abs(np.log(t[0]))) if gms else (None, None)
    out = _classical(gm, pm, wg, wp, T)
    out.update(_both_ways(gms))
    alpha = disk_alpha(lv)
    i = int(np.argmin(alpha))
    dgm, dpm = disk_gain_phase(float(alpha[i]))
    out.update(disk_margin=float(alpha[i]), disk_gain_margin_db=dgm, disk_phase_margin_deg=dpm,
               # the gain interval the disk guarantees, as control.disk_margins and MATLAB's
               # diskmargin give it: every gain in it keeps the loop stable
               disk_gain_interval_db=[-dgm, dgm],
               disk_margin_hz=float(w[i] / (2 * np.pi)),
               judged_on=f"data at {w.size} points")
    out["_curve"] = (w, alpha)
    return out


def _loop_response(loop, controller, w) -> np.ndarray:
    """``L(e^{j w T}) = K z^-D P_d`` from its factors' responses (each small, unlike L's).

    The same loop as :func:`sampled_open_loop` (``tests/test_margins.py``), a tenth of the
    time: the factors are evaluated apart, no 70-state resolvent.
    """
    T = loop.dt
    P = ct.ss(loop.plant)
    if loop.sensor is not None:
        P = ct.series(P, ct.ss(loop.sensor))
    z = np.exp(1j * w * T)
    pd = ss_response(ct.ss(ct.c2d(P, T, "zoh")), z)[0, 0]
    return controller.K_eff(w, T) * pd * z ** (-loop.delay)


def measured_loop(problem, controller, m, T, delay):
    """``(omega, L)`` of a measurement's loop at its points below Nyquist.

    ``L = K_eff P_meas F zoh z^-D``, or ``K_eff P_meas`` for data measured through the loop.
    """
    problem = _check_loop_args(problem, controller)
    T = _check_T(T)
    if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or delay < 0:
        raise ProblemError(f"delay must be a whole number of samples >= 0, got {delay!r}")
    w = m.omega_rad_s
    keep = w < np.pi / T
    w = w[keep]
    z = np.exp(1j * w * T)
    zoh = (1 - 1 / z) / (1j * w * T)
    S = 1.0
    if problem.loop.sensor is not None:
        S = freqresp(ct.tf(problem.loop.sensor.num, problem.loop.sensor.den), w)
    K = controller.K_eff(w, T)
    if m.through_loop:  # measured through the digital loop: ZOH, sensor and delays in it
        return w, K * m.response[keep]
    return w, K * m.response[keep] * S * zoh * z ** (-delay)


def loop_margins(problem, controller, *, curves: bool = False) -> dict:
    """Margins of the problem's sampled loop with ``controller``: nominal, plants, data.

    Returns
    -------
    dict
        ``{"nominal": {...}, "plants": {name: {...}}, "data": {name: {...}}}``; each record
        has ``stable`` and, when stable (or on data), the margins of :func:`margins_of_system`
        or :func:`margins_on_points`. With ``curves`` the disk margin against frequency rides
        along as ``_curve`` (for the figure; not JSON).
    """
    problem = _check_loop_args(problem, controller)
    loops = [("nominal", None)] + [(n, P) for n, P, _ in problem.plants]
    out = {"nominal": None, "plants": {}, "data": {}}
    for name, P in loops:
        loop = build_loop(problem, controller, plant=P)
        rho = loop.spectral_radius()
        rec = {"stable": bool(rho < 1.0), "spectral_radius": rho}
        if rho < 1.0:
            w = model_grid(loop.dt)
            rec.update(margins_on_points(_loop_response(loop, controller, w), w, loop.dt))
            rec["judged_on"] = f"model, {w.size} frequencies up to Nyquist"
        if not curves:
            rec.pop("_curve", None)
        if name == "nominal":
            out["nominal"] = rec
        else:
            out["plants"][name] = rec
    T = problem.dt_s
    for m in problem.measurements:
        w, lv = measured_loop(problem, controller, m, T, problem.loop.delay_samples)
        if w.size < 2:
            out["data"][m.name] = {"judged_on": "no measured point below Nyquist"}
            continue
        rec = margins_on_points(lv, w, T)
        rec["_nyquist"] = (w, lv)
        if not curves:
            rec.pop("_curve", None)
            rec.pop("_nyquist", None)
        out["data"][m.name] = rec
    return out
