"""Friction on one axis: the Stribeck curve of eq. (11) and the dynamic LuGre model (Fig. 2).

Both act on the velocity ``v`` of the axis relative to the frame it turns in, and both take
their parameters from the direction of ``v`` (Section II: f_m, and the static and Coulomb
torques, differ with the direction of rotation). The parameters travel as one array
(:func:`friction_array`) so that the simulator's compiled loop can read them.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import jit

__all__ = ["stribeck_g", "friction_step", "friction_array", "MODELS"]

MODELS = {"off": 0, "viscous": 1, "stribeck": 2, "lugre": 3}
# friction_array layout: model, sigma0, sigma1, v_eps, then M_c, M_m, omega_str, f_m for
# positive velocity (4..7) and for negative velocity (8..11)
_POS, _NEG = 4, 8


def friction_array(fp) -> np.ndarray:
    """The parameters of a :class:`qdesign.sim.FrictionParams` as the array the model reads."""
    pos, neg = fp.pos, fp.neg
    return np.array([MODELS[fp.model], fp.sigma0_Nm_rad, fp.sigma1_Nm_s_rad, fp.v_eps_rad_s,
                     pos.M_c_Nm, pos.M_m_Nm, pos.omega_str_rad_s, pos.f_m_Nm_s,
                     neg.M_c_Nm, neg.M_m_Nm, neg.omega_str_rad_s, neg.f_m_Nm_s], float)


@jit
def stribeck_g(fr, v):
    """``M_c + (M_m - M_c) exp(-(v/omega_str)^2)`` for the direction of ``v`` (eq. (11))."""
    o = _POS if v >= 0.0 else _NEG
    x = v / fr[o + 2]
    return fr[o] + (fr[o + 1] - fr[o]) * math.exp(-x * x)


@jit
def friction_step(fr, v, z, h):
    """Friction over a step of ``h`` seconds at velocity ``v``: ``(torque_nonviscous, f_m, z_new)``.

    The viscous part ``f_m v`` is returned as its coefficient so that the integrator can
    evaluate it at each stage; the rest is held over the step.

    LuGre: ``dz/dt = v - sigma0 |v| z / g(v)``, ``F = sigma0 z + sigma1 dz/dt + f_m v``. With v
    held, the bristle equation is linear in z and is integrated exactly (it is stiff at speed:
    its rate ``sigma0 |v| / g`` reaches 1e4 1/s), and ``dz/dt`` is its mean over the step.
    """
    model = int(fr[0])
    fm = fr[(_POS if v >= 0.0 else _NEG) + 3]
    if model == 0:
        return 0.0, 0.0, z
    if model == 1:
        return 0.0, fm, z
    g = stribeck_g(fr, v)
    if model == 2:
        return math.tanh(v / fr[3]) * g, fm, z
    a = fr[1] * abs(v) / g
    if a * h < 1e-9:
        z_new = z + h * v
    else:
        z_ss = v / a
        z_new = z_ss + (z - z_ss) * math.exp(-a * h)
    zdot = (z_new - z) / h
    zm = 0.5 * (z + z_new)
    return fr[1] * zm + fr[2] * zdot, fm, z_new
