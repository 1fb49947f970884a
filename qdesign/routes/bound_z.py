"""How far from the best for the filter that runs: a lower bound of eq. (35) for designs in z.

A design in z is ``Q_d = z^-r B_u(z) X(z)`` (:func:`qdesign.core.discrete.loop_model`: ``r = d + 1``
samples of delay, ``B_u`` the carried zeros of the sampled plant, X any stable filter), judged
on ``[0, Nyquist]`` against the continuous weights at ``s = j omega``. The continuous infimum of
:mod:`qdesign.routes.nehari` does not bound it. This module does, in three steps:

1. **Discrete weights below the continuous ones.** ``V(z) = kappa T(W)(z) ((1 + z^-1)/2)^k
   s(z)^k``: ``T`` the bilinear (Tustin) substitution, ``k`` the excess of an improper W (its
   pole at z = -1 cancelled), ``s`` a correction of Tustin's warp (:func:`_warp_factor`),
   ``kappa <= 1`` the largest factor with ``|V(e^{j theta})| <=
   |W(j theta / T)|`` on ``[0, pi]``, **certified** in ball arithmetic (python-flint's Arb) by
   subdividing ``[0, pi]`` until every piece's enclosure of
   ``|W|^2 |den V|^2 - kappa^2 |num V|^2 |den W|^2`` is positive. A cost with smaller weights is
   smaller for every Q, so the infimum with ``V`` is a lower bound of the infimum with ``W``.
   Tustin is exact at DC and warps frequency upward, ``(2/T) tan(theta/2) >= theta/T``: a
   weight that falls with frequency stays below itself (``kappa = 1`` up to the margin), a
   rising one is brought under by ``cos(theta/2)^k`` and back up to it by ``s(z)^k``.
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
   bisection step counts as infeasible only when the Hankel norm exceeds ``1 + DECIDE_MARGIN``.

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
from ..core.heavy import ct, flint, load, sla
from ..core.lti import improper_degree

__all__ = ["DiscreteBound", "discrete_lower_bound", "discrete_weight", "two_block_infimum",
           "DECIDE_MARGIN"]

# a bisection step is infeasible only with the Hankel norm above 1 + this (rounding of the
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
    for i, pi in enumerate(p[::-1]):  # pi multiplies s^i
        term = pi * c ** i * np.polymul(_pow([1.0, -1.0], i), _pow([1.0, 1.0], n - i))
        out[-term.size:] += term
    return out


def _pow(p, k):
    out = np.ones(1)
    for _ in range(k):
        out = np.polymul(out, p)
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


def _certify_below(W, num, den, kappa, T):
    """Pieces of ``[0, pi]`` on which ``kappa |V| <= |W|`` is shown in Arb; None if it fails."""
    load(flint)
    arb = flint.arb  # bound once: each attribute of the lazy module costs a lookup
    a, b = _coeffs(W)
    A2, B2 = _even(a), _even(b)  # |W|^2 = A2(w) / B2(w), w = theta / T
    tn, td = _trig(num), _trig(den)
    k2 = arb(kappa) ** 2
    Tq = arb(T)
    # coefficients as balls once; the derivatives' too
    cA2, cB2 = [arb(float(x)) for x in A2], [arb(float(x)) for x in B2]
    cdA2 = [arb(float(x)) for x in np.polyder(A2)] if A2.size > 1 else [arb(0)]
    cdB2 = [arb(float(x)) for x in np.polyder(B2)] if B2.size > 1 else [arb(0)]
    ctn = [(k, arb(float(x))) for k, x in enumerate(tn) if x != 0.0]
    ctd = [(k, arb(float(x))) for k, x in enumerate(td) if x != 0.0]
    zero = arb(0)

    def poly_at(p, x):
        y = zero
        for cf in p:
            y = y * x + cf
        return y

    def trig_pair(t, th):
        """``(sum t_k cos(k th), -sum k t_k sin(k th))``."""
        c, d = zero, zero
        for k, tk in t:
            if k == 0:
                c += tk
                continue
            kth = th * k
            c += tk * kth.cos()
            d -= tk * k * kth.sin()
        return c, d

    def f_and_df(th):
        w = th / Tq
        cd, dd = trig_pair(ctd, th)
        cn, dn = trig_pair(ctn, th)
        pa, pb = poly_at(cA2, w), poly_at(cB2, w)
        f = pa * cd - k2 * pb * cn
        df = (poly_at(cdA2, w) / Tq * cd + pa * dd
              - k2 * (poly_at(cdB2, w) / Tq * cn + pb * dn))
        return f, df

    # the mean-value form f(mid) + f'([lo, hi]) [-h, h]: the two terms of f are large and
    # nearly equal (kappa ~ 1), which a direct enclosure of f overestimates by their size
    stack = [(0.0, math.pi)]
    pieces = 0
    while stack:
        lo, hi = stack.pop()
        pieces += 1
        if pieces > _MAX_PIECES:
            return None
        h = 0.5 * (hi - lo)
        fm, _ = f_and_df(arb(lo + h))
        _, dfi = f_and_df(arb(lo + h, h))
        if fm + dfi * arb(0, h) > 0:
            continue
        if fm < 0 or hi - lo < 1e-13:
            return None
        stack += [(lo, lo + h), (lo + h, hi)]
    return pieces


# terms of the warp factor's series (degree in z per excess of an improper weight): on the
# paper the bound in z rises from 5.35155 to 5.36279 with 8 (the best design: 5.36524)
WARP_TERMS = 8


def _warp_factor(K: int) -> np.ndarray:
    """``s(z)``, degree K, with ``|s(e^{j theta})|^2 = sum_{n<=K} f_n u^{2n}`` and s(1) = 1.

    ``u = 2 sin(theta/2)``, ``f_n`` the coefficients of ``(arcsin(x)/x)^2`` in ``x^2 = u^2/4``:
    all positive, so the truncation lies below ``((theta/2)/sin(theta/2))^2``.
    """
    a = np.array([math.comb(2 * n, n) / (4.0 ** n * (2 * n + 1)) for n in range(K + 1)])
    f = np.convolve(a, a)[:K + 1] / 4.0 ** np.arange(K + 1)
    lp = np.zeros(2 * K + 1)  # z^K F(2 - z - 1/z), descending
    up = np.ones(1)
    for n in range(K + 1):
        if n:
            up = np.polymul(up, [-1.0, 2.0, -1.0])
        lp[K - n:K - n + up.size] += f[n] * up
    r = np.roots(lp)
    sf = np.real(np.poly(r[np.abs(r) < 1.0]))
    return sf / abs(np.polyval(sf, 1.0))


def discrete_weight(W, T: float) -> DiscreteWeight:
    """``V(z)`` below the continuous weight ``W`` on ``[0, Nyquist]``, certified (step 1).

    Raises
    ------
    ProblemError
        If no factor ``kappa`` can be certified (W vanishing on the band).
    """
    a, b = _coeffs(W)
    k = max(0, improper_degree(W))
    n = max(a.size, b.size) - 1
    c = 2.0 / T
    # V_T = sum a_i c^i (z-1)^i (z+1)^(n-i) / sum b_j c^j (z-1)^j (z+1)^(n-j); with k > 0 the
    # denominator carries (z+1)^k, which ((z+1)/(2z))^k cancels: den = b-part (2z)^k
    num = _bilinear(a, n, c)
    den = _bilinear(b, n - k, c)
    den = np.polymul(den, _pow([2.0, 0.0], k))
    if k:
        # Tustin's warp makes an improper W's |T(W)| ~ |W| tan(theta/2)/(theta/2) high up, and
        # cos(theta/2)^k takes it to (sin(theta/2)/(theta/2))^k, 36% low at Nyquist; the
        # factor |s(e^{j theta})|^2 = F(u^2) ~ ((theta/2)/sin(theta/2))^2 restores it from
        # below (F the power series of (arcsin(x)/x)^2, x = u/2 = sin(theta/2), truncated:
        # its coefficients are positive), per excess
        sf = _warp_factor(WARP_TERMS)
        for _ in range(k):
            num = np.polymul(num, sf)
            den = np.polymul(den, np.concatenate([[1.0], np.zeros(sf.size - 1)]))
    th = np.linspace(0.0, math.pi, 20001)
    z = np.exp(1j * th)
    v = np.abs(np.polyval(num, z) / np.polyval(den, z))
    wv = np.abs(np.polyval(a, 1j * th / T) / np.polyval(b, 1j * th / T))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(v > 0, wv / v, np.inf)
    kappa = min(1.0, float(np.min(ratio))) * (1.0 - KAPPA_MARGIN)
    for _ in range(8):
        pieces = _certify_below(W, num, den, kappa, T)
        if pieces is not None:
            return DiscreteWeight(num * kappa, den, kappa, k, pieces)
        kappa *= 0.999
    raise ProblemError("no discrete weight below the continuous one could be certified on "
                       "[0, Nyquist]")


# --- step 2-3: the two-block problem in s = (z - 1)/(z + 1) -----------------------------------

def _to_s(p_z):
    """``p((1+s)/(1-s)) (1-s)^n`` for p descending in z: descending in s."""
    n = p_z.size - 1
    out = np.zeros(n + 1)
    for i, pi in enumerate(p_z[::-1]):  # pi multiplies z^i
        term = pi * np.polymul(_pow([1.0, 1.0], i), _pow([-1.0, 1.0], n - i))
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
    sys = ct.ss(ct.tf(P, Q))
    A, B, C = (np.asarray(x, float) for x in (sys.A, sys.B, sys.C))
    if A.size == 0:
        return 0.0
    S, U, sdim = sla.schur(A, output="real", sort="rhp")
    if sdim == 0:
        return 0.0
    Bt, Ct = U.T @ B, C @ U
    A11, A12, A22 = S[:sdim, :sdim], S[:sdim, sdim:], S[sdim:, sdim:]
    # decouple: [[I, X], [0, I]] with A11 X - X A22 = -A12
    X = sla.solve_sylvester(A11, -A22, -A12) if A22.size else np.zeros((sdim, 0))
    B1 = Bt[:sdim] - X @ Bt[sdim:]  # x = [[I, X], [0, I]] x'
    C1 = Ct[:, :sdim]
    # the mirror G-(-s) = -C1 (s I + A11)^-1 B1 is stable; its Hankel norm is G-'s
    Wc = sla.solve_continuous_lyapunov(-A11, -B1 @ B1.T)
    Wo = sla.solve_continuous_lyapunov(-A11.T, -C1.T @ C1)
    ev = np.linalg.eigvals(Wc @ Wo)
    return float(math.sqrt(max(float(np.max(ev.real)), 0.0)))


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
                "notes": list(self.notes), "certified": True, "kind": "nehari-z"}

    def __str__(self) -> str:
        return "\n".join([
            f"eq. (35) infimum over admissible Q_d at dt = {self.dt:g} s ({self.method}):",
            f"  [{self.lo:.10g}, {self.hi:.10g}]  (relative width {self.width:.2e}, "
            f"{self.steps} steps, {self.time_s:.2f} s)",
            f"  Q_d = z^-{self.delay_samples} B_u X; constraints: "
            + (", ".join(self.constraints) or "none beyond the delay"),
            f"  weights below the continuous ones on [0, Nyquist]: kappa W_PD "
            f"{self.kappa['W_PD']:.9g}, W_MD {self.kappa['W_MD']:.9g}"]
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
    key = (tuple(map(tuple, _coeffs(problem.W_PD))), tuple(map(tuple, _coeffs(problem.W_MD))),
           float(T), int(model.delay_samples), tuple(complex(z) for z in model.zeros),
           float(rtol), int(max_steps))
    return _cached(key, problem.W_PD, problem.W_MD, model)


_CACHE: dict = {}


def _cached(key, W_PD, W_MD, model):  # noqa: N803 - the paper's symbols
    if key not in _CACHE:
        if len(_CACHE) > 32:
            _CACHE.clear()
        _CACHE[key] = _bound(W_PD, W_MD, model, key[-2], key[-1])
    return _CACHE[key]


def _bound(W_PD, W_MD, model, rtol, max_steps) -> DiscreteBound:  # noqa: N803
    t0 = time.perf_counter()
    T = model.dt
    V1, V2 = discrete_weight(W_PD, T), discrete_weight(W_MD, T)
    r = model.delay_samples + 1
    a, b = _to_s(V1.num), _to_s(V1.den)
    c, d = _to_s(V2.num), _to_s(V2.den)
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
    lo, hi, steps, floor = two_block_infimum(
        (a, b), (c, d), rhp, rtol=rtol, max_steps=max_steps,
        floors=[abs(np.polyval(V1.num, zi) / np.polyval(V1.den, zi)) for zi in on_circle])
    return DiscreteBound(lo, hi, T, "weights below W certified in Arb; Hankel test in double "
                         f"precision (infeasible only above 1 + {DECIDE_MARGIN:g})",
                         {"W_PD": V1.kappa, "W_MD": V2.kappa}, floor, r, tuple(cons), steps,
                         time.perf_counter() - t0, tuple(notes))


def two_block_infimum(v1, v2, rhp, *, rtol: float = 1e-7, max_steps: int = 100, floors=()):
    """``(lo, hi, steps, floor)``: the infimum of ``||[V1 (1 - Q); V2 Q]||`` over ``Q = B_in Y``.

    In s, on the imaginary axis, over every stable Y (steps 2-3 of the module): ``v1 = (a,
    b)`` and ``v2 = (c, d)`` proper rational weights (descending coefficients), ``rhp`` the
    zeros of the inner factor ``B_in`` (with multiplicity), ``floors`` costs no Q moves. With
    ``rhp`` empty and the continuous weights this is the continuous infimum of
    :func:`qdesign.routes.nehari.lower_bound` (a test holds them together).
    """
    (a, b), (c, d) = v1, v2
    m = _hurwitz(np.polyadd(np.polymul(np.polymul(a, _mirror(a)), np.polymul(d, _mirror(d))),
                            np.polymul(np.polymul(c, _mirror(c)), np.polymul(b, _mirror(b)))))
    if m is None:
        raise ProblemError("no bound in z: V_PD and V_MD vanish together on the unit circle")
    aac = np.polymul(np.polymul(a, _mirror(a)), np.polymul(c, _mirror(c)))
    mm = np.polymul(m, _mirror(m))
    bin_num = np.real(np.poly(-np.conj(np.array(rhp, complex))))  # prod (s + conj a_i)
    bin_den = np.real(np.poly(np.array(rhp, complex)))  # prod (s - a_i)
    P0 = np.polymul(np.polymul(np.polymul(a, _mirror(a)), _mirror(d)), np.polymul(m, bin_num))
    # the floors: the pointwise bound sup sqrt(Phi) on the axis (on a grid: at most the
    # supremum, so still a lower bound), and the costs no Q moves
    th = np.linspace(0.0, math.pi, 20001)
    sj = 1j * np.tan(th[:-1] / 2)
    phi = np.abs(np.polyval(aac, sj) / np.polyval(mm, sj))
    floor = max([float(math.sqrt(max(float(np.max(phi)), 0.0))), *map(float, floors)])

    def feasible(g):
        f = _hurwitz(np.polysub(g * g * mm, aac))
        if f is None:
            return False
        Q = np.polymul(np.polymul(b, _mirror(m)), np.polymul(f, bin_den))
        return _antistable_hankel(P0, Q) <= 1.0 + DECIDE_MARGIN

    def infeasible(g):
        f = _hurwitz(np.polysub(g * g * mm, aac))
        if f is None:
            return True
        Q = np.polymul(np.polymul(b, _mirror(m)), np.polymul(f, bin_den))
        return _antistable_hankel(P0, Q) > 1.0 + DECIDE_MARGIN

    lo = floor * (1 + 1e-12)
    hi, step = None, max(lo * 1e-3, 1e-12)
    for _ in range(80):
        if feasible(lo + step):
            hi = lo + step
            break
        step *= 2
    if hi is None:
        raise SolverError("no bound in z: no reachable level above the pointwise bound")
    steps = 0
    while hi - lo > rtol * lo and steps < max_steps:
        mid = 0.5 * (lo + hi)
        steps += 1
        if infeasible(mid):
            lo = mid
        else:
            hi = mid
    return lo, hi, steps, floor
