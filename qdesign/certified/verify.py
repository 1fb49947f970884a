"""Certification: stability first, then a certificate of each cost, or a label saying why not.

A cost's value is *certified* when it is

* ``exact``: the H-infinity norm of the cost's LTI system by slycot's ``ab13dd`` (continuous
  Q), consistent with an independent dense grid;
* ``bound``: a rigorous upper bound of the supremum: over ``[0, Nyquist]`` for a discrete Q
  against the continuous weights (:mod:`qdesign.certified.bound_discrete`), or, where ab13dd
  misreads a
  large continuous system, the exact norm of a balanced truncation plus twice the truncated
  Hankel singular values, or else a level the Hamiltonian test shows the norm below;
* ``data``: the exact value at the measured frequencies, where a measured cost is defined.

When ab13dd fails or reads below the grid and neither second method settles it, the refined
grid peak is reported with method ``grid``: a *lower* bound of the truth, never called
certified.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np

from ..core.certificate import CERTIFIED_METHODS, Certificate, max_pole_real, unstable_certificate
from ..core.discrete import sos_system, unit_circle_poles
from ..core.errors import DependencyError, ProblemError
from ..core.grid import band_rad_s, log_grid, mode_windows, refine, system_grid
from ..core.heavy import ct, load, sla, slycot
from ..core.lti import balance, freqresp, is_stable, ss_response
from ..core.options import CertifyOptions, options_of
from ..core.threads import blas_threads
from ..problem import as_problem
from ..problem.costs import costs_for, sampled_plant_sys
from ..problem.measurement import nyquist_refusal
from .bound_discrete import certify_discrete

__all__ = ["loop_grid", 
    "require_slycot",
    "Certificate",
    "hinf_norm",
    "cost_systems",
    "grid_costs",
    "certify",
    "asymptotic_bounds",
    "gamma_lower_bound",
    "CERTIFIED_METHODS",
]

# relative margin every exact norm is rounded up by (see hinf_norm)
EXACT_MARGIN = 1e-8


def require_slycot() -> None:
    """Raise :class:`DependencyError` unless slycot imports (hinfsyn and exact norms need it)."""
    try:
        load(slycot)
    except Exception as exc:  # ImportError, or a broken binary raising OSError
        raise DependencyError(
            f"slycot is required for hinfsyn and exact H-inf norms but failed to import ({exc}); "
            "install it with 'pip install slycot'"
        ) from None


def _gain_on(sys, omega) -> np.ndarray:
    """Largest singular value (2-norm of the output vector for one input) on ``omega``."""
    sys = ct.ss(sys)
    x = 1j * omega if not ct.isdtime(sys, strict=True) else np.exp(1j * omega * sys.dt)
    resp = ss_response(sys, x)
    if sys.ninputs == 1:
        return np.sqrt(np.sum(np.abs(resp[:, 0, :]) ** 2, axis=0))
    return np.array([np.linalg.norm(resp[:, :, k], 2) for k in range(resp.shape[2])])


def _linfnorm(sys, tol):
    """``(peak, omega_peak, failure_text)`` from slycot's ab13dd, retried balanced once."""
    failure = ""
    for candidate in (sys, balance(sys)):
        try:
            peak, fpeak = ct.linfnorm(candidate, tol=tol)
        except Exception as exc:  # noqa: BLE001 - slycot raises its own error types
            failure = failure or " ".join(str(exc).split())
            continue
        if np.isfinite(peak):
            return float(peak), float(fpeak), ""
        failure = failure or f"ab13dd returned {peak} for a stable system"
    return None, np.nan, failure


def _refined_peak(gain, omega, w_pk):
    """The grid peak refined twice around ``w_pk``."""
    w = np.asarray(omega, float)
    g = gain(w)
    for width in (0.05, 0.002):
        w = refine(w, [w_pk], width_decades=width, n=201)
        g = gain(w)
        w_pk = float(w[int(np.argmax(g))])
    return float(np.max(g)), w_pk


def _local_peaks(omega, g, rtol: float) -> np.ndarray:
    """Frequencies of the grid's local maxima within ``rtol`` of its largest value."""
    if g.size < 3:
        return np.zeros(0)
    top = float(np.max(g))
    inner = np.flatnonzero((g[1:-1] >= g[:-2]) & (g[1:-1] >= g[2:])) + 1
    inner = inner[g[inner] >= top * (1.0 - rtol)]
    return omega[inner[np.argsort(g[inner])[::-1][:10]]]


