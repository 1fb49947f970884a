"""``qdesign init AXIS.toml --from SWEEP.csv``: a problem file fitted to measured sweeps.

The path from a measured frequency response to a problem that designs: the sweeps are read
as measurements (:mod:`qdesign.problem.measurement`), ``P_n`` is fitted in the band a low-order
model is trusted in (:func:`qdesign.problem.fit.nominal`), ``W_MD`` covers every sweep's relative
error (:func:`qdesign.problem.fit.cover`), ``W_PD`` follows the loop's bandwidth
(:func:`qdesign.problem.fit.suggest_weights`), and the sweeps become ``[[measurements]]``, so every
design holds ``|Delta_i Q| <= 1`` at their points. The file says in its comments how well the
fit explains the data, band by band, and how the weight covers each sweep.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.errors import ProblemError, QDesignError
from ..core.heavy import ct
from ..core.io import publish, write_text
from ..core.lti import freqresp
from ..problem import RESERVED_NAMES, Problem, problem_from_toml_text
from ..problem.fit import DEFAULT_COVER_ORDER, MAX_ORDER, cover, nominal, suggest_weights
from ..problem.measurement import Measurement, parse_measurement
from ..problem.settings import nice_sample_time
from ..problem.template import check_init_target
from ..routes.nehari import lower_bound
from .plots import plot_measured

__all__ = ["SweepFit", "fit_sweeps", "write_fitted", "problem_text", "parse_controller"]


@dataclass(frozen=True)
class SweepFit:
    """What ``init --from`` fitted: the sweeps, the models and the file text."""

    measurements: list
    nominal: object
    cover: object
    weights: dict
    controller: object
    text: str
    problem: Problem
    admits: str = ""


def parse_controller(text: str) -> ct.TransferFunction:
    """``"NUM/DEN"``, each a comma-separated list of coefficients in descending powers of s.

    >>> C = parse_controller("0.001,0.05/0.02,0")
    >>> C.num[0][0].tolist(), C.den[0][0].tolist()
    ([0.001, 0.05], [0.02, 0.0])
    """
    parts = str(text).split("/")
    if len(parts) != 2:
        raise ProblemError(f"--controller {text!r}: give NUM/DEN, each a comma-separated list "
                           "of coefficients in descending powers of s (e.g. 0.001,0.05/0.02,0)")
    coeffs = []
    for what, part in zip(("numerator", "denominator"), parts):
        try:
            c = [float(x) for x in part.split(",")]
        except ValueError:
            raise ProblemError(f"--controller {text!r}: its {what} is not a list of numbers"
                               ) from None
        if not c or not all(np.isfinite(c)) or not any(c):
            raise ProblemError(f"--controller {text!r}: its {what} must be finite and not "
                               "all zero")
        coeffs.append(c)
    return ct.tf(*coeffs)


def _names(paths) -> list[str]:
    """Measurement names from the files' stems: word characters, unique, not reserved."""
    out = []
    for p in paths:
        base = re.sub(r"[^A-Za-z0-9_-]", "_", Path(p).stem) or "sweep"
        if base in RESERVED_NAMES:
            base = f"sweep_{base}"
        name, i = base, 2
        while name in out:
            name, i = f"{base}_{i}", i + 1
        out.append(name)
    return out


def _coeffs(values) -> str:
    """A TOML array of floats that reads back exactly (repr is the shortest round trip)."""
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


def _tf_table(sys) -> tuple[str, str]:
    tf = ct.tf(sys)
    return _coeffs(np.atleast_1d(np.squeeze(tf.num[0][0]))), \
        _coeffs(np.atleast_1d(np.squeeze(tf.den[0][0])))


def _hz_list(roots) -> str:
    f = sorted({float(f"{abs(r) / (2 * np.pi):.4g}") for r in np.atleast_1d(roots)})
    return ", ".join(f"{x:g}" for x in f) or "none"


def _stability(P) -> str:
    """What the fitted model's roots are, in words (an undamped mode fits on the axis)."""
    poles, zeros = ct.poles(P), np.atleast_1d(ct.zeros(P))
    scale = max(float(np.max(np.abs(poles), initial=0.0)), 1e-300)
    on_axis = np.abs(poles.real) <= 1e-9 * scale
    parts = ["stable" if not on_axis.any() else
             f"marginally stable ({int(on_axis.sum())} pole(s) on the imaginary axis: an "
             "undamped mode or an integrator in the data)"]
    parts.append("minimum phase" if not np.any(zeros.real >= 0) else "with zeros on the axis")
    return " and ".join(parts)


