"""Friction on one axis: the Stribeck curve of eq. (11) and the dynamic LuGre model (Fig. 2).

Both act on the velocity ``v`` of the axis relative to the frame it turns in, and both take
their parameters from the direction of ``v`` (Section II: f_m, and the static and Coulomb
torques, differ with the direction of rotation).
"""

from __future__ import annotations

import math

__all__ = ["stribeck_g", "friction_step"]


def stribeck_g(fp, v: float) -> float:
    """``M_c + (M_m - M_c) exp(-(v/omega_str)^2)`` for the direction of ``v`` (eq. (11))."""
    d = fp.pos if v >= 0.0 else fp.neg
    x = v / d.omega_str_rad_s
    return d.M_c_Nm + (d.M_m_Nm - d.M_c_Nm) * math.exp(-x * x)


def friction_step(fp, v: float, z: float, h: float) -> tuple[float, float, float]:
    """Friction over a step of ``h`` seconds at velocity ``v``: ``(torque_nonviscous, f_m, z_new)``.

    The viscous part ``f_m v`` is returned as its coefficient so that the integrator can
    evaluate it at each stage; the rest is held over the step.

    LuGre: ``dz/dt = v - sigma0 |v| z / g(v)``, ``F = sigma0 z + sigma1 dz/dt + f_m v``. With v
    held, the bristle equation is linear in z and is integrated exactly (it is stiff at speed:
    its rate sigma0 |v| / g reaches 1e4 1/s), and ``dz/dt`` is its mean over the step.
    """
    model = fp.model
    d = fp.pos if v >= 0.0 else fp.neg
    if model == "off":
        return 0.0, 0.0, z
    if model == "viscous":
        return 0.0, d.f_m_Nm_s, z
    g = stribeck_g(fp, v)
    if model == "stribeck":
        return math.tanh(v / fp.v_eps_rad_s) * g, d.f_m_Nm_s, z
    a = fp.sigma0_Nm_rad * abs(v) / g
    if a * h < 1e-9:
        z_new = z + h * v
    else:
        z_ss = v / a
        z_new = z_ss + (z - z_ss) * math.exp(-a * h)
    zdot = (z_new - z) / h
    zm = 0.5 * (z + z_new)
    return fp.sigma0_Nm_rad * zm + fp.sigma1_Nm_s_rad * zdot, d.f_m_Nm_s, z_new
