"""FIR basis in discrete time: ``Q(z) = sum_k theta_k z^-k`` for k = d .. d+n-1.

``d`` is the delay that causality of ``Q P_n^-1`` needs: a ZOH-discretised ``P_n`` has one
sample of delay, so ``theta_0 = 0`` and ``d = 1``.
"""

from __future__ import annotations

import numpy as np

from ._network import Basis

__all__ = ["fir_basis"]


def fir_basis(n: int, dt: float, delay: int = 1) -> Basis:
    """FIR basis of ``n`` taps starting at ``z^-delay``, sample time ``dt`` (s).

    Examples
    --------
    >>> b = fir_basis(4, 1e-3)
    >>> b.size, b.relative_degree
    (4, 1)
    """
    if n < 1 or delay < 1 or not dt > 0:
        raise ValueError("fir basis needs n >= 1, delay >= 1 and dt > 0")
    N = n + delay - 1  # shift register x_j[t+1] = x_(j-1)[t], x_0[t+1] = u[t]
    A = np.eye(N, k=-1)
    B = np.zeros((N, 1))
    B[0, 0] = 1.0
    C = np.zeros((n, N))
    for k in range(n):
        C[k, delay - 1 + k] = 1.0
    return Basis("fir", A, B, C, np.zeros((n, 1)), dt, delay, np.zeros(N))
