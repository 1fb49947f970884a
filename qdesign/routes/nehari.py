"""How far from the best possible: the exact infimum of eq. (35), certified, and its Q.

**The two-block problem.** With ``M`` the outer spectral factor of ``W_PD~ W_PD + W_MD~ W_MD``
(improper when W_MD is), completing the square gives on the imaginary axis::

    |W_PD (1-Q)|^2 + |W_MD Q|^2 = |M Q - R|^2 + Phi,   R = W_PD~ W_PD / M~,
    Phi = |W_PD W_MD / M|^2.

So a Q reaches cost ``<= gamma`` iff ``|M Q - R| <= F_gamma`` pointwise, ``F_gamma`` the outer
factor of ``gamma^2 - Phi`` (which needs ``gamma`` above the pointwise bound
``sup sqrt(Phi)``), i.e. iff ``||X - G_gamma|| <= 1`` with ``X = F_gamma^-1 M Q`` and
``G_gamma = F_gamma^-1 R``. As Q ranges over the stable Q of relative degree at least the
excess ``e`` of W_MD, X ranges over all of H-infinity (``M^-1 F_gamma`` is outer of relative
degree ``e``), so by **Nehari's theorem** the test is ``||Gamma_{G-}|| <= 1``: the Hankel norm
of the antistable part ``G-`` of ``G_gamma``, whose poles are the mirrored roots of M's
numerator. For its partial-fraction realisation the **Gramians** are Cauchy matrices,
``P_ij = -1/(r_i + conj r_j)``, ``Q_ij = -conj(c_i) c_j / (conj r_i + r_j)``, and the Hankel
norm is ``sqrt(lambda_max(P Q))``. The infimum is the smallest such ``gamma`` (bisection).

**Which Q class.** A finite cost needs ``Q W_MD`` proper, so Q of relative degree ``>= e``
(strictly proper when W_MD is improper). An admissible Q must also have the relative degree
``r`` of ``P_n`` (and at least 1). Requiring more than ``e`` costs nothing when
``G_gamma(inf) = 0`` (W_MD improper, or W_PD strictly proper): rolling the optimal X off far
above the band adds an error that vanishes with the roll-off frequency. When
``G_gamma(inf) != 0`` (W_MD proper and W_PD biproper), ``X(inf) = 0`` is forced and the error
at infinity is ``|G_gamma(inf)|``, which is ``<= 1`` iff ``gamma >= |W_PD(inf)|``: the
infimum over admissible Q is ``max(gamma_Nehari, |W_PD(inf)|)``. When the Hankel test holds
all the way down to the pointwise bound, the infimum is the pointwise bound itself.

**Certified.** Every bisection step is decided in ball arithmetic (python-flint's Arb) on the
problem's exact rational coefficients: certified root enclosures of the two spectral
factors, Cauchy-matrix Gramians in complex balls, certified eigenvalue enclosures of ``P Q``.
A step counts only when ``lambda_max`` is enclosed strictly below or above 1; precision is
raised twice before a step is left undecided. The result is a bracket ``[lo, hi]``: no
admissible Q has a cost below ``lo``, and costs below ``hi`` are reachable.

**The Nehari route.** At ``gamma`` just above the infimum, the optimal Hankel-norm
approximation of Glover (zeroth order: an antistable approximant of the mirrored ``G-``, all-
pass error ``sigma_1``) gives ``X`` with ``||G_gamma - X|| = sigma_1 <= 1``, hence
``Q = M^-1 F_gamma X``, rolled off to the relative degree the plant needs and certified like
every design.

References: B. A. Francis, *A Course in H-infinity Control Theory* (1987), ch. 6-8 (model
matching, two-block problems, spectral factorisation); Z. Nehari, *On bounded bilinear
forms*, Ann. Math. 65 (1957); K. Glover, *All optimal Hankel-norm approximations of linear
multivariable systems*, Int. J. Control 39 (1984), Thm. 6.3; K. Zhou, J. Doyle, K. Glover,
*Robust and Optimal Control* (1996), ch. 7-8 (Gramians, Hankel norm, Nehari).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from ..certified.result import Design
from ..certified.status import INFEASIBLE, SOLVER_ERROR, UNSTABLE, status_from_certificates
from ..certified.verify import asymptotic_bounds, certify, grid_costs
from ..core.errors import DependencyError, ProblemError, QDesignError, SolverError
from ..core.grid import band_rad_s, log_grid
from ..core.hankel import glover_zero
from ..core.heavy import ct, flint, load, optimize
from ..core.lti import balance, freqresp, is_stable, relative_degree, zpk_to_ss
from ..core.options import check_count, check_positive
from ..core.reduce import cancel_pairs
from ..core.threads import blas_threads
from ..loop.loopcheck import checks_loop
from ..problem import as_problem
from ..problem.costs import costs_for
from .bound_z import discrete_lower_bound, relative_width

__all__ = ["lower_bound", "LowerBound", "design_nehari", "bound_applies", "reference_bound",
           "optimum_poles"]

_PRECISIONS = (128, 256, 512)


def _flint():
    try:
        load(flint)
    except Exception as exc:  # noqa: BLE001 - ImportError or a broken binary
        raise DependencyError(f"python-flint is required for the certified bound but failed "
                              f"to import ({exc}); install it with 'pip install python-flint'"
                              ) from None
    return flint


# --- exact polynomials ----------------------------------------------------------------------

def _coeffs(W):
    num = np.atleast_1d(np.squeeze(W.num[0][0])).astype(float)
    den = np.atleast_1d(np.squeeze(W.den[0][0])).astype(float)
    return tuple(num[np.flatnonzero(num)[0]:]), tuple(den[np.flatnonzero(den)[0]:])


def _qpoly(flint, c):
    """Descending float coefficients as an exact rational polynomial (ascending in flint)."""
    return flint.fmpq_poly([flint.fmpq(*float(x).as_integer_ratio()) for x in reversed(c)])


def _mirror(flint, p):
    """``p(-s)``."""
    return flint.fmpq_poly([c * (-1) ** i for i, c in enumerate(p.coeffs())])


@dataclass(frozen=True)
class _Exact:
    """The exact polynomials of the problem: ``W_PD = a/b``, ``W_MD = c/d``."""

    a: object
    b: object
    c: object
    d: object
    NM: object  # a a~ d d~ + c c~ b b~ = m m~
    AC: object  # a a~ c c~


def _exact(flint, wpd, wmd):
    a, b = (_qpoly(flint, x) for x in wpd)
    c, d = (_qpoly(flint, x) for x in wmd)
    am, bm, cm, dm = (_mirror(flint, p) for p in (a, b, c, d))
    return _Exact(a, b, c, d, a * am * d * dm + c * cm * b * bm, a * am * c * cm)


class _Undecided(Exception):
    """Ball arithmetic could not decide at this precision."""


def _spectral(flint, N):
    """``(lhp_roots, kappa)`` with ``N = m m~``, ``m = kappa prod(s - r)``; certified."""
    if N.degree() <= 0:
        return [], flint.arb(N.coeffs()[0] if N.degree() == 0 else 0).sqrt()
    lhp = []
    for r, mult in N.complex_roots():
        if mult != 1:
            raise ProblemError("no certified bound: the spectral factor has a repeated root")
        if r.real < 0:
            lhp.append(r)
        elif not r.real > 0:
            raise _Undecided("a root touches the imaginary axis")
    n = N.degree() // 2
    k2 = N.coeffs()[-1] * (-1) ** n
    if not k2 > 0:
        raise _Undecided("the spectral density is not positive at infinity")
    return lhp, flint.arb(k2).sqrt()


def _peval(flint, p, x):
    y = flint.acb(0)
    for c in reversed(p.coeffs()):
        y = y * x + flint.acb(c)
    return y


def _prod(flint, roots, kappa, x):
    y = flint.acb(kappa)
    for r in roots:
        y *= x - r
    return y


def _dprod(flint, roots, kappa, x):
    total = flint.acb(0)
    for i in range(len(roots)):
        t = flint.acb(kappa)
        for j, r in enumerate(roots):
            if j != i:
                t *= x - r
        total += t
    return total


def _hankel_sq(flint, ex, m_roots, m_kappa, gamma):
    """Enclosures of the squared Hankel singular values of the antistable part of G_gamma."""
    e = ex.NM * (gamma * gamma) - ex.AC
    f_roots, f_kappa = _spectral(flint, e)
    n = len(m_roots)
    if n == 0:
        return []
    c = []
    for r in m_roots:  # residue of G = m a a~ d~ / (f b m~) at nu = -r, with (m~)'(nu) = -m'(r)
        nu = -r
        num = _prod(flint, m_roots, m_kappa, nu) * _peval(flint, ex.a, nu) * \
            _peval(flint, ex.a, -nu) * _peval(flint, ex.d, -nu)
        den = _prod(flint, f_roots, f_kappa, nu) * _peval(flint, ex.b, nu) * \
            (-_dprod(flint, m_roots, m_kappa, r))
        c.append(-(num / den))  # the mirrored part G-(-s) = sum -rho / (s - r)
    P = flint.acb_mat(n, n)
    Qg = flint.acb_mat(n, n)
    for i in range(n):
        for j in range(n):
            P[i, j] = -1 / (m_roots[i] + m_roots[j].conjugate())
            Qg[i, j] = -(c[i].conjugate() * c[j]) / (m_roots[i].conjugate() + m_roots[j])
    try:
        return (P * Qg).eig()
    except (ValueError, ArithmeticError) as exc:
        raise _Undecided(f"eigenvalue enclosure failed ({exc})") from None


def _decide(flint, ex, gamma, phi_peak, w_inf_sq):
    """``True``: cost below gamma reachable; ``False``: not; raises _Undecided otherwise."""
    g2 = gamma * gamma
    if g2 <= phi_peak:  # gamma at or below the certified pointwise value: infeasible
        return False
    if g2 < w_inf_sq:  # below |W_PD(inf)|, which X(inf) = 0 forces (see the module)
        return False
    m_roots, m_kappa = _spectral(flint, ex.NM)
    ev = _hankel_sq(flint, ex, m_roots, m_kappa, gamma)
    if not ev:
        return True
    hi = max(abs(x).upper() for x in ev)
    if hi < 1:
        return True
    if any(x.real.lower() > 1 for x in ev):
        return False
    raise _Undecided("the Hankel norm is enclosed around 1")


def _phi(ex, flint, w):
    """``Phi(j w) = |a c|^2 / (m m~)`` at a rational frequency, as an arb ball."""
    x = flint.acb(0, w)
    num = _peval(flint, ex.AC, x)
    den = _peval(flint, ex.NM, x)
    return (num / den).real


def _pointwise_peak(problem):
    """``(omega, value)`` maximising ``Phi`` (float search, golden-section refined)."""
    lo, hi = band_rad_s(problem)
    w = np.concatenate([[0.0], log_grid(lo, hi * 1e3, 20000)])

    def phi(x):
        a = np.abs(freqresp(problem.W_PD, x)) ** 2
        b = np.abs(freqresp(problem.W_MD, x)) ** 2
        return a * b / (a + b)

    v = phi(w)
    i = int(np.argmax(v))
    if 0 < i < w.size - 1:
        lo = np.log(w[i - 1]) if w[i - 1] > 0 else np.log(w[i]) - 1
        res = optimize.minimize_scalar(lambda t: -phi(np.array([np.exp(t)]))[0],
                                       bounds=(lo, np.log(w[i + 1])), method="bounded",
                                       options={"xatol": 1e-12})
        if -res.fun > v[i]:
            return float(np.exp(res.x)), float(-res.fun)
    return float(w[i]), float(v[i])


@dataclass(frozen=True)
class LowerBound:
    """The certified bracket of the eq. (35) infimum over admissible Q.

    Attributes
    ----------
    lo, hi : float
        No admissible Q has a cost below ``lo``; costs below ``hi`` are reachable (both
        rounded outward from the exact decisions).
    certified : bool
        Every step that moved the bracket was decided in ball arithmetic.
    gamma_pointwise : float
        ``sup sqrt(Phi)`` (certified lower value at its peak frequency).
    gamma_infinity : float
        ``|W_PD(inf)|``, the floor that ``Q(inf) = 0`` imposes.
    kind : str
        ``"nehari"`` (the Hankel test decides), ``"pointwise"`` (the infimum is the pointwise
        bound itself) or ``"asymptote"`` (it is ``|W_PD(inf)|``).
    """

    lo: float
    hi: float
    certified: bool
    gamma_pointwise: float
    gamma_infinity: float
    kind: str
    steps: int = 0
    time_s: float = 0.0
    notes: tuple = ()
    info: dict = field(default_factory=dict)

    width = property(lambda self: relative_width(self.lo, self.hi), doc="``hi / lo - 1``.")

    def to_dict(self) -> dict:
        """Plain-dict form (JSON)."""
        return {"lo": self.lo, "hi": self.hi, "certified": self.certified,
                "relative_width": self.width, "gamma_pointwise": self.gamma_pointwise,
                "gamma_infinity": self.gamma_infinity, "kind": self.kind, "steps": self.steps,
                "time_s": self.time_s, "notes": list(self.notes), **self.info}

    def __str__(self) -> str:
        cert = "certified" if self.certified else "NOT certified"
        lines = [f"eq. (35) infimum over admissible Q ({cert}, {self.kind}):",
                 f"  [{self.lo:.12g}, {self.hi:.12g}]  (relative width {self.width:.2e}, "
                 f"{self.steps} decided steps, {self.time_s:.2f} s)",
                 f"  pointwise bound sup |W_PD W_MD / M| = {self.gamma_pointwise:.12g}; "
                 f"|W_PD(inf)| = {self.gamma_infinity:.12g}"]
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


def _round_down(x) -> float:
    v = float(x)
    return float(np.nextafter(v, -np.inf)) if v > 0 else v


def _round_up(x) -> float:
    return float(np.nextafter(float(x), np.inf))


def lower_bound(problem, *, rtol: float = 1e-10, max_steps: int = 200) -> LowerBound:
    """The certified bracket ``[lo, hi]`` of the eq. (35) infimum (see the module docstring).

    Parameters
    ----------
    problem : Problem
        Only ``W_PD``, ``W_MD`` and the relative degree of ``P_n`` enter.
    rtol : float
        Relative width of the bracket to reach.
    max_steps : int
        Bisection steps at most.

    Returns
    -------
    LowerBound

    Raises
    ------
    DependencyError
        Without python-flint.
    ProblemError
        When no bound can be certified (W_PD and W_MD vanish together on the axis, a
        repeated spectral-factor root).

    Examples
    --------
    >>> from qdesign import load_problem
    >>> b = lower_bound(load_problem("paper"))
    >>> b.certified, round(b.lo, 6), b.width < 1e-9
    (True, 5.051089, True)
    """
    problem = as_problem(problem)

    rtol = check_positive(rtol, "rtol", upper=0.1)
    max_steps = check_count(max_steps, "max_steps", upper=10_000)
    wpd, wmd = _coeffs(problem.W_PD), _coeffs(problem.W_MD)
    omega_pk, _ = _pointwise_peak(problem)
    return _lower_bound_cached(wpd, wmd, float(omega_pk), float(rtol), int(max_steps))


@lru_cache(maxsize=64)
def _lower_bound_cached(wpd, wmd, omega_pk, rtol, max_steps) -> LowerBound:
    flint = _flint()
    t0 = time.perf_counter()
    ex = _exact(flint, wpd, wmd)
    notes = []
    flint.ctx.prec = _PRECISIONS[0]
    # the floors: the pointwise value at its (rational) peak frequency, and |W_PD(inf)|
    w_pk = flint.fmpq(*omega_pk.as_integer_ratio())
    phi_pk = _phi(ex, flint, w_pk)
    a, b = ex.a.coeffs(), ex.b.coeffs()
    w_inf = a[-1] / b[-1] if ex.a.degree() == ex.b.degree() else flint.fmpq(0)
    w_inf_sq = w_inf * w_inf
    gp = phi_pk.lower().sqrt() if phi_pk.lower() > 0 else flint.arb(0)
    lo = max(flint.arb(gp).lower(), flint.arb(abs(w_inf)).lower())
    lo_q = _to_fmpq(flint, lo)
    # an upper end: the floor itself when it tests reachable (the infimum is |W_PD(inf)|,
    # approached as Q's bandwidth grows), else double the distance above it until reachable
    hi_q, step = None, max(lo_q * flint.fmpq(1, 1000), flint.fmpq(1, 10**12))
    if _decide_at(flint, ex, lo_q, phi_pk, w_inf_sq) is True:
        hi_q = lo_q
    for _ in range(0 if hi_q is not None else 80):
        cand = lo_q + step
        if _decide_at(flint, ex, cand, phi_pk, w_inf_sq) is True:
            hi_q = cand
            break
        step *= 2
    if hi_q is None:
        raise SolverError("no reachable gamma found above the pointwise bound")
    steps, undecided = 0, False
    while (hi_q - lo_q) > lo_q * flint.fmpq(*rtol.as_integer_ratio()) and steps < max_steps:
        mid = (lo_q + hi_q) / 2
        verdict = _decide_at(flint, ex, mid, phi_pk, w_inf_sq)
        if verdict is None:
            undecided = True
            break
        steps += 1
        if verdict:
            hi_q = mid
        else:
            lo_q = mid
    g_pw, g_inf = float(gp.mid()), float(abs(w_inf))
    lo_f, hi_f = _round_down(lo_q), _round_up(hi_q)
    kind = "nehari"
    if hi_f <= g_pw * (1 + 10 * rtol) + 1e-300:
        kind = "pointwise"
        notes.append("the Hankel test holds down to the pointwise bound: the infimum is "
                     "sup |W_PD W_MD / M| itself (approached, not attained)")
    elif g_inf > 0 and hi_f <= g_inf * (1 + 10 * rtol):
        kind = "asymptote"
        notes.append("the infimum is |W_PD(inf)|: Q(inf) = 0 forces the cost up to it, and it "
                     "is approached only as Q's bandwidth grows without end")
    if undecided:
        notes.append("the last bisection step could not be decided in ball arithmetic at "
                     f"{_PRECISIONS[-1]} bits; the bracket stops there")
    return LowerBound(lo_f, hi_f, True, g_pw, g_inf, kind, steps, time.perf_counter() - t0,
                      tuple(notes), {"omega_pointwise_rad_s": omega_pk,
                                     "precision_bits": list(_PRECISIONS)})


def _to_fmpq(flint, x):
    """An arb's lower endpoint as an exact rational."""
    mid = float(x.mid()) if hasattr(x, "mid") else float(x)
    q = flint.fmpq(*mid.as_integer_ratio())
    while flint.arb(q) > x:  # make sure it is not above x
        mid = float(np.nextafter(mid, -np.inf))
        q = flint.fmpq(*mid.as_integer_ratio())
    return q


