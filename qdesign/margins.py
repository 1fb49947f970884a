"""Stability margins of the loop that runs: classical and disk margins, on models and on data.

The loop is broken at the plant input of the problem's sampled loop: with the controller as it
runs (``u = -K y``, the DOB folded into ``K = (C + Q_d P_nd^-1) / (1 - Q_d)``, or C alone),

    L(z) = K(z) z^-D P_d(z)

with ``D`` the loop's delay in samples and ``P_d`` the ZOH-sampled plant (and sensor): the
nominal P_n, a ``[[plants]]`` entry, or a ``[[measurements]]`` entry at its own points, where
``P_d(e^{j w T})`` is taken as ``P_meas(j w) (1 - e^{-j w T}) / (j w T)`` (the ZOH's response;
aliasing neglected, which holds well below Nyquist; points at or above Nyquist are left out).

For each loop:

* the classical margins of :func:`control.stability_margins` (gain margin in dB, phase margin
  in degrees, and the delay margin ``PM / w_c`` in seconds and samples);
* the disk margin of :func:`control.disk_margins` with skew 0 (the balanced sensitivity
  ``(S - T)/2``, Blight, Dailey and Gangsaas 1994; Seiler, Packard and Gahinet 2020): the
  largest ``alpha`` such that the loop stays stable for every gain perturbation in the disk of
  ``(2 - alpha)/(2 + alpha) .. (2 + alpha)/(2 - alpha)``, with the gain and phase margins it
  guarantees and its frequency. On data the same formula at the measured points: a value that
  holds there, not between them (``judged_on`` says so).

On a model the margins are of a stable closed loop only (``stable`` is checked first, from the
closed loop's spectral radius); on data stability is the measured loops' own verdict
(:func:`qdesign.comparison.measured_loops`).
"""

from __future__ import annotations

import control as ct
import numpy as np

from .sim.sampled import build_loop

__all__ = ["sampled_open_loop", "margins_of_system", "margins_on_points", "loop_margins",
           "disk_alpha", "disk_gain_phase"]


def sampled_open_loop(problem, controller, plant=None) -> ct.StateSpace:
    """``L(z) = K(z) z^-D P_d(z)`` of the problem's sampled loop (plant: P_n or another)."""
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
    lv = np.asarray(lv, complex)
    with np.errstate(divide="ignore"):
        return 1.0 / np.abs(1.0 / (1.0 + lv) - 0.5)


def disk_gain_phase(alpha: float) -> tuple[float, float]:
    """``(gain margin dB, phase margin deg)`` guaranteed by a disk margin ``alpha`` (skew 0)."""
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


def margins_of_system(L, omega=None) -> dict:
    """Classical and disk margins of a discrete loop ``L`` (grid up to Nyquist for the disk)."""
    T = float(L.dt)
    if omega is None:
        nyq = np.pi / T
        omega = np.unique(np.concatenate([np.logspace(np.log10(nyq) - 6, np.log10(nyq), 3000),
                                          np.linspace(nyq / 3000, nyq, 2000)]))
        omega = omega[omega <= nyq * (1 - 1e-9)]
    # python-control's order: gm, pm, sm, w at the phase crossover, w at the gain crossover.
    # On frequency-response data: its polynomial method roots the loop's characteristic
    # polynomial, which for a DOB loop of 70 states in z finds crossings that are not there
    # (a "gain margin" of -0.0007 dB beside a disk margin of 1.01)
    gm, pm, _, w_pc, w_gc, _ = ct.stability_margins(ct.frd(L, omega))
    out = _classical(gm, pm, w_pc, w_gc, T)
    dm = ct.disk_margins(L, omega, skew=0.0, returnall=True)[0]
    i = int(np.argmin(dm))
    alpha = float(dm[i])
    dgm, dpm = disk_gain_phase(alpha)
    out.update(disk_margin=alpha, disk_gain_margin_db=dgm, disk_phase_margin_deg=dpm,
               disk_margin_hz=float(omega[i] / (2 * np.pi)), judged_on="model")
    out["_curve"] = (omega, np.asarray(dm, float))
    return out


def margins_on_points(lv, omega, T: float) -> dict:
    """The same margins from loop values ``lv`` at the points ``omega`` (rad/s) only.

    Crossovers are located between neighbouring points (linear in log frequency); the
    margins hold at the data, not between the points.
    """
    lv = np.asarray(lv, complex)
    w = np.asarray(omega, float)
    mag, ph = np.abs(lv), np.unwrap(np.angle(lv))
    pm = wp = gm = wg = None
    for i in range(w.size - 1):
        if (mag[i] - 1.0) * (mag[i + 1] - 1.0) <= 0 and mag[i] != mag[i + 1] and pm is None:
            f = (1.0 - mag[i]) / (mag[i + 1] - mag[i])
            wp = float(np.exp(np.log(w[i]) + f * (np.log(w[i + 1]) - np.log(w[i]))))
            phase = ph[i] + f * (ph[i + 1] - ph[i])
            pm = float(np.degrees((phase + 2 * np.pi) % (2 * np.pi) - np.pi))  # 180 + angle
        # phase crossover: the loop crosses the negative real axis
        a, b = lv[i], lv[i + 1]
        if gm is None and a.imag * b.imag <= 0 and (a.real < 0 or b.real < 0) and a.imag != b.imag:
            f = a.imag / (a.imag - b.imag)
            x = a.real + f * (b.real - a.real)
            if x < 0:
                gm = 1.0 / -x
                wg = float(np.exp(np.log(w[i]) + f * (np.log(w[i + 1]) - np.log(w[i]))))
    out = _classical(gm, pm, wg, wp, T)
    alpha = disk_alpha(lv)
    i = int(np.argmin(alpha))
    dgm, dpm = disk_gain_phase(float(alpha[i]))
    out.update(disk_margin=float(alpha[i]), disk_gain_margin_db=dgm, disk_phase_margin_deg=dpm,
               disk_margin_hz=float(w[i] / (2 * np.pi)),
               judged_on=f"data at {w.size} points")
    out["_curve"] = (w, alpha)
    return out


def _measured_loop(problem, controller, m, T, delay):
    """``(omega, L)`` of a measurement's loop at its points below Nyquist."""
    w = m.omega_rad_s
    keep = w < np.pi / T
    w = w[keep]
    z = np.exp(1j * w * T)
    zoh = (1 - 1 / z) / (1j * w * T)
    S = 1.0
    if problem.loop.sensor is not None:
        from .lti import freqresp

        S = freqresp(ct.tf(problem.loop.sensor.num, problem.loop.sensor.den), w)
    K = controller.K_eff(w, T)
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
    loops = [("nominal", None)] + [(n, P) for n, P, _ in problem.plants]
    out = {"nominal": None, "plants": {}, "data": {}}
    for name, P in loops:
        rho = build_loop(problem, controller, plant=P).spectral_radius()
        rec = {"stable": bool(rho < 1.0), "spectral_radius": rho}
        if rho < 1.0:
            rec.update(margins_of_system(sampled_open_loop(problem, controller, plant=P)))
        if not curves:
            rec.pop("_curve", None)
        if name == "nominal":
            out["nominal"] = rec
        else:
            out["plants"][name] = rec
    T = problem.dt_s
    for m in problem.measurements:
        w, lv = _measured_loop(problem, controller, m, T, problem.loop.delay_samples)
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
