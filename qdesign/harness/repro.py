"""Reproduction of the paper's numbers: ``qdesign repro`` writes REPORT.md and the figures.

Every number the paper states in Section IV is recomputed here from the printed G_v, C_v,
weights, P~, K and Q, beside what qdesign gets. Each row's *status* is computed from the
numbers it judges (:func:`judge`: within a stated tolerance of the paper's value, or a
condition that holds or fails), never typed; the explanation is rendered from the same
numbers. The figures are drawn by :mod:`qdesign.harness.plots`, one function each, which the
scripts in
``paper_repro/`` also call.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..certified.records import clean
from ..certified.result import Design
from ..certified.status import OPTIMAL
from ..certified.verify import certify
from ..core.dob import check_eq28, check_eq33
from ..core.errors import ProblemError
from ..core.heavy import ct
from ..core.io import write_json, write_text
from ..core.lti import dc_gain, freqresp, relative_degree, zpk_data, zpk_to_ss
from ..problem import load_problem
from ..routes.hinf import design_hinf
from ..routes.nehari import lower_bound
from ..routes.socp import design_socp
from ..sim import estimate_loop_delay, make_controller, pod
from ..sim import simulate as run_sim
from ..sim.linear import margins_with_delay, predicted_rate_response
from .plots import (
    plot_coupling,
    plot_open_loop,
    plot_q_bounds,
    plot_suppression,
    plot_time_responses,
    plot_weights,
)
from .runs import cross_coupling, run_controllers, sweep_suppression

__all__ = ["paper_numbers", "SECTIONS", "write_report", "Row", "judge", "PRINTED_Q", "PRINTED_K",
           "printed_q", "printed_k", "printed_design", "TOLERANCES", "report_table"]

# Section IV's printed K (numerator, denominator in descending powers of s) and Q (zpk)
PRINTED_K = ([1.658e04, 4.045e06], [1.0, 7.434e04, 3.717e05])
PRINTED_Q = ([], [-7.433e04, -59.46], 4.0451e06)
# Relative tolerance within which a recomputed number counts as the paper's (its printed
# precision: the paper rounds to 3-4 significant digits).
# the frequencies of the cross-coupling figure (Figs. 8-9 analogue), up to the paper's 30 Hz
COUPLING_FREQS_HZ = (1.0, 3.0, 10.0, 20.0, 30.0)
TOLERANCES = {"margin_db": 0.1, "margin_deg": 0.5, "rel": 0.01, "suppression_db": 2.0}


@dataclass(frozen=True)
class Row:
    """One row of the report.

    Attributes
    ----------
    quantity, paper, qdesign, status, explanation : str
        The cells; ``status`` is computed by :func:`judge` from ``values``.
    values : dict
        The numbers the cells are rendered from (the report test compares them).
    """

    quantity: str
    paper: str
    qdesign: str
    status: str
    explanation: str
    values: dict = field(default_factory=dict)

    def cells(self) -> list[str]:
        """The five cells of the Markdown table."""
        return [self.quantity, self.paper, self.qdesign, self.status, self.explanation]


def judge(kind: str, value, target=None, tol: float | None = None) -> str:
    """A status word from the numbers.

    ``"close"``: ``value`` within ``tol`` (absolute) of ``target`` -> ``reproduced`` else
    ``differs``; ``"rel"``: the same, relative; ``"holds"``: a boolean condition ->
    ``reproduced`` / ``fails``; ``"computed"``: the paper states no number.
    """
    if kind == "computed":
        return "computed"
    if kind == "holds":
        return "reproduced" if bool(value) else "fails"
    if value is None or not np.isfinite(value):
        return "differs"
    if kind == "close":
        return "reproduced" if abs(value - target) <= tol else "differs"
    if kind == "rel":
        return "reproduced" if abs(value / target - 1.0) <= tol else "differs"
    raise ValueError(kind)


def printed_q():
    """The paper's printed Q as a state-space cascade."""
    return zpk_to_ss(*PRINTED_Q)


def printed_k():
    """The paper's printed K as a transfer function."""
    return ct.tf(*PRINTED_K)


def printed_design(p):
    """The printed Q wrapped as a certified Design, for the figures."""
    Q = printed_q()
    certs = certify(p, Q)
    return Design(p.name, "printed", OPTIMAL, Q, None, certs["eq35"].norm, None,
                  {k: c.norm for k, c in certs.items()}, True, relative_degree(Q), 0.0,
                  {"certificates": {k: c.to_dict() for k, c in certs.items()}},
                  certified=all(c.certified for c in certs.values()), problem_data=p.data)


