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
   (``|V_PD|`` at it). Each weight is realised in s factor by factor (``T(W)`` is ``W(2 s /
   T)`` there, the fit a shift register mapped from z: :func:`_weight_in_s`), and with ``Q =
   B_in Y`` completing the square gives Nehari's test ``||Gamma_G|| <= 1`` for ``G = B_in~
   U1~ V1 F^-1`` (``M`` the outer factor of the column ``[V1; V2]``, ``U1 = V1 M^-1``, ``F F~
   = gamma^2 - |V1 V2 M^-1|^2``; Francis, *A Course in H-infinity Control Theory*, 1987, ch.
   6-8), in state space by :mod:`qdesign.routes.twoblock`: two Riccati equations, one
   Sylvester equation for the antistable part, two Lyapunov equations for its Hankel norm.
3. **The decision in floating point.** A level counts as infeasible only when the Hankel norm
   exceeds ``1 + DECIDE_MARGIN``; the bracket shrinks by a safeguarded secant on the Hankel
   norm (:func:`qdesign.routes.twoblock.two_block_infimum`).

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
from .twoblock import DECIDE_MARGIN, TwoBlock, series, two_block_infimum, z_to_s

__all__ = ["DiscreteBound", "discrete_lower_bound", "discrete_weight", "two_block_infimum",
           "optimum_poles", "notch_poles", "DECIDE_MARGIN"]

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
    ss: tuple = None  # (A, B, C, D) of V at z = (1 + s)/(1 - s)
    realisation: str = "factored"  # or "polynomial" (see _realisation)


# working precision (bits) of the certificate: the trigonometric sums become polynomials in
# cos(theta) with Chebyshev coefficients up to 2^(degree - 1), which 53 bits would blur
CERT_PREC = 128


def _q(x):
    """The float ``x`` as the exact rational it is (python-flint's fmpq)."""
    return flint.fmpq(*float(x).as_integer_ratio())


def _qpoly(desc):
    """An fmpq_poly (ascending, exact) from float coefficients descending."""
    return flint.fmpq_poly([_q(x) for x in np.asarray(desc, float)[::-1]])


def exact_weight(W, T, k, h):
    """``(num, den)``: the weight in z as exact polynomials (fmpq_poly, ascending in z).

    The same products as :func:`_base_weight` and :func:`_corrected` of the float inputs (W's
    coefficients, ``2 / T``, the fit's ``p`` and ``d``), without rounding: expanded in float,
    a weight whose poles crowd z = 1 loses its digits there (an order-4 W_PD with poles at
    0.05-3 rad/s at 1 kHz: 9e-4 off at theta = 1e-3), and the certificate is of the
    polynomials it is given.
    """
    load(flint)
    Pq = flint.fmpq_poly
    a, b = _coeffs(W)
    n = max(a.size, b.size) - 1
    c = _q(2.0 / T)
    zm, zp = Pq([-1, 1]), Pq([1, 1])

    def bilinear(p, m):
        out = Pq([0])
        for i, pi in enumerate(p[::-1]):  # pi multiplies s^i
            out += _q(pi) * c ** i * zm ** i * zp ** (m - i)
        return out

    num = bilinear(a, n)
    den = bilinear(b, n - k) * Pq([0, 2]) ** k
    if h is not None:
        p, d = h
        K, M = p.size - 1, d.size - 1
        num *= Pq([_q(x) for x in p[::-1]]) * Pq([0, 1]) ** M  # z^K p(z^-1) z^M
        den *= Pq([_q(x) for x in d[::-1]]) * Pq([0, 1]) ** K  # z^M d(z^-1) z^K
    return num, den


def _float_desc(P):
    """Float coefficients, descending, of an fmpq_poly (rounded once each)."""
    return _poly(np.array([float(x) for x in P.coeffs()[::-1]]))


def _trig_exact(P):
    """``|p(e^{j theta})|^2 = sum_k t_k cos(k theta)`` (real p): the ``t``, exactly (fmpq)."""
    c = P.coeffs()
    n = len(c) - 1
    zero = flint.fmpq(0)
    t = [sum((c[i] * c[i + k] for i in range(n + 1 - k)), zero) for k in range(n + 1)]
    return [t[0]] + [2 * x for x in t[1:]]


def _chebyshev_exact(t):
    """``sum_k t_k cos(k theta)`` as an exact polynomial in ``x = cos(theta)`` (fmpq_poly)."""
    Pq = flint.fmpq_poly
    out, prev, cur = Pq([t[0]]), Pq([1]), Pq([0, 1])
    for k, tk in enumerate(t[1:], start=1):
        if k > 1:
            prev, cur = cur, cur * Pq([0, 2]) - prev  # T_k = 2 x T_(k-1) - T_(k-2)
        out += tk * cur
    return out


