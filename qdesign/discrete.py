"""The filters a DOB runs: ``Q_d`` and ``Q_d P_nd^-1`` at a sample time, as state space and SOS.

Two discretisations, the simulator's and the export's alike (``[loop] dob_filters``):

* ``exact`` (:data:`METHOD`): a continuous Q is sampled by ZOH, and ``Q P_n^-1`` is formed as
  ``Q_d P_nd^-1`` with the ZOH-sampled nominal plant ``P_nd``, whose one sample of delay
  cancels ``Q_d``'s, so that the DOB is exact on the sampled nominal plant. It needs ``P_nd``
  minimum phase: a double integrator samples to a zero at -1, a plant of relative degree 3 or
  more to zeros outside the unit circle, and those are refused with the zeros named;
* ``separate`` (:data:`METHOD_SEPARATE`): ``Q`` and ``Q P_n^-1`` (proper and stable, since
  ``P_n`` is minimum phase) are sampled by ZOH each, stable at every sample time but exact on
  the sampled plant only as ``dt -> 0``;
* ``auto`` (the default): ``exact`` when ``P_nd`` is minimum phase, else ``separate``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control as ct
import numpy as np

from .errors import ProblemError
from .lti import dc_gain, zeros

__all__ = ["METHOD", "METHOD_SEPARATE", "DiscreteDOB", "discretize", "dob_filters", "estimator",
           "sampled_plant", "sos_of", "sos_system", "sos_response", "METHODS"]

METHOD = "zoh: Q_d = ZOH(Q); Q_d P_nd^-1 with P_nd = ZOH(P_n), exact on the sampled P_n"
METHOD_SEPARATE = "zoh-separate: Q_d = ZOH(Q); ZOH(Q P_n^-1) (the sampled P_n is not minimum " \
    "phase)"
METHODS = ("auto", "exact", "separate")


def sampled_plant(problem, T: float) -> ct.StateSpace:
    """The ZOH-sampled nominal plant ``P_nd``."""
    return ct.ss(ct.c2d(ct.ss(problem.plant), T, "zoh"))


def _sampled_inverse(problem, T):
    """``(Pinv, zeros)``: ``(z P_nd)^-1`` and the zeros of ``P_nd``; None if not biproper."""
    Pd = sampled_plant(problem, T)
    Dp = float((Pd.C @ Pd.B)[0, 0])
    if abs(Dp) < 1e-12 * max(1.0, float(np.abs(Pd.C @ Pd.A @ Pd.B).max())):
        return None, None
    Cp = Pd.C @ Pd.A
    Ainv = Pd.A - Pd.B @ Cp / Dp
    return ct.ss(Ainv, Pd.B / Dp, -Cp / Dp, np.array([[1.0 / Dp]]), T), np.linalg.eigvals(Ainv)


def resolve_method(problem, T: float, method: str | None = None) -> str:
    """``exact`` or ``separate`` for ``method`` (default ``[loop] dob_filters``)."""
    method = method or problem.loop.dob_filters
    if method not in METHODS:
        raise ProblemError(f"dob filters must be one of {', '.join(METHODS)}, got {method!r}")
    if method != "auto":
        return method
    _, z = _sampled_inverse(problem, T)
    return "exact" if z is not None and np.all(np.abs(z) < 1 - 1e-9) else "separate"


def _separate(problem, Q, Qd, T):
    """``ZOH(Q P_n^-1)``: the continuous product (proper, stable), sampled."""
    from .lti import weighted

    if ct.isdtime(Q, strict=True):
        raise ProblemError("a discrete Q runs only with the exact DOB filters (Q_d P_nd^-1)")
    num = np.atleast_1d(np.squeeze(problem.plant.den[0][0]))
    den = np.atleast_1d(np.squeeze(problem.plant.num[0][0]))
    Fy = ct.ss(ct.c2d(weighted(ct.tf(num, den), Q), T, "zoh"))
    return Fy, Qd, {"Q_order": int(Qd.nstates), "method": METHOD_SEPARATE}


def estimator(Fy, Qd, Pinv=None) -> ct.StateSpace:
    """The DOB's estimate ``d_hat = F_y y - Q_d u`` as one system from ``[y, u]``.

    With the exact filters (``F_y = z Q_d (z P_nd)^-1``, ``Pinv = (z P_nd)^-1``) both paths
    share one copy of Q_d's states: with ``w = Pinv y`` and ``Q_d = (A, B, C, 0)``,
    ``z Q_d w - Q_d u = C (zI - A)^-1 (A B w - B u) + C B w``, so ``x+ = A x + A B w - B u``,
    ``d_hat = C x + C B w``: the order of Q_d plus that of Pinv, where the two filters in
    parallel carry Q_d's states twice (a loop matrix twice the size for every eigenvalue and
    response computed on it). With separate filters (``Pinv`` None) it is the two in parallel.
    """
    T = Qd.dt
    if Pinv is None:
        both = ct.append(ct.ss(Fy), ct.ss(Qd))  # inputs [y, u], outputs [F_y y, Q_d u]
        return ct.ss(both.A, both.B, both.C[:1] - both.C[1:], both.D[:1] - both.D[1:], T)
    Aw, Bw, Cw, Dw = Pinv.A, Pinv.B, Pinv.C, Pinv.D
    Aq, Bq, Cq = Qd.A, Qd.B, Qd.C
    nw, nq = Aw.shape[0], Aq.shape[0]
    A = np.block([[Aw, np.zeros((nw, nq))], [Aq @ Bq @ Cw, Aq]])
    B = np.block([[Bw, np.zeros((nw, 1))], [Aq @ Bq @ Dw, -Bq]])
    C = np.hstack([Cq @ Bq @ Cw, Cq])
    D = np.hstack([Cq @ Bq @ Dw, np.zeros((1, 1))])
    return ct.ss(A, B, C, D, T)


def dob_filters(problem, Q, T: float, method: str | None = None, *, with_estimator=False):
    """``(Q_d P_nd^-1, Q_d, info)`` as discrete state-space systems for the sample time ``T``.

    Parameters
    ----------
    method : str, optional
        ``exact``, ``separate`` or ``auto`` (default: the problem's ``[loop] dob_filters``).
    with_estimator : bool
        Also return the two filters as one system (:func:`estimator`), fourth.

    Raises
    ------
    ProblemError
        If a discrete Q has another sample time or no delay, or (``exact``) if the sampled
        nominal plant has more than one sample of delay or a zero on or outside the unit
        circle (then ``P_nd^-1`` is unstable).
    """
    Q = ct.ss(Q)
    method = resolve_method(problem, T, method)
    if Q.isdtime(strict=True):
        if abs(Q.dt - T) > 1e-12 * T:
            raise ProblemError(f"discrete Q has dt = {Q.dt} s, the control period is {T} s")
        Qd = Q
    else:
        Qd = ct.ss(ct.c2d(Q, T, "zoh"))
    if abs(Qd.D[0, 0]) > 0:
        raise ProblemError("Q needs at least one sample of delay in the DOB (D = 0)")
    if method == "separate":
        Fy, Qd, info = _separate(problem, Q, Qd, T)
        return (Fy, Qd, info, estimator(Fy, Qd)) if with_estimator else (Fy, Qd, info)
    # z P_nd is biproper when P_nd has exactly one sample of delay
    Pinv, z = _sampled_inverse(problem, T)
    if Pinv is None:
        raise ProblemError(f"the nominal plant sampled at {T:g} s has more than one sample of "
                           "delay: P_nd^-1 is not causal")
    if np.any(np.abs(z) >= 1.0 - 1e-9):
        bad = z[np.abs(z) >= 1.0 - 1e-9]
        raise ProblemError(f"the nominal plant sampled at dt = {T:g} s has zeros on or outside "
                           f"the unit circle ({', '.join(f'{x:.4g}' for x in bad)}; sampling "
                           f"zeros of a relative-degree-{problem.relative_degree} plant): "
                           "P_nd^-1 and Q_d P_nd^-1 would be unstable (use the separate "
                           "filters: [loop] dob_filters or --method separate)")
    zQ = ct.ss(Qd.A, Qd.B, Qd.C @ Qd.A, Qd.C @ Qd.B, T)
    Fy = ct.series(Pinv, zQ)  # (z Q_d) (z P_nd)^-1 = Q_d P_nd^-1
    info = {"Q_order": int(Qd.nstates), "P_nd_zeros": [complex(x) for x in z],
            "method": METHOD}
    return (Fy, Qd, info, estimator(Fy, Qd, Pinv)) if with_estimator else (Fy, Qd, info)


def sos_of(sys) -> np.ndarray:
    """Second-order sections ``[[b0, b1, b2, 1, a1, a2], ...]`` (in z^-1) of a discrete SISO system.

    Sections from ``scipy.signal.zpk2sos`` (its pairing of poles with the nearest zeros).
    ``zpk2sos`` writes ``k prod(z - z_i) / prod(z - p_j)`` with zeros at the origin added to
    match the poles, i.e. ``z^r`` times the system when it has relative degree ``r``; the
    ``r`` samples of delay are put back by shifting numerators that end in a zero.
    """
    from scipy.signal import zpk2sos

    sys = ct.ss(sys)
    if sys.nstates == 0:
        return np.array([[float(sys.D[0, 0]), 0.0, 0.0, 1.0, 0.0, 0.0]])
    p = np.linalg.eigvals(sys.A)
    zz = zeros(sys)
    # fast continuous poles sample to z ~ 1e-17 and meet zeros as small: each such pair is
    # z / z = 1 to within their size, and their zpk is ill-conditioned; they cancel here
    tiny = 1e-9
    p, zz = list(p), list(zz)
    for zero in [x for x in zz if abs(x) < tiny]:
        near = [i for i, x in enumerate(p) if abs(x) < tiny]
        if near:
            p.pop(near[0])
            zz.remove(zero)
    p, zz = np.array(p, complex), np.array(zz, complex)
    r = p.size - zz.size
    k = float(sys.D[0, 0]) if r == 0 else float(
        (sys.C @ np.linalg.matrix_power(sys.A, r - 1) @ sys.B)[0, 0])
    sos = zpk2sos(zz, p, k)
    for _ in range(r):  # multiply the cascade by z^-1, one section at a time
        for row in sos[::-1]:
            if row[2] == 0.0:
                row[:3] = [0.0, row[0], row[1]]
                break
        else:  # pragma: no cover - zpk2sos always adds r zeros at the origin
            raise ProblemError("could not place the delay of the filter in its sections")
    return sos


def sos_system(sos: np.ndarray, dt: float) -> ct.StateSpace:
    """The cascade of the sections as one discrete state-space system (for certification)."""
    sys = ct.ss([], [], [], [[1.0]], dt)
    for b0, b1, b2, a0, a1, a2 in np.asarray(sos, float):
        num = np.array([b0, b1, b2]) / a0
        den = np.array([1.0, a1 / a0, a2 / a0])
        while den.size > 1 and den[-1] == 0.0 and num[-1] == 0.0:
            num, den = num[:-1], den[:-1]
        sys = ct.series(sys, ct.ss(ct.tf(num, den, dt)))
    return sys


def sos_response(sos: np.ndarray, z) -> np.ndarray:
    """The cascade's response at complex points ``z`` (from the coefficients themselves)."""
    z = np.asarray(z, complex)
    zi = 1.0 / z
    h = np.ones_like(z)
    for b0, b1, b2, a0, a1, a2 in np.asarray(sos, float):
        h = h * (b0 + b1 * zi + b2 * zi * zi) / (a0 + a1 * zi + a2 * zi * zi)
    return h


@dataclass(frozen=True)
class DiscreteDOB:
    """The two filters of a DOB at one sample time.

    Attributes
    ----------
    dt : float
    method : str
        How they were obtained (:data:`METHOD`).
    Q_d : control.StateSpace
        ``Q`` sampled (applied to the command u).
    Q_Pn_inv : control.StateSpace
        ``Q_d P_nd^-1`` (applied to the measurement y); ``d_hat = Q_Pn_inv y - Q_d u``.
    info : dict
    """

    dt: float
    method: str
    Q_d: ct.StateSpace
    Q_Pn_inv: ct.StateSpace
    info: dict = field(default_factory=dict)

    def sos(self) -> dict:
        """``{"Q": sos, "Q_Pn_inv": sos}`` as arrays of ``[b0, b1, b2, a0, a1, a2]`` rows."""
        return {"Q": sos_of(self.Q_d), "Q_Pn_inv": sos_of(self.Q_Pn_inv)}

    def dc_gain(self) -> float:
        """``Q_d(1)``."""
        return dc_gain(self.Q_d)


def discretize(problem, Q, dt: float, method: str | None = None) -> DiscreteDOB:
    """The DOB filters of ``Q`` for ``problem`` at sample time ``dt`` (see :func:`dob_filters`)."""
    from .options import check_positive

    dt = check_positive(dt, "dt", upper=10.0)
    Fy, Qd, info = dob_filters(problem, Q, dt, method)
    return DiscreteDOB(dt, info["method"], Qd, Fy, info)