def _bandwidth_hz(L, delay_s=0.0):
    f = np.logspace(-1, 3, 20000)
    r = np.asarray(L(2j * np.pi * f)).ravel() * np.exp(-2j * np.pi * f * delay_s)
    T = np.abs(r / (1 + r))
    return float(f[np.flatnonzero(T < 10 ** (-3 / 20))[0]]), float(20 * np.log10(T.max()))


def _loop_rows(p, P, tol):
    """Margins, crossover, bandwidth and the approximation of L (Section IV's loop)."""
    L = ct.series(ct.ss(p.controller), ct.ss(p.plant))
    w = np.logspace(-2, 5, 40000)
    pm0, gm0, wc = margins_with_delay(L, 0.0, w)
    fc = wc / (2 * np.pi)
    dly = estimate_loop_delay(p, P)
    gain_for_143 = 1.0 / abs(complex(np.asarray(L(2j * np.pi * 14.3)).ravel()[0]))
    bw0, _ = _bandwidth_hz(L)
    bwd, peak = _bandwidth_hz(L, dly["delay_pm_s"])
    fc_approx = np.sqrt(50.0**2 - 1.0) / 0.5 / (2 * np.pi)
    dc_L = 20 * np.log10(abs(dc_gain(L)))
    Ts = P.sample_time_s
    T_gm, T_pm = dly["delay_gm_s"] * 1e3, dly["delay_pm_s"] * 1e3
    gm_txt = "inf" if not np.isfinite(gm0) else f"{gm0:.1f} dB"
    rows = [
        Row("Gain margin of C_v G_v", "10.2 dB", f"{gm_txt} (no delay); {T_gm:.2f} ms of loop "
            "delay gives 10.2 dB", judge("close", gm0, 10.2, tol["margin_db"]),
            f"the printed G_v and C_v have no phase crossover; a pure delay of {T_gm:.2f} ms "
            f"gives 10.2 dB, and {T_pm:.2f} ms gives the stated phase margin: the two margins "
            f"agree on one delay (in the simulator: ZOH {0.5 * Ts * 1e3:.1f} ms + "
            f"{P.computation_delay_samples} sample + gyro {dly['gyro_lag_s'] * 1e3:.2f} ms + "
            f"{dly['extra_delay_samples']} samples)",
            {"gm_db": gm0, "delay_gm_ms": T_gm, "delay_pm_ms": T_pm}),
        Row("Phase margin of C_v G_v", "54.3 deg", f"{pm0:.1f} deg (no delay); 54.3 deg with "
            f"{T_pm:.2f} ms", judge("close", pm0, 54.3, tol["margin_deg"]),
            f"{pm0 - 54.3:.1f} deg of phase at the crossover is a delay of {T_pm:.2f} ms",
            {"pm_deg": pm0}),
        Row("Open-loop crossover", "14.3 Hz", f"{fc:.2f} Hz", judge("rel", fc, 14.3, tol["rel"]),
            f"{1 - fc / 14.3:.1%} lower; a delay does not move it; a controller gain "
            f"x{gain_for_143:.3f} ({20 * np.log10(gain_for_143):+.2f} dB) would put it at 14.3 "
            "Hz", {"crossover_hz": fc, "gain_for_14_3": gain_for_143}),
        Row("Closed-loop bandwidth", "20 Hz", f"{bw0:.1f} Hz (no delay); {bwd:.1f} Hz with the "
            f"{T_pm:.2f} ms delay ({peak:.1f} dB peaking)",
            judge("rel", bw0, 20.0, 5 * tol["rel"]),
            "-3 dB of C_v G_v/(1+C_v G_v); the stated 20 Hz lies between the two"
            if min(bw0, bwd) < 20 < max(bw0, bwd) else
            "-3 dB of C_v G_v/(1+C_v G_v); the stated 20 Hz lies outside both",
            {"bandwidth_hz": bw0, "bandwidth_delay_hz": bwd}),
        Row("L approximately 50/(0.5s+1)", f"crossover {fc_approx:.1f} Hz, DC "
            f"{20 * np.log10(50):.1f} dB", f"C_v G_v: crossover {fc:.2f} Hz, DC {dc_L:.1f} dB",
            judge("close", dc_L, 20 * np.log10(50), 3.0),
            f"the approximation crosses 0 dB at {fc_approx:.1f} Hz, near the {fc:.2f} Hz of "
            f"C_v G_v, but is {dc_L - 20 * np.log10(50):.0f} dB lower at DC: it describes the "
            "loop near crossover only", {"dc_db": dc_L}),
    ]
    return rows, dly


