"""The record of one simulated run: the same for every loop qdesign simulates.

A run is a loop (its controller and plant), a disturbance, the traces at the samples (the
judged output ``y``, the command ``u``, the disturbance ``d``) and what is measured on them
after the loop has settled: the output's gain at the disturbance frequency (a sinusoid) or
its final value over the step, beside the loop's linear prediction of the same quantity.
The sampled loop of any problem (:mod:`qdesign.sim.sampled`) and the nonlinear gimbal pod
(:mod:`qdesign.sim.podsim`) both return a :class:`Run`, measured by :func:`measure`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..core.errors import ProblemError

__all__ = ["Disturbance", "Run", "measure", "fit_sinusoid", "step_response", "RECOVERY_BAND",
           "STEP_KEYS", "QUANTITIES"]

# a step's recovery: the output back within this fraction of its peak deviation for good
RECOVERY_BAND = 0.02
STEP_KEYS = ("step_peak", "step_peak_time_s", "step_recovery_time_s", "step_recovery_band")
# what a run measures: a sinusoid's gain from the disturbance to the output (dB), a step's
# final value of the output over the step (linear)
QUANTITIES = {"sine": "gain_db", "step": "final_value"}
_AT = ("input", "output", "base")


@dataclass(frozen=True)
class Disturbance:
    """A disturbance: a sinusoid or a step.

    Attributes
    ----------
    kind : str
        ``"sine"`` or ``"step"``.
    at : str
        Where it enters: ``"input"`` or ``"output"`` of the plant, or ``"base"`` (the pod's
        platform, turning under the gimbal).
    amplitude : float
        In the units of the output it is compared with.
    freq_hz : float or None
        For a sinusoid.
    """

    kind: str
    at: str
    amplitude: float
    freq_hz: float | None = None

    def __post_init__(self):
        if self.kind not in QUANTITIES:
            raise ProblemError(f"a disturbance is a 'sine' or a 'step', got {self.kind!r}")
        if self.at not in _AT:
            raise ProblemError(f"a disturbance enters at the plant's 'input' or 'output' or at "
                               f"the 'base', got {self.at!r}")
        if not (math.isfinite(self.amplitude) and self.amplitude >= 0):
            raise ProblemError(f"a disturbance's amplitude must be a finite number >= 0, got "
                               f"{self.amplitude!r}")
        if self.kind == "sine" and not (self.freq_hz is not None and math.isfinite(self.freq_hz)
                                        and self.freq_hz >= 0):
            raise ProblemError(f"a sinusoid needs a frequency >= 0 in Hz, got {self.freq_hz!r}")

    @property
    def label(self) -> str:
        """``"sine 3 Hz at input"`` or ``"step at output"``."""
        what = f"sine {self.freq_hz:g} Hz" if self.kind == "sine" else "step"
        return f"{what} at {self.at}"


@dataclass(frozen=True)
class Run:
    """One simulated run of a loop.

    Attributes
    ----------
    controller, plant : str
        Labels of the loop (``plant``: ``"nominal"``, a ``[[plants]]`` name, ``"pod"``).
    disturbance : Disturbance
    t_s, y, u, d : numpy.ndarray
        Sample instants, the judged output, the command and the disturbance at the samples.
    quantity : str
        ``"gain_db"`` (a sinusoid: ``20 log10`` of the fitted output amplitude over the
        disturbance amplitude) or ``"final_value"`` (a step: the output's final value over
        the step).
    value : float
        The simulated quantity.
    predicted : float or None
        The loop's linear prediction of the same quantity (None where none was computed).
    rms, peak : float
        Of the output after ``settle_s``.
    settle_s : float
        Start of the measurement window.
    units : str
        Of ``y``, ``d``, ``rms`` and ``peak`` (empty: the problem's own output units).
    traces : dict
        Further outputs at the samples, by name (the pod's elevation rate).
    info : dict
        How the run was made and measured (phase, step response, samples, ...).
    """

    controller: str
    plant: str
    disturbance: Disturbance
    t_s: np.ndarray
    y: np.ndarray
    u: np.ndarray
    d: np.ndarray
    quantity: str
    value: float
    predicted: float | None
    rms: float
    peak: float
    settle_s: float
    units: str = ""
    traces: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    @property
    def freq_hz(self) -> float | None:
        """The disturbance's frequency (None for a step)."""
        return self.disturbance.freq_hz

    def summary(self) -> dict:
        """The public JSON record of a run (a step's peak and recovery from its onset)."""
        out = {"controller": self.controller, "plant": self.plant,
               "disturbance": self.disturbance.label, "freq_hz": self.freq_hz,
               self.quantity: float(self.value)}
        if self.predicted is not None:
            out[f"predicted_{self.quantity}"] = float(self.predicted)
        out.update({"rms": float(self.rms), "peak": float(self.peak), "units": self.units})
        if self.disturbance.kind == "step":
            out.update({k: self.info[k] for k in STEP_KEYS if k in self.info})
        return out


def fit_sinusoid(t, x, freq_hz):
    """Least-squares ``a cos + b sin + c`` at ``freq_hz``: returns ``(amplitude, phase_rad)``."""
    w = 2 * np.pi * freq_hz
    M = np.column_stack([np.cos(w * t), np.sin(w * t), np.ones_like(t)])
    (a, b, _), *_ = np.linalg.lstsq(M, x, rcond=None)
    return float(np.hypot(a, b)), float(np.arctan2(-b, a))


def step_response(t, y, y_final) -> dict:
    """Peak and recovery of a step response measured from the step's onset (``t[0]``).

    ``step_peak``: the largest ``|y|`` (output units); ``step_recovery_time_s``: the time after
    which ``|y - y_final|`` stays within :data:`RECOVERY_BAND` of the peak deviation (None if
    it never does within the run); ``step_recovery_band``: that band, in output units.
    """
    y = np.asarray(y, float)
    t = np.asarray(t, float) - t[0]
    i = int(np.argmax(np.abs(y)))
    dev = np.abs(y - y_final)
    band = RECOVERY_BAND * float(np.max(dev)) if dev.size else 0.0
    out = np.flatnonzero(dev > band)
    recovery = None
    if out.size == 0:
        recovery = 0.0
    elif out[-1] + 1 < t.size:
        recovery = float(t[out[-1] + 1])
    return {"step_peak": float(abs(y[i])), "step_peak_time_s": float(t[i]),
            "step_recovery_time_s": recovery, "step_recovery_band": band}


def measure(t, y, dist: Disturbance, settle_s: float) -> tuple[float, float, float, dict]:
    """What a run measures on its output after ``settle_s``.

    Returns
    -------
    value : float
        A sinusoid's gain ``20 log10(fitted amplitude / dist.amplitude)`` (NaN when the
        disturbance is zero: nothing to compare with), or a step's final value (the mean of
        the window's last tenth) over the step.
    rms, peak : float
        Of ``y`` in the window.
    info : dict
        ``phase_rad`` and ``amplitude`` of the fit (sinusoid), or the step response
        (:func:`step_response`) and ``peak_ratio`` (step).
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    win = t >= settle_s
    yw = y[win]
    rms, peak = float(np.sqrt(np.mean(yw**2))), float(np.max(np.abs(yw)))
    if dist.kind == "sine":
        amp, phase = fit_sinusoid(t[win], yw, dist.freq_hz) if dist.freq_hz > 0 else (0.0, 0.0)
        value = (20 * math.log10(max(amp / dist.amplitude, 1e-300)) if dist.amplitude > 0
                 else float("nan"))
        return value, rms, peak, {"phase_rad": phase, "amplitude": amp}
    value = float(np.mean(yw[-max(1, yw.size // 10):])) / dist.amplitude
    info = step_response(t, y, value * dist.amplitude)
    info["peak_ratio"] = info["step_peak"] / dist.amplitude
    return value, rms, peak, info
