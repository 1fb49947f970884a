"""Kautz orthonormal basis (continuous): a repeated complex pole pair ``s^2 + b s + c``.

``psi_2k = sqrt(2b) s / (s^2+bs+c) G^k`` and ``psi_2k+1 = sqrt(2bc) / (s^2+bs+c) G^k``
with the all-pass ``G = (s^2 - bs + c)/(s^2 + bs + c)``, after the prefilter
``(w0/(s+w0))^(r-1)`` (``w0 = sqrt(c)``) that gives every function relative degree >= r.
"""

from __future__ import annotations

import numpy as np

from ...core.heavy import ct
from ._network import Basis, lag_chain

__all__ = ["kautz_basis", "kautz_basis_discrete"]


def kautz_basis(omega0: float, zeta: float, n: int, relative_degree: int) -> Basis:
    """Kautz basis on the pole pair of natural frequency ``omega0`` (rad/s) and damping ``zeta``.

    Parameters
    ----------
    omega0 : float
        Natural frequency of the pole pair, rad/s.
    zeta : float
        Damping ratio in (0, 1].
    n : int
        Number of functions (rounded up to even).
    relative_degree : int
        Smallest relative degree of the functions.

    Returns
    -------
    Basis

    Examples
    --------
    >>> kautz_basis(100.0, 0.5, 6, 2).size
    6
    """
    if not omega0 > 0 or not 0 < zeta <= 1 or n < 1:
        raise ValueError("kautz basis needs omega0 > 0, 0 < zeta <= 1 and n >= 1")
    r = int(relative_degree)
    b, c = 2 * zeta * omega0, omega0**2
    sections = (n + 1) // 2
    m = r - 1
    N = m + 2 * sections
    A = np.zeros((N, N))
    B = np.zeros((N, 1))
    if m:
        Af, Bf, Cf = lag_chain(omega0, m)
        A[:m, :m], B[:m] = Af, Bf
        v, v_d = np.zeros(N), 0.0
        v[:m] = Cf[0]
    else:
        v, v_d = np.zeros(N), 1.0
    C = np.zeros((2 * sections, N))
    for k in range(sections):
        i1, i2 = m + 2 * k, m + 2 * k + 1  # xi1' = xi2, xi2' = -c xi1 - b xi2 + v
        A[i1, i2] = 1.0
        A[i2] += v
        A[i2, i1] -= c
        A[i2, i2] -= b
        B[i2, 0] += v_d
        C[2 * k, i2] = np.sqrt(2 * b)
        C[2 * k + 1, i1] = np.sqrt(2 * b * c)
        v = v.copy()
        v[i2] -= 2 * b  # v_(k+1) = G v_k = v_k - 2b s/(s^2+bs+c) v_k
    p = omega0 * np.array([-zeta + 1j * np.sqrt(1 - zeta**2), -zeta - 1j * np.sqrt(1 - zeta**2)])
    return Basis("kautz", A, B, C, np.zeros((2 * sections, 1)), None, r, np.tile(p, sections))


def kautz_basis_discrete(omega0: float, zeta: float, n: int, dt: float) -> Basis:
    """Discrete Kautz-type basis: the continuous network under Tustin, after one sample of delay.

    The bilinear map keeps the pole pair's frequency and damping at low frequency and maps
    all-pass sections to all-pass sections; the delay gives every function the one sample of
    delay a ZOH-discretised ``P_n`` has. (Tustin does not keep orthonormality exactly; the
    SOCP orthonormalises every basis on its grid anyway.)

    Examples
    --------
    >>> kautz_basis_discrete(100.0, 0.7, 6, 1e-3).relative_degree
    1
    """
    if not dt > 0:
        raise ValueError("discrete Kautz basis needs dt > 0")
    if not omega0 < np.pi / dt:
        raise ValueError("the Kautz pole frequency must lie below Nyquist")
    c = kautz_basis(omega0, zeta, n, 1)
    d = ct.c2d(ct.ss(c.A, c.B, c.C, c.D), dt, method="tustin", prewarp_frequency=omega0)
    N = d.nstates + 1  # state 0 holds u[t-1]
    A = np.zeros((N, N))
    A[1:, 1:] = d.A
    A[1:, :1] = d.B
    B = np.zeros((N, 1))
    B[0, 0] = 1.0
    C = np.hstack([d.D, d.C])
    return Basis("kautz", A, B, C, np.zeros((C.shape[0], 1)), dt, 1,
                 np.concatenate([[0.0], np.linalg.eigvals(d.A)]))