def hinf_norm(sys, omega=None, *, grid_gain=None, options: CertifyOptions | None = None
              ) -> Certificate:
    """Certified H-infinity norm of a stable continuous LTI system, with a grid value beside it.

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        Single-input system (one or more outputs), continuous or discrete.
    omega : array_like, optional
        Grid (rad/s) for the independent grid value; default: the system's corners, two
        decades beyond, refined around the exact peak.
    grid_gain : callable, optional
        ``grid_gain(omega) -> gains``, an independent evaluation of the same system on a grid
        (default: its state-space frequency response).
    options : CertifyOptions, optional

    Returns
    -------
    Certificate
        ``stable=False`` and ``norm=None`` for an unstable system. The grid holds the
        system's lightly damped modes (:func:`qdesign.core.grid.mode_windows`) and every local peak
        near its top refined. Where the grid exceeds ab13dd's value by more than
        :data:`EXACT_MARGIN`, ab13dd is read again at tol 1e-12 (as given and balanced); if
        that still reads low, the Hamiltonian test bounds the norm, failing that a balanced
        truncation read to the same margin, failing that the Hamiltonian test at a level
        1e-5 above the grid (``method="bound"``).
        Where ab13dd fails (after a retry on a balanced realisation) or reads below the grid
        and no second method decides, ``method="grid"``: the refined grid peak, a lower
        bound of the norm, not certified.

    Examples
    --------
    >>> import control as ct
    >>> c = hinf_norm(ct.tf([1.0], [1.0, 0.2, 1.0]))
    >>> round(c.norm, 4), c.method, c.certified
    (5.0252, 'exact', True)
    """
    require_slycot()
    opt = options or CertifyOptions()
    # scaled by gebal first (powers of two: the same transfer function, exactly). A series of
    # filters with gains 1e8 apart (F_y = Q_d (z^-d P_nd)^-1 at 26 kHz times P_d) has entries
    # of 1e8, where both ab13dd and the grid's resolvents lose digits: the grid read 1.45e-6
    # at 60 Hz where the realisation's exact value (Arb, 300 bits) is 6.2e-5, and ab13dd 3e-4
    # below the norm; scaled, both agree with the exact value to 1e-8
    sys = balance(ct.ss(sys))
    mpr = max_pole_real(sys)
    if not is_stable(sys):
        return Certificate(False, None, None, None, None, "exact", mpr)
    if sys.nstates == 0:
        val = float(np.linalg.norm(sys.D, 2))
        return Certificate(True, val, None, val, 0.0, "exact", mpr)
    peak, fpeak, failure = _linfnorm(sys, opt.norm_tol)
    if omega is None:
        # a log grid misses a lightly damped mode's peak, the one ab13dd can miss too
        omega = np.concatenate([system_grid(sys, opt.grid_points),
                                *mode_windows(sys, n_per=21, max_damping=0.05)])
    if np.isfinite(fpeak) and fpeak > 0:
        omega = refine(omega, [fpeak])
    gain = grid_gain or (lambda w: _gain_on(sys, w))
    omega = np.unique(np.asarray(omega, float))
    g = gain(omega)
    # and every local peak of the grid near the top refined, not only ab13dd's (the gain is
    # evaluated at the added points only: on a 10-plant loop the grid is most of the cost)
    tops = _local_peaks(omega, g, 1e-3)
    if tops.size:
        extra = np.setdiff1d(refine(np.zeros(0), tops, width_decades=0.002, n=21), omega)
        if extra.size:
            g = np.concatenate([g, gain(extra)])
            omega = np.concatenate([omega, extra])
            order = np.argsort(omega)
            omega, g = omega[order], g[order]
    grid = float(np.max(g))
    # the DC and (continuous) infinite-frequency gains are part of the supremum too
    grid = max(grid, float(np.max(gain(np.array([0.0])))))
    if not ct.isdtime(sys, strict=True):
        grid = max(grid, float(np.linalg.norm(sys.D, 2)))

    def consistent(p):
        return p is not None and grid <= p * (1.0 + opt.grid_excess_rtol) + 1e-12

    if not failure and not consistent(peak):
        # ab13dd loses accuracy on some ill-conditioned realisations: retry tighter, balanced
        first = peak
        retry, fretry, _ = _linfnorm(balance(sys), min(opt.norm_tol, 1e-13))
        if consistent(retry):
            peak, fpeak = retry, fretry
        else:
            why = f"ab13dd read {first:.9g} below the grid value"
            bound = _truncation_bound(sys, grid, opt, consistent)
            if bound is not None:
                return _bound_certificate(bound, grid, mpr, why)
            w = np.asarray(omega, float)
            refined, w_pk = _refined_peak(gain, w, float(w[int(np.argmax(gain(w)))]))
            ham = _hamiltonian_bound(sys, max(refined, grid), w_pk, opt, gain)
            if ham is not None:
                return _hamiltonian_certificate(ham, grid, mpr, why)
            return Certificate(True, refined, w_pk, grid, 0.0, "grid", mpr,
                               f"slycot ab13dd gave {first:.9g} (retry {retry}) below the grid "
                               f"value {refined:.9g}: the refined grid peak is reported, a "
                               "lower bound of the norm, not certified")
    if failure:
        bound = _truncation_bound(sys, grid, opt, consistent)
        if bound is not None:
            return _bound_certificate(bound, grid, mpr, f"ab13dd failed ({failure})")
        w = np.asarray(omega, float)
        refined, w_pk = _refined_peak(gain, w, float(w[int(np.argmax(gain(w)))]))
        ham = _hamiltonian_bound(sys, max(refined, grid), w_pk, opt, gain)
        if ham is not None:
            return _hamiltonian_certificate(ham, grid, mpr, f"ab13dd failed ({failure})")
        return Certificate(True, refined, w_pk, grid, 0.0, "grid", mpr,
                           f"slycot ab13dd failed ({failure}), also on a balanced realisation: "
                           "the refined grid peak is reported, a lower bound of the norm, not "
                           "certified")
    # the supremum is at least any grid value: keep the larger of the two (rounding-level);
    # then round up: ab13dd's value of an ill-conditioned realisation can sit a few 1e-9
    # below the norm evaluated in 256-bit arithmetic (the nehari Q's eq. (31) did), and a
    # certified number must be an upper bound
    if grid > peak * (1.0 + EXACT_MARGIN):
        # ab13dd below a point evaluation by more than the margin it is rounded up by: at
        # tol 1e-10 it read 5.051066 for the Nehari Q's flat eq. (35), 5.051094 (issue #30).
        # Read again at 1e-12, as given and balanced; failing that, the Hamiltonian test
        why = f"ab13dd read {peak:.9g}, {grid / peak - 1:.1e} below the grid"
        tight = _tight_reading(sys)
        if tight is not None and grid <= tight[0] * (1.0 + EXACT_MARGIN):
            peak, fpeak = max(peak, tight[0]), tight[1]
        else:
            w = np.asarray(omega, float)
            refined, w_pk = _refined_peak(gain, w, float(w[int(np.argmax(gain(w)))]))
            # H as it is, then balanced: each decides cases the other leaves undecided (the
            # balanced rounding estimate is tighter, and too tight for a crossing just above
            # sigma_max(D), whose eigenvalue is computed 5e-6 off the axis)
            for tol in (1e-9, 1e-7, 1e-6):
                for balanced in (False, True):
                    ham = _hamiltonian_bound(sys, max(refined, grid), w_pk, opt, gain, tol=tol,
                                             balanced=balanced)
                    if ham is not None:
                        return _hamiltonian_certificate(ham, grid, mpr, why)
            # a large non-minimal realisation (eq. (35) of an order-128 poles Q: 513 states,
            # ||H|| 2.5e14, so 100 eps ||H|| counts 282 eigenvalues as on the axis) leaves the
            # Hamiltonian test undecided; its balanced truncation (order 96, tail 9e-13) reads
            # consistently, now to the margin the full reading missed (seen on a Zen 5 EPYC)
            bound = _truncation_bound(
                sys, grid, opt, lambda p: p is not None and grid <= p * (1.0 + EXACT_MARGIN))
            if bound is not None:
                return _bound_certificate(bound, grid, mpr, why)
            # last, a looser level: a norm 2e-8 above sigma_max(D) = 0.5 on a 129-state eq.
            # (29) (rd1_lag, order-128 poles Q) has its slow eigenvalues within the rounding
            # estimate of the axis at 1e-6 above D, none at 1e-5: a bound 1e-5 above the grid
            ham = _hamiltonian_bound(sys, max(refined, grid), w_pk, opt, gain, tol=1e-5,
                                     balanced=True)
            if ham is not None:
                return _hamiltonian_certificate(ham, grid, mpr, why)
            return Certificate(True, max(refined, grid), w_pk, grid, 0.0, "grid", mpr,
                               f"{why}, also at tol 1e-12, and neither the Hamiltonian test "
                               "nor a balanced truncation decides: the refined grid peak is "
                               "reported, a lower bound of the norm, not certified")
    peak = max(peak, grid) * (1.0 + max(opt.norm_tol, EXACT_MARGIN))
    gap = (peak - grid) / peak if peak > 0 else 0.0
    return Certificate(True, peak, fpeak if np.isfinite(fpeak) else None, grid, gap, "exact",
                       mpr)