def _even_exact(p):
    """``|p(j w)|^2`` as an exact polynomial in ``w`` (fmpq_poly), from p descending in s."""
    Pq = flint.fmpq_poly
    re, im = [], []
    for i, ci in enumerate(np.asarray(p, float)[::-1]):  # (j w)^i = j^i w^i
        k = i % 4
        v = _q(ci) * (1 if k in (0, 1) else -1)
        re.append(v if k % 2 == 0 else flint.fmpq(0))
        im.append(v if k % 2 == 1 else flint.fmpq(0))
    return Pq(re) ** 2 + Pq(im) ** 2


def _arb_poly(P):
    """An exact polynomial as an Arb one at the working precision (each coefficient rounded)."""
    return flint.arb_poly([flint.arb(x) for x in P.coeffs()])


def _certify_below(W, num, den, kappa, T):
    """``(pieces, None)``: ``kappa |V| <= |W|`` shown in Arb on that many pieces of ``[0, pi]``.

    ``num``, ``den``: V's exact polynomials (:func:`exact_weight`).

    ``(None, theta)`` where it fails (the inequality false at ``theta``), ``(None, "pieces")``
    when the pieces run out.

    ``f(theta) = |W|^2 |den V|^2 - kappa^2 |num V|^2 |den W|^2`` with ``|W(j w)|^2 =
    A2(w)/B2(w)`` (``w = theta/T``) and ``|p(e^{j theta})|^2`` a polynomial in ``cos theta``
    (:func:`_chebyshev_exact`). Each piece ``[m - h, m + h]`` is shown positive by the second-order
    form ``f(m) + f'(m) [-h, h] + f''([m - h, m + h]) [0, h^2] / 2``: the two terms of f are
    large and nearly equal (kappa ~ 1, and 1e27 each for a weight of order 4 at 1 kHz), which
    an enclosure of f or f' over the piece overestimates by their size; with f'' only, the
    pieces need a width of the square root of the margin, not the margin (a weight of order
    4 took over 200000 pieces with the first-order form and failed). Every polynomial is
    evaluated by Arb in C at :data:`CERT_PREC` bits.
    """
    load(flint)
    arb = flint.arb
    prec = flint.ctx.prec
    flint.ctx.prec = CERT_PREC
    try:
        a, b = _coeffs(W)
        A2, B2 = _arb_poly(_even_exact(a)), _arb_poly(_even_exact(b))  # ascending
        TN = _arb_poly(_chebyshev_exact(_trig_exact(num)))
        TD = _arb_poly(_chebyshev_exact(_trig_exact(den)))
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
# -> 0.519415. Higher degrees tighten the bound further (the two-block step in state space,
# :mod:`qdesign.routes.twoblock`, takes them): on the paper / dc_motor / the belt axis 5.365151
# / 0.7043052 / 0.6873857 with degree 20, 5.3651566 / 0.7043077 / 0.6873887 with 24, 5.3651611
# / 0.7043089 / 0.6873898 with 28, but the certificate of step 1 needs more pieces (0.3 s for
# the bound with 16, 0.6-1.3 s with 24, 2-5 s with 28): the default is 16, and ``--gap`` asks
# for more where the gap is not reached (qdesign.routes.socp, GAP_FIT_ORDERS)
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
# the (degree, over both poles) tried in turn, after the degree asked for, when a fit cannot
# be certified or the two-block step fails in floating point (the pole at FIT_POLE_LOW, near
# z = 1, costs the digits there first); 0 is Tustin alone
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
    """``(num, den, k, h)``: Tustin's weight times the fitted correction of degree ``order``.

    ``h = (p, d)`` the correction (ascending in ``z^-1``), None for Tustin's weight alone.
    """
    num, den, k = _base_weight(W, T)
    h = _fitted_correction(W, T, num, den, order, low_pole) if order else None
    if h is not None:
        # h = p(z^-1)/d(z^-1) = (p(z) z^-K) / (d(z) z^-M), p and d read as descending in z
        p, d = h
        num = np.polymul(num, np.concatenate([p, np.zeros(d.size - 1)]))
        den = np.polymul(den, np.concatenate([d, np.zeros(p.size - 1)]))
    return num, den, k, h


