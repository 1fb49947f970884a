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

A Q designed in z for the loop (:func:`loop_model`) needs neither: it is
``Q_d = z^-d B_u(z^-1) X(z)``, with ``B_u`` the zeros of ``P_nd`` on, outside or near the unit
circle (``|z| >= [loop] carry_zero_radius``, 0.9 by default: a sampling zero near -1 inverted
would be a pole of the DOB ringing near Nyquist), normalised to unit DC gain, and ``d`` the
delay the DOB models (``[loop] dob_delay_samples``), so that
``Q_d (z^-d P_nd)^-1 = X(z) R(z)`` with the unstable zeros cancelled in the algebra, never
numerically: the filters are exact on the sampled nominal loop at every sample time.

Whatever the route, the DOB's nominal model is ``z^-d P_nd``: the filter on the command is
``z^-d Q_d``, the one on the measurement ``Q_d P_nd^-1``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import ProblemError
from .heavy import ct, signal
from .lti import dc_gain, pair_roots, section_ss, weighted, zeros
from .memo import per_problem
from .options import check_positive

__all__ = ["METHOD", "METHOD_SEPARATE", "METHOD_LOOP", "DiscreteDOB", "discretize",
           "dob_filters", "estimator", "sampled_plant", "sos_of", "sos_system", "sos_response",
           "METHODS", "LoopModel", "loop_model", "loop_filters", "delay_line", "ZERO_RADIUS",
           "carried_radius", "POLE_FLAG_DISTANCE"]

METHOD = "zoh: Q_d = ZOH(Q); Q_d P_nd^-1 with P_nd = ZOH(P_n), exact on the sampled P_n"
METHOD_SEPARATE = "zoh-separate: Q_d = ZOH(Q); ZOH(Q P_n^-1) (the sampled P_n is not minimum " \
    "phase)"
METHOD_LOOP = "z: Q_d = z^-d B_u X designed in z; Q_d (z^-d P_nd)^-1 = X R, exact on the " \
    "sampled nominal loop"
METHODS = ("auto", "exact", "separate")
# a sampled zero at least this far out is carried by Q_d (P_nd^-1 would be unstable or
# marginal); the zero at -1 of a sampled double integrator lands here up to rounding
ZERO_RADIUS = 1.0 - 1e-6
# a pole of a shipped filter this close to the unit circle (away from z = 1) is flagged
POLE_FLAG_DISTANCE = 0.02


def sampled_plant(problem, T: float) -> ct.StateSpace:
    """The ZOH-sampled nominal plant ``P_nd``."""
    return ct.ss(ct.c2d(ct.ss(problem.plant), T, "zoh"))


def delay_line(d: int, T: float) -> ct.StateSpace:
    """``z^-d`` as a shift register (the identity for ``d = 0``)."""
    if d == 0:
        return ct.ss([], [], [], [[1.0]], T)
    B = np.zeros((d, 1))
    B[0, 0] = 1.0
    C = np.zeros((1, d))
    C[0, -1] = 1.0
    return ct.ss(np.eye(d, k=-1), B, C, [[0.0]], T)


def _fir(taps, T: float) -> ct.StateSpace:
    """``sum_k taps[k] z^-k`` as a shift register."""
    taps = np.asarray(taps, float)
    n = taps.size - 1
    if n == 0:
        return ct.ss([], [], [], [[taps[0]]], T)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    return ct.ss(np.eye(n, k=-1), B, taps[1:].reshape(1, -1), [[taps[0]]], T)


@dataclass(frozen=True)
class LoopModel:
    """The DOB's sampled nominal model ``z^-d P_nd`` at one sample time, factored for design.

    ``P_nd = c z^-delta b_u(z) b_s(z) / (z^-? a(z))`` as polynomials in z: ``b_u`` holds the
    zeros carried by Q_d (:func:`carried_radius`), ``b_s`` the others, ``delta``
    the samples of delay of ``P_nd`` (1 for a strictly proper plant).

    Attributes
    ----------
    dt : float
    delay_samples : int
        ``d``, the loop delay the DOB models.
    zeros : numpy.ndarray
        The zeros of ``P_nd`` that Q_d must carry.
    prefilter : control.StateSpace
        The fixed factor of every admissible ``Q_d``: ``z^-d prod (1 - z_i z^-1)/(1 - z_i)``.
    inverse : control.StateSpace
        ``z^-1 R``, proper and stable, with ``Q_d (z^-d P_nd)^-1 = (z X) (z^-1 R)``.
    plant_zeros : numpy.ndarray
        Every zero of ``P_nd``.
    """

    dt: float
    delay_samples: int
    zeros: np.ndarray
    prefilter: ct.StateSpace
    inverse: ct.StateSpace
    plant_zeros: np.ndarray

    def describe(self) -> str:
        """One line: the delay and the zeros Q_d carries."""
        z = ", ".join(f"{complex(x).real:.4g}" if abs(complex(x).imag) < 1e-12 else
                      f"{complex(x):.4g}" for x in self.zeros)
        zeros = f"the sampled plant's zeros {z}" if self.zeros.size else \
            "no sampled plant zero on or outside the unit circle"
        return f"Q_d carries z^-{self.delay_samples} and {zeros} (dt = {self.dt:g} s)"