def _decide_at(flint, ex, gamma_q, phi_pk, w_inf_sq):
    """The verdict at a rational gamma, raising the precision twice; None if undecided."""
    for prec in _PRECISIONS:
        flint.ctx.prec = prec
        try:
            return _decide(flint, ex, gamma_q, phi_pk, w_inf_sq)
        except _Undecided:
            continue
        finally:
            flint.ctx.prec = _PRECISIONS[0]
    return None


DISCRETE_NO_BOUND = ("no bound: a design in z is judged on [0, Nyquist] only, where the "
                     "continuous infimum of eq. (35) does not bound it (its own bound in z: "
                     "qdesign.routes.bound_z)")


def bound_applies(problem, objective, hard, dt=None) -> str | None:
    """None when an eq. (35) bound is the right reference for a design, else why not.

    A continuous design is judged by :func:`lower_bound`, a design in z (``dt``) by
    :func:`qdesign.routes.bound_z.discrete_lower_bound`; both only for eq. (35) alone.
    """
    if list(objective) != ["eq35"]:
        return f"no bound: the objective is {', '.join(objective)}, not eq. (35)"
    if any(c.condition for c in costs_for(problem).values()):
        return "no bound: the problem's conditions (W_T, [[plants]], measurements) change it"
    if hard:
        return f"no bound: the constraints {', '.join(hard)} change the infimum"
    if dt and problem.specs is not None:
        return "no bound: the [specs] imposed on a design in z change the infimum"
    return None


