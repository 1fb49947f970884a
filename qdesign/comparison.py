"""Comparison harness: both design routes on one problem, certified and measured side by side.

For each design (the hinf route; the socp route with its defaults; and, where the problem has
a controller and the closed-loop weights, socp variants with the closed-loop constraints of
eqs. (27)/(31) and with Q(0) = 1) this certifies every cost, then measures robust stability,
disturbance rejection (linear and simulated), noise and cost of computation.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import control as ct
import numpy as np

from .errors import ProblemError
from .hinf import design_hinf
from .lti import freqresp
from .result import SOLUTION_PRESENT
from .socp import design_socp

__all__ = ["compare", "Comparison", "VARIANTS", "MONTE_CARLO", "monte_carlo", "noise_measures",
           "COMPARE_FREQS_HZ"]

COMPARE_FREQS_HZ = (0.5, 3.0, 10.0)
# Monte Carlo over perturbed plants (uniform ranges, relative to the nominal values)
MONTE_CARLO = {"gain": (0.7, 1.3), "tau_mech": (0.7, 1.3), "tau_elec": (0.5, 2.0),
               "extra_delay_samples": (0, 6)}


def _variants(problem):
    """(label, callable) of the designs compared on this problem."""
    out = [("hinf", lambda: design_hinf(problem)), ("socp", lambda: design_socp(problem))]
    closed = problem.L is not None and {"W_P", "W_M"} <= set(problem.weights)
    if closed:
        # eqs. (27)/(31) directly: minimise eq. (27) with eq. (31) held, and eq. (35) with
        # eq. (31) held in place of the W_MD detour of eq. (33)
        out.append(("socp-closed-loop",
                    lambda: design_socp(problem, formulation="closed_loop", hard=["eq30"])))
        out.append(("socp-eq35+eq31", lambda: design_socp(problem, hard=["eq30"])))
    out.append(("socp-q0", lambda: design_socp(problem, q0=True)))
    return out


VARIANTS = ("hinf", "socp", "socp-closed-loop", "socp-eq35+eq31", "socp-q0")


@dataclass
class Comparison:
    """The outcome of :func:`compare`.

    Attributes
    ----------
    problem : str
    rows : list of dict
        One per design, in the JSON contract's form.
    designs : dict[str, Design]
    sim_runs : dict[str, list]
        Simulated runs (SimResult) per design, plus ``"zero-type"`` for the loop without DOB.
    baseline : dict
        The zero-type loop without DOB: simulated and linear suppression.
    timings : dict
    """

    problem: str
    rows: list
    designs: dict
    sim_runs: dict = field(default_factory=dict)
    baseline: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The public JSON contract."""
        from .result import _clean

        return _clean({"problem": self.problem, "rows": self.rows, "baseline": self.baseline,
                       "timings_s": self.timings})

    def table(self) -> str:
        """A readable table of the rows."""
        keys = ["eq27", "eq29", "eq30", "eq34", "eq35"]
        head = (f"{'method':18s} {'gamma':>8s} " + " ".join(f"{k:>8s}" for k in keys)
                + f" {'rs_margin':>9s} {'stable_mc':>9s} " + " ".join(
                    f"{'S ' + f + 'Hz':>9s}" for f in ("0.5", "3", "10"))
                + f" {'order':>5s} {'time_s':>7s}")
        lines = [head]

        def fmt(v, w=8, p=4):
            return f"{v:{w}.{p}g}" if isinstance(v, (int, float)) and v is not None else \
                f"{'-':>{w}s}"

        for r in self.rows:
            c = r["constraints"]
            lines.append(
                f"{r['method']:18s} {fmt(r['verified_gamma'])} "
                + " ".join(fmt(c.get(k)) for k in keys)
                + f" {fmt(r['rs_margin'], 9)} {fmt(r['monte_carlo']['fraction_stable'], 9, 3)} "
                + " ".join(fmt(r["suppression_db"].get(f), 9, 4) for f in ("0.5", "3", "10"))
                + f" {r['order']:5d} {r['solve_time_s']:7.3f}")
        b = self.baseline
        mc = b.get("monte_carlo", {}).get("fraction_stable")
        lines.append(f"{'zero-type, no DOB':18s} {'':8s} " + " ".join(f"{'':8s}" for _ in keys)
                     + f" {'':9s} {fmt(mc, 9, 3)} " + " ".join(
                         fmt(b["suppression_db"].get(f), 9, 4) for f in ("0.5", "3", "10")))
        lines.append("gamma = certified norm of the design's objective (eq. 35; eq. 27 for "
                     "socp-closed-loop); S = simulated suppression |omega_az|/|base rate| in dB "
                     "(LuGre friction, delays, noise); rs_margin = 1/||W_M T_clo|| (eq. 30); "
                     "stable_mc = fraction of perturbed plants kept stable")
        return "\n".join(lines)


