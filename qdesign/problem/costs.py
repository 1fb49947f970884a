"""The cost registry: each weighted cost of the paper defined once, with all its faces.

Every cost qdesign knows is affine in Q at each frequency: a vector of components
``W (g_c + sign g_m Q)`` with a (possibly improper) weight ``W`` and proper parts ``g_c``,
``g_m``. From that one definition follow

* its LTI system for a continuous Q, whose exact H-infinity norm is the certificate
  (:meth:`Cost.system`),
* its per-point value on a grid, for a Q of either kind (:meth:`Cost.on_grid`),
* its second-order cone on a grid, for the convex route (:meth:`Cost.term`),
* its rational offset and gain, for the rigorous bound of a discrete Q (:meth:`Cost.parts`),
* its label and its column in tables, CSV and figures.

The routes, :mod:`qdesign.certified.verify`, the CLI's ``--hard`` choices, the CSV columns and the
comparison all read :data:`REGISTRY` (the fixed costs) and :func:`costs_for` (with the
per-problem robust-stability costs ``rs:<name>`` of each ``[[plants]]`` and
``[[measurements]]`` entry). Adding a cost is one entry here and one test
(``tests/test_costs.py``); see the README's contributor section.

Keys name the equation they compute. Two keys were renamed in 0.2 and are kept as aliases in
the JSON for one release: ``eq30`` (it computes eq. (31)) is ``eq31``, and ``eq18`` (eq. (18)
prints ``Q^-1``; the condition is ``||W_T Q|| < 1``) is ``rs:W_T``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from ..core.cone import Term, complete_square
from ..core.dob import eq33_bound
from ..core.errors import ProblemError
from ..core.grid import band_rad_s, log_grid
from ..core.heavy import ct
from ..core.lti import freqresp, ss_response, stack_outputs, weighted, zpk_data

# python-control is imported inside the functions that build systems: the registry itself
# (keys, labels, --hard choices) is read by the command line before any numerics.

__all__ = ["Component", "Cost", "REGISTRY", "ALIASES", "costs_for", "resolve_key",
           "hardable_keys", "table_columns", "COST_LABELS"]


def _one():

    return ct.ss([], [], [], [[1.0]])


@dataclass(frozen=True)
class Component:
    """One output ``W (g_c + sign g_m Q)`` of a cost, all factors continuous in s.

    Attributes
    ----------
    W : control.TransferFunction
        The weight, possibly improper.
    offset : control.StateSpace or None
        ``g_c`` (proper); None for zero.
    gain : control.StateSpace or None
        ``g_m`` (proper); None for one.
    sign : float
        Sign of the Q term.
    """

    W: object  # control.TransferFunction
    offset: object = None  # control.StateSpace or None
    gain: object = None
    sign: float = 1.0

    def offset_on(self, omega) -> np.ndarray:
        """``c(j omega) = W g_c`` on ``omega`` (rad/s)."""
        if self.offset is None:
            return np.zeros(np.shape(omega), complex)
        return freqresp(self.W, omega) * _resp(self.offset, omega)

    def gain_on(self, omega) -> np.ndarray:
        """``m(j omega) = sign W g_m`` on ``omega`` (rad/s)."""
        g = freqresp(self.W, omega) * self.sign
        return g if self.gain is None else g * _resp(self.gain, omega)

    def system(self, Q):
        """``W (g_c + sign g_m Q)`` as a proper state-space system (continuous Q)."""
        q_part = ct.ss(Q) if self.gain is None else ct.series(ct.ss(Q), self.gain)
        inner = q_part * self.sign if self.offset is None else \
            ct.parallel(self.offset, q_part * self.sign)
        return weighted(self.W, inner)

    def rational_parts(self) -> tuple:
        """``(c, m)`` as zeros, poles and gain each (None when ``c`` is zero)."""

        def zpk(extra):
            zw, pw, kw = _tf_zpk(self.W)
            if extra is None:
                return zw, pw, kw
            z, p, k = zpk_data(extra)
            return np.concatenate([zw, z]), np.concatenate([pw, p]), kw * k

        c = None if self.offset is None else zpk(self.offset)
        z, p, k = zpk(self.gain)
        return c, (z, p, self.sign * k)


def _resp(sys, omega) -> np.ndarray:

    return ss_response(sys, 1j * np.asarray(omega, float).ravel())[0, 0].reshape(np.shape(omega))


def _tf_zpk(W):
    num = np.atleast_1d(np.squeeze(W.num[0][0])).astype(float)
    den = np.atleast_1d(np.squeeze(W.den[0][0])).astype(float)
    num = num[np.flatnonzero(num)[0]:] if np.any(num) else np.zeros(1)
    den = den[np.flatnonzero(den)[0]:]
    z = np.roots(num) if num.size > 1 else np.zeros(0, complex)
    p = np.roots(den) if den.size > 1 else np.zeros(0, complex)
    return z.astype(complex), p.astype(complex), float(num[0] / den[0])


@dataclass(frozen=True)
class Cost:
    """One cost and every face of it.

    Attributes
    ----------
    key : str
        Names the equation it computes (``"eq35"``), or ``rs:<name>`` for a robust-stability
        condition of the loop ``1 + Delta Q`` of eq. (17).
    label : str
        As printed and plotted.
    components : callable
        ``components(problem) -> list[Component]``: the math.
    applies : callable
        ``applies(problem) -> bool``: the problem has what the cost needs.
    needs : str
        What that is, for messages.
    condition : bool
        A requirement of the problem itself (``<= 1``, always imposed and never the
        objective): ``rs:W_T``, each plant and measurement.
    aliases : tuple of str
        Former keys, kept in the JSON for one release.
    infeasible : callable, optional
        ``infeasible(problem) -> str | None``: why no admissible Q can hold it ``<= 1``.
    points : callable, optional
        Data costs (measurements): ``points(problem, dt) -> (omega, gain)``, the only
        frequencies where the cost is defined, and ``m`` there, for a continuous Q (``dt``
        None) or one that runs at ``dt``.
    grid_weight : callable, optional
        A non-rational weight on ``|Q|`` (eq. (32) pointwise): ``grid_weight(problem, omega)``;
        certified through ``certified_by``.
    certified_by : str, optional
        The cost whose certificate stands for this one.
    column : str
        What the cost measures, in at most 9 characters: the first header line of a table
        column (the key is the second).
    point_value : callable, optional
        A data cost's value at its points other than ``|g q|``: ``point_value(g, q)`` with
        ``g`` of :attr:`points` (the Nyquist condition on data).
    point_term : callable, optional
        Its cone: ``point_term(g, phi) -> Term`` (hard).
    sampled : callable, optional
        A ``[[plants]]`` condition of a Q that runs at ``dt``: ``sampled(problem, omega, dt)
        -> g``, the sampled model error ``Delta_d`` of the loop that runs (times the entry's
        margin) at ``e^{j omega dt}``, the cost being ``|g Q_d|``
        (:func:`sampled_plant_error`); certified exactly by
        :func:`qdesign.certified.verify.certify`.
    plant : control.TransferFunction, optional
        The plant of a ``[[plants]]`` condition.
    margin : float
        Its margin (1 when none).
    """

    key: str
    label: str
    components: Callable | None = None
    applies: Callable = field(default=lambda problem: True)
    needs: str = ""
    condition: bool = False
    aliases: tuple = ()
    infeasible: Callable | None = None
    points: Callable | None = None
    grid_weight: Callable | None = None
    certified_by: str | None = None
    column: str = ""
    point_value: Callable | None = None
    point_term: Callable | None = None
    sampled: Callable | None = None
    plant: object = None
    margin: float = 1.0

    @property
    def is_data(self) -> bool:
        """Defined only at measured frequencies."""
        return self.points is not None

    def on_grid(self, problem, q, omega, dt: float | None = None) -> np.ndarray:
        """Per-point value ``||[c_j + m_j q]_j||`` at ``omega`` (rad/s) for ``q = Q(omega)``.

        ``dt``: the sample time of a Q that runs in z (a plant condition then takes the
        sampled model error, :attr:`sampled`).
        """
        omega = np.asarray(omega, float)
        if dt and self.sampled is not None:
            return np.abs(self.sampled(problem, omega, dt) * q)
        if self.grid_weight is not None:
            return self.grid_weight(problem, omega) * np.abs(q)
        if self.points is not None:
            return self.point_values(self.points(problem, None)[1], q)
        total = np.zeros(omega.shape)
        for comp in self.components(problem):
            total = total + np.abs(comp.offset_on(omega) + comp.gain_on(omega) * q) ** 2
        return np.sqrt(total)

    def point_values(self, g, q) -> np.ndarray:
        """A data cost's value at its points from ``g`` (of :attr:`points`) and ``q``."""
        if self.point_value is not None:
            return self.point_value(g, q)
        return np.abs(g * q)

    def term(self, problem, phi, omega, hard: bool, dt: float | None = None):
        """The cone of this cost on the grid: ``||[c_j + m_j phi theta]|| <= gamma`` (or 1).

        ``dt``: a data cost or a plant condition of a Q designed in z at this sample time
        (its sampled model error, :func:`sampled_model_error`, :func:`sampled_plant_error`).
        """
        omega = np.asarray(omega, float)
        if dt and self.sampled is not None:
            g = self.sampled(problem, omega, dt)
            return Term(self.key, [np.zeros(omega.size, complex)], [g[:, None] * phi], hard)
        if self.grid_weight is not None:
            w = self.grid_weight(problem, omega)
            return Term(self.key, [np.zeros(omega.size, complex)], [w[:, None] * phi], True)
        if self.points is not None:
            _, m = self.points(problem, dt)
            if self.point_term is not None:
                return self.point_term(self.key, m, phi)
            return Term(self.key, [np.zeros(m.size, complex)], [m[:, None] * phi], True)
        comps = self.components(problem)
        offsets = [c.offset_on(omega) for c in comps]
        gains = [c.gain_on(omega) for c in comps]
        if len(comps) == 1:
            return Term(self.key, offsets, [gains[0][:, None] * phi], hard)
        # one row pair and a constant instead of one pair per component (qdesign.core.cone)
        a, r, d = complete_square(offsets, gains)
        return Term(self.key, [a], [r[:, None] * phi], hard, d)

    def system(self, problem, Q):
        """The cost of a continuous Q as a state-space system (what slycot certifies)."""
        if self.components is None:
            raise ProblemError(f"{self.key} has no LTI system (it is certified as "
                               f"{self.certified_by or 'data'})")

        return stack_outputs(*[c.system(Q) for c in self.components(problem)])

    def parts(self, problem) -> list:
        """``[(c, m), ...]`` per component, each as (zeros, poles, gain) (c may be None)."""
        return [c.rational_parts() for c in self.components(problem)]

    def with_key(self, key: str, label: str, **changes) -> Cost:
        """A copy for one member of a family (``rs:<name>``)."""
        return replace(self, key=key, label=label, **changes)


