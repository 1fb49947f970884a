"""How far from the best for the filter that runs: a lower bound of eq. (35) for designs in z.

A design in z is ``Q_d = z^-r B_u(z) X(z)`` (:func:`qdesign.core.discrete.loop_model`: ``r = d + 1``
samples of delay, ``B_u`` the carried zeros of the sampled plant, X any stable filter), judged
on ``[0, Nyquist]`` against the continuous weights at ``s = j omega``. The continuous infimum of
:mod:`qdesign.routes.nehari` does not bound it. This module does, in three steps:

1. **Discrete weights below the continuous ones.** ``V(z) = kappa T(W)(z) ((1 + z^-1)/2)^k
   h(z) z^-K``: ``T`` the bilinear (Tustin) substitution, ``k`` the excess of an improper W (its
   pole at z = -1 cancelled), ``h`` a correction of degree ``K`` fitted to what Tustin's warp
   leaves (:func:`_fitted_correction`: a cosine polynomial below the ratio of the squared
   moduli, least slack by a linear program, its minimum-phase spectral factor), ``kappa <= 1``
   the largest factor with ``|V(e^{j theta})| <= |W(j theta / T)|`` on ``[0, pi]``,
   **certified** in ball arithmetic (python-flint's Arb) by subdividing ``[0, pi]`` until
   every piece's enclosure of ``|W|^2 |den V|^2 - kappa^2 |num V|^2 |den W|^2`` (a
   second-order Taylor form) is positive. A cost with smaller weights is smaller for every Q,
   so the infimum with ``V`` is a lower bound of the infimum with ``W``.
2. **The discrete two-block problem in s.** ``s = (z - 1)/(z + 1)`` maps the outside of the
   unit disk onto the right half plane: a stable discrete X is a stable continuous one, the
   delay ``z^-r`` is the inner factor ``((1 - s)/(1 + s))^r`` (a zero of order r at s = 1), a
   carried zero outside the circle is a zero in the right half plane, one inside it is
   invertible in H-infinity and constrains nothing, one on the circle fixes the cost there
   (``|V_PD|`` at it). With ``Q = B_in Y`` (``B_in`` the inner factor) completing the square as
   in :mod:`qdesign.routes.nehari` gives the test ``||Gamma_{G-}|| <= 1`` for
   ``G = a a~ d~ m / (b m~ f B_in)`` (``V_PD = a/b``, ``V_MD = c/d``, ``m m~ = a a~ d d~ + c c~
   b b~``, ``f f~ = gamma^2 m m~ - a a~ c c~``): Nehari's theorem with the inner factor's poles
   in the antistable part (Francis, *A Course in H-infinity Control Theory*, 1987, ch. 6-8).
3. **The Hankel norm in floating point.** ``G`` is realised in state space, its antistable
   part split off by an ordered Schur form and a Sylvester equation (the delay's pole at s = 1
   is repeated r times: no Cauchy matrices here), and its Hankel norm is
   ``sqrt(lambda_max(P Q))`` from the Lyapunov equations (``control.hsvd`` of the mirror). A
   level counts as infeasible only when the Hankel norm exceeds ``1 + DECIDE_MARGIN``; the
   bracket shrinks by a safeguarded secant on the Hankel norm (:func:`two_block_infimum`).

The bound is ``lo`` of the bracket: no admissible Q_d has a certified cost below it. Step 1
is rigorous; steps 2-3 are exact mathematics evaluated in double precision (as slycot's exact
norms are), with the margin above; the record says so (``method``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..core.discrete import ZERO_RADIUS, loop_model
from ..core.errors import ProblemError, SolverError
from ..core.hankel import glover_zero
from ..core.heavy import ct, flint, load, optimize, signal, sla
from ..core.lti import improper_degree

__all__ = ["DiscreteBound", "discrete_lower_bound", "discrete_weight", "two_block_infimum",
           "optimum_poles", "DECIDE_MARGIN"]

# a level is decided infeasible only with the Hankel norm above 1 + this (rounding of the
# double-precision Schur form, Sylvester and Lyapunov solutions)
DECIDE_MARGIN = 1e-7
# the discrete weights are held this much below the largest factor the grid allows, so that
# the certificate's inequality is strict everywhere (DC included)
KAPPA_MARGIN = 1e-6
_MAX_PIECES = 200_000


def _poly(c) -> np.ndarray:
    c = np.atleast_1d(np.asarray(c, float))
    nz = np.flatnonzero(c)
    return c[nz[0]:] if nz.size else np.zeros(1)


def _coeffs(W):
    return _poly(np.squeeze(W.num[0][0])), _poly(np.squeeze(W.den[0][0]))


def _bilinear(p, n, c):
    """``sum p_i c^i (z-1)^i (z+1)^(n-i)`` (p descending in s) as descending coefficients in z."""
    if p.size - 1 > n:
        raise ProblemError("bilinear substitution: degree above n")
    out = np.zeros(n + 1)
    lo, hi = _powers([1.0, -1.0], n), _powers([1.0, 1.0], n)
    for i, pi in enumerate(p[::-1]):  # pi multiplies s^i
        term = pi * c ** i * np.convolve(lo[i], hi[n - i])
        out[-term.size:] += term
    return out


def _pow(p, k):
    out = np.ones(1)
    for _ in range(k):
        out = np.convolve(out, p)  # np.polymul wraps each step in poly1d: 0.2 s of a bound
    return out


def _powers(p, n):
    """``[p^0, p^1, ..., p^n]`` (descending coefficients)."""
    out = [np.ones(1)]
    for _ in range(n):
        out.append(np.convolve(out[-1], p))
    return out


@dataclass(frozen=True)
class DiscreteWeight:
    """``V(z) = num / den`` (descending in z) below a continuous weight on ``[0, pi]``."""

    num: np.ndarray
    den: np.ndarray
    kappa: float
    excess: int
    pieces: int


def _trig(p):
    """``|p(e^{j theta})|^2 = sum_k t_k cos(k theta)`` (real p): the coefficients ``t``."""
    r = np.correlate(p, p, mode="full")  # autocorrelation, lags -(n)..n
    n = p.size - 1
    t = r[n:].copy()
    t[1:] *= 2.0
    return t


def _even(p):
    """``|p(j w)|^2`` as a polynomial in ``w`` (descending), from p descending in s."""
    asc = p[::-1]
    re = np.zeros(asc.size)
    im = np.zeros(asc.size)
    for i, ci in enumerate(asc):  # (j w)^i = j^i w^i
        k = i % 4
        (re if k % 2 == 0 else im)[i] = ci * (1 if k in (0, 1) else -1)
    return np.polyadd(np.polymul(re[::-1], re[::-1]), np.polymul(im[::-1], im[::-1]))


# working precision (bits) of the certificate: the trigonometric sums become polynomials in
# cos(theta) with Chebyshev coefficients up to 2^(degree - 1), which 53 bits would blur
CERT_PREC = 128


def _chebyshev(t, arb_poly):
    """``sum_k t_k cos(k theta)`` as an Arb polynomial in ``x = cos(theta)`` (exact)."""
    out = arb_poly([0])
    prev, cur = arb_poly([1]), arb_poly([0, 1])  # T_0, T_1
    for k, tk in enumerate(t):
        if k == 0:
            out += arb_poly([float(tk)])
            continue
        if k > 1:
            prev, cur = cur, cur * arb_poly([0, 2]) - prev  # T_k = 2 x T_(k-1) - T_(k-2)
        out += arb_poly([float(tk)]) * cur
    return out


def _certify_below(W, num, den, kappa, T):
    """``(pieces, None)``: ``kappa |V| <= |W|`` shown in Arb on that many pieces of ``[0, pi]``.

    ``(None, theta)`` where it fails (the inequality false at ``theta``), ``(None, "pieces")``
    when the pieces run out.

    ``f(theta) = |W|^2 |den V|^2 - kappa^2 |num V|^2 |den W|^2`` with ``|W(j w)|^2 =
    A2(w)/B2(w)`` (``w = theta/T``) and ``|p(e^{j theta})|^2`` a polynomial in ``cos theta``
    (:func:`_chebyshev`). Each piece ``[m - h, m + h]`` is shown positive by the second-order
    form ``f(m) + f'(m) [-h, h] + f''([m - h, m + h]) [0, h^2] / 2``: the two terms of f are
    large and nearly equal (kappa ~ 1, and 1e27 each for a weight of order 4 at 1 kHz), which
    an enclosure of f or f' over the piece overestimates by their size; with f'' only, the
    pieces need a width of the square root of the margin, not the margin (a weight of order
    4 took over 200000 pieces with the first-order form and failed). Every polynomial is
    evaluated by Arb in C at :data:`CERT_PREC` bits.
    """
    load(flint)
    arb, P = flint.arb, flint.arb_poly
    prec = flint.ctx.prec
    flint.ctx.prec = CERT_PREC
    try:
        a, b = _coeffs(W)
        A2 = P([float(x) for x in _even(a)[::-1]])  # ascending coefficients
        B2 = P([float(x) for x in _even(b)[::-1]])
        TN, TD = _chebyshev(_trig(num), P), _chebyshev(_trig(den), P)
        dA2, dB2, dTN, dTD = A2.derivative(), B2.derivative(), TN.derivative(), TD.derivative()
        ddA2, ddB2, ddTN, ddTD = (x.derivative() for x in (dA2, dB2, dTN, dTD))
        k2, Tq = arb(kappa) ** 2, arb(T)

        def product(A, dA, ddA, D, dD, ddD, w, c, sn):
            """``g = A(theta/T) D(cos theta)`` and its first two derivatives in theta."""
            a0, a1, a2 = A(w), dA(w) / Tq, ddA(w) / (Tq * Tq)
            d0, d1 = D(c), dD(c)
            return (a0 * d0, a1 * d0 - a0 * d1 * sn,
                    a2 * d0 - 2 * a1 * d1 * sn + a0 * (ddD(c) * sn * sn - d1 * c))

        def derivatives(th):
            w, c, sn = th / Tq, th.cos(), th.sin()
            g = product(A2, dA2, ddA2, TD, dTD, ddTD, w, c, sn)
            q = product(B2, dB2, ddB2, TN, dTN, ddTN, w, c, sn)
            return [x - k2 * y for x, y in zip(g, q)]

        stack = [(0.0, math.nextafter(math.pi, math.inf))]  # the float above pi: all of it
        pieces = 0
        while stack:
            lo, hi = stack.pop()
            pieces += 1
            if pieces > _MAX_PIECES:
                return None, "pieces"
            m = lo + 0.5 * (hi - lo)
            h = math.nextafter(max(m - lo, hi - m), math.inf)  # [m - h, m + h] covers it
            f0, f1, _ = derivatives(arb(m))
            _, _, f2 = derivatives(arb(m, h))
            if f0 + f1 * arb(0, h) + f2 * arb(h * h / 4, h * h / 4) > 0:
                continue
            if f0 < 0:
                return None, m  # kappa |V| > |W| at m (between the grid's points)
            if hi - lo < 1e-13:
                return None, "pieces"
            stack += [(lo, m), (m, hi)]
        return pieces, None
    finally:
        flint.ctx.prec = prec


# degree in z of the correction fitted to each weight (see discrete_weight): on the paper the
# bound in z is 5.35155 with Tustin alone, 5.36279 with the former warp series (8 terms),
# 5.36458 / 5.36485 / 5.36497 with a polynomial fit of degree 8 / 12 / 16, 5.36501 with degree
# 16 over the pole FIT_POLE, 5.365139 over both FIT_POLE and FIT_POLE_LOW (the best design
# found: 5.365197); the belt axis 0.686652 (warp series) -> 0.687229 (12) -> 0.687324 (16 over
# the pole) -> 0.687379 (over both), the double integrator 0.519346 -> 0.519400 -> 0.519413
# -> 0.519415. Degree 20 goes wrong in floating point in the two-block step (its bounds come
# out lower)
FIT_ORDER = 16
# the correction's fixed poles, at z = -FIT_POLE and z = FIT_POLE_LOW: |h|^2 = P(cos theta) /
# (|1 + FIT_POLE z^-1|^2 |1 - FIT_POLE_LOW z^-1|^2). The first follows the corner the even
# extension of |W(j theta/T)|^2 has at Nyquist (an improper W_MD is largest there, where
# Tustin's weight is flat) better than a polynomial of that degree (on the paper 5.36501
# against 5.36497; poles at -0.7 and -0.9: 5.36500; -0.97: 5.36499). The second gives the fit
# the resolution near z = 1 that Tustin's warp needs where the weights bend (theta ~ 0.1: a
# polynomial of degree 16 left 2.7e-4 of slack there on dc_motor, where the cost is active):
# the bounds moved from 3.5e-5 / 1.2e-4 / 1.0e-4 below the best designs found (paper,
# dc_motor, belt axis) to 1.1e-5 / 2.0e-5 / 2.3e-5 (0.8: 2.0e-5 / 4.0e-5 / 3.3e-5; 0.95:
# 8.3e-6 / 6.5e-5 / 6.1e-5; 0.98: 2.6e-5 / 1.1e-4 / 9.6e-5)
FIT_POLE = 0.9
FIT_POLE_LOW = 0.9
# the (degree, over both poles) tried in turn when a fit cannot be certified or the two-block
# step fails in floating point (a weight of high order times the fit: the polynomials of step
# 2 overflow near degree 80; the pole at FIT_POLE_LOW, near z = 1, costs the digits there
# first: the double integrator with weights of order 4 certifies degree 6 over -FIT_POLE
# alone, no degree over both); 0 is Tustin alone
FIT_FALLBACK = ((FIT_ORDER, True), (FIT_ORDER, False), (12, False), (6, False), (0, False))
# points of [0, pi] the fit is made on: uniform, as many again clustered at Nyquist, where an
# even extension of |W(j theta/T)| has its corner and the fit leaves its slack, and as many
# spaced in log from 1e-3 (the weights' corners lie low in the band at high rates)
FIT_POINTS = 3000


def _base_weight(W, T):
    """Tustin's ``T(W)``, with ``((1 + z^-1)/2)^k`` for an improper W of excess k."""
    a, b = _coeffs(W)
    k = max(0, improper_degree(W))
    n = max(a.size, b.size) - 1
    c = 2.0 / T
    # V_T = sum a_i c^i (z-1)^i (z+1)^(n-i) / sum b_j c^j (z-1)^j (z+1)^(n-j); with k > 0 the
    # denominator carries (z+1)^k, which ((z+1)/(2z))^k cancels: den = b-part (2z)^k
    num = _bilinear(a, n, c)
    den = np.polymul(_bilinear(b, n - k, c), _pow([2.0, 0.0], k))
    return num, den, k


