"""Simulation: the sampled loop of any problem, and the two-axes gimbal pod of Section II.

Names are imported when first used, so that reading a problem's ``[pod]`` table does not
import the numerical stack.
"""

_LAZY = {
    "GimbalParams": ".podparams", "FrictionParams": ".podparams",
    "DirectionalFriction": ".podparams", "params_for_problem": ".podparams",
    "simulate": "podsim", "SimResult": "podsim", "fit_sinusoid": "podsim",
    "make_controller": "controllers", "tune_pid": "controllers", "Controller": "controllers",
    "CONTROLLERS": "controllers",
    "axis_model": "linear", "current_to_rate": "linear", "estimate_loop_delay": "linear",
    "predicted_rate_response": "linear",
}

__all__ = list(_LAZY)


def __getattr__(name):
    import importlib

    if name not in _LAZY:
        try:
            return importlib.import_module(f".{name}", __name__)
        except ModuleNotFoundError:
            raise AttributeError(f"module 'qdesign.sim' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    globals()[name] = value
    return value
