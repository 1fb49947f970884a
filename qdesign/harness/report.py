"""The page an engineer hands on: ``report.md`` of a comparison, made from ``compare.json`` alone.

``qdesign compare P --out DIR`` writes ``DIR/report.md`` beside ``compare.json``;
:func:`compare_report` makes the same text from the JSON again (``qdesign report
DIR/compare.json``), so every number on the page is one of the JSON's, formatted, and every
verdict (a status, "none applies", stable or not) is read from it, never typed.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..certified.spec import NO_MARGIN_RTOL
from ..certified.status import SOLUTION_PRESENT
from ..core.errors import ProblemError
from ..core.io import read_text
from ..problem.settings import SPEC_KEYS
from .loopplants import describe_fit
from .shippable import recommend

__all__ = ["compare_report", "plant_rows", "design_command", "STATUS_MEANING", "FIGURES"]

# what each status means for the engineer reading the page
STATUS_MEANING = {
    "optimal": "certified; every condition of the problem holds and the route converged",
    "optimal_inaccurate": "certified and admissible; the route itself did not fully converge "
                          "(see its reason)",
    "uncertified": "a reported cost is a grid value, not a certificate",
    "constraint_violated": "a condition of the problem (W_T, [[plants]], measurements, [specs]) is "
                           "above 1",
    "loop_unstable": "a certified Q whose DOB destabilises the problem's sampled loop",
    "infeasible": "no admissible Q meets the specification",
    "unstable": "the Q returned is unstable",
    "solver_error": "the route failed",
    "timeout": "the route ran out of time",
}
# the figures compare writes, and what each shows
FIGURES = {
    "s_clo.png": "closed-loop sensitivity |S_clo| of each design (lines) and the simulated "
                 "suppression (markers)",
    "margins.png": "disk margin of the sampled loop against frequency (and the measured loops "
                   "near -1)",
    "q_bounds.png": "|Q| and |1 - Q| of each design against the bounds of eqs. (29) and (34)",
    "open_loop.png": "the open loop with each DOB",
    "time_responses.png": "simulated time responses on the nominal plant",
    "plants_responses.png": "simulated time responses of the loop without the DOB and the "
                            "default design on every plant beyond P_n ([[plants]], models of "
                            "the measured sweeps)",
    "measured.png": "the measured responses beside P_n, and |Delta| of each against |W_MD|",
}


def _md(text) -> str:
    """Text as one Markdown table cell or list item: ``|`` escaped, line breaks as spaces.

    compare.json may come from anywhere (an edited file, a saved design's name): what it
    holds is written into the report as text, never as table structure.
    """
    text = " ".join(str(text).split())
    return text.replace("\\", "\\\\").replace("|", "\\|").replace("*", "\\*")


def _code(text) -> str:
    """A name in code font, as one table cell.

    Backticks inside it are dropped, a pipe is escaped (GFM tables read a backslash-pipe as a
    pipe even in code) and line breaks become spaces.
    """
    return "`" + " ".join(str(text).replace("`", "").split()).replace("|", "\\|") + "`"


def _f(v, fmt="{:.4g}") -> str:
    return "-" if v is None else fmt.format(v)


def _gm(m) -> str:
    """Both gain margins of a loop, up (a gain increase) and down (a reduction), in dB."""
    return (f"{_f(m.get('gain_margin_upper_db'), '{:.3g}')} / "
            f"{_f(m.get('gain_margin_lower_db'), '{:.3g}')}")


def _rejection(r, sim: bool) -> dict:
    """The DOB's rejection over the loop without it (simulated or linear), dB by frequency."""
    return (r.get("simulated_rejection_db") if sim else r.get("rejection_db")) or {}


def _row_cells(r, freqs, data, sim=False) -> list[str]:
    c = r["constraints"]
    # a design without an admissible Q has no margins to show (compare.json keeps its numbers)
    m = ((r.get("margins") or {}).get("nominal") or {}) if r["status"] in SOLUTION_PRESENT \
        else {}
    dm = [v.get("disk_margin") for v in (r.get("margins") or {}).get("data", {}).values()
          if v.get("disk_margin") is not None]
    loop = r.get("sampled_loop") or {}
    star = "" if r["certified"] else " (grid value)"
    objective = "+".join(r.get("objective") or ["eq35"])
    gamma = _f(r["verified_gamma"], "{:.6g}") + star
    cells = [_code(r["method"]), _md(r["status"]), _md(r.get("spec") or "-"),
             gamma + ("" if objective == "eq35" or gamma == "-" else f" ({objective})"),
             _f(r.get("gap"), "{:.2e}"), _f(c.get("eq35")), _f(c.get("eq29")), _f(c.get("eq34")),
             _f(r.get("rs_margin")), _gm(m),
             _f(m.get("phase_margin_deg"), "{:.3g}"), _f(m.get("disk_margin"), "{:.3g}")]
    if data:
        cells.append(_f(min(dm) if dm else None, "{:.3g}"))
    cells += [_f(loop.get("spectral_radius"), "{:.6g}"),
              _f(r["monte_carlo"].get("fraction_stable"), "{:.3g}")]
    sup = _rejection(r, sim) if r.get("closed_loop") else r["dob_rejection_db"]
    cells += [_f(sup.get(f"{x:g}"), "{:.2f}") for x in freqs]
    cells.append(str(r["order"]) + (f" (dt {r['dt_s']:g} s)" if r.get("dt_s") else ""))
    return cells


def compare_report(data: dict, figures=()) -> str:
    """The Markdown report of a comparison (``compare.json`` as a dict).

    Parameters
    ----------
    data : dict
        The payload of :meth:`qdesign.harness.comparison.Comparison.to_dict`.
    figures : iterable of str
        The figure file names written beside it (linked in the report).
    """
    rows, freqs = data["rows"], data["freqs_hz"]
    st = data.get("settings", {})
    closed = any(r.get("closed_loop") for r in rows)
    data_m = any((r.get("margins") or {}).get("data") for r in rows)
    rs = sorted({k for r in rows for k in r["constraints"] if k.startswith("rs:")})
    # the time-domain specs ([specs], qdesign.loop.timespec): their ratio to their bound
    rs += [k for k in SPEC_KEYS if any(k in r["constraints"] for r in rows)]
    sim = closed and any(r.get("simulated_rejection_db") for r in rows)
    sup = (("simulated" if sim else "linear") + " rejection S_dob / S_C") if closed else \
        "DOB rejection 1 - Q (its modulus)"
    out = [f"# Q-filter comparison: problem {_code(data['problem'])}", ""]
    if st:
        mc = st.get("monte_carlo", {})
        out += ["## Settings", "",
                f"- sample time {st['dt_s']:g} s"
                + (" (derived from the plant's corners)" if st.get("dt_is_default") else "")
                + f"; delay {st['computation_delay_samples']} + {st['extra_delay_samples']} "
                  f"samples (computation + extra), {st['dob_delay_samples']} of them inside "
                  f"the DOB's model; DOB filters of a continuous Q: {st['dob_filters']}",
                f"- controller {_code(data.get('controller', 'C'))}; loop judged: "
                f"{_md(st['model'])}"
                + ("" if st.get("simulated") else " (not simulated)"),
                f"- disturbances {', '.join(f'{x:g}' for x in freqs)} Hz at the "
                f"{st['disturbance']['at']}, amplitude {st['disturbance']['amplitude']:g}",
                f"- Monte Carlo: {mc.get('samples')} plants (seed {mc.get('seed')}), gain "
                f"{mc.get('gain')}, time constants {mc.get('time_constants')}, extra delay "
                f"{mc.get('extra_delay_samples')}", ""]
    head = ["design", "status", "spec met",
            "gamma: the certified objective, eq. (35) unless named (lower is better)",
            "gap to bound", "\u2016[W_PD (1-Q); W_MD Q]\u2016, eq. (35)",
            # "|" would end a Markdown table cell: the norms are written with U+2016
            "\u2016W_PD (1-Q)\u2016, eq. (29)", "\u2016W_MD Q\u2016, eq. (34)",
            "rs margin, eq. (31) (>= 1)",
            "GM up / down (dB)", "PM (deg)", "disk margin"]
    if data_m:
        head.append("disk margin on data")
    head += ["sampled-loop radius (< 1)", "MC fraction stable"]
    head += [f"{sup} {x:g} Hz (dB)" for x in freqs] + ["order"]
    out += ["## Designs", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        out.append("| " + " | ".join(_row_cells(r, freqs, data_m, sim)) + " |")
    b = data.get("baseline") or {}
    if b:
        m = (b.get("margins") or {}).get("nominal") or {}
        dm = [v.get("disk_margin") for v in (b.get("margins") or {}).get("data", {}).values()
              if v.get("disk_margin") is not None]
        cells = [f"{_code(b.get('controller', 'C'))}, no DOB",
                 "-", "-", "-", "-", "-", "-", "-", "-",
                 _gm(m), _f(m.get("phase_margin_deg"), "{:.3g}"),
                 _f(m.get("disk_margin"), "{:.3g}")]
        if data_m:
            cells.append(_f(min(dm) if dm else None, "{:.3g}"))
        cells += ["-", _f((b.get("monte_carlo") or {}).get("fraction_stable"), "{:.3g}")]
        cells += ["0 (reference)"] * len(freqs)
        cells.append("-")
        out.append("| " + " | ".join(cells) + " |")
    out.append("")
    if rs:
        out += ["Conditions of the problem (each must be at most 1; a td: key is a time-domain "
                "spec of [specs], dm:disk its disk margin, each as its ratio to its bound in "
                "the sampled loop):", ""]
        for r in rows:
            vals = ", ".join(f"{k} = {_f(r['constraints'].get(k), '{:.6g}')}" for k in rs)
            out.append(f"- {_code(r['method'])}: {vals}")
        out.append("")
    bound = data.get("bound") or {}
    out += ["## The bound", ""]
    if bound.get("applies") is False:
        out.append(f"None applies to this problem's designs: {bound.get('why_not')}.")
    elif bound.get("certified"):
        out.append(f"The certified infimum of eq. (35) over continuous Q is in "
                   f"[{bound['lo']:.10g}, {bound['hi']:.10g}]; `gap` is each continuous "
                   "design's distance to it (a design in z is judged up to Nyquist by its own "
                   "bound in z, qdesign.routes.bound_z: its row's gap is to that one).")
    else:
        out.append(f"No certified bound: {bound.get('reason', 'not computed')}.")
    out += ["", "## Statuses", ""]
    for r in rows:
        why = r.get("status_reason")
        out.append(f"- {_code(r['method'])}: **{_md(r['status'])}**: "
                   f"{_md(STATUS_MEANING.get(r['status'], r['status']))}"
                   + (f" ({_md(why)})" if why and r["status"] != "optimal" else ""))
    out += ["", "## Is the spec met?", "",
            "From the certified numbers of each design (`qdesign.certified.spec`): met, "
            "no_margin (met, a condition with no margin of its own within "
            f"{100 * NO_MARGIN_RTOL:g}% of 1), "
            "not_met, not_certified, no_q.", ""]
    for r in rows:
        if r.get("spec"):
            out.append(f"- {_code(r['method'])}: **{_md(r['spec'])}**: "
                       f"{_md(r.get('spec_reason', ''))}")
    out += _plants_section(data)
    out += _ship_section(rows)
    figs = [f for f in FIGURES if f in set(figures)]
    if figs:
        out += ["", "## Figures", ""]
        out += [f"- [{f}]({f}): {FIGURES[f]}" for f in figs]
    if data.get("notes"):
        out += ["", "## Notes", ""] + [f"- {n}" for n in data["notes"]]
    out += ["", "Every number above is read from `compare.json` (regenerate this page with "
            "`qdesign report compare.json`); gamma and the eq. columns are certified unless "
            "marked (grid value).", ""]
    return "\n".join(out)


def plant_rows(rows, baseline, freqs) -> list[dict]:
    """The loops simulated beyond ``P_n``, one entry per design and plant.

    The loop without the DOB first, then each design: ``design``, ``plant``, ``source``,
    ``rejection_db`` (``{freq: dB}``, its simulated ``|y/d|`` over that of the loop without
    the DOB on the same plant; lower is better; None for the loop without the DOB,
    ``reference`` True), ``step`` (peak, recovery) and ``diverged`` (the simulator's
    message, or None).
    """
    base = (baseline or {}).get("on_plants") or {}
    out = []
    named = [(f"{(baseline or {}).get('controller', 'C')}, no DOB", baseline or {})] + \
        [(r["method"], r) for r in rows]
    for name, r in named:
        for plant, rec in (r.get("on_plants") or {}).items():
            b = (base.get(plant) or {}).get("suppression_db") or {}
            sup = rec.get("suppression_db") or {}
            rej = {f"{x:g}": (sup[f"{x:g}"] - b[f"{x:g}"]) if r is not baseline and
                   sup.get(f"{x:g}") is not None and b.get(f"{x:g}") is not None else None
                   for x in freqs}
            out.append({"design": name, "plant": plant, "source": rec.get("source"),
                        "reference": r is baseline, "rejection_db": rej, "suppression_db": sup,
                        "step": rec.get("step"),
                        "diverged": rec.get("message") if rec.get("diverged") else None})
    return out


def _plants_section(data) -> list[str]:
    """``## On every plant``: :func:`plant_rows` as a table (nothing when there are none)."""
    freqs = data["freqs_hz"]
    pr = plant_rows(data["rows"], data.get("baseline"), freqs)
    if not pr:
        return []
    fitted = {p["name"]: p for p in (data.get("settings") or {}).get("simulated_plants", [])}
    out = ["", "## On every plant", "",
           "Each loop simulated on the plants beyond P_n: the `[[plants]]` entries and a model "
           "fitted to each measured sweep. Rejection = simulated |y/d| with the DOB over that "
           "of the loop without it on the same plant (dB, lower is better).", ""]
    for p in fitted.values():
        if p.get("source") == "measurement":
            out.append(f"- {_md(describe_fit(p))}")
    out.append("")
    steps = any(p["step"] for p in pr)
    head = ["design", "plant"] + [f"rejection {x:g} Hz (dB)" for x in freqs]
    head += ["step peak", "step recovery (s)"] if steps else []
    out += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for p in pr:
        if p["diverged"]:
            cells = [f"diverged: {_md(p['diverged'])}"] + ["-"] * (len(head) - 3)
        else:
            cells = ["0 (reference)" if p["reference"] else
                     _f(p["rejection_db"].get(f"{x:g}"), "{:.3g}") for x in freqs]
            if steps:
                st = p["step"] or {}
                rec = st.get("step_recovery_time_s")
                cells += [_f(st.get("step_peak"), "{:.4g}"),
                          "not within the run" if st and rec is None else _f(rec, "{:.4g}")]
        out.append("| " + " | ".join([_code(p["design"]), _code(p["plant"])] + cells) + " |")
    return out


def report_from_json(path) -> str:
    """:func:`compare_report` of a ``compare.json`` file, with the figures found beside it."""
    path = Path(path)
    try:
        data = json.loads(read_text(path, "compare JSON"))
    except (json.JSONDecodeError, RecursionError):
        raise ProblemError(f"{path} is not JSON") from None
    if not isinstance(data, dict) or not {"rows", "freqs_hz", "problem"} <= set(data):
        raise ProblemError(f"{path} is not a qdesign compare.json")
    figures = [f for f in FIGURES if (path.parent / f).exists()]
    try:
        return compare_report(data, figures)
    except (KeyError, TypeError, ValueError) as exc:
        raise ProblemError(f"{path}: not a compare.json of this release ({exc})") from None


def _ship_section(rows) -> list[str]:
    """``## Which filter to ship``: :func:`qdesign.harness.shippable.recommend` on the rows."""
    rec = recommend(rows)
    out = ["", "## Which filter to ship", ""]
    if rec is None:
        return out + ["No recommendation: the default design (`socp`) has no admissible Q."]
    d = rec["default"]
    out.append(f"Rule: {_md(rec['rule'])}. The default `{d['method']}` has order {d['order']} "
               f"(about {d['sections']} second-order sections per filter), certified gamma "
               f"{d['verified_gamma']:.6g}.")
    out.append("")
    for p in rec["picks"]:
        tol = f"{100 * p['tolerance']:g}%"
        if p["method"] is None:
            out.append(f"- within {tol}: none qualifies")
        else:
            out.append(f"- within {tol}: {_code(p['method'])}, order {p['order']} (about "
                       f"{p['sections']} section(s) per filter), certified gamma "
                       f"{p['verified_gamma']:.6g} ({p['excess']:+.2%})")
    if rec["method"] is not None:
        row = next((r for r in rows if r["method"] == rec["method"]), {})
        how = ("export its saved JSON as it is with `qdesign export`" if
               row.get("route") == "saved" else f"design it again with "
               f"`{design_command(row)}` and export it with `qdesign export D.json`")
        out += ["", f"**Ship {_code(rec['method'])}**: {how}."]
    return out


# the design flags of a row's options (compare.json "options"), in the CLI's spelling
_FLAGS = {"max_order": "--max-order", "search": "--search", "formulation": "--formulation",
          "continuous": "--continuous", "q0": "--q0", "hard": "--hard"}


def design_command(row: dict) -> str:
    """The command that designs a row's Q again (``qdesign design P [options] --json D.json``)."""
    parts = ["qdesign design P"]
    route = row.get("route")
    if route in ("hinf", "nehari"):
        parts.append(f"--method {route}")
    for k, v in (row.get("options") or {}).items():
        flag = _FLAGS.get(k)
        if flag is None or v is None or v is False:
            continue
        if v is True:
            parts.append(flag)
        elif isinstance(v, (list, tuple)):
            parts += [f"{flag} {x}" for x in v]
        else:
            parts.append(f"{flag} {v}")
    return " ".join(parts + ["--json D.json"])
