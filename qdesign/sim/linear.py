"""Linear models of the simulated axis: the match with G_v, the loop delay, predictions.

Everything here is the small-signal model of :mod:`qdesign.sim.podsim` with friction
reduced to its viscous part: the reference the nonlinear simulation is checked against.
"""

from __future__ import annotations

import numpy as np

from ..core.heavy import ct, optimize
from ..core.lti import freqresp

__all__ = ["drive_gains", "axis_model", "current_to_rate", "estimate_loop_delay",
           "predicted_rate_response", "sampled_rate_response", "gyro_model",
           "margins_with_delay"]


def drive_gains(P) -> tuple[float, float]:
    """PI gains of the current loop (duty per A, duty per A s) cancelling the pole R/L.

    ``K_pwm (K_p + K_i/s) / (L s + R) = 1 / (tau_i s)``, so ``I_a / I_r = 1/(tau_i s + 1)``.
    """
    return P.L_H / (P.tau_i_s * P.K_pwm_V), P.R_ohm / (P.tau_i_s * P.K_pwm_V)


def _f_m(P) -> float:
    return 0.5 * (P.friction.pos.f_m_Nm_s + P.friction.neg.f_m_Nm_s)


def axis_model(P, axis: str = "az") -> ct.StateSpace:
    """Linearised axis (theta = 0, viscous friction), inputs ``[i_ref, r_base]``.

    States ``[omega, i, xi]`` (``[omega, i]`` for ``drive="simple"``); outputs
    ``[omega, i]``: the inertial rate of the axis and the motor current. ``r_base`` is the
    inertial rate of the frame the axis turns in (friction and back EMF see ``omega - r_base``).
    """
    J = P.J_az + P.J_ez if axis == "az" else P.J_ey
    f, Cm, Kb = _f_m(P), P.C_m_Nm_A, P.K_b_V_s_rad
    if P.drive == "simple":  # eq. (15): I_a / I_r = 1 / (tau_i s + 1), no back EMF
        A = np.array([[-f / J, Cm / J], [0.0, -1.0 / P.tau_i_s]])
        B = np.array([[0.0, f / J], [1.0 / P.tau_i_s, 0.0]])
        return ct.ss(A, B, np.eye(2), np.zeros((2, 2)))
    Kp, Ki = drive_gains(P)
    L, R, Kpwm = P.L_H, P.R_ohm, P.K_pwm_V
    # J w' = Cm i - f (w - r); L i' = Kpwm (Kp (i_ref - i) + xi) - R i - Kb (w - r);
    # xi' = Ki (i_ref - i)
    A = np.array([[-f / J, Cm / J, 0.0],
                  [-Kb / L, -(R + Kpwm * Kp) / L, Kpwm / L],
                  [0.0, -Ki, 0.0]])
    B = np.array([[0.0, f / J], [Kpwm * Kp / L, Kb / L], [Ki, 0.0]])
    C = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    return ct.ss(A, B, C, np.zeros((2, 2)))


def current_to_rate(P, axis: str = "az") -> ct.StateSpace:
    """Transfer from current command to inertial rate: the simulated G_v."""
    m = axis_model(P, axis)
    return ct.ss(m.A, m.B[:, :1], m.C[:1], m.D[:1, :1])


def gyro_model(P) -> ct.TransferFunction:
    """Second-order gyro: ``w_g^2 / (s^2 + 2 zeta w_g s + w_g^2)``."""
    wg = 2 * np.pi * P.gyro_bandwidth_hz
    return ct.tf([wg * wg], [1.0, 2 * P.gyro_damping * wg, wg * wg])


def margins_with_delay(L, delay_s, omega):
    """``(phase margin deg, gain margin dB, crossover rad/s)`` of ``L e^{-s delay}``.

    The margins ``control.stability_margins`` gives, with its choice among several crossings
    (the gain margin closest to 0 dB, the phase margin closest to 0), of the exact response:
    python-control takes a pure delay only as frequency-response data, whose spline it
    evaluates point by point in its root finding (0.7 s a call on 2000 points, most of the
    paper report's loop section). Here each crossing is bracketed on ``omega`` and refined by
    brentq on ``L(j w) e^{-j w delay}`` itself, so nothing is interpolated.
    """
    omega = np.asarray(omega, float)

    def H(w):
        return complex(freqresp(L, np.array([w]))[0]) * np.exp(-1j * w * delay_s)

    resp = freqresp(L, omega) * np.exp(-1j * omega * delay_s)
    # gain crossovers: |H| - 1 changes sign between two grid points
    mod = np.abs(resp) - 1.0
    wc = [optimize.brentq(lambda w: abs(H(w)) - 1.0, omega[i], omega[i + 1])
          for i in np.flatnonzero(np.diff(np.sign(mod)))]
    # phase crossovers: the angle of -H changes sign where H crosses the negative real axis
    arg = np.angle(-resp)
    w180 = [optimize.brentq(lambda w: np.angle(-H(w)), omega[i], omega[i + 1])
            for i in np.flatnonzero(np.diff(np.sign(arg))) if resp[i].real <= 0.0]
    pms = [np.remainder(np.degrees(np.angle(H(w))), 360.0) - 180.0 for w in wc]
    gms = [1.0 / abs(H(w)) for w in w180]
    pm = float(min(pms, key=abs)) if pms else float("inf")
    wgc = float(wc[int(np.argmin(np.abs(pms)))]) if pms else float("nan")
    gm = min(gms, key=lambda g: abs(np.log(g))) if gms else float("inf")
    gm_db = 20 * np.log10(gm) if np.isfinite(gm) and gm > 0 else np.inf
    return pm, float(gm_db), wgc