def _fitted_correction(W, T, num, den, K, low_pole=True):
    """``(p, d)``: ``h = p(z^-1) / d(z^-1)`` with ``|h|^2`` fitted below ``|W|^2 / |num/den|^2``.

    Tustin warps frequency, ``(2/T) tan(theta/2) >= theta/T``: ``|T(W)|`` is a little off
    ``|W(j theta/T)|`` all along the band (3e-4 below the paper's W_PD) and, for an improper
    W under ``cos(theta/2)^k``, far below it near Nyquist (36% per excess). The ratio ``r``
    is fitted by ``R = sum c_n cos(n theta) / |d(e^{j theta})|^2``, ``d = (1 + FIT_POLE
    z^-1)(1 - FIT_POLE_LOW z^-1)`` fixed (:data:`FIT_POLE`, :data:`FIT_POLE_LOW`), with
    ``R <= r`` on the points and the relative slack ``sum (r - R)/r`` least (a linear
    program in the ``c_n``, scipy's HiGHS: the slack gathers where no such R follows r, at
    the corner its even extension has at Nyquist), and
    ``R |d|^2 = |p(e^{j theta})|^2`` by the minimum-phase spectral factor (Kolmogorov's
    cepstral method); ``p`` and ``d`` are in ascending powers of ``z^-1``. None when no
    positive fit is found; the weight is then Tustin's alone. Nothing here needs to be exact:
    the factor kappa and its certificate in Arb (discrete_weight) are taken on the product as
    it is.
    """
    load(optimize)
    a, b = _coeffs(W)
    th = np.unique(np.concatenate([np.linspace(0.0, math.pi, FIT_POINTS),
                                   math.pi * np.sin(np.linspace(0.0, math.pi / 2, FIT_POINTS)),
                                   np.geomspace(1e-3, math.pi, FIT_POINTS)]))
    z = np.exp(1j * th)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        r = (np.abs(np.polyval(a, 1j * th / T) / np.polyval(b, 1j * th / T))
             / np.abs(np.polyval(num, z) / np.polyval(den, z))) ** 2
    if not np.all(np.isfinite(r) & (r > 0)):
        return None
    d = np.polymul([1.0, FIT_POLE], [1.0, -FIT_POLE_LOW]) if low_pole else \
        np.array([1.0, FIT_POLE])  # ascending in z^-1
    d2 = np.abs(np.polyval(d[::-1], z)) ** 2  # |d(e^{j theta})|^2
    C = np.cos(np.outer(th, np.arange(K + 1))) / (r * d2)[:, None]
    x = _lp_by_exchange(-C.sum(axis=0), C)
    if x is None:
        return None
    n_fft = 1 << 15
    R = np.cos(np.outer(2 * math.pi * np.arange(n_fft) / n_fft, np.arange(K + 1))) @ x
    if not np.min(R) > 0:
        return None
    cep = np.fft.ifft(np.log(R) / 2).real
    fold = np.zeros(n_fft)
    fold[0], fold[1:n_fft // 2] = cep[0], 2 * cep[1:n_fft // 2]
    return np.fft.ifft(np.exp(np.fft.fft(fold))).real[:K + 1], d


# the exchange's working set: a coarse subset of the fit's points to start with, the points
# most violated added each round (an optimum of K + 1 variables has at most K + 1 active)
LP_START_POINTS = 400
LP_ADD_POINTS = 60
# a row outside the working set counts as violated above this (HiGHS's feasibility tolerance)
LP_TOL = 1e-7


def _lp_by_exchange(c, A):
    """``x`` minimising ``c @ x`` subject to ``A @ x <= 1``, None when HiGHS finds none.

    The same optimum as one linear program over every row (a fit of degree 16 on the fit's
    9000 points: 17 columns, at most 17 rows active), solved on a working set of rows: start
    from an evenly spaced subset, add the most violated rows until no other is violated
    beyond :data:`LP_TOL` (then the working set's optimum is feasible for all rows, so
    optimal for them).
    One LP over all 9000 rows took 0.17 s in HiGHS; the exchange 4-6 rounds of a few ms.
    """
    n = A.shape[0]
    rows = np.unique(np.linspace(0, n - 1, min(n, LP_START_POINTS)).astype(int))
    for _ in range(50):
        res = optimize.linprog(c, A_ub=A[rows], b_ub=np.ones(rows.size),
                               bounds=[(None, None)] * A.shape[1], method="highs")
        if res.x is None:
            return None
        excess = A @ res.x - 1.0
        excess[rows] = -np.inf  # HiGHS holds its rows to its own tolerance (1e-7)
        worst = np.argsort(excess)[::-1][:LP_ADD_POINTS]
        worst = worst[excess[worst] > LP_TOL]
        if worst.size == 0:
            return res.x
        rows = np.union1d(rows, worst)
    return None


def _corrected(W, T, order, low_pole=True):
    """``(num, den, k)``: Tustin's weight times the fitted correction of degree ``order``."""
    num, den, k = _base_weight(W, T)
    h = _fitted_correction(W, T, num, den, order, low_pole) if order else None
    if h is not None:
        # h = p(z^-1)/d(z^-1) = (p(z) z^-K) / (d(z) z^-M), p and d read as descending in z
        p, d = h
        num = np.polymul(num, np.concatenate([p, np.zeros(d.size - 1)]))
        den = np.polymul(den, np.concatenate([d, np.zeros(p.size - 1)]))
    return num, den, k


def discrete_weight(W, T: float, order: int = FIT_ORDER, low_pole: bool = True
                    ) -> DiscreteWeight:
    """``V(z)`` below the continuous weight ``W`` on ``[0, Nyquist]``, certified (step 1).

    ``order``: the degree of the fitted correction (:func:`_fitted_correction`; 0: none);
    ``low_pole``: over both fixed poles (else over ``z = -FIT_POLE`` alone).

    Raises
    ------
    ProblemError
        If no factor ``kappa`` can be certified (W vanishing on the band).
    """
    a, b = _coeffs(W)
    num, den, k = _corrected(W, T, order, low_pole)
    th = np.linspace(0.0, math.pi, 20001)
    z = np.exp(1j * th)
    v = np.abs(np.polyval(num, z) / np.polyval(den, z))
    wv = np.abs(np.polyval(a, 1j * th / T) / np.polyval(b, 1j * th / T))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(v > 0, wv / v, np.inf)
    kappa = min(1.0, float(np.min(ratio))) * (1.0 - KAPPA_MARGIN)
    ran_out = 0
    for _ in range(8):
        pieces, where = _certify_below(W, num, den, kappa, T)
        if pieces is not None:
            return DiscreteWeight(num * kappa, den, kappa, k, pieces)
        if where == "pieces":
            # the enclosures do not separate f from 0 (expanded polynomials in z with roots
            # crowding z = 1 lose their digits there): more room once, then no weight
            ran_out += 1
            if ran_out > 1:
                break
            kappa *= 1.0 - 1e-4
            continue
        # false at a point between the grid's: kappa below the ratio there
        zw = np.exp(1j * where)
        r_w = abs(np.polyval(a, 1j * where / T) / np.polyval(b, 1j * where / T)) / abs(
            np.polyval(num, zw) / np.polyval(den, zw))
        kappa = min(kappa * (1.0 - KAPPA_MARGIN), r_w * (1.0 - KAPPA_MARGIN))
    raise ProblemError("no discrete weight below the continuous one could be certified on "
                       "[0, Nyquist]")


# --- step 2-3: the two-block problem in s = (z - 1)/(z + 1) -----------------------------------

def _to_s(p_z):
    """``p((1+s)/(1-s)) (1-s)^n`` for p descending in z: descending in s."""
    n = p_z.size - 1
    out = np.zeros(n + 1)
    up, down = _powers([1.0, 1.0], n), _powers([-1.0, 1.0], n)
    for i, pi in enumerate(p_z[::-1]):  # pi multiplies z^i
        term = pi * np.convolve(up[i], down[n - i])
        out[-term.size:] += term
    return _poly(out) if np.any(out) else out


def _mirror(p):
    """``p(-s)`` (descending coefficients)."""
    n = p.size - 1
    return p * np.array([(-1.0) ** (n - i) for i in range(p.size)])


def _hurwitz(N):
    """``f`` Hurwitz with ``f f~ = N`` (N even, positive on the axis), or None."""
    N = _poly(N)
    r = np.roots(N)
    lhp = r[r.real < 0]
    if 2 * lhp.size != r.size:
        return None
    f = np.real(np.poly(lhp)) if lhp.size else np.ones(1)
    # |f(jw)|^2 = N(jw): match the leading coefficients' size
    lead = N[0] * (-1) ** lhp.size
    if not lead > 0:
        return None
    return f * math.sqrt(lead)


def _antistable_hankel(P, Q) -> float:
    """Hankel norm of the antistable part of ``P / Q`` (a proper rational function)."""
    part = _antistable_part(P, Q)
    if part is None:
        return 0.0
    A11, B1, C1 = part
    # the mirror G-(-s) = -C1 (s I + A11)^-1 B1 is stable; its Hankel norm is G-'s
    Wc = sla.solve_continuous_lyapunov(-A11, -B1 @ B1.T)
    Wo = sla.solve_continuous_lyapunov(-A11.T, -C1.T @ C1)
    ev = np.linalg.eigvals(Wc @ Wo)
    return float(math.sqrt(max(float(np.max(ev.real)), 0.0)))


def _antistable_part(P, Q):
    """``(A11, B1, C1)``: the antistable part of ``P / Q`` in state space, None if it has none."""
    # the controllable canonical form, diagonally balanced: python-control's tf -> ss takes
    # the polynomials' roots and common denominators first (2/3 of the bound's time on the
    # paper, the same bound to every digit)
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(Q))):
        raise FloatingPointError("the two-block polynomials overflow")
    A, B, C, _ = signal.tf2ss(P, Q)
    if A.size == 0:
        return None
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B)) and np.all(np.isfinite(C))):
        raise FloatingPointError("the two-block realisation overflows")
    with np.errstate(invalid="ignore"):  # LAPACK's scaling of a hopeless matrix: caught next
        A, (scale, _) = sla.matrix_balance(A, permute=False, separate=True)
    if not (np.all(np.isfinite(scale)) and np.all(scale > 0) and np.all(np.isfinite(A))):
        raise FloatingPointError("the two-block realisation cannot be balanced")
    B, C = B / scale[:, None], C * scale[None, :]
    S, U, sdim = sla.schur(A, output="real", sort="rhp")
    if sdim == 0:
        return None
    Bt, Ct = U.T @ B, C @ U
    A11, A12, A22 = S[:sdim, :sdim], S[:sdim, sdim:], S[sdim:, sdim:]
    # decouple: [[I, X], [0, I]] with A11 X - X A22 = -A12
    X = sla.solve_sylvester(A11, -A22, -A12) if A22.size else np.zeros((sdim, 0))
    B1 = Bt[:sdim] - X @ Bt[sdim:]  # x = [[I, X], [0, I]] x'
    return A11, B1, Ct[:, :sdim]


