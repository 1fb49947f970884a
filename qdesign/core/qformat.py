"""A Q filter and a design in text: factored form, pole summary, the design's report.

What ``qdesign design`` prints and ``str(design)`` returns: Q in factors (conjugate pairs as
quadratics, repeats as powers, lines broken between factors), or for a Q of many states the
range of its poles, then each cost with its certificate's kind (a grid value says so).
"""

from __future__ import annotations

import re
import textwrap

import numpy as np

from .certificate import CERTIFIED_METHODS
from .heavy import ct
from .lti import pair_roots, zpk_data

__all__ = ["format_q", "describe", "SHOW_FACTORS_UP_TO"]

def _signed(x: float) -> str:
    return f"+ {x:.6g}" if x >= 0 else f"- {-x:.6g}"


def _fmt_root(r: complex, var: str) -> str:
    if abs(r.imag) > 1e-12 * max(1.0, abs(r)):
        return f"({var}^2 {_signed(-2 * r.real)} {var} {_signed(abs(r) ** 2)})"
    if r.real == 0:
        return var
    return f"({var} {_signed(-r.real)})"


def _wrapped(text: str, *, indent: str, cont: str, width: int = 100) -> list[str]:
    """``text`` in lines of at most ``width``, broken only between factors."""
    tokens = re.split(r" (?=[(/])|(?<=/) ", text)  # at the spaces between factors
    lines, line = [], indent
    for tok in tokens:
        if len(line) + 1 + len(tok) > width and line.strip():
            lines.append(line)
            line = cont
        line = line + ("" if line in (indent, cont) else " ") + tok
    lines.append(line)
    return lines


def _factors(roots, var) -> str:
    """The factors of the roots, conjugate pairs as quadratics, repeats as powers."""
    texts = [_fmt_root(complex(g[0]), var) for g in
             sorted(pair_roots(roots), key=lambda g: abs(g[0]))]
    out, i = [], 0
    while i < len(texts):
        j = i
        while j + 1 < len(texts) and texts[j + 1] == texts[i]:
            j += 1
        out.append(texts[i] if j == i else f"{texts[i]}^{j - i + 1}")
        i = j + 1
    return " ".join(out)


# a Q of more states than this is summarised in the text, its factors left to the JSON
SHOW_FACTORS_UP_TO = 8


def _pole_summary(Q) -> str:
    """``poles from 12.3 to 4.5e3 rad/s`` (continuous equivalents for a discrete Q)."""
    p = np.linalg.eigvals(Q.A) if Q.nstates else np.zeros(0)
    if ct.isdtime(Q, strict=True):
        delays = int(np.sum(np.abs(p) < 1e-12))
        w = np.abs(np.log(p[np.abs(p) >= 1e-12].astype(complex))) / Q.dt
        extra = f" and {delays} at z = 0" if delays else ""
    else:
        w, extra = np.abs(p), ""
    if not w.size:
        return f"poles: {delays} at z = 0" if extra else "no poles"
    if w.max() <= w.min() * (1 + 1e-6):
        return (f"{w.size} poles at {w.min():.4g} rad/s ({w.min() / (2 * np.pi):.3g} Hz)"
                f"{extra}")
    return (f"{w.size} poles from {w.min():.4g} to {w.max():.4g} rad/s "
            f"({w.min() / (2 * np.pi):.3g} to {w.max() / (2 * np.pi):.3g} Hz){extra}")


def format_q(Q) -> str:
    """Q in factored form, ``k (s - z_1)(s - z_2) / ((s - p_1)(s - p_2))`` (z for a discrete Q)."""
    z, p, k = zpk_data(Q)
    var = "z" if ct.isdtime(Q, strict=True) else "s"
    num = _factors(z, var)
    den = _factors(p, var)
    return f"{k:.6g}{' ' + num if num else ''} / ({den or '1'})"