def reference_bound(problem, objective, hard, dt=None) -> tuple:
    """``(value, info)``: the certified lower bound a design is judged by, or None and why.

    ``info["bound"]`` is the bound's record, or the reason none applies; the design's
    ``gamma_lower_bound`` is ``value`` and its ``gap`` follows from it.
    """
    why = bound_applies(problem, objective, hard, dt)
    if why:
        return None, {"bound": why}
    try:
        lb = discrete_lower_bound(problem, dt) if dt else lower_bound(problem)
    except QDesignError as exc:
        return None, {"bound": f"no bound: {' '.join(str(exc).split())}"}
    return lb.lo, {"bound": lb.to_dict()}


# --- the Nehari route -------------------------------------------------------------------------

def _np_poly(c):
    return np.asarray(c, float)


def _mirror_np(p):
    n = p.size - 1
    return p * np.array([(-1.0) ** (n - i) for i in range(p.size)])


def _spectral_np(N):
    """Numerical spectral factor of an even polynomial: ``m`` with ``m m~ = N``."""
    r = np.roots(N)
    lhp = r[r.real < 0]
    n = lhp.size
    k = math.sqrt(N[0] * (-1) ** n) if N.size > 1 else math.sqrt(N[0])
    return k * np.real(np.poly(lhp)) if n else np.array([k])