def _design_rows(p, h, sc, tol):
    """The printed Q and K against qdesign's designs, and the certified bound."""
    z_h, p_h, k_h = zpk_data(h.Q)
    dominant = float(-p_h[np.argmin(np.abs(p_h))].real)
    fast = float(-p_h[np.argmax(np.abs(p_h))].real) if p_h.size > 1 else np.nan
    q0, q0_printed = dc_gain(h.Q), 4.0451e6 / (7.433e4 * 59.46)
    dom_ok = abs(dominant / 59.46 - 1) <= tol["rel"]
    q0_ok = abs(q0 / q0_printed - 1) <= tol["rel"]
    fast_ok = abs(fast / 7.433e4 - 1) <= 0.1
    q_status = ("reproduced" if dom_ok and q0_ok and fast_ok else
                "dominant pole and Q(0) reproduced; fast pole differs" if dom_ok and q0_ok
                else "differs")
    Qp = printed_q()
    cost_printed = certify(p, Qp)
    lb = lower_bound(p)
    QK = ct.feedback(ct.series(ct.ss(printed_k()), ct.ss(p.pseudo_plant)), 1)
    qk_poles = np.sort_complex(ct.poles(QK))
    qk_stable = bool(np.all(qk_poles.real < 0))
    K_num = PRINTED_Q[2] * np.array([1e-4, 0.004, 1.0])
    K_den = np.poly(PRINTED_Q[1]) - np.array([0.0, 0.0, PRINTED_Q[2]])
    factored = (f"{k_h:.4g}/((s+{-p_h[-1].real:.4g})(s+{-p_h[0].real:.4g}))" if p_h.size == 2
                else f"order {h.order}")
    return [
        Row("Q of Section IV", "4.0451e06/((s+7.433e04)(s+59.46))", factored, q_status,
            f"the dominant pole {dominant:.2f} vs 59.46 ({abs(dominant / 59.46 - 1):.2%}); Q(0) = "
            f"{q0:.4f} vs {q0_printed:.4f}; the fast pole {fast:.4g} vs 7.433e04 is set by "
            "hinfsyn's regularisation (rho) and moves to infinity as rho -> 0",
            {"dominant_pole": dominant, "q0": q0, "fast_pole": fast}),
        Row("Cost of the printed Q on eq. (35)", "not stated",
            f"{cost_printed['eq35'].norm:.4f} (qdesign hinf {h.verified_gamma:.4f}, socp "
            f"{sc.verified_gamma:.4f})", judge("computed", None),
            f"the printed Q is {cost_printed['eq35'].norm / lb.lo - 1:.1%} above the certified "
            f"eq. (35) infimum {lb.lo:.6f}", {"printed_cost": cost_printed["eq35"].norm}),
        Row("Infimum of eq. (35)", "not stated", f"[{lb.lo:.9f}, {lb.hi:.9f}] "
            f"({'certified' if lb.certified else 'not certified'})", judge("computed", None),
            f"no Q beats {lb.lo:.9f} (Nehari's theorem, decided in ball arithmetic); hinf is "
            f"{h.verified_gamma / lb.lo - 1:.2e} above it, "
            f"socp {sc.verified_gamma / lb.lo - 1:.2e}",
            {"bound_lo": lb.lo, "bound_hi": lb.hi}),
        Row("K of Section IV", "(1.658e04 s + 4.045e06)/(s^2 + 7.434e04 s + 3.717e05)",
            f"closed with P~: Q poles {', '.join(f'{z:.3g}' for z in qk_poles[-2:])}",
            "reproduced" if qk_stable else "differs",
            ("the printed K gives a stable Q" if qk_stable else "the printed K gives an "
             "unstable Q") + f"; the K that the printed Q implies is ({K_num[0]:.1f} s^2 + "
            f"{K_num[1]:.5g} s + {K_num[2]:.5g})/(s^2 + {K_den[1]:.4g} s + {K_den[2]:.4g}): it "
            "cancels P~'s poles and has the s^2 term the printed K lacks (its s coefficient "
            f"is {abs(K_num[1] / 1.658e4 - 1):.1%} off the printed 1.658e04)",
            {"qk_max_real": float(np.max(qk_poles.real))}),
    ]


