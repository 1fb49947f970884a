"""Parameters of the two-axes gimbal simulation, each with its unit and where it comes from.

A problem-layer module (numpy only): a problem's ``[pod]`` table holds overrides of these
parameters, checked here (:func:`pod_overrides`) when the problem is read; the simulator
(:mod:`qdesign.sim`) reads them from here.

The paper gives the azimuth velocity plant ``G_v = 2.2 / ((0.075 s + 1)(0.001 s + 1))``
(Section IV) and the structure of Figs. 1-3 and eqs. (1)-(15), but no physical values. The
values here are *chosen* so that the linearised azimuth axis, current command to inertial
rate, is G_v:

* ``C_m / f_m = 2.2`` (rad/s)/A: the DC gain of G_v. With ``C_m = 1`` N m/A, ``f_m = 1/2.2``.
* ``J_az_eff / f_m = 0.075`` s: the mechanical pole of G_v, ``J_az_eff = J_az + J_ez`` at
  theta = 0 (the elevation frame rides on the azimuth axis).
* the current loop closes at ``tau_i = 0.001`` s (159 Hz, "above 100 Hz" in Section II and
  "above 120 Hz" in Section IV): G_v's second pole. The PI gains cancel the electrical pole
  ``R/L`` (eq. (14)); eq. (15)'s ``I_a/I_r = 1`` is the ``drive="simple"`` option.

The friction values, products of inertia, gyro and electrical values are assumptions of
plausible size for a small pod; every one is a parameter.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace

import numpy as np

from .errors import ProblemError

__all__ = ["DirectionalFriction", "FrictionParams", "GimbalParams", "DEG", "pod_overrides",
           "params_for_problem"]

DEG = np.pi / 180.0
F_M_NOMINAL = 1.0 / 2.2  # N m s/rad: C_m / f_m = 2.2, the DC gain of G_v
J_AZ_EFF = 0.075 * F_M_NOMINAL  # kg m^2: J / f_m = 0.075 s, G_v's mechanical pole


@dataclass(frozen=True)
class DirectionalFriction:
    """Friction of one direction of rotation, eq. (11).

    Attributes
    ----------
    M_c_Nm : float
        Coulomb friction torque.
    M_m_Nm : float
        Maximum static (breakaway) torque, above M_c.
    omega_str_rad_s : float
        Stribeck velocity.
    f_m_Nm_s : float
        Viscous coefficient (the one that sets G_v's pole; Section II: it differs with the
        direction of rotation).
    """

    M_c_Nm: float
    M_m_Nm: float
    omega_str_rad_s: float
    f_m_Nm_s: float


@dataclass(frozen=True)
class FrictionParams:
    """Friction on one axis, acting on the velocity relative to the frame it turns in.

    Attributes
    ----------
    model : str
        ``"lugre"`` (dynamic, Fig. 2), ``"stribeck"`` (the static curve of eq. (11), sign
        smoothed over ``v_eps_rad_s``), ``"viscous"`` (``f_m v`` only: the linear part) or
        ``"off"``.
    pos, neg : DirectionalFriction
        Parameters for positive and negative relative velocity.
    sigma0_Nm_rad : float
        LuGre bristle stiffness.
    sigma1_Nm_s_rad : float
        LuGre bristle damping.
    v_eps_rad_s : float
        Smoothing of sign(v) in the static model.
    """

    model: str = "lugre"
    pos: DirectionalFriction = DirectionalFriction(0.040, 0.060, 0.01, 0.95 * F_M_NOMINAL)
    neg: DirectionalFriction = DirectionalFriction(0.046, 0.068, 0.01, 1.05 * F_M_NOMINAL)
    sigma0_Nm_rad: float = 500.0
    sigma1_Nm_s_rad: float = 2.0
    v_eps_rad_s: float = 1e-3


def _viscous_only() -> FrictionParams:
    nominal = DirectionalFriction(0.0, 0.0, 0.01, F_M_NOMINAL)
    return FrictionParams(model="viscous", pos=nominal, neg=nominal)


@dataclass(frozen=True)
class GimbalParams:
    """All parameters of the simulated pod (SI units, named with them).

    Inertia matrices follow eqs. (6)-(7): ``J_A = [[J_ax, D_xy, D_xz], [D_xy, J_ay, D_yz],
    [D_xz, D_yz, J_az]]`` and likewise ``J_E`` with ``K_**``.
    """

    # eq. (6): azimuth frame (without the elevation frame), kg m^2
    J_ax: float = 0.020
    J_ay: float = 0.018
    J_az: float = J_AZ_EFF - 0.012
    D_xy: float = 2e-4
    D_xz: float = 2e-4
    D_yz: float = 2e-4
    # eq. (7): elevation frame; J_ez + J_az = J_AZ_EFF, J_ey = J_AZ_EFF (axes "consistent")
    J_ex: float = 0.010
    J_ey: float = J_AZ_EFF
    J_ez: float = 0.012
    K_xy: float = 5e-4
    K_xz: float = 5e-4
    K_yz: float = 5e-4
    # motor and drive, eq. (14)
    C_m_Nm_A: float = 1.0
    K_b_V_s_rad: float = 1.0
    R_ohm: float = 10.0
    L_H: float = 0.010
    K_pwm_V: float = 24.0
    tau_i_s: float = 0.001  # current closed loop, G_v's second pole
    drive: str = "pi"  # "pi": R, L, back EMF and the PI current loop; "simple": eq. (15)
    # friction (both axes alike)
    friction: FrictionParams = field(default_factory=FrictionParams)
    # gyro
    gyro_bandwidth_hz: float = 500.0
    gyro_damping: float = 0.7
    gyro_noise_deg_s_rthz: float = 0.002
    gyro_lsb_deg_s: float = 0.0  # quantization step (0: none)
    # digital control
    sample_time_s: float = 0.001  # 1 kHz (Section IV)
    computation_delay_samples: int = 1  # the command of sample k is applied at k + 1
    extra_delay_samples: int = 3  # beyond ZOH and the computation delay; see linear.py
    # base disturbance (Section IV): azimuth rate, 10 deg/s amplitude
    base_amplitude_deg_s: float = 10.0
    # initial elevation angle
    theta0_rad: float = 0.0

    def with_(self, **changes) -> GimbalParams:
        """A copy with some fields changed."""
        return replace(self, **changes)

    def linear(self) -> GimbalParams:
        """The same pod with friction reduced to its viscous part and no gyro noise."""
        return replace(self, friction=_viscous_only(), gyro_noise_deg_s_rthz=0.0,
                       gyro_lsb_deg_s=0.0)

    def to_dict(self) -> dict:
        """Plain dict (JSON)."""
        return asdict(self)


_STRING_FIELDS = {"drive": ("pi", "simple")}
# physical parameters that must be positive (a zero inductance or inertia divides by zero; a
# zero gyro bandwidth measures nothing) and those that may be zero but not negative
_POSITIVE = {"J_ax", "J_ay", "J_az", "J_ex", "J_ey", "J_ez", "C_m_Nm_A", "R_ohm", "L_H",
             "K_pwm_V", "tau_i_s", "gyro_bandwidth_hz", "gyro_damping"}
_NON_NEGATIVE = {"K_b_V_s_rad", "gyro_noise_deg_s_rthz", "gyro_lsb_deg_s"}
FRICTION_MODELS = ("lugre", "stribeck", "viscous", "off")


def pod_overrides(table: dict) -> dict:
    """Check ``[pod]`` parameter overrides: :class:`GimbalParams` field names with numbers.

    ``friction_model`` selects the friction model; the loop's sample time and delays come
    from ``[loop]`` and the base amplitude from ``[disturbance]``, not from here.

    Raises
    ------
    ProblemError
        On an unknown name or a value of the wrong type.
    """
    loop_keys = {"sample_time_s", "computation_delay_samples", "extra_delay_samples",
                 "base_amplitude_deg_s"}
    numeric = {f.name for f in fields(GimbalParams)} - loop_keys - {"drive", "friction"}
    out = {}
    for key, value in table.items():
        if key in loop_keys:
            raise ProblemError(f"pod.{key}: set it in [loop] / [disturbance], which the pod "
                               "model reads")
        if key == "friction_model":
            if value not in FRICTION_MODELS:
                raise ProblemError(f"pod.friction_model must be one of "
                                   f"{', '.join(FRICTION_MODELS)}, got {value!r}")
        elif key in _STRING_FIELDS:
            if value not in _STRING_FIELDS[key]:
                raise ProblemError(f"pod.{key} must be one of {', '.join(_STRING_FIELDS[key])}")
        elif key in numeric:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value):
                raise ProblemError(f"pod.{key} must be a finite number, got {value!r}")
            if key in _POSITIVE and not value > 0:
                raise ProblemError(f"pod.{key} must be positive, got {value!r}")
            if key in _NON_NEGATIVE and value < 0:
                raise ProblemError(f"pod.{key} must be >= 0, got {value!r}")
        else:
            raise ProblemError(f"pod has no parameter {key!r}; see qdesign/core/podparams.py")
        out[key] = value
    return out


def params_for_problem(problem) -> GimbalParams:
    """The pod's parameters for a problem with ``[pod]``: its overrides, its loop's timing."""
    P = GimbalParams()
    over = dict(problem.pod.params) if problem.pod is not None else {}
    model = over.pop("friction_model", None)
    if model is not None:
        P = replace(P, friction=replace(P.friction, model=model))
    P = replace(P, **over)
    changes = {"sample_time_s": problem.dt_s,
               "computation_delay_samples": problem.loop.computation_delay_samples,
               "extra_delay_samples": problem.loop.extra_delay_samples}
    if problem.disturbance.at == "base":
        changes["base_amplitude_deg_s"] = problem.disturbance.amplitude
    return replace(P, **changes)