def relative_width(lo: float, hi: float) -> float:
    """``hi / lo - 1`` of a bracket (inf when ``lo`` is not positive)."""
    return hi / lo - 1.0 if lo > 0 else math.inf


@dataclass(frozen=True)
class DiscreteBound:
    """The bracket of the eq. (35) infimum over the admissible Q_d of one sample time.

    Attributes
    ----------
    lo, hi : float
        No admissible Q_d has a cost below ``lo`` (the bound); ``hi`` is reachable with the
        discrete weights ``V`` (not necessarily with the continuous ones).
    dt : float
    method : str
        How it was obtained (the weights certified in Arb, the Hankel test in double).
    kappa : dict
        The factor of each weight (``W_PD``, ``W_MD``).
    floor : float
        The costs no Q_d moves: the pointwise bound and the cost at carried zeros on the
        unit circle.
    """

    lo: float
    hi: float
    dt: float
    method: str
    kappa: dict
    floor: float
    delay_samples: int
    constraints: tuple
    steps: int
    time_s: float
    notes: tuple = ()
    info: dict = field(default_factory=dict)

    width = property(lambda self: relative_width(self.lo, self.hi),
                     doc="``hi / lo - 1``.")

    def to_dict(self) -> dict:
        """Plain-dict form (JSON)."""
        return {"lo": self.lo, "hi": self.hi, "dt_s": self.dt, "method": self.method,
                "kappa": dict(self.kappa), "floor": self.floor,
                "delay_samples": self.delay_samples, "constraints": list(self.constraints),
                "relative_width": self.width, "steps": self.steps, "time_s": self.time_s,
                "notes": list(self.notes), "fit_order": self.info.get("fit_order"),
                "fit_poles": list(self.info.get("fit_poles", [])),
                "certified": True, "kind": "nehari-z"}

    def __str__(self) -> str:
        return "\n".join([
            f"eq. (35) infimum over admissible Q_d at dt = {self.dt:g} s ({self.method}):",
            f"  [{self.lo:.10g}, {self.hi:.10g}]  (relative width {self.width:.2e}, "
            f"{self.steps} steps, {self.time_s:.2f} s)",
            f"  Q_d = z^-{self.delay_samples} B_u X; constraints: "
            + (", ".join(self.constraints) or "none beyond the delay"),
            f"  weights below the continuous ones on [0, Nyquist]: kappa W_PD "
            f"{self.kappa['W_PD']:.9g}, W_MD {self.kappa['W_MD']:.9g} (Tustin's, "
            + (f"with a fitted correction of degree {self.info['fit_order']} over "
               + (f"poles at z = -{FIT_POLE:g} and {FIT_POLE_LOW:g})"
                  if len(self.info.get("fit_poles", [])) > 1 else f"a pole at z = -{FIT_POLE:g})")
               if self.info.get("fit_order") else "uncorrected)")]
            + [f"  note: {n}" for n in self.notes])


