"""The plants a loop is simulated on: ``P_n``, every ``[[plants]]`` entry, a model of each sweep.

A time simulation needs a model, and a measured sweep is only a frequency response. So that
a resonance the user measured appears in the time domain too, each ``[[measurements]]`` entry
gets a stable model fitted to all of its points (:func:`qdesign.problem.fit.nominal` over the
measured band, a pure delay beside it as a Pade approximation), simulated only when the fit
explains the data within :data:`MEASURED_FIT_TOLERANCE` rms; its error is carried with it
and shown wherever its runs are. Data measured through the digital loop
(``through_loop = true``) hold the hold (ZOH), the loop's delays and the sensor already: they
are divided out first, so the simulated loop does not add them twice.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import ProblemError
from ..core.heavy import ct
from ..core.lti import freqresp
from ..problem.costs import zoh_and_delay
from ..problem.fit import nominal
from ..problem.measurement import from_frd

__all__ = ["LoopPlant", "loop_plants", "measured_model", "describe_fit", "MEASURED_FIT_TOLERANCE",
           "MEASURED_MAX_ORDER", "MAX_PADE_ORDER"]

#: rms relative error over a sweep's band within which its fitted model is simulated
MEASURED_FIT_TOLERANCE = 0.05
#: the most poles a sweep's model may have
MEASURED_MAX_ORDER = 12
#: two rms errors are "about as good" within this fraction of the larger, or ORDER_FLOOR
ORDER_SLACK = 0.1
#: an rms error difference below which the data cannot tell two models apart in a simulation
ORDER_FLOOR = 1e-3
#: the highest Pade order of a fitted delay (enough for a delay of ~3 samples to Nyquist)
MAX_PADE_ORDER = 10


@dataclass(frozen=True)
class LoopPlant:
    """A plant a loop is simulated on.

    Attributes
    ----------
    name : str
        The label of its runs: ``nominal``, a ``[[plants]]`` name, ``<measurement> (fit)``.
    plant : control.StateSpace or None
        The true plant (None: the problem's ``P_n``).
    source : str
        ``nominal``, ``plants`` or ``measurement``.
    fit_rms, fit_max : float or None
        For a sweep's model: its rms and largest relative error ``|P_fit / P_meas - 1|`` over
        every measured point used (delay included, as simulated).
    order : int or None
        For a sweep's model: its poles (the Pade delay's apart).
    delay_s : float
        For a sweep's model: the fitted pure delay (simulated as a Pade approximation).
    """

    name: str
    plant: ct.StateSpace | None
    source: str
    fit_rms: float | None = None
    fit_max: float | None = None
    order: int | None = None
    delay_s: float = 0.0

    def to_dict(self) -> dict:
        """Its description for a JSON record (no model)."""
        return {"name": self.name, "source": self.source, "fit_rms": self.fit_rms,
                "fit_max": self.fit_max, "order": self.order, "delay_s": self.delay_s}


def describe_fit(p: dict) -> str:
    """One line on a sweep's model (:meth:`LoopPlant.to_dict`): poles, delay, its error."""
    delay = f" and a {p['delay_s']:.3g} s delay" if p.get("delay_s") else ""
    return (f"{p['name']}: a model of {p['order']} poles{delay} fitted to the sweep, simulated "
            f"in its place (relative error {100 * p['fit_rms']:.3g}% rms, "
            f"{100 * p['fit_max']:.3g}% at most, at the measured points)")


def _plant_response(problem, m):
    """``(omega, P_meas(j omega))`` of a measurement as the continuous plant alone.

    Data measured through the digital loop are divided by the hold, the loop's delays and
    the sensor (the simulation adds them); only their points below Nyquist are used.
    """
    w, resp = m.omega_rad_s, np.asarray(m.response, complex)
    if not m.through_loop:
        return w, resp
    dt = problem.loop_dt_s
    keep = w < np.pi / dt
    w, resp = w[keep], resp[keep]
    resp = resp / zoh_and_delay(w, dt, problem.loop.delay_samples)
    if problem.loop.sensor is not None:
        resp = resp / freqresp(ct.tf(problem.loop.sensor.num, problem.loop.sensor.den), w)
    return w, resp


