"""Low-order Q on every reference problem: socp --max-order K against the full-order designs.

python experiments/04_low_order.py [--backend loky|dask|serial] [--n-jobs 2] [--out DIR]

For each problem of the config (the paper and the files in experiments/problems/): the
default socp design, socp with ``max_order`` for each K of the config, the hinf route and the
nehari route, each with its certified eq. (35) cost, its order and its gap to the certified
lower bound. Writes ``summary.csv`` and ``table.md`` (the table the README shows).
"""

import warnings
from pathlib import Path

from _common import HERE, parse, write_summary

import qdesign as qd


def case(problem, route, max_order=None):
    warnings.simplefilter("ignore")
    p = qd.load_problem(problem if problem == "paper" else str(HERE / "problems" / problem))
    if route == "socp" and max_order is not None and max_order < p.q_relative_degree:
        return {"status": f"below the relative degree {p.q_relative_degree}",
                "certified": False, "verified_gamma": None, "order": None, "gap": None,
                "lower_bound": None, "solve_time_s": 0.0}
    if route == "socp":
        d = qd.design_socp(p, max_order=max_order, continuous=True)  # the continuous table
    elif route == "hinf":
        d = qd.design_hinf(p)
    else:
        d = qd.design_nehari(p)
    return {"status": d.status, "certified": d.certified, "verified_gamma": d.verified_gamma,
            "order": d.order, "gap": d.gap, "lower_bound": d.gamma_lower_bound,
            "solve_time_s": d.solve_time_s}


def table(records, orders):
    by = {}
    for r in records:
        c = r["case"]
        by.setdefault(c["problem"], {})[(c["route"], c.get("max_order"))] = r["result"]
    cols = [("socp", None)] + [("socp", k) for k in orders] + [("hinf", None), ("nehari", None)]
    names = {("hinf", None): "hinf", ("nehari", None): "nehari", ("socp", None): "socp default"}
    head = ["problem", "lower bound"] + [names.get(c, f"socp max_order {c[1]}") for c in cols]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for prob, res in by.items():
        lb = next((v["lower_bound"] for v in res.values() if v["lower_bound"]), None)
        cells = [f"`{Path(prob).stem}`", f"{lb:.6g}" if lb else "none"]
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
    records = qd.run_sweep(case, cases, args.out, backend=args.backend, n_jobs=args.n_jobs,
                           scheduler=args.scheduler)
    write_summary(args.out, records, ["problem", "route", "max_order", "status", "certified",
                                      "verified_gamma", "order", "gap", "lower_bound",
                                      "solve_time_s"])
    lines = table(records, cfg["max_orders"])
    (args.out / "table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"wrote {args.out / 'table.md'}")