def _truncation_bound(sys, grid, opt, consistent):
    """``(bound, omega_peak, order, tail)`` of ``||sys||`` through balanced truncation, or None.

    ab13dd misreads some large, ill-conditioned realisations (a 264-state eq. (31) system of an
    order-128 design read 0.05% below its own frequency response), and a balanced realisation
    of the same order does not help. A balanced truncation ``S_r`` (slycot's ``ab09ad``,
    square-root method, so the Hankel singular values come from Cholesky factors, unlike
    python-control's ``hsvd``, which returned complex values on that system) obeys
    ``||S - S_r|| <= 2 sum of the truncated Hankel singular values`` (Glover 1984), so
    ``||S|| <= ||S_r|| + 2 sum(tail)``: a rigorous upper bound once ab13dd reads ``S_r``
    consistently with the grid. The order is the smallest whose tail is within
    ``opt.norm_tol`` of the grid value.
    """
    if sys.ninputs == 0 or sys.noutputs == 0 or sys.nstates < 2:
        return None
    n, m, p = sys.nstates, sys.ninputs, sys.noutputs
    # discrete balanced truncation obeys the same bound (Al-Saggaf and Franklin 1987)
    dico = "D" if ct.isdtime(sys, strict=True) else "C"

    try:
        with warnings.catch_warnings():  # "order greater than a minimal realisation": expected
            warnings.simplefilter("ignore")
            *_, hsv = slycot.ab09ad(dico, "B", "S", n, m, p, sys.A, sys.B, sys.C, nr=n)
        hsv = np.sort(np.abs(np.asarray(hsv, float)))[::-1]
        tails = 2.0 * np.concatenate([np.cumsum(hsv[::-1])[::-1], [0.0]])
        budget = max(grid, 1e-300) * opt.norm_tol
        r = int(np.flatnonzero(tails <= budget)[0])
        if r >= n:
            return None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            nr, Ar, Br, Cr, _ = slycot.ab09ad(dico, "B", "S", n, m, p, sys.A, sys.B, sys.C, nr=r)
    except Exception:  # noqa: BLE001 - slycot's own error types: no bound, the grid stays
        return None
    tail = float(tails[nr])  # ab09ad may return fewer states (the minimal order)
    red = ct.ss(Ar[:nr, :nr], Br[:nr, :], Cr[:, :nr], sys.D, sys.dt)
    peak, fpeak, failure = _linfnorm(red, opt.norm_tol)
    if failure or peak is None or not consistent(peak + tail):
        return None
    return peak + tail, fpeak, int(nr), tail


