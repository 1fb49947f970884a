"""The paper's four velocity controllers, in discrete time at the control rate.

* ``zero-type``: the paper's C_v (no integrator), Tustin-discretised.
* ``pid`` and ``pid-i``: tuned here for the same crossover as C_v G_v and comparable phase
  margin (see :func:`tune_pid`), Tustin-discretised.
* ``zero-type+dobc``: C_v plus the DOB of Figs. 3-5 on the nominal plant P_n: the disturbance
  estimate ``d_hat = (Q P_n^-1) y - Q u`` is subtracted from the controller's output. A
  continuous Q is discretised by ZOH, and ``Q P_n^-1`` is formed as ``Q_d P_nd^-1`` with the
  ZOH-discretised ``P_nd`` (its one-sample delay cancels Q_d's), so that the DOB is exact on
  the sampled nominal plant; a discrete design is used as it is.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control as ct
import numpy as np

from ..errors import ProblemError

__all__ = ["Filter", "Controller", "tune_pid", "make_controller", "dob_filters",
           "CONTROLLERS"]

CONTROLLERS = ("pid", "pid-i", "zero-type", "zero-type+dobc")


@dataclass
class Filter:
    """A discrete SISO state-space filter stepped sample by sample."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: float
    x: np.ndarray = field(default=None)

    @classmethod
    def from_lti(cls, sys, dt: float) -> Filter:
        """From a discrete python-control system with sample time ``dt``."""
        sys = ct.ss(sys)
        if not sys.isdtime(strict=True):
            raise ValueError("Filter needs a discrete system")
        if abs(sys.dt - dt) > 1e-12 * dt:
            raise ProblemError(f"filter sample time {sys.dt} s differs from the control "
                               f"period {dt} s")
        return cls(np.asarray(sys.A, float), np.asarray(sys.B, float).ravel(),
                   np.asarray(sys.C, float).ravel(), float(sys.D[0, 0]))

    def reset(self) -> None:
        """Zero the state."""
        self.x = np.zeros(self.A.shape[0])

    def out(self, e: float) -> float:
        """Output for input ``e`` at the current state."""
        return float(self.C @ self.x) + self.D * e

    def update(self, e: float) -> None:
        """Advance the state one sample with input ``e``."""
        self.x = self.A @ self.x + self.B * e

    def freq(self, z) -> np.ndarray:
        """Response at the complex points ``z``."""
        n = self.A.shape[0]
        if n == 0:
            return np.full(np.shape(z), self.D, complex)
        out = np.empty(np.size(z), complex)
        for k, zk in enumerate(np.ravel(z)):
            out[k] = self.C @ np.linalg.solve(zk * np.eye(n) - self.A, self.B) + self.D
        return out


@dataclass
class Controller:
    """A velocity controller: ``u = C(-y)`` and optionally the DOB (``u -= d_hat``).

    Attributes
    ----------
    name : str
        One of :data:`CONTROLLERS`.
    C : Filter
        Feedback controller on the error ``-y`` (reference 0, Section IV).
    F_y, F_u : Filter or None
        DOB filters ``Q P_n^-1`` (on the measured rate) and ``Q`` (on the current command).
    info : dict
        How it was made (gains, margins).
    """

    name: str
    C: Filter
    F_y: Filter | None = None
    F_u: Filter | None = None
    info: dict = field(default_factory=dict)

    def reset(self) -> None:
        """Zero every filter's state."""
        for f in (self.C, self.F_y, self.F_u):
            if f is not None:
                f.reset()

    def step(self, y: float) -> float:
        """Current command for the measured rate ``y`` (one control period)."""
        u = self.C.out(-y)
        self.C.update(-y)
        if self.F_y is not None:
            u -= self.F_y.out(y) - self.F_u.out(0.0)  # F_u (= Q_d) is strictly proper
            self.F_y.update(y)
            self.F_u.update(u)
        return u

    def as_lti(self, T: float) -> ct.StateSpace:
        """The controller as one discrete system from measured rate y to command: ``-K_eff``."""
        def lti(f):
            return ct.ss(f.A, f.B.reshape(-1, 1), f.C.reshape(1, -1), [[f.D]], T) \
                if f.A.shape[0] else ct.ss([], [], [], [[f.D]], T)

        K = lti(self.C)
        if self.F_y is not None:
            # u = -(C + F_y) y + F_u u, so u = -(C + F_y) / (1 - F_u) y
            one = ct.ss([], [], [], [[1.0]], T)
            K = ct.series(ct.parallel(K, lti(self.F_y)), ct.feedback(one, lti(self.F_u), sign=1))
        return -K

    def K_eff(self, omega, T: float) -> np.ndarray:  # noqa: N802
        """Controller from measured rate to command, ``u = -K_eff y``, at ``z = e^{j omega T}``.

        With the DOB: ``u = -(C + Q P_n^-1) / (1 - Q) y``.
        """
        z = np.exp(1j * np.asarray(omega, float) * T)
        K = self.C.freq(z)
        if self.F_y is None:
            return K
        return (K + self.F_y.freq(z)) / (1.0 - self.F_u.freq(z))