def _nehari_q(problem, gamma):
    """``Q = M^-1 F_gamma X`` with X the Glover-Nehari solution at ``gamma`` (floats)."""
    (an, ad), (cn, cd) = _coeffs(problem.W_PD), _coeffs(problem.W_MD)
    a, b, c, d = (_np_poly(x) for x in (an, ad, cn, cd))
    am, cm, dm, bm = (_mirror_np(p) for p in (a, c, d, b))
    NM = np.polyadd(np.polymul(np.polymul(a, am), np.polymul(d, dm)),
                    np.polymul(np.polymul(c, cm), np.polymul(b, bm)))
    m = _spectral_np(NM)
    e = np.polysub(gamma**2 * NM, np.polymul(np.polymul(a, am), np.polymul(c, cm)))
    f = _spectral_np(e)
    mm = _mirror_np(m)
    num_G = np.polymul(np.polymul(m, np.polymul(a, am)), dm)
    den_stable = np.polymul(f, b)
    nu = np.roots(mm)  # the antistable poles
    dmm = np.polyder(mm)
    rho = np.polyval(num_G, nu) / (np.polyval(den_stable, nu) * np.polyval(dmm, nu))
    # G- = sum rho / (s - nu); mirrored H(s) = G-(-s) = sum -rho / (s + nu), stable
    Hh, sigma = glover_zero(_mirrored(rho, nu))
    Xm = ct.ss(-Hh.A, -Hh.B, Hh.C, Hh.D)  # X-(s) = Hhat(-s): stable
    # G+ (and the constant part) = G - G-: N+ = (num_G - N- f b) / m~ exactly
    Nminus = np.zeros(1, complex)
    for k in range(nu.size):  # G- = N- / prod(s - nu) = mm[0] N- / m~
        Nminus = np.polyadd(Nminus, rho[k] * np.poly(np.delete(nu, k)))
    Nminus = np.real(Nminus) * mm[0]
    rest = np.polysub(num_G, np.polymul(Nminus, den_stable))
    Nplus, rem = np.polydiv(rest, mm)
    # Q = M^-1 F X = (b d f / m^2) (N+ / (f b) + Nx / Dx) = d (N+ Dx + b f Nx) / (m^2 Dx).
    # W_MD's poles (the roots of d) are zeros of Q, kept exactly: rooted from the expanded
    # numerator they moved off a lightly damped pair by enough for |W_MD Q| to peak there
    # (eq. (35) = 6.71 against the infimum 0.5967 on docs/bench/bench.toml, tests/test_nehari.py)
    Xtf = ct.tf(Xm)
    Nx = np.atleast_1d(np.squeeze(Xtf.num[0][0])).astype(float)
    Dx = np.atleast_1d(np.squeeze(Xtf.den[0][0])).astype(float)
    inner = np.polyadd(np.polymul(Nplus, Dx), np.polymul(b, np.polymul(f, Nx)))
    inner = inner[np.flatnonzero(np.abs(inner) > 1e-14 * np.abs(inner).max())[0]:]
    den = np.polymul(np.polymul(m, m), Dx)
    zeros = np.concatenate([np.roots(d), np.roots(inner)])
    Q = zpk_to_ss(zeros, np.roots(den), float(d[0] * inner[0] / den[0]))
    rel = float(np.max(np.abs(rem), initial=0.0) / max(np.max(np.abs(rest)), 1e-300))
    return Q, sigma, rel


