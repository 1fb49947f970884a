"""
Weight corners against suppression and robustness
=================================================

The paper's weights with the zero of W_PD and the corner of W_MD moved over
``configs/02_weight_corners.toml``: the certified eq. (35), the robust-stability margin
1/||W_M T_clo|| (eq. (31)) and the pod's predicted suppression at each frequency. Run it
alone with::

    python experiments/02_weight_corners.py [--backend loky|dask|serial] [--n-jobs 2] [--out DIR]
"""

import warnings

import numpy as np

import qdesign as qd
from qdesign.sim import make_controller, predicted_rate_response
from qdesign.sim.pod import params as pod_params


def case(problem, W_PD_zero_rad_s, W_MD_corner_rad_s, method, freqs_hz):  # noqa: N803
    warnings.simplefilter("ignore")
    data = qd.embedded_data(problem)
    data["weights"]["W_PD"] = {"num": [5.0, 5.0 * W_PD_zero_rad_s], "den": [1.0, 5.0]}
    data["weights"]["W_MD"] = {"num": [1.0 / W_MD_corner_rad_s, 1.0], "den": [3.8]}
    p = qd.problem_from_dict(data, name=f"{problem}-corners")
    d = qd.design_hinf(p) if method == "hinf" else qd.design_socp(p)
    out = {"status": d.status, "verified_gamma": d.verified_gamma,
           "eq31": d.constraints.get("eq31"),
           "rs_margin": 1.0 / d.constraints["eq31"] if d.constraints.get("eq31") else None}
    P = pod_params(p)
    c = make_controller("C+dobc", p, P.sample_time_s, Q=d)
    for f in freqs_hz:
        out[f"suppression_db_{f:g}"] = float(
            20 * np.log10(abs(predicted_rate_response(P.linear(), c, f)[0])))
    return out


if __name__ == "__main__":
    from _common import parse, save_figure, write_summary

    args, cfg = parse("02_weight_corners", __doc__)
    cases = [{"problem": cfg["problem"], "W_PD_zero_rad_s": z, "W_MD_corner_rad_s": w,
              "method": cfg["method"], "freqs_hz": cfg["freqs_hz"]}
             for z in cfg["W_PD_zero_rad_s"] for w in cfg["W_MD_corner_rad_s"]]
    records = qd.run_sweep(case, cases, args.out, backend=args.backend, n_jobs=args.n_jobs,
                           scheduler=args.scheduler)
    write_summary(args.out, records, ["W_PD_zero_rad_s", "W_MD_corner_rad_s", "status",
                                      "verified_gamma", "rs_margin"]
                  + [f"suppression_db_{f:g}" for f in cfg["freqs_hz"]])

    import matplotlib.pyplot as plt

    zs, ws = cfg["W_PD_zero_rad_s"], cfg["W_MD_corner_rad_s"]
    by = {(r["case"]["W_PD_zero_rad_s"], r["case"]["W_MD_corner_rad_s"]): r["result"]
          for r in records}
    f0 = cfg["freqs_hz"][0]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), layout="constrained")
    for ax, key, title in ((axes[0], f"suppression_db_{f0:g}",
                            f"predicted suppression at {f0:g} Hz (dB)"),
                           (axes[1], "rs_margin", "robust-stability margin 1/eq. (31)")):
        grid = np.array([[by[(z, w)][key] if by[(z, w)][key] is not None else np.nan
                          for w in ws] for z in zs], dtype=float)
        im = ax.imshow(grid, origin="lower", cmap="viridis")
        for i in range(len(zs)):
            for j in range(len(ws)):
                ax.text(j, i, f"{grid[i, j]:.3g}", ha="center", va="center", fontsize=8,
                        bbox={"facecolor": "w", "alpha": 0.7, "linewidth": 0})
        ax.set(xticks=range(len(ws)), xticklabels=[f"{w:g}" for w in ws],
               yticks=range(len(zs)), yticklabels=[f"{z:g}" for z in zs],
               xlabel="W_MD corner (rad/s)", ylabel="W_PD zero (rad/s)", title=title)
        fig.colorbar(im, ax=ax, shrink=0.8)
    save_figure(fig, args.out, "02_weight_corners")