def _tight_reading(sys):
    """The larger of ab13dd's readings at tol 1e-12, as given and balanced.

    ``(peak, omega_peak)``, or None when neither is finite.
    """
    best = None
    for candidate in (sys, balance(sys)):
        try:
            peak, fpeak = ct.linfnorm(candidate, tol=1e-12)
        except Exception:  # noqa: BLE001 - slycot raises its own error types
            continue
        if np.isfinite(peak) and (best is None or peak > best[0]):
            best = (float(peak), float(fpeak))
    return best


def _hamiltonian_bound(sys, lo, w_lo, opt, gain, max_rounds: int = 40, tol=None,
                       balanced: bool = False):
    """``(bound, omega)``: an upper bound of ``||sys||`` by the Hamiltonian test, or None.

    The second method where ab13dd and the grid disagree and the balanced truncation does
    not settle it. For a stable continuous system and ``g > sigma_max(D)``, ``g`` is a
    singular value of ``G(j w)`` at some ``w`` exactly when the Hamiltonian

        H(g) = [[A + B R^-1 D' C, B R^-1 B'], [-C' (I + D R^-1 D') C, -(A + B R^-1 D' C)']]

    (``R = g^2 I - D' D``) has the eigenvalue ``j w`` (Boyd, Balakrishnan and Kabamba 1989).
    Starting from the largest gain known, ``lo``, the level ``g = lo (1 + tol)`` is tested:
    no eigenvalue near the imaginary axis means ``||G|| < g``, the bound; eigenvalues there
    give the frequencies where the gain reaches ``g``, and the gain at them and between them
    (Bruinsma and Steinbuch 1990) is the new ``lo``. An eigenvalue counts as imaginary within
    its rounding (``100 eps ||H||``) or ``1e-8 |lambda|``; a level is accepted only if the gain
    at every eigenvalue's frequency, around and between them, stays below it. When the
    rounds stop finding a larger gain the test cannot decide and returns None.
    """
    if ct.isdtime(sys, strict=True):
        # in z through s = (z - 1)/(z + 1): the unit circle onto the imaginary axis
        # (theta = 2 atan(w)), the same norm; the gains checked are still those of sys
        dt = float(sys.dt)
        mapped = _hamiltonian_bound(_bilinear_ss(sys), lo, math.tan(0.5 * w_lo * dt), opt,
                                    lambda w: gain(2.0 * np.arctan(w) / dt), max_rounds, tol,
                                    balanced)
        return None if mapped is None else (mapped[0], 2.0 * math.atan(mapped[1]) / dt)
    A, B, C, D = (np.asarray(x, float) for x in (sys.A, sys.B, sys.C, sys.D))
    tol = max(opt.norm_tol, 1e-9) if tol is None else tol
    d_norm = float(np.linalg.norm(D, 2))
    lo = max(float(lo), d_norm * (1 + 1e-12), 1e-300)
    w_best = w_lo
    for _ in range(max_rounds):
        # a level just above sigma_max(D) makes R nearly singular and H's eigenvalues
        # meaningless: there (a norm reached at infinity) the bound is 1e-6 above it
        g = max(lo * (1.0 + tol), d_norm * (1.0 + 1e-6))
        R = g * g * np.eye(D.shape[1]) - D.T @ D
        Ri = np.linalg.inv(R)
        Ah = A + B @ Ri @ D.T @ C
        H = np.block([[Ah, B @ Ri @ B.T],
                      [-C.T @ (np.eye(D.shape[0]) + D @ Ri @ D.T) @ C, -Ah.T]])
        if not np.all(np.isfinite(H)):
            return None
        if balanced:
            # a diagonal similarity in powers of 2 (the same eigenvalues): near sigma_max(D)
            # R^-1 makes ||H|| 1e16, and a rounding of 100 eps ||H|| put every eigenvalue on
            # the axis (rd1_lag's W_T at 0.5000009, D at 0.5); balanced, ||H|| is 2e8
            H, _ = sla.matrix_balance(H, permute=False)
        ev = np.linalg.eigvals(H)
        if not np.all(np.isfinite(ev)):
            return None
        # on the axis within the eigenvalues' rounding (100 eps ||H||) or 1e-8 of |lambda|
        fuzz = np.maximum(1e-8 * np.abs(ev), 100 * np.finfo(float).eps * np.linalg.norm(H, 2))
        ws = np.unique(np.abs(ev[np.abs(ev.real) <= fuzz].imag))
        if ws.size == 0:
            # a check the eigenvalue test cannot fool itself on: the gain at every
            # eigenvalue's frequency, around it and between them stays below g
            near = np.unique(np.abs(ev.imag))
            probe = np.concatenate([near, near * (1 - 1e-3), near * (1 + 1e-3),
                                    0.5 * (near[1:] + near[:-1]), [0.0]])
            if np.max(gain(probe)) > g:
                return None
            return g, w_best
        pts = np.concatenate([ws, 0.5 * (ws[1:] + ws[:-1]), [0.0]])
        vals = gain(pts)
        k = int(np.argmax(vals))
        if vals[k] <= lo * (1.0 + 0.5 * tol):
            return None  # crossings at g, no larger gain between them: undecided
        lo, w_best = float(vals[k]), float(pts[k])
    return None


