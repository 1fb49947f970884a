"""Order reduction of a Q filter that keeps stability and relative degree, verified after.

python-control's ``minreal`` is not used on Q: on the hinfsyn Q of the paper's problem
(poles from -59 to -1e11) it has been seen to return an *unstable* Q from a stable one,
and balanced truncation does not keep the relative degree that ``Q P_n^-1`` needs. Here
reduction works on zeros, poles and gain, which a stable Q keeps stable by construction,
and every caller re-certifies what it returns.
"""

from __future__ import annotations

import control as ct
import numpy as np

from .lti import zpk_data, zpk_to_ss

__all__ = ["cancel_pole_zero", "truncate_fast_modes"]


def _pairs_first(roots: np.ndarray) -> list[list[complex]]:
    """Group roots into real singletons and conjugate pairs."""
    roots = list(np.asarray(roots, complex))
    groups = []
    while roots:
        r = roots.pop(0)
        if abs(r.imag) > 1e-9 * max(1.0, abs(r)) and roots:
            j = int(np.argmin([abs(x - np.conj(r)) for x in roots]))
            groups.append([r, roots.pop(j)])
        else:
            groups.append([complex(r.real, 0.0)])
    return groups


def cancel_pole_zero(Q, rtol: float = 1e-3) -> ct.StateSpace:
    """Remove pole-zero pairs that coincide to ``rtol`` (a minimal realisation of Q).

    Parameters
    ----------
    Q : control.StateSpace
        Stable, continuous SISO Q.
    rtol : float
        A pole and a zero closer than ``rtol * |pole|`` cancel.

    Returns
    -------
    control.StateSpace
        Realised as a cascade of first- and second-order sections (:func:`qdesign.lti.zpk_to_ss`).
    """
    z, p, k = zpk_data(Q)
    z, p = list(z), list(p)
    keep_p = []
    for pole in p:
        d = [abs(pole - zero) for zero in z]
        if d and min(d) < rtol * max(1.0, abs(pole)):
            z.pop(int(np.argmin(d)))
        else:
            keep_p.append(pole)
    return zpk_to_ss(np.array(z), np.array(keep_p), k, None if not Q.isdtime(True) else Q.dt)


def truncate_fast_modes(Q, order: int | None, relative_degree: int,
                        omega_max: float | None = None) -> ct.StateSpace:
    """Drop the fastest poles and zeros of Q keeping its DC gain (residualisation in zpk form).

    A first-order factor ``1 / (1 - s/p)`` with ``|p|`` far above the band is 1 there;
    dropping it leaves the DC gain and the in-band response. Poles faster than
    ``omega_max`` are dropped, then more (fastest first, conjugate pairs together) until at
    most ``order`` remain, then zeros (fastest first) until the relative degree is at least
    ``relative_degree``; a pole whose removal would push the relative degree below that is
    kept. The result is stable whenever Q is.

    Parameters
    ----------
    Q : control.StateSpace
        Stable, continuous SISO Q.
    order : int or None
        Largest order of the result (None: no limit).
    relative_degree : int
        Smallest relative degree of the result (that of ``P_n``, so that ``Q P_n^-1`` is proper).
    omega_max : float, optional
        Poles and zeros with modulus above this (rad/s) are dropped.

    Returns
    -------
    control.StateSpace
    """
    z, p, k = zpk_data(Q)
    pg = sorted(_pairs_first(p), key=lambda g: abs(g[0]))
    zg_all = _pairs_first(z)
    at_origin = [g for g in zg_all if abs(g[0]) == 0.0]
    zg = sorted([g for g in zg_all if abs(g[0]) > 0.0], key=lambda g: abs(g[0]))
    if omega_max is not None:
        zg = [g for g in zg if abs(g[0]) <= omega_max]
    limit = len(p) if order is None else order
    # poles first (never below relative_degree of them), then zeros to restore the degree
    while pg and (sum(len(g) for g in pg) > limit
                  or (omega_max is not None and abs(pg[-1][0]) > omega_max)):
        if sum(len(g) for g in pg) - len(pg[-1]) < relative_degree:
            break
        pg.pop()
    n = sum(len(g) for g in pg)
    while zg and sum(len(g) for g in zg) + len(at_origin) > n - relative_degree:
        zg.pop()
    poles = np.array([r for g in pg for r in g], complex)
    zeros = np.array([r for g in zg + at_origin for r in g], complex)
    if at_origin:
        # Q(0) = 0: keep the low-frequency asymptote k s^m prod(-z)/prod(-p) instead
        kept = np.array([r for g in zg for r in g], complex)
        dropped_p = np.array([r for r in p if not np.any(np.isclose(r, poles))], complex)
        dropped_z = np.array([r for r in z if abs(r) > 0 and not np.any(np.isclose(r, kept))])
        gain = k * (np.prod(-dropped_z).real if dropped_z.size else 1.0) / \
            (np.prod(-dropped_p).real if dropped_p.size else 1.0)
    else:
        dc = float(np.real(ct.dcgain(Q)))
        gain = dc * np.prod(-poles).real / (np.prod(-zeros).real if zeros.size else 1.0)
    return zpk_to_ss(zeros, poles, float(gain))
