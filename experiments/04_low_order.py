"""
Low-order Q on every reference problem
======================================

``socp --max-order K`` against the full-order designs. Run it alone with::

    python experiments/04_low_order.py [--backend loky|dask|serial] [--n-jobs 2] [--out DIR]

For each problem of the config (the paper and the files in experiments/problems/): the
continuous socp design, socp with ``max_order`` for each K of the config, the hinf route and
the nehari route, each with its certified eq. (35) cost, its order and its gap to the
certified lower bound; and, where the problem states a sample time, the same designs in z
(the default there: ``design_socp`` and ``design_low_order`` without ``continuous``, their
order counted without the DOB's pure delays, the gap to the certified bound in z) and
the certified cost of the hinf Q as it runs sampled. Writes ``summary.csv`` and ``table.md``
(the tables of the docs' low-order page) and a figure of each design's gap.
"""

import warnings
from pathlib import Path

import numpy as np
from _common import HERE, parse, save_figure, write_summary

import qdesign as qd


def case(problem, route, max_order=None):
    warnings.simplefilter("ignore")
    p = qd.load_problem(problem if problem == "paper" else str(HERE / "problems" / problem))
    z = route.endswith("-z")
    empty = {"certified": False, "verified_gamma": None, "order": None, "gap": None,
             "lower_bound": None, "solve_time_s": 0.0}
    if z and p.loop.dt_s is None:
        return {**empty, "status": "no sample time"}
    if route == "socp" and max_order is not None and max_order < p.q_relative_degree:
        return {**empty, "status": f"below the relative degree {p.q_relative_degree}"}
    if route.startswith("socp"):
        d = qd.design_socp(p, continuous=not z) if max_order is None else \
            qd.design_low_order(p, max_order, continuous=not z)
    elif route.startswith("hinf"):
        d = qd.design_hinf(p)
    else:
        d = qd.design_nehari(p)
    out = {"status": d.status, "certified": d.certified, "verified_gamma": d.verified_gamma,
           "order": d.info.get("order_without_delays", d.order), "gap": d.gap,
           "lower_bound": d.gamma_lower_bound, "solve_time_s": d.solve_time_s, "dt_s": p.dt_s}
    if route == "hinf-z":  # the continuous Q as it runs: its certified cost sampled
        imp = d.info.get("implemented", {})
        out.update(verified_gamma=imp.get("costs", {}).get("eq35"), gap=None,
                   certified=bool(imp.get("certified")), lower_bound=None,
                   status=d.status if "costs" in imp else imp.get("error", "not sampled"))
    return out


def table(records, orders, z=False):
    """The continuous table, or (``z``) the table of the designs in z."""
    by = {}
    for r in records:
        c = r["case"]
        by.setdefault(c["problem"], {})[(c["route"], c.get("max_order"))] = r["result"]
    cols = [("socp", None)] + [("socp", k) for k in orders] + [("hinf", None), ("nehari", None)]
    if z:
        cols = [("socp-z", None)] + [("socp-z", k) for k in orders] + [("hinf-z", None),
                                                                       ("socp", None)]
    names = {("hinf", None): "hinf", ("nehari", None): "nehari",
             ("socp", None): "socp continuous", ("socp-z", None): "in z: socp",
             ("hinf-z", None): "in z: hinf Q sampled (ZOH)"}
    head = ["problem", "dt (s)" if z else "lower bound"] + [
        names.get(c, f"{'in z: ' if c[0] == 'socp-z' else 'socp '}max_order {c[1]}")
        for c in cols]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for prob, res in by.items():
        if z and res.get(("socp-z", None), {}).get("status") == "no sample time":
            continue
        lb = next((v["lower_bound"] for v in res.values() if v["lower_bound"]), None)
        first = f"{res[('socp-z', None)]['dt_s']:g}" if z else (f"{lb:.6g}" if lb else "none")
        cells = [f"`{Path(prob).stem}`", first]
        for c in cols:
            v = res.get(c)
            if v is None or v["verified_gamma"] is None:
                cells.append(v["status"] if v else "")
                continue
            gap = f", gap {v['gap']:.1e}" if v["gap"] is not None else ""
            tag = "" if v["certified"] else " (grid value)"
            status = "" if v["status"] == "optimal" else f", {v['status']}"
            cells.append(f"{v['verified_gamma']:.6g}{tag} (order {v['order']}{gap}{status})")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


if __name__ == "__main__":
    args, cfg = parse("04_low_order", __doc__)
    cases = []
    for prob in cfg["problems"]:
        cases.append({"problem": prob, "route": "socp"})
        cases += [{"problem": prob, "route": "socp", "max_order": k} for k in cfg["max_orders"]]
        cases += [{"problem": prob, "route": "hinf"}, {"problem": prob, "route": "nehari"}]
        cases.append({"problem": prob, "route": "socp-z"})
        cases += [{"problem": prob, "route": "socp-z", "max_order": k} for k in cfg["max_orders"]]
        cases.append({"problem": prob, "route": "hinf-z"})
    records = qd.run_sweep(case, cases, args.out, backend=args.backend, n_jobs=args.n_jobs,
                           scheduler=args.scheduler)
    write_summary(args.out, records, ["problem", "route", "max_order", "status", "certified",
                                      "verified_gamma", "order", "gap", "lower_bound",
                                      "solve_time_s"])
    lines = table(records, cfg["max_orders"]) + [""] + table(records, cfg["max_orders"], z=True)
    (args.out / "table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"wrote {args.out / 'table.md'}")

    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 3.8), layout="constrained")
    probs = cfg["problems"]
    routes = [("socp", None), *[("socp", k) for k in cfg["max_orders"]], ("hinf", None),
              ("nehari", None)]
    res = {(r["case"]["problem"], r["case"]["route"], r["case"].get("max_order")): r["result"]
           for r in records}
    width = 0.8 / len(routes)
    for j, (route, k) in enumerate(routes):
        ratio = []
        for prob in probs:
            v = res.get((prob, route, k), {})
            lb = v.get("lower_bound") or next((x["lower_bound"] for (p2, _, _), x in res.items()
                                               if p2 == prob and x.get("lower_bound")), None)
            g = v.get("verified_gamma")
            ratio.append(g / lb - 1 if g and lb else np.nan)
        ax.bar(np.arange(len(probs)) + j * width, np.maximum(ratio, 1e-7), width,
               label=route if k is None else f"{route} max_order {k}")
    ax.set(yscale="log", ylabel="certified eq. (35) / lower bound - 1\n(floored at 1e-7)",
           xticks=np.arange(len(probs)) + 0.4 - width / 2,
           title="continuous designs: distance to the certified infimum")
    ax.set_xticklabels([Path(p).stem for p in probs], rotation=20, fontsize=7)
    ax.legend(fontsize=7, ncol=3)
    save_figure(fig, args.out, "04_low_order")
