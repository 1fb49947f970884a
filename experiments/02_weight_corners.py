"""Sweep: corner frequencies of W_PD and W_MD against suppression and robustness.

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
    c = make_controller("C+dobc", p, P.sample_time_s, Q=d.Q)
    for f in freqs_hz:
        out[f"suppression_db_{f:g}"] = float(
            20 * np.log10(abs(predicted_rate_response(P.linear(), c, f)[0])))
    return out


if __name__ == "__main__":
    from _common import parse, write_summary

    args, cfg = parse("02_weight_corners", __doc__)
    cases = [{"problem": cfg["problem"], "W_PD_zero_rad_s": z, "W_MD_corner_rad_s": w,
              "method": cfg["method"], "freqs_hz": cfg["freqs_hz"]}
             for z in cfg["W_PD_zero_rad_s"] for w in cfg["W_MD_corner_rad_s"]]
    records = qd.run_sweep(case, cases, args.out, backend=args.backend, n_jobs=args.n_jobs,
                           scheduler=args.scheduler)
    write_summary(args.out, records, ["W_PD_zero_rad_s", "W_MD_corner_rad_s", "status",
                                      "verified_gamma", "rs_margin"]
                  + [f"suppression_db_{f:g}" for f in cfg["freqs_hz"]])
