"""The cone program of the convex route: arrays on a grid in, standard-form arrays out.

A constraint *term* is a list of complex affine maps ``f_j(theta) = c_j + M_j theta`` sampled
on the grid, and optionally a real constant ``d``; the term asks
``||[f_1; f_2; ...; d](j omega_i)||_2 <= gamma`` (soft) or ``<= 1`` (hard) at every grid
point, a second-order cone of dimension ``1 + 2 * len(term) (+ 1)`` per point. This module
alone turns such arrays into cones (as cvxpy keeps canonicalisation apart from its solver
interfaces); :mod:`qdesign.routes.solvers` talks to the solvers.

Numerics: the basis matrix is orthonormalised on the grid (pivoted QR) and every cone is
scaled to unit size, since an unscaled power basis makes Clarabel fail at a dozen terms.

Structure: every cost of the registry is ``||[c_j + g_j q]_j||`` with one scalar
``q = phi theta`` per point, and such a sum of squares is one square plus a constant
(:func:`complete_square`), so a cost of any number of components becomes one complex row pair
and a constant. An interior-point iteration costs about (rows that depend on theta) x
(coefficients)^2, so eq. (35) (two components) costs half as much in that form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .heavy import sla, sp

# a hard constraint is held at this level on the grid, not at 1: what is certified off the grid
# (or exactly, at measured points) must be <= 1 to be called met, and the solver's own
# tolerance (about 1e-8) would otherwise leave conditions at 1.0000000004
HARD_LEVEL = 1.0 - 1e-6

__all__ = ["HARD_LEVEL", "Term", "ConeProgram", "orthonormalize", "scaled_components",
           "cone_program", "complete_square", "rhs_in"]


@dataclass(frozen=True)
class Term:
    """One weighted constraint on the grid.

    Attributes
    ----------
    name : str
        Cost key (``"eq35"``, ``"eq29"``, ``"rs:ccw"``, ...).
    offsets : list of numpy.ndarray
        ``c_j``, complex, shape ``(n_points,)`` each.
    matrices : list of numpy.ndarray
        ``M_j``, complex, shape ``(n_points, n)`` each.
    hard : bool
        ``<= 1`` when True, ``<= gamma`` otherwise.
    constant : numpy.ndarray or None
        ``d >= 0``, real, shape ``(n_points,)``: a part of the norm that no theta moves.
    level : float
        The level a hard term is held at on the grid (:data:`HARD_LEVEL`, or lower where
        the route tightens it so that the certificate off the grid is at most 1).
    rhs : tuple of numpy.ndarray or None
        ``(r_0, R)``, real, shapes ``(n_points,)`` and ``(n_points, n)``: a hard term whose
        right-hand side moves with theta, ``||f(theta)|| <= level (r_0 + R theta)`` (a half
        plane's cone, :mod:`qdesign.loop.diskspec`); None for the constant ``level``.
    """

    name: str
    offsets: list
    matrices: list
    hard: bool = False
    constant: np.ndarray | None = None
    level: float = HARD_LEVEL
    rhs: tuple | None = None

    @property
    def n_points(self) -> int:
        """Grid points (cones) of the term."""
        return int(self.offsets[0].shape[0])

    def select(self, idx) -> Term:
        """The term on a subset of its points (the exchange scheme's working set)."""
        return Term(self.name, [c[idx] for c in self.offsets], [M[idx] for M in self.matrices],
                    self.hard, None if self.constant is None else self.constant[idx],
                    self.level, None if self.rhs is None else (self.rhs[0][idx],
                                                               self.rhs[1][idx]))

    def values(self, theta) -> np.ndarray:
        """The term's norm at each point for coefficients ``theta``.

        Over its right-hand side without the level (``r_0 + R theta``; inf where that is not
        positive), or over 1.
        """
        total = np.zeros(self.n_points)
        for c, M in zip(self.offsets, self.matrices):
            total = total + np.abs(c + M @ theta) ** 2
        if self.constant is not None:
            total = total + self.constant ** 2
        if self.rhs is None:
            return np.sqrt(total)
        r = self.rhs[0] + self.rhs[1] @ theta
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(r > 0, np.sqrt(total) / np.where(r > 0, r, 1.0), np.inf)


def complete_square(offsets, gains):
    """``sum_j |c_j + g_j q|^2 = |a + r q|^2 + d^2`` at each point, for every complex ``q``.

    With ``r = sqrt(sum |g_j|^2)``, ``a = sum conj(g_j) c_j / r`` and, by Lagrange's identity
    (no cancellation), ``d^2 = sum_{i<j} |c_i g_j - c_j g_i|^2 / r^2``. Where every ``g_j``
    vanishes, ``a = 0`` and ``d^2 = sum |c_j|^2``.

    Parameters
    ----------
    offsets, gains : list of numpy.ndarray
        ``c_j`` and ``g_j``, complex, one value per point each.

    Returns
    -------
    a, r, d : numpy.ndarray
        ``a`` complex, ``r`` and ``d`` real and non-negative.

    Examples
    --------
    >>> import numpy as np
    >>> c = [np.array([1 + 1j]), np.array([2.0 + 0j])]
    >>> g, q = [np.array([1j]), np.array([3.0])], 0.3 - 0.2j
    >>> a, r, d = complete_square(c, g)
    >>> lhs = sum(abs(cj + gj * q) ** 2 for cj, gj in zip(c, g))
    >>> bool(np.allclose(lhs, abs(a + r * q) ** 2 + d ** 2))
    True
    """
    r2 = sum(np.abs(g) ** 2 for g in gains)
    r = np.sqrt(r2)
    safe = np.where(r > 0, r, 1.0)
    a = np.where(r > 0, sum(np.conj(g) * c for c, g in zip(offsets, gains)) / safe, 0.0)
    cross = np.zeros(r.shape)
    for i in range(len(offsets)):
        for j in range(i + 1, len(offsets)):
            cross = cross + np.abs(offsets[i] * gains[j] - offsets[j] * gains[i]) ** 2
    d2 = np.where(r > 0, cross / safe**2, sum(np.abs(c) ** 2 for c in offsets))
    return a, r, np.sqrt(d2)


@dataclass(frozen=True)
class ConeProgram:
    """``min q^T x`` subject to ``b - A x in K``, ``x = [eta, gamma]`` (Clarabel's form).

    Attributes
    ----------
    q : numpy.ndarray
    A : scipy.sparse.csc_matrix
    b : numpy.ndarray
    cones : list of (str, int)
        ``("zero", n)`` or ``("soc", m)`` blocks in row order.
    n_eta : int
        Number of (orthonormalised) basis coefficients; ``x[-1]`` is gamma.
    """

    q: np.ndarray
    A: sp.csc_matrix
    b: np.ndarray
    cones: list
    n_eta: int


def orthonormalize(phi: np.ndarray, rtol: float = 1e-10):
    """Pivoted QR of the real-stacked basis matrix: returns ``(T, keep)``.

    ``phi[:, keep] @ T`` has orthonormal real-stacked columns on the grid, and
    ``theta[keep] = T @ eta``. Columns that are numerically dependent on the grid
    (``|R_kk| < rtol |R_00|``) are dropped, their coefficient fixed at 0.
    """
    X = np.vstack([phi.real, phi.imag])
    _, R, piv = sla.qr(X, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    k = int(np.sum(d > rtol * d[0])) if d.size and d[0] > 0 else 0
    keep = piv[:k]
    T = sla.solve_triangular(R[:k, :k], np.eye(k))
    return T, keep


# the smallest point scale of a term, relative to its largest (see scaled_components)
POINT_SCALE_RANGE = 1e-4


def scaled_components(term: Term, T, keep, scale_power: float):
    """``([(c_j, M_j T), ...], inv)``: the term in orthonormal coordinates and its point scales."""
    comps = [(c, M[:, keep] @ T) for c, M in zip(term.offsets, term.matrices)]
    size = np.zeros(comps[0][0].shape[0]) if term.constant is None else term.constant.copy()
    for c, Mk in comps:
        size = np.maximum(size, np.maximum(np.abs(c), np.linalg.norm(Mk, axis=1)))
    if term.rhs is not None:
        size = np.maximum(size, np.maximum(np.abs(term.rhs[0]),
                                           np.linalg.norm(term.rhs[1][:, keep] @ T, axis=1)))
    if term.hard and term.rhs is None and term.constant is None and \
            not any(np.any(c) for c, _ in comps):
        # a condition |M theta| <= level whose row all but vanishes at a point (a Q_d carrying
        # the sampling zero at z = -1 has phi = 0 at Nyquist) would be scaled by 1e17 there:
        # that cone, met by every theta, stalled Clarabel (InsufficientProgress on the double
        # integrator with a [[plants]] entry). Scaled no further than POINT_SCALE_RANGE below
        # the term's largest point (the constraint is the same; only its conditioning
        # changes). Terms with offsets keep the exact scale: a [specs.step] design of order 6
        # on the belt axis fails with the floor.
        size = np.maximum(size, POINT_SCALE_RANGE * float(np.max(size, initial=0.0)))
    return comps, 1.0 / np.maximum(size, 1e-300) ** scale_power


def rhs_in(term: Term, T, keep, inv):
    """``(t_0, t_theta)``: the cone's first entry ``t_0 + t_theta eta`` of a hard term, scaled.

    ``inv level`` for a constant right-hand side (``t_theta`` None), else
    ``inv level (r_0 + R T eta)`` in the orthonormal coordinates.
    """
    if term.rhs is None:
        return inv * term.level, None
    r0, R = term.rhs
    return inv * term.level * r0, (inv * term.level)[:, None] * (R[:, keep] @ T)


def cone_program(terms, T, keep, equalities=(), scale_power: float = 1.0) -> ConeProgram:
    """The SOCP in standard form.

    Each grid point of a term gives one second-order cone ``(t, v)`` with ``t = inv gamma``
    (soft) or ``t = inv`` (hard) and ``v = inv [Re f_1; Im f_1; ...]``, ``inv`` the point's
    scale; the equalities ``row @ theta = value`` come first as a zero cone.
    """
    k = len(keep)
    A_blocks, b_blocks, cones = [], [], []
    if equalities:
        A_blocks.append(sp.csr_matrix(np.array([np.append(row[keep] @ T, 0.0)
                                                for row, _ in equalities])))
        b_blocks.append(np.array([v for _, v in equalities], float))
        cones.append(("zero", len(equalities)))
    for term in terms:
        comps, inv = scaled_components(term, T, keep, scale_power)
        n, m = inv.size, 1 + 2 * len(comps) + (term.constant is not None)
        A = np.zeros((n, m, k + 1))
        b = np.zeros((n, m))
        if term.hard:
            t0, t_eta = rhs_in(term, T, keep, inv)
            b[:, 0] = t0
            if t_eta is not None:
                A[:, 0, :k] = -t_eta
        else:
            A[:, 0, k] = -inv
        for j, (c, Mk) in enumerate(comps):
            A[:, 1 + 2 * j, :k] = -inv[:, None] * Mk.real
            A[:, 2 + 2 * j, :k] = -inv[:, None] * Mk.imag
            b[:, 1 + 2 * j] = inv * c.real
            b[:, 2 + 2 * j] = inv * c.imag
        if term.constant is not None:
            b[:, m - 1] = inv * term.constant
        A_blocks.append(sp.csr_matrix(A.reshape(n * m, k + 1)))
        b_blocks.append(b.ravel())
        cones.extend([("soc", m)] * n)
    q = np.zeros(k + 1)
    if any(not t.hard for t in terms):
        q[k] = 1.0
    return ConeProgram(q, sp.vstack(A_blocks).tocsc(), np.concatenate(b_blocks), cones, k)