# --- the math, once ----------------------------------------------------------------------

def _sensitivities(problem):
    """``(S_L, T_L) = (1/(1+L), L/(1+L))`` of the open loop, in state space (eqs. 24-25)."""
    L = ct.ss(problem.L)
    S = ct.feedback(_one(), L)
    return S, ct.feedback(L, _one())


def _eq29(p):  # eq. (29): W_PD (1 - Q)
    return [Component(p.W_PD, _one(), None, -1.0)]


def _eq34(p):  # eq. (34): W_MD Q
    return [Component(p.W_MD)]


def _eq27(p):  # eq. (27) with eq. (24): W_P (1 - Q)/(1 + L)
    S, _ = _sensitivities(p)
    return [Component(p.weights["W_P"], S, S, -1.0)]


def _eq31(p):  # eq. (31) = eq. (30) with eq. (25): W_M (L + Q)/(1 + L)
    S, T = _sensitivities(p)
    return [Component(p.weights["W_M"], T, S, 1.0)]


def _has_loop_and(weight):
    return lambda p: p.L is not None and weight in p.weights


def _eq29_infeasible(p):

    w_inf = float(abs(ct.ss(p.W_PD).D[0, 0]))
    if w_inf > 1:
        return (f"eq29 <= 1 is infeasible: every strictly proper Q has ||W_PD (1-Q)|| >= "
                f"|W_PD(inf)| = {w_inf:.6g}")
    return None