def _condition_rows(p, h):
    """The paper's conditions (27)-(33) with its weights."""
    wgrid = np.logspace(-2, 5, 4000)
    c28 = check_eq28(p.weights["W_P"], p.L, p.W_PD, wgrid)
    c33 = check_eq33(p.W_MD, p.weights["W_M"], p.L, wgrid)
    w_inf = float(abs(ct.ss(p.W_PD).D[0, 0]))
    wp_inf = float(abs(ct.ss(p.weights["W_P"]).D[0, 0]))
    eq31 = h.constraints["eq31"]

    def word(check):
        return "holds" if check.holds else "fails"

    return [
        Row("Eq. (29) below 1", "implied", f"||W_PD (1-Q)|| >= |W_PD(inf)| = {w_inf:.4g} for "
            f"every Q; qdesign {h.constraints['eq29']:.4f}",
            judge("holds", h.constraints["eq29"] < 1),
            f"W_PD tends to {w_inf:.4g}: (29) and (34) cannot both be below 1" if w_inf >= 1
            else "eq. (29) can be met", {"eq29": h.constraints["eq29"]}),
        Row("Eq. (27) below 1", "implied", f"||W_P S_clo|| >= |W_P(inf)| = {wp_inf:.4g}; qdesign "
            f"{h.constraints['eq27']:.4f}", judge("holds", h.constraints["eq27"] < 1),
            f"W_P tends to {wp_inf:.4g}" + (": eq. (27) cannot be met" if wp_inf >= 1 else ""),
            {"eq27": h.constraints["eq27"]}),
        Row("Eq. (30): robust stability of the closed loop", "guaranteed",
            f"||W_M T_clo|| = {eq31:.4f} (margin {1 / eq31:.3f})", judge("holds", eq31 < 1),
            "eq. (30) holds with the paper's W_M" if eq31 < 1 else "eq. (30) fails",
            {"eq31": eq31}),
        Row("Eqs. (28) and (33) with L = C_v G_v", "assumed", f"(28) {word(c28)} (worst ratio "
            f"{c28.worst_ratio:.3f}); (33) {word(c33)} (worst ratio {c33.worst_ratio:.3f})",
            judge("holds", c28.holds and c33.holds), "checked pointwise on 4000 frequencies",
            {"eq28_ratio": c28.worst_ratio, "eq33_ratio": c33.worst_ratio}),
    ]


def _simulation_rows(p, P, h, coup, progress):
    """Cross-coupling and the 0.5 Hz improvement in the simulated pod."""
    worst_coupling = max(max(c["coupling_db"]) for c in coup)
    T = P.sample_time_s
    elev = make_controller("C", p, T)
    zt = make_controller("C", p, T)
    db_ = make_controller("C+dobc", p, T, Q=h.Q)
    a = run_sim(P, zt, 0.5, elevation_controller=elev).value
    b = run_sim(P, db_, 0.5, elevation_controller=elev).value
    la = 20 * np.log10(abs(predicted_rate_response(P.linear(), zt, 0.5)[0]))
    lb = 20 * np.log10(abs(predicted_rate_response(P.linear(), db_, 0.5)[0]))

    def improvement(PP):
        return (run_sim(PP, db_, 0.5, elevation_controller=elev).value
                - run_sim(PP, zt, 0.5, elevation_controller=elev).value)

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
    one_minus_qp = 20 * np.log10(abs(1 - freqresp(printed_q(), np.array([np.pi]))[0]))
    progress("simulations done")
    return [
        Row("Cross-coupling within 30 Hz", "below -25 dB", f"{worst_coupling:.1f} dB at worst "
            "(simulated pod)", "reproduced by construction" if worst_coupling < -25
            else "differs",
            f"the paper gives no inertia values: products of inertia of {P.K_yz:g} kg m^2 "
            f"({P.K_yz / (P.J_az + P.J_ez):.1%} of the axis inertia) give it; the coupling grows "
            "6 dB per doubling (tests/test_sim.py)", {"worst_coupling_db": worst_coupling}),
        Row("DOBC over zero-type at 0.5 Hz", "about -11 dB", f"{b - a:.1f} dB simulated "
            f"({a:.1f} -> {b:.1f}); {lb - la:.1f} dB linear",
            judge("close", b - a, -11.0, TOLERANCES["suppression_db"]),
            f"in the linear loop the improvement is |1 - Q| (eq. (24)): {one_minus_q:.1f} dB for "
            f"qdesign's Q, {one_minus_qp:.1f} dB for the printed Q, so the gap to -11 dB is not "
            "in Q; in the simulation the improvement is " + ", ".join(
                f"{v:.1f} dB with {k}" for k, v in variants.items())
            + ": a measurement floor or plant dynamics beyond G_v on the real pod are left",
            {"improvement_db": b - a, "linear_improvement_db": lb - la,
             **{f"improvement_{k}": v for k, v in variants.items()}}),
    ]


SECTIONS = ("loop", "designs", "conditions", "simulation")


