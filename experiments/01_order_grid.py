"""Sweep: basis order and grid density against the certified gamma and solve time.

python experiments/01_order_grid.py [--backend loky|dask|serial] [--n-jobs 2] [--out DIR]
"""

import warnings

from _common import parse, write_summary

import qdesign as qd


def case(problem, basis, order, grid_points):
    warnings.simplefilter("ignore")
    d = qd.design_socp(qd.load_problem(problem), basis=basis, order=order, n_grid=grid_points)
    return {"status": d.status, "verified_gamma": d.verified_gamma, "grid_gamma": d.gamma,
            "iterations": d.info["n_iterations"], "final_grid_points": d.info["grid_points"],
            "solve_time_s": d.solve_time_s}


if __name__ == "__main__":
    args, cfg = parse("01_order_grid", __doc__)
    cases = [{"problem": cfg["problem"], "basis": b, "order": o, "grid_points": g}
             for b in cfg["bases"] for o in cfg["orders"] for g in cfg["grid_points"]]
    records = qd.run_sweep(case, cases, args.out, backend=args.backend, n_jobs=args.n_jobs,
                           scheduler=args.scheduler)
    write_summary(args.out, records, ["basis", "order", "grid_points", "status",
                                      "verified_gamma", "grid_gamma", "iterations",
                                      "final_grid_points", "solve_time_s"])
