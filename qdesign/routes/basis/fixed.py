"""A basis on given poles: every strictly proper Q with exactly these poles, and a relative degree.

The network is the generalised orthonormal (Takenaka-Malmquist) cascade: each real pole
``-a`` a first-order section ``sqrt(2a)/(s+a)`` after the all-pass of the sections before,
each conjugate pair a second-order Kautz section, so that on the imaginary axis the
functions are orthonormal and their span is every strictly proper rational function with
these poles. A relative degree ``r`` is imposed by the linear equalities ``theta^T C A^j B =
0`` for ``j < r - 1`` (the first Markov parameters of Q vanish), which the SOCP holds as a zero
cone. This is the basis of the low-order designs (:mod:`qdesign.routes.loworder`), where the poles
are relocated and the residues re-solved.
"""

from __future__ import annotations

import numpy as np

from ...core.lti import pair_roots
from ._network import Basis, lag_chain

__all__ = ["fixed_pole_basis", "fixed_pole_basis_discrete", "fixed_pole_basis_rolled"]


def fixed_pole_basis(poles, relative_degree: int) -> Basis:
    """Basis of the strictly proper functions with the given stable poles (continuous).

    Parameters
    ----------
    poles : array_like
        Stable poles (open left half plane), real or in conjugate pairs; their number is the
        order of every Q of the basis.
    relative_degree : int
        Held by equalities (``Basis.equalities``): the free coefficients are
        ``len(poles) - relative_degree + 1``.

    Returns
    -------
    Basis

    Examples
    --------
    >>> b = fixed_pole_basis([-1.0, -10.0, -100.0], 2)
    >>> b.size, len(b.equalities), b.relative_degree
    (3, 1, 2)
    """
    groups = pair_roots(poles)
    if not groups or any(np.any(g.real >= 0) for g in groups):
        raise ValueError("a fixed-pole basis needs stable poles")
    N = sum(g.size for g in groups)
    if relative_degree > N:
        raise ValueError(f"relative degree {relative_degree} needs at least as many poles")
    A = np.zeros((N, N))
    B = np.zeros((N, 1))
    C = np.zeros((N, N))
    # the signal entering the next section: over the states (v) and from u (v_d); each
    # all-pass (s - a)/(s + a) is 1 - 2a/(s + a), so it keeps the feedthrough v_d = 1
    v, v_d = np.zeros(N), 1.0
    i = 0
    for g in groups:
        if g.size == 1:  # x' = -a x + v;  phi = sqrt(2a) x;  v <- v - 2a x
            a = -g[0].real
            A[i] += v
            A[i, i] -= a
            B[i, 0] += v_d
            C[i, i] = np.sqrt(2 * a)
            v = v.copy()
            v[i] -= 2 * a
            i += 1
        else:  # xi1' = xi2, xi2' = -c xi1 - b xi2 + v;  v <- v - 2b xi2
            b, c = -2 * g[0].real, abs(g[0]) ** 2
            i1, i2 = i, i + 1
            A[i1, i2] = 1.0
            A[i2] += v
            A[i2, i1] -= c
            A[i2, i2] -= b
            B[i2, 0] += v_d
            C[i1, i2] = np.sqrt(2 * b)
            C[i2, i1] = np.sqrt(2 * b * c)
            v = v.copy()
            v[i2] -= 2 * b
            i += 2
    eqs = []
    x = B[:, 0].copy()
    for _ in range(relative_degree - 1):  # theta^T C A^j B = 0, j = 0 .. r-2
        eqs.append((C @ x, 0.0))
        x = A @ x
    return Basis("fixed", A, B, C, np.zeros((N, 1)), None, int(relative_degree),
                 np.concatenate(groups), tuple(eqs))


def fixed_pole_basis_discrete(poles, dt: float) -> Basis:
    """The strictly proper functions with the given z-plane poles (one sample of delay each).

    Real poles ``p`` give ``1/(z - p)``, conjugate pairs ``1/(z^2 + a_1 z + a_2)`` and
    ``z/(z^2 + a_1 z + a_2)``: their span is every strictly proper rational function with
    these poles (the grid SOCP orthonormalises the basis, so it needs no orthonormal form).
    The free part X of a low-order design in z (:mod:`qdesign.routes.loworder`).

    Examples
    --------
    >>> b = fixed_pole_basis_discrete([0.5, 0.9 + 0.1j, 0.9 - 0.1j], 1e-3)
    >>> b.size, b.relative_degree
    (3, 1)
    """
    groups = pair_roots(poles)
    if not groups or any(np.any(np.abs(g) >= 1.0) for g in groups):
        raise ValueError("a fixed-pole basis needs poles inside the unit circle")
    N = sum(g.size for g in groups)
    A = np.zeros((N, N))
    B = np.zeros((N, 1))
    C = np.zeros((N, N))
    i = 0
    for g in groups:
        if g.size == 1:
            A[i, i] = g[0].real
            B[i, 0] = 1.0
            C[i, i] = 1.0
            i += 1
        else:  # companion block of z^2 + a1 z + a2: outputs 1/(.) and z/(.)
            a1, a2 = -2 * g[0].real, abs(g[0]) ** 2
            A[i, i + 1] = 1.0
            A[i + 1, i], A[i + 1, i + 1] = -a2, -a1
            B[i + 1, 0] = 1.0
            C[i, i] = 1.0
            C[i + 1, i + 1] = 1.0
            i += 2
    return Basis("fixed", A, B, C, np.zeros((N, 1)), dt, 1,
                 np.concatenate(groups).astype(complex))


def fixed_pole_basis_rolled(poles, relative_degree: int, rolloff: float) -> Basis:
    """The strictly proper functions with the given stable poles, rolled off to a relative degree.

    ``phi_k = (a/(s+a))^(r-1) psi_k``: ``psi_k`` the orthonormal cascade of
    :func:`fixed_pole_basis` (relative degree 1, no equalities), ``a = rolloff`` (rad/s) a lag
    chain of unit DC gain in front, so that every function has relative degree ``r`` by the
    network's structure and the basis stacks with others (:func:`qdesign.routes.basis.stacked`).
    The continuous ``nehari`` basis puts the Nehari optimum's poles here, rolled off far above
    the band.

    Examples
    --------
    >>> b = fixed_pole_basis_rolled([-1.0, -10.0], 3, 1e4)
    >>> b.size, b.relative_degree, b.A.shape, len(b.equalities)
    (2, 3, (4, 4), 0)
    """
    psi = fixed_pole_basis(poles, 1)
    r = int(relative_degree)
    if r <= 1:
        return psi
    if not rolloff > 0:
        raise ValueError("the roll-off pole must be positive")
    Af, Bf, Cf = lag_chain(float(rolloff), r - 1)
    nf, nn = Af.shape[0], psi.A.shape[0]
    A = np.block([[Af, np.zeros((nf, nn))], [psi.B @ Cf, psi.A]])
    B = np.vstack([Bf, np.zeros((nn, 1))])
    C = np.hstack([np.zeros((psi.size, nf)), psi.C])
    return Basis("fixed", A, B, C, np.zeros((psi.size, 1)), None, r,
                 np.concatenate([np.full(nf, -float(rolloff), complex), psi.poles]))
