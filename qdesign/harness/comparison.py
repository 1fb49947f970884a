"""Comparison harness: every design route on one problem, certified and measured side by side.

For each design (the hinf route; the socp route with its defaults; the exact optimum of
eq. (35); and, where the problem has a controller and the closed-loop weights, socp variants
with the closed-loop constraints of eqs. (27)/(31) and with Q(0) = 1) this certifies every
cost and measures what the problem allows:

* always: the certified costs (registry columns and every ``rs:<name>``), the gap to the
  eq. (35) lower bound, the DOB's own rejection ``|1 - Q|`` at the disturbance frequencies,
  and a Monte Carlo of the DOB's loop ``1 + Delta Q`` (eq. 17) when there is no controller;
* with a controller: the robust-stability margin ``1 / ||W_M T_clo||``, the closed-loop
  rejection (linear sampled-data prediction and simulation, of the problem's own loop or of
  its ``[pod]`` model), a Monte Carlo of the sampled loop, noise, and the measured loops.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import re
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from ..certified.records import clean
from ..certified.result import Design
from ..certified.spec import NO_MARGIN_RTOL, spec_verdict
from ..certified.status import SOLUTION_PRESENT, SOLVER_ERROR
from ..core.errors import ProblemError, QDesignError, SimulationDiverged
from ..core.heavy import ct
from ..core.io import publish, write_json, write_text
from ..core.lti import freqresp, ss_response
from ..core.options import check_count
from ..core.parallel import fork_map
from ..core.threads import blas_threads
from ..loop.loopcheck import checked
from ..loop.margins import loop_margins
from ..loop.saved import judge_saved
from ..problem import as_problem
from ..problem.costs import COST_COLUMNS, COST_LABELS, table_columns
from ..problem.settings import SPEC_KEYS, SPEC_PREFIXES
from ..routes import design
from ..routes.nehari import bound_applies, lower_bound
from ..sim import pod
from ..sim.controllers import make_controller
from ..sim.record import STEP_KEYS
from .loopplants import describe_fit, loop_plants
from .montecarlo import dob_loop_monte_carlo, monte_carlo, plant_batch
from .plots import compare_figures
from .report import compare_report, plant_rows
from .shippable import describe as describe_recommendation
from .shippable import recommend
from .simulation import generic_predictions, generic_runs

__all__ = ["compare", "Comparison", "variants", "noise_measures", "measured_loops",
           "CSV_BASE_COLUMNS", "run_compare_command"]


# the low-order row of every comparison: a Q of at most this many states (the filter one ships,
# qdesign.harness.shippable; three biquads: within 0.03% of the default in z on the paper, the belt
# axis
# and the measured axis, where order 4 costs 5.5%)
SHIP_ORDER = 6


# how the table's legend names an objective other than eq. (35)
_OBJECTIVE_WORDS = {"eq27": "eq. 27's norm",
                    "td:step": "the step's ratio to its envelope, [specs] objective",
                    "td:noise": "the noise rms over rms_max, [specs] objective",
                    "td:q_poles": "Q's slowest time constant over time_constant_max_s, "
                                  "[specs] objective"}


def variants(problem) -> list:
    """``(label, method, kwargs)`` of the designs compared on this problem."""
    out = [("hinf", "hinf", {}), ("socp", "socp", {}),
           (f"socp-order-{SHIP_ORDER}", "socp", {"max_order": SHIP_ORDER, "search": "quick"}),
           ("nehari", "nehari", {})]
    if problem.loop_dt_s is not None:  # the socp default designs in z; its continuous twin
        out.insert(3, ("socp-continuous", "socp", {"continuous": True}))
    closed = problem.L is not None and {"W_P", "W_M"} <= set(problem.weights)
    if closed:
        # eqs. (27)/(31) directly: minimise eq. (27) with eq. (31) held, and eq. (35) with
        # eq. (31) held in place of the W_MD detour of eq. (33)
        out.append(("socp-closed-loop", "socp", {"formulation": "closed_loop",
                                                 "hard": ["eq31"]}))
        out.append(("socp-eq35+eq31", "socp", {"hard": ["eq31"]}))
    out.append(("socp-q0", "socp", {"q0": True}))
    if problem.loop_dt_s is not None and problem.specs is not None and \
            problem.specs.objective == "q_poles":
        # Q's poles searched on the full-order basis: the low-order route does not take it
        out = [v for v in out if "max_order" not in v[2]]
    if problem.specs is not None and problem.loop_dt_s is not None:
        # the default design without the [specs] imposed, judged on them all the same: the
        # trade-off with eq. (35)
        out.insert(2, ("socp-no-specs", "socp", {"_without_specs": True}))
    return out


def chosen_variants(problem, routes=None) -> list:
    """The :func:`variants` named in ``routes`` (labels), in the variants' order; all for None.

    Raises
    ------
    ProblemError
        On an empty selection or a label that is not one of this problem's rows.
    """
    every = variants(problem)
    if routes is None:
        return every
    names = [str(r).strip() for r in routes]
    labels = [v[0] for v in every]
    unknown = [n for n in names if n not in labels]
    if unknown or not names:
        raise ProblemError(f"routes {', '.join(unknown) or '(none)'}: not a row of this "
                           f"problem's comparison; choose from {', '.join(labels)}")
    return [v for v in every if v[0] in names]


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
        Simulated runs per design, plus the loop without DOB under its controller's name.
    baseline : dict
        The loop without DOB: simulated and predicted rejection, Monte Carlo.
    bound : dict or None
        The certified lower bound of eq. (35) (:func:`qdesign.lower_bound`).
    timings : dict
    notes : list of str
    """

    problem: str
    rows: list
    designs: dict
    sim_runs: dict = field(default_factory=dict)
    baseline: dict = field(default_factory=dict)
    bound: dict | None = None
    timings: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    freqs_hz: tuple = ()
    controller_name: str = "C"
    settings: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The public JSON contract."""
        return clean({"problem": self.problem, "rows": self.rows, "baseline": self.baseline,
                      "bound": self.bound, "freqs_hz": list(self.freqs_hz),
                      "notes": self.notes, "timings_s": self.timings,
                      "controller": self.controller_name, "settings": self.settings,
                      "recommendation": recommend(self.rows)})

    @property
    def failed(self) -> list:
        """Labels of the designs that did not return a certified, admissible Q."""
        return [r["method"] for r in self.rows if r["status"] not in SOLUTION_PRESENT]

    def table(self) -> str:
        """A readable table of the rows (``*`` marks a grid value, not certified).

        Two header lines: what each column is, then its equation or unit and which way is
        good (``<=1``: at most 1 holds the condition; ``low``/``high``: lower/higher is
        better). The legend under the table spells the abbreviations out.
        """
        closed = any(r["closed_loop"] for r in self.rows)
        data = any(r.get("margins", {}).get("data") for r in self.rows)
        steps = any(r.get("step") for r in self.rows) or bool(self.baseline.get("step"))
        cols = _table_spec(self.rows, self.freqs_hz, closed, data, steps)
        width = max([18] + [len(r["method"]) for r in self.rows]
                    + [len(self.controller_name + ", no DOB")])
        swidth = max([6] + [len(r["status"]) for r in self.rows])
        vwidth = max([4] + [len(r.get("spec") or "") for r in self.rows])

        def fmt(v, star, w, p):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                return f"{'-':>{w}s}"
            return f"{v:{w - 1 if star else w}.{p}g}" + ("*" if star else "")

        def line(name, status, cells, spec=""):
            return f"{name:{width}s} {status:{swidth}s} {spec:{vwidth}s} " + " ".join(cells)

        lines = [line("", "", [f"{c.what:>{c.width}s}" for c in cols]),
                 line("method", "status", [f"{c.how:>{c.width}s}" for c in cols], "spec")]
        for r in self.rows:
            cells = [fmt(*c.get(r), c.width, c.digits) for c in cols]
            extra = ""
            loop = r.get("sampled_loop") or {}
            if r["status"] == "loop_unstable" and loop.get("spectral_radius") is not None:
                extra = f"  (sampled-loop spectral radius {loop['spectral_radius']:.4g})"
            lines.append(line(r["method"], r["status"], cells, r.get("spec") or "") + extra)
        if closed:
            b = dict(self.baseline, method="", status="", closed_loop=True, constraints={},
                     constraint_methods={}, certified=True, verified_gamma=None, gap=None,
                     rs_margin=None, order=None, solve_time_s=None)
            cells = [fmt(*c.get(b), c.width, c.digits) for c in cols]
            lines.append(line(self.controller_name + ", no DOB", "", cells))
        lines += self._plants_lines()
        lines.append(self._legend(closed, steps))
        return "\n".join(lines)

    def _plants_lines(self) -> list:
        """The loops simulated beyond P_n (:func:`.report.plant_rows`), one a line."""
        pr = plant_rows(self.rows, self.baseline, self.freqs_hz)
        if not pr:
            return []
        dw = max(len(p["design"]) for p in pr)
        pw = max(len(p["plant"]) for p in pr)
        steps = any(p["step"] for p in pr)
        head = "".join(f" {f'rej {x:g} Hz':>11s}" for x in self.freqs_hz)
        out = ["", "simulated beyond P_n ([[plants]], models of the sweeps): rej = |y/d| with "
               "the DOB over the loop without it on the same plant (dB, lower is better)"
               + ("; step peak (output units) and recovery (s)" if steps else ""),
               f"{'design':{dw}s} {'plant':{pw}s}{head}"
               + (f" {'step peak':>10s} {'recovery':>9s}" if steps else "")]
        for lp in self.settings.get("simulated_plants", []):
            if lp["source"] == "measurement":
                out.insert(2, describe_fit(lp))
        for p in pr:
            if p["diverged"]:
                out.append(f"{p['design']:{dw}s} {p['plant']:{pw}s} diverged: {p['diverged']}")
                continue
            cells = "".join(f" {'ref':>11s}" if p["reference"] else
                            f" {v:11.3f}" if v is not None else f" {'-':>11s}"
                            for v in (p["rejection_db"].get(f"{x:g}")
                                      for x in self.freqs_hz))
            if steps:
                st = p["step"] or {}
                rec = st.get("step_recovery_time_s")
                peak = st.get("step_peak")
                cells += (f" {peak:10.4g}" if peak is not None else f" {'-':>10s}")
                cells += f" {rec:9.4g}" if rec is not None else f" {'never' if st else '-':>9s}"
            out.append(f"{p['design']:{dw}s} {p['plant']:{pw}s}{cells}")
        return out + [""]

    def _legend(self, closed, steps=False) -> str:
        bound = self.bound or {}
        if bound.get("applies") is False:
            lb = f"gap: none applies ({bound.get('why_not')})"
        elif bound.get("certified"):
            zb = [r.get("gamma_lower_bound") for r in self.rows
                  if r.get("dt_s") and r.get("gap") is not None]
            lb = (f"gap = gamma / {bound.get('lo', float('nan')):.9g} - 1 (certified lower "
                  "bound of eq. 35 over continuous Q) for a continuous design"
                  + (f", gamma / {zb[0]:.9g} - 1 (lower bound over Q_d in z at its dt, "
                     "qdesign.routes.bound_z) for a design in z" if zb else
                     "; none applies to a design in z here"))
        else:
            lb = "gap: no certified bound"
        # each row's objective, from the rows: eq. (35) unless a formulation or a [specs]
        # objective says otherwise
        others = {}
        for r in self.rows:
            obj = "+".join(r.get("objective") or ["eq35"])
            if obj != "eq35":
                others.setdefault(obj, []).append(r["method"])
        own = "; ".join(f"{_OBJECTIVE_WORDS.get(k, k)} for {', '.join(v)}"
                        for k, v in others.items())
        text = [f"gamma = certified value of the design's objective (eq. 35's norm"
                f"{'; ' + own if own else ''}); * = grid value, not certified; {lb}",
                "spec = whether the problem's weights are met, from the certified numbers: "
                "met (every requirement <= 1), no_margin (met, a condition within "
                f"{100 * NO_MARGIN_RTOL:g}% of 1), not_met (a requirement > 1 or the sampled "
                "loop unstable: compare.json's spec_reason says which, by how much), "
                "not_certified, no_q",
                "cost columns: the certified H-infinity norm of " + "; ".join(
                    f"{COST_COLUMNS[k]} = {COST_LABELS[k]}" for k in table_columns())
                + "; rs:<name> = robust stability against plant or measurement <name>; "
                "'<=1' marks a condition met at or below 1"]
        if closed:
            sim = any(r.get("simulated_rejection_db") for r in self.rows)
            text.append("rej = |S with the DOB| / |S of the loop without it| at each "
                        "disturbance frequency, dB, lower is better ("
                        + ("simulated runs" if sim else "the sampled loop's linear response")
                        + "; compare.json: rejection_db (linear), simulated_rejection_db, and "
                        "suppression_db, the plant-unit |y/d|); "
                        "rs marg = 1/||W_M T_clo|| (eq. 31), "
                        ">= 1 is robustly stable; MC stable = fraction of perturbed plants "
                        "the sampled loop keeps stable"
                        + ("; step peak and recovery (to 2% of the peak) of the output "
                           "after the step load, in the output's units and s" if steps else ""))
            data = any(r.get("margins", {}).get("data") for r in self.rows)
            text.append("GM up, GM dn = the gain increase (dB > 0) and the gain reduction "
                        "(dB < 0) that destabilise the sampled nominal loop broken at the plant "
                        "input (DOB included), '-' where no phase crossover lies that way; "
                        "PM, disk = its phase (deg) and disk margin (skew 0; the disk's gain "
                        "interval in compare.json); farther from 0 is better; no margins for a "
                        "design without an admissible Q"
                        + ("; disk data = the smallest disk margin on the measured responses, "
                           "at their points" if data else "")
                        + "; each loop's margins in compare.json")
        else:
            text.append("no [controller]: the closed-loop columns (eq. 27, eq. 31, rs marg, "
                        "simulated suppression) need one; |1-Q| = the DOB's own rejection in "
                        "dB (eq. 24 without the controller), lower is better; MC stable = "
                        "fraction of perturbed plants for which 1 + Delta Q (eq. 17) is stable")
        return "\n".join(text)


@dataclass(frozen=True)
class _Col:
    """A column of :meth:`Comparison.table`: two header lines, width, digits, getter.

    ``get(row) -> (value, star)``; star marks a grid value, not certified.
    """

    what: str
    how: str
    width: int
    digits: int
    get: object


def _nominal_margin(key):
    """A nominal-loop margin of a row.

    None for a design without an admissible Q: its numbers are in compare.json, but they are
    not the margins of a DOB one would run.
    """

    def get(r):
        if r.get("status") and r["status"] not in SOLUTION_PRESENT:
            return None, False
        return ((r.get("margins") or {}).get("nominal") or {}).get(key), False

    return get


def _data_disk(r):
    vals = [v.get("disk_margin") for v in ((r.get("margins") or {}).get("data") or {}).values()
            if v.get("disk_margin") is not None]
    return (min(vals) if vals else None), False


def _cost_col(key, what, how, width=9):
    def get(r):
        star = (r.get("constraint_methods") or {}).get(key) == "grid"
        return r["constraints"].get(key), star

    return _Col(what, how, width, 4, get)


def _table_spec(rows, freqs_hz, closed, data, steps) -> list:
    """The columns of the table, in order, for what the rows hold."""
    rs = sorted({k for r in rows for k in r["constraints"] if k.startswith("rs:")})
    td = [k for k in SPEC_KEYS if any(k in r["constraints"] for r in rows)]
    cols = [_Col("gamma", "low", 8, 4, lambda r: (r["verified_gamma"], not r["certified"])),
            _Col("gap", "to bound", 8, 3, lambda r: (r.get("gap"), False))]
    cols += [_cost_col(k, COST_COLUMNS[k], f"{k} <=1") for k in table_columns()]
    cols += [_cost_col(k, k[:10], "<=1", 10) for k in rs + td]
    if closed:
        cols += [_Col("rs marg", "eq31 >=1", 8, 4, lambda r: (r.get("rs_margin"), False)),
                 _Col("GM up", "dB", 6, 3, _nominal_margin("gain_margin_upper_db")),
                 _Col("GM dn", "dB", 6, 3, _nominal_margin("gain_margin_lower_db")),
                 _Col("PM", "deg", 6, 3, _nominal_margin("phase_margin_deg")),
                 _Col("disk", "margin", 6, 3, _nominal_margin("disk_margin"))]
        if data:
            cols.append(_Col("disk", "on data", 7, 3, _data_disk))
    cols.append(_Col("MC", "stable", 6, 3, lambda r: (
        (r.get("monte_carlo") or {}).get("fraction_stable"), False)))
    # what the DOB buys over the loop without it (simulated where the runs were made, else
    # the sampled loop's linear response); without a controller, the DOB's own |1 - Q|
    sim = closed and any(r.get("simulated_rejection_db") for r in rows)
    key = ("simulated_rejection_db" if sim else "rejection_db") if closed else \
        "dob_rejection_db"
    what = "rej" if closed else "|1-Q|"
    for x in (f"{v:g}" for v in freqs_hz):
        cols.append(_Col(f"{what} {x}Hz", ("dB vs C" if closed else "dB low"), 10, 4,
                         lambda r, x=x: ((r.get(key) or {}).get(x), False)))
    if steps:
        cols += [_Col("step", "peak", 9, 3, lambda r: ((r.get("step") or {}).get(
                     "step_peak"), False)),
                 _Col("recovery", "s", 8, 3, lambda r: ((r.get("step") or {}).get(
                     "step_recovery_time_s"), False))]
    cols += [_Col("order", "", 5, 4, lambda r: (r.get("order"), False)),
             _Col("time", "s", 7, 3, lambda r: (r.get("solve_time_s"), False))]
    return cols


def noise_measures(problem, controller, Q, sensor=None) -> dict:
    """Measurement noise to output, and Q's high-frequency gain.

    ``noise_rms_gain``: RMS of the output over RMS of white measurement noise (the discrete
    transfer ``P_d z^-d K / (1 + (S P)_d z^-d K)`` averaged over 0..Nyquist); ``noise_peak_db``
    its peak; ``q_gain_db_at_hz``: ``|Q|`` at a tenth, a half and the whole Nyquist frequency.
    """
    T = problem.dt_s
    d = problem.loop.delay_samples
    w = np.linspace(1e-3, np.pi / T, 4000)
    z = np.exp(1j * w * T)
    S = sensor if sensor is not None else ct.ss([], [], [], [[1.0]])
    Pd = ct.c2d(ct.series(ct.ss(problem.plant), ct.ss(S)), T, "zoh")
    pd = ss_response(Pd, z)[0, 0] * z ** (-d)
    K = controller.K_eff(w, T)
    Pw = ct.c2d(ct.ss(problem.plant), T, "zoh")
    pw = ss_response(Pw, z)[0, 0] * z ** (-d)
    Tn = pw * K / (1 + pd * K)
    nyq_hz = 0.5 / T
    q = {f"{f:g}": float(20 * np.log10(abs(freqresp(Q, np.array([2 * np.pi * f]))[0])))
         for f in (0.1 * nyq_hz, 0.5 * nyq_hz, 0.999 * nyq_hz)}
    return {"noise_rms_gain": float(np.sqrt(np.mean(np.abs(Tn) ** 2))),
            "noise_peak_db": float(20 * np.log10(np.max(np.abs(Tn)))), "q_gain_db_at_hz": q}


def measured_loops(problem, Q) -> dict:
    """Nyquist on the data: the loop with each measured plant, judged on its points.

    ``Q`` None judges the loop without the DOB.

    With the controller the loop is ``1 + Delta_i T_clo`` (eq. (25): the closed loop of the
    measured plant over the nominal one), else the DOB's ``1 + Delta_i Q`` (eq. 17). Its
    winding number around the origin over the measured band is counted from the unwrapped
    phase; it is 0 (the measured loop keeps the nominal loop's stability) when the data
    resolve the curve, i.e. no step between neighbouring points turns it by more than 90 deg.
    """
    out = {}
    for m in problem.measurements:
        w = m.omega_rad_s
        delta = m.response / freqresp(problem.plant, w) - 1.0
        q = np.zeros(w.size, complex) if Q is None else freqresp(Q, w)  # None: no DOB
        if problem.L is not None:
            lw = freqresp(problem.L, w)
            tcl, which = (lw + q) / (1 + lw), "1 + Delta T_clo"
        else:
            tcl, which = q, "1 + Delta Q"
        f = 1.0 + delta * tcl
        ph = np.unwrap(np.angle(f))
        steps = np.degrees(np.abs(np.diff(ph)))
        resolved = bool(steps.max(initial=0.0) <= 90.0)
        winding = int(np.round((ph[-1] - ph[0]) / (2 * np.pi)))
        small_gain = float(np.max(np.abs(delta * tcl)))
        out[m.name] = {"loop": which, "min_distance": float(np.min(np.abs(f))),
                       "max_delta_t": small_gain, "winding": winding,
                       "max_phase_step_deg": float(steps.max(initial=0.0)),
                       "resolution": m.resolution(),
                       "stable_on_data": bool(small_gain < 1.0 or (resolved and winding == 0)),
                       "judged_by": "small gain (|Delta T| < 1 at every point)"
                       if small_gain < 1.0 else "winding number on the measured band"}
    return out


def _design_one(problem, method, kw):
    """One variant's design; a failure of the route becomes a SOLVER_ERROR design."""
    try:
        if kw.get("_without_specs"):
            kw = {k: v for k, v in kw.items() if k != "_without_specs"}
            d = design(dataclasses.replace(problem, specs=None), method, **kw)
            return checked(problem, d)  # judged on the problem's [specs]
        return design(problem, method, **kw)
    except QDesignError as exc:
        return Design(problem.name, method, SOLVER_ERROR, None, None, None, None,
                      info={"error": " ".join(str(exc).split())}, problem_data=problem.data)


def _variant(problem, todo, i, bound, ctx):
    """Design variant ``i`` and measure it: ``(design as dict, row, runs, seconds)``.

    It runs in a worker process (:func:`qdesign.core.parallel.fork_map`), so the design travels
    back as its JSON dict (:meth:`qdesign.Design.to_dict`, Q at full precision).
    """
    label, method, kw = todo[i]
    t0 = time.perf_counter()
    d = judge_saved(problem, kw["design"], label) if method == "saved" else \
        _design_one(problem, method, kw)
    row = _row(problem, label, d, bound)
    # how to design this row again: its route and options (compare.json; report.md's command)
    row["route"] = method
    row["options"] = {k: v for k, v in kw.items() if not k.startswith("_") and k != "design"}
    runs = None
    if d.Q is not None and d.status in SOLUTION_PRESENT:
        runs = _measure(problem, d, row, ctx)
    elif d.Q is not None and problem.controller is not None and \
            (d.info.get("sampled_loop") or {}).get("stable", True):
        # a Q that fails a condition of the problem (a measurement, W_T, a plant): its margins
        # say how far off it is, on the model and on the data; nothing else is measured
        try:
            row["margins"] = loop_margins(problem, ctx["make"]("C+dobc", d))
        except ProblemError as exc:
            row["notes"] = [f"no margins: {exc}"]
    return d.to_dict(), row, runs, time.perf_counter() - t0


def _q_record(d) -> dict | None:
    """The row's Q: a summary to read, and the factors and state space to rebuild it."""
    if d.Q is None:
        return None
    full = d.to_dict()
    poles = np.array([complex(*p) for p in full["q"]["poles"]])
    if d.dt:  # the continuous equivalent log(z)/dt of the poles that are not pure delays
        poles = np.log(poles[np.abs(poles) > 1e-12].astype(complex)) / d.dt
    fast = float(np.max(np.abs(poles))) if poles.size else None
    return {"order": d.order, "dt_s": d.dt, "dc_gain": float(np.real(freqresp(
        d.Q, np.array([0.0]))[0])), "fastest_pole_rad_s": fast, "zpk": full["q"],
        "q_ss": full["q_ss"], "q_structure": d.info.get("q_structure")}


def _step_record(runs) -> dict | None:
    """A step run's peak and recovery (from its onset, output units), or None."""
    step = [r for r in runs if getattr(getattr(r, "disturbance", None), "kind", "") == "step"]
    if not step:
        return None
    return {k: step[0].info.get(k) for k in STEP_KEYS}


def _row(problem, label, d, bound):
    keys = table_columns()
    certs = d.info.get("certificates", {})
    constraints = {k: d.constraints.get(k) for k in keys}
    constraints.update({k: v for k, v in d.constraints.items()
                        if k.startswith(("rs:", *SPEC_PREFIXES))})
    spec = spec_verdict(d, problem)
    return {"method": label, "status": d.status, "spec": spec["verdict"],
            "spec_reason": spec["reason"], "certified": d.certified,
            "verified_gamma": d.verified_gamma, "gamma": d.gamma,
            "gamma_lower_bound": d.gamma_lower_bound, "gap": d.gap,
            "bound_note": d.info.get("bound") if isinstance(d.info.get("bound"), str) else None,
            "constraints": constraints,
            # what gamma is the norm of (eq35 but for the closed-loop formulation's eq27)
            "objective": list(d.info.get("objective") or ["eq35"]),
            "constraint_methods": {k: certs.get(k, {}).get("method") for k in constraints},
            "rs_margin": None, "monte_carlo": {"fraction_stable": None},
            "suppression_db": {}, "linear_suppression_db": {}, "dob_rejection_db": {},
            "noise": {}, "measured_loops": {}, "closed_loop": problem.controller is not None,
            "order": d.order, "relative_degree": d.relative_degree,
            "dt_s": d.dt, "sampled_loop": d.info.get("sampled_loop"),
            "q": _q_record(d),
            "implemented": d.info.get("implemented"),
            "solve_time_s": d.solve_time_s,
            "status_reason": d.info.get("status_reason") or d.info.get("error")}


def _measure(problem, d, row, ctx):
    """Fill a design's row with what the problem allows to measure; the simulated runs."""
    freqs = ctx["freqs"]
    w = 2 * np.pi * np.asarray(freqs, float)
    row["dob_rejection_db"] = {f"{f:g}": float(20 * np.log10(abs(v)))
                               for f, v in zip(freqs, 1 - freqresp(d.Q, w))}
    row["measured_loops"] = measured_loops(problem, d.Q)
    if problem.controller is None:
        row["monte_carlo"] = dob_loop_monte_carlo(problem, d.Q, samples=ctx["mc_samples"],
                                                  seed=ctx["seed"])
        return None
    eq31 = d.constraints.get("eq31")
    row["rs_margin"] = 1.0 / eq31 if eq31 else None
    try:
        c = ctx["make"]("C+dobc", d)
    except ProblemError as exc:  # e.g. sampling zeros outside the unit circle at this dt
        row["notes"] = [f"the DOB cannot run at dt = {problem.dt_s:g} s: {exc}"]
        return None
    row["dob_filters"] = c.info.get("method")
    row["linear_suppression_db"] = ctx["predict"](c)
    row["monte_carlo"] = ctx["mc"](c)
    row["noise"] = noise_measures(problem, c, d.Q, ctx["sensor"])
    row["margins"] = loop_margins(problem, c)
    if not ctx["simulate"]:
        return None
    try:
        runs = ctx["run"](c)
    except SimulationDiverged as exc:  # a row that says so; the other designs go on
        row["simulation"] = {"diverged": True, "t_s": exc.t_s, "message": " ".join(
            str(exc).split())}
        row["notes"] = [*row.get("notes", []), row["simulation"]["message"]]
        return None
    row["suppression_db"] = ctx["summarize"](runs)
    row["step"] = _step_record(runs)
    row["on_plants"], more = _on_plants(ctx, c)
    return runs + more


def _on_plants(ctx, c) -> tuple[dict, list]:
    """Controller ``c`` simulated on every plant beyond ``P_n``: ``({plant: record}, runs)``.

    The plants are the ``[[plants]]`` and the sweeps' models of :mod:`qdesign.harness.loopplants`.

    A record holds the simulated ``suppression_db`` and ``step`` as the nominal row does, or
    ``diverged`` with the simulator's message; a loop that diverges leaves the others to run.
    """
    out, runs = {}, []
    for lp in ctx.get("plants", ()):
        try:
            rs = ctx["run_on"](c, lp)
        except SimulationDiverged as exc:
            out[lp.name] = {"source": lp.source, "diverged": True, "t_s": exc.t_s,
                            "message": " ".join(str(exc).split())}
            continue
        out[lp.name] = {"source": lp.source, "diverged": False,
                        "suppression_db": ctx["summarize"](rs), "step": _step_record(rs)}
        runs += rs
    return out, runs


def _context(problem, simulate, mc_samples, seed):
    """The loop every design is measured in: the pod model or the problem's own loop."""
    T = problem.dt_s
    freqs = tuple(problem.disturbance_freqs_hz)
    ctx = {"freqs": freqs, "simulate": simulate, "mc_samples": mc_samples,
           "seed": seed, "sensor": None}
    if problem.controller is None:
        return ctx

    ctx["make"] = lambda name, Q=None: make_controller(name, problem, T, Q=Q)
    # every simulated loop returns the same record: a sinusoid's gain per frequency (dB)
    ctx["summarize"] = lambda runs: {f"{r.freq_hz:g}": r.value for r in runs
                                     if r.disturbance.kind == "sine"}
    if problem.pod is not None:
        P = pod.params(problem)
        ctx["sensor"] = pod.sensor(P)
        ctx["predict"] = lambda c: pod.predicted_db(P, c, freqs)
        ctx["run"] = lambda c: pod.run(problem, P, c, freqs)
        plants = plant_batch(problem, samples=mc_samples, seed=seed, response="pod")
        ctx["mc"] = lambda c: monte_carlo(problem, c, samples=mc_samples, seed=seed,
                                          response="pod", plants=plants)
    else:
        ctx["predict"] = lambda c: generic_predictions(problem, c, freqs)
        ctx["run"] = lambda c: generic_runs(problem, c, freqs)
        if simulate:  # beyond P_n: the [[plants]] and a model of each sweep, fitted once
            every, ctx["plants_left_out"] = loop_plants(problem)
            ctx["plants"] = every[1:]
            ctx["run_on"] = lambda c, lp: generic_runs(problem, c, freqs, plant=lp.plant,
                                                       plant_name=lp.name)
        plants = plant_batch(problem, samples=mc_samples, seed=seed)
        ctx["mc"] = lambda c: monte_carlo(problem, c, samples=mc_samples, seed=seed,
                                          plants=plants)
        if problem.loop.sensor is not None:
            ctx["sensor"] = ct.ss(ct.tf(problem.loop.sensor.num, problem.loop.sensor.den))
    return ctx


def _baseline(problem, ctx):
    """The loop without the DOB: ``(row, simulated runs or None)``."""
    c = ctx["make"]("C")
    b = {"controller": problem.controller_name, "linear_suppression_db": ctx["predict"](c),
         "monte_carlo": ctx["mc"](c), "suppression_db": {}, "margins": loop_margins(problem, c),
         "measured_loops": measured_loops(problem, None)}
    runs = None
    if ctx["simulate"]:
        runs = ctx["run"](c)
        b["suppression_db"] = ctx["summarize"](runs)
        b["step"] = _step_record(runs)
        b["on_plants"], more = _on_plants(ctx, c)
        runs = runs + more
    return b, runs


def compare(problem, *, simulate: bool = True, mc_samples: int | None = None,
            seed: int | None = None, progress=None, jobs: int | None = None,
            saved=None, routes=None) -> Comparison:
    """Design by every route, certify, and measure side by side.

    Parameters
    ----------
    problem : Problem
    simulate : bool
        Run the time-domain simulation (the problem's loop, or its ``[pod]`` model).
    mc_samples, seed : int, optional
        Override ``[monte_carlo]``.
    progress : callable, optional
        Called with one line of text per step (the CLI prints them).
    jobs : int, optional
        Worker processes (default ``QDESIGN_JOBS``, else the cores, at most 4); 1 runs
        everything in this process.
    saved : dict, optional
        ``{label: Design}``: saved designs judged beside the routes, their Q exactly as saved
        (:func:`qdesign.loop.saved.judge_saved`).
    routes : sequence of str, optional
        The rows of :func:`variants` to design, by label, in their own order (default: every
        one; the loop without DOB and the saved designs are always judged).

    Returns
    -------
    Comparison

    Raises
    ------
    ProblemError
        On a bad argument.
    """
    problem = as_problem(problem)

    if mc_samples is not None:
        mc_samples = check_count(mc_samples, "mc_samples", upper=100_000)
    if seed is not None:
        seed = check_count(seed, "seed", lower=0, upper=2**63 - 1)
    for label in saved or {}:
        check_label(label)
    chosen = chosen_variants(problem, routes)
    say = progress or (lambda msg: None)
    t_all = time.perf_counter()
    with blas_threads():
        ctx = _context(problem, simulate, mc_samples, seed)
        timings = {}
        try:
            bound = lower_bound(problem).to_dict()
        except QDesignError as exc:
            bound = {"certified": False, "reason": " ".join(str(exc).split())}
        # the same word as design and bound: a problem's conditions leave no design judged by it
        cond = bound_applies(problem, ["eq35"], [])
        bound.update(applies=not cond, why_not=cond)
        todo = chosen + [(label, "saved", {"design": d})
                                    for label, d in (saved or {}).items()]
        # the loop without DOB (None) and every variant, each in a worker where there are cores
        pieces = ([None] if problem.controller is not None else []) + list(range(len(todo)))

        def run_piece(j):
            i = pieces[j]
            return _baseline(problem, ctx) if i is None else \
                _variant(problem, todo, i, bound, ctx)

        done, baseline, base_runs = {}, {}, None
        for j, out in fork_map(run_piece, len(pieces), jobs):
            i = pieces[j]
            if i is None:
                baseline, base_runs = out
                say(f"baseline {problem.controller_name} loop done "
                    f"({time.perf_counter() - t_all:.1f} s)")
                continue
            d, row, runs, seconds = out
            label = todo[i][0]
            done[i] = (Design.from_dict(d, source=label, allow_empty=True), row, runs)
            timings[label] = seconds
            v = d["verified_gamma"]
            say(f"[{len(done)}/{len(todo)}] {label}: {d['status']}, verified gamma "
                f"{v if v is None else round(v, 6)} (designed in {d['solve_time_s']:.2f} s, "
                f"measured in {seconds:.1f} s)")
        designs = {todo[i][0]: done[i][0] for i in range(len(todo))}
        rows = [done[i][1] for i in range(len(todo))]
        sim_runs = {} if base_runs is None else {problem.controller_name: base_runs}
        sim_runs.update({todo[i][0]: done[i][2] for i in range(len(todo))
                         if done[i][2] is not None})
        say(f"measurements done ({time.perf_counter() - t_all:.1f} s)")
    for r in rows:
        r.update(relative_rejection(r, baseline))
    timings["total"] = time.perf_counter() - t_all
    notes = []
    notes += ctx.get("plants_left_out", [])
    if problem.dt_is_default:
        notes.append(f"dt = {problem.dt_s:g} s derived from the plant's corners ([loop] dt_s "
                     "not given)")
    loop = problem.loop
    settings = {"dt_s": problem.dt_s, "dt_is_default": problem.dt_is_default,
                "computation_delay_samples": loop.computation_delay_samples,
                "extra_delay_samples": loop.extra_delay_samples,
                "dob_delay_samples": loop.dob_delay, "dob_filters": loop.dob_filters,
                "sensor_noise_rms": loop.sensor_noise_rms,
                "monte_carlo": {**problem.monte_carlo.to_dict(),
                                **({"samples": mc_samples} if mc_samples else {}),
                                **({"seed": seed} if seed is not None else {})},
                "disturbance": {"freq_hz": list(ctx["freqs"]),
                                "amplitude": problem.disturbance.amplitude,
                                "at": problem.disturbance.at},
                "routes": [v[0] for v in chosen], "simulated": simulate,
                "model": "pod" if problem.pod is not None else "sampled-data loop",
                "source": problem.source,
                "simulated_plants": [lp.to_dict() for lp in ctx.get("plants", ())]}
    return Comparison(problem.name, rows, designs, sim_runs, baseline, bound, timings,
                      notes, ctx["freqs"], problem.controller_name, settings)


def relative_rejection(row: dict, baseline: dict) -> dict:
    """What the DOB buys: ``|S_dob / S_C|`` at each disturbance frequency, in dB.

    ``rejection_db``: the sampled loop's linear response with the DOB over the loop without
    it (``linear_suppression_db`` minus the baseline's); ``simulated_rejection_db``: the same
    ratio of the simulated runs. Negative is better: the DOB rejects what the loop alone
    lets through. ``suppression_db`` stays the plant-unit ``|y / d|`` it always was.
    """
    def ratio(key):
        base = baseline.get(key) or {}
        return {x: v - base[x] for x, v in (row.get(key) or {}).items()
                if v is not None and base.get(x) is not None}

    return {"rejection_db": ratio("linear_suppression_db"),
            "simulated_rejection_db": ratio("suppression_db")}


CSV_BASE_COLUMNS = ["method", "status", "spec", "certified", "verified_gamma",
                    "gamma_lower_bound", "gap"]


def csv_columns(result) -> list:
    """CSV columns: the base ones, the registry's cost columns, ``rs:*``, measures."""
    rs = sorted({k for r in result.rows for k in r["constraints"] if k.startswith("rs:")})
    td = [k for k in SPEC_KEYS if any(k in r["constraints"] for r in result.rows)]
    f = [f"{x:g}" for x in result.freqs_hz]
    return (CSV_BASE_COLUMNS + table_columns() + rs + td
            + [f"{k}_method" for k in table_columns() + td]
            + ["rs_margin", "gain_margin_db", "gain_margin_upper_db", "gain_margin_lower_db",
               "phase_margin_deg", "delay_margin_s",
               "disk_margin", "disk_margin_data", "sampled_loop_spectral_radius",
               "mc_fraction_stable"] + [f"mc_worst_{x}" for x in f]
            + [f"suppression_{x}" for x in f] + [f"linear_{x}" for x in f]
            + [f"dob_rejection_{x}" for x in f] + [f"rejection_{x}" for x in f]
            + [f"simulated_rejection_{x}" for x in f] + ["step_peak", "step_recovery_time_s",
                                                   "noise_rms_gain", "order", "solve_time_s"])


def _margin_fields(margins) -> dict:
    nom = (margins or {}).get("nominal") or {}
    data = [v.get("disk_margin") for v in (margins or {}).get("data", {}).values()
            if v.get("disk_margin") is not None]
    return {"gain_margin_db": nom.get("gain_margin_db"),
            "gain_margin_upper_db": nom.get("gain_margin_upper_db"),
            "gain_margin_lower_db": nom.get("gain_margin_lower_db"),
            "phase_margin_deg": nom.get("phase_margin_deg"),
            "delay_margin_s": nom.get("delay_margin_s"), "disk_margin": nom.get("disk_margin"),
            "disk_margin_data": min(data) if data else None}


def csv_rows(result):
    """The CSV records of :func:`csv_columns`."""
    f = [f"{x:g}" for x in result.freqs_hz]
    for r in result.rows:
        mc = r["monte_carlo"]
        worst = mc.get("worst_rejection_db", {}) or {}
        yield {"method": r["method"], "status": r["status"], "spec": r.get("spec"),
               "certified": r["certified"],
               "verified_gamma": r["verified_gamma"],
               "gamma_lower_bound": r["gamma_lower_bound"], "gap": r["gap"],
               **r["constraints"],
               **{f"{k}_method": r["constraint_methods"].get(k) for k in table_columns()},
               **{f"{k}_method": r["constraint_methods"].get(k) for k in r["constraints"]
                  if k.startswith(SPEC_PREFIXES)},
               "rs_margin": r["rs_margin"], **_margin_fields(r.get("margins")),
               "sampled_loop_spectral_radius": (r.get("sampled_loop") or {}).get(
                   "spectral_radius"),
               "mc_fraction_stable": mc.get("fraction_stable"),
               **{f"mc_worst_{x}": worst.get(x) for x in f},
               **{f"suppression_{x}": r["suppression_db"].get(x) for x in f},
               **{f"linear_{x}": r["linear_suppression_db"].get(x) for x in f},
               **{f"dob_rejection_{x}": r["dob_rejection_db"].get(x) for x in f},
               **{f"rejection_{x}": (r.get("rejection_db") or {}).get(x) for x in f},
               **{f"simulated_rejection_{x}": (r.get("simulated_rejection_db") or {}).get(x)
                  for x in f},
               "step_peak": (r.get("step") or {}).get("step_peak"),
               "step_recovery_time_s": (r.get("step") or {}).get("step_recovery_time_s"),
               "noise_rms_gain": r["noise"].get("noise_rms_gain"), "order": r["order"],
               "solve_time_s": r["solve_time_s"]}


_LABEL = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,39}")