def _perturbed_plant(problem, k, a, b):
    """G_v with its gain and time constants scaled: k G(0) / ((a t1 s + 1)(b t2 s + 1))."""
    p = np.sort(np.abs(np.real(ct.poles(problem.plant))))
    if p.size != 2 or np.any(np.abs(np.imag(ct.poles(problem.plant))) > 0):
        raise ProblemError("the Monte Carlo perturbs a plant with two real poles (like G_v)")
    t1, t2 = 1 / p[0], 1 / p[1]
    g0 = float(np.real(ct.dcgain(problem.plant)))
    return ct.tf([k * g0], np.polymul([a * t1, 1.0], [b * t2, 1.0])), a * t1


def monte_carlo(problem, controller, params, n: int = 200, seed: int = 0) -> dict:
    """Robust stability and worst-case rejection over randomly perturbed plants (linear).

    Samples the gain and both time constants of G_v and the loop delay uniformly over
    :data:`MONTE_CARLO` (the time constant of the mechanics stands for the viscous friction
    f_m, which differs with the direction of rotation), closes the sampled-data loop with the
    controller (DOB on the *nominal* P_n), and records whether it is stable and, where it is,
    the suppression at 0.5, 3 and 10 Hz.
    """
    from .sim.linear import gyro_model, sampled_rate_response

    rng = np.random.default_rng(seed)
    T = params.sample_time_s
    Gy = gyro_model(params)
    K = controller.as_lti(T)
    stable, worst = 0, {f: -np.inf for f in COMPARE_FREQS_HZ}
    for _ in range(n):
        k = rng.uniform(*MONTE_CARLO["gain"])
        a = rng.uniform(*MONTE_CARLO["tau_mech"])
        b = rng.uniform(*MONTE_CARLO["tau_elec"])
        dx = int(rng.integers(MONTE_CARLO["extra_delay_samples"][0],
                              MONTE_CARLO["extra_delay_samples"][1] + 1))
        G, tau_m = _perturbed_plant(problem, k, a, b)
        d = 1 + dx
        Pd = ct.c2d(ct.series(ct.ss(G), ct.ss(Gy)), T, "zoh")
        delay = ct.ss(np.eye(d, k=-1), np.eye(d, 1), np.eye(1, d, d - 1), 0, T)
        L = ct.series(ct.series(-K, delay), Pd)  # y -> u -> delayed -> measured
        cl = ct.feedback(L, 1)
        if np.max(np.abs(ct.poles(cl))) >= 1.0:
            continue
        stable += 1
        Pr = ct.tf([1.0], [tau_m, 1.0])  # base rate couples through the viscous friction
        resp = sampled_rate_response(G, Pr, Gy, controller.K_eff, T, d, COMPARE_FREQS_HZ)
        for f, v in zip(COMPARE_FREQS_HZ, 20 * np.log10(np.abs(resp))):
            worst[f] = max(worst[f], float(v))
    return {"samples": n, "fraction_stable": stable / n,
            "worst_suppression_db": {f"{f:g}": (v if np.isfinite(v) else None)
                                     for f, v in worst.items()},
            "ranges": {k: list(v) for k, v in MONTE_CARLO.items()}, "seed": seed}


def noise_measures(problem, controller, params, Q) -> dict:
    """Gyro noise to output, and Q's high-frequency gain.

    ``noise_rms_gain``: RMS of the azimuth rate over RMS of white gyro noise (the discrete
    complementary sensitivity of the loop, averaged over 0..Nyquist); ``noise_peak_db``: its
    peak; ``q_gain_db_at_hz``: |Q| at 50, 100 and 500 Hz.
    """
    from .sim.linear import gyro_model

    T = params.sample_time_s
    d = 1 + params.extra_delay_samples
    w = np.linspace(1e-3, np.pi / T, 4000)
    z = np.exp(1j * w * T)
    Pd = ct.c2d(ct.series(ct.ss(problem.plant), ct.ss(gyro_model(params))), T, "zoh")
    pd = np.asarray(Pd(z)).ravel() * z ** (-d)
    K = controller.K_eff(w, T)
    # noise n on the measurement: omega = -P u, u = K (y), y = G omega + n -> T = P K/(1+P K G)
    Pw = ct.c2d(ct.ss(problem.plant), T, "zoh")
    pw = np.asarray(Pw(z)).ravel() * z ** (-d)
    Tn = pw * K / (1 + pd * K)
    q = {f"{f:g}": float(20 * np.log10(abs(freqresp(Q, np.array([2 * np.pi * f]))[0])))
         for f in (50.0, 100.0, 500.0)}
    return {"noise_rms_gain": float(np.sqrt(np.mean(np.abs(Tn) ** 2))),
            "noise_peak_db": float(20 * np.log10(np.max(np.abs(Tn)))), "q_gain_db_at_hz": q}


