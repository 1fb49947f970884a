"""Time-domain simulation of the pod: base disturbance, two axes, digital velocity loops.

Per control period ``T`` (1 kHz): sample both gyros (noise, quantization), run the
controllers, push the commands through the delay line (one sample of computation plus
``extra_delay_samples``), hold them (ZOH), and integrate ``substeps`` steps of the
continuous model:

* the current loops (PI, R, L, back EMF) and the gyros are linear: integrated exactly over
  each step with their inputs held;
* the LuGre bristle state is integrated exactly with the velocity held (it is stiff);
* the rigid body (:mod:`qdesign.sim.gimbal`) by the explicit midpoint rule, with the viscous
  friction at each stage and the rest of the friction held over the step.

The halving test (``tests/test_sim.py``) shows the default step (``substeps=2``, 0.5 ms)
is converged to better than 0.1 dB in suppression.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from ..errors import ProblemError, SimulationDiverged
from .friction import friction_step
from .gimbal import accelerations, inertia_tuple
from .linear import drive_gains
from .params import DEG

__all__ = ["SimResult", "simulate", "fit_sinusoid", "default_timing"]

# A gimbal rate beyond this (rad/s, some 570 000 deg/s) is divergence, not motion.
_RATE_LIMIT = 1e4


@dataclass(frozen=True)
class SimResult:
    """One simulated run.

    Attributes
    ----------
    controller : str
    freq_hz : float
        Base disturbance frequency.
    t_s : numpy.ndarray
        Sample instants.
    omega_az_deg_s, omega_ey_deg_s : numpy.ndarray
        True inertial rates of the azimuth and elevation frames at the samples.
    base_deg_s : numpy.ndarray
        Base (disturbance platform) azimuth rate.
    u_az_A : numpy.ndarray
        Azimuth current command.
    suppression_db : float
        ``20 log10`` of the fitted steady-state amplitude of ``omega_az`` at ``freq_hz`` over
        the base amplitude.
    rms_deg_s, peak_deg_s : float
        RMS and peak of ``omega_az`` over the fit window.
    settle_s : float
        Start of the fit window.
    info : dict
    """

    controller: str
    freq_hz: float
    t_s: np.ndarray
    omega_az_deg_s: np.ndarray
    omega_ey_deg_s: np.ndarray
    base_deg_s: np.ndarray
    u_az_A: np.ndarray
    suppression_db: float
    rms_deg_s: float
    peak_deg_s: float
    settle_s: float
    info: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """The public JSON record of a run."""
        return {"controller": self.controller, "freq_hz": float(self.freq_hz),
                "suppression_db": float(self.suppression_db), "rms_deg_s": float(self.rms_deg_s),
                "peak_deg_s": float(self.peak_deg_s)}


def default_timing(freq_hz: float) -> tuple[float, float]:
    """``(settle_s, duration_s)``: 2 s plus two periods to settle, then at least 4 periods."""
    period = 1.0 / freq_hz
    settle = 2.0 + 2.0 * period
    return settle, settle + max(4.0 * period, 2.0)


def fit_sinusoid(t, x, freq_hz):
    """Least-squares ``a cos + b sin + c`` at ``freq_hz``: returns ``(amplitude, phase_rad)``."""
    w = 2 * np.pi * freq_hz
    M = np.column_stack([np.cos(w * t), np.sin(w * t), np.ones_like(t)])
    (a, b, _), *_ = np.linalg.lstsq(M, x, rcond=None)
    return float(np.hypot(a, b)), float(np.arctan2(-b, a))


def _exact(A, B, h):
    """Exact discretisation of ``x' = A x + B u`` with u held over ``h``."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = sla.expm(M * h)
    return E[:n, :n], E[:n, n:]


def _drive(P, h):
    if P.drive == "simple":
        a = math.exp(-h / P.tau_i_s)
        return "simple", a, 1.0 - a
    if P.drive != "pi":
        raise ProblemError(f"unknown drive {P.drive!r}; choose pi or simple")
    Kp, Ki = drive_gains(P)
    L, R, Kpwm, Kb = P.L_H, P.R_ohm, P.K_pwm_V, P.K_b_V_s_rad
    A = np.array([[-(R + Kpwm * Kp) / L, Kpwm / L], [-Ki, 0.0]])
    B = np.array([[Kpwm * Kp / L, -Kb / L], [Ki, 0.0]])
    Ad, Bd = _exact(A, B, h)
    return "pi", Ad.tolist(), Bd.tolist()


def _gyro(P, h):
    wg = 2 * np.pi * P.gyro_bandwidth_hz
    A = np.array([[0.0, 1.0], [-wg * wg, -2 * P.gyro_damping * wg]])
    B = np.array([[0.0], [wg * wg]])
    Ad, Bd = _exact(A, B, h)
    return Ad.tolist(), Bd.ravel().tolist()