def _weight_in_s(W, T, k, h, kappa):
    """``(A, B, C, D)`` of ``V`` at ``z = (1 + s)/(1 - s)``, built factor by factor.

    ``T(W)`` there is ``W(2 s / T)``, the factor ``((1 + z^-1)/2)^k`` is ``(1 + s)^-k``, and
    the correction ``h`` is realised in z (a shift register over its two poles) and mapped by
    :func:`qdesign.routes.twoblock.z_to_s`. The same rational function as ``num / den`` in z
    (which step 1 certifies), without expanding it: the expanded polynomials carry the fit's
    ``z^-(K-2)`` as a root of order K - 2 at ``s = -1``.
    """
    a, b = _coeffs(W)
    c = 2.0 / T
    an = a * c ** np.arange(a.size - 1, -1, -1)
    bn = np.polymul(b * c ** np.arange(b.size - 1, -1, -1), _pow([1.0, 1.0], k))
    lead = bn[0]
    if bn.size == 1:  # a constant: scipy's tf2ss gives it a state at s = 0
        sys = (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.atleast_2d(an[-1] / lead))
    else:
        sys = tuple(np.atleast_2d(x) for x in signal.tf2ss(an / lead, bn / lead))
    if h is not None:
        p, d = h
        dz = np.concatenate([d, np.zeros(p.size - d.size)])  # d(z^-1) z^K: descending in z
        hz = tuple(np.atleast_2d(x) for x in signal.tf2ss(p / dz[0], dz / dz[0]))
        sys = series(sys, z_to_s(*(x.reshape(shape) for x, shape in zip(
            hz, [(p.size - 1,) * 2, (p.size - 1, 1), (1, p.size - 1), (1, 1)]))))
    A, B, C, D = (np.atleast_2d(x) for x in sys)
    n = A.shape[0] if A.size else 0
    return A.reshape(n, n), B.reshape(n, 1), kappa * C.reshape(1, n), kappa * D.reshape(1, 1)


def _to_s(p_z):
    """``p((1+s)/(1-s)) (1-s)^n`` for p descending in z: descending in s."""
    n = p_z.size - 1
    out = np.zeros(n + 1)
    up, down = _powers([1.0, 1.0], n), _powers([-1.0, 1.0], n)
    for i, pi in enumerate(p_z[::-1]):  # pi multiplies z^i
        term = pi * np.convolve(up[i], down[n - i])
        out[-term.size:] += term
    return _poly(out) if np.any(out) else out


def _polynomial_realisation(num, den):
    """``(A, B, C, D)`` of ``num / den`` (descending in z) at ``z = (1+s)/(1-s)``, balanced."""
    P, Q = _to_s(num), _to_s(den)
    A, B, C, D = signal.tf2ss(P / Q[0], Q / Q[0])
    A, (scale, _) = sla.matrix_balance(A, permute=False, separate=True)
    return A, B / scale[:, None], C * scale[None, :], np.atleast_2d(D)


def _modulus(ss_, w):
    A, B, C, D = ss_
    n = A.shape[0]
    if not n:
        return np.full(w.size, abs(D[0, 0]))
    x = np.linalg.solve(1j * w[:, None, None] * np.eye(n)[None] - A[None],
                        np.broadcast_to(B, (w.size, n, 1)))
    return np.abs((C[None] @ x)[:, 0, 0] + D[0, 0])


# the realisation step 2 takes is accepted where its modulus is the certified weight's to this
REALISATION_RTOL = 1e-8


