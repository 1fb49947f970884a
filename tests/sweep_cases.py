"""Case functions for the sweep tests (importable by worker processes)."""

import time
import warnings


def square(x):
    return {"y": x * x}


def must_not_run(x):
    raise AssertionError("a finished case was run again")


def socp_case(order, grid_points, pause_s=0.0):
    import qdesign as qd

    warnings.simplefilter("ignore")
    time.sleep(pause_s)
    d = qd.design_socp(qd.load_problem("paper"), order=order, n_grid=grid_points)
    return {"status": d.status, "verified_gamma": d.verified_gamma, "grid_gamma": d.gamma}
