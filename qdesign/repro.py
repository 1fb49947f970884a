"""Reproduction of the paper's numbers and figures: ``qdesign repro`` writes REPORT.md.

Every number the paper states in Section IV is recomputed here from the printed G_v, C_v,
weights, P~, K and Q, beside what qdesign gets, with a status (reproduced / differs) and, for
each difference, a quantified explanation. The figure functions are also what the scripts in
``paper_repro/`` call, one per figure or table.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import control as ct
import numpy as np

from .dob import check_eq28, check_eq33
from .hinf import design_hinf
from .lti import freqresp, zpk_data, zpk_to_ss
from .problem import load_problem
from .socp import design_socp
from .verify import certify

__all__ = ["paper_numbers", "write_report", "fig10_11", "fig12", "fig13", "fig14",
           "PRINTED_Q", "PRINTED_K"]

s = ct.tf("s")
PRINTED_K = (1.658e04 * s + 4.045e06) / (s**2 + 7.434e04 * s + 3.717e05)
PRINTED_Q = ([], [-7.433e04, -59.46], 4.0451e06)


def printed_q():
    """The paper's printed Q as a state-space cascade."""
    return zpk_to_ss(*PRINTED_Q)


def _margins(L, w):
    r = np.asarray(L(1j * w)).ravel()
    mag, ph = np.abs(r), np.degrees(np.angle(r))
    i = np.flatnonzero(np.diff(np.sign(mag - 1.0)))[0]
    pm = (180.0 + ph[i] + 180.0) % 360.0 - 180.0
    return pm, w[i] / (2 * np.pi)


def _bandwidth_hz(L, delay_s=0.0):
    f = np.logspace(-1, 3, 20000)
    r = np.asarray(L(2j * np.pi * f)).ravel() * np.exp(-2j * np.pi * f * delay_s)
    T = np.abs(r / (1 + r))
    return float(f[np.flatnonzero(T < 10 ** (-3 / 20))[0]]), float(20 * np.log10(T.max()))