def _margins(L, omega):
    resp = np.asarray(L(1j * omega)).ravel()
    i = np.flatnonzero(np.diff(np.sign(np.abs(resp) - 1.0)))
    if not i.size:
        return np.nan, np.nan
    # the principal angle at crossover: unwrapping from low frequency counts an integrator's
    # -90 deg per decade below the grid wrongly
    pm = (180.0 + np.degrees(np.angle(resp[i[0]])) + 180.0) % 360.0 - 180.0
    return pm, omega[i[0]]


def tune_pid(problem, integrators: int = 1, omega_c: float | None = None,
             pm_deg: float | None = None, N: float = 10.0,  # noqa: N803
             lead_ratio: float = 2.0) -> tuple[ct.TransferFunction, dict]:
    """PID (``integrators=1``) or PID-I (``2``) with the crossover and phase margin of C_v G_v.

    ``C(s) = K (1 + w_i/s)^n (1 + s/w_d) / (1 + s/(N w_d))``, tuned in three rules:

    1. the derivative lead is fixed at ``w_d = lead_ratio * w_c`` with ``N = 10`` (about 24
       degrees of phase at crossover);
    2. the integrators' common zero ``w_i`` is solved (root finding) so that the phase margin
       equals the target: each integrator spends phase at crossover, which is the price of
       the higher system type the paper discusses;
    3. ``K`` puts the crossover at ``w_c``.

    Defaults: the crossover and phase margin of the paper's C_v G_v without delay (13.85 Hz,
    77.9 deg). A pure loop delay turns every controller's phase at ``w_c`` alike, so with the
    delay of the simulation all three controllers keep the same margin (54.3 deg).

    Returns
    -------
    (control.TransferFunction, dict)
        The controller and its tuning record.
    """
    from scipy.optimize import brentq

    G = problem.plant
    w = np.logspace(-2, 5, 40000)
    if omega_c is None or pm_deg is None:
        pm0, wc0 = _margins(ct.series(problem.controller, G), w)
        omega_c = wc0 if omega_c is None else omega_c
        pm_deg = pm0 if pm_deg is None else pm_deg
    s = ct.tf("s")
    wd = lead_ratio * omega_c
    lead = (1 + s / wd) / (1 + s / (N * wd))

    def build(wi):
        C0 = (1 + wi / s) ** integrators * lead
        K = 1.0 / abs(complex(np.asarray((C0 * G)(1j * omega_c)).ravel()[0]))
        return C0 * K

    def pm_at(wi):
        return _margins(build(wi) * G, w)[0] - pm_deg

    lo, hi = omega_c / 1000.0, omega_c * 5.0
    if pm_at(lo) < 0:
        raise ProblemError(f"a PID with this lead cannot reach {pm_deg:.1f} deg phase margin")
    wi = brentq(pm_at, lo, hi, xtol=1e-9 * omega_c) if pm_at(hi) < 0 else hi
    C = build(wi)
    pm, wc = _margins(C * G, w)
    return C, {"integrators": integrators, "omega_c_rad_s": float(wc),
               "crossover_hz": float(wc / (2 * np.pi)), "pm_deg": float(pm),
               "pm_target_deg": float(pm_deg), "omega_i_rad_s": float(wi),
               "omega_d_rad_s": float(wd), "N": N,
               "rule": "lead at 2 w_c (N = 10), integrator zero solved for the PM, gain for "
                       "the crossover"}


