"""The two-block problem ``inf_Y ||[V1 (1 - B_in Y); V2 B_in Y]||`` in state space.

Steps 2-3 of :mod:`qdesign.routes.bound_z`, on the imaginary axis of ``s = (z - 1)/(z + 1)``,
for stable proper weights ``V1``, ``V2`` (python-control state-space systems) and an inner
factor ``B_in`` (its zeros ``rhp`` in the right half plane), over every stable ``Y``.
Completing the square (Francis, *A Course in H-infinity Control Theory*, 1987, ch. 6-8):

- ``M`` outer with ``M~ M = V1~ V1 + V2~ V2`` (the column's spectral factor: one Riccati
  equation, :func:`spectral_factor`), ``U1 = V1 M^-1`` and ``U2 = V2 M^-1`` (``[U1; U2]``
  inner);
- ``N = V1 U2`` (``|N| = |V1 V2| / sqrt(|V1|^2 + |V2|^2)``: its H-infinity norm is the
  pointwise bound), and at a level ``gamma`` above it ``F`` outer with ``F~ F = gamma^2 -
  N~ N`` (a second Riccati equation, the bounded-real one);
- the level is reachable if and only if the Hankel norm of the antistable part of ``G =
  B_in~ U1~ V1 F^-1`` is at most 1 (Nehari's theorem). ``B_in~ U1~`` is antistable and does
  not depend on the level, ``V1 F^-1`` is stable: the antistable part is one Sylvester
  equation, its observability Gramian is formed once.

The polynomials the same steps take in :mod:`qdesign.routes.nehari` (exact, in Arb, for the
continuous problem) are of degree 80 and more here: the weights' fit of degree 16 puts a root
of order 14 at ``s = -1`` in every one of them, which ``np.roots`` spreads by ``eps^(1/14)``
(a fit of degree 24 gave a bound above certified designs). The Riccati equations' stable
invariant subspaces, the Sylvester and the Lyapunov equations are not sensitive to such a
cluster: only its separation from the imaginary axis counts.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.errors import ProblemError, SolverError
from ..core.heavy import ct, sla

__all__ = ["TwoBlock", "two_block_infimum", "z_to_s", "series", "DECIDE_MARGIN"]

# a level is decided infeasible only with the Hankel norm above 1 + this (rounding of the
# Riccati, Sylvester and Lyapunov solutions in double precision)
DECIDE_MARGIN = 1e-7


def _abcd(sys):
    """``(A, B, C, D)`` as float arrays of a SISO state-space system (or such a tuple)."""
    if isinstance(sys, tuple):
        A, B, C, D = (np.atleast_2d(np.asarray(x, float)) for x in sys)
    else:
        s = ct.ss(sys)
        A, B, C, D = (np.atleast_2d(np.asarray(x, float)) for x in (s.A, s.B, s.C, s.D))
    n = A.shape[0] if A.size else 0
    return (A.reshape(n, n), B.reshape(n, 1), C.reshape(1, n), D.reshape(1, 1))


def series(first, second):
    """``second * first`` (``first`` acts on the input): block triangular, ``first``'s states last.

    ``A = [[A2, B2 C1], [0, A1]]``: the ordering :class:`TwoBlock` splits by.
    """
    A1, B1, C1, D1 = first
    A2, B2, C2, D2 = second
    n1, n2 = A1.shape[0], A2.shape[0]
    A = np.block([[A2, B2 @ C1], [np.zeros((n1, n2)), A1]])
    return A, np.vstack([B2 @ D1, B1]), np.hstack([C2, D2 @ C1]), D2 @ D1


def z_to_s(A, B, C, D):
    """The realisation of ``H(z)`` at ``z = (1 + s)/(1 - s)``: ``H`` in s (no pole at ``z = -1``).

    ``zI - A = (I + A)(sI - Ac)/(1 - s)`` with ``Ac = (I + A)^-1 (A - I)``, and ``(1 - s)(sI -
    Ac)^-1 = -I + 2 (I + A)^-1 (sI - Ac)^-1``: ``H = [Ac, sqrt 2 E B; sqrt 2 C E, D - C E B]``
    with ``E = (I + A)^-1``.
    """
    n = A.shape[0]
    if n == 0:
        return A, B, C, D
    E = np.linalg.solve(np.eye(n) + A, np.eye(n))
    r2 = math.sqrt(2.0)
    return E @ (A - np.eye(n)), r2 * (E @ B), r2 * (C @ E), D - C @ E @ B


def _mirror(A, B, C, D):
    """``G~(s) = G(-s)``: ``[-A^T, C^T; -B^T, D^T]`` (SISO)."""
    return -A.T, C.T, -B.T, D.T


def spectral_factor(A, B, Q, S, R):
    """``K``: ``R^(1/2) (1 + K (sI - A)^-1 B)`` outer, its square the Popov function of (Q, S, R).

    ``Phi = R + S^T (sI - A)^-1 B + B^T (-sI - A^T)^-1 S + B^T (-sI - A^T)^-1 Q (sI - A)^-1 B``
    (scalar ``R > 0``) by the stabilising solution of ``A^T X + X A - (X B + S) R^-1 (B^T X +
    S^T) + Q = 0``: the stable invariant subspace ``[U1; U2]`` of the Hamiltonian of ``Ab = A -
    B R^-1 S^T``, ``Qb = Q - S R^-1 S^T`` by an ordered real Schur form, ``X = U2 U1^-1``.
    scipy's ``solve_continuous_are`` takes the QZ form of the extended pencil instead (size 2n
    + 1 for the cross term): 40 ms a level on dc_motor, 3/4 of the bound's time, where this
    takes a fifth of that. Raises ``numpy.linalg.LinAlgError`` when there is no stabilising
    solution (``Phi`` not positive on the axis).
    """
    n = A.shape[0]
    Ri = 1.0 / float(R[0, 0])
    Ab = A - Ri * (B @ S.T)
    Qb = Q - Ri * (S @ S.T)
    H = np.block([[Ab, -Ri * (B @ B.T)], [-Qb, -Ab.T]])
    if not np.all(np.isfinite(H)):
        raise np.linalg.LinAlgError("the Hamiltonian is not finite")
    _, U, sdim = sla.schur(H, output="real", sort="lhp")
    if sdim != n:
        raise np.linalg.LinAlgError("the Hamiltonian has eigenvalues on the axis")
    U1, U2 = U[:n, :n], U[n:, :n]
    X = np.linalg.solve(U1.T, U2.T).T
    X = 0.5 * (X + X.T)
    if not np.all(np.isfinite(X)):
        raise np.linalg.LinAlgError("the Riccati solution is not finite")
    K = Ri * (B.T @ X + S.T)
    if np.max(np.linalg.eigvals(A - B @ K).real, initial=-1.0) >= 0.0:
        raise np.linalg.LinAlgError("the Riccati solution is not stabilising")
    return K


def _inner_conj(rhp):
    """``B_in~ = prod (s + conj a) / (s - a)``, antistable: one section per zero or pair."""
    sections = []
    rhp = [complex(a) for a in rhp]
    used = [False] * len(rhp)
    for i, a in enumerate(rhp):
        if used[i]:
            continue
        used[i] = True
        if abs(a.imag) <= 1e-12 * max(1.0, abs(a)):
            x = a.real  # (s + x)/(s - x) = 1 + 2x/(s - x)
            sections.append((np.array([[x]]), np.array([[1.0]]), np.array([[2.0 * x]]),
                             np.array([[1.0]])))
            continue
        j = next((k for k in range(i + 1, len(rhp)) if not used[k]
                  and abs(rhp[k] - a.conjugate()) <= 1e-9 * abs(a)), None)
        if j is None:
            raise ProblemError(f"the inner factor's zero {a:.4g} has no conjugate")
        used[j] = True
        num = np.real(np.poly([-a.conjugate(), -a]))
        den = np.real(np.poly([a, a.conjugate()]))
        s = ct.ss(ct.tf(num, den))
        sections.append(_abcd(s))
    out = (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1)))
    for sec in sections:
        out = series(out, sec)
    return out


class TwoBlock:
    """The factors of the two-block problem for ``V1``, ``V2`` and the inner factor's zeros.

    Parameters
    ----------
    v1, v2 : control.StateSpace or tuple
        Stable proper weights (``(A, B, C, D)`` tuples or python-control systems).
    rhp : sequence of complex
        The zeros of ``B_in`` in the open right half plane, with multiplicity.

    Raises
    ------
    ProblemError
        When ``V1`` and ``V2`` vanish together on the axis (no outer ``M``), or a weight is
        not stable.
    """

    def __init__(self, v1, v2, rhp):
        (A1, B1, C1, D1), (A2, B2, C2, D2) = _abcd(v1), _abcd(v2)
        for A in (A1, A2):
            if A.size and np.max(np.linalg.eigvals(A).real) >= 0.0:
                raise ProblemError("the two-block weights must be stable")
        n1, n2 = A1.shape[0], A2.shape[0]
        # the column [V1; V2] on one input: x = [x1; x2]
        A = np.block([[A1, np.zeros((n1, n2))], [np.zeros((n2, n1)), A2]])
        B = np.vstack([B1, B2])
        C = np.block([[C1, np.zeros((1, n2))], [np.zeros((1, n1)), C2]])
        D = np.vstack([D1, D2])
        R = D.T @ D
        if not R[0, 0] > 0.0:
            raise ProblemError("no bound in z: V_PD and V_MD both vanish at Nyquist")
        try:
            K = spectral_factor(A, B, C.T @ C, C.T @ D, R) if A.size else np.zeros((1, 0))
        except (np.linalg.LinAlgError, ValueError):
            raise ProblemError("no bound in z: V_PD and V_MD vanish together on the unit "
                               "circle") from None
        r = math.sqrt(R[0, 0])
        Am = A - B @ K  # M^-1 = [A - B K, B / r; -K, 1 / r]: its poles the zeros of M
        self.zeros_M = np.linalg.eigvals(Am) if Am.size else np.zeros(0)
        U1 = (Am, B / r, C[:1] - D[:1] @ K, D[:1] / r)
        U2 = (Am, B / r, C[1:] - D[1:] @ K, D[1:] / r)
        self.V1 = (A1, B1, C1, D1)
        self.N = series(U2, self.V1)  # V1 V2 M^-1: its norm the pointwise bound
        # the antistable factor B_in~ U1~ (level-free) and its observability Gramian
        self.anti = series(_mirror(*U1), _inner_conj(rhp))
        Aa, _, Ca, _ = self.anti
        self._Wo = sla.solve_continuous_lyapunov(-Aa.T, -Ca.T @ Ca) if Aa.size else None

    def floor(self) -> float:
        """``||N||_inf``, the pointwise bound.

        slycot's ab13dd returns ``|N|`` at the peak frequency it found: a value taken on the
        axis, so at most the supremum (to rounding).
        """
        A, B, C, D = self.N
        return float(ct.norm(ct.ss(A, B, C, D), p="inf"))

    def antistable(self, g):
        """``(Aa, Bg, Ca)``: the antistable part of G at level ``g``, None below the floor."""
        A, B, C, D = self.N
        R = np.array([[g * g]]) - D.T @ D
        if not R[0, 0] > 0.0:
            return None
        try:
            K = spectral_factor(A, B, -C.T @ C, -C.T @ D, R)
        except (np.linalg.LinAlgError, ValueError):
            return None
        r = math.sqrt(R[0, 0])
        Finv = (A - B @ K, B / r, -K, np.array([[1.0 / r]]))  # u = y / r - K x
        As, Bs, Cs, Ds = series(Finv, self.V1)  # V1 F^-1, stable
        Aa, Ba, Ca, Da = self.anti
        if not Aa.size:
            return None
        # G = anti * stable; z_a = x_a + X x_s with Aa X - X As = Ba Cs decouples it
        X = sla.solve_sylvester(Aa, -As, Ba @ Cs)
        return Aa, Ba @ Ds + X @ Bs, Ca

    def hankel(self, g) -> float:
        """Hankel norm of G's antistable part at level ``g`` (inf below the floor)."""
        part = self.antistable(g)
        if part is None:
            return math.inf if self.anti[0].size else 0.0
        Aa, Bg, _ = part
        Wc = sla.solve_continuous_lyapunov(-Aa, -Bg @ Bg.T)
        ev = np.linalg.eigvals(Wc @ self._Wo)
        if not np.all(np.isfinite(ev)):
            raise FloatingPointError("the Gramians are not finite")
        return float(math.sqrt(max(float(np.max(ev.real)), 0.0)))