def _bilinear_ss(sys) -> ct.StateSpace:
    """The continuous ``G_c(s) = G_d((1 + s)/(1 - s))`` of a stable discrete state space.

    ``A_c = (I + A)^-1 (A - I)``, ``B_c = sqrt(2) (I + A)^-1 B``, ``C_c = sqrt(2) C (I + A)^-1``,
    ``D_c = D - C (I + A)^-1 B``: ``G_c(j w) = G_d(e^{j theta})`` with ``theta = 2 atan(w)``,
    so both have the same H-infinity norm. (python-control has no d2c; scipy's
    ``cont2discrete`` goes the other way.) ``I + A`` is invertible: a stable A has no
    eigenvalue at -1, and the realisation is balanced by :func:`hinf_norm` first.
    """
    A, B, C, D = (np.asarray(x, float) for x in (sys.A, sys.B, sys.C, sys.D))
    lu = sla.lu_factor(np.eye(A.shape[0]) + A)
    MB = sla.lu_solve(lu, B)
    CM = sla.lu_solve(lu, C.T, trans=1).T
    return ct.ss(sla.lu_solve(lu, A - np.eye(A.shape[0])), math.sqrt(2.0) * MB,
                 math.sqrt(2.0) * CM, D - C @ MB)


def _hamiltonian_certificate(ham, grid, mpr, why) -> Certificate:
    value, w_pk = ham
    value = max(value, grid) * (1.0 + EXACT_MARGIN)
    return Certificate(True, value, w_pk, grid, (value - grid) / value if value > 0 else 0.0,
                       "bound", mpr, f"{why}: bounded by the Hamiltonian test (no eigenvalue of "
                       "H(gamma) on the imaginary axis at the reported value)")


def _bound_certificate(bound, grid, mpr, why) -> Certificate:
    value, fpeak, order, tail = bound
    value = max(value, grid) * (1.0 + EXACT_MARGIN)  # ab13dd's value of S_r, rounded up
    return Certificate(True, value, fpeak if np.isfinite(fpeak) else None, grid,
                       (value - grid) / value if value > 0 else 0.0, "bound", mpr,
                       f"{why}: bounded as ||S_r|| + 2 sum of the truncated Hankel singular "
                       f"values ({tail:.2e}) with a balanced truncation S_r of order {order}")


def cost_systems(problem, Q) -> dict[str, ct.StateSpace]:
    """The costs of a continuous Q as state-space systems (the registry's ``system`` face)."""
    return {k: c.system(problem, Q) for k, c in costs_for(problem).items()
            if c.components is not None}


def grid_costs(problem, Q, omega, keys=None) -> dict[str, np.ndarray]:
    """Per-point values of the costs on ``omega`` (rad/s) (the registry's grid face).

    A discrete Q is evaluated at ``exp(j omega dt)``, the continuous weights and loop at
    ``j omega``: the same physical frequencies. Measured costs, defined only at their own
    frequencies, are left out.
    """
    omega = np.asarray(omega, float)
    q = freqresp(Q, omega)
    dt = Q.dt if ct.isdtime(Q, strict=True) else None
    return {k: c.on_grid(problem, q, omega, dt) for k, c in costs_for(problem).items()
            if not c.is_data and (keys is None or k in keys)}


def loop_grid(H) -> np.ndarray:
    """The cross-check grid of a sampled loop's norm beside ab13dd's value.

    600 points up to Nyquist (refined at ab13dd's peak by :func:`hinf_norm`) and every
    lightly damped mode of the loop resolved (:func:`qdesign.core.grid.mode_windows`): the
    default grid's resolvents cost 0.4 s on a 40-state loop, and without the modes' own
    points a narrow resonance ab13dd passed over would go unseen.
    """
    nyq = np.pi / H.dt
    grid = np.union1d(log_grid(nyq * 1e-5, nyq, 400), np.linspace(nyq / 200, nyq, 200))
    extra = []
    for w in mode_windows(H):
        # each mode's window (41 points over +-4 half-widths) can miss its peak by 1%; its
        # best point is refined twice (to about 1e-3 of the half-width)
        lo, hi = w[0], w[-1]
        extra.append(w)
        for _ in range(2):
            i = int(np.argmax(_gain_on(H, w)))
            w = np.linspace(max(w[max(i - 1, 0)], lo), min(w[min(i + 1, w.size - 1)], hi), 41)
            extra.append(w)
    grid = np.concatenate([grid, *extra])
    return np.unique(grid[(grid > 0) & (grid <= nyq)])