def problem_text(name, fit, cov, weights, measurement_files, *, controller=None,
                 dt_s=None, dt_derived: bool = False, delay_steps=None,
                 cover_order: int = DEFAULT_COVER_ORDER, admits: str = "",
                 left_out=None, measurements=()) -> str:
    """The commented TOML text of the fitted problem."""
    pn, pd = _tf_table(fit.P)
    wn, wd = _tf_table(weights["W_MD"])
    qn, qd = _tf_table(weights["W_PD"])
    lo, hi = fit.band_hz
    lines = [
        "# A qdesign problem file fitted to measured sweeps by `qdesign init --from`.",
        "# Transfer functions: `num` and `den`, coefficients in descending powers of s.",
        "#",
        f"#   qdesign design {name}.toml                 # a Q filter, certified",
        f"#   qdesign compare {name}.toml --out out      # every route; measured.png shows the "
        "data",
        f"name = {toml_string(name)}",
        f'description = "fitted to {len(measurement_files)} measured sweep(s) by qdesign init"',
        "",
        f"# P_n: {fit.order} pole(s), relative degree {fit.rel_degree}, {_stability(fit.P)} "
        "(Sanathanan-Koerner",
        f"# fit in {lo:.4g}-{hi:.4g} Hz, the band below a third of the first resonance unless "
        "--band-hz).",
        f"# poles at {_hz_list(ct.poles(fit.P))} Hz; "
        + (f"zeros at {_hz_list(ct.zeros(fit.P))} Hz." if fit.order > fit.rel_degree
           else "no zeros."),
        *([f"# {invented}."] if measurements and (invented := unmeasured_roots(
            fit.P, min(float(m.freq_hz[0]) for m in measurements))) else []),
        f"# shape error {fit.shape_rms:.2%} rms (tolerance {fit.tolerance:.0%}, each sweep its "
        "own gain" + (", the delay below" if fit.delay_s > 0 else "") + ")"
        + (";" if fit.explained else
           f": NOT within the tolerance (no model of up to {MAX_ORDER} poles explains the band;"
           f" the best, {fit.order} poles, is written, its error below and in W_MD; narrow "
           "--band-hz or give --order);"),
        "# as written, |P_meas / P_n - 1| (the Delta W_MD covers) per band:",
    ]
    for e in fit.errors:
        b0, b1 = e["band_hz"]
        lines.append(f"#   {b0:9.4g} - {b1:<9.4g} Hz: rms {e['rms']:.2%}, max {e['max']:.2%} "
                     f"({e['points']} points)")
    if fit.delay_s > 0:
        lines.append(f"# a pure delay of {fit.delay_s * 1e3:.4g} ms was fitted beside P_n to "
                     "choose its order; it is not in P_n: the errors above hold it, and so do "
                     "|Delta| and W_MD.")
    lines += ["[plant]", f"num = {pn}", f"den = {pd}", ""]
    if controller is not None:
        cn, cd = _tf_table(controller)
        lines += ["[controller]       # as given by --controller", 'name = "C"',
                  f"num = {cn}", f"den = {cd}", ""]
    lines += [
        f"# {weights['why']}.",
        *([f"# {admits}."] if admits else []),
        "[weights.W_PD]",
        f"num = {qn}", f"den = {qd}", "",
        f"# W_MD: order {cov.order} (the tightest of orders 1-{cover_order}), stable and "
        "minimum phase;"
        + (f" the tightest cover times a safety factor {cov.safety:g};" if cov.safety != 1
           else ""),
        "# |W_MD| >= |P_meas / P_n - 1| at every measured point; smallest |W_MD| / |Delta| "
        "per sweep:",
        "#   " + ", ".join(f"{k} {v:.6f}" for k, v in cov.margin.items()),
        f"# within {cov.tightness:.3g}x of the errors' local envelope (+-1/6 decade), per band:",
        "#   " + "; ".join(f"{b['tightness']:.3g}x in {b['band_hz'][0]:.4g}-"
                          f"{b['band_hz'][1]:.4g} Hz" for b in cov.band_tightness
                          if b["tightness"] is not None),
        "# above the data it stays at least at the last value.",
        "[weights.W_MD]",
        f"num = {wn}", f"den = {wd}", "",
        "[loop]             # the digital loop Q runs in (every key optional)",
    ]
    if dt_s is not None and dt_derived:
        lines.append(f"dt_s = {dt_s!r}" + " " * max(1, 31 - len(f"dt_s = {dt_s!r}"))
                     + "# 4x the sweeps' last frequency or 20x P_n's fastest corner: "
                     "set your loop's (init --dt-s)")
    elif dt_s is not None:
        lines.append(f"dt_s = {dt_s!r}" + " " * max(1, 31 - len(f"dt_s = {dt_s!r}"))
                     + "# the loop's sample time, as given")
    lines.append("# computation_delay_samples = 1  # measurement to command (default 0)")
    if fit.delay_s > 0:
        steps = "" if delay_steps is None else f" = {delay_steps} samples at dt_s"
        lines.append(f"# extra_delay_samples = ...     # the fitted delay is "
                     f"{fit.delay_s * 1e3:.4g} ms{steps}; if it is the loop's own (not the "
                     "plant's), set it here")
    lines.append("")
    for (mname, path), note in zip(measurement_files, left_out or [""] * len(measurement_files)):
        lines += ["[[measurements]]   # |Delta Q| <= 1 at its points, Delta = P_meas / P_n - 1"]
        if note:
            lines.append(f"# {note}")
        lines += [f"name = {toml_string(mname)}", f"file = {toml_string(str(path))}", ""]
    return "\n".join(lines)


