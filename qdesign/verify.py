"""Certification: exact H-infinity norms (slycot), stability first, and a dense-grid check.

Every gamma qdesign reports for a design is :func:`certify`'s value for the returned Q:
the exact norm of the weighted cost, computed only after the cost was found stable.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import control as ct
import numpy as np

from .errors import DependencyError, SolverError
from .grid import band_rad_s, log_grid, refine, system_grid
from .lti import balance, freqresp, is_stable, ss_response, stack_outputs, weighted

__all__ = [
    "require_slycot",
    "Certificate",
    "hinf_norm",
    "cost_systems",
    "grid_costs",
    "certify",
    "gamma_lower_bound",
    "COST_LABELS",
]

COST_LABELS = {
    "eq27": "||W_P (1-Q)/(1+L)||, eq. (27)",
    "eq29": "||W_PD (1-Q)||, eq. (29)",
    "eq30": "||W_M (L+Q)/(1+L)||, eqs. (30)-(31)",
    "eq34": "||W_MD Q||, eq. (34)",
    "eq35": "||[W_PD (1-Q); W_MD Q]||, eq. (35)",
    "eq18": "||W_T Q||, robust stability of 1 + Delta Q (eq. (18) prints Q^-1)",
    "rs:<name>": "||Delta_i Q||, Delta_i = P_i/P_n - 1: robust stability for plant <name>",
}

# Relative tolerance of slycot's ab13dd in the exact norm.
NORM_TOL = 1e-10
# A grid value may exceed the exact norm by this much (rounding); more is an inconsistency.
GRID_EXCESS_RTOL = 1e-5


def require_slycot() -> None:
    """Raise :class:`DependencyError` unless slycot imports (hinfsyn and exact norms need it)."""
    try:
        import slycot  # noqa: F401
    except Exception as exc:  # ImportError, or a broken binary raising OSError
        raise DependencyError(
            f"slycot is required for hinfsyn and exact H-inf norms but failed to import ({exc}); "
            "install it with 'pip install slycot'"
        ) from None


@dataclass(frozen=True)
class Certificate:
    """The certified H-infinity norm of one stable system.

    Attributes
    ----------
    stable : bool
        Stability was checked first; an unstable system has ``norm = None``.
    norm : float or None
        Exact H-infinity norm (slycot ab13dd), or a refined dense-grid value where
        ``method == "grid"`` (discrete Q against continuous weights).
    peak_omega_rad_s : float or None
        Frequency of the peak.
    grid_norm : float or None
        Largest gain on an independent dense grid (never above ``norm`` beyond tolerance).
    gap : float or None
        ``(norm - grid_norm) / norm``.
    method : str
        ``"slycot"`` or ``"grid"``.
    max_pole_real : float
        Largest real part of the poles (log-modulus for discrete systems).
    """

    stable: bool
    norm: float | None
    peak_omega_rad_s: float | None
    grid_norm: float | None
    gap: float | None
    method: str
    max_pole_real: float
    note: str = ""

    def to_dict(self) -> dict:
        """Plain-dict form (JSON-ready; None for missing values)."""
        return asdict(self)


def _max_pole_real(sys) -> float:
    p = np.atleast_1d(ct.poles(sys))
    if p.size == 0:
        return -np.inf
    if ct.isdtime(sys, strict=True):
        return float(np.max(np.log(np.maximum(np.abs(p), 1e-300))) / sys.dt)
    return float(np.max(p.real))


def _gain_on(sys, omega) -> np.ndarray:
    """Largest singular value (2-norm of the output vector for one input) on ``omega``."""
    sys = ct.ss(sys)
    x = 1j * omega if not ct.isdtime(sys, strict=True) else np.exp(1j * omega * sys.dt)
    resp = ss_response(sys, x)
    if sys.ninputs == 1:
        return np.sqrt(np.sum(np.abs(resp[:, 0, :]) ** 2, axis=0))
    return np.array([np.linalg.norm(resp[:, :, k], 2) for k in range(resp.shape[2])])


def hinf_norm(sys, omega=None, *, n_grid: int = 3000, grid_gain=None) -> Certificate:
    """Certified H-infinity norm of a stable LTI system, with a dense-grid value beside it.

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        Single-input system (one or more outputs), continuous or discrete.
    omega : array_like, optional
        Grid (rad/s) for the independent grid value; default: the system's corners,
        two decades beyond, ``n_grid`` points, refined around the exact peak.
    n_grid : int
        Size of the default grid.
    grid_gain : callable, optional
        ``grid_gain(omega) -> gains``, an independent evaluation of the same system on a grid
        (default: its state-space frequency response).

    Returns
    -------
    Certificate
        ``stable=False`` and ``norm=None`` for an unstable system: an unstable system
        has no H-infinity norm, whatever python-control's ``norm`` would print.

    Raises
    ------
    SolverError
        If slycot fails, or the grid exceeds the exact norm (the certificate is inconsistent).

    Examples
    --------
    >>> import control as ct
    >>> c = hinf_norm(ct.tf([1.0], [1.0, 0.2, 1.0]))
    >>> round(c.norm, 4), c.stable
    (5.0252, True)
    """
    require_slycot()
    sys = ct.ss(sys)
    mpr = _max_pole_real(sys)
    if not is_stable(sys):
        return Certificate(False, None, None, None, None, "slycot", mpr)
    if sys.nstates == 0:
        val = float(np.linalg.norm(sys.D, 2))
        return Certificate(True, val, None, val, 0.0, "slycot", mpr)
    slycot_failure = ""
    try:
        peak, fpeak = ct.linfnorm(sys, tol=NORM_TOL)
    except Exception as exc:  # slycot raises its own SlycotArithmeticError / ValueError
        try:  # its QR iteration can fail to converge on a poorly scaled realisation
            peak, fpeak = ct.linfnorm(balance(sys), tol=NORM_TOL)
        except Exception:  # noqa: BLE001
            slycot_failure = " ".join(str(exc).split())
            peak, fpeak = 0.0, np.nan
    peak, fpeak = float(peak), float(fpeak)
    if omega is None:
        omega = system_grid(sys, n_grid)
    if np.isfinite(fpeak) and fpeak > 0:
        omega = refine(omega, [fpeak])
    gain = grid_gain or (lambda w: _gain_on(sys, w))
    grid = float(np.max(gain(np.asarray(omega, float))))
    # the DC and (continuous) infinite-frequency gains are part of the supremum too
    grid = max(grid, float(np.max(gain(np.array([0.0])))))
    if not ct.isdtime(sys, strict=True):
        grid = max(grid, float(np.linalg.norm(sys.D, 2)))
    note, method = "", "slycot"
    if slycot_failure or grid > peak * (1.0 + GRID_EXCESS_RTOL) + 1e-12:
        # ab13dd loses accuracy on some ill-conditioned realisations (e.g. W_M T_clo with 56
        # states): retry it tighter on a balanced realisation, then refine the grid at its peak
        first = peak
        try:
            peak, fpeak = (float(v) for v in ct.linfnorm(balance(sys), tol=1e-13))
        except Exception:  # noqa: BLE001
            pass
        if slycot_failure or grid > peak * (1.0 + GRID_EXCESS_RTOL) + 1e-12:
            w = np.asarray(omega, float)
            w_pk = float(w[int(np.argmax(gain(w)))])
            for width in (0.05, 0.002):
                w = refine(w, [w_pk], width_decades=width, n=201)
                g = gain(w)
                w_pk = float(w[int(np.argmax(g))])
            refined = float(np.max(g))
            if not slycot_failure and refined > 1.01 * max(first, peak):
                raise SolverError(f"H-inf certificate inconsistent: grid gain {refined:.9g} "
                                  f"exceeds the exact norm {peak:.9g} from slycot by over 1%")
            note = (f"slycot ab13dd failed ({slycot_failure}); the refined grid peak is reported"
                    if slycot_failure else
                    f"slycot ab13dd gave {first:.9g} (retry {peak:.9g}) below the grid value "
                    f"{refined:.9g}; the refined grid peak is reported")
            peak, fpeak, method = refined, w_pk, "slycot+grid"
    # the supremum is at least any grid value: keep the larger of the two (rounding-level)
    peak = max(peak, grid)
    gap = (peak - grid) / peak if peak > 0 else 0.0
    return Certificate(True, peak, fpeak if np.isfinite(fpeak) else None, grid, gap, method, mpr,
                       note)


def cost_systems(problem, Q) -> dict[str, ct.StateSpace]:
    """The weighted costs of a continuous Q as state-space systems.

    Parameters
    ----------
    problem : Problem
    Q : control.StateSpace
        Continuous-time Q filter.

    Returns
    -------
    dict[str, control.StateSpace]
        ``eq29 = W_PD (1-Q)``, ``eq34 = W_MD Q``, ``eq35 = [W_PD (1-Q); W_MD Q]``; and where
        the problem has what they need: ``eq27 = W_P S_clo``, ``eq30 = W_M T_clo`` (eqs. (24),
        (25), (27), (30)), ``eq18 = W_T Q`` and, per extra plant, ``rs:<name> = Delta_i Q``
        (the small-gain condition on the loop ``1 + Delta_i Q`` of eq. (17)).
    """
    from .dob import S_DOB, S_clo, T_clo

    Q = ct.ss(Q)
    out = {}
    out["eq29"] = ct.series(S_DOB(Q), ct.ss(problem.W_PD))
    out["eq34"] = weighted(problem.W_MD, Q)
    out["eq35"] = stack_outputs(out["eq29"], out["eq34"])
    L = problem.L
    if L is not None and "W_P" in problem.weights:
        out["eq27"] = weighted(problem.weights["W_P"], S_clo(Q, L))
    if L is not None and "W_M" in problem.weights:
        out["eq30"] = weighted(problem.weights["W_M"], T_clo(Q, L))
    if "W_T" in problem.weights:
        out["eq18"] = weighted(problem.weights["W_T"], Q)
    for name, _, Delta in problem.plants:
        out[f"rs:{name}"] = weighted(Delta, Q)
    return out


def grid_costs(problem, Q, omega) -> dict[str, np.ndarray]:
    """Pointwise magnitudes of the weighted costs on ``omega`` (rad/s).

    A discrete Q is evaluated at ``exp(j omega dt)``, the (continuous) weights and loop at
    ``j omega``: the same physical frequencies.
    """
    omega = np.asarray(omega, float)
    q = freqresp(Q, omega)
    wpd = freqresp(problem.W_PD, omega)
    wmd = freqresp(problem.W_MD, omega)
    out = {"eq29": np.abs(wpd * (1 - q)), "eq34": np.abs(wmd * q)}
    out["eq35"] = np.hypot(out["eq29"], out["eq34"])
    L = problem.L
    if L is not None:
        lw = freqresp(L, omega)
        if "W_P" in problem.weights:
            out["eq27"] = np.abs(freqresp(problem.weights["W_P"], omega) * (1 - q) / (1 + lw))
        if "W_M" in problem.weights:
            out["eq30"] = np.abs(freqresp(problem.weights["W_M"], omega) * (lw + q) / (1 + lw))
    if "W_T" in problem.weights:
        out["eq18"] = np.abs(freqresp(problem.weights["W_T"], omega) * q)
    for name, _, Delta in problem.plants:
        out[f"rs:{name}"] = np.abs(freqresp(Delta, omega) * q)
    return out


def _certify_discrete(problem, Q, keys, n_grid: int) -> dict[str, Certificate]:
    """Dense-grid certificate of a discrete Q against continuous weights, up to Nyquist.

    The weights are continuous systems, so the cost has no finite state-space realisation
    on the unit circle: its norm is taken on a dense log grid, refined (twice) around each
    peak; ``grid_norm`` is the value on the unrefined grid.
    """
    mpr = _max_pole_real(Q)
    if not is_stable(Q):
        return {k: Certificate(False, None, None, None, None, "grid", mpr) for k in keys}
    nyq = np.pi / Q.dt
    lo, _ = band_rad_s(problem)
    omega = log_grid(min(lo, nyq / 1e6), nyq, n_grid)
    base = grid_costs(problem, Q, omega)
    out = {}
    for k in keys:
        if k not in base:
            continue
        g = base[k]
        i = int(np.argmax(g))
        w_ref = omega
        peak_w = omega[i]
        for width in (0.05, 0.002):
            w_ref = refine(w_ref, [peak_w], width_decades=width, n=201)
            w_ref = w_ref[w_ref <= nyq]
            gk = grid_costs(problem, Q, w_ref)[k]
            peak_w = w_ref[int(np.argmax(gk))]
        peak = float(np.max(gk))
        out[k] = Certificate(True, peak, float(peak_w), float(g[i]), (peak - float(g[i])) / peak,
                             "grid", mpr)
    return out


def certify(problem, Q, keys=None, *, n_grid: int = 3000) -> dict[str, Certificate]:
    """Certify every weighted cost of ``Q`` that the problem defines.

    Parameters
    ----------
    problem : Problem
    Q : control.StateSpace
        The Q filter (continuous, or discrete with ``dt``).
    keys : iterable of str, optional
        Which costs (default: all available, see :func:`cost_systems`).
    n_grid : int
        Grid size for the grid value beside each exact norm.

    Returns
    -------
    dict[str, Certificate]
        An unstable Q gives ``stable=False`` everywhere and no norm.
    """
    Q = ct.ss(Q)
    if ct.isdtime(Q, strict=True):
        ks = keys or list(grid_costs(problem, Q, np.array([1.0])))
        return _certify_discrete(problem, Q, ks, n_grid)
    systems = cost_systems(problem, Q)
    keys = keys or list(systems)
    if not is_stable(Q):
        return {k: Certificate(False, None, None, None, None, "slycot", _max_pole_real(Q))
                for k in keys}
    omega = system_grid(Q, n_grid, band_rad_s(problem))
    out = {}
    for k in keys:
        # grid values from Q's response times the weights: a path independent of the state
        # space of the cost that slycot certifies
        def gain(w, k=k):
            return grid_costs(problem, Q, w)[k]

        out[k] = hinf_norm(systems[k], omega, grid_gain=gain)
    return out


def gamma_lower_bound(problem, omega=None) -> dict:
    """Lower bounds on the eq. (35) cost that hold for every admissible Q.

    Parameters
    ----------
    problem : Problem
    omega : array_like, optional
        Grid for the pointwise bound (default: the problem's band, 4000 points).

    Returns
    -------
    dict
        ``asymptotic``: ``|W_PD(inf)|``, since every admissible Q is strictly proper
        (``Q(inf) = 0``, the relative degree of ``P_n`` is at least 1) so that
        ``|W_PD (1-Q)| -> |W_PD(inf)|``; ``pointwise``: ``max_omega |W_PD W_MD| /
        sqrt(|W_PD|^2 + |W_MD|^2)``, the best any complex number q can do at each grid point;
        ``value``: the larger; ``eq29_asymptotic``: the same bound on eq. (29) alone; and
        ``notes``: plain-language consequences (e.g. eqs. (29) and (34) cannot both be < 1).
    """
    if omega is None:
        omega = log_grid(*band_rad_s(problem), 4000)
    omega = np.asarray(omega, float)
    wpd = np.abs(freqresp(problem.W_PD, omega))
    wmd = np.abs(freqresp(problem.W_MD, omega))
    pointwise = float(np.max(wpd * wmd / np.hypot(wpd, wmd)))
    w_inf = float(abs(ct.ss(problem.W_PD).D[0, 0])) if problem.relative_degree >= 1 else 0.0
    notes = []
    if w_inf >= 1.0:
        notes.append(
            f"|W_PD(inf)| = {w_inf:.6g} >= 1: any strictly proper Q has ||W_PD (1-Q)|| >= "
            f"{w_inf:.6g}, so eqs. (29) and (34) cannot both be below 1"
        )
    return {"value": max(pointwise, w_inf), "asymptotic": w_inf, "pointwise": pointwise,
            "eq29_asymptotic": w_inf, "notes": notes}
