"""Problem files: loading and validating the TOML description of a Q-filter design problem.

A problem file holds transfer functions as tables with ``num`` and ``den`` (coefficients in
descending powers of s)::

    name = "my_axis"
    [plant]            # nominal plant P_n of the DOB (required)
    [controller]       # feedback controller C (optional; ``name`` labels it)
    [pseudo_plant]     # P~ of eq. (26) for the hinfsyn route (optional)
    [open_loop]        # L overriding C P_n in eqs. (27)-(33) (optional)
    [weights.W_PD]     # weight on 1 - Q, eq. (29) (required, proper)
    [weights.W_MD]     # weight on Q, eq. (34) (required; may be improper)
    [weights.W_P]      # closed-loop weights of eq. (23) (optional)
    [weights.W_M]
    [weights.W_T]      # bound on |Delta|: ||W_T Q|| < 1 is imposed (optional)
    [[plants]]         # more plants Q must keep the DOB stable for (optional, repeatable)
    [[measurements]]   # measured frequency responses, same condition (optional, repeatable)
    [loop]             # the sampled loop: dt_s, delays, sensor (qdesign.problem.settings)
    [monte_carlo]      # what compare perturbs
    [disturbance]      # what simulate and compare inject
    [pod]              # a nonlinear plant model instead of the linear plant (optional)
    [design.hinf]      # options of each route (qdesign.core.options)
    [design.socp]
    [design.certify]

The name ``paper`` selects the embedded problem of the paper's Section IV.

Validation runs in two steps: every check that needs only the numbers (types, ranges,
degrees, roots) runs with numpy alone, so a bad file is refused before python-control is
imported; then the python-control objects are built.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path

import numpy as np

from ..core.coeffs import (
    Rational,
    cancel_common,
    closed_rhp,
    coefficients,
    fmt_roots,
    rational_table,
)
from ..core.errors import ProblemError
from ..core.grid import characteristic_frequencies, crossover_rad_s, weight_crossover_rad_s
from ..core.heavy import ct
from ..core.io import read_text
from ..core.lti import improper_degree, relative_degree, tf_from_coeffs
from ..core.options import DesignOptions
from .blocks import Block, block_table, is_block_table, multiplied_out
from .measurement import Measurement, nyquist_refusal, parse_measurement
from .settings import (
    DisturbanceSettings,
    LoopSettings,
    MonteCarloSettings,
    PodSettings,
    TimeSpecs,
    default_frequencies,
    nice_sample_time,
    perturbation_groups,
)

__all__ = ["Problem", "load_problem", "problem_from_dict", "problem_from_toml_text",
           "embedded_data", "EMBEDDED_PROBLEMS", "validate_data", "as_problem"]

EMBEDDED_PROBLEMS = ("paper",)
TOP_LEVEL_KEYS = {"name", "description", "plant", "controller", "pseudo_plant", "open_loop",
                  "weights", "design", "plants", "measurements", "loop", "monte_carlo",
                  "disturbance", "pod", "specs"}
WEIGHT_NAMES = ("W_PD", "W_MD", "W_P", "W_M", "W_T")
REQUIRED_WEIGHTS = ("W_PD", "W_MD")
# a [[plants]] or [[measurements]] entry names its condition rs:<name>: these would take the
# place of the W_T condition (rs:W_T) or of the nominal plant in the simulation's tables
RESERVED_NAMES = (*WEIGHT_NAMES, "nominal")
MAX_EXTRA_PLANTS = 50


@dataclass(frozen=True)
class Problem:
    """A validated Q-filter design problem.

    Attributes
    ----------
    name : str
        Problem name (the file's ``name``, or the file stem).
    plant : control.TransferFunction
        Nominal plant ``P_n`` (proper, minimum phase: ``P_n^-1`` must be stable).
    weights : dict[str, control.TransferFunction]
        ``W_PD`` and ``W_MD`` always; ``W_P``, ``W_M`` and ``W_T`` when given.
    controller : control.TransferFunction, control.StateSpace or None
        Feedback controller ``C`` (continuous; a controller given in z is its continuous
        equivalent, whose Tustin map at the loop's dt is the controller as given). A
        ``[controller]`` of zeros/poles or sections is a StateSpace, the series of its
        sections (:mod:`qdesign.problem.blocks`), never multiplied out.
    controller_name : str
        Its label in tables and figures (``[controller] name``, default ``"C"``).
    pseudo_plant : control.TransferFunction or None
        ``P~`` of eq. (26) for the hinfsyn route.
    open_loop : control.TransferFunction or None
        Open loop ``L`` of eqs. (27)-(33) when it overrides ``C P_n``.
    plants : tuple of (str, control.TransferFunction, control.TransferFunction)
        Extra plants ``(name, P_i, Delta_i)``, ``Delta_i = P_i / P_n - 1``.
    measurements : tuple of Measurement
        Measured plant responses (``[[measurements]]``).
    loop, monte_carlo, disturbance : settings objects
        See :mod:`qdesign.problem.settings`.
    pod : PodSettings or None
        A nonlinear plant model selected by the problem.
    specs : TimeSpecs or None
        Time-domain specifications (``[specs]``): imposed by the convex route in z and
        judged on every design in the sampled loop (:mod:`qdesign.loop.timespec`).
    options : DesignOptions
        The ``[design]`` table: options of each route.
    data : dict
        The validated document (measurements inline), to embed in a design's JSON.
    """

    name: str
    plant: object
    weights: dict
    controller: object = None
    controller_name: str = "C"
    pseudo_plant: object = None
    open_loop: object = None
    plants: tuple = ()
    measurements: tuple = ()
    loop: LoopSettings = field(default_factory=LoopSettings)
    monte_carlo: MonteCarloSettings = field(default_factory=MonteCarloSettings)
    disturbance: DisturbanceSettings = field(default_factory=DisturbanceSettings)
    pod: PodSettings | None = None
    options: DesignOptions = field(default_factory=DesignOptions)
    specs: TimeSpecs | None = None
    description: str = ""
    source: str = ""
    data: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def W_PD(self):  # noqa: N802 - the paper's symbol
        """Weight on ``1 - Q`` of eq. (29)."""
        return self.weights["W_PD"]

    @property
    def W_MD(self):  # noqa: N802
        """Weight on ``Q`` of eq. (34)."""
        return self.weights["W_MD"]

    @cached_property
    def L(self):  # noqa: N802
        """Open loop of eqs. (27)-(33): ``[open_loop]``, else ``C P_n``, else None."""
        if self.open_loop is not None:
            return self.open_loop
        if self.controller is not None:
            L = ct.series(ct.ss(self.controller), ct.ss(self.plant))
            # a factored controller (qdesign.problem.blocks) stays in state space: its product
            # polynomial is the ill-conditioned object the factored form avoids
            return L if isinstance(self.controller, ct.StateSpace) else ct.tf(L)
        return None

    @property
    def relative_degree(self) -> int:
        """Relative degree of ``P_n``; every admissible Q has at least this one."""
        return relative_degree(self.plant)

    @property
    def q_relative_degree(self) -> int:
        """Smallest relative degree of an admissible Q.

        That of ``P_n`` (so that ``Q P_n^-1`` is proper), the excess of W_MD (so that
        ``W_MD Q`` is), and at least 1.
        """
        return max(self.relative_degree, improper_degree(self.W_MD), 1)

    @cached_property
    def dt_s(self) -> float:
        """Sample time of the loop (s).

        ``[loop] dt_s``, else 20x the fastest plant/controller corner on a 1-2-5 scale
        (:func:`qdesign.problem.settings.nice_sample_time`).
        """
        if self.loop.dt_s is not None:
            return self.loop.dt_s

        f = characteristic_frequencies(self.plant, self.controller, self.open_loop)
        if f.size == 0:
            f = characteristic_frequencies(*self.weights.values())
        f_fast = float(f.max()) / (2 * np.pi) if f.size else 1.0
        return nice_sample_time(f_fast)

    @property
    def loop_dt_s(self) -> float | None:
        """The sample time the DOB runs at, or None when there is no sampled loop.

        ``[loop] dt_s``; else, when the problem has a ``[controller]``, the derived
        :attr:`dt_s`: its loop runs there, so the default design is made for it (in z) and
        every design is judged there, never designed one way and judged another. A problem
        without a controller has no loop to close: its designs are continuous.
        """
        if self.loop.dt_s is not None:
            return self.loop.dt_s
        return self.dt_s if self.controller is not None else None

    @property
    def dt_is_default(self) -> bool:
        """True when the sample time was derived, not given."""
        return self.loop.dt_s is None

    @cached_property
    def disturbance_freqs_hz(self) -> tuple:
        """Disturbance frequencies: ``[disturbance] freq_hz``, else below the crossover."""
        if self.disturbance.freq_hz is not None:
            return self.disturbance.freq_hz

        w = crossover_rad_s(self.L) if self.L is not None else None
        w = w or weight_crossover_rad_s(self)
        return default_frequencies(w / (2 * np.pi), 0.5 / self.dt_s)

    def with_measurements(self, *measurements: Measurement) -> Problem:
        """A copy with more measured responses (e.g. :func:`.measurement.from_frd`)."""
        names = {n for n, _, _ in self.plants} | {m.name for m in self.measurements}
        for m in measurements:
            if not isinstance(m, Measurement):
                raise ProblemError("with_measurements takes Measurement objects (e.g. "
                                   "qdesign.problem.measurement.from_frd), got a "
                                   f"{type(m).__name__}")
            if m.name in names:
                raise ProblemError(f"measurement {m.name!r}: duplicate name")
            names.add(m.name)
        ms = (*self.measurements, *measurements)
        data = {**self.data, "measurements": [m.to_dict() for m in ms]}
        return dataclasses.replace(self, measurements=ms, data=data)


def _weights(data) -> dict:
    wd = data.get("weights")
    if not isinstance(wd, dict):
        raise ProblemError("missing required table [weights] (with W_PD and W_MD)")
    for w in REQUIRED_WEIGHTS:
        if w not in wd:
            raise ProblemError(f"missing required table [weights.{w}]")
    unknown = set(wd) - set(WEIGHT_NAMES)
    if unknown:
        raise ProblemError(f"unknown weights: {', '.join(sorted(unknown))}; "
                           f"known: {', '.join(WEIGHT_NAMES)}")
    out = {}
    for w in WEIGHT_NAMES:
        if w not in wd:
            continue
        W = rational_table(wd[w], f"weights.{w}")
        if W.is_zero:
            raise ProblemError(f"weights.{w} is identically zero")
        W.require_stable("poles", "a weight must be stable")
        out[w] = W
    if out["W_PD"].relative_degree < 0:
        raise ProblemError("weights.W_PD is improper: W_PD (1 - Q) would be unbounded, "
                           "since 1 - Q tends to 1 at high frequency")
    if "W_P" in out and out["W_P"].relative_degree < 0:
        raise ProblemError("weights.W_P is improper: W_P S_clo would be unbounded (S_clo -> 1)")
    return out


def _plant(data) -> Rational:
    if "plant" not in data:
        raise ProblemError("missing required table [plant]")
    P = _rational_or_block(data["plant"], "plant")
    if P.is_zero:
        raise ProblemError("plant numerator is zero: P_n^-1 does not exist")
    if P.relative_degree < 0:
        raise ProblemError(f"plant is improper (relative degree {P.relative_degree}): "
                           "numerator degree exceeds denominator degree")
    P.require_stable("zeros", "non-minimum-phase, P_n^-1 would be unstable")
    return P


def _rational_or_block(table, what: str) -> Rational:
    """A plant table: num/den, or zeros/poles/gain or sections in s, multiplied out."""
    if is_block_table(table):
        num, den = multiplied_out(block_table(table, what))
        # the product meets every check a num/den table does (range, degree)
        return Rational(coefficients(list(num), f"{what} (multiplied out) num"),
                        coefficients(list(den), f"{what} (multiplied out) den"), what)
    return rational_table(table, what)


def _controller_in_z(table) -> tuple[Rational, float]:
    """A ``[controller]`` given in z at ``dt_s``: its continuous equivalent, and ``dt_s``.

    ``num``/``den`` are in descending powers of z. The equivalent is the inverse of the
    bilinear map ``z = (1 + s T/2) / (1 - s T/2)``, of the same order, whose Tustin
    discretisation at ``T`` (the simulator's and every sampled loop's) is the controller as
    given: the loop runs it unchanged, and ``C(j w)`` of the continuous costs (eqs. (27),
    (31)) is its response on the unit circle at the prewarped frequency.
    """
    dt = table["dt_s"]
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or \
            not 1e-7 <= dt <= 10.0:
        raise ProblemError(f"controller.dt_s must be a sample time from 1e-7 to 10 s, got "
                           f"{dt!r}")
    dt = float(dt)
    Cz = rational_table({k: v for k, v in table.items() if k in ("num", "den")}, "controller")
    if Cz.is_zero:
        raise ProblemError("controller is identically zero")
    if Cz.relative_degree < 0:
        raise ProblemError("controller is improper (a controller in z needs deg num <= deg "
                           "den)")
    n = Cz.den.size - 1
    at_minus_one = [p for p in Cz.poles() if abs(p + 1.0) < 1e-9]
    if at_minus_one:
        raise ProblemError("controller has a pole at z = -1: it has no continuous "
                           "equivalent (Tustin maps z = -1 to s = infinity)")
    # root by root (each z_i -> s_i = (2/T)(z_i - 1)/(z_i + 1); an integrator z = 1 -> s = 0
    # exactly), not by substituting into the coefficients, whose rounding moved the PI's
    # integrator to +1e-12 rad/s; a strictly proper C_d gets zeros at s = 2/T
    def to_s(roots):
        roots = np.asarray(roots, complex)
        out = (2.0 / dt) * (roots - 1.0) / (roots + 1.0)
        out[np.abs(roots - 1.0) < 1e-9] = 0.0
        return out

    zs = np.concatenate([to_s(Cz.zeros()), np.full(n - (Cz.num.size - 1), 2.0 / dt)])
    ps = to_s(Cz.poles())
    num, den = np.real(np.poly(zs)) if zs.size else np.ones(1), np.real(np.poly(ps))
    s0 = 1j * 0.1 / dt  # match the gain where both are well defined
    z0 = (1 + s0 * dt / 2) / (1 - s0 * dt / 2)
    k = (np.polyval(Cz.num, z0) / np.polyval(Cz.den, z0)) / (np.polyval(num, s0)
                                                              / np.polyval(den, s0))
    return Rational(num * float(np.real(k)), den, "controller"), dt


def _loop_tables(data, P: Rational):
    ctl = name = None
    ctl_dt = None
    if "controller" in data:
        table = data["controller"]
        if is_block_table(table):  # zeros/poles/gain or sections, in s or z (.blocks)
            ctl = block_table(table, "controller", extra_keys=("name",))
            ctl_dt = ctl.dt
            ctl.matrices()  # refuses a pole at z = -1 here, with numpy alone
        elif isinstance(table, dict) and "dt_s" in table:
            _keys_known(table, ("num", "den", "name", "dt_s"), "controller")
            ctl, ctl_dt = _controller_in_z(table)
        else:
            ctl = rational_table(table, "controller", extra_keys=("name",))
        name = data["controller"].get("name", "C")
        if not isinstance(name, str) or not name.strip() or len(name) > 40:
            raise ProblemError("controller.name must be a short non-empty string")
        if ctl.relative_degree < 0:
            raise ProblemError("controller is improper")
        if ctl.is_zero:
            raise ProblemError("controller is identically zero")
    ol = None
    if "open_loop" in data:
        ol = rational_table(data["open_loop"], "open_loop")
        if ol.relative_degree < 0:
            raise ProblemError("open_loop is improper")
    if ol is not None or ctl is not None:
        # the loop 1 + L must be stable for eqs. (27)-(33) to mean anything
        if ol is None and isinstance(ctl, Block):  # in state space: never multiplied out
            roots = _closed_loop_poles(ctl.matrices(), P)
        else:
            n, d = (ol.num, ol.den) if ol is not None else (np.polymul(ctl.num, P.num),
                                                             np.polymul(ctl.den, P.den))
            char = np.polyadd(d, n)
            roots = np.roots(char) if char.size > 1 else []
        bad = closed_rhp(roots)
        if bad.size:
            who = "the open loop" if ol is not None else "the controller"
            raise ProblemError(f"{who} does not stabilise the nominal loop: 1 + L has zeros in "
                               f"the closed right half plane ({fmt_roots(bad)})")
    return ctl, name or "C", ol, ctl_dt


def _closed_loop_poles(ctl_matrices, P: Rational) -> np.ndarray:
    """Poles of the unity negative feedback of ``C`` (state space) around ``P`` (num/den)."""
    Ac, Bc, Cc, Dc = ctl_matrices
    den = P.den / P.den[0]
    num = np.concatenate([np.zeros(den.size - P.num.size), P.num / P.den[0]])
    n = den.size - 1
    Dp = num[0]
    Ap = np.zeros((n, n))
    if n:
        Ap[0, :] = -den[1:]
        Ap[1:, :-1] = np.eye(n - 1)
    Bp = np.eye(n, 1)
    Cp = (num[1:] - Dp * den[1:]).reshape(1, n)
    # u = Cc xc + Dc e, e = -(Cp xp + Dp u): u = (Cc xc - Dc Cp xp) / (1 + Dc Dp)
    g = 1.0 / (1.0 + float(Dc[0, 0]) * Dp)
    Ku_c, Ku_p = g * Cc, -g * float(Dc[0, 0]) * Cp
    E_c, E_p = -Dp * Ku_c, -(Cp + Dp * Ku_p)  # e in terms of the states
    A = np.block([[Ap + Bp @ Ku_p, Bp @ Ku_c], [Bc @ E_p, Ac + Bc @ E_c]])
    return np.linalg.eigvals(A) if A.size else np.zeros(0)


def _keys_known(table, known, what):
    unknown = set(table) - set(known)
    if unknown:
        raise ProblemError(f"[{what}] has unknown keys: {', '.join(sorted(unknown))}")


def _pseudo_plant(data, P: Rational, W_MD: Rational):  # noqa: N803
    if "pseudo_plant" not in data:
        return None
    Pt = rational_table(data["pseudo_plant"], "pseudo_plant")
    if Pt.is_zero:
        raise ProblemError("pseudo_plant is identically zero")
    if Pt.relative_degree < P.relative_degree:
        raise ProblemError(f"pseudo_plant has relative degree {Pt.relative_degree}, below the "
                           f"plant's {P.relative_degree}: Q = P~K/(1+P~K) would make Q P_n^-1 "
                           "improper")
    if Pt.relative_degree < -W_MD.relative_degree:
        raise ProblemError(f"pseudo_plant has relative degree {Pt.relative_degree}, below the "
                           f"excess {-W_MD.relative_degree} of W_MD: W_MD P~ of eq. (36) would "
                           "be improper")
    for kind in ("poles", "zeros"):
        Pt.require_stable(kind, "eq. (26) needs P~ stable and minimum phase")
    return Pt


def _extra_plants(data, P: Rational) -> list:
    extra = data.get("plants", [])
    if not isinstance(extra, list) or not all(isinstance(t, dict) for t in extra):
        raise ProblemError("plants must be an array of tables ([[plants]]) with num and den")
    if len(extra) > MAX_EXTRA_PLANTS:
        raise ProblemError(f"{len(extra)} [[plants]]: more than the supported "
                           f"{MAX_EXTRA_PLANTS}")
    out = []
    for i, table in enumerate(extra):
        pname = table.get("name", f"plant{i + 1}")
        if not isinstance(pname, str) or not pname:
            raise ProblemError(f"plants[{i}].name must be a non-empty string")
        what = f"plants[{i}] ({pname})"
        if pname in RESERVED_NAMES:
            raise ProblemError(f"plants[{i}].name {pname!r} is reserved "
                               f"({', '.join(RESERVED_NAMES)}): its condition would stand in "
                               "for another")
        if any(pname == n for n, _, _ in out):
            raise ProblemError(f"plants[{i}]: duplicate name {pname!r}")
        margin = table.get("margin", 1.0)
        if isinstance(margin, bool) or not isinstance(margin, (int, float)) or \
                not math.isfinite(margin) or not 1.0 <= margin <= 100.0:
            raise ProblemError(f"{what}: margin must be a number from 1 to 100, got {margin!r}")
        Pi = _rational_or_block({k: v for k, v in table.items() if k not in ("name", "margin")},
                                what)
        if Pi.is_zero:
            raise ProblemError(f"{what} is identically zero")
        if Pi.relative_degree < P.relative_degree:
            raise ProblemError(f"{what} has relative degree {Pi.relative_degree}, below P_n's "
                               f"{P.relative_degree}: Delta = P/P_n - 1 would be improper")
        # Delta_i = (N_i D_n - N_n D_i) / (N_n D_i), with the poles P_i shares with P_n removed
        num = np.polysub(np.polymul(Pi.num, P.den), np.polymul(P.num, Pi.den))
        nz = np.flatnonzero(np.abs(num) > 1e-12 * np.abs(num).max(initial=0.0))
        if not nz.size:
            raise ProblemError(f"{what} equals the nominal plant")
        n, d = cancel_common(num[nz[0]:], np.polymul(P.num, Pi.den))
        # with a margin m the condition is m |Delta Q| <= 1: the target, not only a reading
        # (as on [[measurements]]); Delta is stored scaled, so every route imposes it
        Delta = Rational(n * float(margin), d, f"{what}: Delta = P/P_n - 1")
        Delta.require_stable("poles", "the small-gain test needs it stable")
        out.append((pname, Pi, Delta))
    return out


def _measurements(data, base_dir, taken) -> list:
    raw = data.get("measurements", [])
    if not isinstance(raw, list):
        raise ProblemError("measurements must be an array of tables ([[measurements]])")
    out = []
    for i, t in enumerate(raw):
        m = parse_measurement(t, i, base_dir)
        if m.name in RESERVED_NAMES:
            raise ProblemError(f"measurements[{i}].name {m.name!r} is reserved "
                               f"({', '.join(RESERVED_NAMES)}): its condition would stand in "
                               "for another")
        if m.name in taken or any(m.name == x.name for x in out):
            raise ProblemError(f"measurements[{i}]: duplicate name {m.name!r}")
        out.append(m)
    return out


def validate_data(data: dict, base_dir: Path | None = None) -> dict:
    """Every check of a parsed problem file that needs only numpy; returns the parts.

    Raises
    ------
    ProblemError
        On the first problem found, in one line.
    """
    if not isinstance(data, dict):
        raise ProblemError("a problem file must be a TOML table")
    unknown = set(data) - TOP_LEVEL_KEYS
    if unknown:
        hint = "; the open loop L moved to [open_loop]" if "loop" in unknown else ""
        raise ProblemError(f"unknown top-level keys: {', '.join(sorted(unknown))}{hint}")
    for key in ("name", "description"):
        if key in data and not isinstance(data[key], str):
            raise ProblemError(f"{key} must be a string")
    P = _plant(data)
    W = _weights(data)
    ctl, ctl_name, ol, ctl_dt = _loop_tables(data, P)
    Pt = _pseudo_plant(data, P, W["W_MD"])
    plants = _extra_plants(data, P)
    ms = _measurements(data, base_dir, {n for n, _, _ in plants})
    loop = LoopSettings.from_table(data.get("loop", {}))
    if ctl_dt is not None:
        # a controller given in z runs at its own sample time: that is the loop's
        if loop.dt_s is None:
            loop = dataclasses.replace(loop, dt_s=ctl_dt)
        elif abs(loop.dt_s - ctl_dt) > 1e-9 * ctl_dt:
            raise ProblemError(f"controller.dt_s = {ctl_dt:g} s differs from loop.dt_s = "
                               f"{loop.dt_s:g} s: the controller runs in the loop, at one "
                               "rate (give one, or the same)")
    mc = MonteCarloSettings.from_table(data.get("monte_carlo", {}))
    groups = perturbation_groups(P.poles())
    if len(mc.time_constants) not in (1, len(groups)):
        raise ProblemError(f"monte_carlo.time_constants has {len(mc.time_constants)} ranges; "
                           f"the plant has {len(groups)} non-zero poles or pole pairs (give "
                           "one range for all, or one per group, slowest first)")
    dist = DisturbanceSettings.from_table(data.get("disturbance", {}))
    if loop.dt_s is not None and dist.freq_hz is not None:
        nyq = 0.5 / loop.dt_s
        above = [f for f in dist.freq_hz if not f < nyq]
        if above:
            raise ProblemError(f"disturbance.freq_hz {above[0]:g} is not below the Nyquist "
                               f"frequency {nyq:g} Hz of loop.dt_s = {loop.dt_s:g} s")
    if loop.dt_s is not None:
        for m in ms:
            if nyquist_refusal(m, loop.dt_s):
                raise ProblemError(nyquist_refusal(m, loop.dt_s))
    pod = PodSettings.from_table(data["pod"]) if "pod" in data else None
    if dist.at == "base" and pod is None:
        raise ProblemError("disturbance.at = 'base' is the rotating platform of a [pod] model; "
                           "this problem has none")
    options = DesignOptions.from_table(data.get("design", {}))
    specs = TimeSpecs.from_table(data.get("specs"))
    if specs is not None:
        if ctl is None:
            raise ProblemError("[specs] are judged in the sampled loop: the problem needs a "
                               "[controller]")
        if specs.noise is not None and not specs.noise.sigma(loop) > 0:
            raise ProblemError("[specs.noise] needs noise_rms (or [loop] sensor_noise_rms > 0)")
    return {"specs": specs, "plant": P, "weights": W, "controller": ctl,
            "controller_name": ctl_name, "open_loop": ol, "pseudo_plant": Pt,
            "plants": plants, "measurements": ms,
            "loop": loop, "monte_carlo": mc, "disturbance": dist, "pod": pod,
            "options": options}


def _canonical(data: dict, measurements) -> dict:
    """The document with measurements inline (a design's JSON carries it whole)."""
    out = {k: v for k, v in data.items() if k != "measurements"}
    if measurements:
        out["measurements"] = [m.to_dict() for m in measurements]
    return out


def problem_from_dict(data: dict, *, name: str = "problem", source: str = "",
                      base_dir: Path | None = None) -> Problem:
    """Validate a parsed problem file and build a :class:`Problem`.

    Parameters
    ----------
    data : dict
        The parsed TOML document.
    name : str
        Fallback name when the document has none.
    source : str
        Where it came from, for messages.
    base_dir : pathlib.Path, optional
        Directory that relative measurement file paths are read from.

    Returns
    -------
    Problem

    Raises
    ------
    ProblemError
        On a missing required table, a value of the wrong type, NaN or inf, a coefficient out
        of range, a degree above the maximum, an improper plant, a plant with zeros in the
        closed right half plane (``P_n^-1`` must be stable), a weight with a pole there, an
        improper ``W_PD``, a controller that does not stabilise ``P_n``, a pseudo plant of
        lower relative degree than the plant, bad measurement data or settings.
    """
    parts = validate_data(data, base_dir)

    def tf(r: Rational | Block | None):
        if isinstance(r, Block):  # a factored block stays in state space (qdesign.problem.blocks)
            return ct.ss(*r.matrices())
        return None if r is None else tf_from_coeffs(r.num if r.num.size else [0.0], r.den,
                                                      what=r.what)

    pname = data.get("name", name)
    if not isinstance(pname, str) or not pname:
        raise ProblemError("name must be a non-empty string")
    plants = tuple((n, tf(Pi), tf(D)) for n, Pi, D in parts["plants"])
    return Problem(
        name=pname, plant=tf(parts["plant"]),
        weights={k: tf(v) for k, v in parts["weights"].items()},
        controller=tf(parts["controller"]), controller_name=parts["controller_name"],
        pseudo_plant=tf(parts["pseudo_plant"]), open_loop=tf(parts["open_loop"]),
        plants=plants, measurements=tuple(parts["measurements"]), loop=parts["loop"],
        monte_carlo=parts["monte_carlo"], disturbance=parts["disturbance"], pod=parts["pod"],
        options=parts["options"], specs=parts["specs"],
        description=str(data.get("description", "")),
        source=source, data=_canonical(data, parts["measurements"]))


def embedded_data(name: str) -> dict:
    """The parsed TOML of an embedded problem, to modify and pass to :func:`problem_from_dict`.

    Examples
    --------
    >>> d = embedded_data("paper")
    >>> d["weights"]["W_PD"]["num"]
    [5.0, 300.0]
    """
    if name not in EMBEDDED_PROBLEMS:
        raise ProblemError(f"no embedded problem {name!r}; known: {', '.join(EMBEDDED_PROBLEMS)}")
    text = resources.files("qdesign.problem").joinpath("files", f"{name}.toml").read_text("utf-8")
    return tomllib.loads(text)


def parse_toml(text: str, source: str) -> dict:
    """Parse TOML text; a syntax error becomes one line of :class:`ProblemError`."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError(f"{source} is not valid TOML: {' '.join(str(exc).split())}") from None
    except RecursionError:
        raise ProblemError(f"{source} is nested too deeply to be a problem file") from None


def problem_from_toml_text(text: str, *, name: str = "problem", source: str = "",
                           base_dir: Path | None = None) -> Problem:
    """Parse and validate a problem given as TOML text (see :func:`problem_from_dict`)."""
    return problem_from_dict(parse_toml(text, source or name), name=name, source=source,
                             base_dir=base_dir)


def _locate(spec) -> tuple[str, str, str, Path | None]:
    """``(text, source, stem, base_dir)`` of an embedded name or a file path."""
    if isinstance(spec, str) and spec in EMBEDDED_PROBLEMS:
        text = resources.files(__name__).joinpath("files", f"{spec}.toml").read_text("utf-8")
        return text, f"embedded:{spec}", spec, None
    path = Path(spec)
    if not path.exists():
        raise ProblemError(f"no problem file at {path} (and not an embedded name: "
                           f"{', '.join(EMBEDDED_PROBLEMS)})")
    return read_text(path, "problem file"), str(path), path.stem, path.resolve().parent


def check_problem_file(spec) -> dict:
    """Read, parse and validate a problem with numpy alone (fast: no python-control).

    Returns
    -------
    dict
        The parts of :func:`validate_data` and ``q_relative_degree``, the smallest relative
        degree of an admissible Q (:attr:`Problem.q_relative_degree`), for argument checks
        before any design.
    """
    text, source, _, base_dir = _locate(spec)
    data = parse_toml(text, source)
    parts = validate_data(data, base_dir)
    parts["q_relative_degree"] = max(parts["plant"].relative_degree,
                                     -parts["weights"]["W_MD"].relative_degree, 1)
    return parts


def load_problem(spec: str | Path) -> Problem:
    """Load a problem by embedded name (``"paper"``) or from a TOML file.

    Parameters
    ----------
    spec : str or pathlib.Path
        ``"paper"`` or the path of a problem file.

    Returns
    -------
    Problem

    Raises
    ------
    ProblemError
        If the file does not exist, cannot be read or decoded, is not valid TOML, or fails
        validation.

    Examples
    --------
    >>> p = load_problem("paper")
    >>> p.name, p.relative_degree, p.dt_s
    ('paper', 2, 0.001)
    """
    text, source, stem, base_dir = _locate(spec)
    return problem_from_toml_text(text, name=stem, source=source, base_dir=base_dir)


def as_problem(problem) -> Problem:
    """``problem`` itself, or the problem a name (``"paper"``) or a file path names.

    The library's entries (every route, :func:`qdesign.certify`, :func:`qdesign.lower_bound`,
    :func:`qdesign.compare`) take either.

    Raises
    ------
    ProblemError
        If it is neither a Problem nor a name or path of one.
    """
    if isinstance(problem, Problem):
        return problem
    if isinstance(problem, (str, Path)):
        return load_problem(problem)
    raise ProblemError(f"expected a qdesign Problem, a problem name or a file path, got "
                       f"{type(problem).__name__}")