def left_out_note(m) -> str:
    """One line on the points of a sweep its coherence or use column left out ('' if none)."""
    ex = m.excluded or {}
    parts = []
    if ex.get("coherence"):
        parts.append(f"{ex['coherence']} of coherence below {ex['min_coherence']:g} "
                     "(min_coherence sets the floor)")
    if ex.get("use"):
        parts.append(f"{ex['use']} by its use column")
    if not parts:
        return ""
    return (f"{m.name}: {' and '.join(parts)} left out, everywhere (fit, W_MD, conditions); "
            f"{m.omega_rad_s.size} points kept")


def toml_string(text: str) -> str:
    """``text`` as a TOML basic string, quotes, backslashes and control characters escaped.

    A path holding a quote wrote a file that did not load.
    """
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def unmeasured_roots(P, f_lo_hz: float) -> str:
    """One line on the poles and zeros of ``P`` below the lowest measured frequency ('' if none).

    The data cannot tell such a root from one at the origin or from none: it is the fit's
    invention, and it lies where the DOB acts. Integrators (poles at 0) are the plant's
    when asked for (``--integrators``) and are not listed.
    """
    w_lo = 2 * np.pi * f_lo_hz
    out = []
    for kind, roots in (("pole", ct.poles(P)), ("zero", ct.zeros(P))):
        low = [x for x in np.atleast_1d(roots) if 0 < abs(x) < w_lo and np.imag(x) >= 0]
        out += [f"a {kind} at {abs(x) / (2 * np.pi):.4g} Hz" for x in low]
    if not out:
        return ""
    return (f"P_n has {', '.join(out)} below the lowest measured frequency ({f_lo_hz:.4g} Hz): "
            "the data cannot tell it from an integrator or from none (--integrators k if the "
            "plant integrates; measure lower to know)")