def _realisation(W, T, k, h, num, den, kappa):
    """``(ss, how)``: a realisation in s of the certified ``kappa num / den`` (exact), or raise.

    The weight factor by factor (:func:`_weight_in_s`) where its modulus on 400 points of the
    circle is the certified polynomials' to :data:`REALISATION_RTOL`, evaluated exactly (Arb,
    128 bits): the certificate is of those polynomials, whose float coefficients lose their
    digits near z = 1 when the weight's poles crowd there (an order-4 weight with poles at
    0.05-3 rad/s at 1 kHz: 9e-4 apart at theta = 1e-3). Else the polynomials' own
    realisation (mapped to s, balanced), if it holds the same test at the margin kappa keeps,
    KAPPA_MARGIN; else FloatingPointError.
    """
    th = np.linspace(0.0, math.pi, 401)[:-1]
    prec = flint.ctx.prec
    flint.ctx.prec = CERT_PREC
    try:
        pn = flint.acb_poly([flint.acb(x) for x in num.coeffs()])
        pd = flint.acb_poly([flint.acb(x) for x in den.coeffs()])
        exact = np.array([float(abs(pn(flint.acb(math.cos(t), math.sin(t)))
                                    / pd(flint.acb(math.cos(t), math.sin(t))))) for t in th])
    finally:
        flint.ctx.prec = prec
    exact *= kappa
    w = np.tan(th / 2)
    factored = _weight_in_s(W, T, k, h, kappa)
    err = np.max(np.abs(_modulus(factored, w) / exact - 1.0))
    if err <= REALISATION_RTOL:
        return factored, "factored"
    poly = _polynomial_realisation(_float_desc(num) * kappa, _float_desc(den))
    err_p = np.max(np.abs(_modulus(poly, w) / exact - 1.0))
    if np.all(np.isfinite(poly[0])) and err_p <= KAPPA_MARGIN:
        return poly, f"polynomial (the factored one departs by {err:.1e})"
    raise FloatingPointError("no realisation in s of the certified weight: the factored one "
                             f"departs from it by {err:.1e}, the polynomials' by {err_p:.1e}")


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
    num, den, k, h = _corrected(W, T, order, low_pole)
    load(flint)
    num_q, den_q = exact_weight(W, T, k, h)
    num, den = _float_desc(num_q), _float_desc(den_q)  # rounded once: for the grids below
    # uniform, and log-spaced toward z = 1, where a slow pole of W bends the ratio within a
    # fraction of the uniform spacing (an order-4 W_PD with a pole at 0.05 rad/s at 1 kHz:
    # theta = 5e-5)
    th = np.unique(np.concatenate([np.linspace(0.0, math.pi, 20001),
                                   np.geomspace(1e-7, math.pi, 4000)]))
    z = np.exp(1j * th)
    v = np.abs(np.polyval(num, z) / np.polyval(den, z))
    wv = np.abs(np.polyval(a, 1j * th / T) / np.polyval(b, 1j * th / T))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(v > 0, wv / v, np.inf)
    kappa = min(1.0, float(np.min(ratio))) * (1.0 - KAPPA_MARGIN)
    ran_out = 0
    for _ in range(8):
        pieces, where = _certify_below(W, num_q, den_q, kappa, T)
        if pieces is not None:
            ss_, how = _realisation(W, T, k, h, num_q, den_q, kappa)
            return DiscreteWeight(num * kappa, den, kappa, k, pieces, ss_, how)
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
                         max_steps: int = 100, fit_order: int = FIT_ORDER) -> DiscreteBound:
    """A lower bound of eq. (35) over every admissible Q_d at sample time ``dt`` (see module).

    Parameters
    ----------
    problem : Problem
    dt : float, optional
        Default: the problem's loop sample time.
    rtol : float
        Relative width of the bracket to reach.
    fit_order : int
        Degree of the weights' fitted correction (:data:`FIT_ORDER`): higher is tighter and
        slower (its certificate in step 1 needs more pieces); where it cannot be certified
        the fits of :data:`FIT_FALLBACK` are tried, and the record says which was used.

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
    fit_order = int(fit_order)
    if not 0 <= fit_order <= MAX_FIT_ORDER:
        raise ProblemError(f"fit_order must be an integer in [0, {MAX_FIT_ORDER}], got "
                           f"{fit_order}")
    model = loop_model(problem, T)
    return _cached(_key(problem, model) + (fit_order, float(rtol), int(max_steps)),
                   problem.W_PD, problem.W_MD, model)


# the certificate of step 1 at degree 32 takes 5-13 s on the reference problems; beyond it the
# Chebyshev coefficients outgrow CERT_PREC's margin
MAX_FIT_ORDER = 32


def _key(problem, model) -> tuple:
    """What the bound and the optimum's poles depend on: the weights and the loop model."""
    return (tuple(map(tuple, _coeffs(problem.W_PD))), tuple(map(tuple, _coeffs(problem.W_MD))),
            float(model.dt), int(model.delay_samples), tuple(complex(z) for z in model.zeros))


_CACHE: dict = {}


def _cached(key, W_PD, W_MD, model):  # noqa: N803 - the paper's symbols
    if key not in _CACHE:
        if len(_CACHE) > 32:
            _CACHE.clear()
        _CACHE[key] = _bound(W_PD, W_MD, model, *key[-3:])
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