def _sampled_plant_certificate(problem, Q, cost, Fy, opt) -> Certificate:
    """A ``[[plants]]`` condition of a Q that runs in z: ``m ||Delta_d Q_d||``, exactly.

    ``Delta_d Q_d = (z^-D P_d / G - 1) Q_d = z^-D P_d F_y - Q_d`` with ``F_y = Q_d G^-1`` the
    DOB's measurement filter (``G = z^-d P_nd``): both terms stable, so the condition is the
    exact H-infinity norm of a stable discrete system, where ``G^-1`` alone may be unstable
    (a sampling zero outside the unit circle, carried by Q_d). Without ``F_y`` the value is
    the grid's (not certified).
    """
    if Fy is None:
        omega = np.linspace(np.pi / Q.dt / 4000, np.pi / Q.dt, 4000)
        vals = cost.on_grid(problem, freqresp(Q, omega), omega, Q.dt)
        i = int(np.argmax(vals))
        return Certificate(True, float(vals[i]), float(omega[i]), float(vals[i]), None, "grid",
                           max_pole_real(Q), "the sampled loop's Delta_d Q_d on a grid: the "
                           "DOB's measurement filter was not given")
    Pd = sampled_plant_sys(problem, cost.plant, Q.dt)
    cancelled = _cancelled_on_circle(problem, cost.plant, Fy, Pd, Q.dt) \
        if isinstance(Fy, np.ndarray) else None
    if cancelled is not None:
        Fy, Pd, hidden = cancelled
        H = ct.ss(ct.series(Fy, Pd)) - ct.ss(Q)
    else:
        Fy = sos_system(Fy, Q.dt) if isinstance(Fy, np.ndarray) else ct.ss(Fy)
        H = ct.ss(ct.series(Fy, Pd)) - ct.ss(Q)
        H, hidden = _without_hidden_modes(H)
    c = hinf_norm(H * cost.margin, loop_grid(H), options=opt)
    note = ("in the sampled loop: ||Delta_d Q_d|| = ||z^-D P_d F_y - Q_d||, "
            + ("exact" if c.method == "exact" else c.method)
            + " (the ZOH of the plant, the loop's delay and sensor against the DOB's model "
            "z^-d P_nd)")
    if c.note:  # how the norm was bounded, or why it is a grid value
        note += f"; {c.note}"
    if hidden:
        note += (f"; {hidden} mode(s) of z^-D P_d on or outside the unit circle that F_y's "
                 "zeros cancel (the DOB's model has them too) removed from the realisation")
    elif not c.stable:
        note += ("; Delta_d Q_d has a pole on or outside the unit circle that Q_d does not "
                 "cancel: the plant's small-gain condition cannot hold")
    return dataclasses.replace(c, note=note, max_pole_real=max_pole_real(Q))


def _cancelled_on_circle(problem, plant, sections, Pd, dt):
    """``(F_y', P_d', m)``: a factor on the unit circle divided out of F_y and P_d.

    The factor is ``prod (1 - r z^-1)`` over the ``m`` unit-circle poles ``r`` the plant
    shares with the DOB's model; None when there is none or a section does not hold it.

    The cascade holds those roots exactly (:func:`qdesign.core.discrete.sos_of` with
    ``exact_zeros``); realised in series with ``P_d`` they cancel only to the square root of
    rounding (a double integrator's residue 5e-9 of the realisation's scale, a genuine pole's
    5e-6: no threshold tells them apart), so the factor goes before the product is formed.
    """
    shared, model = [], list(unit_circle_poles(problem.plant, dt))
    for r in unit_circle_poles(plant, dt):
        j = next((i for i, x in enumerate(model) if abs(x - r) <= 1e-12), None)
        if j is not None:
            shared.append(model.pop(j))
    shared = [r for r in shared if r.imag >= 0]  # a complex pair once, as its quadratic
    if not shared:
        return None
    sos = np.array(sections, float, copy=True)
    u = np.ones(1)  # prod f(z^-1), ascending in z^-1
    P = np.polynomial.polynomial
    for r in shared:
        f = [1.0, -1.0 * r.real] if r.imag == 0 else [1.0, -2 * r.real, abs(r) ** 2]
        for row in sos:  # the numerator b0 + b1 x + b2 x^2 in x = z^-1
            q, rem = P.polydiv(row[:3], f)
            if np.all(np.abs(rem) <= 1e-12 * np.abs(row[:3]).max()):
                row[:3] = np.concatenate([q, np.zeros(3 - q.size)])
                break
        else:
            return None
        u = P.polymul(u, f)
    # P_d u(z^-1): the FIR's zeros meet P_d's poles with nothing else near them (its own
    # poles at 0), so the split of the unit-circle modes is well conditioned (residues 1e-16)
    fir = ct.tf(u, np.concatenate([[1.0], np.zeros(u.size - 1)]), dt)
    Pu, removed = _without_hidden_modes(ct.ss(ct.series(ct.ss(fir), Pd)))
    if removed != u.size - 1:
        return None
    return sos_system(sos, dt), Pu, removed


# the modes of H on or outside the unit circle are dropped only when their residues (the Markov
# parameters of that part) are below this, relative to ||B|| ||C|| of the realisation: rounding
# (1e-15 on the double integrator's cancelled integrators; 1e-6 where ZOH(Q P_n^-1) leaves
# one of them: a pole the transfer function has)
HIDDEN_RTOL = 1e-10