def discrete_lower_bound(problem, dt: float | None = None, *, rtol: float = 1e-7,
                         max_steps: int = 100) -> DiscreteBound:
    """A lower bound of eq. (35) over every admissible Q_d at sample time ``dt`` (see module).

    Parameters
    ----------
    problem : Problem
    dt : float, optional
        Default: the problem's loop sample time.
    rtol : float
        Relative width of the bracket to reach.

    Raises
    ------
    ProblemError
        Without a sample time, or when no weight below the continuous one is certified.
    SolverError
        When no reachable level is found.
    """
    T = dt or problem.loop_dt_s
    if not T:
        raise ProblemError("a bound in z needs a sample time ([loop] dt_s or dt)")
    model = loop_model(problem, T)
    return _cached(_key(problem, model) + (float(rtol), int(max_steps)), problem.W_PD,
                   problem.W_MD, model)


def _key(problem, model) -> tuple:
    """What the bound and the optimum's poles depend on: the weights and the loop model."""
    return (tuple(map(tuple, _coeffs(problem.W_PD))), tuple(map(tuple, _coeffs(problem.W_MD))),
            float(model.dt), int(model.delay_samples), tuple(complex(z) for z in model.zeros))


_CACHE: dict = {}


def _cached(key, W_PD, W_MD, model):  # noqa: N803 - the paper's symbols
    if key not in _CACHE:
        if len(_CACHE) > 32:
            _CACHE.clear()
        _CACHE[key] = _bound(W_PD, W_MD, model, key[-2], key[-1])
    return _CACHE[key]