def _bound(W_PD, W_MD, model, fit_order, rtol, max_steps) -> DiscreteBound:  # noqa: N803
    t0 = time.perf_counter()
    T = model.dt
    r = model.delay_samples + 1
    rhp, on_circle, cons, notes = _inner_zeros(model)
    failed = []
    fits = (((fit_order, True),) if fit_order else ()) + tuple(
        f for f in FIT_FALLBACK if f[0] <= fit_order and f != (fit_order, True))
    for order, both in fits:
        label = f"{order} over both poles" if both and order else f"{order}"
        try:
            V1, V2 = (discrete_weight(W, T, order, low_pole=both) for W in (W_PD, W_MD))
        except (ProblemError, FloatingPointError) as exc:
            if (order, both) == fits[-1]:
                raise
            failed.append(f"{label} ({' '.join(str(exc).split())})")
            continue
        try:
            lo, hi, steps, floor = two_block_infimum(
                V1.ss, V2.ss, rhp, rtol=rtol, max_steps=max_steps,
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
    for name, V in (("W_PD", V1), ("W_MD", V2)):
        if V.realisation != "factored":
            notes.append(f"{name}'s weight enters step 2 by its polynomials' realisation: "
                         f"{V.realisation}")
    if failed:
        notes.append("the weights' fit of degree " + ", ".join(failed) + " failed; the bound "
                     f"uses degree {order}" + (" (Tustin's weights alone)" if not order else
                                               f" over z = {', '.join(f'{x:g}' for x in poles)}"))
    return DiscreteBound(lo, hi, T, "weights below W certified in Arb; Hankel test in double "
                         "precision, in state space (infeasible only above 1 + "
                         f"{DECIDE_MARGIN:g})",
                         {"W_PD": V1.kappa, "W_MD": V2.kappa}, floor, r, tuple(cons), steps,
                         time.perf_counter() - t0, tuple(notes),
                         {"fit_order": order, "fit_poles": poles})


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
    (n1, d1, k1, h1), (n2, d2, k2, h2) = (_corrected(W, T, fit_order)
                                          for W in (problem.W_PD, problem.W_MD))
    try:
        v1 = _weight_in_s(problem.W_PD, T, k1, h1, 1.0)
        v2 = _weight_in_s(problem.W_MD, T, k2, h2, 1.0)
        _, hi, _, _ = two_block_infimum(v1, v2, rhp, rtol=1e-6, floors=[
            abs(np.polyval(n1, zi) / np.polyval(d1, zi)) for zi in on_circle])
        tb = TwoBlock(v1, v2, rhp)
        part = tb.antistable(hi * (1.0 + gamma_margin))
        if part is None:
            raise SolverError("the two-block problem has no antistable part at its optimum")
        A11, B1, C1 = part
        Hh, _ = glover_zero(ct.ss(-A11, B1, -C1, np.zeros((1, 1))))
    except (np.linalg.LinAlgError, FloatingPointError, ValueError) as exc:
        raise SolverError(f"the optimum's poles in z: the two-block step failed in floating "
                          f"point ({' '.join(str(exc).split())})") from None
    s = np.concatenate([tb.zeros_M, -np.linalg.eigvals(np.atleast_2d(Hh.A))
                        if Hh.nstates else np.zeros(0)])
    z = (1.0 + s) / (1.0 - s)
    out = []
    for zi in z[np.isfinite(z) & (np.abs(z) < 1.0 - 1e-9)]:
        if all(abs(zi - w) > 1e-6 * max(1.0, abs(w)) for w in out):
            out.append(zi)
    return np.array(out, complex)


def notch_poles(problem, dt: float | None = None, radius: float = 0.975) -> np.ndarray:
    """Poles at ``radius z_c`` for each zero ``z_c`` on the unit circle that Q_d carries.

    The bound leaves Q_d free at such a zero (the cost there is fixed, nothing else: step 2 of
    the module), but every Q_d vanishes at it; ``X`` with a pole at ``radius z_c`` gives Q_d the
    notch ``(1 - z_c z^-1) / (1 - radius z_c z^-1)``, which approaches the unconstrained Q as
    the radius nears 1. On the double integrators (their zero at z = -1) the default design in
    z is 8.6e-5 / 6.7e-5 above the bound without it, 5.6e-5 / 6.2e-5 with 0.975, 1.0e-5 /
    9.8e-6 with 0.997 (0.98: 4.5e-5 / 4.9e-5; 0.995: 1.5e-5 / 1.4e-5; 0.999: 3.6e-5 / 4.0e-5,
    where the grid no longer resolves the notch).

    Returns
    -------
    numpy.ndarray
        Complex poles, conjugate pairs complete; empty when Q_d carries no zero on the circle.
    """
    T = dt or problem.loop_dt_s
    if not T:
        raise ProblemError("the notch poles in z need a sample time ([loop] dt_s or dt)")
    if not 0.0 < radius < 1.0:
        raise ProblemError(f"the notch radius must lie in (0, 1), got {radius!r}")
    _, on_circle, _, _ = _inner_zeros(loop_model(problem, T))
    return np.array([radius * complex(z) / abs(z) for z in on_circle], complex)
