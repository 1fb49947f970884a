"""From measured frequency responses to a problem: the nominal model and the uncertainty weight.

A servo engineer starts from a sine sweep, not from a transfer function. This module gives
the two models a problem file needs (the analogues of MATLAB's ``tfest`` and ``ucover``):

* :func:`nominal`: ``P_n``, a stable, minimum-phase rational model of the sweeps in the band
  where a low-order model is trusted (below the first resonance), by a Sanathanan-Koerner
  iteration, with an optional pure delay; its relative error per band is reported;
* :func:`cover`: ``W_MD``, a stable, minimum-phase weight whose magnitude covers
  ``|Delta_i(j w)| = |P_i(j w) / P_n(j w) - 1|`` at every measured point of every sweep (and on
  a grid for every extra plant), as tight as its order allows: a convex (quasi-convex, by
  bisection) fit of ``|W|^2`` as a ratio of polynomials in ``w^2``, then a spectral factor;
  the covering is checked point by point on the realised weight;
* :func:`suggest_weights`: ``W_PD`` from the controller's crossover (or the trusted band),
  with ``W_MD`` from the cover, for eq. (35).

Each accepts :class:`qdesign.problem.measurement.Measurement` or ``control.FrequencyResponseData``.
``qdesign init AXIS.toml --from SWEEP.csv`` is the command on top (:mod:`qdesign.initfile`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.errors import ProblemError
from ..core.heavy import ct, optimize, signal
from ..core.lti import freqresp
from .measurement import Measurement, from_frd

__all__ = ["nominal", "cover", "suggest_weights", "trusted_band_hz", "NominalFit", "Cover",
           "as_measurements", "FIT_TOLERANCE", "MAX_ORDER"]

# the default relative error (rms over the fitted band) a nominal model must reach
FIT_TOLERANCE = 0.05
MAX_ORDER = 6
# nominal(max_order=...) beyond this is refused: each order fits every relative degree, and a
# Sanathanan-Koerner fit of 30 poles is no servo model (a huge max_order ran for ever)
MAX_ORDER_LIMIT = 20
# the most integrators nominal() takes out of the data
MAX_INTEGRATORS = 3
# the cover's default order: every order up to it is tried and the tightest kept (a lower one
# where it is about as tight); order 2 was the default, and on a motor bench it stayed 1.18x
# the envelope where order 3 reached 1.04x
DEFAULT_COVER_ORDER = 4
# the largest safety factor a cover may be multiplied by
MAX_COVER_SAFETY = 10.0
# a resonance or antiresonance: a local extremum of |P| standing out by this much (dB)
FEATURE_DB = 3.0
# ... or by this many times the sweep's own scatter (scatter_db), where that is more: a 10%
# noise (0.9 dB) made ripples of 3 dB that were taken for the first resonance
NOISE_SIGMAS = 6.0
# the trusted band ends this factor below the first resonance or antiresonance
BELOW_FEATURE = 3.0
# the cover's tightness is judged against the local maximum of |Delta| over +-1/6 decade
ENVELOPE_DECADES = 1.0 / 6.0
# above this many points (all sweeps together) the cover's LP holds the largest |Delta| per
# 1/COVER_POINTS_PER_DECADE decade: its work is bounded by the band, not by the sweep's density
COVER_THIN_ABOVE = 4000
COVER_POINTS_PER_DECADE = 400


def as_measurements(data) -> list[Measurement]:
    """A list of measurements from a Measurement, an FRD, or a list of either."""
    items = data if isinstance(data, (list, tuple)) else [data]
    out = []
    for i, m in enumerate(items):
        if isinstance(m, Measurement):
            out.append(m)
        elif isinstance(m, ct.FrequencyResponseData):
            out.append(from_frd(f"frd{i}", m))
        else:
            raise ProblemError(f"data[{i}] is a {type(m).__name__}: give a qdesign Measurement "
                               "or a control.FrequencyResponseData")
    if not out:
        raise ProblemError("no measured response given")
    return out


# the largest coherence a fit's weight is computed with (1 would be an infinite weight)
MAX_COHERENCE_WEIGHT = 0.999


def point_weights(m) -> np.ndarray:
    """The fit's weight of each point of a measurement: 1, or from its coherence.

    The relative error of a point measured at coherence ``c`` has a standard deviation
    proportional to ``sqrt(1 - c^2) / c`` (Bendat and Piersol, *Random Data*, ch. 9): the
    weight is its inverse, scaled so that the sweep's largest weight is 1.
    """
    if m.coherence is None:
        return np.ones(m.omega_rad_s.size)
    c = np.clip(np.asarray(m.coherence, float), 1e-3, MAX_COHERENCE_WEIGHT)
    wt = c / np.sqrt(1.0 - c * c)
    return wt / wt.max()


def _stack(ms) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every point of every measurement, sorted by frequency, with its sweep and weight.

    The sweep's index and the fit's weight (:func:`point_weights`) of each point.
    """
    w = np.concatenate([m.omega_rad_s for m in ms])
    p = np.concatenate([m.response for m in ms])
    g = np.concatenate([np.full(m.omega_rad_s.size, i) for i, m in enumerate(ms)])
    k = np.concatenate([point_weights(m) for m in ms])
    order = np.argsort(w, kind="stable")
    return w[order], p[order], g[order], k[order]