def _without_hidden_modes(H):
    """``(H', removed)``: ``H`` without the unit-circle modes its transfer function lacks.

    Else ``(H, 0)``: the modes are dropped only when their residues are rounding.

    ``z^-D P_d F_y`` of a plant with integrators realises ``P_d``'s poles at ``z = 1``, which
    ``F_y``'s zeros (those of the DOB's model ``P_nd``) cancel: the transfer function is
    stable, its series realisation is not, and the exact norm refuses it. python-control's
    ``minreal`` (slycot ``tb01pd``) keeps them (a double pole cancels only to the square root
    of rounding, as the zeros split), so the modes are split off instead: an ordered real
    Schur form and a Sylvester equation give ``H = H_s + H_u`` with ``H_u`` the part on or
    outside the circle; it is dropped when its Markov parameters are at most
    :data:`HIDDEN_RTOL` of ``||B|| ||C||`` in those coordinates (exactly zero for the transfer
    function without those poles).
    """
    if is_stable(H):
        return H, 0
    A, B, C, D = (np.asarray(x, float) for x in (H.A, H.B, H.C, H.D))
    S, U, sdim = sla.schur(A, output="real", sort=lambda re, im: np.hypot(re, im) < 1 - 1e-9)
    Bt, Ct = U.T @ B, C @ U
    A11, A12, A22 = S[:sdim, :sdim], S[:sdim, sdim:], S[sdim:, sdim:]
    X = sla.solve_sylvester(A11, -A22, -A12)  # [[I, X], [0, I]] block-diagonalises S
    Bs, Cs = Bt[:sdim] - X @ Bt[sdim:], Ct[:, :sdim]
    Bu, Cu = Bt[sdim:], Ct[:, sdim:] + Cs @ X
    residue = max(abs((Cu @ np.linalg.matrix_power(A22, k) @ Bu).item())
                  for k in range(A22.shape[0]))
    scale = float(np.linalg.norm(np.vstack([Bs, Bu])) * np.linalg.norm(np.hstack([Cs, Cu])))
    if residue <= HIDDEN_RTOL * scale:
        return ct.ss(A11, Bs, Cs, D, H.dt), A22.shape[0]
    return H, 0


def _data_certificate(problem, Q, cost) -> Certificate:
    """A measured cost: exact at its points (those below Nyquist for a discrete Q)."""
    discrete = ct.isdtime(Q, strict=True)
    omega, m = cost.points(problem, Q.dt if discrete else None)
    note = ""
    if discrete:
        keep = omega <= np.pi / Q.dt
        reach = float(omega[keep].max() / (np.pi / Q.dt)) if np.any(keep) else 0.0
        note = (f"judged in the sampled loop (the ZOH and the loop's delays on the data, the "
                f"controller as it runs) at the measured points, which reach {reach:.0%} of "
                "Nyquist; between the last one and Nyquist nothing is measured (P_n is "
                "assumed there)")
        if not np.all(keep):
            note += f"; {int(np.sum(~keep))} measured points above Nyquist are left out"
        omega, m = omega[keep], m[keep]
    if omega.size == 0:  # no point to judge on: refused, never a certified 0
        name = cost.key.removeprefix("rs:")
        m = next(x for x in problem.measurements if x.name == name)
        raise ProblemError(nyquist_refusal(m, float(Q.dt)))
    q = freqresp(Q, omega)
    vals = cost.point_values(m, q)
    i = int(np.argmax(vals))
    if cost.point_value is not None:  # the Nyquist condition: its winding and distance
        rel = 1.0 + m * q  # N / N_c: the loop with the DOB against the loop without
        turn = float(np.degrees(np.max(np.abs(np.unwrap(np.angle(rel))))))
        note = "; ".join(filter(None, [note, (
            f"on the data N = 1 + P C + Q Delta turns at most {turn:.4g} deg from the loop "
            f"without the DOB (under 180: it winds around 0 as that loop does), min |N/N_c| = "
            f"{float(np.min(np.abs(rel))):.4g}")]))
    return Certificate(True, float(vals[i]), float(omega[i]), float(vals[i]), 0.0, "data",
                       max_pole_real(Q), note)


