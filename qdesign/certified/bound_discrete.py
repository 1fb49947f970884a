"""A rigorous upper bound on the cost of a discrete Q against continuous weights.

The weights live at ``s = j omega`` and a discrete Q at ``z = exp(j omega T)``: the cost
``f(omega) = ||[c_j(j omega) + m_j(j omega) Q(e^{j omega T})]_j||`` has no finite state-space
realisation, so its supremum over ``[0, pi/T]`` cannot be an ab13dd norm. It is bounded here
interval by interval with Taylor's theorem to second order: on ``I = [omega_0 - h, omega_0 + h]``::

    |f(omega)| <= max_{t = +-h} ||f(omega_0) + t f'(omega_0)|| + h^2/2 sup_I ||f''||,

(``||a + t b||`` is convex in t, so the linear part peaks at an end), with::

    f_j'' = c_j'' + m_j'' Q + 2 m_j' Q_w + m_j Q_ww.

The suprema of the continuous parts over the disc ``|s - j omega_0| <= h`` come from their
zeros and poles (products of distances, and Cauchy's estimate ``|r^(n)| <= n! M_rho /
(rho - h)^n`` on a larger disc); those of Q and its frequency derivatives are global:
``||Q||``, ``||Q_w|| = T ||z Q'||`` and ``||Q_ww|| = T^2 ||z Q' + z^2 Q''||``, exact H-infinity
norms of discrete LTI systems (slycot ab13dd; for an FIR Q a trigonometric-polynomial bound
through Bernstein's inequality), inflated by their tolerance. Where the intervals grow many
(:data:`LOCAL_S2_AFTER`), ``||Q_ww||`` is also bounded above a few frequencies ``omega_s``, as
``T^2 ||H^2 (z Q' + z^2 Q'')|| / |H(omega_s)|^2`` with the high-pass
``H = (z - 1)/(z - e^{-omega_s T})`` (``|H|`` grows with omega on the circle): a Q whose second
derivative peaks near DC (a continuous design's slow poles, sampled) is then not refined for
it decades above. Intervals whose bound exceeds the best value seen by more than
``bound_rtol`` are halved until none does (or the interval budget is spent); the reported
value is the largest interval bound, so it holds either way. The floating-point evaluation of
each interval is the only thing not enclosed; its error is many orders below the ``1e-9``
relative margin added at the end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.certificate import Certificate, max_pole_real
from ..core.grid import band_rad_s
from ..core.heavy import ct
from ..core.lti import Resolvent, ss_response
from ..problem.costs import costs_for

__all__ = ["certify_discrete", "derivative_norms"]

# relative margin added to every norm from ab13dd (its tolerance is 1e-10) and to the result
_NORM_MARGIN = 1e-8
_RESULT_MARGIN = 1e-9
_THETAS = np.array([0.05, 0.15, 0.35, 0.6, 0.85])
# the local bounds of ||Q_ww|| (module text) are formed once a bound needs this many intervals,
# above these fractions of Nyquist; their ab13dd tolerance and the margin added to each. Their
# three norms (of order 3n + 2) cost as much as 120 000-170 000 intervals of the default
# order-46 Q in z (0.7 s on the paper, dc_motor, the belt axis; measured on a Zen 5 EPYC): the
# paper's eq. (35) needs 70 000 intervals without them (0.38 s in all, 1.1 s with them at
# 60 000), the double integrator's 360 000 (2.2 s; 0.85 s with them at this threshold)
LOCAL_S2_AFTER = 100_000
LOCAL_S2_AT = (1e-3, 1e-2, 1e-1)
_LOCAL_TOL, _LOCAL_MARGIN = 1e-6, 1e-4


def _derivative_systems(Q):
    """``z Q'(z)`` and ``z Q' + z^2 Q''`` as discrete systems (orders 2n and 3n)."""
    A, B, C = Q.A, Q.B, Q.C
    n = A.shape[0]
    Z, eye = np.zeros((n, n)), np.eye(n)
    A2 = np.block([[A, Z], [eye, A]])
    D1 = ct.ss(A2, np.vstack([B, np.zeros_like(B)]), np.hstack([-C, -C @ A]), [[0.0]], Q.dt)
    A3 = np.block([[A, Z, Z], [eye, A, Z], [Z, eye, A]])
    B3 = np.vstack([B, np.zeros_like(B), np.zeros_like(B)])
    D2 = ct.ss(A3, B3, np.hstack([C, 3 * C @ A, 2 * C @ A @ A]), [[0.0]], Q.dt)
    return D1, D2


def _fir_taps(Q):
    """Impulse response ``[D, h_1, ..., h_n]`` when Q is an FIR filter (nilpotent A), else None."""
    A = Q.A
    n = A.shape[0]
    if n == 0 or np.any(np.triu(A)) or n > 4096:
        return None
    h = [float(Q.D[0, 0])]
    x = Q.B.copy()
    for _ in range(n):
        h.append(float((Q.C @ x)[0, 0]))
        x = A @ x
    if np.any(x):  # not nilpotent after all
        return None
    return np.asarray(h)


def _trig_sup(a: np.ndarray) -> float:
    """Rigorous sup over the circle of ``sum_k a_k e^{-j k theta}`` (Bernstein's inequality)."""
    N = a.size - 1
    if N == 0:
        return abs(float(a[0]))
    K = 1 << int(np.ceil(np.log2(256 * N + 1)))
    peak = float(np.max(np.abs(np.fft.fft(a, K))))
    return peak / (1.0 - np.pi * N / K)


def derivative_norms(Q) -> tuple[float, float, float]:
    """``(||Q||, ||Q_w||, ||Q_ww||)`` over the unit circle (w the frequency in rad/s).

    Exact norms (ab13dd) inflated by their tolerance, or a rigorous trigonometric-polynomial
    bound for an FIR Q. The last few are kept: a design's Q is certified by the route, by the
    loop checks and again by compare, and its three norms are the same each time.
    """
    key = _key(Q)
    if key in _NORMS:
        return _NORMS[key]
    norms, fell_back = _derivative_norms(Q)
    if not fell_back:  # a fallback's looser bound is not kept for the next caller
        if len(_NORMS) >= 16:
            _NORMS.pop(next(iter(_NORMS)))
        _NORMS[key] = norms
    return norms


_NORMS: dict = {}
_LOCAL_S2: dict = {}


def _key(Q) -> tuple:
    """A discrete Q's identity for the caches: its sample time and state-space bytes."""
    return (float(Q.dt), Q.A.shape) + tuple(np.ascontiguousarray(M, float).tobytes()
                                            for M in (Q.A, Q.B, Q.C, Q.D))


def _derivative_norms(Q) -> tuple[float, float, float]:
    T = float(Q.dt)
    taps = _fir_taps(Q)
    if taps is not None:
        k = np.arange(taps.size, dtype=float)
        return (_trig_sup(taps), T * _trig_sup(taps * k), T * T * _trig_sup(taps * k * k)), False
    D1, D2 = _derivative_systems(Q)
    out, fell_back = [], False
    for sys, scale in ((Q, 1.0), (D1, T), (D2, T * T)):
        try:
            val = float(ct.linfnorm(sys, tol=1e-10)[0])
        except Exception:  # noqa: BLE001 - fall back to the (looser) triangle inequality
            val, fell_back = _resolvent_bound(sys), True
        out.append(scale * val * (1 + _NORM_MARGIN))
    return tuple(out), fell_back


def _resolvent_bound(sys) -> float:
    """A crude rigorous bound ``sum_k |C A^k B| + |D|`` (geometric tail) when ab13dd fails."""
    A, B, C = sys.A, sys.B, sys.C
    total, x = abs(float(sys.D[0, 0])), B.copy()
    for k in range(20000):
        total += float(np.abs(C @ x).sum())
        x = A @ x
        if np.linalg.norm(x) < 1e-18 * max(1.0, np.linalg.norm(B)):
            break
    nrm = np.linalg.norm(A, 2)
    if nrm < 1:
        total += float(np.linalg.norm(C) * np.linalg.norm(x) / (1 - nrm))
    else:
        total = np.inf
    return total


def _sum_of_products_but_one(a: np.ndarray) -> np.ndarray:
    """``sum_i prod_{j != i} a[:, j]`` per row, by prefix and suffix products (no division).

    The derivative of a product by the product rule, in O(n) per row where deleting each
    factor in turn costs O(n^2); exact at a zero factor, where dividing would not be.
    """
    rows, n = a.shape
    if n == 0:
        return np.zeros(rows, a.dtype)
    ones = np.ones((rows, 1), a.dtype)
    prefix = np.cumprod(np.concatenate([ones, a[:, :-1]], axis=1), axis=1)
    suffix = np.cumprod(np.concatenate([ones, a[:, :0:-1]], axis=1), axis=1)[:, ::-1]
    return np.sum(prefix * suffix, axis=1)


@dataclass
class _Rational:
    """A continuous rational factor ``k prod(s - z) / prod(s - p)`` on discs of the axis."""

    z: np.ndarray
    p: np.ndarray
    k: float

    @classmethod
    def of(cls, zpk):
        z, p, k = zpk
        return cls(np.asarray(z, complex), np.asarray(p, complex), float(k))

    def value_and_derivative(self, x):
        """``r(x)`` and ``r'(x)`` by the product rule (robust at zeros)."""
        dz = x[:, None] - self.z[None, :]
        dp = x[:, None] - self.p[None, :]
        numz = np.prod(dz, axis=1) if self.z.size else np.ones_like(x)
        den = np.prod(dp, axis=1) if self.p.size else np.ones_like(x)
        val = self.k * numz / den
        d = _sum_of_products_but_one(dz)
        dval = self.k * d / den
        if self.p.size:
            dval = dval - val * np.sum(1.0 / dp, axis=1)
        return val, dval

    def disc_bounds(self, x0, h):
        """Upper bounds of ``|r|``, ``|r'|``, ``|r''|`` on the discs ``|s - x0| <= h``."""
        az = np.abs(x0[:, None] - self.z[None, :])
        ap = np.abs(x0[:, None] - self.p[None, :])
        d = ap.min(axis=1) if self.p.size else np.full(x0.shape, np.inf)

        def M(rho):  # sup |r| on the disc of radius rho (inf where a pole is inside)
            num = np.prod(az + rho[:, None], axis=1) if self.z.size else np.ones_like(rho)
            gap = ap - rho[:, None]
            with np.errstate(divide="ignore", invalid="ignore"):
                den = np.prod(np.maximum(gap, 0.0), axis=1) if self.p.size else np.ones_like(rho)
                out = abs(self.k) * num / den
            return np.where(rho < d, out, np.inf)

        m0 = M(h)
        # |r'| by the product rule on the h-disc
        with np.errstate(divide="ignore", invalid="ignore"):
            den = np.prod(np.maximum(ap - h[:, None], 0.0), axis=1) if self.p.size else 1.0
            d1 = abs(self.k) * _sum_of_products_but_one(az + h[:, None]) / den
        if self.p.size:
            with np.errstate(divide="ignore", invalid="ignore"):
                d1 = d1 + m0 * np.sum(1.0 / np.maximum(ap - h[:, None], 0.0), axis=1)
        d1 = np.where(h < d, d1, np.inf)
        # |r''| by Cauchy's estimate on larger discs, the best of a few radii
        scale = np.where(np.isfinite(d), d - h,
                         np.maximum.reduce([np.abs(x0), h, np.full(h.shape, 1.0)]) * 10.0)
        d2 = np.full(h.shape, np.inf)
        for theta in _THETAS if self.p.size else np.array([0.05, 0.2, 1.0, 5.0, 50.0]):
            rho = h + theta * scale
            with np.errstate(invalid="ignore", over="ignore"):
                d2 = np.minimum(d2, 2.0 * M(rho) / (rho - h) ** 2)
        return m0, d1, d2


@dataclass
class _Part:
    """One component ``c + m Q`` with its rational offset and gain."""

    c: _Rational | None
    m: _Rational


def _parts(cost, problem):
    out = []
    for c, m in cost.parts(problem):
        out.append(_Part(None if c is None else _Rational.of(c), _Rational.of(m)))
    return out


class _QOnCircle:
    """Q and its frequency derivative on the unit circle, and its global derivative norms.

    Evaluated in modal form, ``Q(z) = sum r_i / (z - l_i) + D`` and
    ``z Q'(z) = -z sum r_i / (z - l_i)^2`` (linear in the order per point), when the
    eigenvectors are well conditioned and the modal values agree with dense solves at test
    points to ``1e-10``; otherwise from two solves with ``(z I - A)`` per point
    (:class:`qdesign.core.lti.Resolvent`: forward substitution on a basis network, O(n) per
    point on a Laguerre one, whose repeated pole has no modal form).
    """

    def __init__(self, Q, sections=None):
        self.Q = ct.ss(Q)
        self.T = float(Q.dt)
        self.D1, _ = _derivative_systems(self.Q) if self.Q.nstates else (None, None)
        self.S0, self.S1, self.S2 = derivative_norms(self.Q) if self.Q.nstates else \
            (abs(float(self.Q.D[0, 0])), 0.0, 0.0)
        self.sections = None if sections is None else np.asarray(sections, float)
        # an FIR filter (nilpotent A: no modal form) is a polynomial in 1/z: Horner's rule
        self.taps = _fir_taps(self.Q) if sections is None else None
        self.modal = self._modal() if (self.Q.nstates and sections is None
                                       and self.taps is None) else None
        self.resolvent = Resolvent(self.Q)
        self.s2_above = None  # [(omega_s, bound of |Q_ww| for omega >= omega_s)], localize()

    def localize(self):
        """Bounds of ``|Q_ww|`` above the frequencies :data:`LOCAL_S2_AT` (module text), once.

        A split whose norm slycot does not return is left out: the global ``S2`` holds there.
        """
        if self.s2_above is not None:
            return
        key = _key(self.Q) + (self.S2,)
        if key in _LOCAL_S2:
            self.s2_above = _LOCAL_S2[key]
            return
        self.s2_above = []
        if not self.Q.nstates or not np.isfinite(self.S2):
            return
        _, D2 = _derivative_systems(self.Q)
        T, best = self.T, self.S2
        for frac in LOCAL_S2_AT:
            ws = frac * np.pi / T
            H = ct.ss(ct.tf([1.0, -1.0], [1.0, -np.exp(-ws * T)], T))
            try:
                with np.errstate(all="ignore"):
                    val = float(ct.linfnorm(H * H * D2, tol=_LOCAL_TOL)[0])
            except Exception:  # noqa: BLE001 - that split is left out
                continue
            h_at = abs(np.exp(1j * ws * T) - 1.0) / abs(np.exp(1j * ws * T) - np.exp(-ws * T))
            if np.isfinite(val) and h_at > 0:
                best = min(best, T * T * val * (1 + _LOCAL_MARGIN) / (h_at * h_at))
                self.s2_above.append((ws, best))
        if len(_LOCAL_S2) >= 16:
            _LOCAL_S2.pop(next(iter(_LOCAL_S2)))
        _LOCAL_S2[key] = self.s2_above

    def s2_on(self, lo):
        """A bound of ``|Q_ww|`` on intervals whose lower ends are ``lo`` (rad/s)."""
        s2 = np.full(np.shape(lo), self.S2)
        for ws, val in self.s2_above or ():
            s2 = np.where(lo >= ws, np.minimum(s2, val), s2)
        return s2

    def _modal(self):
        A, B, C = self.Q.A, self.Q.B, self.Q.C
        try:
            lam, V = np.linalg.eig(A)
            if np.linalg.cond(V) > 1e8:
                return None
            r = (C @ V)[0] * np.linalg.solve(V, B)[:, 0]
        except np.linalg.LinAlgError:
            return None
        z = np.exp(1j * np.linspace(0.0, np.pi, 16) * (1 - 1e-3))
        q_ref = ss_response(self.Q, z)[0, 0]
        d_ref = ss_response(self.D1, z)[0, 0]
        q_mod, d_mod = self._eval(lam, r, z)
        scale_q = max(np.max(np.abs(q_ref)), 1e-300)
        scale_d = max(np.max(np.abs(d_ref)), 1e-300)
        if np.max(np.abs(q_mod - q_ref)) > 1e-10 * scale_q or \
                np.max(np.abs(d_mod - d_ref)) > 1e-10 * scale_d:
            return None
        return lam, r

    def _eval(self, lam, r, z):
        inv = 1.0 / (z[:, None] - lam[None, :])
        q = inv @ r + float(self.Q.D[0, 0])
        return q, -z * ((inv * inv) @ r)

    def _eval_sections(self, z):
        """The cascade and ``z H'(z)`` from its own coefficients (product rule, O(n))."""
        w = 1.0 / z
        vals, ders = [], []
        for b0, b1, b2, a0, a1, a2 in self.sections:
            num, den = b0 + b1 * w + b2 * w * w, a0 + a1 * w + a2 * w * w
            # d/dz of f(1/z) is -f'(w) / z^2, so z d/dz = -w f'(w)
            dnum, dden = -w * (b1 + 2 * b2 * w), -w * (a1 + 2 * a2 * w)
            vals.append(num / den)
            ders.append((dnum * den - num * dden) / (den * den))
        vals, ders = np.array(vals), np.array(ders)
        n = len(vals)
        prefix = np.ones((n + 1, z.size), complex)
        suffix = np.ones((n + 1, z.size), complex)
        for k in range(n):
            prefix[k + 1] = prefix[k] * vals[k]
            suffix[n - 1 - k] = suffix[n - k] * vals[n - 1 - k]
        d = sum(prefix[k] * ders[k] * suffix[k + 1] for k in range(n))
        return prefix[n], d

    def at(self, omega):
        """``(Q, dQ/domega)`` at ``e^{j omega T}``.

        The last grid asked is kept: every cost's bound starts on the same one.
        """
        key = (omega.shape, omega.tobytes())
        memo = getattr(self, "_memo", None)
        if memo is not None and memo[0] == key:
            return memo[1]
        out = self._at(omega)
        self._memo = (key, out)
        return out

    def _at(self, omega):
        z = np.exp(1j * omega * self.T)
        if self.sections is not None:
            q, d = self._eval_sections(z)
            return q, 1j * self.T * d
        if self.taps is not None:
            w, k = 1.0 / z, np.arange(self.taps.size)
            # Q = sum h_k w^k, and z Q'(z) = -w dQ/dw = -sum k h_k w^k
            q = np.polyval(self.taps[::-1], w)
            return q, 1j * self.T * -np.polyval((k * self.taps)[::-1], w)
        if self.D1 is None:
            return ss_response(self.Q, z)[0, 0], np.zeros(z.shape, complex)
        if self.modal is not None:
            q, d = self._eval(*self.modal, z)
        else:
            q, d = self.resolvent.response_and_derivative(z)
        return q, 1j * self.T * d


def _interval_bounds(parts, qc: _QOnCircle, w0, h):
    """Per interval: the bound of the cost on it, and the cost at its centre."""
    x0 = 1j * w0
    q0, q1 = qc.at(w0)
    lin_lo = np.zeros(w0.shape)
    lin_hi = np.zeros(w0.shape)
    rem = np.zeros(w0.shape)
    val = np.zeros(w0.shape)
    s2 = qc.s2_on(w0 - h)
    q1sup = np.minimum(qc.S1, np.abs(q1) + h * s2)
    q0sup = np.minimum(qc.S0, np.abs(q0) + h * q1sup)
    for part in parts:
        mv, md = part.m.value_and_derivative(x0)
        f0 = mv * q0
        f1 = 1j * md * q0 + mv * q1
        m0, m1, m2 = part.m.disc_bounds(x0, h)
        r = m2 * q0sup + 2 * m1 * q1sup + m0 * s2
        if part.c is not None:
            cv, cd = part.c.value_and_derivative(x0)
            f0 = f0 + cv
            f1 = f1 + 1j * cd
            r = r + part.c.disc_bounds(x0, h)[2]
        val += np.abs(f0) ** 2
        lin_lo += np.abs(f0 - h * f1) ** 2
        lin_hi += np.abs(f0 + h * f1) ** 2
        rem += (0.5 * h * h * r) ** 2
    with np.errstate(invalid="ignore"):
        ub = np.sqrt(np.maximum(lin_lo, lin_hi)) + np.sqrt(rem)
    return np.where(np.isfinite(ub), ub, np.inf), np.sqrt(val)


def rigorous_sup(parts, qc: _QOnCircle, omega_lo: float, nyquist: float, rtol: float,
                 max_intervals: int, n0: int):
    """``(bound, best_value, omega_at_best, intervals, converged)`` over ``[0, nyquist]``."""
    edges = np.concatenate([[0.0], np.logspace(np.log10(omega_lo), np.log10(nyquist), n0)])
    lo, hi = edges[:-1], edges[1:]
    ub, val = _interval_bounds(parts, qc, 0.5 * (lo + hi), 0.5 * (hi - lo))
    best, w_best = float(val.max()), float(0.5 * (lo + hi)[int(np.argmax(val))])
    done_ub = np.zeros(0)
    while True:
        target = best * (1 + rtol)
        bad = ub > target
        done_ub = np.concatenate([done_ub, ub[~bad]])
        if not bad.any():
            return float(done_ub.max()), best, w_best, done_ub.size, True
        total = done_ub.size + 2 * int(bad.sum())
        if total > LOCAL_S2_AFTER and qc.s2_above is None:
            qc.localize()
        if total > max_intervals:
            return float(max(done_ub.max(initial=0.0), ub[bad].max())), best, w_best, \
                done_ub.size + int(bad.sum()), False
        left, right = lo[bad], hi[bad]
        mid = 0.5 * (left + right)
        lo, hi = np.concatenate([left, mid]), np.concatenate([mid, right])
        ub, val = _interval_bounds(parts, qc, 0.5 * (lo + hi), 0.5 * (hi - lo))
        i = int(np.argmax(val))
        if val[i] > best:
            best, w_best = float(val[i]), float(0.5 * (lo[i] + hi[i]))


def certify_discrete(problem, Q, keys, options, sections=None) -> dict:
    """Rigorous upper bounds (method ``bound``) of the costs ``keys`` of a stable discrete Q.

    ``sections`` (second-order sections of the same Q) makes the bound evaluate the cascade
    from its own coefficients, as it is implemented.
    """
    Q = ct.ss(Q)
    nyq = np.pi / Q.dt
    lo = min(band_rad_s(problem)[0], nyq * 1e-6)
    qc = _QOnCircle(Q, sections)
    costs = costs_for(problem)
    mpr = max_pole_real(Q)
    out = {}
    for k in keys:
        parts = _parts(costs[k], problem)
        bound, best, w_best, n, ok = rigorous_sup(
            parts, qc, lo, nyq, options.bound_rtol, options.bound_max_intervals,
            min(options.grid_points, 4000))
        bound *= 1 + _RESULT_MARGIN
        note = "" if ok else (f"interval budget ({options.bound_max_intervals}) spent: the "
                              f"bound is {bound / best - 1:.2e} above the best grid value")
        out[k] = Certificate(True, bound, w_best, best, (bound - best) / bound, "bound", mpr,
                             note or f"rigorous bound over [0, Nyquist] from {n} intervals")
    return out