def carried_radius(problem) -> float:
    """Zeros of ``P_nd`` at least this far out are carried by Q_d, never inverted.

    ``[loop] carry_zero_radius`` (0.9 by default), and never beyond :data:`ZERO_RADIUS`:
    a zero on or outside the unit circle is always carried.
    """
    return min(problem.loop.carry_zero_radius, ZERO_RADIUS)


def _poly_coeffs(tf_part) -> np.ndarray:
    c = np.atleast_1d(np.squeeze(np.asarray(tf_part, float)))
    nz = np.flatnonzero(np.abs(c) > 1e-14 * np.abs(c).max(initial=0.0))
    return c[nz[0]:] if nz.size else np.zeros(1)


def loop_model(problem, T: float, delay_samples: int | None = None) -> LoopModel:
    """The factored sampled model of the DOB's nominal loop (see :class:`LoopModel`).

    Parameters
    ----------
    problem : Problem
    T : float
        Sample time (s).
    delay_samples : int, optional
        Default ``[loop] dob_delay_samples`` (the computation delay unless stated).

    Raises
    ------
    ProblemError
        If the sampled plant has more than one sample of delay.
    """
    d = problem.loop.dob_delay if delay_samples is None else int(delay_samples)
    return per_problem(problem, ("loop_model", float(T), d), lambda: _loop_model(problem, T, d))


def _loop_model(problem, T: float, d: int) -> LoopModel:
    Pd = ct.tf(ct.c2d(ct.ss(problem.plant), T, "zoh"))
    b = _poly_coeffs(Pd.num[0][0])
    a = _poly_coeffs(Pd.den[0][0])
    a, b = a / a[0], b / a[0]
    delta = a.size - b.size
    if delta > 1:
        raise ProblemError(f"the nominal plant sampled at {T:g} s has {delta} samples of "
                           "delay: its inverse is not causal")
    c = float(b[0])
    z = np.roots(b) if b.size > 1 else np.zeros(0, complex)
    out = np.abs(z) >= carried_radius(problem)
    zu, zs = z[out], z[~out]
    bu = np.real(np.poly(zu)) if zu.size else np.ones(1)
    bs = np.real(np.poly(zs)) if zs.size else np.ones(1)
    g = float(np.sum(bu))  # b_u(1)
    # prefilter z^-d prod(1 - z_i z^-1)/(1 - z_i): taps in ascending powers of z^-1
    taps = np.concatenate([np.zeros(d), bu / g])
    prefilter = _fir(taps, T)
    # z^-1 R = a(z) / (g c z^(n_u + 1) b_s(z))
    den = g * c * np.concatenate([bs, np.zeros(zu.size + 1)])
    inverse = ct.ss(ct.tf(a, den, T))
    return LoopModel(T, d, zu, prefilter, inverse, z)


def loop_filters(problem, X, model: LoopModel):
    """``(F_y, Q_d, info)`` of a Q designed in z: ``Q_d = prefilter X``, ``F_y = (z X)(z^-1 R)``.

    ``X`` is the free part (strictly proper, discrete at ``model.dt``).
    """
    X = ct.ss(X)
    T = model.dt
    if not X.isdtime(strict=True) or abs(X.dt - T) > 1e-12 * T:
        raise ProblemError(f"the free part of Q_d must be discrete with dt = {T:g} s")
    if abs(X.D[0, 0]) > 0:
        raise ProblemError("the free part of Q_d needs one sample of delay (D = 0)")
    Qd = ct.series(X, model.prefilter)
    zX = ct.ss(X.A, X.B, X.C @ X.A, X.C @ X.B, T)
    Fy = ct.series(zX, model.inverse)
    info = {"Q_order": int(Qd.nstates), "method": METHOD_LOOP,
            "dob_delay_samples": model.delay_samples,
            "P_nd_zeros": [complex(x) for x in model.plant_zeros],
            "zeros_in_Q_d": [complex(x) for x in model.zeros]}
    return Fy, Qd, info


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
    # a continuous Q cannot carry a zero of P_nd (its Q_d is ZOH(Q)): a zero inside the unit
    # circle, near it or not, is inverted here, and the pole it leaves in Q_d P_nd^-1 is
    # flagged by DiscreteDOB.poles_report; a design in z carries it (loop_model)
    return "exact" if z is not None and np.all(np.abs(z) < 1 - 1e-9) else "separate"