def _gamma_line(d) -> str:
    lb = d.gamma_lower_bound
    bound = f"lower bound = {lb:.6g}" if lb is not None else "lower bound: none applies"
    gap = f" (gap {d.gap:.3g})" if d.gap is not None else ""
    own = f"method's gamma = {d.gamma:.6g}; " if d.gamma is not None else ""
    objective = list(d.info.get("objective") or ["eq35"])
    # a formulation's or a [specs] objective other than eq. (35): say what gamma is
    what = "" if objective == ["eq35"] else f" of the objective {'+'.join(objective)}"
    if d.verified_gamma is None:
        return f"  gamma{what}: not judged; {own}{bound}"
    if d.certified:
        return (f"  verified gamma{what} (certified) = {d.verified_gamma:.6g}; "
                f"{own}{bound}{gap}")
    return f"  gamma{what} (grid value, not certified) = {d.verified_gamma:.6g}; {own}{bound}"


def describe(d) -> str:
    """The text of a design, as ``str(design)`` and ``qdesign design`` print it.

    Its status and reason, Q (order, relative degree, stability, sample time, Q(0), factors),
    the verified gamma with its kind and the lower bound, each cost (a grid value labelled),
    the notes and the solve time.
    """
    lines = [f"{d.method} design on '{d.problem}': {d.status}"]
    if d.info.get("status_reason"):
        lines.append(f"  reason: {d.info['status_reason']}")
    spec = getattr(d, "spec", None)  # the verdict (qdesign.certified.spec), computed by the Design
    if spec:
        lines += textwrap.wrap(f"spec: {spec['verdict']}: {spec['reason']}", width=100,
                               initial_indent="  ", subsequent_indent="      ",
                               break_on_hyphens=False)
    if d.Q is not None:
        dt = "continuous" if not ct.isdtime(d.Q, strict=True) else f"dt = {d.Q.dt:g} s"
        lines.append(f"  Q: order {d.order}, relative degree {d.relative_degree}, "
                     f"{'stable' if d.stable else 'UNSTABLE'}, {dt}, "
                     f"Q(0) = {float(np.real(ct.dcgain(d.Q))):.6g}")
        if d.order <= SHOW_FACTORS_UP_TO:
            lines += _wrapped(f"Q = {format_q(d.Q)}", indent="  ", cont="      ")
        else:  # thirty lines of factors say less than their range; the JSON has them
            lines.append(f"  {_pole_summary(d.Q)}; factors in the JSON (q.zeros, q.poles, "
                         "q.gain)")
    if d.verified_gamma is not None:
        lines.append(_gamma_line(d))
    for k, v in d.constraints.items():
        method = d.cost_method(k)
        tag = "" if method in (None, *CERTIFIED_METHODS) else " (grid value, not certified)"
        lines.append(f"  {k} = {v:.6g}{tag}" if v is not None else f"  {k}: n/a")
    if d.Q is not None and d.order > SHIP_HINT_ORDER and not d.info.get("low_order"):
        lines += _text(f"to ship: {d.order} states is about {-(-d.order // 2)} second-order "
                       "sections per filter; --max-order 6 designs a Q of at most 6 states, "
                       "and compare names the lowest order within 1% of this design "
                       "(qdesign.harness.shippable)", "  ", "      ")
    lines += _time_spec_lines(d.info.get("time_specs") or {})
    dm = d.info.get("disk_margin") or {}
    if dm.get("alpha") is not None:
        lines += _text(f"disk margin {dm['alpha']:.4g} (worst loop: {dm['worst']}, "
                       f"{'exact' if dm['method'] == 'exact' else 'at the measured points'}); "
                       f"judged against {dm['disk_min']:g} (no [specs.margin] given)",
                       "  ", "      ")
    lines += _loop_lines(d.info.get("sampled_loop") or {})
    for note in d.info.get("notes", []):
        lines.append(f"  note: {note}")
    lines.append(f"  solve time {d.solve_time_s:.3f} s")
    return "\n".join(lines)