def about(rms: float) -> float:
    """How much worse than ``rms`` a model may be and count as about as good."""
    return max(ORDER_SLACK * rms, ORDER_FLOOR) if np.isfinite(rms) else 0.0


def measured_model(problem, m, *, tolerance: float = MEASURED_FIT_TOLERANCE,
                   max_order: int = MEASURED_MAX_ORDER) -> LoopPlant:
    """A stable model of measurement ``m`` to simulate the loop on.

    Parameters
    ----------
    problem : Problem
    m : qdesign.problem.measurement.Measurement
    tolerance : float
        The rms relative error over the sweep's band the model must reach.
    max_order : int
        The most poles tried.

    Returns
    -------
    LoopPlant

    Raises
    ------
    ProblemError
        When no model of up to ``max_order`` poles explains the sweep within ``tolerance``,
        or the sweep has too few points; the message says which and by how much.
    """
    w, resp = _plant_response(problem, m)
    if w.size < 4:
        raise ProblemError(f"{m.name}: {w.size} measured points below Nyquist: too few for "
                           "a model to simulate")
    f = w / (2 * np.pi)
    data = from_frd(m.name, ct.frd(resp, w))
    band = (float(f[0]), float(f[-1]))
    # the best model the data allow, not the first within the tolerance: order after order,
    # each with and without a delay (a tolerance nothing reaches makes nominal() try both),
    # until two more poles in a row gain nothing; then the lowest order about as good
    fits, stale = [], 0
    for n in range(1, min(max_order, w.size - 1) + 1):
        try:
            fit = nominal(data, order=n, band_hz=band, tolerance=1e-12, max_order=max_order,
                          delay=True)
        except ProblemError:  # every fit of this order degenerate
            continue
        best = min([x.shape_rms for x in fits], default=np.inf)
        stale = stale + 1 if fit.shape_rms > best - about(best) else 0
        fits.append(fit)
        if stale == 2:
            break
    if not fits:
        raise ProblemError(f"{m.name}: no model of up to {max_order} poles could be fitted "
                           "to the sweep (every fit degenerate)")
    least = min(x.shape_rms for x in fits)
    fitted = next(x for x in fits if x.shape_rms <= least + about(least))
    if fitted.delay_s > 0:  # a delay only where it buys more than the rational model alone
        plain = nominal(data, order=fitted.order, band_hz=band, tolerance=1e-12,
                        max_order=max_order, delay=False)
        if plain.shape_rms <= least + about(least):
            fitted = plain
    if fitted.shape_rms > tolerance:
        raise ProblemError(f"no model of up to {max_order} poles explains the data within "
                           f"{tolerance:.0%} rms (best: {least:.1%})")
    P = ct.ss(fitted.P)
    tau = float(fitted.delay_s)
    if tau > 0:
        dt = problem.loop_dt_s or problem.dt_s
        n = int(min(MAX_PADE_ORDER, max(1, np.ceil(tau * np.pi / dt) + 1)))
        P = ct.series(ct.ss(ct.tf(*ct.pade(tau, n))), P)
    err = np.abs(freqresp(P, w) / resp - 1.0)
    return LoopPlant(f"{m.name} (fit)", P, "measurement",
                     fit_rms=float(np.sqrt(np.mean(err ** 2))), fit_max=float(err.max()),
                     order=int(fitted.order), delay_s=tau)


def loop_plants(problem, *, measured: bool = True) -> tuple[list[LoopPlant], list[str]]:
    """Every plant the problem's loop is simulated on, and why a sweep has no model.

    Parameters
    ----------
    problem : Problem
    measured : bool
        Fit and add a model of each ``[[measurements]]`` entry.

    Returns
    -------
    plants : list of LoopPlant
        ``P_n`` first, then the ``[[plants]]`` entries, then the sweeps' models.
    notes : list of str
        One line per sweep left out (no model explains it).
    """
    out = [LoopPlant("nominal", None, "nominal")]
    out += [LoopPlant(n, ct.ss(P_i), "plants") for n, P_i, _ in problem.plants]
    notes = []
    if measured:
        for m in problem.measurements:
            try:
                out.append(measured_model(problem, m))
            except ProblemError as exc:
                notes.append(f"{m.name}: not simulated: {' '.join(str(exc).split())}")
    return out, notes