def _s_clo_db(problem, Q, freqs):
    w = 2 * np.pi * np.asarray(freqs, float)
    L = problem.L
    s = (1 - freqresp(Q, w)) / (1 + freqresp(L, w)) if L is not None else 1 - freqresp(Q, w)
    return {f"{f:g}": float(20 * np.log10(abs(v))) for f, v in zip(freqs, s)}


def compare(problem, *, simulate: bool = True, mc_samples: int = 200, seed: int = 0,
            progress=None) -> Comparison:
    """Design by every route, certify, and measure side by side.

    Parameters
    ----------
    problem : Problem
    simulate : bool
        Run the gimbal simulator (needs the problem's controller).
    mc_samples : int
        Monte Carlo samples per design.
    seed : int
    progress : callable, optional
        Called with one line of text per step (the CLI prints them).

    Returns
    -------
    Comparison
    """
    from .sim import GimbalParams, make_controller
    from .sim import simulate as run_sim
    from .sim.linear import predicted_rate_response

    say = progress or (lambda msg: None)
    t_all = time.perf_counter()
    P = GimbalParams()
    T = P.sample_time_s
    has_loop = problem.controller is not None
    rows, designs, sim_runs, timings = [], {}, {}, {}
    elev = make_controller("zero-type", problem, T) if has_loop and simulate else None
    baseline = {}
    if has_loop:
        z = make_controller("zero-type", problem, T)
        baseline["linear_suppression_db"] = {
            f"{f:g}": float(20 * np.log10(abs(predicted_rate_response(P.linear(), z, f)[0])))
            for f in COMPARE_FREQS_HZ}
        baseline["s_db"] = _s_clo_db(problem, ct.ss([], [], [], [[0.0]]), COMPARE_FREQS_HZ)
        baseline["monte_carlo"] = monte_carlo(problem, z, P, mc_samples, seed)
        if simulate:
            runs = [run_sim(P, z, f, elevation_controller=elev, seed=seed)
                    for f in COMPARE_FREQS_HZ]
            sim_runs["zero-type"] = runs
            baseline["suppression_db"] = {f"{r.freq_hz:g}": r.suppression_db for r in runs}
        else:
            baseline["suppression_db"] = {}
        say(f"baseline zero-type loop done ({time.perf_counter() - t_all:.1f} s)")
    variants = _variants(problem)
    for i, (label, make) in enumerate(variants, 1):
        t0 = time.perf_counter()
        d = make()
        designs[label] = d
        say(f"[{i}/{len(variants)}] {label}: {d.status}, verified gamma "
            f"{d.verified_gamma if d.verified_gamma is None else round(d.verified_gamma, 6)} "
            f"({d.solve_time_s:.2f} s)")
        row = {"method": label, "status": d.status, "verified_gamma": d.verified_gamma,
               "gamma": d.gamma, "gamma_lower_bound": d.gamma_lower_bound,
               "constraints": {k: d.constraints.get(k) for k in
                               ("eq27", "eq29", "eq30", "eq34", "eq35")},
               "rs_margin": None, "monte_carlo": {"fraction_stable": None},
               "suppression_db": {}, "linear_suppression_db": {}, "s_clo_db": {},
               "noise": {}, "order": d.order, "relative_degree": d.relative_degree,
               "solve_time_s": d.solve_time_s}
        if d.status in SOLUTION_PRESENT:
            eq30 = d.constraints.get("eq30")
            row["rs_margin"] = 1.0 / eq30 if eq30 else None
            row["s_clo_db"] = _s_clo_db(problem, d.Q, COMPARE_FREQS_HZ)
            if has_loop:
                c = make_controller("zero-type+dobc", problem, T, Q=d.Q)
                row["linear_suppression_db"] = {
                    f"{f:g}": float(20 * np.log10(abs(
                        predicted_rate_response(P.linear(), c, f)[0])))
                    for f in COMPARE_FREQS_HZ}
                row["monte_carlo"] = monte_carlo(problem, c, P, mc_samples, seed)
                row["noise"] = noise_measures(problem, c, P, d.Q)
                if simulate:
                    runs = [run_sim(P, c, f, elevation_controller=elev, seed=seed)
                            for f in COMPARE_FREQS_HZ]
                    sim_runs[label] = runs
                    row["suppression_db"] = {f"{r.freq_hz:g}": r.suppression_db for r in runs}
        rows.append(row)
        timings[label] = time.perf_counter() - t0
        say(f"      measured ({timings[label]:.1f} s)")
    timings["total"] = time.perf_counter() - t_all
    return Comparison(problem.name, rows, designs, sim_runs, baseline, timings)