def paper_numbers(problem=None, progress=None, sections=SECTIONS) -> dict:
    """Recompute every number of Section IV; returns the rows and the designs.

    Parameters
    ----------
    problem : Problem, optional
        The paper's problem (default: the embedded one); a modified copy shows how the
        statuses follow the numbers.
    progress : callable, optional
        Called with a short message after each section.
    sections : sequence of str
        Which rows to compute, from :data:`SECTIONS` (the loop's margins, the designs against
        the printed Q and K, the conditions (27)-(33), the simulated pod).

    Returns
    -------
    dict
        ``rows`` (list of :class:`Row`), ``problem``, ``params`` and, when computed, ``hinf``,
        ``socp``, ``coupling``, ``delay``.
    """
    unknown = sorted(set(sections) - set(SECTIONS))
    if unknown:
        raise ProblemError(f"unknown report sections {unknown}; choose from {list(SECTIONS)}")
    say = progress or (lambda m: None)
    p = problem or load_problem("paper")
    P = pod.params(p)
    tol = TOLERANCES
    out = {"problem": p, "params": P}
    rows = []
    if "loop" in sections:
        loop_rows, out["delay"] = _loop_rows(p, P, tol)
        rows += loop_rows
        say("margins and bandwidth done")
    if {"designs", "conditions", "simulation"} & set(sections):
        out["hinf"], out["socp"] = h, sc = design_hinf(p), design_socp(p, continuous=True)
        say("designs done")
    if "designs" in sections:
        rows += _design_rows(p, h, sc, tol)
    if "conditions" in sections:
        rows += _condition_rows(p, h)
    if "simulation" in sections:
        out["coupling"] = coup = [
            cross_coupling(p, P, driven=d, freqs_hz=COUPLING_FREQS_HZ)
            for d in ("el", "az")]
        say("coupling done")
        rows += _simulation_rows(p, P, h, coup, say)
    out["rows"] = rows
    return out


def report_table(rows) -> list[str]:
    """The Markdown table of the rows."""
    lines = ["| quantity | paper | qdesign | status | explanation |", "|---|---|---|---|---|"]
    for row in rows:
        lines.append("| " + " | ".join(str(c).replace("|", "\\|") for c in row.cells()) + " |")
    return lines


def report_figures(data, figs, progress=None) -> list[Path]:
    """The report's figures (Figs. 8-14 analogues) from :func:`paper_numbers`' ``data``."""
    say = progress or (lambda m: None)
    p, h, sc, P = data["problem"], data["hinf"], data["socp"], data["params"]
    written = [plot_weights(p, figs),
               plot_open_loop(p, {"hinf": h, "socp": sc}, figs, name="fig12_open_loop.png",
                              approximation=("paper: 50/(0.5s+1)", ct.tf([50.0], [0.5, 1.0]))),
               plot_q_bounds(p, [h, sc, design_hinf(p, order=2), printed_design(p)], figs,
                             labels=["hinf", "socp", "hinf, order 2", "printed Q"]),
               plot_coupling(data["coupling"], figs, name="fig8_9_coupling.png")]
    say("figures 8-12 done")
    written += [plot_suppression(sweep_suppression(p, P, Q=h.Q), figs,
                                 name="fig13_suppression.png"),
                plot_time_responses(run_controllers(p, P, Q=h.Q), figs,
                                    name="fig14_time.png")]
    say("figures 13-14 done")
    return written


def write_report(out_dir, progress=None) -> list[Path]:
    """Regenerate REPORT.md, its numbers (report_values.json) and the figures in ``out_dir``."""
    say = progress or (lambda m: None)
    t0 = time.perf_counter()
    out = Path(out_dir)
    figs = out / "figures"
    data = paper_numbers(progress=say)
    written = report_figures(data, figs, say)
    lines = ["# How far the paper reproduces", "",
             "Generated by `qdesign repro` (`qdesign/harness/repro.py`); every number below is "
             "recomputed from the printed G_v, C_v, weights, P~, K and Q of Section IV, and every "
             "status is computed from the numbers it judges (`qdesign.harness.repro.judge`, "
             "tolerances in `qdesign.harness.repro.TOLERANCES`). The numbers behind each row are "
             "in `report_values.json`. Figures are in `figures/`, one script per figure or table "
             "in this folder (see README.md).", "", *report_table(data["rows"]), "",
             f"Regenerated in {time.perf_counter() - t0:.0f} s.", ""]
    report = write_text(out / "REPORT.md", "\n".join(lines))
    values = write_json(out / "report_values.json", clean(
        {r.quantity: {"status": r.status, **r.values} for r in data["rows"]}))
    return [report, values, *written]