def optimum_poles(problem, gamma_margin: float = 1e-6) -> np.ndarray:
    """The poles of the Nehari optimum before its roll-off (continuous, rad/s).

    ``Q = M^-1 F_gamma X`` at ``gamma = hi (1 + gamma_margin)`` of the certified bracket
    (:func:`_nehari_q`): the roots of ``m`` (twice) and the poles of X. A basis on them
    (:func:`qdesign.routes.socp.make_basis`, basis ``nehari`` without a sample time) fits the
    residues, and the roll-off the relative degree needs, on the grid.

    Raises
    ------
    SolverError
        When the Nehari solution cannot be formed in floating point, or is unstable.
    """
    lb = lower_bound(problem)
    try:
        Q0, _, _ = _nehari_q(problem, lb.hi * (1 + gamma_margin))
    except (np.linalg.LinAlgError, ValueError, ZeroDivisionError) as exc:
        raise SolverError(f"the Nehari solution could not be formed ({exc})") from None
    p = np.asarray(ct.poles(Q0), complex)
    if not (p.size and np.all(np.isfinite(p)) and np.all(p.real < 0)):
        raise SolverError("the Nehari solution has no stable poles to offer")
    return p


def _minimal(problem, Q, rtol=1e-6):
    """Q with the pole-zero pairs that cancel removed.

    The parallel form duplicates m's roots (to 1e-7 or so: they come from separate root
    finders); each removal is kept only if the eq. (35) cost on a dense grid moves by less
    than ``rtol``, the margin above the bound the Q is built at (``gamma_margin``, 1e-6).
    These pairs used to vanish inside python-control's tf -> ss of each section (slycot td04ad
    cancels to its own tolerance); sections are now realised as given (qdesign.core.lti.
    section_ss), so the rule that removes them is this one, stated.
    """
    lo, hi = band_rad_s(problem)
    omega = log_grid(lo, hi * 1e3, 4000)

    def cost(q):
        return float(np.max(grid_costs(problem, q, omega, keys=("eq35",))["eq35"]))

    ref = cost(Q)
    Qm, removed = cancel_pairs(Q, lambda q: is_stable(q) and abs(cost(q) - ref) <= rtol * ref)
    return Qm, removed