def scatter_db(mag_db) -> float:
    """The point-to-point scatter (standard deviation, dB) of a sweep's magnitude.

    From the second differences, ``m[i+1] - 2 m[i] + m[i-1]`` (a smooth response leaves
    little there; white scatter of deviation s gives 6 s^2), by their median absolute
    deviation (a resonance's few points do not move it): ``1.4826 MAD / sqrt(6)``.
    """
    mag_db = np.asarray(mag_db, float)
    if mag_db.size < 5:
        return 0.0
    d2 = mag_db[2:] - 2 * mag_db[1:-1] + mag_db[:-2]
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / np.sqrt(6.0))


def trusted_band_hz(data) -> tuple[float, float]:
    """The band a low-order model is trusted in: to a third of the first resonance.

    The first resonance or antiresonance is the lowest local extremum of ``|P|`` (dB) of
    any sweep standing out by :data:`FEATURE_DB` (``scipy.signal.find_peaks`` prominence),
    or by :data:`NOISE_SIGMAS` times the sweep's own point-to-point scatter where that is
    more (:func:`scatter_db`: a ripple of the noise is not a resonance); without one, the
    whole measured band.
    """
    ms = as_measurements(data)
    lo = min(m.freq_hz[0] for m in ms)
    hi = max(m.freq_hz[-1] for m in ms)
    first = np.inf
    for m in ms:
        mag = 20 * np.log10(np.abs(m.response))
        floor = max(FEATURE_DB, NOISE_SIGMAS * scatter_db(mag))
        for sign in (1.0, -1.0):
            peaks, _ = signal.find_peaks(sign * mag, prominence=floor)
            if peaks.size:
                first = min(first, m.freq_hz[peaks[0]])
    if np.isfinite(first):
        hi = min(hi, first / BELOW_FEATURE)
    if hi <= lo:
        raise ProblemError(f"the first resonance ({first:.4g} Hz) is too close to the lowest "
                           f"measured frequency ({lo:.4g} Hz) to trust a low-order model "
                           "below it; give --band-hz")
    return float(lo), float(hi)


@dataclass(frozen=True)
class NominalFit:
    """A fitted nominal model.

    Attributes
    ----------
    P : control.TransferFunction
        Stable and minimum phase (every pole and zero in the closed left half plane, poles
        at the origin allowed for integrating plants).
    order, rel_degree : int
        Its number of poles and its relative degree.
    band_hz : (float, float)
        The band it was fitted in.
    delay_s : float
        The pure delay fitted beside it (0 without): the data are ``P e^{-s delay_s}``; the
        delay is not in ``P`` (it becomes part of ``Delta``).
    errors : list of dict
        Relative error of ``P`` as written, ``|P_meas / P - 1|`` (the model error ``Delta``
        that W_MD covers; a fitted delay is not in ``P``, so it is in this error), per band:
        ``band_hz``, ``points``, ``rms``, ``max``; the fitted band first (every point the
        fit used), then the data above it.
    tolerance : float
        The rms relative error asked for in the fitted band, each sweep with its own gain
        factor (the gain spread between sweeps is uncertainty, not shape).
    shape_rms : float
        That error.
    explained : bool
        It is within the tolerance.
    """

    P: ct.TransferFunction
    order: int
    rel_degree: int
    band_hz: tuple
    delay_s: float
    errors: list
    tolerance: float
    shape_rms: float
    explained: bool


def _sk(w, p, n, r, iters: int = 40, weights=None):
    """Sanathanan-Koerner iteration: ``N/D`` of ``n`` poles and ``n - r`` zeros.

    Fits ``p`` at ``w`` in relative error, each point times its weight (default 1); ``s``
    scaled by the geometric centre of ``w``. Returns ``(zeros, poles)`` in rad/s (any half
    plane).
    """
    w0 = float(np.exp(np.mean(np.log(w))))
    s = 1j * w / w0
    m = n - r
    base = (1.0 if weights is None else np.asarray(weights, float)) / np.abs(p)
    d_prev = np.ones_like(s)
    for _ in range(iters):
        wt = base / np.abs(d_prev)
        # N(s) - p (D(s) - s^n) = p s^n, D monic: unknowns b_0..b_m, a_0..a_{n-1}
        cols = [s ** j for j in range(m + 1)] + [-p * s ** j for j in range(n)]
        M = np.stack(cols, 1) * wt[:, None]
        rhs = p * s ** n * wt
        A = np.vstack([M.real, M.imag])
        b = np.concatenate([rhs.real, rhs.imag])
        scale = np.linalg.norm(A, axis=0)
        scale[scale == 0] = 1.0
        x = np.linalg.lstsq(A / scale, b, rcond=None)[0] / scale
        den = np.concatenate([[1.0], x[m + 1:][::-1]])
        d_new = np.polyval(den, s)
        done = np.max(np.abs(d_new - d_prev) / np.abs(d_new)) < 1e-10
        d_prev = d_new
        if done:
            break
    num = x[:m + 1][::-1]
    zeros = np.roots(num) * w0 if m > 0 else np.zeros(0, complex)
    return zeros, np.roots(den) * w0


