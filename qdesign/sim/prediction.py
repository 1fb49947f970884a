"""The linear prediction of a sampled loop's run, computed apart from the run.

A sinusoid's gain comes from the frequency-domain formula of the loop (the plant and sensor
sampled with a ZOH, the controller, the delay), an independent computation that the tests
hold the simulation to (0.1 dB); a step's final value from the steady state of the loop's
discrete system with the step generator held.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.heavy import ct

__all__ = ["predicted_response", "predicted_quantity"]


def predicted_response(loop, dist) -> complex:
    """Linear sampled-data prediction of the output over the disturbance (complex).

    Sinusoid: ``y / d`` at ``z = exp(j omega dt)`` in steady state,
    ``G_dy + P_d z^-d K G_dm / (1 - (S P)_d z^-d K)``; step: the final value over the step.

    Parameters
    ----------
    loop : qdesign.sim.sampled.SampledLoop
    dist : qdesign.sim.record.Disturbance
    """
    if dist.kind == "step":
        return _step_final_value(loop, dist)
    w = 2 * np.pi * dist.freq_hz
    z = np.exp(1j * w * loop.dt)
    P = ct.ss(loop.plant)
    S = ct.ss(loop.sensor) if loop.sensor is not None else ct.ss([], [], [], [[1.0]])
    g_dy = complex(P(1j * w)) if dist.at == "input" else 1.0
    g_dm = complex(S(1j * w)) * g_dy
    Pd = ct.c2d(P, loop.dt, "zoh")
    SPd = ct.c2d(ct.series(P, S), loop.dt, "zoh")
    k = complex(ct.ss(loop.K)(z))
    lag = z ** (-loop.delay)
    ym = g_dm / (1.0 - complex(SPd(z)) * lag * k)
    return g_dy + complex(Pd(z)) * lag * k * ym


def predicted_quantity(loop, dist) -> float:
    """The prediction of what a run measures: a sinusoid's gain (dB), a step's final value.

    The quantities of :data:`qdesign.sim.record.QUANTITIES`, from :func:`predicted_response`.
    """
    r = predicted_response(loop, dist)
    if dist.kind == "sine":
        return 20 * math.log10(max(abs(r), 1e-300))
    return float(r.real)


def _step_final_value(loop, dist) -> complex:
    A, _, Cy, _, _, _, _, ng = loop.closed_loop(dist)
    n = A.shape[0]
    gen = np.zeros(n, bool)
    na = loop.augmented(dist)[0].shape[0]
    gen[na - ng:na] = True
    keep = ~gen
    Arr = A[np.ix_(keep, keep)]
    Arg = A[np.ix_(keep, gen)]
    x_ss = np.linalg.solve(np.eye(keep.sum()) - Arr, Arg @ np.ones(ng))
    y = float(Cy[0, keep] @ x_ss + Cy[0, gen].sum())
    return complex(y / dist.amplitude)