def _mirrored(rho, nu):
    """``H(s) = sum_k -rho_k / (s + nu_k)`` as a real state-space system.

    Conjugate pairs become second-order blocks: python-control keeps only real matrices.
    """
    H = None
    used = np.zeros(nu.size, bool)
    for k in range(nu.size):
        if used[k]:
            continue
        used[k] = True
        c, mu = -rho[k], -nu[k]
        if abs(mu.imag) <= 1e-12 * max(1.0, abs(mu)):
            part = ct.ss(ct.tf([c.real], [1.0, -mu.real]))
        else:
            j = min((i for i in range(nu.size) if not used[i]),
                    key=lambda i: abs(nu[i] - np.conj(nu[k])))
            used[j] = True
            num = [2 * c.real, -2 * (c * np.conj(mu)).real]
            part = ct.ss(ct.tf(num, [1.0, -2 * mu.real, abs(mu) ** 2]))
        H = part if H is None else ct.parallel(H, part)
    return H


# a Nehari design more than this above the certified infimum is not called optimal
NEHARI_GAP_RTOL = 0.05


@checks_loop
def design_nehari(problem, *, gamma_margin: float = 1e-6, rolloff_factors=None) -> object:
    """The exact eq. (35) optimum (Nehari), rolled off to the plant's relative degree.

    Parameters
    ----------
    problem : Problem
    gamma_margin : float
        The Q is built at ``gamma = hi (1 + gamma_margin)`` of the certified bracket.
    rolloff_factors : sequence of float, optional
        Roll-off pole candidates as multiples of the Q's fastest pole (default: 1e2 to 1e6);
        the one with the smallest certified cost is returned.

    Returns
    -------
    Design
        ``method = "nehari"``; ``info`` holds the bracket, ``sigma_1``, the roll-off pole and
        the bandwidth.

    Examples
    --------
    >>> from qdesign import load_problem
    >>> d = design_nehari(load_problem("paper"))
    >>> d.status, d.gap < 1e-4
    ('optimal', True)
    """
    gamma_margin = check_positive(gamma_margin, "gamma_margin", upper=0.1)
    with blas_threads():
        return _design_nehari(problem, gamma_margin, rolloff_factors)


