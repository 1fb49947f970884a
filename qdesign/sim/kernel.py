"""The pod simulation's inner loop, compiled by numba.

Profiling ``qdesign compare`` showed a third of its time in the per-sample loop of
:func:`qdesign.sim.podsim.simulate` when it was plain Python (about 40 floating-point
statements per substep and three small filter updates per sample). This module is that loop
as one ``numba.njit`` function over plain arrays; the physics it calls (friction, rigid body)
are the functions of :mod:`qdesign.sim.friction` and :mod:`qdesign.sim.gimbal`, compiled.
Compiled code is cached on disk (``cache=True``), so only the first run after installing pays
the compile (a few seconds).
"""

from __future__ import annotations

import math

import numpy as np

from .friction import friction_step
from .gimbal import accelerations
from .jit import available as _numba_available
from .jit import jit

__all__ = ["run", "available"]

acc = jit(accelerations)


@jit
def out(C, D, x, e):
    acc_ = D * e
    for i in range(x.size):
        acc_ += C[i] * x[i]
    return acc_

@jit
def update(A, B, x, e):
    n = x.size
    y = np.empty(n)
    for i in range(n):
        s = B[i] * e
        for j in range(n):
            s += A[i, j] * x[j]
        y[i] = s
    for i in range(n):
        x[i] = y[i]

@jit
def step(ctl, x, y):
    """One controller sample: ``u = C(-y) - (F_y(y) - F_u(0))``, the states advanced."""
    (cA, cB, cC, cD, has_dob, yA, yB, yC, yD, uA, uB, uC, uD) = ctl
    xc, xy, xu = x
    u = out(cC, cD, xc, -y)
    update(cA, cB, xc, -y)
    if has_dob:
        u -= out(yC, yD, xy, y) - out(uC, uD, xu, 0.0)
        update(yA, yB, xy, y)
        update(uA, uB, xu, u)
    return u

@jit
def kernel(I, T,  # noqa: E741 (I: the inertia matrix, as in the equations)
           substeps, n_steps, amp, wb, Cm, drive_kind, dA, dB, ds, gA, gB, fr,
           noise, lsb, d, ctl_a, ctl_e, has_el, xa, xe, tq_a, tq_e, wt, theta0, limit, cmd_a,
           cmd_w):
    h = T / substeps
    q_az = np.zeros(d + 1)
    q_el = np.zeros(d + 1)
    phi, theta, dphi, dtheta = 0.0, theta0, 0.0, 0.0
    ia = xa_i = ie = xe_i = 0.0
    za = ze = 0.0
    ga1 = ga2 = ge1 = ge2 = 0.0
    out_t = np.empty(n_steps)
    out_az = np.empty(n_steps)
    out_ey = np.empty(n_steps)
    out_base = np.empty(n_steps)
    out_u = np.empty(n_steps)
    w_az, w_ey = 0.0, 0.0
    for k in range(n_steps):
        t = k * T
        y_az, y_ey = ga1, ge1
        if noise.shape[0] > 0:
            y_az += noise[k, 0]
            y_ey += noise[k, 1]
        if lsb > 0:
            y_az = round(y_az / lsb) * lsb
            y_ey = round(y_ey / lsb) * lsb
        u_az = step(ctl_a, xa, y_az) + cmd_a * math.sin(cmd_w * t)
        u_el = step(ctl_e, xe, y_ey) if has_el else 0.0
        out_t[k], out_az[k], out_ey[k], out_u[k] = t, w_az, w_ey, u_az
        out_base[k] = amp * math.sin(wb * t)
        q_az[k % (d + 1)] = u_az
        q_el[k % (d + 1)] = u_el
        ira, ire = q_az[(k + 1) % (d + 1)], q_el[(k + 1) % (d + 1)]
        for j in range(substeps):
            t0 = t + j * h
            tm = t0 + 0.5 * h
            r0 = amp * math.sin(wb * t0)
            dr0 = amp * wb * math.cos(wb * t0)
            rm = amp * math.sin(wb * tm)
            drm = amp * wb * math.cos(wb * tm)
            if drive_kind == 0:
                ia1 = dA[0, 0] * ia + dA[0, 1] * xa_i + dB[0, 0] * ira + dB[0, 1] * dphi
                xa_i = dA[1, 0] * ia + dA[1, 1] * xa_i + dB[1, 0] * ira + dB[1, 1] * dphi
                ie1 = dA[0, 0] * ie + dA[0, 1] * xe_i + dB[0, 0] * ire + dB[0, 1] * dtheta
                xe_i = dA[1, 0] * ie + dA[1, 1] * xe_i + dB[1, 0] * ire + dB[1, 1] * dtheta
            else:
                ia1 = ds[0] * ia + ds[1] * ira
                ie1 = ds[0] * ie + ds[1] * ire
            sw = math.sin(wt * tm) if wt != 0.0 else 1.0
            Tma = Cm * 0.5 * (ia + ia1) + tq_a * sw
            Tme = Cm * 0.5 * (ie + ie1) + tq_e * sw
            ia, ie = ia1, ie1
            Fa, fa, za = friction_step(fr, dphi, za, h)
            Fe, fe, ze = friction_step(fr, dtheta, ze, h)
            k1a, k1e, wa0, _ = acc(I, phi, theta, dphi, dtheta, 0.0, 0.0, r0, 0.0, 0.0, dr0,
                                   Tma - Fa - fa * dphi, Tme - Fe - fe * dtheta)
            dphm = dphi + 0.5 * h * k1a
            dthm = dtheta + 0.5 * h * k1e
            k2a, k2e, _, _ = acc(I, phi + 0.5 * h * dphi, theta + 0.5 * h * dtheta, dphm,
                                 dthm, 0.0, 0.0, rm, 0.0, 0.0, drm, Tma - Fa - fa * dphm,
                                 Tme - Fe - fe * dthm)
            phi += h * dphm
            theta += h * dthm
            dphi += h * k2a
            dtheta += h * k2e
            r1 = amp * math.sin(wb * (t0 + h))
            w_az1 = r1 + dphi
            w_ey1 = dtheta
            ua = 0.5 * (wa0 + w_az1)
            ue = 0.5 * (w_ey + w_ey1)
            ga1, ga2 = (gA[0, 0] * ga1 + gA[0, 1] * ga2 + gB[0] * ua,
                        gA[1, 0] * ga1 + gA[1, 1] * ga2 + gB[1] * ua)
            ge1, ge2 = (gA[0, 0] * ge1 + gA[0, 1] * ge2 + gB[0] * ue,
                        gA[1, 0] * ge1 + gA[1, 1] * ge2 + gB[1] * ue)
            w_az, w_ey = w_az1, w_ey1
        if not (abs(dphi) < limit and abs(dtheta) < limit):
            return out_t, out_az, out_ey, out_base, out_u, k
    return out_t, out_az, out_ey, out_base, out_u, -1



def available() -> bool:
    """True when numba imports."""
    return _numba_available()


def run(*args):
    """Run the compiled loop (compiled on first use, then loaded from the on-disk cache)."""
    return kernel(*args)