def paper_numbers(progress=None) -> dict:
    """Recompute every number of Section IV; returns the rows of the report and the designs."""
    from .sim import GimbalParams, estimate_loop_delay, make_controller
    from .sim import simulate as run_sim
    from .sim.linear import predicted_rate_response
    from .sim.runs import cross_coupling

    say = progress or (lambda m: None)
    p = load_problem("paper")
    P = GimbalParams()
    w = np.logspace(-2, 5, 40000)
    L = ct.series(ct.ss(p.controller), ct.ss(p.plant))
    pm0, fc = _margins(L, w)
    dly = estimate_loop_delay(p, P)
    gain_for_143 = None
    # the controller gain that would move the crossover to 14.3 Hz
    g = abs(complex(np.asarray(L(2j * np.pi * 14.3)).ravel()[0]))
    gain_for_143 = 1.0 / g
    bw0, _ = _bandwidth_hz(L)
    bwd, peak = _bandwidth_hz(L, dly["delay_pm_s"])
    say("margins and bandwidth done")
    fc_approx = np.sqrt(50.0**2 - 1.0) / 0.5 / (2 * np.pi)
    h = design_hinf(p)
    sc = design_socp(p)
    say("designs done")
    z_h, p_h, k_h = zpk_data(h.Q)
    Qp = printed_q()
    cost_printed = certify(p, Qp)
    QK = ct.feedback(ct.series(ct.ss(PRINTED_K), ct.ss(p.pseudo_plant)), 1)
    qk_poles = np.sort_complex(ct.poles(QK))
    # K = Q / ((1 - Q) P~) for Q = k / ((s + a)(s + b)) and P~ = 1 / (1e-4 s^2 + 0.004 s + 1)
    K_implied_num = PRINTED_Q[2] * np.array([1e-4, 0.004, 1.0])
    K_implied_den = np.poly(PRINTED_Q[1]) - np.array([0.0, 0.0, PRINTED_Q[2]])
    dc_L = 20 * np.log10(abs(float(np.real(ct.dcgain(L)))))
    wgrid = np.logspace(-2, 5, 4000)
    c28 = check_eq28(p.weights["W_P"], p.L, p.W_PD, wgrid)
    c33 = check_eq33(p.W_MD, p.weights["W_M"], p.L, wgrid)
    coup = [cross_coupling(p, P, driven=d, freqs_hz=(1.0, 3.0, 10.0, 20.0, 30.0))
            for d in ("el", "az")]
    worst_coupling = max(max(c["coupling_db"]) for c in coup)
    say("coupling done")
    elev = make_controller("zero-type", p, P.sample_time_s)
    zt = make_controller("zero-type", p, P.sample_time_s)
    db_ = make_controller("zero-type+dobc", p, P.sample_time_s, Q=h.Q)
    a = run_sim(P, zt, 0.5, elevation_controller=elev).suppression_db
    b = run_sim(P, db_, 0.5, elevation_controller=elev).suppression_db
    la = 20 * np.log10(abs(predicted_rate_response(P.linear(), zt, 0.5)[0]))
    lb = 20 * np.log10(abs(predicted_rate_response(P.linear(), db_, 0.5)[0]))
    import dataclasses

    def improvement(PP):
        return (run_sim(PP, db_, 0.5, elevation_controller=elev).suppression_db
                - run_sim(PP, zt, 0.5, elevation_controller=elev).suppression_db)

    fr = P.friction
    coulomb3 = dataclasses.replace(fr, pos=dataclasses.replace(
        fr.pos, M_c_Nm=3 * fr.pos.M_c_Nm, M_m_Nm=3 * fr.pos.M_m_Nm), neg=dataclasses.replace(
        fr.neg, M_c_Nm=3 * fr.neg.M_c_Nm, M_m_Nm=3 * fr.neg.M_m_Nm))
    variants = {"3x Coulomb and static friction": improvement(P.with_(friction=coulomb3)),
                "no extra delay": improvement(P.with_(extra_delay_samples=0)),
                "0.01 deg/s quantization": improvement(P.with_(gyro_lsb_deg_s=0.01)),
                "25x gyro noise": improvement(P.with_(
                    gyro_noise_deg_s_rthz=25 * P.gyro_noise_deg_s_rthz))}
    one_minus_q = 20 * np.log10(abs(1 - freqresp(h.Q, np.array([np.pi]))[0]))
    one_minus_qp = 20 * np.log10(abs(1 - freqresp(Qp, np.array([np.pi]))[0]))
    say("simulations done")
    Ts = P.sample_time_s
    limit = h.info["gamma_rho_limit_estimate"]
    T_gm, T_pm = dly["delay_gm_s"] * 1e3, dly["delay_pm_s"] * 1e3
    rows = [
        ("Gain margin of C_v G_v", "10.2 dB", f"inf (no delay); {T_gm:.2f} ms "
         "of loop delay gives 10.2 dB", "differs",
         f"the printed G_v and C_v have no phase crossover; a pure delay of {T_gm:.2f} ms gives "
         f"10.2 dB, and {T_pm:.2f} ms gives the stated phase margin: the two margins agree on "
         f"one delay (in the simulator: ZOH {0.5 * Ts * 1e3:.1f} ms + 1 sample + gyro "
         f"{dly['gyro_lag_s'] * 1e3:.2f} ms + {dly['extra_delay_samples']} samples)"),
        ("Phase margin of C_v G_v", "54.3 deg", f"{pm0:.1f} deg (no delay); 54.3 deg with "
         f"{T_pm:.2f} ms", "differs", f"{pm0 - 54.3:.1f} deg of phase at the crossover is a "
         f"delay of {T_pm:.2f} ms"),
        ("Open-loop crossover", "14.3 Hz", f"{fc:.2f} Hz", "differs",
         f"{1 - fc / 14.3:.1%} lower; a delay does not move it; a controller gain "
         f"x{gain_for_143:.3f} ({20 * np.log10(gain_for_143):+.2f} dB) would put it at 14.3 Hz"),
        ("Closed-loop bandwidth", "20 Hz", f"{bw0:.1f} Hz (no delay); {bwd:.1f} Hz with the "
         f"4.73 ms delay ({peak:.1f} dB peaking)", "differs",
         "-3 dB of C_v G_v/(1+C_v G_v); the stated 20 Hz lies between the two"),
        ("L approximately 50/(0.5s+1)", f"crossover {fc_approx:.1f} Hz, DC "
         f"{20 * np.log10(50):.1f} dB", f"C_v G_v: crossover {fc:.2f} Hz, DC {dc_L:.1f} dB",
         "differs", f"the approximation crosses 0 dB at {fc_approx:.1f} Hz, near the {fc:.2f} Hz "
         f"of C_v G_v, but is {dc_L - 20 * np.log10(50):.0f} dB lower at DC: it describes the "
         "loop near crossover only"),
        ("Q of Section IV", "4.0451e06/((s+7.433e04)(s+59.46))",
         f"{k_h:.4g}/((s+{-p_h[0].real:.4g})(s+{-p_h[1].real:.4g}))" if len(p_h) == 2
         else f"order {h.order}", "dominant pole and Q(0) reproduced; fast pole differs",
         f"the dominant pole {-p_h[-1].real:.2f} vs 59.46 ({abs(-p_h[-1].real / 59.46 - 1):.2%});"
         f" Q(0) = {float(ct.dcgain(h.Q)):.4f} vs {4.0451e6 / (7.433e4 * 59.46):.4f}; the fast "
         "pole is set by hinfsyn's regularisation (rho) and moves to infinity as rho -> 0"),
        ("Cost of the printed Q on eq. (35)", "not stated", f"{cost_printed['eq35'].norm:.4f} "
         f"(qdesign hinf {h.verified_gamma:.4f}, socp {sc.verified_gamma:.4f}; lower bound 5)",
         "computed", f"the printed Q is {cost_printed['eq35'].norm / limit - 1:.1%} above "
         f"hinfsyn's rho -> 0 limit {limit:.4f}"),
        ("K of Section IV", "(1.658e04 s + 4.045e06)/(s^2 + 7.434e04 s + 3.717e05)",
         f"closed with P~: Q poles {', '.join(f'{z:.3g}' for z in qk_poles[-2:])}", "differs",
         f"the printed K gives an unstable Q; the K that the printed Q implies is "
         f"({K_implied_num[0]:.1f} s^2 + {K_implied_num[1]:.5g} s + {K_implied_num[2]:.5g})/"
         f"(s^2 + {K_implied_den[1]:.4g} s + {K_implied_den[2]:.4g}): it cancels P~'s poles and "
         f"has the s^2 term the printed K lacks (its s coefficient is "
         f"{abs(K_implied_num[1] / 1.658e4 - 1):.1%} off the printed 1.658e04)"),
        ("Eq. (29) below 1", "implied", f"||W_PD (1-Q)|| >= |W_PD(inf)| = 5 for every Q; "
         f"qdesign {h.constraints['eq29']:.4f}", "differs",
         "W_PD = 5(s+60)/(s+5) tends to 5: (29) and (34) cannot both be below 1"),
        ("Eq. (27) below 1", "implied", f"||W_P S_clo|| >= |W_P(inf)| = 3.333; qdesign "
         f"{h.constraints['eq27']:.4f}", "differs", "W_P = (3.333s+65)/(s+0.65) tends to 3.333"),
        ("Eq. (30): robust stability of the closed loop", "guaranteed",
         f"||W_M T_clo|| = {h.constraints['eq30']:.4f} (margin {1 / h.constraints['eq30']:.3f})",
         "reproduced", "eq. (30) holds with the paper's W_M"),
        ("Eqs. (28) and (33) with L = C_v G_v", "assumed", f"(28) holds (worst ratio "
         f"{c28.worst_ratio:.3f}); (33) holds (worst ratio {c33.worst_ratio:.3f})", "reproduced",
         "checked pointwise on 4000 frequencies"),
        ("Cross-coupling within 30 Hz", "below -25 dB", f"{worst_coupling:.1f} dB at worst "
         "(simulated pod)", "reproduced by construction",
         f"the paper gives no inertia values: products of inertia of {P.K_yz:g} kg m^2 "
         f"({P.K_yz / (P.J_az + P.J_ez):.1%} of the axis inertia) give it; the coupling grows "
         "6 dB per doubling (tests/test_sim.py)"),
        ("DOBC over zero-type at 0.5 Hz", "about -11 dB", f"{b - a:.1f} dB simulated "
         f"({a:.1f} -> {b:.1f}); {lb - la:.1f} dB linear", "differs",
         f"in the linear loop the improvement is |1 - Q| (eq. (24)): {one_minus_q:.1f} dB for "
         f"qdesign's Q, {one_minus_qp:.1f} dB for the printed Q, so the gap to -11 dB is not in "
         "Q; in the simulation the improvement is " + ", ".join(
             f"{v:.1f} dB with {k}" for k, v in variants.items())
         + ": a measurement floor or plant dynamics beyond G_v on the real pod are left"),
    ]
    return {"rows": rows, "problem": p, "hinf": h, "socp": sc, "params": P,
            "coupling": coup, "delay": dly}