def two_block_infimum(v1, v2, rhp, *, rtol: float = 1e-7, max_steps: int = 100, floors=()):
    """``(lo, hi, steps, floor)``: the infimum of ``||[V1 (1 - Q); V2 Q]||`` over ``Q = B_in Y``.

    Over every stable Y, on the imaginary axis (see the module): ``v1``, ``v2`` stable proper
    weights, ``rhp`` the zeros of the inner factor ``B_in`` (with multiplicity), ``floors``
    costs no Q moves. A level counts as infeasible only with the Hankel norm above ``1 +``
    :data:`DECIDE_MARGIN`; ``lo`` is the highest level decided infeasible (or the floor),
    ``hi`` a level decided feasible, ``hi - lo <= rtol lo`` unless ``max_steps`` ran out.
    With ``rhp`` empty and continuous weights this is the continuous infimum of
    :func:`qdesign.routes.nehari.lower_bound` (a test holds them together).

    Raises
    ------
    ProblemError
        For weights without an outer spectral factor (see :class:`TwoBlock`).
    SolverError
        When no reachable level is found.
    """
    tb = TwoBlock(v1, v2, rhp)
    floor = max([tb.floor(), *map(float, floors)])

    def excess(g):
        """Hankel norm minus ``1 + DECIDE_MARGIN`` at level g: > 0 decides g infeasible."""
        return tb.hankel(g) - 1.0 - DECIDE_MARGIN

    # the floor is a lower bound whatever the test says there: just above the pointwise bound
    # F has a zero on the axis, and the Hankel norm in floating point is not to be trusted
    # (0.91 at 1e-12 above it on the double integrator, whose infimum is 3.9% higher)
    tried = []
    lo = floor * (1 + 1e-12)
    f_lo, hi, f_hi, step = excess(lo), None, None, max(lo * 1e-3, 1e-12)
    tried.append((lo, f_lo))
    for _ in range(80):
        # doubling steps up from the floor; once two decided levels have finite values, the
        # line through them gives the root, tried 20% beyond it where that is the shorter step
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
    # endpoint is a decided step, as in a bisection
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