def _inner_zeros(model):
    """``(rhp, on_circle, constraints, notes)``: the inner factor's zeros in s and the rest.

    The delay ``z^-r`` is a zero of order r at s = 1, a carried zero outside the circle one in
    the right half plane; one on the circle fixes the cost there, one inside constrains nothing.
    """
    r = model.delay_samples + 1
    rhp = [1.0] * r
    on_circle, notes, cons = [], [], [f"z^-{r} (zero of order {r} at s = 1)"]
    for zi in model.zeros:
        if abs(abs(zi) - 1.0) <= 1.0 - ZERO_RADIUS:  # on the circle, to the sampling's rounding
            on_circle.append(zi)
            cons.append(f"carried zero {complex(zi):.4g} on the circle (the cost there is "
                        "fixed)")
        elif abs(zi) > 1.0:
            si = (zi - 1) / (zi + 1)
            rhp.append(si)
            cons.append(f"carried zero {complex(zi):.4g} outside the circle (s = "
                        f"{complex(si):.4g})")
        else:
            notes.append(f"the carried zero {complex(zi):.4g} inside the circle is invertible "
                         "in H-infinity: it constrains no bound")
    return rhp, on_circle, cons, notes


def _bound(W_PD, W_MD, model, rtol, max_steps) -> DiscreteBound:  # noqa: N803
    t0 = time.perf_counter()
    T = model.dt
    r = model.delay_samples + 1
    rhp, on_circle, cons, notes = _inner_zeros(model)
    failed = []
    for order, both in FIT_FALLBACK:
        label = f"{order} over both poles" if both and order else f"{order}"
        try:
            V1, V2 = (discrete_weight(W, T, order, low_pole=both) for W in (W_PD, W_MD))
        except ProblemError as exc:
            if (order, both) == FIT_FALLBACK[-1]:
                raise
            failed.append(f"{label} ({' '.join(str(exc).split())})")
            continue
        try:
            lo, hi, steps, floor = two_block_infimum(
                (_to_s(V1.num), _to_s(V1.den)), (_to_s(V2.num), _to_s(V2.den)), rhp,
                rtol=rtol, max_steps=max_steps,
                floors=[abs(np.polyval(V1.num, zi) / np.polyval(V1.den, zi))
                        for zi in on_circle])
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise FloatingPointError("a level that is not finite")
        except (np.linalg.LinAlgError, FloatingPointError, ValueError) as exc:
            failed.append(f"{label} ({' '.join(str(exc).split())})")
            continue
        break
    else:
        raise SolverError("no bound in z: the two-block test failed in floating point with "
                          "fits of degree " + ", ".join(failed))
    poles = ([-FIT_POLE, FIT_POLE_LOW] if both else [-FIT_POLE]) if order else []
    if failed:
        notes.append("the weights' fit of degree " + ", ".join(failed) + " failed; the bound "
                     f"uses degree {order}" + (" (Tustin's weights alone)" if not order else
                                               f" over z = {', '.join(f'{x:g}' for x in poles)}"))
    return DiscreteBound(lo, hi, T, "weights below W certified in Arb; Hankel test in double "
                         f"precision (infeasible only above 1 + {DECIDE_MARGIN:g})",
                         {"W_PD": V1.kappa, "W_MD": V2.kappa}, floor, r, tuple(cons), steps,
                         time.perf_counter() - t0, tuple(notes),
                         {"fit_order": order, "fit_poles": poles})