def _eq27_infeasible(p):

    wp = abs(freqresp(p.weights["W_P"], np.array([1e12]))[0])
    lw = abs(freqresp(p.L, np.array([1e12]))[0])
    if wp / (1 + lw) > 1:
        return (f"eq27 <= 1 is infeasible: |W_P(inf)| / |1 + L(inf)| = {wp / (1 + lw):.6g} > 1 "
                "for every strictly proper Q")
    return None


def _eq32_weight(p, omega):
    """``1 / (|W_M^-1 (1 + L)| - |L|)``: eq. (32) as a weight on |Q| (inf where none fits)."""
    rhs = eq33_bound(p.weights["W_M"], p.L, omega)
    with np.errstate(divide="ignore"):
        return np.where(rhs > 0, 1.0 / np.maximum(rhs, 1e-300), np.inf)


def _eq32_infeasible(p):

    omega = log_grid(*band_rad_s(p), 2000)
    bad = omega[~np.isfinite(_eq32_weight(p, omega))] / (2 * np.pi)
    if bad.size:
        return (f"eq32: eq. (32) has no solution at {bad.min():.4g} to {bad.max():.4g} Hz, "
                "where |W_M^-1 (1 + L)| - |L| <= 0")
    return None


REGISTRY: dict[str, Cost] = {c.key: c for c in (
    Cost("eq35", "||[W_PD (1-Q); W_MD Q]||, eq. (35)",
         components=lambda p: _eq29(p) + _eq34(p), column="perf+rob"),
    Cost("eq29", "||W_PD (1-Q)||, eq. (29)", components=_eq29, infeasible=_eq29_infeasible,
         column="W_PD(1-Q)"),
    Cost("eq34", "||W_MD Q||, eq. (34)", components=_eq34, column="W_MD Q"),
    Cost("eq27", "||W_P (1-Q)/(1+L)||, eq. (27)", components=_eq27,
         applies=_has_loop_and("W_P"), needs="a controller (or [open_loop]) and W_P",
         infeasible=_eq27_infeasible, column="W_P S_clo"),
    Cost("eq31", "||W_M (L+Q)/(1+L)||, eqs. (30)-(31)", components=_eq31,
         applies=_has_loop_and("W_M"), needs="a controller (or [open_loop]) and W_M",
         aliases=("eq30",), column="W_M T_clo"),
    Cost("eq32", "|Q| <= |W_M^-1 (1+L)| - |L| pointwise, eq. (32)", grid_weight=_eq32_weight,
         applies=_has_loop_and("W_M"), needs="a controller (or [open_loop]) and W_M",
         infeasible=_eq32_infeasible, certified_by="eq31"),
    Cost("rs:W_T", "||W_T Q||, robust stability of 1 + Delta Q (eq. (18) prints Q^-1)",
         components=lambda p: [Component(p.weights["W_T"])],
         applies=lambda p: "W_T" in p.weights, needs="[weights.W_T]", condition=True,
         aliases=("eq18",)),
)}