def certify(problem, Q, keys=None, *, options: CertifyOptions | None = None,
            sections=None, measurement_filter=None) -> dict[str, Certificate]:
    """Certify every cost of ``Q`` the problem defines (stability first).

    Parameters
    ----------
    problem : Problem
    Q : control.StateSpace
        The Q filter (continuous, or discrete with ``dt``).
    keys : iterable of str, optional
        Which costs (default: every cost of :func:`qdesign.problem.costs.costs_for` with a
        certificate of its own).
    options : CertifyOptions, optional
        Default: the problem's ``[design.certify]``.
    sections : numpy.ndarray, optional
        Second-order sections of the same discrete Q: the bound evaluates the cascade from its
        own coefficients, as it is implemented (:mod:`qdesign.loop.export`).
    measurement_filter : control.StateSpace or numpy.ndarray, optional
        The DOB's ``Q_d (z^-d P_nd)^-1`` beside a discrete Q (the filter it ships,
        :class:`qdesign.core.discrete.DiscreteDOB`), as a state space or as its second-order
        sections: with it each ``[[plants]]`` condition is the exact norm of the sampled
        loop's ``Delta_d Q_d = z^-D P_d F_y - Q_d`` (:func:`_sampled_plant_certificate`);
        without, a grid value.

    Returns
    -------
    dict[str, Certificate]
        An unstable Q gives ``stable=False`` everywhere and no values.
    """
    problem = as_problem(problem)
    opt = options_of(options, CertifyOptions, problem.options.certify)
    Q = _as_siso(Q)
    costs = costs_for(problem)
    if keys is not None:
        keys = [keys] if isinstance(keys, str) else list(keys)
        unknown = [k for k in keys if k not in costs]
        if unknown:
            raise ProblemError(f"certify: {', '.join(map(str, unknown))} is not a cost of this "
                               f"problem; its costs: {', '.join(costs)}")
    keys = [k for k in (keys or costs) if costs[k].certified_by is None]
    discrete = ct.isdtime(Q, strict=True)
    if not is_stable(Q):
        return {k: unstable_certificate(Q, "bound" if discrete else "exact") for k in keys}
    with blas_threads():
        if discrete:
            sampled = [k for k in keys if costs[k].sampled is not None]
            out = certify_discrete(problem, Q, [k for k in keys if not costs[k].is_data
                                                and k not in sampled], opt, sections=sections)
            for k in sampled:
                out[k] = _sampled_plant_certificate(problem, Q, costs[k], measurement_filter,
                                                    opt)
        else:
            omega = system_grid(Q, opt.grid_points, band_rad_s(problem))
            q_on = _memo_response(Q)
            out = {}
            for k in keys:
                c = costs[k]
                if c.is_data:
                    continue
                out[k] = hinf_norm(c.system(problem, Q), omega, options=opt,
                                   grid_gain=lambda w, c=c: c.on_grid(problem, q_on(w), w))
        for k in keys:
            if costs[k].is_data:
                out[k] = _data_certificate(problem, Q, costs[k])
    return {k: out[k] for k in keys}


def _as_siso(Q) -> ct.StateSpace:
    """Q as a SISO state-space system, or a one-line ProblemError saying what it is."""
    if Q is None:
        raise ProblemError("certify: Q is None (a design without a Q has nothing to certify)")
    try:
        Q = ct.ss(Q)
    except Exception as exc:  # noqa: BLE001 - python-control's conversions raise several types
        raise ProblemError(f"certify: Q is not an LTI system ({type(Q).__name__}: "
                           f"{' '.join(str(exc).split())})") from None
    if Q.ninputs != 1 or Q.noutputs != 1:
        raise ProblemError(f"certify: Q must be SISO, got {Q.noutputs} outputs and {Q.ninputs} "
                           "inputs")
    if not all(np.all(np.isfinite(M)) for M in (Q.A, Q.B, Q.C, Q.D)):
        raise ProblemError("certify: Q has a coefficient that is not finite")
    return Q


def _memo_response(Q):
    """``Q(j omega)`` with the last grid remembered (every cost asks for the same grids)."""
    cache = {}

    def q_on(w):
        key = (w.size, float(w[0]) if w.size else 0.0, float(w[-1]) if w.size else 0.0,
               float(w.sum()))
        if key not in cache:
            cache.clear()
            cache[key] = freqresp(Q, w)
        return cache[key]

    return q_on


def asymptotic_bounds(problem, omega=None) -> dict:
    """Simple lower bounds on the eq. (35) cost that hold for every admissible Q.

    Parameters
    ----------
    problem : Problem
    omega : array_like, optional
        Grid for the pointwise bound (default: the problem's band, 4000 points).

    Returns
    -------
    dict
        ``asymptotic``: ``|W_PD(inf)|``, since every admissible Q is strictly proper
        (``Q(inf) = 0``) so that ``|W_PD (1-Q)| -> |W_PD(inf)|``; ``pointwise``:
        ``max_omega |W_PD W_MD| / sqrt(|W_PD|^2 + |W_MD|^2)`` on the grid, the best any
        complex number q can do at each point; ``value``: the larger; ``eq29_asymptotic``:
        the same bound on eq. (29) alone; ``notes``: plain-language consequences.
    """
    if omega is None:
        omega = log_grid(*band_rad_s(problem), 4000)
    omega = np.asarray(omega, float)
    wpd = np.abs(freqresp(problem.W_PD, omega))
    wmd = np.abs(freqresp(problem.W_MD, omega))
    pointwise = float(np.max(wpd * wmd / np.hypot(wpd, wmd)))
    w_inf = float(abs(ct.ss(problem.W_PD).D[0, 0]))
    notes = []
    if w_inf >= 1.0:
        notes.append(
            f"|W_PD(inf)| = {w_inf:.6g} >= 1: any strictly proper Q has ||W_PD (1-Q)|| >= "
            f"{w_inf:.6g}, so eqs. (29) and (34) cannot both be below 1"
        )
    return {"value": max(pointwise, w_inf), "asymptotic": w_inf, "pointwise": pointwise,
            "eq29_asymptotic": w_inf, "notes": notes}


def gamma_lower_bound(problem, omega=None) -> dict:
    """Alias of :func:`asymptotic_bounds` (the sharp bound is :func:`qdesign.lower_bound`)."""
    return asymptotic_bounds(problem, omega)