# above this order the design's text points to the filter to ship
SHIP_HINT_ORDER = 8


def _time_spec_lines(specs: dict) -> list[str]:
    """What each ``[specs]`` entry asks and what the shipped filters do, loop by loop."""
    out = []
    for k, r in specs.items():
        value = (f"ratio {r['ratio']:.6g} (worst on {r['worst']}, "
                 f"{'certified' if r['certified'] else 'NOT certified'})"
                 if np.isfinite(r["ratio"]) else f"no value (on {r['worst']})")
        out += _text(f"{k}: {r['spec']}; {value}", "  ", "      ")
        for name, rec in {"P_n": r["nominal"], **r["plants"], **r.get("data", {})}.items():
            if "alpha" in rec and rec.get("reason"):
                text = f"on {name}: no disk margin: {rec['reason']}"
            elif "alpha" in rec:
                where = (f" at {rec['peak_hz']:.4g} Hz" if rec.get("peak_hz") else "") + (
                    f", at the measured points (reaching {rec['reach']:.0%} of Nyquist)"
                    if rec["method"] == "data" else " (exact norm of S - 1/2)")
                text = f"on {name}: disk margin {rec['alpha']:.4g}{where}"
            elif "peak" in rec:
                rec_t = rec.get("recovery_time_s")
                back = "" if "recovery_time_s" not in rec else (
                    f", within the band from {rec_t * 1e3:.4g} ms" if rec_t is not None else
                    ", not back within the band in the horizon")
                tail = (f"; beyond {rec['horizon_samples']} samples |y - y_inf| <= "
                        f"{rec['tail_bound']:.3g}" if rec.get("tail_bound") is not None else "")
                under = (f", undershoot {rec['undershoot']:.4g}"
                         if rec.get("undershoot") else "")
                text = (f"on {name}: peak |y| {rec['peak']:.4g} at {rec['peak_time_s'] * 1e3:.4g}"
                        f" ms{under}{back} (at the samples{tail})")
            elif "damping" in rec:
                where = (f" (at {rec['least_damped_hz']:.4g} Hz)"
                         if rec.get("least_damped_hz") else "")
                text = (f"of Q_d's {rec['poles']} shipped poles: least damping "
                        f"{rec['damping']:.4g}{where}, longest time constant "
                        f"{rec['time_constant_s'] * 1e3:.4g} ms (bounds in ball arithmetic)")
            elif "rms" in rec:
                text = f"on {name}: rms {rec['rms']:.4g} (H2 norm of the sampled loop)"
            else:
                text = f"on {name}: {rec.get('reason', 'not judged')}"
            out += _text(text, "      ", "        ")
    return out


def _text(text: str, indent: str, cont: str) -> list[str]:
    return textwrap.wrap(text, 100, initial_indent=indent, subsequent_indent=cont,
                         break_on_hyphens=False)


def _loop_lines(rec: dict) -> list[str]:
    """The sampled loop the DOB runs in: its radius on P_n and on every plant, and the poles."""
    if not rec.get("checked"):
        return []
    plants = rec.get("plants") or {}
    more = (f"; on {len(plants)} [[plants]] entries at most {max(plants.values()):.6g}"
            if plants else "")
    out = [f"  sampled loop (dt = {rec['dt_s']:g} s): spectral radius "
           f"{rec['spectral_radius']:.6g} on P_n{more}"]
    poles = rec.get("dob_filter_poles") or {}
    if "Q_d" in poles:
        out.append(f"  shipped filters: largest pole radius Q_d {poles['Q_d']:.6g}, Q_d P_nd^-1 "
                   f"{poles['Q_Pn_inv']:.6g}")
    for f in poles.get("flagged", []):
        out.append(f"  note: {f['filter']} has a pole within {poles['distance']:g} of the unit "
                   f"circle (radius {f['radius']:.6g} at {f['freq_hz']:.4g} Hz): it rings there "
                   "on a plant that differs from P_n")
    return out
