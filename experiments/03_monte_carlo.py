"""
Monte Carlo in the nonlinear simulator
======================================

One perturbed pod per case (inertia, viscous friction per direction, Coulomb friction, extra
loop delay, ranges in ``configs/03_monte_carlo.toml``), simulated with the zero-type loop and
with the DOBC of each route's Q: which loops stay stable and how much each suppresses. Run
it alone with::

    python experiments/03_monte_carlo.py [--backend loky|dask|serial] [--n-jobs 2] [--out DIR]
"""

import dataclasses
import warnings

import numpy as np

import qdesign as qd
from qdesign.sim import make_controller, simulate
from qdesign.sim.pod import params as pod_params


def case(problem, q_method, seed, freq_hz, inertia_scale, f_m_scale, coulomb_scale,
         extra_delay_samples):
    warnings.simplefilter("ignore")
    rng = np.random.default_rng(seed)
    p = qd.load_problem(problem)
    P0 = pod_params(p)
    ji = rng.uniform(*inertia_scale)
    fp, fn = rng.uniform(*f_m_scale, size=2)  # viscous friction per direction
    cs = rng.uniform(*coulomb_scale)
    dx = int(rng.integers(extra_delay_samples[0], extra_delay_samples[1] + 1))
    fr = P0.friction
    fr = dataclasses.replace(
        fr, pos=dataclasses.replace(fr.pos, f_m_Nm_s=fp * fr.pos.f_m_Nm_s,
                                    M_c_Nm=cs * fr.pos.M_c_Nm, M_m_Nm=cs * fr.pos.M_m_Nm),
        neg=dataclasses.replace(fr.neg, f_m_Nm_s=fn * fr.neg.f_m_Nm_s,
                                M_c_Nm=cs * fr.neg.M_c_Nm, M_m_Nm=cs * fr.neg.M_m_Nm))
    P = P0.with_(J_az=ji * P0.J_az, J_ez=ji * P0.J_ez, J_ey=ji * P0.J_ey, friction=fr,
                 extra_delay_samples=dx)
    d = qd.design_hinf(p) if q_method == "hinf" else qd.design_socp(p)
    elev = make_controller("C", p, P.sample_time_s)
    out = {"inertia": ji, "f_m_pos": fp, "f_m_neg": fn, "coulomb": cs, "extra_delay": dx}
    for name in ("C", "C+dobc"):
        c = make_controller(name, p, P.sample_time_s, Q=d)
        key = "zero-type" if name == "C" else "zero-type+dobc"
        try:
            r = simulate(P, c, freq_hz, elevation_controller=elev, seed=seed)
            out[f"{key}_suppression_db"], out[f"{key}_stable"] = r.value, True
        except qd.SimulationDiverged:  # the loop is unstable (not a bad input)
            out[f"{key}_suppression_db"], out[f"{key}_stable"] = None, False
    return out


if __name__ == "__main__":
    from _common import parse, save_figure, write_summary

    args, cfg = parse("03_monte_carlo", __doc__)
    keys = ("freq_hz", "inertia_scale", "f_m_scale", "coulomb_scale", "extra_delay_samples")
    cases = [{"problem": cfg["problem"], "q_method": m, "seed": s,
              **{k: cfg[k] for k in keys}}
             for m in cfg["q_methods"] for s in range(cfg["samples"])]
    records = qd.run_sweep(case, cases, args.out, backend=args.backend, n_jobs=args.n_jobs,
                           scheduler=args.scheduler)
    write_summary(args.out, records, ["q_method", "seed", "inertia", "f_m_pos", "f_m_neg",
                                      "coulomb", "extra_delay", "zero-type_stable",
                                      "zero-type_suppression_db", "zero-type+dobc_stable",
                                      "zero-type+dobc_suppression_db"])
    ok = [r["result"] for r in records]
    for m in cfg["q_methods"]:
        rs = [r["result"] for r in records if r["case"]["q_method"] == m]
        st = [x["zero-type+dobc_stable"] for x in rs]
        sup = [x["zero-type+dobc_suppression_db"] for x in rs if x["zero-type+dobc_stable"]]
        print(f"{m}: {sum(st)}/{len(st)} stable, worst suppression "
              f"{max(sup) if sup else float('nan'):.2f} dB")

    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.6), layout="constrained")
    for m in cfg["q_methods"]:
        rs = [r["result"] for r in records if r["case"]["q_method"] == m]
        ok = [x for x in rs if x["zero-type+dobc_stable"]]
        ax.scatter([x["extra_delay"] for x in ok],
                   [x["zero-type+dobc_suppression_db"] for x in ok], s=14,
                   label=f"C+DOBC, {m} Q: {len(ok)}/{len(rs)} stable")
    base = [r["result"] for r in records if r["result"]["zero-type_stable"]]
    ax.scatter([x["extra_delay"] for x in base], [x["zero-type_suppression_db"] for x in base],
               s=14, marker="x", color="0.4", label="zero-type loop, no DOB")
    ax.set(xlabel="extra loop delay (samples)", ylabel=f"suppression at {cfg['freq_hz']:g} Hz (dB)",
           title="perturbed pods, nonlinear simulation")
    ax.legend(fontsize=7)
    save_figure(fig, args.out, "03_monte_carlo")
