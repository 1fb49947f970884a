"""Frequency grids (rad/s): the band a problem lives in, log grids, and refinement at peaks."""

from __future__ import annotations

import numpy as np

from .heavy import ct
from .lti import freqresp
from .memo import per_problem

__all__ = ["characteristic_frequencies", "band_rad_s", "log_grid", "refine", "system_grid",
           "weight_crossover_rad_s", "crossover_rad_s"]

# Decades kept beyond the lowest and highest corner frequency of the problem.
MARGIN_DECADES = 2.0


def characteristic_frequencies(*systems) -> np.ndarray:
    """Moduli of the non-zero poles and zeros of the given SISO systems (rad/s).

    Discrete-time roots are mapped to the s-plane by ``s = log(z) / dt``.
    """
    out = []
    for s in systems:
        if s is None:
            continue
        for roots in (ct.poles(s), ct.zeros(s)):
            roots = np.atleast_1d(roots).astype(complex)
            if ct.isdtime(s, strict=True):  # z-plane roots to rad/s; z = 0 is a pure delay
                roots = np.log(roots[np.abs(roots) > 0]) / s.dt
            r = np.abs(roots)
            out.extend(r[(r > 0) & np.isfinite(r)])
    return np.asarray(out, float)


def band_rad_s(problem, *extra, margin_decades: float = MARGIN_DECADES) -> tuple[float, float]:
    """The frequency band of a problem: its corner frequencies, ``margin_decades`` beyond.

    Parameters
    ----------
    problem : Problem
        Plant, controller, pseudo plant and weights contribute their poles and zeros.
    *extra : LTI systems
        More systems whose corners widen the band (e.g. a basis' poles).
    margin_decades : float
        Decades added on each side.

    Returns
    -------
    (float, float)
        ``(omega_lo, omega_hi)`` in rad/s.
    """
    own = per_problem(problem, "corner_frequencies", lambda: characteristic_frequencies(
        problem.plant, problem.controller, problem.pseudo_plant, problem.open_loop,
        *problem.weights.values()))
    f = np.concatenate([own, characteristic_frequencies(*extra)]) if extra else own
    if f.size == 0:
        f = np.array([1.0])
    m = 10.0 ** margin_decades
    return float(f.min() / m), float(f.max() * m)


def log_grid(omega_lo: float, omega_hi: float, n: int) -> np.ndarray:
    """``n`` log-spaced frequencies from ``omega_lo`` to ``omega_hi`` (rad/s)."""
    return np.logspace(np.log10(omega_lo), np.log10(omega_hi), int(n))


def refine(omega: np.ndarray, centers, *, width_decades: float = 0.02, n: int = 41) -> np.ndarray:
    """Add ``n`` points within ``width_decades`` of each centre frequency; sorted, unique."""
    extra = [np.asarray(omega, float)]
    for c in np.atleast_1d(centers):
        if np.isfinite(c) and c > 0:
            extra.append(c * np.logspace(-width_decades, width_decades, n))
    return np.unique(np.concatenate(extra))


def system_grid(sys, n: int = 2000, omega_band=None) -> np.ndarray:
    """A log grid covering a system's own corners (two decades beyond) and ``omega_band``.

    For a discrete system the grid stops at the Nyquist frequency ``pi / dt``.
    """
    f = characteristic_frequencies(sys)
    lo, hi = (f.min() / 100.0, f.max() * 100.0) if f.size else (1e-2, 1e2)
    if omega_band is not None:
        lo, hi = min(lo, omega_band[0]), max(hi, omega_band[1])
    if ct.isdtime(sys, strict=True):
        hi = np.pi / sys.dt
        lo = min(lo, hi / 1e6)
    return log_grid(lo, hi, n)


def mode_windows(sys, n_per: int = 41, widths: float = 4.0, max_damping: float = 0.2) -> list:
    """Frequencies (rad/s) across each lightly damped mode of ``sys``: one array per mode.

    ``widths`` half-widths either side of each mode's frequency. A mode of damping 0.02 is
    a few hundred rad/s wide at 11 kHz, narrower than a log grid's spacing there: slycot's
    ab13dd can settle on a lower local peak of such a system, and a grid without these points
    would confirm it. For a discrete system the pole ``z`` gives ``|angle z| / dt`` and the
    half-width ``-ln|z| / dt`` (up to Nyquist).
    """
    p = np.atleast_1d(ct.poles(sys)).astype(complex)
    if ct.isdtime(sys, strict=True):
        p = p[(np.abs(p) > 0) & (np.abs(p) < 1)]
        s = np.log(p) / sys.dt
        top = np.pi / sys.dt
    else:
        s, top = p, np.inf
    s = s[(s.imag > 0) & (-s.real < max_damping * np.abs(s))]  # damping below max_damping
    out = []
    for w0, a in zip(s.imag, s.real):
        w = w0 + (-a) * np.linspace(-widths, widths, n_per)
        w = w[(w > 0) & (w <= top)]
        if w.size >= 3:
            out.append(w)
    return out


def weight_crossover_rad_s(problem) -> float:
    """Lowest frequency (rad/s) where ``|W_PD| = |W_MD|``: roughly where Q must roll off.

    Falls back to the geometric mean of the problem's corner frequencies when the weights
    do not cross.
    """
    lo, hi = band_rad_s(problem, margin_decades=0.0)
    w = log_grid(lo, hi, 2000) if hi > lo else np.array([lo])
    d = np.log(np.abs(freqresp(problem.W_PD, w))) - np.log(np.abs(freqresp(problem.W_MD, w)))
    cross = np.flatnonzero(np.diff(np.sign(d)))
    return float(w[cross[0]]) if cross.size else float(np.sqrt(lo * hi))


def crossover_rad_s(L) -> float | None:
    """Lowest frequency (rad/s) where ``|L(j omega)| = 1``, or None if it never crosses."""
    f = characteristic_frequencies(L)
    lo, hi = (f.min() / 1e3, f.max() * 1e3) if f.size else (1e-3, 1e3)
    w = log_grid(lo, hi, 4000)
    mag = np.abs(freqresp(L, w))
    i = np.flatnonzero(np.diff(np.sign(mag - 1.0)))
    if not i.size:
        return None
    # log-linear interpolation between the two grid points around the crossing
    a, b = i[0], i[0] + 1
    la, lb = np.log(mag[a]), np.log(mag[b])
    t = la / (la - lb) if la != lb else 0.0
    return float(np.exp(np.log(w[a]) + t * (np.log(w[b]) - np.log(w[a]))))