def fit_sweeps(out_path, sweeps, *, order=None, rel_degree=None, band_hz=None,
               cover_order: int | None = None, cover_safety: float | None = None,
               controller=None, dt_s=None, bandwidth_hz=None, rejection_db=None,
               integrators: int = 0) -> SweepFit:
    """Fit the models of ``init --from`` and build the problem text (nothing written).

    Parameters
    ----------
    out_path : path
        The problem file to be written (measurement paths are made relative to it).
    sweeps : list of paths
        CSV files (``freq_hz,re,im`` or ``freq_hz,mag_db,phase_deg``).
    order, rel_degree, band_hz
        For :func:`qdesign.problem.fit.nominal`.
    cover_order : int, optional
        The highest order of ``W_MD`` tried (:func:`qdesign.problem.fit.cover`: the tightest of
        orders 1 to it is kept); default :data:`qdesign.problem.fit.DEFAULT_COVER_ORDER`.
    cover_safety : float, optional
        The factor ``W_MD`` is multiplied by (default 1: the tightest cover of the data).
    controller : str or LTI, optional
        ``"NUM/DEN"`` (:func:`parse_controller`) or a system: ``W_PD`` then follows its
        crossover, and the file holds it.
    dt_s : float, optional
        The loop's sample time, written to ``[loop]``.
    bandwidth_hz, rejection_db : float, optional
        Where ``|W_PD| = 1`` (the DOB bandwidth asked for) and the rejection asked below it
        (:func:`qdesign.problem.fit.suggest_weights`; default the crossover and 40 dB).
    integrators : int
        Poles at the origin of the plant (:func:`qdesign.problem.fit.nominal`).

    Raises
    ------
    ProblemError
        A bad sweep, a fit that explains nothing, or a file that does not load.
    """
    out_path = Path(out_path)
    if out_path.suffix != ".toml":
        raise ProblemError(f"{out_path}: a problem file ends in .toml")
    paths = [Path(p) for p in sweeps]
    if not paths:
        raise ProblemError("no sweep given (--from SWEEP.csv)")
    for p in paths:
        if not p.is_file():
            raise ProblemError(f"sweep {p} does not exist or is not a file")
    cover_order = DEFAULT_COVER_ORDER if cover_order is None else cover_order
    cover_safety = 1.0 if cover_safety is None else cover_safety
    names = _names(paths)
    ms: list[Measurement] = [parse_measurement({"name": n, "file": str(p.resolve())}, i, None)
                             for i, (n, p) in enumerate(zip(names, paths))]
    if isinstance(controller, str):
        controller = parse_controller(controller)
    # the best model when none explains the band within the tolerance: written with its error
    # stated (W_MD covers it), not refused (an engineer wants the rigid body and its 17%)
    fit = nominal(ms, order=order, rel_degree=rel_degree, band_hz=band_hz, best_effort=True,
                  integrators=integrators)
    cov = cover(ms, fit.P, cover_order, safety=cover_safety,
                bands_hz=[e["band_hz"] for e in fit.errors])
    weights = suggest_weights(fit.P, cov.W, controller=controller, band_hz=fit.band_hz,
                              bandwidth_hz=bandwidth_hz,
                              rejection_db=40.0 if rejection_db is None else rejection_db)
    base = out_path.resolve().parent
    # paths relative to the file, so that the pair moves together; absolute when its
    # directory does not exist yet (a relative path through it cannot be checked now)
    files = [(n, Path(os.path.relpath(p.resolve(), base)).as_posix() if base.is_dir()
              else p.resolve().as_posix()) for n, p in zip(names, paths)]
    def build(dt, derived, admits=""):
        steps = None if dt is None or fit.delay_s <= 0 else round(fit.delay_s / dt, 2)
        text = problem_text(out_path.stem, fit, cov, weights, files, controller=controller,
                            dt_s=dt, dt_derived=derived, delay_steps=steps,
                            cover_order=cover_order, admits=admits,
                            left_out=[left_out_note(m) for m in ms], measurements=ms)
        try:
            return text, problem_from_toml_text(text, name=out_path.stem,
                                                source=str(out_path), base_dir=base)
        except ProblemError as exc:  # a fit the loader refuses is ours to report
            raise ProblemError(f"the fitted problem does not load: {exc}") from None

    derived = dt_s is None
    if derived:  # the loop runs sampled, and the sweeps were taken in it: its Nyquist lies
        # above their last point; the problem's own default (Problem.dt_s) if faster
        f_top = max(float(m.freq_hz[-1]) for m in ms)
        dt_s = min(build(None, True)[1].dt_s, nice_sample_time(f_top / 5.0))
    text, problem = build(dt_s, derived)
    admits = weights_verdict(problem)
    text, problem = build(dt_s, derived, admits)
    return SweepFit(measurements=ms, nominal=fit, cover=cov, weights=weights,
                    controller=controller, text=text, problem=problem, admits=admits)