def _separate(problem, Q, Qd, T):
    """``ZOH(Q P_n^-1)``: the continuous product (proper, stable), sampled."""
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
    d = problem.loop.dob_delay
    if Q.isdtime(strict=True):
        if abs(Q.dt - T) > 1e-12 * T:
            raise ProblemError(f"discrete Q has dt = {Q.dt} s, the control period is {T} s")
        if d:
            raise ProblemError(f"a discrete Q given without its structure cannot model the "
                               f"{d}-sample delay of the DOB: pass the Design (or its "
                               "discretize()) instead, or set [loop] dob_delay_samples = 0")
        Qd = Q
    else:
        Qd = ct.ss(ct.c2d(Q, T, "zoh"))
    if abs(Qd.D[0, 0]) > 0:
        raise ProblemError("Q needs at least one sample of delay in the DOB (D = 0)")
    if method == "separate":
        Fy, Qd, info = _separate(problem, Q, Qd, T)
        info["dob_delay_samples"] = d
        Qd = ct.series(Qd, delay_line(d, T)) if d else Qd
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
            "method": METHOD, "dob_delay_samples": d}
    if d:  # the model z^-d P_nd: the command's filter carries the delay, Q_d's states apart
        Qd = ct.series(Qd, delay_line(d, T))
        return (Fy, Qd, info, estimator(Fy, Qd)) if with_estimator else (Fy, Qd, info)
    return (Fy, Qd, info, estimator(Fy, Qd, Pinv)) if with_estimator else (Fy, Qd, info)


# a zero of a filter this close (relative) to a root it must hold exactly is that root
EXACT_ZERO_RTOL = 1e-4


def snap_zeros(zz, exact) -> np.ndarray:
    """``zz`` with its nearest zero to each root of ``exact`` replaced by that root.

    Only within :data:`EXACT_ZERO_RTOL` (relative to ``max(1, |root|)``), each zero once. A
    multiple zero computed from a realisation splits by the square root of the rounding (a
    double zero at z = 1 by 1e-6 to 3e-8): snapped, the section's numerator holds it exactly.
    """
    zz = [complex(x) for x in np.atleast_1d(zz)]
    free = list(range(len(zz)))
    for r in np.atleast_1d(np.asarray(exact, complex)):
        if not free:
            break
        i = min(free, key=lambda j: abs(zz[j] - r))
        if abs(zz[i] - r) <= EXACT_ZERO_RTOL * max(1.0, abs(r)):
            zz[i] = complex(r)
            free.remove(i)
    return np.array(zz, complex)


def unit_circle_poles(plant, T: float) -> np.ndarray:
    """The sampled plant's poles on the unit circle, exactly.

    ``e^{p T}`` of the poles on the imaginary axis: an integrator's ``z = 1`` to the bit.
    """
    p = np.atleast_1d(ct.poles(plant)).astype(complex)
    scale = max(1.0, float(np.max(np.abs(p), initial=0.0)))
    on = p[np.abs(p.real) <= 1e-12 * scale]
    return np.array([1.0 + 0j if abs(x) <= 1e-12 * scale else np.exp(1j * x.imag * T)
                     for x in on], complex)


def sos_of(sys, exact_zeros=()) -> np.ndarray:
    """Second-order sections ``[[b0, b1, b2, 1, a1, a2], ...]`` (in z^-1) of a discrete SISO system.

    Sections from ``scipy.signal.zpk2sos`` (its pairing of poles with the nearest zeros).
    ``zpk2sos`` writes ``k prod(z - z_i) / prod(z - p_j)`` with zeros at the origin added to
    match the poles, i.e. ``z^r`` times the system when it has relative degree ``r``; the
    ``r`` samples of delay are put back by shifting numerators that end in a zero.
    ``exact_zeros``: roots the cascade must hold exactly (:func:`snap_zeros`), e.g. the
    plant's poles on the unit circle in ``F_y = Q_d (z^-d P_nd)^-1``, which cancel them in the
    loop.
    """
    sys = ct.ss(sys)
    if sys.nstates == 0:
        return np.array([[float(sys.D[0, 0]), 0.0, 0.0, 1.0, 0.0, 0.0]])
    p = np.linalg.eigvals(sys.A)
    zz = snap_zeros(zeros(sys), exact_zeros)
    # fast continuous poles sample to z ~ 1e-17 and meet zeros as small: each such pair is
    # z / z = 1 to within their size, and their zpk is ill-conditioned; they cancel here
    tiny = 1e-9
    p, zz = list(p), list(zz)
    for zero in [x for x in zz if abs(x) < tiny]:
        near = [i for i, x in enumerate(p) if abs(x) < tiny]
        if near:
            p.pop(near[0])
            zz.remove(zero)
    # exact conjugates: roots from an eigen-solver pair only to rounding, and zpk2sos fails
    # ("no matching conjugate") on a pair it does not recognise
    p = np.concatenate(pair_roots(p)) if p else np.zeros(0, complex)
    zz = np.concatenate(pair_roots(zz)) if zz else np.zeros(0, complex)
    r = p.size - zz.size
    k = float(sys.D[0, 0]) if r == 0 else float(
        (sys.C @ np.linalg.matrix_power(sys.A, r - 1) @ sys.B)[0, 0])
    sos = signal.zpk2sos(zz, p, k)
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
        sys = ct.series(sys, section_ss(num, den, dt))
    return sys