def _left(roots) -> np.ndarray:
    """Roots reflected into the closed left half plane (same magnitude response)."""
    r = np.array(roots, complex)
    right = r.real > 0
    r[right] = -r[right].conj()
    return r


def _model(zeros, poles, w, p) -> ct.TransferFunction:
    """The real-coefficient model with these roots and the gain that fits ``p`` best."""
    num = np.real(np.poly(zeros)) if len(zeros) else np.ones(1)
    den = np.real(np.poly(poles))
    # least squares in relative error, on g / p (not |p|^-2 weights, which overflow)
    r = np.polyval(num, 1j * w) / np.polyval(den, 1j * w) / p
    k = float(np.real(np.sum(np.conj(r))) / np.sum(np.abs(r) ** 2))
    return ct.tf(k * num, den)


def _rel_error(P, w, p, delay) -> np.ndarray:
    return np.abs(freqresp(P, w) * np.exp(-1j * w * delay) / p - 1.0)


def _shape_rms(P, w, p, tau, groups) -> float:
    """The rms relative error once each sweep has its own real gain factor.

    Sweeps of one axis differ in gain (load, temperature, direction): that spread is the
    uncertainty W_MD covers, not a shape the nominal model misses, so the order is chosen on
    this error.
    """
    model = freqresp(P, w) * np.exp(-1j * w * tau)
    err = np.empty(w.size)
    for g in np.unique(groups):
        sel = groups == g
        r = model[sel] / p[sel]
        k = float(np.real(np.sum(r)) / np.sum(np.abs(r) ** 2))  # least squares in rel. error
        err[sel] = np.abs(k * r - 1.0)
    return float(np.sqrt(np.mean(err ** 2)))


def _fit_one(w, p, n, r, delay: bool, groups, weights=None):
    """One (order, relative degree): stable minimum-phase model and delay; shape error."""
    tau = 0.0
    best = None
    for _ in range(6 if delay else 1):
        try:
            zeros, poles = _sk(w, p * np.exp(1j * w * tau), n, r, weights=weights)
        except np.linalg.LinAlgError:  # LAPACK on a degenerate system: no model here
            return best if best is not None else (None, tau, np.inf)
        P = _model(_left(zeros), _left(poles), w, p * np.exp(1j * w * tau))
        rms = _shape_rms(P, w, p, tau, groups)
        if not np.isfinite(rms):
            rms = np.inf  # a degenerate fit (a zero model, an order the data cannot hold)
        if best is None or rms < best[2]:
            best = (P, tau, rms)
        if not delay:
            break
        # the phase a minimum-phase model cannot give is the delay's: -w tau
        excess = np.unwrap(np.angle(p / freqresp(P, w)))
        new = max(0.0, -float(np.sum(w * excess) / np.sum(w ** 2)))
        if abs(new - tau) <= 1e-3 * max(new, 1e-12):
            break
        tau = new
    return best


