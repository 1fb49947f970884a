"""DOB loop algebra with the paper's names: S_DOB, T_DOB (eqs. 17-20), S_clo, T_clo (24-25).

Every function takes and returns python-control objects and builds the interconnection
in state space. ``Delta`` is the multiplicative plant perturbation of ``P = (1 + Delta) P_n``.
The weight checks of eqs. (28) and (33) are pointwise on a frequency grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .heavy import ct
from .lti import freqresp

__all__ = ["S_DOB", "T_DOB", "S_clo", "T_clo", "WeightCheck", "check_eq28", "check_eq33",
           "eq33_bound"]


def _as_ss(x, dt=None):
    if isinstance(x, (int, float)):
        return ct.ss([], [], [], [[float(x)]]) if dt is None else ct.ss([], [], [], [[x]], dt)
    return ct.ss(x)


def _one(dt=None):
    return _as_ss(1.0, dt)


def S_DOB(Q, Delta=None) -> ct.StateSpace:  # noqa: N802 - the paper's symbol
    """DOB sensitivity ``(1 - Q) / (1 + Delta Q)``, eq. (19); ``1 - Q`` when Delta is None.

    Parameters
    ----------
    Q : control.StateSpace or control.TransferFunction
        The Q filter.
    Delta : LTI system, float or None
        Multiplicative perturbation of eq. (17).

    Returns
    -------
    control.StateSpace

    Examples
    --------
    >>> import control as ct
    >>> Q = ct.ss(ct.tf([1.0], [0.01, 1.0]))
    >>> abs(complex(S_DOB(Q)(0)))
    0.0
    """
    Q = ct.ss(Q)
    one_minus_q = ct.parallel(_one(Q.dt), -Q)
    if Delta is None:
        return one_minus_q
    return ct.series(ct.feedback(_one(Q.dt), ct.series(Q, _as_ss(Delta, Q.dt))), one_minus_q)


def T_DOB(Q, Delta=None) -> ct.StateSpace:  # noqa: N802
    """DOB complementary sensitivity ``(1 + Delta) Q / (1 + Delta Q)``, eq. (20).

    With ``Delta = None`` this is ``Q``; ``S_DOB + T_DOB = 1`` holds for every Delta.
    """
    Q = ct.ss(Q)
    if Delta is None:
        return Q
    D = _as_ss(Delta, Q.dt)
    return ct.series(ct.feedback(_one(Q.dt), ct.series(Q, D)), Q, ct.parallel(_one(Q.dt), D))


def S_clo(Q, L) -> ct.StateSpace:  # noqa: N802
    """Closed-loop sensitivity with the DOB, ``(1 - Q) / (1 + L)``, eq. (24).

    ``L = P_n C`` is the loop of the outer controller (or the problem's ``[loop]``).
    """
    Q = ct.ss(Q)
    return ct.series(ct.feedback(_one(Q.dt), _as_ss(L, Q.dt)), S_DOB(Q))


def T_clo(Q, L) -> ct.StateSpace:  # noqa: N802
    """Closed-loop complementary sensitivity ``(L + Q) / (1 + L)``, eq. (25).

    ``S_clo + T_clo = 1``.
    """
    Q = ct.ss(Q)
    L = _as_ss(L, Q.dt)
    return ct.series(ct.parallel(L, Q), ct.feedback(_one(Q.dt), L))


@dataclass(frozen=True)
class WeightCheck:
    """Outcome of a pointwise weight inequality on a grid.

    Attributes
    ----------
    holds : bool
        True when ``lhs <= rhs`` at every grid point.
    worst_ratio : float
        ``max(lhs / rhs)`` over the grid (below 1 when the inequality holds).
    omega_worst_rad_s : float
        Frequency of the worst ratio.
    """

    holds: bool
    worst_ratio: float
    omega_worst_rad_s: float


def _check(lhs, rhs, omega) -> WeightCheck:
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(rhs > 0, lhs / rhs, np.inf)
    i = int(np.argmax(ratio))
    return WeightCheck(bool(np.all(ratio <= 1.0)), float(ratio[i]), float(omega[i]))


def check_eq28(W_P, L, W_PD, omega) -> WeightCheck:  # noqa: N803
    """Check eq. (28), ``|W_P / (1 + L)| <= |W_PD|`` pointwise on ``omega`` (rad/s).

    When it holds, eq. (29) ``||W_PD (1 - Q)|| < 1`` implies eq. (27)
    ``||W_P S_clo|| < 1``.
    """
    omega = np.asarray(omega, float)
    lhs = np.abs(freqresp(W_P, omega) / (1.0 + freqresp(L, omega)))
    return _check(lhs, np.abs(freqresp(W_PD, omega)), omega)


def eq33_bound(W_M, L, omega) -> np.ndarray:  # noqa: N803
    """The right-hand side of eq. (32), ``|W_M^-1 (1 + L)| - |L|``, on ``omega`` (rad/s)."""
    omega = np.asarray(omega, float)
    Lw = freqresp(L, omega)
    return np.abs((1.0 + Lw) / freqresp(W_M, omega)) - np.abs(Lw)


def check_eq33(W_MD, W_M, L, omega) -> WeightCheck:  # noqa: N803
    """Check eq. (33), ``|W_MD^-1| <= |W_M^-1 (1 + L)| - |L|`` pointwise on ``omega``.

    When it holds, eq. (34) ``||W_MD Q|| < 1`` implies eq. (31) ``||W_M T_clo|| < 1``.
    Where the right-hand side is not positive, no Q satisfies eq. (32) and the check fails.
    """
    omega = np.asarray(omega, float)
    lhs = 1.0 / np.abs(freqresp(W_MD, omega))
    return _check(lhs, eq33_bound(W_M, L, omega), omega)
