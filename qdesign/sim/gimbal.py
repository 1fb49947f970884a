"""Rigid-body dynamics of the two-axes gimbal, eqs. (1)-(9), by Newton-Euler.

Frames (Fig. 1): base B with inertial rate ``omega_B = (p, q, r)``; azimuth frame A turned by
``phi`` about B's z axis; elevation frame E turned by ``theta`` about A's y axis:

* ``omega_A = R_A(phi) omega_B + (0, 0, dphi)``, eq. (4) (the paper prints ``R_A[2, 2] = 0``;
  a rotation about z keeps z, so it is 1 here);
* ``omega_E = R_E(theta) omega_A + (0, dtheta, 0)``, eq. (5);
* eq. (8)-(9) for each body: ``tau = J omega_dot + omega x (J omega)`` in its own frame, with
  the inertia matrices of eqs. (6)-(7), products of inertia included.

The elevation motor supplies the y component of E's torque; the azimuth motor the z
component of A's torque plus E's reaction ``R_E^T tau_E``. Both are linear in
``(ddphi, ddtheta)``, giving a 2x2 mass matrix solved at every step. The coupling torques of
eqs. (12)-(13) are not added as formulas: they come out of these equations (with the
paper's D_xy, D_yz and K_** in the roles the rigid body gives them).
"""

from __future__ import annotations

import math

__all__ = ["inertia_tuple", "accelerations"]


def inertia_tuple(P) -> tuple:
    """The inertia parameters in the order :func:`accelerations` takes them."""
    return (P.J_ax, P.J_ay, P.J_az, P.D_xy, P.D_xz, P.D_yz,
            P.J_ex, P.J_ey, P.J_ez, P.K_xy, P.K_xz, P.K_yz)


def accelerations(I, phi, theta, dphi, dtheta, p, q, r, dp, dq, dr, Ta, Te):  # noqa: E741, N803
    """Angular accelerations of the two axes and the two gyro rates.

    Parameters
    ----------
    I : tuple
        :func:`inertia_tuple` of the parameters.
    phi, theta : float
        Azimuth and elevation angles (rad).
    dphi, dtheta : float
        Their rates relative to the frame each turns in (rad/s).
    p, q, r, dp, dq, dr : float
        Base inertial rates (rad/s) and their derivatives.
    Ta, Te : float
        Net torques on the azimuth and elevation axes (motor minus friction), N m.

    Returns
    -------
    (float, float, float, float)
        ``ddphi``, ``ddtheta``, ``omega_az`` (inertial rate of A about its z axis, the
        azimuth gyro's input) and ``omega_ey`` (of E about its y axis, the elevation gyro's).
    """
    Jax, Jay, Jaz, Dxy, Dxz, Dyz, Jex, Jey, Jez, Kxy, Kxz, Kyz = I
    c, s = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    # omega_A and its derivative at ddphi = 0
    a1 = c * p + s * q
    a2 = -s * p + c * q
    a3 = r + dphi
    al1 = c * dp + s * dq + dphi * a2
    al2 = -s * dp + c * dq - dphi * a1
    al3 = dr
    # omega_E and its derivative at ddphi = ddtheta = 0
    e1 = ct * a1 - st * a3
    e2 = a2 + dtheta
    e3 = st * a1 + ct * a3
    ep1 = ct * al1 - st * al3 - dtheta * e3
    ep2 = al2
    ep3 = st * al1 + ct * al3 + dtheta * e1
    # tau_E = J_E omega_E' + omega_E x (J_E omega_E)
    h1 = Jex * e1 + Kxy * e2 + Kxz * e3
    h2 = Kxy * e1 + Jey * e2 + Kyz * e3
    h3 = Kxz * e1 + Kyz * e2 + Jez * e3
    tE1 = Jex * ep1 + Kxy * ep2 + Kxz * ep3 + (e2 * h3 - e3 * h2)
    tE2 = Kxy * ep1 + Jey * ep2 + Kyz * ep3 + (e3 * h1 - e1 * h3)
    tE3 = Kxz * ep1 + Kyz * ep2 + Jez * ep3 + (e1 * h2 - e2 * h1)
    # tau_A z component = (J_A omega_A' + omega_A x J_A omega_A)_z + (R_E^T tau_E)_z
    g1 = Jax * a1 + Dxy * a2 + Dxz * a3
    g2 = Dxy * a1 + Jay * a2 + Dyz * a3
    tA3 = Dxz * al1 + Dyz * al2 + Jaz * al3 + (a1 * g2 - a2 * g1) + (-st * tE1 + ct * tE3)
    # mass matrix: d omega_A'/d ddphi = e_z, d omega_E'/d ddphi = u = (-st, 0, ct),
    # d omega_E'/d ddtheta = e_y
    M_aa = Jaz + st * st * Jex - 2.0 * st * ct * Kxz + ct * ct * Jez
    M_ae = -st * Kxy + ct * Kyz
    M_ee = Jey
    ra = Ta - tA3
    re = Te - tE2
    det = M_aa * M_ee - M_ae * M_ae
    return (M_ee * ra - M_ae * re) / det, (M_aa * re - M_ae * ra) / det, a3, e2
