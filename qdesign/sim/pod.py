"""The two-axes gimbal pod, as the plant model a problem selects.

``[pod] model = "two-axes-gimbal"``: its parameters, sensor, linear prediction and simulated
runs.

The azimuth axis is the controlled loop; the elevation axis is held by the problem's own
controller in every run; the disturbance is the rotating platform's azimuth rate
(``[disturbance] at = "base"``, amplitude in deg/s).
"""

from __future__ import annotations

import numpy as np

from ..core.heavy import ct
from ..core.podparams import params_for_problem
from .controllers import make_controller
from .linear import gyro_model, predicted_rate_response
from .podsim import simulate

__all__ = ["params", "sensor", "predicted_db", "run"]


def params(problem, **changes):
    """The pod's :class:`qdesign.sim.GimbalParams` for ``problem`` (``[pod]``, ``[loop]``)."""
    P = params_for_problem(problem)
    return P.with_(**changes) if changes else P


def sensor(P) -> ct.StateSpace:
    """The gyro of the pod, the loop's sensor."""
    return ct.ss(gyro_model(P))


def predicted_db(P, controller, freqs_hz) -> dict:
    """Linear prediction of the azimuth suppression (dB) at each frequency, delays included."""
    resp = predicted_rate_response(P.linear(), controller, np.asarray(freqs_hz, float))
    return {f"{f:g}": float(20 * np.log10(abs(r))) for f, r in zip(freqs_hz, resp)}


def run(problem, P, controller, freqs_hz, seed: int = 0) -> list:
    """Simulated runs at each frequency (the elevation held by the problem's controller)."""
    elev = make_controller("C", problem, P.sample_time_s)
    return [simulate(P, controller, f, elevation_controller=elev, seed=seed) for f in freqs_hz]