def estimate_loop_delay(problem, P=None, pm_deg: float = 54.3, gm_db: float = 10.2) -> dict:
    """The pure delay that gives C_v G_v the paper's stated margins (Section IV).

    The printed G_v and C_v alone give 13.85 Hz crossover and about 78 deg phase margin,
    not the stated 14.3 Hz, 54.3 deg and 10.2 dB. A delay ``T`` only turns the phase, so it
    keeps the crossover and can meet either margin, found here by root finding on a dense grid.

    Returns
    -------
    dict
        ``delay_pm_s``, ``delay_gm_s`` (the delay meeting each margin), ``crossover_hz``,
        ``pm_no_delay_deg``, and, when the simulation parameters ``P`` are given,
        ``extra_delay_samples``: the whole samples to add to ZOH (T/2), one sample of
        computation and the gyro's phase lag (as a delay at crossover) to reach ``delay_pm_s``.
    """
    L = ct.series(ct.ss(problem.controller), ct.ss(problem.plant))
    _, pm0, _, _, wc, _ = ct.stability_margins(L)
    # a delay turns the phase by omega T and leaves the crossover: exact for the phase margin
    T_pm = float(np.radians(pm0 - pm_deg) / wc)
    w = np.logspace(-1, 4, 2000)
    T_gm = optimize.brentq(lambda T: margins_with_delay(L, T, w)[1] - gm_db, 1e-4, 0.02)
    out = {"delay_pm_s": T_pm, "delay_gm_s": T_gm, "crossover_hz": wc / (2 * np.pi),
           "pm_no_delay_deg": pm0, "stated": {"pm_deg": pm_deg, "gm_db": gm_db}}
    if P is not None:
        Ts = P.sample_time_s
        g = np.asarray(gyro_model(P)(1j * wc)).ravel()[0]
        gyro_lag_s = -np.angle(g) / wc
        # ZOH (half a sample) and the computation delay are part of the loop delay already
        rest = T_pm - (0.5 + P.computation_delay_samples) * Ts - gyro_lag_s
        out.update({"gyro_lag_s": gyro_lag_s, "extra_delay_samples": int(max(0, round(rest / Ts)))})
    return out


def sampled_rate_response(Pi, Pr, Gy, K_eff, T: float, d: int, freq_hz) -> np.ndarray:  # noqa: N803
    """Fundamental of the sampled-data loop: ``omega / r_base`` at ``freq_hz`` (complex).

    The gyro samples ``y_k = (G P_r r)(kT) + (G P_i)_d(z) z^-d u_k`` (``(G P_i)_d`` the ZOH
    equivalent of gyro times current-to-rate), the controller makes ``u = -K_eff(z) y``, and
    the held command adds ``P_i(jw) ZOH(jw) z^-d u`` to the rate,
    ``ZOH(jw) = (1 - e^{-jwT}) / (jwT)``::

        omega / r = P_r - P_i ZOH z^-d K_eff G P_r / (1 + K_eff (G P_i)_d z^-d)

    Parameters
    ----------
    Pi, Pr, Gy : LTI systems
        Current command to rate, base rate to rate, gyro (continuous).
    K_eff : callable
        ``K_eff(omega, T)``: the controller from measured rate to command at ``e^{j omega T}``.
    T : float
        Sample time (s).
    d : int
        Samples of delay between computing and applying a command.
    """
    w = 2 * np.pi * np.atleast_1d(np.asarray(freq_hz, float))
    pi = np.asarray(ct.ss(Pi)(1j * w)).ravel()
    pr = np.asarray(ct.ss(Pr)(1j * w)).ravel()
    G = np.asarray(ct.ss(Gy)(1j * w)).ravel()
    z = np.exp(1j * w * T)
    zoh = (1 - 1 / z) / (1j * w * T)
    GPd = ct.c2d(ct.series(ct.ss(Pi), ct.ss(Gy)), T, "zoh")
    gpd = np.asarray(GPd(z)).ravel()
    K = K_eff(w, T)
    return pr - pi * zoh * z ** (-d) * K * G * pr / (1 + K * gpd * z ** (-d))


def predicted_rate_response(P, controller, freq_hz) -> np.ndarray:
    """Linear prediction of ``omega_az / r_base`` (complex) at ``freq_hz``, delays included.

    :func:`sampled_rate_response` with ``P_i`` and ``P_r`` from :func:`axis_model`, the gyro of
    ``P``, ``d = 1 + extra_delay_samples`` and ``K_eff`` from
    :meth:`qdesign.sim.controllers.Controller.K_eff`.
    """
    m = axis_model(P)
    Pi = ct.ss(m.A, m.B[:, :1], m.C[:1], m.D[:1, :1])
    Pr = ct.ss(m.A, m.B[:, 1:], m.C[:1], m.D[:1, 1:])
    return sampled_rate_response(Pi, Pr, gyro_model(P), controller.K_eff, P.sample_time_s,
                                 P.computation_delay_samples + P.extra_delay_samples, freq_hz)
