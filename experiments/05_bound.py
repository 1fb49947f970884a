"""
Certified bounds and the default designs' gaps
==============================================

The tables of the docs' bound page. Run it alone with::

    python experiments/05_bound.py [--backend loky|dask|serial] [--n-jobs 2] [--out DIR]

For each problem of the config: the certified continuous infimum of eq. (35)
(``qdesign.lower_bound``), the default continuous design's certified cost and its gap, and
the fixed poles basis alone; where the problem states a sample time, the certified bound in z
(``qdesign.routes.bound_z``), the default design in z, the plain Laguerre design of the
config's order, and ``gap=`` the config's target (the bound it ends on, its fit degree and
whether the target was reached; its time is a row of ``benchmarks/run.py``, and
``summary.csv`` keeps this run's seconds). Writes ``summary.csv``
and ``table.md`` and a figure of every gap.
"""

import re
import time
import warnings
from pathlib import Path

import numpy as np
from _common import HERE, parse, save_figure, write_summary

import qdesign as qd


def case(problem, route, order=None, gap=None):
    warnings.simplefilter("ignore")
    p = qd.load_problem(problem if problem == "paper" else str(HERE / "problems" / problem))
    if route.endswith("-z") and p.loop.dt_s is None:
        return {"status": "no sample time"}
    t0 = time.perf_counter()
    if route == "default-s":
        d = qd.design_socp(p, continuous=True)
    elif route == "poles-s":
        d = qd.design_socp(p, continuous=True, basis="poles")
    elif route == "default-z":
        d = qd.design_socp(p)
    elif route == "laguerre-z":
        d = qd.design_socp(p, basis="laguerre", order=order)
    else:  # "gap-z"
        d = qd.design_socp(p, gap=gap)
    seconds = time.perf_counter() - t0
    bound = d.info.get("bound") if isinstance(d.info.get("bound"), dict) else {}
    refinement = d.info.get("gap_refinement") or {}
    return {"status": d.status, "certified": d.certified, "verified_gamma": d.verified_gamma,
            "gap": d.gap, "lower_bound": d.gamma_lower_bound, "order": d.order,
            "dt_s": d.dt, "fit_order": bound.get("fit_order"),
            "reached": refinement.get("reached"), "seconds": seconds}


def g(x) -> str:
    """``1e-5``: the shortest form, no padded exponent."""
    return re.sub(r"e([+-])0*(\d)", r"e\1\2", f"{x:g}")


def e(x) -> str:
    """``5.6e-7``: one decimal, no padded exponent."""
    mant, exp = f"{x:.1e}".split("e")
    return f"{mant}e{int(exp)}"


def cost(v) -> str:
    """A design's certified cost, its status beside it when not ``optimal``."""
    if v.get("verified_gamma") is None:
        return v.get("status", "")
    tag = "" if v["certified"] else " (grid value)"
    status = "" if v["status"] == "optimal" else f" (`{v['status']}`)"
    return f"{v['verified_gamma']:.7g}{tag}{status}"


def tables(records, cfg):
    by = {}
    for r in records:
        c = r["case"]
        by.setdefault(c["problem"], {})[c["route"]] = r["result"]
    lines = ["| problem | certified infimum | default continuous design | gap | fixed poles "
             "alone (gap) |", "|---|---|---|---|---|"]
    for prob, res in by.items():
        d, b = res["default-s"], res["poles-s"]
        gap = e(d["gap"]) if d.get("gap") is not None else "none"
        alone = cost(b) + (f" ({e(b['gap'])})" if b.get("gap") is not None else "")
        lines.append(f"| `{Path(prob).stem}` | {d['lower_bound']:.7g} | {cost(d)} | {gap} | "
                     f"{alone} |")
    lines += ["", f"| problem | bound in z | default design in z | gap | {cfg['laguerre_order']} "
              f"Laguerre functions (gap) | `--gap {g(cfg['gap'])}`: its bound | its gap |",
              "|---|---|---|---|---|---|---|"]
    for prob, res in by.items():
        d = res["default-z"]
        if d["status"] == "no sample time" or d.get("lower_bound") is None:
            continue
        lag, gz = res["laguerre-z"], res["gap-z"]
        khz = f"{1e-3 / d['dt_s']:g} kHz"
        fit = f" (degree {gz['fit_order']})" if gz.get("fit_order") is not None else ""
        lines.append(
            f"| `{Path(prob).stem}` ({khz}) | {d['lower_bound']:.7g} | {cost(d)} | {e(d['gap'])} "
            f"| {cost(lag)} ({e(lag['gap'])}) | {gz['lower_bound']:.7g}{fit} | {e(gz['gap'])} "
            f"{'reached' if gz.get('reached') else 'NOT reached'} |")
    return lines


if __name__ == "__main__":
    args, cfg = parse("05_bound", __doc__)
    cases = []
    for prob in cfg["problems"]:
        cases += [{"problem": prob, "route": "default-s"}, {"problem": prob, "route": "poles-s"},
                  {"problem": prob, "route": "default-z"},
                  {"problem": prob, "route": "laguerre-z", "order": cfg["laguerre_order"]},
                  {"problem": prob, "route": "gap-z", "gap": cfg["gap"]}]
    records = qd.run_sweep(case, cases, args.out, backend=args.backend, n_jobs=args.n_jobs,
                           scheduler=args.scheduler)
    write_summary(args.out, records, ["problem", "route", "order", "gap", "status", "certified",
                                      "verified_gamma", "lower_bound", "fit_order", "reached",
                                      "seconds"])
    lines = tables(records, cfg)
    (args.out / "table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"wrote {args.out / 'table.md'}")

    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 3.8), layout="constrained")
    res = {(r["case"]["problem"], r["case"]["route"]): r["result"] for r in records}
    probs = cfg["problems"]
    routes = [("default-s", "continuous default"), ("poles-s", "continuous, fixed poles"),
              ("default-z", "in z, default"), ("laguerre-z", f"in z, {cfg['laguerre_order']} "
                                                             "Laguerre"),
              ("gap-z", f"in z, gap={g(cfg['gap'])}")]
    width = 0.8 / len(routes)
    for j, (route, label) in enumerate(routes):
        gaps = [res.get((prob, route), {}).get("gap") for prob in probs]
        ax.bar(np.arange(len(probs)) + j * width,
               [np.nan if x is None else max(x, 1e-9) for x in gaps], width, label=label)
    ax.axhline(1e-4, color="k", lw=0.8, ls="--", label="1e-4")
    ax.set(yscale="log", ylabel="certified eq. (35) / its bound - 1\n(floored at 1e-9)",
           xticks=np.arange(len(probs)) + 0.4 - width / 2,
           title="every design's gap to its certified bound (continuous, or in z)")
    ax.set_xticklabels([Path(p).stem for p in probs], rotation=20, fontsize=7)
    ax.set_ylim(top=1e-1)  # the legend above the tallest bars
    ax.legend(fontsize=7, ncol=3, loc="upper left")
    save_figure(fig, args.out, "05_bound")