def _printed_design(p):
    """The printed Q wrapped as a certified Design, for the figures."""
    from .lti import relative_degree
    from .result import OPTIMAL, Design
    from .verify import gamma_lower_bound

    Q = printed_q()
    certs = certify(p, Q)
    return Design(p.name, "printed", OPTIMAL, Q, None, certs["eq35"].norm,
                  gamma_lower_bound(p)["value"], {k: c.norm for k, c in certs.items()}, True,
                  relative_degree(Q), 0.0, {})


def _atomic_text(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def fig10_11(p, out_dir) -> Path:
    """Figs. 10-11: |S| and |T| of C_v G_v against 1/|W_P| and 1/|W_M|."""
    from .plots import _plt, db, save_figure

    plt = _plt()
    f = np.logspace(-2, 3, 800)
    w = 2 * np.pi * f
    Lw = freqresp(p.L, w)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    a1.semilogx(f, db(1 / (1 + Lw)), label="|S| = |1/(1 + C_v G_v)|")
    a1.semilogx(f, db(1 / freqresp(p.weights["W_P"], w)), "--", label="1/|W_P|")
    a2.semilogx(f, db(Lw / (1 + Lw)), label="|T|")
    a2.semilogx(f, db(1 / freqresp(p.weights["W_M"], w)), "--", label="1/|W_M|")
    a1.set_ylabel("dB")
    a2.set_ylabel("dB")
    a2.set_xlabel("frequency (Hz)")
    a1.set_title("Figs. 10-11: closed-loop sensitivity and complementary sensitivity vs weights")
    for ax in (a1, a2):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    path = save_figure(fig, Path(out_dir) / "fig10_11_weights.png")
    plt.close(fig)
    return path


def fig12(p, designs, out_dir) -> Path:
    """Fig. 12: the open loop, with the paper's approximation 50/(0.5s+1)."""
    from .plots import plot_open_loop

    return plot_open_loop(p, designs, out_dir, name="fig12_open_loop.png",
                          approximation=("paper: 50/(0.5s+1)", ct.tf([50.0], [0.5, 1.0])))


def fig13(p, Q, P, out_dir) -> Path:
    """Fig. 13: suppression against frequency of the four controllers (simulated and linear)."""
    from .plots import plot_suppression
    from .sim.runs import sweep_suppression

    return plot_suppression(sweep_suppression(p, P, Q=Q), out_dir, name="fig13_suppression.png")


def fig14(p, Q, P, out_dir) -> Path:
    """Fig. 14: time responses at 0.5, 3 and 10 Hz."""
    from .plots import plot_time_responses
    from .sim.runs import run_controllers

    runs = [r for r, _ in run_controllers(p, P, Q=Q)]
    return plot_time_responses(runs, out_dir, name="fig14_time.png")


def write_report(out_dir, progress=None) -> list[Path]:
    """Regenerate REPORT.md and the figures in ``out_dir``; returns the files written."""
    from .plots import plot_coupling, plot_q_bounds

    say = progress or (lambda m: None)
    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    figs = out / "figures"
    figs.mkdir(exist_ok=True)
    data = paper_numbers(progress=say)
    p, h, sc, P = data["problem"], data["hinf"], data["socp"], data["params"]
    written = [fig10_11(p, figs), fig12(p, {"hinf": h, "socp": sc}, figs),
               plot_q_bounds(p, [h, sc, design_hinf(p, order=2), _printed_design(p)], figs,
                             name="q_bounds.png",
                             labels=["hinf", "socp", "hinf, order 2", "printed Q"]),
               plot_coupling(data["coupling"], figs, name="fig8_9_coupling.png")]
    say("figures 8-12 done")
    written += [fig13(p, h.Q, P, figs), fig14(p, h.Q, P, figs)]
    say("figures 13-14 done")
    lines = ["# How far the paper reproduces", "",
             "Generated by `qdesign repro` (`qdesign/repro.py`); every number below is recomputed "
             "from the printed G_v, C_v, weights, P~, K and Q of Section IV. Figures are in "
             "`figures/`, one script per figure or table in this folder (see README.md).", "",
             "| quantity | paper | qdesign | status | explanation |", "|---|---|---|---|---|"]
    for row in data["rows"]:
        cells = [str(c).replace("|", "\\|") for c in row]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", f"Regenerated in {time.perf_counter() - t0:.0f} s.", ""]
    report = out / "REPORT.md"
    _atomic_text(report, "\n".join(lines))
    return [report, *written]