# a half-plane data condition's cone allows y = 1 + Re(m q) up to 2 R (see Cost.term)
HALF_PLANE_RANGE = 100.0

# the family of per-plant and per-measurement conditions (eq. (17) small gain)
_RS_PLANT = Cost("rs:<plant>", "||Delta_i Q||, Delta_i = P_i/P_n - 1", condition=True)
_RS_DATA = Cost("rs:<measurement>", "max |Delta_i Q| at the measured points", condition=True)

ALIASES = {a: c.key for c in REGISTRY.values() for a in c.aliases}
COST_COLUMNS = {k: c.column or k for k, c in REGISTRY.items()}
COST_LABELS = {**{k: c.label for k, c in REGISTRY.items()},
               "rs:<name>": "||Delta_i Q||, Delta_i = P_i/P_n - 1: robust stability for plant "
                            "or measurement <name>"}


def _plant_cost(name, P, Delta, margin: float = 1.0) -> Cost:
    more = "" if margin == 1.0 else f", times its margin {margin:g}"
    return _RS_PLANT.with_key(f"rs:{name}", f"||Delta Q|| for plant {name}, Delta = P/P_n - 1"
                              " (in z: Delta_d = z^-D P_d / (z^-d P_nd) - 1, the loop that runs)"
                              + more, components=lambda p, D=Delta: [Component(D)],
                              sampled=lambda p, w, dt, P=P, m=margin:
                              m * sampled_plant_error(p, P, w, dt),
                              plant=P, margin=margin)


def sampled_plant_sys(problem, P, dt: float):
    """``z^-D P_d``: plant ``P`` as the sampled loop meets it (ZOH of P and the sensor, delay)."""
    plant = ct.ss(P)
    if problem.loop.sensor is not None:
        plant = ct.series(plant, ct.ss(ct.tf(problem.loop.sensor.num, problem.loop.sensor.den)))
    Pd = ct.ss(ct.c2d(plant, dt, "zoh"))
    D = problem.loop.delay_samples
    if D:
        line = ct.ss(np.eye(D, k=-1), np.eye(D, 1), np.eye(1, D, D - 1), [[0.0]], dt)
        Pd = ct.series(line, Pd)
    return Pd


