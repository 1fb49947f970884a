"""Simulation: the sampled loop of any problem, and the two-axes gimbal pod of Section II.

The simulator's loops are compiled by numba (:mod:`qdesign.sim.jit`), so importing this
package loads numba; the pod's parameters live in :mod:`qdesign.core.podparams`, below the
problem layer, which never imports this package.
"""

from ..core.podparams import DirectionalFriction, FrictionParams, GimbalParams, params_for_problem
from .controllers import CONTROLLERS, Controller, make_controller, tune_pid
from .linear import axis_model, current_to_rate, estimate_loop_delay, predicted_rate_response
from .podsim import simulate
from .record import Disturbance, Run, fit_sinusoid

__all__ = [
    "GimbalParams", "FrictionParams", "DirectionalFriction", "params_for_problem",
    "simulate", "Run", "Disturbance", "fit_sinusoid",
    "make_controller", "tune_pid", "Controller", "CONTROLLERS",
    "axis_model", "current_to_rate", "estimate_loop_delay", "predicted_rate_response",
]
