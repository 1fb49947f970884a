"""Order reduction of a Q filter that keeps stability and relative degree, verified after.

python-control's ``minreal`` is not used on Q: on the hinfsyn Q of the paper's problem
(poles from -59 to -1e11) it has been seen to return an *unstable* Q from a stable one,
and balanced truncation does not keep the relative degree that ``Q P_n^-1`` needs. Here
reduction works on zeros, poles and gain, which a stable Q keeps stable by construction,
and every caller re-certifies what it returns.
"""

from __future__ import annotations

import numpy as np

from .heavy import ct
from .lti import dc_gain, pair_roots, zpk_data, zpk_to_ss

__all__ = ["cancel_pairs", "near_cancellations", "truncate_fast_modes", "NEAR_RTOL"]

# A pole and a zero closer than this (relative to the pole's modulus) are "near": removed when
# the cost allows, reported when it does not.
NEAR_RTOL = 1e-2


def _dt(Q):
    return Q.dt if ct.isdtime(Q, strict=True) else None


def _cancellations(z, p, rtol):
    """Candidate removals ``(zeros, poles, distance)``, closest first.

    Each is a root group of one kind (a real root or a conjugate pair) with as many nearest
    roots of the other kind.
    """
    out = []
    for mine, other, as_zero in ((z, p, True), (p, z, False)):
        for g in pair_roots(mine):
            if len(other) < g.size:
                continue
            rest, near, rel = list(other), [], 0.0
            for r in g:  # each root of the group with its own nearest partner
                d = np.abs(np.asarray(rest) - r)
                i = int(np.argmin(d))
                rel = max(rel, float(d[i] / max(1.0, abs(r))))
                near.append(rest.pop(i))
            if rel < rtol:
                out.append((list(g), near, rel) if as_zero else (near, list(g), rel))
    return sorted(out, key=lambda t: t[2])


def _without(roots, gone):
    roots = list(roots)
    for r in gone:
        roots.pop(int(np.argmin([abs(x - r) for x in roots])))
    return roots


def cancel_pairs(Q, accept, rtol: float = NEAR_RTOL):
    """Remove pole-zero groups that nearly cancel, one at a time, each kept only if ``accept``.

    Parameters
    ----------
    Q : control.StateSpace
        Stable SISO Q.
    accept : callable
        ``accept(Q_candidate) -> bool``: is the cost of the candidate unchanged enough?
    rtol : float
        A root (or conjugate pair) and as many nearest roots of the other kind within
        ``rtol`` of its modulus are tried, closest first (a conjugate pair of zeros can cancel
        two real poles and vice versa).

    Returns
    -------
    (control.StateSpace, int)
        The simplified Q (a cascade of sections) and the number of poles removed.
    """
    z, p, k = zpk_data(Q)
    z, p = list(z), list(p)
    removed = 0
    tried = []
    while True:
        cands = [c for c in _cancellations(z, p, rtol)
                 if not any(len(t) == len(c[1]) and np.allclose(sorted(np.abs(c[1])), t)
                            for t in tried)]
        if not cands:
            break
        zs, ps, _ = cands[0]
        tried.append(sorted(np.abs(ps)))
        zz, pp = _without(z, zs), _without(p, ps)
        # k is the gain of k prod(s - z) / prod(s - p): an exact cancellation leaves it as it is
        cand = zpk_to_ss(np.array(zz, complex), np.array(pp, complex), k, _dt(Q))
        if accept(cand):
            removed += len(ps)
            z, p, Q = zz, pp, cand
    return Q, removed


def near_cancellations(Q, rtol: float = NEAR_RTOL) -> list:
    """Pole-zero groups of Q within ``rtol`` that are kept, as ``[poles, zeros, distance]``."""
    z, p, _ = zpk_data(Q)
    out, seen = [], []
    for zs, ps, d in _cancellations(list(z), list(p), rtol):
        key = (sorted(np.round(np.abs(ps), 9)), sorted(np.round(np.abs(zs), 9)))
        if key in seen:  # found from the zeros' side and from the poles' side
            continue
        seen.append(key)
        out.append([[[float(r.real), float(r.imag)] for r in ps],
                    [[float(r.real), float(r.imag)] for r in zs], d])
    return out


def truncate_fast_modes(Q, order: int | None, relative_degree: int,
                        omega_max: float | None = None) -> ct.StateSpace:
    """Drop the fastest poles and zeros of Q keeping its DC gain (residualisation in zpk form).

    A first-order factor ``1 / (1 - s/p)`` with ``|p|`` far above the band is 1 there;
    dropping it leaves the DC gain and the in-band response. Poles faster than
    ``omega_max`` are dropped, then more (fastest first) until at most ``order`` remain, then
    zeros (fastest first) until the relative degree is at least ``relative_degree``. A
    conjugate pair whose removal would leave fewer than ``relative_degree`` poles becomes one
    real pole at its natural frequency (the same DC gain and roll-off onset). The result has
    at most ``order`` poles when ``order >= relative_degree`` and is stable whenever Q is.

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
    pg = sorted(pair_roots(p), key=lambda g: abs(g[0]))
    zg_all = pair_roots(z)
    at_origin = [g for g in zg_all if abs(g[0]) == 0.0]
    zg = sorted([g for g in zg_all if abs(g[0]) > 0.0], key=lambda g: abs(g[0]))
    if omega_max is not None:
        zg = [g for g in zg if abs(g[0]) <= omega_max]
    limit = len(p) if order is None else max(order, relative_degree)

    def count(groups):
        return sum(g.size for g in groups)

    while pg and (count(pg) > limit or (omega_max is not None and abs(pg[-1][0]) > omega_max)):
        last = pg[-1]
        if count(pg) - last.size >= relative_degree:
            pg.pop()
        elif last.size == 2 and count(pg) - 1 >= relative_degree:
            pg[-1] = np.array([complex(-abs(last[0]), 0.0)])  # a pair becomes one real pole
            pg.sort(key=lambda g: abs(g[0]))
            if count(pg) <= limit:
                break
        else:
            break
    n = count(pg)
    while zg and count(zg) + count(at_origin) > n - relative_degree:
        zg.pop()
    poles = np.concatenate(pg) if pg else np.zeros(0, complex)
    zeros = np.concatenate(zg + at_origin) if (zg or at_origin) else np.zeros(0, complex)
    if at_origin:
        # Q(0) = 0: keep the low-frequency asymptote k_low s^m instead of the DC gain
        nz = np.array([r for r in z if abs(r) > 0], complex)
        k_low = k * np.prod(-nz).real / (np.prod(-p).real if p.size else 1.0)
        kept = np.concatenate(zg) if zg else np.zeros(0, complex)
        gain = k_low * np.prod(-poles).real / (np.prod(-kept).real if kept.size else 1.0)
    else:
        gain = dc_gain(Q) * np.prod(-poles).real / (np.prod(-zeros).real if zeros.size else 1.0)
    return zpk_to_ss(zeros, poles, float(gain))