def _rolled_off(Q, k: int, a1: float, spread: float):
    """``Q`` times first-order lags at ``a1``, ``a1 spread``, ``a1 spread^2``, ...

    The first lag takes X from its value at infinity to zero along a circle that stays inside
    the region the cost allows; each later one acts on an X that already decays like
    ``a1 / s``, so its excess over the bound scales as ``1 / spread``.
    """
    for i in range(k):
        p = a1 * spread**i
        Q = ct.series(Q, ct.ss(ct.tf([p], [1.0, p])))
    return balance(Q)


def _rolloff_candidates(problem, Q0, k, factors):
    """Roll-off candidates, cheapest first: ``(a1, spread, Q)`` ranked by a dense-grid cost."""
    fast = float(np.max(np.abs(np.linalg.eigvals(Q0.A)))) if Q0.nstates else 1.0
    firsts = factors or (1e2, 1e3, 1e4, 1e5, 1e6)
    spreads = (1.0,) if k == 1 else (1.0, 1e2, 1e3, 1e4, 1e5)
    lo, hi = band_rad_s(problem)
    out = []
    for f1 in firsts:
        for sp in spreads:
            Q = _rolled_off(Q0, k, fast * f1, sp)
            top = fast * f1 * sp ** (k - 1) * 1e3
            w = log_grid(lo, max(hi, top), 6000)
            g = float(np.max(grid_costs(problem, Q, w, keys=("eq35",))["eq35"]))
            out.append((g, fast * f1, sp, Q))
    return sorted(out, key=lambda t: t[0])