class _TwoBlock:
    """The polynomials of step 2 for weights ``v1 = (a, b)``, ``v2 = (c, d)`` in s."""

    def __init__(self, v1, v2, rhp):
        (a, b), (c, d) = v1, v2
        m = _hurwitz(np.polyadd(np.polymul(np.polymul(a, _mirror(a)), np.polymul(d, _mirror(d))),
                                np.polymul(np.polymul(c, _mirror(c)), np.polymul(b, _mirror(b)))))
        if m is None:
            raise ProblemError("no bound in z: V_PD and V_MD vanish together on the unit circle")
        self.m, self.b, self.d = m, b, d
        self.aac = np.polymul(np.polymul(a, _mirror(a)), np.polymul(c, _mirror(c)))
        self.mm = np.polymul(m, _mirror(m))
        bin_num = np.real(np.poly(-np.conj(np.array(rhp, complex))))  # prod (s + conj a_i)
        self.bin_den = np.real(np.poly(np.array(rhp, complex)))  # prod (s - a_i)
        self.P0 = np.polymul(np.polymul(np.polymul(a, _mirror(a)), _mirror(d)),
                             np.polymul(m, bin_num))

    def at(self, g):
        """``(P0, Q)`` with ``G = P0 / Q`` at level ``g``, None below the pointwise bound."""
        f = _hurwitz(np.polysub(g * g * self.mm, self.aac))
        if f is None:
            return None
        return self.P0, np.polymul(np.polymul(self.b, _mirror(self.m)),
                                   np.polymul(f, self.bin_den))