def sos_response(sos: np.ndarray, z) -> np.ndarray:
    """The cascade's response at complex points ``z`` (from the coefficients themselves)."""
    z = np.asarray(z, complex)
    zi = 1.0 / z
    h = np.ones_like(z)
    with np.errstate(divide="ignore", invalid="ignore"):  # a pole on the circle: inf, said so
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
        The filter on the command u (``Q`` sampled, or designed in z, with the DOB's delay).
    Q_Pn_inv : control.StateSpace
        ``Q_d (z^-d P_nd)^-1`` (applied to the measurement y);
        ``d_hat = Q_Pn_inv y - Q_d u``.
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

    def poles_report(self, distance: float = POLE_FLAG_DISTANCE) -> dict:
        """The shipped filters' largest pole radius, and every pole near the unit circle.

        A pole within ``distance`` of the unit circle away from ``z = 1`` (a slow pole, the
        DOB's own bandwidth, is expected there) rings at its frequency for hundreds of
        samples: on a plant that differs from ``P_n`` there it is what makes the loop ring.

        Returns
        -------
        dict
            ``{"Q_d": radius, "Q_Pn_inv": radius, "flagged": [{"filter", "radius",
            "freq_hz"}], "distance": distance}``.
        """
        out = {"distance": distance, "flagged": []}
        for name, sys in (("Q_d", self.Q_d), ("Q_Pn_inv", self.Q_Pn_inv)):
            p = np.linalg.eigvals(np.asarray(ct.ss(sys).A, float)) if sys.nstates else \
                np.zeros(0, complex)
            out[name] = float(np.max(np.abs(p), initial=0.0))
            for r in p:
                f_hz = abs(np.angle(r)) / (2 * np.pi * self.dt)
                # near the circle and not a slow pole near z = 1 (below 1% of Nyquist)
                if abs(r) > 1.0 - distance and abs(np.angle(r)) > 0.01 * np.pi and \
                        np.imag(r) >= 0:
                    out["flagged"].append({"filter": name, "radius": float(abs(r)),
                                           "freq_hz": float(f_hz)})
        return out

    def estimator(self) -> ct.StateSpace:
        """Both filters as one system ``[y, u] -> d_hat`` (:func:`estimator`)."""
        return estimator(self.Q_Pn_inv, self.Q_d)


def discretize(problem, Q, dt: float, method: str | None = None, *, free=None,
               delay_samples: int | None = None) -> DiscreteDOB:
    """The DOB filters of ``Q`` for ``problem`` at sample time ``dt``.

    Parameters
    ----------
    problem : Problem
    Q : control.StateSpace
        A continuous Q (sampled by :func:`dob_filters`), or the ``Q_d`` of a design in z.
    dt : float
    method : str, optional
        For a continuous Q: ``exact``, ``separate`` or ``auto``.
    free : control.StateSpace, optional
        The free part X of a Q designed in z (``Q_d = prefilter X``, :func:`loop_filters`).
    delay_samples : int, optional
        The DOB delay that design was made with (default: the problem's).
    """
    dt = check_positive(dt, "dt", upper=10.0)
    if free is not None:
        if method not in (None, "auto", "exact"):
            raise ProblemError(f"a Q designed in z runs with its own exact filters, not "
                               f"--method {method}")
        Fy, Qd, info = loop_filters(problem, free, loop_model(problem, dt, delay_samples))
    else:
        Fy, Qd, info = dob_filters(problem, Q, dt, method)
    return DiscreteDOB(dt, info["method"], Qd, Fy, info)
