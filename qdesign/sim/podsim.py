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

import numpy as np

from ..core.errors import DependencyError, ProblemError, SimulationDiverged
from ..core.heavy import sla
from ..core.podparams import DEG
from .friction import friction_array
from .gimbal import inertia_tuple
from .kernel import available as kernel_available
from .kernel import run as run_kernel
from .linear import drive_gains
from .record import Disturbance, Run, measure

__all__ = ["simulate", "default_timing"]

# A gimbal rate beyond this (rad/s, some 570 000 deg/s) is divergence, not motion.
_RATE_LIMIT = 1e4


def default_timing(freq_hz: float) -> tuple[float, float]:
    """``(settle_s, duration_s)``: 2 s plus two periods to settle, then at least 4 periods."""
    period = 1.0 / freq_hz
    settle = 2.0 + 2.0 * period
    return settle, settle + max(4.0 * period, 2.0)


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
             drive_torque=None, current_command=None) -> Run:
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
    current_command : (float, float), optional
        ``(amplitude_A, freq_hz)``: a sinusoidal current command added to the azimuth
        controller's (an open-loop measurement of the axis with a zero controller).

    Returns
    -------
    qdesign.sim.record.Run
        ``y``: the azimuth inertial rate (deg/s), ``u``: the azimuth current command (A),
        ``d``: the base's rate (deg/s), ``traces["omega_ey_deg_s"]``: the elevation rate;
        ``value``: the gain from the base's rate to the azimuth rate (dB, the suppression).

    Raises
    ------
    SimulationDiverged
        When a gimbal rate grows past 1e4 rad/s (the time and the loop are in the message).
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
    # commands are applied d samples after they are computed (a ring buffer in the kernel)
    noise = rng.standard_normal((n_steps, 2)) * noise_sd if noise_sd > 0 else None
    tq_axis, tq_amp, tq_hz = drive_torque if drive_torque else ("el", 0.0, 0.0)
    if tq_axis not in ("az", "el"):
        raise ProblemError(f"drive_torque axis must be 'az' or 'el', got {tq_axis!r}")
    wt = 2 * np.pi * tq_hz
    tq_a = tq_amp if tq_axis == "az" else 0.0
    tq_e = tq_amp if tq_axis == "el" else 0.0

    if not kernel_available():
        raise DependencyError("numba is required for the simulator; install it with "
                              "'pip install numba'")
    fr = friction_array(fp)
    cmd = current_command if current_command is not None else (0.0, 0.0)
    dkind = 0 if drive[0] == "pi" else 1
    dA = np.asarray(drive[1] if dkind == 0 else np.zeros((2, 2)), float)
    dB = np.asarray(drive[2] if dkind == 0 else np.zeros((2, 2)), float)
    ds = np.array([drive[1], drive[2]] if dkind == 1 else [0.0, 0.0], float)
    ca, xa = _controller_arrays(controller)
    el = elevation_controller
    ce, xe = _controller_arrays(el if el is not None else controller)
    out_t, out_az, out_ey, out_base, out_u, k_div = run_kernel(
        I, T, substeps, n_steps, amp, wb, Cm, dkind, dA, dB, ds,
        np.asarray(gA, float), np.asarray(gB, float), fr,
        noise if noise is not None else np.zeros((0, 2)), lsb, d, ca, ce, el is not None,
        xa, xe, tq_a, tq_e, wt, float(P.theta0_rad), _RATE_LIMIT, float(cmd[0]),
        2 * np.pi * float(cmd[1]))
    if k_div >= 0:
        t = k_div * T
        raise SimulationDiverged(
            f"the {controller.name} loop diverged at t = {t:.3f} s ({freq_hz:g} Hz): a "
            f"gimbal rate passed {_RATE_LIMIT:g} rad/s", t_s=t, loop=controller.name)
    return _result(controller, freq_hz, out_t, out_az, out_ey, out_base, out_u, settle,
                   amp, substeps, duration)


def _result(controller, freq_hz, out_t, out_az, out_ey, out_base, out_u, settle, amp, substeps,
            duration) -> Run:
    """Measure the steady state of a run (the azimuth rate against the base's) and wrap it."""
    dist = Disturbance("sine", "base", amp / DEG, float(freq_hz))
    az = out_az / DEG
    value, rms, peak, info = measure(out_t, az, dist, settle)
    info.update(substeps=substeps, duration_s=duration)
    return Run(controller.name, "pod", dist, out_t, az, out_u, out_base / DEG, "gain_db", value,
               None, rms, peak, float(settle), units="deg/s",
               traces={"omega_ey_deg_s": out_ey / DEG}, info=info)


def _filter_arrays(f):
    if f is None:
        return np.zeros((0, 0)), np.zeros(0), np.zeros(0), 0.0
    return (np.ascontiguousarray(f.A, float), np.ascontiguousarray(f.B, float),
            np.ascontiguousarray(f.C, float), float(f.D))


def _controller_arrays(c):
    """``(matrices, states)`` of a Controller for the kernel (states zeroed)."""
    mats = (*_filter_arrays(c.C), c.F_y is not None, *_filter_arrays(c.F_y),
            *_filter_arrays(c.F_u))
    x = tuple(np.zeros(f.A.shape[0]) if f is not None else np.zeros(0)
              for f in (c.C, c.F_y, c.F_u))
    return mats, x