def two_block_infimum(v1, v2, rhp, *, rtol: float = 1e-7, max_steps: int = 100, floors=()):
    """``(lo, hi, steps, floor)``: the infimum of ``||[V1 (1 - Q); V2 Q]||`` over ``Q = B_in Y``.

    In s, on the imaginary axis, over every stable Y (steps 2-3 of the module): ``v1 = (a,
    b)`` and ``v2 = (c, d)`` proper rational weights (descending coefficients), ``rhp`` the
    zeros of the inner factor ``B_in`` (with multiplicity), ``floors`` costs no Q moves. With
    ``rhp`` empty and the continuous weights this is the continuous infimum of
    :func:`qdesign.routes.nehari.lower_bound` (a test holds them together).
    """
    tb = _TwoBlock(v1, v2, rhp)
    aac, mm = tb.aac, tb.mm
    # the floors: the pointwise bound sup sqrt(Phi) on the axis (on a grid: at most the
    # supremum, so still a lower bound), and the costs no Q moves
    th = np.linspace(0.0, math.pi, 20001)
    sj = 1j * np.tan(th[:-1] / 2)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        phi = np.abs(np.polyval(aac, sj) / np.polyval(mm, sj))
    phi = phi[np.isfinite(phi)]  # any subset of the axis still bounds the supremum below
    floor = max([float(math.sqrt(max(float(np.max(phi, initial=0.0)), 0.0))),
                 *map(float, floors)])

    def excess(g):
        """Hankel norm minus ``1 + DECIDE_MARGIN`` at level g: > 0 decides g infeasible."""
        G = tb.at(g)
        return math.inf if G is None else _antistable_hankel(*G) - 1.0 - DECIDE_MARGIN

    tried = []

    lo = floor * (1 + 1e-12)
    f_lo, hi, f_hi, step = excess(lo), None, None, max(lo * 1e-3, 1e-12)
    tried.append((lo, f_lo))
    for _ in range(80):
        # doubling steps up from the floor; once two decided levels have finite values, the
        # line through them gives the root, tried 20% beyond it where that is the shorter
        # step (the paper's bound: 11 evaluations of the Hankel norm in all, 13 by doubling)
        g = lo + step
        if math.isfinite(f_lo) and len(tried) >= 2 and math.isfinite(tried[-2][1]) \
                and tried[-2][1] > f_lo > 0.0:
            (g0, f0), (g1, f1) = tried[-2], tried[-1]
            g = min(g, g1 + 1.2 * f1 * (g1 - g0) / (f0 - f1))
        f = excess(g)
        tried.append((g, f))
        if f <= 0.0:
            hi, f_hi = g, f
            break
        step = max(step, g - lo) * 2
        lo, f_lo = g, f  # decided infeasible: the bracket's floor moves up
    if hi is None:
        raise SolverError("no bound in z: no reachable level above the pointwise bound")
    # the bracket [lo, hi] shrinks by a safeguarded secant on the Hankel norm (smooth in the
    # level where its largest singular value is simple): the secant's root r is tried just
    # below or above itself, by a quarter of the target width, on the side of the endpoint
    # farther from it, so that two good estimates close the bracket; a bisection wherever the
    # secant has no finite values or the last two steps did not halve the width. Every
    # endpoint is a decided step, as in a bisection (21 steps on the paper, 3 this way)
    steps, widths = 0, [hi - lo]
    while hi - lo > rtol * lo and steps < max_steps:
        w = hi - lo
        stalled = len(widths) > 2 and widths[-1] > 0.5 * widths[-3]
        if math.isfinite(f_lo) and f_lo > 0.0 >= f_hi and not stalled:
            r = lo + w * f_lo / (f_lo - f_hi)
            d = 0.25 * rtol * lo
            g = r - d if r - lo > hi - r else r + d
            g = min(max(g, lo + 0.01 * w), hi - 0.01 * w)
        else:
            g = 0.5 * (lo + hi)
            widths = widths[-1:]
        steps += 1
        f = excess(g)
        if f > 0.0:
            lo, f_lo = g, f
        else:
            hi, f_hi = g, f
        widths.append(hi - lo)
    return lo, hi, steps, floor


