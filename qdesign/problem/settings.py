"""The sampled loop a Q runs in, and how it is tested.

The tables ``[loop]``, ``[monte_carlo]``, ``[disturbance]`` and ``[pod]`` of a problem file.

Every default assumes nothing about a particular machine: no sensor dynamics, no delay
beyond the ZOH, a sample time from the problem's own corner frequencies, disturbances at
frequencies below the loop's crossover, a +-20% Monte Carlo on the plant's gain and time
constants. The paper's problem file states its own values (1 kHz, one sample of computation
and three of loop delay, the gyro of the pod, 0.7-1.3 / 0.5-2 spreads, the base rotation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..core.coeffs import Rational, rational_table
from ..core.errors import ProblemError
from ..core.options import check_count, check_positive
from ..core.podparams import pod_overrides

__all__ = ["LoopSettings", "MonteCarloSettings", "DisturbanceSettings", "PodSettings",
           "StepSpec", "NoiseSpec", "TimeSpecs", "POD_MODELS", "DISTURBANCE_AT",
           "nice_sample_time", "MAX_DELAY_SAMPLES"]

POD_MODELS = ("two-axes-gimbal",)
DISTURBANCE_AT = ("input", "output", "base")
MAX_DELAY_SAMPLES = 1000
# zeros of the sampled plant at least this far out are carried by Q_d ([loop] carry_zero_radius)
CARRY_ZERO_RADIUS = 0.9
MAX_MC_SAMPLES = 100_000


def _keys(table, what, known):
    if not isinstance(table, dict):
        raise ProblemError(f"[{what}] must be a table")
    unknown = set(table) - set(known)
    if unknown:
        raise ProblemError(f"[{what}] has unknown keys: {', '.join(sorted(unknown))}; known: "
                           f"{', '.join(sorted(known))}")


# Monte Carlo factors (gain, time constants) beyond these are no perturbation (1e300 was an
# internal error downstream)
MC_FACTOR_RANGE = (1e-3, 1e3)


def _range(value, what, *, integer=False, lower=0.0):
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ProblemError(f"{what} must be a [low, high] pair, got {value!r}")
    if integer:
        lo, hi = (check_count(v, what, lower=int(lower), upper=MAX_DELAY_SAMPLES) for v in value)
    else:
        lo, hi = (check_positive(v, what) for v in value)
    if lo > hi:
        raise ProblemError(f"{what} = {list(value)}: low is above high")
    if not integer and not MC_FACTOR_RANGE[0] <= lo <= hi <= MC_FACTOR_RANGE[1]:
        raise ProblemError(f"{what} = {list(value)}: factors must lie in "
                           f"[{MC_FACTOR_RANGE[0]:g}, {MC_FACTOR_RANGE[1]:g}] (a plant off by "
                           "more is not a perturbation of P_n)")
    return (lo, hi)


def nice_sample_time(f_fast_hz: float) -> float:
    """A 1-2-5 sample time at least 20 times faster than ``f_fast_hz``, rounded down."""
    t = 1.0 / (20.0 * f_fast_hz)
    e = math.floor(math.log10(t))
    for m in (5.0, 2.0, 1.0):
        if m * 10.0**e <= t:
            return m * 10.0**e
    return 10.0**e  # pragma: no cover


@dataclass(frozen=True)
class LoopSettings:
    """The digital loop: ``[loop]``.

    Attributes
    ----------
    dt_s : float or None
        Sample time. None: :func:`nice_sample_time` of the fastest corner of the plant and
        controller (stated in every result that uses it).
    computation_delay_samples : int
        Samples from measuring to applying a command (0: applied at once, the ideal ZOH).
    extra_delay_samples : int
        Further loop delay (transport, filters), in samples.
    sensor_noise_rms : float
        White noise added to every measured sample (output units, standard deviation).
    sensor : Rational or None
        Sensor dynamics from the plant output to the measurement (``[loop.sensor]``).
    dob_filters : str
        How the DOB's filters are sampled for a continuous Q (:mod:`qdesign.core.discrete`):
        ``exact`` (``Q_d P_nd^-1``), ``separate`` (``ZOH(Q P_n^-1)``) or ``auto`` (exact when
        the sampled plant is minimum phase). A Q designed in z is always exact.
    dob_delay_samples : int or None
        Samples of the loop's delay the DOB's model carries: its nominal plant is
        ``z^-d P_nd`` and ``Q_d`` carries ``z^-d``, so the estimate is exact on the sampled
        nominal loop with that delay. None (the default): the computation delay
        (``computation_delay_samples``), known exactly; the rest of the delay is model error.
        0 leaves the whole delay as model error (the DOB of the paper's Fig. 5).
    carry_zero_radius : float
        Zeros of the sampled nominal plant ``P_nd`` with ``|z| >=`` this are carried by
        ``Q_d`` instead of inverted by ``Q_d P_nd^-1`` (default :data:`CARRY_ZERO_RADIUS`,
        0.9). A sampling zero near ``z = -1`` (a plant of relative degree 2 sampled fast
        has one at -0.99) inverted is a pole of the DOB that rings near Nyquist, where
        every real plant differs from ``P_n``; carried, it is a zero of Q_d there. 1 carries
        only the zeros on or outside the unit circle (which are never inverted).
    """

    dt_s: float | None = None
    computation_delay_samples: int = 0
    extra_delay_samples: int = 0
    sensor_noise_rms: float = 0.0
    sensor: Rational | None = None
    dob_filters: str = "auto"
    dob_delay_samples: int | None = None
    carry_zero_radius: float = CARRY_ZERO_RADIUS

    @property
    def dob_delay(self) -> int:
        """Samples of delay in the DOB's nominal model (``dob_delay_samples``, resolved)."""
        return self.computation_delay_samples if self.dob_delay_samples is None \
            else self.dob_delay_samples

    @property
    def delay_samples(self) -> int:
        """Samples between computing a command and applying it."""
        return self.computation_delay_samples + self.extra_delay_samples

    @classmethod
    def from_table(cls, table) -> LoopSettings:
        """Parse ``[loop]``."""
        if isinstance(table, dict) and ("num" in table or "den" in table):
            raise ProblemError("[loop] now holds the sampled loop's settings; the open loop L "
                               "of eqs. (27)-(33) moved to [open_loop]")
        _keys(table, "loop", ("dt_s", "computation_delay_samples", "extra_delay_samples",
                              "sensor_noise_rms", "sensor", "dob_filters",
                              "dob_delay_samples", "carry_zero_radius"))
        dob = table.get("dob_filters", "auto")
        if dob not in ("auto", "exact", "separate"):
            raise ProblemError(f"loop.dob_filters must be auto, exact or separate, got {dob!r}")
        dt = table.get("dt_s")
        if dt is not None:
            dt = check_positive(dt, "loop.dt_s", upper=10.0)
            if dt < 1e-7:
                raise ProblemError(f"loop.dt_s = {dt:g} s is below the supported 1e-7 s")
        noise = table.get("sensor_noise_rms", 0.0)
        if isinstance(noise, bool) or not isinstance(noise, (int, float)) or \
                not math.isfinite(noise) or noise < 0:
            raise ProblemError(f"loop.sensor_noise_rms must be a finite number >= 0, got "
                               f"{noise!r}")
        sensor = None
        if "sensor" in table:
            sensor = rational_table(table["sensor"], "loop.sensor")
            if sensor.relative_degree < 0:
                raise ProblemError("loop.sensor is improper")
            if sensor.is_zero:
                raise ProblemError("loop.sensor is identically zero")
            sensor.require_stable("poles", "a sensor must be stable")
        comp = check_count(table.get("computation_delay_samples", 0),
                           "loop.computation_delay_samples", lower=0, upper=100)
        extra = check_count(table.get("extra_delay_samples", 0), "loop.extra_delay_samples",
                            lower=0, upper=MAX_DELAY_SAMPLES)
        dob_delay = None
        if "dob_delay_samples" in table:
            dob_delay = check_count(table["dob_delay_samples"], "loop.dob_delay_samples",
                                    lower=0, upper=100)
            if dob_delay > comp + extra:
                raise ProblemError(f"loop.dob_delay_samples = {dob_delay} is more than the "
                                   f"loop's delay ({comp} + {extra} samples)")
        carry = table.get("carry_zero_radius", CARRY_ZERO_RADIUS)
        if isinstance(carry, bool) or not isinstance(carry, (int, float)) or \
                not 0.0 < carry <= 1.0:
            raise ProblemError(f"loop.carry_zero_radius must be a number in (0, 1], got "
                               f"{carry!r}")
        return cls(dt, comp, extra, float(noise), sensor, dob, dob_delay, float(carry))


@dataclass(frozen=True)
class MonteCarloSettings:
    """What the Monte Carlo perturbs and how much: ``[monte_carlo]``.

    Each sample draws, in this order, a gain factor, a factor on the time constant of each
    non-zero pole (real poles and complex pairs, slowest first; a pair's natural frequency is
    divided by it, its damping kept; poles at the origin are kept) and the loop's extra
    delay in samples, all uniform.

    Attributes
    ----------
    samples : int
    seed : int
    gain : (float, float)
        Range of the gain factor.
    time_constants : tuple of (float, float)
        One range per non-zero pole group, slowest first, or a single range for all.
    extra_delay_samples : (int, int) or None
        Range of the extra loop delay (None: the loop's own, not perturbed).
    """

    samples: int = 200
    seed: int = 0
    gain: tuple = (0.8, 1.2)
    time_constants: tuple = ((0.8, 1.2),)
    extra_delay_samples: tuple | None = None

    @classmethod
    def from_table(cls, table) -> MonteCarloSettings:
        """Parse ``[monte_carlo]``."""
        _keys(table, "monte_carlo", ("samples", "seed", "gain", "time_constants",
                                     "extra_delay_samples"))
        out = {"samples": check_count(table.get("samples", 200), "monte_carlo.samples",
                                      upper=MAX_MC_SAMPLES),
               "seed": check_count(table.get("seed", 0), "monte_carlo.seed", lower=0,
                                   upper=2**63 - 1)}
        if "gain" in table:
            out["gain"] = _range(table["gain"], "monte_carlo.gain")
        if "time_constants" in table:
            tc = table["time_constants"]
            if isinstance(tc, (list, tuple)) and tc and all(isinstance(x, (list, tuple))
                                                           for x in tc):
                out["time_constants"] = tuple(_range(x, f"monte_carlo.time_constants[{i}]")
                                              for i, x in enumerate(tc))
            else:
                out["time_constants"] = (_range(tc, "monte_carlo.time_constants"),)
        if "extra_delay_samples" in table:
            out["extra_delay_samples"] = _range(table["extra_delay_samples"],
                                                "monte_carlo.extra_delay_samples", integer=True)
        return cls(**out)

    def to_dict(self) -> dict:
        """Plain-dict form."""
        return {"samples": self.samples, "seed": self.seed, "gain": list(self.gain),
                "time_constants": [list(r) for r in self.time_constants],
                "extra_delay_samples": None if self.extra_delay_samples is None
                else list(self.extra_delay_samples)}


@dataclass(frozen=True)
class DisturbanceSettings:
    """The disturbances the loop is tested with: ``[disturbance]``.

    Attributes
    ----------
    freq_hz : tuple of float or None
        Sinusoid frequencies (None: a third, a tenth and a thirtieth of the loop's crossover,
        two significant digits).
    amplitude : float
        Amplitude of the sinusoids and of the step (plant input or output units).
    at : str
        ``"input"`` (a torque on the plant input), ``"output"``, or ``"base"`` (the rotating
        platform of the two-axes gimbal pod; needs ``[pod]``).
    step : bool
        Also test a step disturbance.
    """

    freq_hz: tuple | None = None
    amplitude: float = 1.0
    at: str = "input"
    step: bool = True

    @classmethod
    def from_table(cls, table) -> DisturbanceSettings:
        """Parse ``[disturbance]``."""
        _keys(table, "disturbance", ("freq_hz", "amplitude", "at", "step"))
        out = {}
        if "freq_hz" in table:
            f = table["freq_hz"]
            if not isinstance(f, (list, tuple)) or not f:
                raise ProblemError("disturbance.freq_hz must be a non-empty list of numbers")
            if len(f) > 50:
                raise ProblemError("disturbance.freq_hz holds more than 50 frequencies")
            out["freq_hz"] = tuple(check_positive(v, f"disturbance.freq_hz[{i}]", upper=1e9)
                                   for i, v in enumerate(f))
        if "amplitude" in table:
            out["amplitude"] = check_positive(table["amplitude"], "disturbance.amplitude")
        if "at" in table:
            if table["at"] not in DISTURBANCE_AT:
                raise ProblemError(f"disturbance.at must be one of {', '.join(DISTURBANCE_AT)},"
                                   f" got {table['at']!r}")
            out["at"] = table["at"]
        if "step" in table:
            if not isinstance(table["step"], bool):
                raise ProblemError("disturbance.step must be true or false")
            out["step"] = table["step"]
        return cls(**out)


@dataclass(frozen=True)
class PodSettings:
    """A nonlinear plant model the problem selects instead of its linear plant: ``[pod]``.

    Attributes
    ----------
    model : str
        ``"two-axes-gimbal"``: the pod of the paper's Section II (rigid body, friction per
        direction, current loop, gyro); see :mod:`qdesign.core.podparams`.
    params : dict
        Overrides of :class:`qdesign.sim.GimbalParams` fields (numbers, ``drive``,
        ``friction_model``).
    """

    model: str = "two-axes-gimbal"
    params: dict = field(default_factory=dict)

    @classmethod
    def from_table(cls, table) -> PodSettings:
        """Parse ``[pod]``; parameter names are checked against the pod model's."""
        if not isinstance(table, dict):
            raise ProblemError("[pod] must be a table")
        model = table.get("model")
        if model not in POD_MODELS:
            raise ProblemError(f"pod.model must be one of {', '.join(POD_MODELS)}, got "
                               f"{model!r}")
        params = pod_overrides({k: v for k, v in table.items() if k != "model"})
        return cls(model, params)


# --- [specs]: time-domain specifications (qdesign.loop.timespec imposes and judges them) ----

_STEP_KEYS = ("at", "amplitude", "peak_max", "recovery_band", "recovery_time_s", "horizon_s",
              "undershoot_max")
_NOISE_KEYS = ("signal", "noise_rms", "rms_max")
_MARGIN_KEYS = ("disk_min",)
_QPOLES_KEYS = ("damping_min", "time_constant_max_s")
# the balanced disk margin alpha lies in (0, 2): alpha = 2 is a loop with |S - 1/2| <= 1/2,
# the best any loop has
DISK_MAX = 2.0


def _choice(table, key, what, options):
    """``table[key]`` (default the first option), one of ``options``."""
    v = table.get(key, options[0])
    if v not in options:
        raise ProblemError(f"specs.{what}.{key} must be "
                           + " or ".join(f"'{o}'" for o in options) + f", got {v!r}")
    return v


def _number(table, key, what, *, required=False, default=None):
    if key not in table:
        if required:
            raise ProblemError(f"[specs.{what}] needs {key}")
        return default
    return check_positive(table[key], f"specs.{what}.{key}")


@dataclass(frozen=True)
class StepSpec:
    """A step of load: ``[specs.step]``.

    Attributes
    ----------
    at : str
        ``"input"`` (a load torque, the default) or ``"output"`` of the plant.
    amplitude : float
        The step's size (the plant input's units, or the output's).
    peak_max : float or None
        ``|y| <= peak_max`` at every sample (the plant output's units).
    recovery_band, recovery_time_s : float or None
        ``|y| <= recovery_band`` at every sample from ``recovery_time_s`` after the step on.
    horizon_s : float or None
        How long the design imposes the response sample by sample (default: until the
        nominal response's slowest mode has decayed :data:`HORIZON_DECAY`); the certificate
        covers every later sample with its tail bound.
    undershoot_max : float or None
        How far the response may swing to the side opposite its first deviation (the
        direction the load pushes the output before the loop acts): ``-s y <= undershoot_max``
        at every sample, ``s`` the sign of the first nonzero sample. Needs ``peak_max``: the
        response then lies in ``[-undershoot_max, peak_max]`` along ``s`` (within the
        recovery band after its time).
    references : control.StateSpace or None
        The Q_d (in z) about which the convex route's current round linearises each
        ``[[plants]]`` entry's step response (:mod:`qdesign.loop.timespec`; set by the route,
        never read from a file).
    """

    at: str = "input"
    amplitude: float = 1.0
    peak_max: float | None = None
    recovery_band: float | None = None
    recovery_time_s: float | None = None
    horizon_s: float | None = None
    undershoot_max: float | None = None
    references: object = field(default=None, compare=False, repr=False)

    @classmethod
    def from_table(cls, t) -> StepSpec:
        """Parse ``[specs.step]``."""
        _keys(t, "specs.step", _STEP_KEYS)
        s = cls(_choice(t, "at", "step", ("input", "output")),
                _number(t, "amplitude", "step", default=1.0),
                _number(t, "peak_max", "step"), _number(t, "recovery_band", "step"),
                _number(t, "recovery_time_s", "step"), _number(t, "horizon_s", "step"),
                _number(t, "undershoot_max", "step"))
        if s.undershoot_max is not None and s.peak_max is None:
            raise ProblemError("specs.step.undershoot_max needs peak_max (the response is held "
                               "in [-undershoot_max, peak_max] along its first deviation)")
        if s.peak_max is None and s.recovery_band is None:
            raise ProblemError("[specs.step] needs peak_max or recovery_band (with "
                               "recovery_time_s)")
        if (s.recovery_band is None) != (s.recovery_time_s is None):
            raise ProblemError("specs.step.recovery_band and recovery_time_s go together")
        if s.peak_max is not None and s.recovery_band is not None and \
                s.recovery_band > s.peak_max:
            raise ProblemError(f"specs.step.recovery_band = {s.recovery_band:g} is above "
                               f"peak_max = {s.peak_max:g}")
        if s.horizon_s is not None and s.recovery_time_s is not None and \
                not s.horizon_s > s.recovery_time_s:
            raise ProblemError("specs.step.horizon_s must be beyond recovery_time_s")
        return s

    def bounds(self, t_s: np.ndarray) -> np.ndarray:
        """The bound on ``|y|`` at the times ``t_s`` after the step (inf where none)."""
        b = np.full(t_s.shape, np.inf if self.peak_max is None else self.peak_max)
        if self.recovery_band is not None:
            b = np.where(t_s >= self.recovery_time_s * (1 - 1e-12),
                         np.minimum(b, self.recovery_band), b)
        return b

    def lower_bounds(self, t_s: np.ndarray) -> np.ndarray:
        """The bound on ``-s y`` (the swing against the first deviation) at ``t_s``.

        ``undershoot_max`` within :meth:`bounds`; :meth:`bounds` itself without it.
        """
        b = self.bounds(t_s)
        return b if self.undershoot_max is None else np.minimum(b, self.undershoot_max)

    def describe(self) -> str:
        """One line: what the spec asks."""
        parts = []
        if self.peak_max is not None:
            parts.append(f"|y| <= {self.peak_max:g}")
        if self.undershoot_max is not None:
            parts.append(f"undershoot <= {self.undershoot_max:g}")
        if self.recovery_band is not None:
            parts.append(f"|y| <= {self.recovery_band:g} from {self.recovery_time_s * 1e3:g} ms")
        return f"a step of {self.amplitude:g} at the plant {self.at}: " + ", ".join(parts)


@dataclass(frozen=True)
class NoiseSpec:
    """The noise the DOB puts on the command (or the output): ``[specs.noise]``.

    Attributes
    ----------
    signal : str
        ``"command"`` (the controller's output u, the default) or ``"output"`` (the plant's).
    noise_rms : float or None
        White sensor noise per sample (standard deviation, the output's units); default
        ``[loop] sensor_noise_rms``.
    rms_max : float
        The bound on the signal's rms.
    """

    signal: str = "command"
    noise_rms: float | None = None
    rms_max: float = 1.0

    @classmethod
    def from_table(cls, t) -> NoiseSpec:
        """Parse ``[specs.noise]``."""
        _keys(t, "specs.noise", _NOISE_KEYS)
        return cls(_choice(t, "signal", "noise", ("command", "output")),
                   _number(t, "noise_rms", "noise"),
                   _number(t, "rms_max", "noise", required=True))

    def sigma(self, loop: LoopSettings) -> float:
        """The noise rms this spec uses (``noise_rms``, or the loop's sensor noise)."""
        return self.noise_rms if self.noise_rms is not None else loop.sensor_noise_rms

    def describe(self, loop: LoopSettings) -> str:
        """One line: what the spec asks."""
        return (f"rms of the {self.signal} <= {self.rms_max:g} with sensor noise of rms "
                f"{self.sigma(loop):g}")


@dataclass(frozen=True)
class MarginSpec:
    """A disk margin every sampled loop must keep: ``[specs.margin]``.

    Attributes
    ----------
    disk_min : float
        The smallest balanced (skew 0) disk margin ``alpha`` of the loop broken at the plant
        input, ``1 / max |S - 1/2|`` (:func:`qdesign.loop.margins.disk_alpha`), on the nominal
        plant, every ``[[plants]]`` entry and every measurement: ``0 < disk_min < 2``.
        ``alpha = 0.5`` guarantees gains from -4.4 dB to +4.4 dB and 28 degrees of phase.
    references : control.StateSpace or None
        The DOB (in z) whose loops centre the half planes of the current round of the convex
        route (:mod:`qdesign.loop.diskspec`; set by the route, never read from a file).
    extra_rad_s : dict or None
        Frequencies the route added to a loop's grid (the exact peaks between its points).
    """

    disk_min: float = 0.5
    references: object = field(default=None, compare=False, repr=False)
    extra_rad_s: dict | None = field(default=None, compare=False, repr=False)

    @classmethod
    def from_table(cls, t) -> MarginSpec:
        """Parse ``[specs.margin]``."""
        _keys(t, "specs.margin", _MARGIN_KEYS)
        alpha = _number(t, "disk_min", "margin", required=True)
        if not alpha < DISK_MAX:
            raise ProblemError(f"specs.margin.disk_min = {alpha:g} must be below {DISK_MAX:g} "
                               "(no loop has a larger balanced disk margin: |S - 1/2| >= 1/2 "
                               "somewhere)")
        return cls(float(alpha))

    def describe(self) -> str:
        """One line: what the spec asks."""
        return (f"disk margin >= {self.disk_min:g} on every sampled loop (P_n, [[plants]], "
                "the data)")


@dataclass(frozen=True)
class QPolesSpec:
    """How Q's own modes may ring and linger: ``[specs.q_poles]``.

    A pole ``p`` of a continuous Q (``ln(z) / dt`` of a pole ``z`` of Q_d) has damping
    ``-Re p / |p|`` and time constant ``-1 / Re p``; a Q_d pole at ``z = 0`` dies in one
    sample, one on the negative real axis rings at Nyquist (damping ``-ln|z| / |ln z|``).

    Attributes
    ----------
    damping_min : float or None
        The least damping of any pole, in (0, 1].
    time_constant_max_s : float or None
        The longest time constant of any pole (s).
    """

    damping_min: float | None = None
    time_constant_max_s: float | None = None

    @classmethod
    def from_table(cls, t) -> QPolesSpec:
        """Parse ``[specs.q_poles]``."""
        _keys(t, "specs.q_poles", _QPOLES_KEYS)
        s = cls(_number(t, "damping_min", "q_poles"),
                _number(t, "time_constant_max_s", "q_poles"))
        if s.damping_min is None and s.time_constant_max_s is None:
            raise ProblemError("[specs.q_poles] needs damping_min or time_constant_max_s")
        if s.damping_min is not None and s.damping_min > 1.0:
            raise ProblemError(f"specs.q_poles.damping_min = {s.damping_min:g} is above 1 (a "
                               "real pole's damping, the most any pole has)")
        return s

    def describe(self) -> str:
        """One line: what the spec asks."""
        parts = []
        if self.damping_min is not None:
            parts.append(f"damping >= {self.damping_min:g}")
        if self.time_constant_max_s is not None:
            parts.append(f"time constant <= {self.time_constant_max_s * 1e3:g} ms")
        return "every pole of Q: " + ", ".join(parts)


@dataclass(frozen=True)
class TimeSpecs:
    """The ``[specs]`` table: a step spec, a noise spec, a disk margin, Q's poles, or any.

    Attributes
    ----------
    step, noise, margin, q_poles : spec or None
    objective : str or None
        ``"step"`` or ``"noise"`` (``[specs] objective``): the design in z minimises that
        spec's ratio to its bound (the step's envelope scaled, or the rms over ``rms_max``)
        with eq. (35) held at most 1, instead of minimising eq. (35) with the spec held.
        None: every spec is a constraint.
    """

    step: StepSpec | None = None
    noise: NoiseSpec | None = None
    margin: MarginSpec | None = None
    q_poles: QPolesSpec | None = None
    objective: str | None = None

    @classmethod
    def from_table(cls, table) -> TimeSpecs | None:
        """Parse ``[specs]`` (None when absent or empty)."""
        if not table:
            return None
        if not isinstance(table, dict):
            raise ProblemError("[specs] must be a table")
        unknown = set(table) - {"step", "noise", "margin", "q_poles", "objective"}
        if unknown:
            raise ProblemError(f"[specs] has unknown keys: {', '.join(sorted(unknown))}; "
                               "known: step, noise, margin, q_poles, objective")
        out = cls(StepSpec.from_table(table["step"]) if "step" in table else None,
                  NoiseSpec.from_table(table["noise"]) if "noise" in table else None,
                  MarginSpec.from_table(table["margin"]) if "margin" in table else None,
                  QPolesSpec.from_table(table["q_poles"]) if "q_poles" in table else None,
                  _spec_objective(table))
        if out.objective == "step" and out.step.undershoot_max is not None:
            raise ProblemError("[specs] objective = 'step' scales the step's envelope; it does "
                               "not take specs.step.undershoot_max (hold the undershoot as a "
                               "constraint: leave objective out)")
        return out

    @property
    def keys(self) -> list[str]:
        """The keys of the specs given: ``td:step``, ``td:noise``, ``dm:disk``, ``td:q_poles``."""
        return [k for k, s in zip(SPEC_KEYS, (self.step, self.noise, self.margin, self.q_poles))
                if s is not None]

    @property
    def objective_key(self) -> str | None:
        """The key of the spec minimised (``td:step``, ``td:noise``, ``td:q_poles``), or None."""
        return None if self.objective is None else f"td:{self.objective}"


# what [specs] objective may name: the specs whose ratio the SOCP in z can minimise, and Q's
# slowest time constant (a search over the basis poles, qdesign.routes.socp)
SPEC_OBJECTIVES = ("step", "noise", "q_poles")


def _spec_objective(table) -> str | None:
    obj = table.get("objective")
    if obj is None:
        return None
    if not isinstance(obj, str) or obj not in SPEC_OBJECTIVES:
        raise ProblemError(f"[specs] objective must be one of {', '.join(SPEC_OBJECTIVES)} "
                           f"(the spec the design minimises), got {obj!r}")
    if obj not in table:
        raise ProblemError(f"[specs] objective = {obj!r} needs a [specs.{obj}] table (the "
                           "spec whose ratio to its bound is minimised)")
    if obj == "q_poles" and table["q_poles"].get("time_constant_max_s") is None:
        raise ProblemError("[specs] objective = 'q_poles' minimises Q's slowest time constant: "
                           "[specs.q_poles] needs time_constant_max_s (the longest it may be)")
    return obj


# the constraint keys of [specs], in table order; a key's prefix says what it judges
SPEC_KEYS = ("td:step", "td:noise", "dm:disk", "td:q_poles")
SPEC_PREFIXES = ("td:", "dm:")


def default_frequencies(crossover_hz: float, nyquist_hz: float | None) -> tuple:
    """Disturbance frequencies a thirtieth, a tenth and a third of a crossover (2 digits)."""
    out = []
    for div in (30.0, 10.0, 3.0):
        f = crossover_hz / div
        f = float(f"{f:.2g}")
        if nyquist_hz is None or f < 0.5 * nyquist_hz:
            out.append(f)
    return tuple(out) or (float(f"{crossover_hz / 30:.2g}"),)


def perturbation_groups(poles: np.ndarray) -> list:
    """Non-zero poles grouped as the Monte Carlo perturbs them: reals and conjugate pairs."""
    p = np.asarray(poles, complex)
    groups, used = [], np.zeros(p.size, bool)
    for i in np.argsort(np.abs(p)):
        if used[i] or abs(p[i]) == 0:
            used[i] = True
            continue
        used[i] = True
        if abs(p[i].imag) > 1e-9 * abs(p[i]):
            j = min((k for k in range(p.size) if not used[k]),
                    key=lambda k: abs(p[k] - np.conj(p[i])))
            used[j] = True
            groups.append((p[i], p[j]))
        else:
            groups.append((complex(p[i].real, 0.0),))
    return groups
