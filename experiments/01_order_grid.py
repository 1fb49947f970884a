"""
Basis order and grid density
============================

The convex route on the paper's problem for each basis, order and starting grid of
``configs/01_order_grid.toml``: the certified eq. (35) of the Q returned (a grid value only
where the certificate failed, marked) and the solve time. Run it alone with::

    python experiments/01_order_grid.py [--backend loky|dask|serial] [--n-jobs 2] [--out DIR]
"""

import warnings

from _common import parse, save_figure, write_summary

import qdesign as qd


def case(problem, basis, order, grid_points, continuous=False):
    warnings.simplefilter("ignore")
    d = qd.design_socp(qd.load_problem(problem), basis=basis, order=order, n_grid=grid_points,
                       continuous=continuous)
    return {"status": d.status, "verified_gamma": d.verified_gamma, "grid_gamma": d.gamma,
            "iterations": d.info["n_iterations"], "final_grid_points": d.info["grid_points"],
            "solve_time_s": d.solve_time_s}


if __name__ == "__main__":
    args, cfg = parse("01_order_grid", __doc__)
    cases = [{"problem": cfg["problem"], "basis": b, "order": o, "grid_points": g,
              "continuous": cfg.get("continuous", False)}
             for b in cfg["bases"] for o in cfg["orders"] for g in cfg["grid_points"]]
    records = qd.run_sweep(case, cases, args.out, backend=args.backend, n_jobs=args.n_jobs,
                           scheduler=args.scheduler)
    write_summary(args.out, records, ["basis", "order", "grid_points", "status",
                                      "verified_gamma", "grid_gamma", "iterations",
                                      "final_grid_points", "solve_time_s"])

    import matplotlib.pyplot as plt

    fig, (ax_g, ax_t) = plt.subplots(1, 2, figsize=(9, 3.6), layout="constrained")
    for b in cfg["bases"]:
        for g in cfg["grid_points"]:
            rs = sorted((r["case"]["order"], r["result"]) for r in records
                        if r["case"]["basis"] == b and r["case"]["grid_points"] == g)
            orders = [o for o, _ in rs]
            gam = [x["verified_gamma"] if x["verified_gamma"] is not None else x["grid_gamma"]
                   for _, x in rs]
            line, = ax_g.plot(orders, gam, marker="o", label=f"{b}, {g} points")
            ax_g.plot([o for o, x in rs if x["verified_gamma"] is None],
                      [x["grid_gamma"] for _, x in rs if x["verified_gamma"] is None],
                      "x", color=line.get_color())
            ax_t.plot(orders, [x["solve_time_s"] for _, x in rs], marker="o",
                      color=line.get_color())
    ax_g.set(xscale="log", xlabel="basis order", ylabel="certified eq. (35) (x: grid value)",
             title="gamma of the Q returned")
    ax_t.set(xscale="log", yscale="log", xlabel="basis order", ylabel="solve time (s)",
             title="time")
    for ax in (ax_g, ax_t):
        ax.set_xticks(cfg["orders"], [str(o) for o in cfg["orders"]])
        ax.minorticks_off()
    ax_g.legend(fontsize=7)
    save_figure(fig, args.out, "01_order_grid")