def nominal(data, *, order: int | None = None, rel_degree: int | None = None,
            band_hz=None, tolerance: float = FIT_TOLERANCE, max_order: int = MAX_ORDER,
            delay: bool = True, best_effort: bool = False, integrators: int = 0) -> NominalFit:
    """A stable, minimum-phase nominal model ``P_n`` of measured responses.

    Parameters
    ----------
    data : Measurement, control.FrequencyResponseData, or a list of them
        Every point of every response is fitted together.
    order : int, optional
        The number of poles; default: the lowest (up to ``max_order``) whose rms relative
        error in the band is within ``tolerance``.
    rel_degree : int, optional
        Poles minus zeros; default: the one of least error at that order.
    band_hz : (float, float), optional
        The band to fit; default :func:`trusted_band_hz` (to a third of the first resonance).
    tolerance : float
        The rms relative error that "explains the data" (default :data:`FIT_TOLERANCE`),
        each sweep with its own gain factor (:attr:`NominalFit.shape_rms`).
    delay : bool
        Fit a pure delay beside the rational model (reported, not in ``P``).
    best_effort : bool
        Where no order explains the band, return the best fit (``explained`` False, its
        error stated) instead of refusing.
    integrators : int
        Poles at the origin the plant has (0 to :data:`MAX_INTEGRATORS`; a position from a
        current, a velocity from a torque): the data times ``(j w)^k`` are fitted, and
        ``order`` and ``rel_degree`` count the rest (the returned ``order`` and
        ``rel_degree`` include the integrators).

    Returns
    -------
    NominalFit

    Raises
    ------
    ProblemError
        Bad arguments, a band with fewer than four points, or (without ``order``) no model
        up to ``max_order`` that explains the band within ``tolerance``.
    """
    ms = as_measurements(data)
    w_all, p_all, g_all, k_all = _stack(ms)
    if isinstance(integrators, bool) or not isinstance(integrators, (int, np.integer)) or \
            not 0 <= integrators <= MAX_INTEGRATORS:
        raise ProblemError(f"integrators must be an integer from 0 to {MAX_INTEGRATORS}, got "
                           f"{integrators!r}")
    k_int = int(integrators)
    if band_hz is None:
        band_hz = trusted_band_hz(ms)
    lo, hi = _band(band_hz)
    if isinstance(max_order, bool) or not isinstance(max_order, (int, np.integer)) or \
            not 1 <= max_order <= MAX_ORDER_LIMIT:
        raise ProblemError(f"max_order must be an integer from 1 to {MAX_ORDER_LIMIT}, got "
                           f"{max_order!r}")
    sel = (w_all >= 2 * np.pi * lo) & (w_all <= 2 * np.pi * hi)
    if sel.sum() < 4:
        raise ProblemError(f"{int(sel.sum())} measured points in {lo:.4g}-{hi:.4g} Hz: a "
                           "model needs at least 4; widen --band-hz")
    for name, v, top in (("order", order, max_order), ("rel_degree", rel_degree, max_order)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer))
                              or not 1 <= v <= top):
            raise ProblemError(f"{name} must be an integer from 1 to {top}, got {v!r}")
    if order is not None and rel_degree is not None and rel_degree > order:
        raise ProblemError(f"rel_degree {rel_degree} exceeds order {order}")
    if not (isinstance(tolerance, (int, float)) and 0 < tolerance < 1):
        raise ProblemError(f"tolerance must be in (0, 1), got {tolerance!r}")
    # the integrators taken out of the data: what is left is fitted (and the errors below
    # are the whole model's, on the data as measured)
    w, p, groups = w_all[sel], p_all[sel] * (1j * w_all[sel]) ** k_int, g_all[sel]
    weights = k_all[sel]
    orders = [int(order)] if order is not None else list(range(1, max_order + 1))
    # rational models first, at every order; a delay only where none explains the band (a
    # delay and a low order otherwise trade for a pole: the order that is there is kept)
    found, tried, by_order = None, [], {}
    for with_delay in ((False, True) if delay else (False,)):
        for n in orders:
            rs = [int(rel_degree)] if rel_degree is not None else list(range(1, n + 1))
            fits = {r: _fit_one(w, p, n, r, with_delay, groups, weights) for r in rs if r <= n}
            if not fits:
                continue
            least = min(f[2] for f in fits.values())
            # of the relative degrees that fit about as well, the highest: physical plants
            # roll off, and the noise decides between the others
            if not np.isfinite(least):
                tried.append((n, least))
                continue
            r = max(r for r, f in fits.items() if f[2] <= max(1.25 * least, least + 1e-12)
                    and (f[2] <= tolerance or f[2] == least))
            P, tau, rms = fits[r]
            tried.append((n, rms))
            if n not in by_order or rms < by_order[n][2]:
                by_order[n] = (P, tau, rms, n, r)
            if found is None or rms < found[2]:
                found = (P, tau, rms, n, r)
            if rms <= tolerance:
                found = (P, tau, rms, n, r)
                break
        if found is not None and found[2] <= tolerance:
            break
    if found is None:
        raise ProblemError(f"no model of up to {max(orders)} poles could be fitted to the data "
                           f"in {lo:.4g}-{hi:.4g} Hz (every fit degenerate); check the sweep's "
                           "units and phase, or give --band-hz")
    if found[2] > tolerance and best_effort:
        # none explains the band: the lowest order about as good as the best (more poles that
        # buy a tenth of the error or half a per cent are noise, not shape)
        least = found[2]
        found = min((f for f in by_order.values() if f[2] <= max(1.1 * least, least + 5e-3)),
                    key=lambda f: f[3])
    P, tau, rms, n, r = found
    if k_int:
        num, den = P.num[0][0], P.den[0][0]
        P = ct.tf(num, np.polymul(den, np.r_[1.0, np.zeros(k_int)]))
        n, r = n + k_int, r + k_int
    explained = rms <= tolerance
    if not explained and order is None and not best_effort:
        best = min(tried, key=lambda t: t[1])
        raise ProblemError(f"no model of up to {max_order} poles explains the data in "
                           f"{lo:.4g}-{hi:.4g} Hz within {tolerance:.0%} rms (best: "
                           f"{best[1]:.1%} with {best[0]}); narrow --band-hz or give --order")
    # the error of P as written, on the very points the fit used (the same mask: a float
    # comparison in Hz dropped a band edge's point), and on every point above the band
    errors = [_band_error(P, w_all, p_all, sel, (lo, hi))]
    above = w_all > w_all[sel].max()
    if np.any(above):
        errors.append(_band_error(P, w_all, p_all, above,
                                  (hi, float(w_all[above].max() / (2 * np.pi)))))
    return NominalFit(P=P, order=n, rel_degree=r, band_hz=(lo, hi), delay_s=tau,
                      errors=errors, tolerance=float(tolerance), shape_rms=rms,
                      explained=explained)