def sampled_plant_error(problem, P, omega, dt: float) -> np.ndarray:
    """``Delta_d = z^-D P_d / (z^-d P_nd) - 1`` of a plant ``P`` at ``e^{j omega dt}``.

    The model error of the sampled DOB loop ``1 + Delta_d Q_d`` (eq. (17) in z) for a plant
    the loop meets through its ZOH, sensor and delay (:func:`sampled_plant_sys`), against the
    DOB's own model ``z^-d P_nd``; near Nyquist it is many times ``P / P_n - 1``.
    """
    w = np.asarray(omega, float)
    Pnd = ct.c2d(ct.ss(problem.plant), dt, "zoh")
    model = freqresp(Pnd, w) * np.exp(-1j * w * dt * problem.loop.dob_delay)
    return freqresp(sampled_plant_sys(problem, P, dt), w) / model - 1.0


def _plant_margins(problem) -> dict:
    """``{name: margin}`` of the ``[[plants]]`` entries (their Delta is stored scaled by it)."""
    tables = problem.data.get("plants", []) if isinstance(problem.data, dict) else []
    return {t.get("name", f"plant{i + 1}"): float(t.get("margin", 1.0))
            for i, t in enumerate(tables) if isinstance(t, dict)}


def _nyquist_value(m):
    """The Nyquist condition's value at the points: ``<= 1`` holds.

    ``r = N / N_c = 1 + g q`` (``g = Delta / N_c``) along the points in frequency order: its
    phase, unwrapped from the first point, must stay within 180 degrees (N then winds around
    0 as N_c, the loop without the DOB, does: the same closed-loop stability on the data),
    and with ``margin`` its modulus at least ``1 - 1/margin``. The value is the larger of
    ``|arg r| / 180 deg`` and ``(1 - 1/margin) / |r|``.
    """
    floor = 1.0 - 1.0 / m.margin

    def value(g, q):
        r = 1.0 + g * q
        turn = np.abs(np.unwrap(np.angle(r))) / np.pi
        with np.errstate(divide="ignore"):
            near = floor / np.abs(r) if floor > 0 else np.zeros(r.shape)
        return np.maximum(turn, near)

    return value


def _nyquist_term(m):
    """The half plane of one round of the Nyquist condition (Karimi's data-driven form).

    ``Re(N / N_ref) >= 1 - 1/margin`` at every point, ``N_ref`` the reference of the round
    (``m.reference = N_ref / N_c``, 1 in the first round: the loop without the DOB). Linear
    in the coefficients: ``y = margin (Re(1/rho) - 1) + 1 + margin Re(g/rho q) >= 0``
    (``y = 1`` at the reference itself), as the cone ``|1 - y/R| <= 1`` of a real ``y``:
    ``0 <= y <= 2R``, the upper side never active for ``R = HALF_PLANE_RANGE``.
    """

    def term(key, g, phi):
        rho = np.ones(g.shape, complex) if m.reference is None else np.asarray(m.reference)
        c0 = m.margin * (np.real(1.0 / rho) - 1.0) + 1.0
        row = m.margin * np.real((g / rho)[:, None] * phi)
        r = HALF_PLANE_RANGE
        return Term(key, [(1.0 - c0 / r).astype(complex)], [(-row / r).astype(complex)], True)

    return term


def zoh_and_delay(omega, dt, delay_samples) -> np.ndarray:
    """``(1 - e^{-j w T}) / (j w T) e^{-j w T D}``: a ZOH and ``D`` samples of delay at w."""
    if dt is None:
        raise ProblemError("a measurement taken through the digital loop (through_loop) "
                           "needs the loop's sample time: give [loop] dt_s")
    x = np.asarray(omega, float) * dt
    return (1.0 - np.exp(-1j * x)) / (1j * x) * np.exp(-1j * x * delay_samples)


def sampled_model_error(problem, m, dt: float):
    """``(P_meas,d, Delta_d)`` of a measurement for a DOB that runs at ``dt``.

    The DOB's model is ``z^-d P_nd`` (``d = [loop] dob_delay_samples``, ``P_nd`` the ZOH of
    ``P_n``); the loop it runs in holds the command and applies it ``D`` samples late, so the
    plant it meets is ``z^-D`` times the sampled ``P_meas``:
    ``P_meas,d(e^{j w T}) = P_meas(j w) (1 - e^{-j w T}) / (j w T) e^{-j w T D}`` (the ZOH's
    response; aliasing neglected), or the data themselves when they were measured through the
    digital loop (``through_loop = true``: they hold the ZOH and the delays already, nothing
    is added twice). ``Delta_d = P_meas,d / (z^-d P_nd) - 1`` is the model error of the
    sampled DOB loop ``1 + Delta_d Q_d`` (eq. (17) in z); near Nyquist it is many times
    the continuous ``P_meas / P_n - 1``.
    """
    w = m.omega_rad_s
    resp = m.response if m.through_loop else \
        m.response * zoh_and_delay(w, dt, problem.loop.delay_samples)
    if problem.loop.sensor is not None and not m.through_loop:
        resp = resp * freqresp(ct.tf(problem.loop.sensor.num, problem.loop.sensor.den), w)
    Pnd = ct.c2d(ct.ss(problem.plant), dt, "zoh")
    model = freqresp(Pnd, w) * np.exp(-1j * w * dt * problem.loop.dob_delay)
    return resp, resp / model - 1.0