# --- the optimum's poles: a basis for designs in z ---------------------------------------------

# degree of the weights' fit whose Nehari optimum gives the poles (the bound uses FIT_ORDER):
# on the paper, dc_motor, the belt axis and the double integrator at 1 kHz the designs on these
# poles (and 8 Laguerre functions) end 1.1e-5 / 2.2e-5 / 2.3e-5 / 7.1e-5 above the bound with
# degree 8 (35-39 poles, 0.7-0.9 s), 8.5e-5 on the double integrator with degree 4 (22 poles),
# 6.0e-5 with degree 16 (59 poles, 2-2.7 s)
POLES_FIT_ORDER = 8


def optimum_poles(problem, dt: float | None = None, *, fit_order: int = POLES_FIT_ORDER,
                  gamma_margin: float = 1e-6) -> np.ndarray:
    """The z-plane poles of the Nehari optimum of the discrete two-block problem.

    With the weights of step 1 (fitted to degree ``fit_order``, not scaled by kappa: nothing
    here is a bound) and the inner factor of the delay and the carried zeros, at ``gamma =
    hi (1 + gamma_margin)`` of the infimum's bracket: ``Y = M^-1 F X`` with ``X = G+ +
    Hhat(-s)`` (Glover's approximant of the mirrored antistable part, as in
    :mod:`qdesign.routes.nehari`) has its poles at the roots of ``m`` and at ``Hhat(-s)``'s.
    The roots of ``m`` the weights' denominators share (the fit's poles at ``z = -FIT_POLE``
    and ``FIT_POLE_LOW``) cancel in Y; they are kept all the same: against the continuous
    weights they shape Q near Nyquist, where V lies furthest below W (on the double
    integrator without them the design is 9.7e-5 above the bound, with them 8.2e-5).
    Mapped to ``z = (1 + s)/(1 - s)`` they are the poles the best Q_d for these weights has:
    a design in z on them (:func:`qdesign.routes.socp.make_basis`, basis ``nehari``) fits its
    residues against the continuous weights, with every constraint of the design, on the grid.

    Returns
    -------
    numpy.ndarray
        Distinct poles inside the unit circle (complex; conjugate pairs complete).

    Raises
    ------
    ProblemError, SolverError
        Without a sample time, or when the two-block problem has no solution in floating point.
    """
    T = dt or problem.loop_dt_s
    if not T:
        raise ProblemError("the optimum's poles in z need a sample time ([loop] dt_s or dt)")
    model = loop_model(problem, T)
    key = _key(problem, model) + (int(fit_order), float(gamma_margin))
    if key not in _POLES_CACHE:  # a design's own computation: 0.23 s of its 0.65 on the paper
        if len(_POLES_CACHE) > 32:
            _POLES_CACHE.clear()
        _POLES_CACHE[key] = _optimum_poles(problem, model, fit_order, gamma_margin)
    return _POLES_CACHE[key].copy()


_POLES_CACHE: dict = {}


def _optimum_poles(problem, model, fit_order, gamma_margin):
    T = model.dt
    rhp, on_circle, _, _ = _inner_zeros(model)
    (n1, d1, _), (n2, d2, _) = (_corrected(W, T, fit_order) for W in (problem.W_PD,
                                                                       problem.W_MD))
    v1, v2 = (_to_s(n1), _to_s(d1)), (_to_s(n2), _to_s(d2))
    try:
        _, hi, _, _ = two_block_infimum(v1, v2, rhp, rtol=1e-6, floors=[
            abs(np.polyval(n1, zi) / np.polyval(d1, zi)) for zi in on_circle])
        tb = _TwoBlock(v1, v2, rhp)
        G = tb.at(hi * (1.0 + gamma_margin))
        part = _antistable_part(*G) if G is not None else None
        if part is None:
            raise SolverError("the two-block problem has no antistable part at its optimum")
        A11, B1, C1 = part
        Hh, _ = glover_zero(ct.ss(-A11, B1, -C1, np.zeros((1, 1))))
    except (np.linalg.LinAlgError, FloatingPointError, ValueError) as exc:
        raise SolverError(f"the optimum's poles in z: the two-block step failed in floating "
                          f"point ({' '.join(str(exc).split())})") from None
    s = np.concatenate([np.roots(tb.m), -np.linalg.eigvals(np.atleast_2d(Hh.A))
                        if Hh.nstates else np.zeros(0)])
    z = (1.0 + s) / (1.0 - s)
    out = []
    for zi in z[np.isfinite(z) & (np.abs(z) < 1.0 - 1e-9)]:
        if all(abs(zi - w) > 1e-6 * max(1.0, abs(w)) for w in out):
            out.append(zi)
    return np.array(out, complex)