def _band_error(P, w, p, sel, band_hz) -> dict:
    """``|P_meas / P - 1|`` at the points ``sel``: rms and largest (Delta's definition)."""
    e = np.abs(p[sel] / freqresp(P, w[sel]) - 1.0)
    return {"band_hz": (float(band_hz[0]), float(band_hz[1])), "points": int(sel.sum()),
            "rms": float(np.sqrt(np.mean(e ** 2))), "max": float(e.max())}


@dataclass(frozen=True)
class Cover:
    """A weight covering the relative model errors.

    Attributes
    ----------
    W : control.TransferFunction
        Stable and minimum phase, ``|W(j w)| >= |Delta_i(j w)|`` at every point.
    order : int
        Its number of poles (a lower order is returned when it is as tight).
    tightness : float
        ``max |W| / envelope`` over the points, the envelope the local maximum of
        ``|Delta|`` over +-1/6 decade: 1 is a weight on the envelope itself.
    margin : dict
        Per source, ``min |W| / |Delta_i|`` over its points (each >= 1: the covering
        checked point by point).
    band_tightness : list of dict
        ``{"band_hz", "points", "tightness"}`` for each band asked (``cover(bands_hz=...)``):
        ``max |W| / envelope`` over the points in it.
    safety : float
        The factor the weight was multiplied by after the fit (1: the tightest cover).
    """

    W: ct.TransferFunction
    order: int
    tightness: float
    margin: dict = field(default_factory=dict)
    band_tightness: list = field(default_factory=list)
    safety: float = 1.0


def _envelope(w, mag) -> np.ndarray:
    """The maximum of ``mag`` over +-:data:`ENVELOPE_DECADES` of each point (``w`` sorted).

    A sparse table of range maxima: O(n log n), where the direct form was O(n^2) (11 s on a
    100 000-point sweep).
    """
    lw = np.log10(w)
    lo = np.searchsorted(lw, lw - ENVELOPE_DECADES, side="left")
    hi = np.searchsorted(lw, lw + ENVELOPE_DECADES, side="right")  # exclusive
    table = [np.asarray(mag, float)]
    while (1 << len(table)) <= int(np.max(hi - lo)):
        prev, half = table[-1], 1 << (len(table) - 1)
        table.append(np.maximum(prev[:-half], prev[half:]))
    level = np.floor(np.log2(np.maximum(hi - lo, 1))).astype(int)
    out = np.empty(mag.size)
    for j in np.unique(level):
        sel = level == j
        t = table[j]
        out[sel] = np.maximum(t[lo[sel]], t[hi[sel] - (1 << j)])
    return out


def _thin(w, d, per_decade: int | None = None) -> np.ndarray:
    """Indices of the largest ``d`` in each 1/``per_decade`` decade (``w`` sorted).

    The cover's LP needs no more: over so short a band ``|W|`` of order at most
    :data:`MAX_ORDER` is flat to a fraction of a percent, and the realised weight's gain is
    then set on every point (:func:`_realise`), so the covering holds at all of them.
    """
    per_decade = COVER_POINTS_PER_DECADE if per_decade is None else per_decade
    bins = np.floor(np.log10(w) * per_decade).astype(np.int64)
    order = np.lexsort((-d, bins))  # by bin, largest d first
    first = np.concatenate([[True], bins[order][1:] != bins[order][:-1]])
    return np.sort(order[first])