def simulate(P, controller, freq_hz: float, *, elevation_controller=None,
             duration_s: float | None = None, settle_s: float | None = None,
             substeps: int = 2, seed: int = 0, amplitude_deg_s: float | None = None,
             drive_torque=None) -> SimResult:
    """Simulate the pod on the rotating platform with the given azimuth controller.

    Parameters
    ----------
    P : GimbalParams
    controller : qdesign.sim.controllers.Controller
        Azimuth velocity controller (reference 0, Section IV).
    freq_hz : float
        Frequency of the base's sinusoidal azimuth rate.
    elevation_controller : Controller, optional
        Elevation velocity controller (default: none; the elevation axis then holds still
        only through friction). The cross-coupling studies drive it with a torque instead.
    duration_s, settle_s : float, optional
        Length of the run and start of the fit window (default :func:`default_timing`).
    substeps : int
        Integration steps per control period.
    seed : int
        Seed of the gyro noise.
    amplitude_deg_s : float, optional
        Base rate amplitude (default ``P.base_amplitude_deg_s``).
    drive_torque : (str, float, float), optional
        ``(axis, amplitude_Nm, freq_hz)``: a sinusoidal (at 0 Hz constant) torque on ``"az"``
        or ``"el"`` (the cross-coupling measurement of Figs. 8-9).

    Returns
    -------
    SimResult
    """
    if not freq_hz > 0 and amplitude_deg_s != 0.0:
        raise ProblemError(f"freq_hz must be positive, got {freq_hz}")
    if substeps < 1:
        raise ProblemError("substeps must be at least 1")
    T = P.sample_time_s
    h = T / substeps
    st_default, dur_default = default_timing(freq_hz if freq_hz > 0 else 1.0)
    settle = st_default if settle_s is None else settle_s
    duration = dur_default if duration_s is None else duration_s
    if not 0 <= settle < duration:
        raise ProblemError("need 0 <= settle_s < duration_s")
    n_steps = int(round(duration / T))
    amp = (P.base_amplitude_deg_s if amplitude_deg_s is None else amplitude_deg_s) * DEG
    wb = 2 * np.pi * freq_hz
    I = inertia_tuple(P)  # noqa: E741
    Cm = P.C_m_Nm_A
    drive = _drive(P, h)
    gA, gB = _gyro(P, h)
    fp = P.friction
    rng = np.random.default_rng(seed)
    noise_sd = P.gyro_noise_deg_s_rthz * DEG * math.sqrt(0.5 / T)
    lsb = P.gyro_lsb_deg_s * DEG
    d = int(P.computation_delay_samples) + int(P.extra_delay_samples)
    # after appending u_k the oldest entry is u_(k-d): applied d samples after it was computed
    q_az = deque([0.0] * (d + 1), maxlen=d + 1)
    q_el = deque([0.0] * (d + 1), maxlen=d + 1)
    controller.reset()
    if elevation_controller is not None:
        elevation_controller.reset()
    noise = rng.standard_normal((n_steps, 2)) * noise_sd if noise_sd > 0 else None
    tq_axis, tq_amp, tq_hz = drive_torque if drive_torque else ("el", 0.0, 0.0)
    if tq_axis not in ("az", "el"):
        raise ProblemError(f"drive_torque axis must be 'az' or 'el', got {tq_axis!r}")
    wt = 2 * np.pi * tq_hz
    tq_a = tq_amp if tq_axis == "az" else 0.0
    tq_e = tq_amp if tq_axis == "el" else 0.0

    phi, theta, dphi, dtheta = 0.0, P.theta0_rad, 0.0, 0.0
    ia = xa = ie = xe = 0.0
    za = ze = 0.0
    ga1 = ga2 = ge1 = ge2 = 0.0
    out_t = np.empty(n_steps)
    out_az = np.empty(n_steps)
    out_ey = np.empty(n_steps)
    out_base = np.empty(n_steps)
    out_u = np.empty(n_steps)
    w_az, w_ey = 0.0, 0.0
    kind = drive[0]
    for k in range(n_steps):
        t = k * T
        # sample the gyros
        y_az, y_ey = ga1, ge1
        if noise is not None:
            y_az += noise[k, 0]
            y_ey += noise[k, 1]
        if lsb > 0:
            y_az = round(y_az / lsb) * lsb
            y_ey = round(y_ey / lsb) * lsb
        u_az = controller.step(y_az)
        u_el = elevation_controller.step(y_ey) if elevation_controller is not None else 0.0
        out_t[k], out_az[k], out_ey[k], out_u[k] = t, w_az, w_ey, u_az
        out_base[k] = amp * math.sin(wb * t)
        q_az.append(u_az)
        q_el.append(u_el)
        ira, ire = q_az[0], q_el[0]  # applied after the computation and extra delays
        for j in range(substeps):
            t0 = t + j * h
            tm = t0 + 0.5 * h
            r0 = amp * math.sin(wb * t0)
            dr0 = amp * wb * math.cos(wb * t0)
            rm = amp * math.sin(wb * tm)
            drm = amp * wb * math.cos(wb * tm)
            # current loops, exact over the step (back EMF from the velocity at its start)
            if kind == "pi":
                Ad, Bd = drive[1], drive[2]
                ia1 = Ad[0][0] * ia + Ad[0][1] * xa + Bd[0][0] * ira + Bd[0][1] * dphi
                xa = Ad[1][0] * ia + Ad[1][1] * xa + Bd[1][0] * ira + Bd[1][1] * dphi
                ie1 = Ad[0][0] * ie + Ad[0][1] * xe + Bd[0][0] * ire + Bd[0][1] * dtheta
                xe = Ad[1][0] * ie + Ad[1][1] * xe + Bd[1][0] * ire + Bd[1][1] * dtheta
            else:
                ia1 = drive[1] * ia + drive[2] * ira
                ie1 = drive[1] * ie + drive[2] * ire
            sw = math.sin(wt * tm) if wt else 1.0  # freq 0: a constant torque
            Tma = Cm * 0.5 * (ia + ia1) + tq_a * sw
            Tme = Cm * 0.5 * (ie + ie1) + tq_e * sw
            ia, ie = ia1, ie1
            # friction: bristles exact, the rest held; viscous part at each stage
            Fa, fa, za = friction_step(fp, dphi, za, h)
            Fe, fe, ze = friction_step(fp, dtheta, ze, h)
            # rigid body, explicit midpoint
            k1a, k1e, wa0, _ = accelerations(I, phi, theta, dphi, dtheta, 0.0, 0.0, r0, 0.0,
                                             0.0, dr0, Tma - Fa - fa * dphi,
                                             Tme - Fe - fe * dtheta)
            dphm = dphi + 0.5 * h * k1a
            dthm = dtheta + 0.5 * h * k1e
            k2a, k2e, _, _ = accelerations(I, phi + 0.5 * h * dphi, theta + 0.5 * h * dtheta,
                                           dphm, dthm, 0.0, 0.0, rm, 0.0, 0.0, drm,
                                           Tma - Fa - fa * dphm, Tme - Fe - fe * dthm)
            phi += h * dphm
            theta += h * dthm
            dphi += h * k2a
            dtheta += h * k2e
            # gyros, exact with the mean rate over the step
            r1 = amp * math.sin(wb * (t0 + h))
            w_az1 = r1 + dphi
            w_ey1 = dtheta
            ua = 0.5 * (wa0 + w_az1)
            ue = 0.5 * (w_ey + w_ey1)
            ga1, ga2 = (gA[0][0] * ga1 + gA[0][1] * ga2 + gB[0] * ua,
                        gA[1][0] * ga1 + gA[1][1] * ga2 + gB[1] * ua)
            ge1, ge2 = (gA[0][0] * ge1 + gA[0][1] * ge2 + gB[0] * ue,
                        gA[1][0] * ge1 + gA[1][1] * ge2 + gB[1] * ue)
            w_az, w_ey = w_az1, w_ey1
        if not (abs(dphi) < _RATE_LIMIT and abs(dtheta) < _RATE_LIMIT):  # NaN fails too
            raise SimulationDiverged(
                f"the {controller.name} loop diverged at t = {t:.3f} s ({freq_hz:g} Hz): a "
                f"gimbal rate passed {_RATE_LIMIT:g} rad/s", t_s=t, loop=controller.name)
    win = out_t >= settle
    az = out_az[win] / DEG
    amp_fit, phase = fit_sinusoid(out_t[win], az, freq_hz) if freq_hz > 0 else (0.0, 0.0)
    base_amp = amp / DEG
    supp = 20 * math.log10(max(amp_fit, 1e-300) / base_amp) if base_amp > 0 else float("nan")
    return SimResult(controller.name, float(freq_hz), out_t, out_az / DEG, out_ey / DEG,
                     out_base / DEG, out_u, supp, float(np.sqrt(np.mean(az**2))),
                     float(np.max(np.abs(az))), float(settle),
                     {"substeps": substeps, "phase_rad": phase, "amplitude_deg_s": amp_fit,
                      "duration_s": duration, "base_amplitude_deg_s": base_amp})