def _sampled_controller(problem, omega, dt) -> np.ndarray | float:
    """``C_d(e^{j w T})``: the controller as it runs (Tustin at ``dt``, the simulator's)."""
    if problem.controller is None:
        return 0.0
    return freqresp(ct.c2d(ct.ss(problem.controller), dt, "tustin"), omega)


def _data_cost(m) -> Cost:
    """The condition of one measurement at its points (:class:`.measurement.Measurement`).

    ``small_gain``: ``margin |Delta Q| <= 1`` (eq. (17)); ``nyquist``: the characteristic
    ``N = N_c + Q Delta`` of the loop with the DOB, ``N_c = 1 + P_meas C`` (1 without a
    controller), kept by each round's half plane (:func:`_nyquist_term`) and judged by its
    winding and distance (:func:`_nyquist_value`). For a Q that runs at ``dt`` (a design in
    z) both are those of the sampled loop: ``Delta_d`` of :func:`sampled_model_error` and the
    controller as it runs, ``C_d`` (Tustin).
    """
    def points(p, dt=None, m=m):
        if dt is None:
            resp = m.response if not m.through_loop else \
                m.response / zoh_and_delay(m.omega_rad_s, p.loop_dt_s, p.loop.delay_samples)
            delta = resp / freqresp(p.plant, m.omega_rad_s) - 1.0
            ctl = freqresp(p.controller, m.omega_rad_s) if p.controller is not None else 0.0
        else:
            resp, delta = sampled_model_error(p, m, dt)
            ctl = _sampled_controller(p, m.omega_rad_s, dt)
        if m.condition == "nyquist":
            return m.omega_rad_s, delta / (1.0 + resp * ctl)
        return m.omega_rad_s, m.margin * delta

    more = "" if m.margin == 1.0 else f" with margin {m.margin:g}"
    if m.condition == "nyquist":
        return _RS_DATA.with_key(
            f"rs:{m.name}", f"Nyquist condition{more} at the {m.omega_rad_s.size} measured "
                            f"points of {m.name}: N = 1 + P C + Q Delta turns less than 180 "
                            "deg from the loop without the DOB", points=points,
            point_value=_nyquist_value(m), point_term=_nyquist_term(m))
    return _RS_DATA.with_key(f"rs:{m.name}", f"max |Delta Q|{more} at the "
                                             f"{m.omega_rad_s.size} measured points of {m.name}",
                             points=points)


def costs_for(problem) -> dict[str, Cost]:
    """Every cost the problem defines, in a fixed order: the registry's, then ``rs:<name>``."""
    out = {k: c for k, c in REGISTRY.items() if c.applies(problem)}
    margins = _plant_margins(problem)
    for name, P, Delta in problem.plants:
        out[f"rs:{name}"] = _plant_cost(name, P, Delta, margins.get(name, 1.0))
    for m in problem.measurements:
        out[f"rs:{m.name}"] = _data_cost(m)
    return out


def resolve_key(key: str) -> str:
    """The current key of a cost (an alias maps to its new name)."""
    return ALIASES.get(key, key)


def hardable_keys() -> list[str]:
    """Costs a formulation may hold ``<= 1`` on request (the CLI's ``--hard`` choices)."""
    keys = [k for k, c in REGISTRY.items() if not c.condition and k not in ("eq35", "eq32")]
    return keys + [a for a, k in ALIASES.items() if k in keys]


def table_columns() -> list[str]:
    """The cost columns of tables and CSV: the equation costs, in equation order."""
    keys = [k for k, c in REGISTRY.items() if k.startswith("eq") and c.certified_by is None]
    return sorted(keys, key=lambda k: int(k[2:]))


def certified_keys(problem) -> list[str]:
    """The costs of a problem that get a certificate of their own."""
    return [k for k, c in costs_for(problem).items() if c.certified_by is None]