def weights_verdict(problem) -> str:
    """Whether the weights written admit a DOB: eq. (35)'s certified infimum against 1.

    The infimum over continuous Q (:func:`qdesign.routes.nehari.lower_bound`, W_PD, W_MD and the
    relative degree alone) bounds every admissible Q's eq. (35) from below, the conditions
    on the data and a design in z only raising it: above 1 no Q meets the weights, and the
    line says what to relax; at or below 1 they leave room (the conditions may take some).
    """
    try:
        b = lower_bound(problem)
    except QDesignError as exc:
        return f"no certified bound of eq. (35) for these weights ({' '.join(str(exc).split())})"
    w = np.logspace(-3, 7, 2000)
    always = bool(np.all(np.abs(freqresp(problem.W_MD, w)) >= 1.0))
    if b.lo > 1.0:
        return (f"these weights admit no DOB: every Q has eq. (35) >= {b.lo:.4g} > 1 "
                "(certified)" + ("; |W_MD| >= 1 at every frequency: the cover allows no Q "
                                 "near 1 anywhere (more sweeps, a tighter fit, --band-hz)"
                                 if always else "")
                + "; ask less rejection or a lower bandwidth (--rejection-db, "
                  "--bandwidth-hz), or a tighter cover")
    return (f"these weights admit eq. (35) down to {b.lo:.4g} <= 1 (certified infimum over "
            "continuous Q; a design in z at the loop's dt and the measured points' conditions "
            "may raise it: qdesign bound and design say by how much)")


def write_fitted(path, sweeps, *, force: bool = False, figure: bool = True,
                 **fit_options) -> list[str]:
    """Fit, then write the problem file and ``<stem>_measured.png`` beside it, as one set.

    Nothing is written when a check or the fit fails; the TOML is moved in last
    (:func:`qdesign.core.io.publish`). With ``figure=False`` (``init --no-figures``) the
    problem file alone is written (and a figure of that name is neither checked nor touched).
    Returns the lines ``init`` prints: the fit's summary and what was written.

    Raises
    ------
    ProblemError
        An existing file (without ``force``), an output that is one of the sweeps, or what
        :func:`fit_sweeps` raises.
    """
    path = check_init_target(path, force=force)
    png = path.with_name(f"{path.stem}_measured.png")
    if figure and png.exists() and not force:  # a file of the user's: never written over
        raise ProblemError(f"{png} exists (init writes the measured-response figure "
                           "there); remove it or pass --force to overwrite it")
    for p in sweeps:
        if Path(p).exists() and Path(p).resolve() in (path.resolve(), png.resolve()):
            raise ProblemError(f"{p} is a sweep init reads; write the problem elsewhere")
    res = fit_sweeps(path, sweeps, **fit_options)

    def write_all(tmp):
        figs = [plot_measured(res.problem, tmp, name=png.name, band_hz=res.nominal.band_hz)
                ] if figure else []
        return figs + [write_text(Path(tmp) / path.name, res.text)]

    written = publish(path.parent if str(path.parent) else Path("."), write_all,
                      last=path.name, no_clobber=not force)
    fit, cov = res.nominal, res.cover
    err = fit.errors[0]
    verdict = [res.admits[0].upper() + res.admits[1:]] if res.admits else []
    invented = unmeasured_roots(fit.P, min(float(m.freq_hz[0]) for m in res.measurements))
    if invented:
        verdict.insert(0, invented)
    verdict = [n for n in (left_out_note(m) for m in res.measurements) if n] + verdict
    if not fit.explained:
        verdict.insert(0, f"P_n does NOT explain the band within {fit.tolerance:.0%} rms (shape "
                          f"error {fit.shape_rms:.2%}; no model of up to {MAX_ORDER} poles "
                          f"does): the best, {fit.order} poles, is written with its error, which "
                          "W_MD covers; narrow --band-hz or give --order")
    lines = [f"P_n: {fit.order} pole(s), relative degree {fit.rel_degree}, fitted in "
             f"{fit.band_hz[0]:.4g}-{fit.band_hz[1]:.4g} Hz: as written, |P_meas / P_n - 1| "
             f"rms {err['rms']:.2%}, max {err['max']:.2%} over its {err['points']} points"
             + (f" (a {fit.delay_s * 1e3:.4g} ms delay fitted beside it is not in P_n: "
                "these errors and W_MD hold it)" if fit.delay_s > 0 else ""),
             f"W_MD: order {cov.order}, covers every measured point (smallest |W_MD|/|Delta| "
             f"{min(cov.margin.values()):.6f}), within {cov.tightness:.3g}x of the errors' "
             "envelope (" + ", ".join(f"{b['tightness']:.3g}x in {b['band_hz'][0]:.4g}-"
                                      f"{b['band_hz'][1]:.4g} Hz" for b in cov.band_tightness
                                      if b["tightness"] is not None) + ")"
             + (f", times a safety factor {cov.safety:g}" if cov.safety != 1 else ""),
             *verdict]
    return lines + [f"wrote {p}" for p in sorted(written, key=lambda q: q.suffix != ".png")]