def check_label(label, what: str = "saved design name") -> str:
    """A row's name as tables, CSV, report.md and figure legends can show it, or refused.

    Letters, digits and ``_ . + -``, at most 40, starting with a letter or digit: a ``|``
    would end a Markdown cell, a newline a table row, and either would break the report.
    """
    if not isinstance(label, str) or not _LABEL.fullmatch(label):
        raise ProblemError(f"{what} must be 1-40 letters, digits or _ . + - (starting with a "
                           f"letter or digit), got {str(label)[:60]!r}")
    return label


def run_compare_command(problem, args) -> int:
    """``qdesign compare``: the table on stdout, JSON, CSV and figures in ``--out``."""
    def say(msg):
        print(msg, file=sys.stderr, flush=True)

    saved = {}
    for spec in args.design or []:
        label, _, path = spec.partition("=")
        if not label or not path:
            raise ProblemError(f"--design {spec!r}: give NAME=DESIGN.json")
        check_label(label, "--design NAME")
        if label in saved or label in {v[0] for v in variants(problem)}:
            raise ProblemError(f"--design {label}: the name is taken")
        saved[label] = Design.from_json(path)
    routes = None if args.routes is None else args.routes.split(",")
    result = compare(problem, simulate=not args.no_sim, mc_samples=args.mc_samples,
                     seed=args.seed, progress=say, jobs=args.jobs, saved=saved, routes=routes)
    print(result.table())
    for note in result.notes:
        print(f"note: {note}")
    ship = describe_recommendation(recommend(result.rows))
    if ship:
        print(ship)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=csv_columns(result), lineterminator="\n")
    w.writeheader()
    for row in csv_rows(result):
        w.writerow({k: ("" if v is None else v) for k, v in clean(row).items()})

    def write_all(tmp):
        figures = [] if args.no_figures else \
            compare_figures(problem, result, tmp)
        payload = result.to_dict()
        report = compare_report(payload, [f.name for f in figures])
        return [write_text(tmp / "compare.csv", buf.getvalue()), *figures,
                write_text(tmp / "report.md", report), write_json(tmp / "compare.json", payload)]

    for path in publish(args.out, write_all, last="compare.json"):
        print(f"wrote {path}")
    if result.failed:
        print(f"qdesign: {len(result.failed)} design(s) without an admissible Q: "
              + ", ".join(f"{r['method']} ({r['status']})" for r in result.rows
                          if r["method"] in result.failed), file=sys.stderr)
        if getattr(args, "strict", False):
            return 1
    return 0
