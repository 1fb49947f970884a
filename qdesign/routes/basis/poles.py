"""Fixed real poles, log-spaced over the band: ``phi_k = (p_k / (s + p_k))^r``.

Each function has unit DC gain and the relative degree ``r`` of ``P_n``, so any combination
gives ``Q P_n^-1`` proper, and ``Q(0) = sum(theta)``.
"""

from __future__ import annotations

import numpy as np

from ...core.heavy import sla
from ._network import Basis, lag_chain

__all__ = ["poles_basis"]


def poles_basis(omega_lo: float, omega_hi: float, n: int, relative_degree: int) -> Basis:
    """Basis of ``n`` real poles log-spaced from ``omega_lo`` to ``omega_hi`` (rad/s).

    Parameters
    ----------
    omega_lo, omega_hi : float
        Slowest and fastest pole modulus, rad/s.
    n : int
        Number of poles (basis functions).
    relative_degree : int
        Relative degree of every function (a chain of that many lags per pole).

    Returns
    -------
    Basis

    Examples
    --------
    >>> b = poles_basis(1.0, 1e4, 8, 2)
    >>> b.size, b.relative_degree, b.A.shape
    (8, 2, (16, 16))
    """
    if n < 1 or not 0 < omega_lo <= omega_hi:
        raise ValueError("poles basis needs n >= 1 and 0 < omega_lo <= omega_hi")
    r = int(relative_degree)
    p = np.logspace(np.log10(omega_lo), np.log10(omega_hi), n)
    blocks = [lag_chain(pk, r) for pk in p]
    A = sla.block_diag(*[b[0] for b in blocks])
    B = np.vstack([b[1] for b in blocks])
    C = sla.block_diag(*[b[2] for b in blocks])
    return Basis("poles", A, B, C, np.zeros((n, 1)), None, r, -np.repeat(p, r))
