"""The cone program of the convex route: arrays on a grid in, standard-form arrays out.

A constraint *term* is a list of complex affine maps ``f_j(theta) = c_j + M_j theta`` sampled
on the grid; the term asks ``||[f_1; f_2; ...](j omega_i)||_2 <= gamma`` (soft) or ``<= 1``
(hard) at every grid point, a second-order cone of dimension ``1 + 2 * len(term)`` per point.
This module alone turns such arrays into cones (as cvxpy keeps canonicalisation apart from
its solver interfaces); :mod:`qdesign.solvers` talks to the solvers.

Numerics: the basis matrix is orthonormalised on the grid (pivoted QR) and every cone is
scaled to unit size, since an unscaled power basis makes Clarabel fail at a dozen terms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

__all__ = ["Term", "ConeProgram", "orthonormalize", "scaled_components", "cone_program"]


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
    """

    name: str
    offsets: list
    matrices: list
    hard: bool = False

    @property
    def n_points(self) -> int:
        """Grid points (cones) of the term."""
        return int(self.offsets[0].shape[0])

    def select(self, idx) -> Term:
        """The term on a subset of its points (the exchange scheme's working set)."""
        return Term(self.name, [c[idx] for c in self.offsets], [M[idx] for M in self.matrices],
                    self.hard)


@dataclass(frozen=True)
class ConeProgram:
    """``min q^T x  s.t.  b - A x in K`` over ``x = [eta, gamma]`` (Clarabel's form).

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


def scaled_components(term: Term, T, keep, scale_power: float):
    """``([(c_j, M_j T), ...], inv)``: the term in orthonormal coordinates and its point scales."""
    comps = [(c, M[:, keep] @ T) for c, M in zip(term.offsets, term.matrices)]
    size = np.zeros(comps[0][0].shape[0])
    for c, Mk in comps:
        size = np.maximum(size, np.maximum(np.abs(c), np.linalg.norm(Mk, axis=1)))
    return comps, 1.0 / np.maximum(size, 1e-300) ** scale_power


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
        n, m = inv.size, 1 + 2 * len(comps)
        A = np.zeros((n, m, k + 1))
        b = np.zeros((n, m))
        if term.hard:
            b[:, 0] = inv
        else:
            A[:, 0, k] = -inv
        for j, (c, Mk) in enumerate(comps):
            A[:, 1 + 2 * j, :k] = -inv[:, None] * Mk.real
            A[:, 2 + 2 * j, :k] = -inv[:, None] * Mk.imag
            b[:, 1 + 2 * j] = inv * c.real
            b[:, 2 + 2 * j] = inv * c.imag
        A_blocks.append(sp.csr_matrix(A.reshape(n * m, k + 1)))
        b_blocks.append(b.ravel())
        cones.extend([("soc", m)] * n)
    q = np.zeros(k + 1)
    if any(not t.hard for t in terms):
        q[k] = 1.0
    return ConeProgram(q, sp.vstack(A_blocks).tocsc(), np.concatenate(b_blocks), cones, k)
