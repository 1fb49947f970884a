"""A basis as a state-space network: one input, one output per basis function.

Every basis family builds ``(A, B, C, D)`` with ``C`` holding one row per function, so that
evaluation on a grid is one batched solve and ``Q = theta^T phi`` is realised exactly as
``(A, B, theta^T C, theta^T D)``: the basis *is* its realisation, and Q's relative degree is
fixed by the network's structure, not checked afterwards.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...core.heavy import ct
from ...core.lti import ss_response

__all__ = ["Basis", "prefixed", "stacked"]


@dataclass(frozen=True)
class Basis:
    """A finite basis for Q.

    Attributes
    ----------
    family : str
        ``"fir"``, ``"laguerre"``, ``"laguerre_fir"`` (:func:`stacked`), ``"kautz"``,
        ``"poles"`` or ``"fixed"``.
    A, B, C, D : numpy.ndarray
        The network; ``C`` and ``D`` have one row per basis function.
    dt : float or None
        Sample time for a discrete basis (None: continuous).
    relative_degree : int
        Relative degree of every function of the basis (samples of delay if discrete).
    poles : numpy.ndarray
        The poles the basis is built on (s-plane for continuous, z-plane for discrete).
    equalities : tuple of (numpy.ndarray, float)
        Linear equalities ``row @ theta = value`` every admissible combination must meet
        (a fixed-pole basis holds the relative degree this way).
    free : Basis or None
        For a basis with a fixed factor in front (:func:`prefixed`): the basis of the free
        part, so that ``Q = F X`` and ``X`` are both realised from the same coefficients.
    """

    family: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float | None
    relative_degree: int
    poles: np.ndarray
    equalities: tuple = ()
    free: Basis | None = None

    @property
    def size(self) -> int:
        """Number of basis functions (free coefficients)."""
        return self.C.shape[0]

    def network(self) -> ct.StateSpace:
        """The network as a single-input, ``size``-output state-space system."""
        return ct.ss(self.A, self.B, self.C, self.D, self.dt if self.dt else 0)

    def evaluate(self, omega) -> np.ndarray:
        """Basis functions on ``omega`` (rad/s): complex array of shape ``(len(omega), size)``.

        Continuous bases at ``s = j omega``, discrete ones at ``z = exp(j omega dt)``.
        """
        omega = np.asarray(omega, float)
        x = 1j * omega if not self.dt else np.exp(1j * omega * self.dt)
        return ss_response(self.network(), x)[:, 0, :].T

    def realize(self, theta) -> ct.StateSpace:
        """``Q = sum_k theta_k phi_k`` as a state-space system."""
        theta = np.asarray(theta, float).reshape(1, -1)
        return ct.ss(self.A, self.B, theta @ self.C, theta @ self.D, self.dt if self.dt else 0)

    def realize_free(self, theta) -> ct.StateSpace:
        """The free part ``X`` of :func:`prefixed` (``Q`` itself for a plain basis)."""
        return (self.free or self).realize(theta)

    def dc_row(self) -> np.ndarray:
        """Row ``r`` with ``Q(0) = r @ theta`` (z = 1 for a discrete basis)."""
        return np.real(self.evaluate(np.array([0.0]))[0])


def prefixed(basis: Basis, F, delay: int) -> Basis:
    """The basis ``F phi_k``: a fixed discrete factor ``F`` in front of every function.

    Parameters
    ----------
    basis : Basis
        A discrete basis (the free part X).
    F : control.StateSpace
        The factor, discrete at the basis' sample time, SISO.
    delay : int
        Samples of delay ``F`` adds (the relative degree grows by it).

    Notes
    -----
    Input ``u -> F -> v -> network``: states ``[x_F; x_N]``, ``A = [[A_F, 0], [B_N C_F, A_N]]``,
    ``B = [B_F; B_N D_F]``, ``C = [D_N C_F, C_N]``, ``D = D_N D_F``: still one network, so
    evaluation and realisation stay exact.
    """
    F = ct.ss(F)
    Af, Bf, Cf, Df = (np.asarray(M, float) for M in (F.A, F.B, F.C, F.D))
    nf, nn = Af.shape[0], basis.A.shape[0]
    A = np.block([[Af, np.zeros((nf, nn))], [basis.B @ Cf, basis.A]])
    B = np.vstack([Bf, basis.B @ Df])
    C = np.hstack([basis.D @ Cf, basis.C])
    D = basis.D @ Df
    poles = np.concatenate([np.linalg.eigvals(Af) if nf else np.zeros(0), basis.poles])
    return Basis(basis.family, A, B, C, D, basis.dt, basis.relative_degree + int(delay), poles,
                 basis.equalities, basis)


def stacked(family: str, *bases: Basis) -> Basis:
    """Every function of each basis, on one input: the block-diagonal network of ``bases``.

    The span is the sum of the bases' spans (functions that two bases share would be
    repeated: the bases stacked here have disjoint poles). All must share the sample time and
    the relative degree; none may carry equalities or a prefix (:func:`prefixed` applies to
    the stacked basis).

    Examples
    --------
    >>> from qdesign.routes.basis import fir_basis, laguerre_basis
    >>> b = stacked("laguerre_fir", laguerre_basis(0.9, 3, 1, 1e-3), fir_basis(2, 1e-3))
    >>> b.size, b.A.shape, b.relative_degree
    (5, (5, 5), 1)
    """
    if not bases or any(b.dt != bases[0].dt or b.relative_degree != bases[0].relative_degree
                        or b.equalities or b.free is not None for b in bases):
        raise ValueError("stacked bases need one sample time, one relative degree, and no "
                         "equalities or prefix")
    A = np.zeros((sum(b.A.shape[0] for b in bases),) * 2)
    C = np.zeros((sum(b.size for b in bases), A.shape[0]))
    i = k = 0
    for b in bases:
        n, m = b.A.shape[0], b.size
        A[i:i + n, i:i + n] = b.A
        C[k:k + m, i:i + n] = b.C
        i, k = i + n, k + m
    B = np.vstack([b.B for b in bases])
    D = np.vstack([b.D for b in bases])
    return Basis(family, A, B, C, D, bases[0].dt, bases[0].relative_degree,
                 np.concatenate([np.asarray(b.poles, complex) for b in bases]))


def lag_chain(p: float, r: int):
    """``r`` first-order lags ``p/(s+p)`` in series: (A, B, C_last) with unit DC gain."""
    A = -p * np.eye(r) + p * np.eye(r, k=-1)
    B = np.zeros((r, 1))
    B[0, 0] = p
    C = np.zeros((1, r))
    C[0, -1] = 1.0
    return A, B, C
