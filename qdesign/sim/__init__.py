"""Simulation of the two-axes gimbal pod (Section II) with the paper's four controllers."""

from .controllers import CONTROLLERS, Controller, make_controller, tune_pid
from .linear import axis_model, current_to_rate, estimate_loop_delay, predicted_rate_response
from .params import DirectionalFriction, FrictionParams, GimbalParams
from .simulate import SimResult, fit_sinusoid, simulate

__all__ = ["GimbalParams", "FrictionParams", "DirectionalFriction", "simulate", "SimResult",
           "fit_sinusoid", "make_controller", "tune_pid", "Controller", "CONTROLLERS",
           "axis_model", "current_to_rate", "estimate_loop_delay", "predicted_rate_response"]
