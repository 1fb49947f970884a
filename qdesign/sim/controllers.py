"""Velocity controllers in discrete time at the control rate, for any problem.

* the problem's controller C (``[controller]``; the paper's zero-type C_v), by its name or
  ``"C"``, Tustin-discretised;
* ``pid`` and ``pid-i``: tuned here for the crossover and phase margin of C P_n (see
  :func:`tune_pid`), Tustin-discretised;
* ``<name>+dobc`` (``C+dobc``; the paper's ``zero-type+dobc``): C plus the DOB of Figs. 3-5
  on the nominal plant P_n: the disturbance estimate ``d_hat = (Q P_n^-1) y - Q u`` is
  subtracted from the controller's output, with the filters of
  :func:`qdesign.core.discrete.dob_filters` (``Q_d`` and ``Q_d P_nd^-1``, exact on the sampled
  nominal plant).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.discrete import DiscreteDOB
from ..core.discrete import dob_filters as discrete_filters
from ..core.errors import ProblemError
from ..core.heavy import ct, optimize
from ..core.lti import ss_response

__all__ = ["Filter", "Controller", "tune_pid", "make_controller",
           "CONTROLLERS", "controller_names", "canonical_controller"]

# canonical names; the problem's controller is "C" (labelled by its [controller] name)
CONTROLLERS = ("pid", "pid-i", "C", "C+dobc")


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
        sys = ct.ss(self.A, self.B.reshape(-1, 1), self.C.reshape(1, -1), [[self.D]]) \
            if self.A.shape[0] else ct.ss([], [], [], [[self.D]])
        return ss_response(sys, np.ravel(z))[0, 0]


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
    estimator : control.StateSpace or None
        The two DOB filters as one system ``[y, u] -> d_hat`` with one copy of Q's states
        (:func:`qdesign.core.discrete.estimator`), for :meth:`as_lti`.
    """

    name: str
    C: Filter
    F_y: Filter | None = None
    F_u: Filter | None = None
    info: dict = field(default_factory=dict)
    estimator: ct.StateSpace | None = None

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
        if self.estimator is not None:
            # u = C(-y) - d_hat(y, u), d_hat strictly proper in u: states [x_c; x_e]
            E = self.estimator
            Ac, Bc, Cc, Dc = K.A, K.B, K.C, K.D
            Ae, Be, Ce, De = E.A, E.B, E.C, E.D
            Bey, Beu, Dey = Be[:, :1], Be[:, 1:], De[:, :1]
            nc, ne = Ac.shape[0], Ae.shape[0]
            # u = Cc x_c - Ce x_e - (Dc + Dey) y
            Cu = np.hstack([Cc, -Ce])
            Du = -(Dc + Dey)
            A = np.block([[Ac, np.zeros((nc, ne))], [np.zeros((ne, nc)), Ae]])
            A = A + np.vstack([np.zeros((nc, 1)), Beu]) @ Cu
            B = np.vstack([-Bc, Bey]) + np.vstack([np.zeros((nc, 1)), Beu]) @ Du
            return ct.ss(A, B, Cu, Du, T)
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


def _margins(L) -> tuple[float, float]:
    """Phase margin (deg) and crossover (rad/s) of a loop (``control.stability_margins``)."""
    _, pm, _, _, wgc, _ = ct.stability_margins(L)
    return float(pm), float(wgc)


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
    G = problem.plant
    if omega_c is None or pm_deg is None:
        if problem.controller is None:
            raise ProblemError("tuning a PID needs the problem's [controller] (its crossover "
                               "and phase margin are the targets)")
        pm0, wc0 = _margins(ct.series(problem.controller, G))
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
        return _margins(build(wi) * G)[0] - pm_deg

    lo, hi = omega_c / 1000.0, omega_c * 5.0
    if pm_at(lo) < 0:
        raise ProblemError(f"a PID with this lead cannot reach {pm_deg:.1f} deg phase margin")
    wi = optimize.brentq(pm_at, lo, hi, xtol=1e-9 * omega_c) if pm_at(hi) < 0 else hi
    C = build(wi)
    pm, wc = _margins(C * G)
    return C, {"integrators": integrators, "omega_c_rad_s": float(wc),
               "crossover_hz": float(wc / (2 * np.pi)), "pm_deg": float(pm),
               "pm_target_deg": float(pm_deg), "omega_i_rad_s": float(wi),
               "omega_d_rad_s": float(wd), "N": N,
               "rule": "lead at 2 w_c (N = 10), integrator zero solved for the PM, gain for "
                       "the crossover"}


def controller_names(problem) -> dict:
    """Display name -> canonical name of every controller this problem can run."""
    name = problem.controller_name
    names = {"pid": "pid", "pid-i": "pid-i", "C": "C", "C+dobc": "C+dobc",
             name: "C", f"{name}+dobc": "C+dobc"}
    return names


def canonical_controller(problem, name: str) -> str:
    """The canonical name of ``name`` (a display name or a canonical one).

    Raises
    ------
    ProblemError
        On an unknown name.
    """
    names = controller_names(problem)
    if name not in names:
        raise ProblemError(f"unknown controller {name!r}; choose from "
                           f"{', '.join(dict.fromkeys(names))}")
    return names[name]


def display_name(problem, canonical: str) -> str:
    """The label of a canonical controller name on this problem."""
    if canonical == "C":
        return problem.controller_name
    if canonical == "C+dobc":
        return f"{problem.controller_name}+dobc"
    return canonical


def make_controller(name: str, problem, T: float, Q=None) -> Controller:
    """A controller of :func:`controller_names`, discretised for the control period ``T`` (s).

    The DOB variant needs ``Q``: a continuous Q (sampled by
    :func:`qdesign.core.discrete.dob_filters`), a :class:`qdesign.Design` (its own filters:
    :meth:`qdesign.Design.discretize`) or the :class:`qdesign.core.discrete.DiscreteDOB` itself.
    """
    canon = canonical_controller(problem, name)
    if problem.controller is None:
        raise ProblemError("the simulation needs the problem's [controller]")
    info = {}
    if canon in ("C", "C+dobc"):
        C = problem.controller
    else:
        C, info = tune_pid(problem, 1 if canon == "pid" else 2)
    Cf = Filter.from_lti(ct.c2d(ct.ss(C), T, "tustin"), T)
    label = display_name(problem, canon)
    if canon != "C+dobc":
        return Controller(label, Cf, info=info)
    if Q is None:
        raise ProblemError(f"{label} needs a Q filter")

    if hasattr(Q, "discretize"):  # a Design: the filters it ships
        Q = Q.discretize(T)
    if isinstance(Q, DiscreteDOB):
        if abs(Q.dt - T) > 1e-12 * T:
            raise ProblemError(f"the DOB's filters run at dt = {Q.dt:g} s, the control "
                               f"period is {T:g} s")
        Fy, Fu, dinfo, E = Q.Q_Pn_inv, Q.Q_d, Q.info, Q.estimator()
    else:
        Fy, Fu, dinfo, E = discrete_filters(problem, Q, T, with_estimator=True)
    return Controller(label, Cf, Filter.from_lti(Fy, T), Filter.from_lti(Fu, T),
                      info={**info, **dinfo}, estimator=E)
