"""Laguerre orthonormal bases, continuous and discrete.

Continuous: ``phi_k(s) = F(s) sqrt(2a)/(s+a) ((s-a)/(s+a))^k`` with the prefilter
``F = (a/(s+a))^(r-1)`` giving every function relative degree ``r``.
Discrete: ``phi_k(z) = sqrt(1-a^2)/(z-a) ((1-a z)/(z-a))^k``, one sample of delay each
(the delay a ZOH-discretised ``P_n`` has), times ``z^-(r-1)`` for more.
"""

from __future__ import annotations

import numpy as np

from ._network import Basis, lag_chain

__all__ = ["laguerre_basis"]


def laguerre_basis(a: float, n: int, relative_degree: int, dt: float | None = None) -> Basis:
    """Laguerre basis with pole ``-a`` (continuous, rad/s) or ``a`` in (-1, 1) (discrete).

    Parameters
    ----------
    a : float
        Continuous: the pole modulus in rad/s (> 0). Discrete: the z-plane pole, ``|a| < 1``.
    n : int
        Number of functions.
    relative_degree : int
        Relative degree of every function (continuous) or samples of delay (discrete).
    dt : float, optional
        Sample time for the discrete basis.

    Returns
    -------
    Basis

    Examples
    --------
    >>> b = laguerre_basis(100.0, 6, 2)
    >>> b.size, b.relative_degree
    (6, 2)
    """
    r = int(relative_degree)
    if n < 1 or r < 1:
        raise ValueError("laguerre basis needs n >= 1 and relative_degree >= 1")
    if dt is None:
        if not a > 0:
            raise ValueError("continuous Laguerre pole modulus a must be positive")
        # prefilter (a/(s+a))^(r-1), then x_k' = -a x_k + v_(k-1), v_k = v_(k-1) - 2a x_k
        m = r - 1
        Af, Bf, Cf = lag_chain(a, m) if m else (np.zeros((0, 0)), np.zeros((0, 1)), None)
        N = m + n
        A = np.zeros((N, N))
        B = np.zeros((N, 1))
        A[:m, :m], B[:m] = Af, Bf
        C = np.zeros((n, N))
        v = np.zeros(N)  # the signal entering the current section, as a row over states
        v_d = 1.0  # its feedthrough from u
        if m:
            v[:m], v_d = Cf[0], 0.0
        for k in range(n):
            i = m + k
            A[i] += v
            A[i, i] -= a
            B[i, 0] += v_d
            out = np.zeros(N)
            if k == 0:
                out[i] = np.sqrt(2 * a)
            else:
                out = v.copy()
                out[i] -= 2 * a
            C[k] = out
            v = out
            v_d = 0.0
        return Basis("laguerre", A, B, C, np.zeros((n, 1)), None, r, np.full(n + m, -a))
    if not abs(a) < 1:
        raise ValueError("discrete Laguerre pole must satisfy |a| < 1")
    # z-domain: x_k[t+1] = a x_k[t] + v_(k-1)[t]; phi_0 = sqrt(1-a^2) x_0 (delay r-1 before)
    # all-pass (1 - a z)/(z - a) = -a + (1 - a^2)/(z - a)
    m = r - 1
    N = m + n
    A = np.zeros((N, N))
    B = np.zeros((N, 1))
    for j in range(m):  # pure delays
        if j == 0:
            B[0, 0] = 1.0
        else:
            A[j, j - 1] = 1.0
    C = np.zeros((n, N))
    v = np.zeros(N)
    v_d = 1.0
    if m:
        v[m - 1], v_d = 1.0, 0.0
    g = np.sqrt(1 - a * a)
    for k in range(n):
        i = m + k
        A[i] += v
        A[i, i] += a
        B[i, 0] += v_d
        if k == 0:
            out = np.zeros(N)
            out[i] = g
        else:
            # phi_k = allpass(phi_(k-1)): -a phi_(k-1) + (1 - a^2) x_i with x_i driven by phi_(k-1)
            out = -a * v
            out[i] += 1 - a * a
        C[k] = out
        v = out
        v_d = 0.0
    return Basis("laguerre", A, B, C, np.zeros((n, 1)), dt, r, np.full(N, a))
