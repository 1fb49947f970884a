"""Hankel-norm approximation: square-root balancing and Glover's optimal approximant.

The Nehari step of both bounds' routes (:mod:`qdesign.routes.nehari` in s,
:mod:`qdesign.routes.bound_z` in z through ``s = (z - 1)/(z + 1)``) takes the antistable part
``G-`` of a rational function and the best stable approximant of it, whose error is all-pass
of gain ``||Gamma_{G-}||`` (Nehari's theorem); Glover's zeroth-order optimal Hankel-norm
approximation of the mirrored ``G-`` builds it. python-control offers the Hankel singular
values (``hsvd``) and balanced truncation, not this approximant.

References: K. Glover, *All optimal Hankel-norm approximations of linear multivariable
systems*, Int. J. Control 39 (1984), Thm. 6.3; K. Zhou, J. Doyle, K. Glover, *Robust and
Optimal Control* (1996), ch. 7-8.
"""

from __future__ import annotations

import numpy as np

from .heavy import ct, sla

__all__ = ["balanced", "glover_zero"]


def balanced(H, rtol: float = 1e-13):
    """Square-root balancing ``(A, B, C, D, hsv)``, both Gramians ``diag(hsv)``.

    The Gramians' square roots come from symmetric eigendecompositions, and Hankel singular
    values below ``rtol`` times the largest (non-minimal modes: a residue that vanishes) are
    truncated, which changes the system by that much at most.
    """
    A, B, C, D = H.A, H.B, H.C, H.D
    P = sla.solve_continuous_lyapunov(A, -B @ B.T)
    Qo = sla.solve_continuous_lyapunov(A.T, -C.T @ C)

    def root(X):
        lam, V = np.linalg.eigh((X + X.T) / 2)
        return V * np.sqrt(np.clip(lam, 0.0, None))

    Lp, Lq = root(P), root(Qo)
    U, sv, Vt = sla.svd(Lq.T @ Lp)
    k = int(np.sum(sv > rtol * sv[0])) if sv.size and sv[0] > 0 else 0
    U, sv, Vt = U[:, :k], sv[:k], Vt[:k]
    s_half = np.sqrt(sv)
    T = Lp @ Vt.T / s_half
    Ti = (U / s_half).T @ Lq.T
    return Ti @ A @ T, Ti @ B, C @ T, D, sv


def glover_zero(H):
    """Glover's zeroth-order optimal Hankel approximation of a stable SISO ``H``.

    Returns ``(Hhat, sigma1)`` with ``H - Hhat`` all-pass of gain ``sigma1`` (the largest
    Hankel singular value, which must be simple) and ``Hhat`` antistable plus a constant
    (Glover 1984, Thm. 6.3, with the sigma_1 block last).
    """
    A, B, C, D, sig = balanced(H)
    if sig.size > 1 and sig[1] > sig[0] * (1 - 1e-9):
        raise np.linalg.LinAlgError("the largest Hankel singular value is not simple")
    order = list(range(1, A.shape[0])) + [0]
    A, B, C = A[np.ix_(order, order)], B[order], C[:, order]
    s = sig[order]
    sigma = s[-1]
    if A.shape[0] == 1:
        U = -(B / C.T)
        return ct.ss([], [], [], D - sigma * U), float(sigma)
    S1 = np.diag(s[:-1])
    A11, B1, C1 = A[:-1, :-1], B[:-1], C[:, :-1]
    B2, C2 = B[-1:], C[:, -1:]
    U = -(B2 / C2.T)  # B2 = -C2^T U, U = +-1 for a balanced realisation
    Gi = np.linalg.inv(S1 @ S1 - sigma**2 * np.eye(S1.shape[0]))
    Ah = Gi @ (sigma**2 * A11.T + S1 @ A11 @ S1 - sigma * C1.T @ U @ B1.T)
    Bh = Gi @ (S1 @ B1 + sigma * C1.T @ U)
    Ch = C1 @ S1 + sigma * U @ B1.T
    Dh = D - sigma * U
    return ct.ss(Ah, Bh, Ch, Dh), float(sigma)