def _spectral_factor(c, k) -> np.ndarray:
    """Left-half-plane roots of ``sum_j c_j x^j`` with ``x = -s^2`` (scaled s)."""
    poly = np.zeros(2 * k + 1)
    for j, cj in enumerate(c):
        poly[2 * k - 2 * j] += cj * (-1) ** j
    poly = np.trim_zeros(poly, "f")
    if poly.size <= 1:
        return np.zeros(0, complex)
    r = np.roots(poly)
    # the roots come in pairs (r, -r); the left one of each (the most negative half)
    return r[np.argsort(r.real)[:r.size // 2]]


def _cover_lp(w, d, env, k, t, ext_decades):
    """One bisection step of the cover: a weight within ``t`` of the envelope, or None.

    Is there ``|W|^2 = A/B`` (degree k in x = (w/w0)^2) with ``d^2 <= A/B <= t env^2`` at
    the points, ``A, B > 0`` on a grid ``ext_decades`` beyond them, ``A/B`` outside the
    data at least the nearest envelope value (the error there is unknown), and the end
    coefficients of ``A`` and ``B`` non-negative (positive at 0 and at infinity)? Returns
    ``(a, b, w0)`` or None.

    An LP solved by HiGHS (simplex): Clarabel's interior point reports these
    ill-conditioned feasibility problems (x spans ten decades) infeasible at random above
    order 2, which makes a higher order look worse; the simplex decides them.
    """
    w0 = float(np.exp(np.mean(np.log(w))))
    wg = np.logspace(np.log10(w[0]) - ext_decades, np.log10(w[-1]) + ext_decades, 400)
    envg = np.exp(np.interp(np.log(wg), np.log(w), np.log(env)))

    def basis(x):  # x^j / (1 + x)^k: the Bernstein form, bounded rows
        return np.stack([x ** j for j in range(k + 1)], 1) / ((1 + x) ** k)[:, None]

    vs, vg = basis((w / w0) ** 2), basis((wg / w0) ** 2)
    zero = np.zeros_like(vg)
    out = (wg > w[-1]) | (wg < w[0])
    near = np.where(wg > w[-1], env[-1], env[0])[out]
    rows = [np.hstack([-vs, (d ** 2)[:, None] * vs]) / (env ** 2)[:, None],   # A >= d^2 B
            np.hstack([vs, -t * (env ** 2)[:, None] * vs]) / (t * env ** 2)[:, None],  # tight
            np.hstack([-vg, zero]) / (envg ** 2)[:, None], np.hstack([zero, -vg]),  # > 0
            np.hstack([-vg[out], (near ** 2)[:, None] * vg[out]]) / (near ** 2)[:, None]]
    a_ub = np.vstack(rows)
    b_ub = np.zeros(a_ub.shape[0])
    # A and B positive with room (1e-6 of their scale): a root of B touching the axis
    # would give W a pole on it
    b_ub[2 * w.size:2 * w.size + 2 * wg.size] = -1e-6
    a_eq = np.concatenate([np.zeros(k + 1), np.ones(k + 1)])[None]
    free = (None, None)
    bounds = [(0, None)] + [free] * (k - 1) + [(0, None)]
    res = optimize.linprog(np.zeros(2 * k + 2), A_ub=a_ub, b_ub=b_ub, A_eq=a_eq,
                           b_eq=[1.0], bounds=bounds + bounds, method="highs")
    return (res.x[:k + 1], res.x[k + 1:], w0) if res.status == 0 else None


def _realise(a, b, k, w0, w, d):
    """The spectral factor of ``A/B``, its gain set so that it covers ``d`` at every point."""
    z, p = _spectral_factor(a, k) * w0, _spectral_factor(b, k) * w0
    if p.size == 0 or np.any(p.real >= -1e-6 * w0) or np.any(z.real >= -1e-6 * w0):
        return None  # not stable and minimum phase with room: not a weight
    W = ct.tf(np.real(np.poly(z)) if z.size else np.ones(1), np.real(np.poly(p)))
    mag = np.abs(freqresp(W, w))
    if not np.all(np.isfinite(mag)) or np.any(mag <= 0):
        return None
    return W * float(np.max(d / mag) * (1.0 + 1e-9))


def cover(data, P_n, order: int = DEFAULT_COVER_ORDER, *, plants=(), ext_decades: float = 2.0,
          safety: float = 1.0, bands_hz=()) -> Cover:
    """A stable, minimum-phase ``W_MD`` with ``|W_MD| >= |P_i / P_n - 1|`` at every point.

    Parameters
    ----------
    data : Measurement, control.FrequencyResponseData, or a list of them
        The measured responses ``P_i``.
    P_n : LTI system
        The nominal model (:func:`nominal`).
    order : int
        The weight's order, 1 to :data:`MAX_ORDER`; a lower order is returned where it is
        as tight (the spectral factor of a high order loses accuracy).
    plants : sequence of LTI systems
        Further plants whose ``|Delta|`` the weight must cover, on a 200-point grid over
        the measured band.
    ext_decades : float
        Decades beyond the data where ``A, B > 0`` is imposed; outside the data the weight
        stays at least at the nearest envelope value (the error there is unknown).
    safety : float
        A factor from 1 to :data:`MAX_COVER_SAFETY` the tightest weight is multiplied by
        (room for what the sweeps did not see).
    bands_hz : sequence of (float, float)
        Bands whose tightness is reported (:attr:`Cover.band_tightness`).

    Returns
    -------
    Cover
        Tightness and the covering margin of each source, checked on the realised weight.

    Raises
    ------
    ProblemError
        A bad order, or no order up to ``order`` gives a covering weight.
    """
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or \
            not 1 <= order <= MAX_ORDER:
        raise ProblemError(f"the cover's order must be an integer from 1 to {MAX_ORDER}, "
                           f"got {order!r}")
    if isinstance(safety, bool) or not isinstance(safety, (int, float)) or \
            not 1.0 <= safety <= MAX_COVER_SAFETY:
        raise ProblemError(f"the cover's safety factor must be a number from 1 to "
                           f"{MAX_COVER_SAFETY:g}, got {safety!r}")
    bands = [_band(b, "bands_hz") for b in bands_hz]
    _continuous_siso(P_n, "P_n")
    plants = [_continuous_siso(P, f"plants[{i}]") for i, P in enumerate(plants)]
    ms = as_measurements(data)
    sources = {m.name: (m.omega_rad_s, np.abs(m.response / freqresp(P_n, m.omega_rad_s) - 1))
               for m in ms}
    w_lo = min(m.omega_rad_s[0] for m in ms)
    w_hi = max(m.omega_rad_s[-1] for m in ms)
    grid = np.logspace(np.log10(w_lo), np.log10(w_hi), 200)
    for i, P in enumerate(plants):
        sources[f"plant{i}"] = (grid, np.abs(freqresp(P, grid) / freqresp(P_n, grid) - 1))
    w = np.concatenate([v[0] for v in sources.values()])
    d = np.concatenate([v[1] for v in sources.values()])
    idx = np.argsort(w, kind="stable")
    w, d = w[idx], np.maximum(d[idx], 1e-12)
    env = _envelope(w, d)
    if w.size > COVER_THIN_ABOVE:  # the LP on the largest error per short band (_thin)
        keep = _thin(w, d)
        w_lp, d_lp, env_lp = w[keep], d[keep], env[keep]
    else:
        w_lp, d_lp, env_lp = w, d, env
    # the LP in the errors' own scale (the cover of c |Delta| is c W): HiGHS takes matrix
    # entries above 1e15 for infinite, and a near-exact sweep (|Delta| ~ 1e-9) put 1e18 there
    unit = float(np.exp(np.mean(np.log(env_lp))))
    d_lp, env_lp = d_lp / unit, env_lp / unit
    best = None
    # a constant weight at the largest error is within this of the envelope: the bisection's
    # upper end, feasible at every order
    top = 1.01 * float(np.max(d) / np.min(env)) ** 2
    for k in range(1, int(order) + 1):
        lo, hi = 1.0, top
        sol = _cover_lp(w_lp, d_lp, env_lp, k, hi, ext_decades)
        if sol is None:
            continue
        # bisect on the LP's feasibility alone, which is monotone in the level: a feasible
        # level whose spectral factor fails the final check is still feasible (moving the
        # lower end up there trapped the search above it: a cover 556x the envelope)
        feasible = [(hi, sol)]
        while hi / lo > 1.01:
            mid = float(np.sqrt(lo * hi))
            sol = _cover_lp(w_lp, d_lp, env_lp, k, mid, ext_decades)
            if sol is None:
                lo = mid
            else:
                hi = mid
                feasible.append((mid, sol))
        # then realise from the tightest feasible level up, and keep the tightest weight that
        # passes the check off the grid
        for _, sol in sorted(feasible, key=lambda t: t[0]):
            W = _realise(*sol[:2], k, sol[2], w, d / unit)
            if W is None:
                continue
            W = W * unit
            tight = float(np.max(np.abs(freqresp(W, w)) / env))
            if best is None or tight < best[1] * (1 - 1e-3):
                best = (W, tight, k)
            break
    if best is None:
        raise ProblemError(f"no weight of order up to {order} covers the model errors")
    W, tight, k = best
    W = W * float(safety)
    ratio = np.abs(freqresp(W, w)) / env
    per_band = []
    for lo_b, hi_b in bands:
        sel = (w >= 2 * np.pi * lo_b * (1 - 1e-12)) & (w <= 2 * np.pi * hi_b * (1 + 1e-12))
        per_band.append({"band_hz": (lo_b, hi_b), "points": int(sel.sum()),
                         "tightness": float(ratio[sel].max()) if sel.any() else None})
    margin = {name: float(np.min(np.abs(freqresp(W, ww)) / np.maximum(dd, 1e-12)))
              for name, (ww, dd) in sources.items()}
    return Cover(W=W, order=k, tightness=float(ratio.max()), margin=margin,
                 band_tightness=per_band, safety=float(safety))


def _continuous_siso(sys, what: str):
    """``sys`` if it is a continuous SISO python-control system, else a ProblemError."""
    if not isinstance(sys, (ct.TransferFunction, ct.StateSpace)):
        raise ProblemError(f"{what} must be a control.TransferFunction or StateSpace, got a "
                           f"{type(sys).__name__}")
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise ProblemError(f"{what} must be single-input single-output")
    if ct.isdtime(sys, strict=True):
        raise ProblemError(f"{what} must be continuous (dt = 0), got dt = {sys.dt}: the fit "
                           "and the weights live at s = j omega")
    return sys


def _band(band_hz, what: str = "band_hz") -> tuple[float, float]:
    try:
        lo, hi = (float(b) for b in band_hz)
    except (TypeError, ValueError):
        raise ProblemError(f"{what} must be two increasing positive frequencies, got "
                           f"{band_hz!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
        raise ProblemError(f"{what} must be two increasing positive frequencies, got "
                           f"{band_hz!r}")
    return lo, hi


def _crossing(sys, w_lo, w_hi, level=1.0) -> float | None:
    """The lowest frequency in [w_lo, w_hi] where |sys| crosses ``level`` (rad/s)."""
    w = np.logspace(np.log10(w_lo), np.log10(w_hi), 2000)
    mag = np.abs(freqresp(sys, w)) - level
    idx = np.nonzero(np.diff(np.sign(mag)))[0]
    if not idx.size:
        return None
    i = int(idx[0])
    gap = lambda lw: float(np.abs(freqresp(sys, np.array([np.exp(lw)]))[0]) - level)  # noqa
    return float(np.exp(optimize.brentq(gap, np.log(w[i]), np.log(w[i + 1]), xtol=1e-13)))


def suggest_weights(P_n, W_MD, *, controller=None, band_hz=None, rejection_db: float = 40.0,
                    w_pd_inf: float = 0.5, bandwidth_hz: float | None = None) -> dict:
    """``W_PD`` for eq. (35) from the loop's bandwidth; ``W_MD`` as given (the cover).

    ``W_PD = w_inf (s + M w_1 / w_inf) / (s + w_1)``: ``M`` (``rejection_db``) below ``w_1``,
    ``w_inf`` (< 1, as every strictly proper Q needs) above; its magnitude crosses 1 near
    ``M w_1``, the DOB bandwidth asked for: the crossover of ``P_n C`` with a controller,
    else the top of the trusted band, and in either case at most a third of the frequency
    where ``|W_MD|`` reaches 1 (there Q must already be small). ``bandwidth_hz`` sets that
    frequency instead (as the engineer asks; kept even above the third, and said so).

    Returns
    -------
    dict
        ``{"W_PD", "W_MD", "bandwidth_rad_s", "why"}``.
    """
    _continuous_siso(P_n, "P_n")
    _continuous_siso(W_MD, "W_MD")
    if controller is not None:
        _continuous_siso(controller, "controller")
    if not 0 < w_pd_inf < 1:
        raise ProblemError(f"w_pd_inf must be in (0, 1), got {w_pd_inf!r}")
    if isinstance(rejection_db, bool) or not isinstance(rejection_db, (int, float)) or \
            not 0 < rejection_db <= 120:
        raise ProblemError(f"rejection_db must be in (0, 120], got {rejection_db!r}")
    if bandwidth_hz is not None and (isinstance(bandwidth_hz, bool) or not isinstance(
            bandwidth_hz, (int, float)) or not 0 < bandwidth_hz < 1e9):
        raise ProblemError(f"bandwidth_hz must be a positive frequency, got {bandwidth_hz!r}")
    M = 10 ** (rejection_db / 20)
    lo_hz, hi_hz = _band(band_hz) if band_hz is not None else (0.1, 1e3)
    span = (2 * np.pi * lo_hz / 100, 2 * np.pi * hi_hz * 100)
    if controller is not None:
        wc = _crossing(ct.tf(P_n) * ct.tf(controller), *span)
        if wc is None:
            raise ProblemError("|P_n C| does not cross 1 near the measured band: no crossover "
                               "to take the DOB bandwidth from")
        why = f"the crossover of P_n C, {wc / (2 * np.pi):.3g} Hz"
    else:
        wc = 2 * np.pi * hi_hz
        why = f"the top of the trusted band, {hi_hz:.3g} Hz"
    wd = _crossing(W_MD, *span)
    if bandwidth_hz is not None:
        wc = 2 * np.pi * float(bandwidth_hz)
        why = f"as asked, {bandwidth_hz:.3g} Hz"
        if wd is not None and wc > wd / 3:
            why += (f", above a third of where |W_MD| reaches 1 ({wd / (2 * np.pi):.3g} Hz): "
                    "Q must be small there already")
    elif wd is not None and wc > wd / 3:
        wc = wd / 3
        why += f", lowered to a third of where |W_MD| reaches 1 ({wd / (2 * np.pi):.3g} Hz)"
    w1 = wc / M
    W_PD = ct.tf([w_pd_inf, M * w1], [1.0, w1])
    return {"W_PD": W_PD, "W_MD": W_MD, "bandwidth_rad_s": float(wc),
            "why": f"W_PD: {rejection_db:g} dB of rejection asked below {w1 / (2 * np.pi):.3g} "
                   f"Hz, |W_PD| = 1 near {wc / (2 * np.pi):.3g} Hz ({why}); "
                   f"|W_PD(inf)| = {w_pd_inf:g}"}