def _design_nehari(problem, gamma_margin, rolloff_factors):

    t0 = time.perf_counter()
    lb = lower_bound(problem)
    asym = asymptotic_bounds(problem)
    info = {"bound": lb.to_dict(), "gamma_asymptote": asym["value"], "notes": list(lb.notes)}

    def failed(status, error):
        info["error"] = error
        return Design(problem.name, "nehari", status, None, None, None, lb.lo,
                      solve_time_s=time.perf_counter() - t0, info=info,
                      problem_data=problem.data)

    gamma = lb.hi * (1 + gamma_margin)
    try:
        Q0, sigma, remainder = _nehari_q(problem, gamma)
    except (np.linalg.LinAlgError, ValueError, ZeroDivisionError) as exc:
        return failed(SOLVER_ERROR, f"the Nehari solution could not be formed ({exc})")
    info.update({"gamma": gamma, "sigma_1": sigma, "division_remainder_rel": remainder})
    if not is_stable(Q0):
        return failed(UNSTABLE, "the Nehari Q is unstable (numerical breakdown)")
    order0 = Q0.nstates
    Q0, removed = _minimal(problem, Q0)
    info["simplification"] = f"order {order0} -> {Q0.nstates}: {removed} cancelling pole(s)"
    k = max(problem.q_relative_degree - relative_degree(Q0), 0)
    info["rolloff_order"] = k
    candidates = [(0.0, None, None, Q0)] if k == 0 else \
        _rolloff_candidates(problem, Q0, k, rolloff_factors)
    best = None
    for _, a1, spread, Q in candidates[:6]:  # certify the best few of the grid ranking
        c = certify(problem, Q, ["eq35"])["eq35"]
        info.setdefault("rolloff_tried", []).append(
            {"first_pole_rad_s": a1, "spread": spread, "eq35": c.norm,
             "certified": c.certified})
        if c.stable and c.certified and (best is None or c.norm < best[3]):
            best = (a1, spread, Q, c.norm)
        if best is not None and best[3] <= lb.lo * (1 + 1e-6):
            break
    if best is None:
        return failed(INFEASIBLE, "no certified Nehari Q after the roll-off")
    a1, spread, Q, _ = best
    certs = certify(problem, Q)
    info["rolloff_first_pole_rad_s"] = a1
    info["rolloff_spread"] = spread
    info["bandwidth_rad_s"] = float(np.max(np.abs(ct.poles(Q))))
    info["certificates"] = {kk: c.to_dict() for kk, c in certs.items()}

    # the route is exact by construction; a certified eq. (35) far above the infimum means
    # the roll-off the relative degree needs (or the recovery) broke the construction
    eq35 = certs["eq35"].norm
    converged = eq35 <= lb.hi * (1 + NEHARI_GAP_RTOL)
    why = None if converged else (
        f"the Nehari Q (roll-off of order {k}) certifies eq. (35) = {eq35:.6g}, "
        f"{eq35 / lb.hi - 1:.3g} above the certified infimum {lb.hi:.9g}: the construction "
        "broke down on this problem; design --method socp reaches the infimum's neighbourhood")
    status = status_from_certificates(problem, certs, converged, info, route="nehari",
                                      why_not=why)
    return Design(problem.name, "nehari", status, Q, gamma, certs["eq35"].norm, lb.lo,
                  constraints={kk: c.norm for kk, c in certs.items()}, stable=True,
                  relative_degree=relative_degree(Q), solve_time_s=time.perf_counter() - t0,
                  info=info, certified=all(c.certified for c in certs.values()),
                  problem_data=problem.data)