def dob_filters(problem, Q, T: float) -> tuple[Filter, Filter, dict]:
    """Discrete DOB filters ``(Q P_n^-1, Q)`` for the control period ``T``.

    Raises
    ------
    ProblemError
        If a discrete Q has another sample time or no delay, or if the sampled nominal plant
        has a zero outside the unit circle (then ``P_nd^-1`` is unstable).
    """
    Q = ct.ss(Q)
    if Q.isdtime(strict=True):
        if abs(Q.dt - T) > 1e-12 * T:
            raise ProblemError(f"discrete Q has dt = {Q.dt} s, the control period is {T} s")
        Qd = Q
    else:
        Qd = ct.c2d(Q, T, "zoh")
    if abs(Qd.D[0, 0]) > 0:
        raise ProblemError("Q needs at least one sample of delay in the DOB (D = 0)")
    Pd = ct.ss(ct.c2d(ct.ss(problem.plant), T, "zoh"))
    # z P_nd is biproper when P_nd has exactly one sample of delay
    Dp = float((Pd.C @ Pd.B)[0, 0])
    if abs(Dp) < 1e-12 * max(1.0, float(np.abs(Pd.C @ Pd.A @ Pd.B).max())):
        raise ProblemError("the sampled nominal plant has more than one sample of delay")
    Cp = Pd.C @ Pd.A
    Ainv = Pd.A - Pd.B @ Cp / Dp
    zeros = np.linalg.eigvals(Ainv)
    if np.any(np.abs(zeros) >= 1.0):
        raise ProblemError(f"the sampled nominal plant has zeros outside the unit circle "
                           f"({', '.join(f'{z:.4g}' for z in zeros[np.abs(zeros) >= 1])}): "
                           "P_nd^-1 is unstable")
    Pinv = ct.ss(Ainv, Pd.B / Dp, -Cp / Dp, np.array([[1.0 / Dp]]), T)
    zQ = ct.ss(Qd.A, Qd.B, Qd.C @ Qd.A, Qd.C @ Qd.B, T)
    Fy = ct.series(Pinv, zQ)  # (z Q_d) (z P_nd)^-1 = Q_d P_nd^-1
    return Filter.from_lti(Fy, T), Filter.from_lti(Qd, T), {
        "Q_order": int(Qd.nstates), "P_nd_zeros": [complex(z) for z in zeros]}


def make_controller(name: str, problem, T: float, Q=None) -> Controller:
    """One of :data:`CONTROLLERS`, discretised for the control period ``T`` (s).

    ``zero-type+dobc`` needs ``Q`` (continuous, or discrete with ``dt = T``).
    """
    if name not in CONTROLLERS:
        raise ProblemError(f"unknown controller {name!r}; choose from {', '.join(CONTROLLERS)}")
    if problem.controller is None:
        raise ProblemError("the simulation needs the problem's [controller] (C_v)")
    info = {}
    if name in ("zero-type", "zero-type+dobc"):
        C = problem.controller
    else:
        C, info = tune_pid(problem, 1 if name == "pid" else 2)
    Cf = Filter.from_lti(ct.c2d(ct.ss(C), T, "tustin"), T)
    if name != "zero-type+dobc":
        return Controller(name, Cf, info=info)
    if Q is None:
        raise ProblemError("zero-type+dobc needs a Q filter")
    Fy, Fu, dinfo = dob_filters(problem, Q, T)
    return Controller(name, Cf, Fy, Fu, info={**info, **dinfo})
