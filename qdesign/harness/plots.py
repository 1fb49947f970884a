"""Figures (matplotlib, Agg): Hz and dB on the axes, as people read them; one style for all.

Kept out of the library core: the CLI, the report and the scripts call these; the design
routes do not. Every figure ends in :func:`finish` (grid, legend, layout, atomic save, close),
and curves that may lie on top of each other get distinct colours *and* dash patterns from
:func:`style`, with the legend outside the axes when designs overlap.
"""

from __future__ import annotations

import dataclasses
import functools
import io
import textwrap
from pathlib import Path

import numpy as np

from ..core.errors import ProblemError
from ..core.grid import band_rad_s, log_grid
from ..core.heavy import ct, load, plt
from ..core.io import write_bytes
from ..core.lti import freqresp
from ..core.parallel import fork_map
from ..loop.margins import loop_margins
from ..loop.timespec import first_sign, step_certificate
from ..problem.costs import sampled_model_error
from ..sim.controllers import make_controller
from ..sim.sampled import build_loop
from .runs import cross_coupling, sweep_suppression

__all__ = ["plot_q_bounds", "q_bounds_data", "plot_measured", "measured_data", "pod_panels",
           "group_traces",
           "plot_time_responses", "plot_suppression", "plants_runs", "labelled_runs",
           "plot_coupling",
           "plot_s_clo", "plot_open_loop", "plot_step_spec", "step_spec_data", "plot_weights",
           "plot_runs", "finish", "style", "plain_log_labels",
           "compare_figures", "simulate_figures", "render", "db"]

_DASHES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)), (0, (1, 1)))


# designs whose curves differ by less than this (dB, everywhere on the figure's grid) are drawn
# once and named together
COINCIDE_DB = 0.1
COINCIDE_TRACE = 0.01  # time traces within 1% of the panel's largest output: one curve
# a design whose eq. (35) bound is this many times the lowest (judged by another objective,
# socp-closed-loop's eq. (27)) is marked an outlier and does not set a figure's scale
OUTLIER_RATIO = 3.0
COINCIDE_MARGIN = 0.01  # disk margins (alpha) this close at every frequency: one curve


def db(x) -> np.ndarray:
    """``20 log10 |x|``."""
    return 20.0 * np.log10(np.maximum(np.abs(x), 1e-300))


def style(i: int) -> dict:
    """Colour and dash of the i-th curve: distinct in both, so overlapping curves stay visible."""
    return {"color": f"C{i % 10}", "ls": _DASHES[i % len(_DASHES)], "lw": 1.4}


def finish(fig, axes, path, *, legend: str = "inside", fontsize: int = 8,
           legend_x: float = 1.01) -> Path:
    """The one figure epilogue: grid, legend (inside or outside the axes), layout, save, close.

    The PNG is written atomically (qdesign.core.io) with the umask's permissions.
    """
    axes = np.atleast_1d(axes).ravel()
    for ax in axes:
        for axis in (ax.xaxis, ax.yaxis):
            if axis.get_scale() == "log":
                plain_log_labels(axis)
    # the layout first, the legends after: an outside legend then widens the saved canvas
    # (bbox_inches="tight") instead of squeezing the axes
    fig.tight_layout()
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        handles, _ = ax.get_legend_handles_labels()
        if not handles:
            continue
        if legend == "outside":
            ax.legend(fontsize=fontsize, loc="upper left", bbox_to_anchor=(legend_x, 1.0),
                      borderaxespad=0.0)
        else:
            ax.legend(fontsize=fontsize, loc="best")
    buf = io.BytesIO()
    fig.savefig(buf, dpi=120, format="png", bbox_inches="tight")  # legends outside the axes
    plt.close(fig)
    return write_bytes(Path(path), buf.getvalue())


@functools.cache
def _plain_log_formatter():
    """The class of a ``LogFormatter`` writing its labels as plain numbers (0.01, 1, 100)."""

    class PlainLogFormatter(plt.LogFormatter):
        # which ticks get a label stays the LogFormatter's (decades; the minor ticks of an
        # axis spanning few decades), only how it is written changes
        def __call__(self, x, pos=None):
            return f"{x:g}" if super().__call__(x, pos) else ""

    return PlainLogFormatter


def plain_log_labels(axis) -> None:
    """Label a log axis with plain numbers (0.01, 0.1, 1, 10 Hz), not powers of ten.

    matplotlib's default writes each label as mathtext (``$10^{2}$``), whose parse
    (pyparsing) and layout are a third of a Bode figure's drawing time: measured on the
    comparison's figures, 1.0 s a figure against 0.7 s with plain labels. The same ticks are
    labelled as before.
    """
    cls = _plain_log_formatter()  # the formatters LogScale sets, as LogScale sets them
    axis.set_major_formatter(cls())
    axis.set_minor_formatter(cls(labelOnlyBase=False))


def _poles(sys) -> np.ndarray:
    """Poles of a system (python-control)."""
    return np.atleast_1d(ct.poles(sys))


def q_bounds_data(problem, designs, labels=None) -> dict:
    """What :func:`plot_q_bounds` draws, as data (the tests read it, not pixels).

    Returns ``{"f_hz", "curves": [(names, w_rad_s, |Q| dB, |1-Q| dB)], "bounds": [(gamma,
    names, outlier, gamma/|W_MD| dB, gamma/|W_PD| dB)], "ylim": ((lo, hi), (lo, hi))}``.
    Designs whose ``|Q|`` and ``|1 - Q|`` coincide within :data:`COINCIDE_DB` on the whole grid are
    one curve; eq. (35) values 0.1% apart share one bound. A bound more than
    :data:`OUTLIER_RATIO` times the lowest (a design judged by another objective) is drawn but
    marked an outlier and does not set the scale.
    """
    designs = designs if isinstance(designs, (list, tuple)) else [designs]
    labels = labels or [d.method for d in designs]
    lo, hi = band_rad_s(problem, margin_decades=1.0)
    # up to two decades further where a design's Q rolls off beyond the band (a Nehari Q's
    # fast poles): a curve cut off flat would hide where its bandwidth ends
    fast = [np.max(np.abs(_poles(d.Q))) for d in designs if d.Q is not None
            and not d.Q.isdtime(strict=True) and d.Q.nstates]
    hi = min(max([hi] + [3.0 * w for w in fast]), 100.0 * hi)
    if problem.loop_dt_s is not None:  # the loop's sample time bounds what a Q can do there
        hi = min(hi, np.pi / problem.loop_dt_s)
    omega = log_grid(lo, hi, 1500)
    wpd, wmd = freqresp(problem.W_PD, omega), freqresp(problem.W_MD, omega)
    bounds = []  # [gamma, [names]] with gammas 0.1% apart
    drawn = []  # [[names], q_db, one_minus_q_db, w, short names]
    for d, name_i in zip(designs, labels):
        if d.Q is None:
            continue
        w = omega if not d.Q.isdtime(strict=True) else omega[omega < np.pi / d.Q.dt]
        q = freqresp(d.Q, w)
        g = d.constraints.get("eq35", d.verified_gamma)
        tag = "" if d.certified else ", grid value"
        pole = ""
        if d.Q.nstates and not d.Q.isdtime(strict=True):
            pole = f", fastest pole {np.max(np.abs(_poles(d.Q))) / (2 * np.pi):.2g} Hz"
        part = f"{name_i} (order {d.order}{pole}{tag})"
        short = f"{name_i} (order {d.order}{tag})"
        same_curve = next((c for c in drawn if c[3].size == w.size
                           and np.max(np.abs(c[1] - db(q))) < COINCIDE_DB
                           and np.max(np.abs(c[2] - db(1 - q))) < COINCIDE_DB), None)
        if same_curve is None:
            drawn.append([[part], db(q), db(1 - q), w, [short]])
        else:
            same_curve[4].append(short)  # a group names its members, their poles left out
            same_curve[0] = same_curve[4]
        same = next((b for b in bounds if abs(b[0] / g - 1) <= 1e-3), None)
        if same is None:
            bounds.append([g, [name_i]])
        else:
            same[1].append(name_i)
    g_min = min([g for g, _ in bounds] + [np.inf])
    out_bounds = [(g, names, bool(g > OUTLIER_RATIO * g_min), db(g / wmd), db(g / wpd))
                  for g, names in bounds]
    ylim = []
    for k, floor in ((0, -120.0), (1, -80.0)):
        vals = [c[1 + k] for c in drawn] + [b[3 + k] for b in out_bounds if not b[2]]
        vals = np.concatenate([v[np.isfinite(v)] for v in vals]) if vals else np.zeros(1)
        ylim.append((max(float(vals.min()) - 5.0, floor), float(vals.max()) + 5.0))
    # the small-gain bound of each measurement, |Q| <= 1/|Delta_i| at its points (eq. (17))
    small_gain = {m.name: (m.freq_hz, db(1.0 / np.maximum(np.abs(
        m.response / freqresp(problem.plant, m.omega_rad_s) - 1), 1e-300)))
        for m in problem.measurements}
    return {"f_hz": omega / (2 * np.pi), "curves": [(c[0], c[3], c[1], c[2]) for c in drawn],
            "bounds": out_bounds, "ylim": tuple(ylim), "small_gain": small_gain}


def measured_data(problem, band_hz=None) -> dict:
    """What :func:`plot_measured` draws, as data: each measurement beside ``P_n``.

    Returns ``{"band_hz", "nyquist_hz", "measured": {name: (f_hz, response)}, "model":
    (f_hz, P_n), "delta": {name: (f_hz, |Delta|)}, "delta_sampled": {name: (f_hz,
    |Delta_d|)}, "reach": {name: fraction of Nyquist}, "w_md": (f_hz, |W_MD|),
    "w_md_beyond": [(f_hz, |W_MD|), ...]}``, with ``Delta = P_meas / P_n - 1`` at the
    measured points, ``Delta_d`` the sampled loop's
    (:func:`qdesign.problem.costs.sampled_model_error`,
    at the points below Nyquist, when the problem has a loop) and the model on a grid over the
    measured band; ``w_md_beyond`` is the weight a decade below the data and above it (to
    Nyquist with a loop, else a decade): where nothing was measured, what the design holds
    there is the weight's shape alone.
    """
    ms = problem.measurements
    lo = min(m.omega_rad_s[0] for m in ms)
    hi = max(m.omega_rad_s[-1] for m in ms)
    w = log_grid(lo, hi, 800)
    dt = problem.loop_dt_s
    sampled, reach = {}, {}
    if dt is not None:  # what a design in z holds: the sampled loop's error at the points
        for m in ms:
            keep = m.omega_rad_s <= np.pi / dt
            _, dd = sampled_model_error(problem, m, dt)
            sampled[m.name] = (m.freq_hz[keep], np.abs(dd[keep]))
            reach[m.name] = float(m.omega_rad_s[keep].max() * dt / np.pi) if np.any(keep) \
                else 0.0
    return {"band_hz": band_hz, "nyquist_hz": None if dt is None else 0.5 / dt,
            "delta_sampled": sampled, "reach": reach,
            "measured": {m.name: (m.freq_hz, m.response) for m in ms},
            "model": (w / (2 * np.pi), freqresp(problem.plant, w)),
            "delta": {m.name: (m.freq_hz, np.abs(m.response / freqresp(problem.plant,
                                                                        m.omega_rad_s) - 1))
                      for m in ms},
            "w_md": (w / (2 * np.pi), np.abs(freqresp(problem.W_MD, w))),
            "w_md_beyond": [(x / (2 * np.pi), np.abs(freqresp(problem.W_MD, x)))
                            for x in (log_grid(lo / 10, lo, 100),
                                      log_grid(hi, np.pi / dt if dt and np.pi / dt > hi
                                               else 10 * hi, 100))]}


def plot_measured(problem, out_dir, *, name: str = "measured.png", band_hz=None) -> Path:
    """The measured responses beside ``P_n`` and ``|Delta_i|`` against ``|W_MD|``.

    Bode (Hz, dB, degrees) of the data the problem's ``[[measurements]]`` hold; the errors
    and the weight in dB.

    ``band_hz`` (the band ``P_n`` was fitted in, :func:`qdesign.problem.fit.nominal`) is shaded.
    """
    data = measured_data(problem, band_hz)
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    fm, pm = data["model"]
    for j, (mname, (f, resp)) in enumerate(data["measured"].items()):
        c = f"C{(j + 1) % 10}"
        axes[0].semilogx(f, db(resp), ".", color=c, ms=4, label=f"measured: {mname}")
        axes[1].semilogx(f, np.degrees(np.unwrap(np.angle(resp))), ".", color=c, ms=4,
                         label=f"measured: {mname}")
        fd, dd = data["delta"][mname]
        axes[2].semilogx(fd, db(dd), ".", color=c, ms=4, label=f"|Delta|, {mname}")
    axes[0].semilogx(fm, db(pm), color="C0", lw=1.4, label="P_n (model)")
    axes[1].semilogx(fm, np.degrees(np.unwrap(np.angle(pm))), color="C0", lw=1.4,
                     label="P_n (model)")
    axes[2].semilogx(*[data["w_md"][0], db(data["w_md"][1])], color="k", lw=1.4,
                     label="|W_MD| (must lie above every |Delta|)")
    for j, (f, mag) in enumerate(data["w_md_beyond"]):
        axes[2].semilogx(f, db(mag), color="k", lw=1.0, ls=":",
                         label="|W_MD| beyond the data (its shape alone: nothing measured)"
                         if j == 0 else None)
    for j, (mname, (f, dd)) in enumerate(data["delta_sampled"].items()):
        axes[2].semilogx(f, db(dd), "x", color=f"C{(j + 1) % 10}", ms=3,
                         label=f"|Delta_d|, {mname}: in the sampled loop (ZOH, delays)")
    nyq = data["nyquist_hz"]
    if nyq is not None:
        last = max((f[-1] for f, _ in data["delta_sampled"].values() if f.size), default=None)
        reach = min(data["reach"].values(), default=0.0)
        for ax in axes:
            ax.axvline(nyq, color="k", ls="--", lw=0.9,
                       label=f"Nyquist {nyq:.4g} Hz" if ax is axes[0] else None)
            if last is not None and last < nyq:
                ax.axvspan(last, nyq, color="C3", alpha=0.08, lw=0, label=(
                    f"not measured (data reach {reach:.0%} of Nyquist): P_n assumed"
                    if ax is axes[0] else None))
    if band_hz is not None:
        for ax in axes:
            ax.axvspan(*band_hz, color="0.85", alpha=0.5, lw=0,
                       label="band P_n is fitted in" if ax is axes[0] else None)
    axes[0].set_ylabel("|P| (dB)")
    axes[1].set_ylabel("phase of P (deg)")
    axes[2].set_ylabel("|Delta| = |P_meas/P_n - 1| (dB)")
    axes[2].set_xlabel("frequency (Hz)")
    axes[0].set_title(f"Measured responses against the nominal model, problem "
                      f"'{problem.name}'", fontsize=10)
    return finish(fig, axes, Path(out_dir) / name, legend="outside")


def plot_q_bounds(problem, designs, out_dir, *, name: str = "q_bounds.png",
                  labels=None) -> Path:
    """``|Q|`` and ``|1 - Q|`` in dB against Hz with the bounds ``gamma/|W_MD|``, ``gamma/|W_PD|``.

    The analogue of the paper's Figs. 10-11 for the Q filter: a design with cost gamma has
    ``|Q| <= gamma / |W_MD|`` and ``|1 - Q| <= gamma / |W_PD|`` at every frequency (eq. (35)).
    Designs whose eq. (35) values agree to 0.1% share one bound curve (thin, grey), labelled
    with their names; a value that is not certified is labelled "grid value"; an outlier's
    bound is marked and does not set the scale (:func:`q_bounds_data`).
    """
    data = q_bounds_data(problem, designs, labels)
    fig, axes = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    for i, (parts, w, qd_db, omq_db) in enumerate(data["curves"]):
        st = style(i)
        label = " = ".join(parts)
        axes[0].semilogx(w / (2 * np.pi), qd_db, **st, label=f"|Q|, {label}")
        axes[1].semilogx(w / (2 * np.pi), omq_db, **st, label=f"|1-Q|, {label}")
    nb = len(data["bounds"])
    for j, (g, names, outlier, b_q, b_omq) in enumerate(data["bounds"]):
        grey = {"color": f"{0.2 + 0.5 * j / max(nb - 1, 1):.2f}", "lw": 0.9,
                "ls": (0, (1, 1.5))}
        who = ", ".join(names) + ("; an outlier, off the scale" if outlier else "")
        axes[0].semilogx(data["f_hz"], b_q, **grey,
                         label=f"gamma/|W_MD|, gamma = {g:.5g} ({who})")
        axes[1].semilogx(data["f_hz"], b_omq, **grey,
                         label=f"gamma/|W_PD|, gamma = {g:.5g} ({who})")
    for j, (mname, (f, bound)) in enumerate(data["small_gain"].items()):
        keep = f <= data["f_hz"][-1]
        axes[0].semilogx(f[keep], bound[keep], "v", ms=3, color=f"C{(j + 6) % 10}",
                         label=f"1/|Delta|, {mname} (|Q| must stay below, eq. (17))")
    axes[0].set_ylabel("|Q| (dB)")
    axes[0].set_title(f"Q filter against the eq. (35) bounds, problem '{problem.name}'")
    axes[1].set_ylabel("|1 - Q| (dB)")
    axes[1].set_xlabel("frequency (Hz)")
    for ax, lim in zip(axes, data["ylim"]):
        ax.set_ylim(*lim)
    return finish(fig, axes, Path(out_dir) / name,
                  legend="outside" if len(data["curves"]) > 1 else "inside", fontsize=7)


def group_traces(traces, rel_tol: float = COINCIDE_TRACE) -> list:
    """Time traces that coincide, merged: ``[(names, texts, t, y), ...]``.

    ``traces`` is ``[(name, text, t, y)]`` on one time axis; a trace within ``rel_tol`` of
    the panel's largest ``|y|`` of a group's first trace, at every sample, joins that group
    (drawn once, named together, each member's text kept).
    """
    scale = max([float(np.max(np.abs(y))) for *_, y in traces if len(y)] + [1e-300])
    groups = []
    for name, text, t, y in traces:
        g = next((g for g in groups if g[3].shape == y.shape
                  and np.max(np.abs(g[3] - y)) <= rel_tol * scale), None)
        if g is None:
            groups.append([[name], [text], t, y])
        else:
            g[0].append(name)
            g[1].append(text)
    return [tuple(g) for g in groups]


def _grouped_curves(traces) -> dict:
    """``{"curves": [(label, t, y)], "styles": [i]}`` of a panel's traces, grouped.

    A group's style is its first member's place among the panel's traces, which every panel
    lists in the same order: a design keeps its colour and dash from panel to panel however
    the others group (the 3 Hz panel's groups used to take the 0.5 Hz panel's styles).
    """
    names = [name for name, *_ in traces]
    groups = group_traces(traces)
    return {"curves": [(_group_label(n, x), t, y) for n, x, t, y in groups],
            "styles": [names.index(n[0]) for n, *_ in groups]}


def _group_label(names, texts) -> str:
    """One legend entry for a group: ``DOBC (a = b): text`` (distinct texts joined by /)."""
    heads = {n.split(" (", 1)[0] for n in names}
    if len(names) > 1 and len(heads) == 1 and all(" (" in n and n.endswith(")") for n in names):
        who = f"{heads.pop()} ({' = '.join(n.split(' (', 1)[1][:-1] for n in names)})"
    else:
        who = " = ".join(names)
    return f"{who}: {' / '.join(dict.fromkeys(texts))}"


# a legend entry is wrapped at this many characters: a long grouped label otherwise widens
# the saved canvas (bbox_inches="tight") to thousands of pixels
LEGEND_WRAP = 48
# the widest canvas a time-response figure may have, pixels at its dpi (tests hold it)
MAX_FIGURE_WIDTH_PX = 1800


def _wrapped_label(label: str) -> str:
    return "\n".join(textwrap.wrap(label, LEGEND_WRAP, break_on_hyphens=False)) or label


def _trace_panel(ax, reference, reference_label, curves, ref_unit="", styles=None):
    """One time panel: two quantities, two axes.

    Each (grouped) output curve on the left axis, in its style (``styles``, the same design
    the same style in every panel), the disturbance on its own right axis (grey), labelled
    with its unit.
    """
    styles = styles or list(range(len(curves)))
    for j, (label, t, y) in zip(styles, curves):
        ax.plot(t, y, **style(j), label=_wrapped_label(label))
    twin = ax.twinx()
    twin.plot(*reference, color="0.6", lw=1, label=reference_label)
    twin.set_ylabel(f"{reference_label}{f' ({ref_unit})' if ref_unit else ''}", color="0.45",
                    fontsize=8)
    twin.tick_params(axis="y", colors="0.45", labelsize=7)
    return twin


def pod_panels(results, periods: float = 3.0) -> list:
    """What :func:`plot_time_responses` draws, as data: one panel per disturbance frequency.

    Each panel holds the last ``periods`` periods of every run (steady state), time before
    the end of the run, with the base rate; runs that coincide within
    :data:`COINCIDE_TRACE` of the largest rate are one curve named together
    (:func:`group_traces`). Returns ``[{"freq_hz", "amplitude", "base": (t, rate),
    "curves": [(label, t, rate)]}]``.
    """
    panels = []
    for f in sorted({r.freq_hz for r in results}):
        rs = [r for r in results if r.freq_hz == f]
        span = periods / f
        traces = []
        for r in rs:
            sel = r.t_s >= r.t_s[-1] - span
            traces.append((r.controller, f"{r.value:.1f} dB", r.t_s[sel] - r.t_s[-1], r.y[sel]))
        sel = rs[0].t_s >= rs[0].t_s[-1] - span
        panels.append({"freq_hz": f, "amplitude": rs[0].disturbance.amplitude,
                       "base": (rs[0].t_s[sel] - rs[0].t_s[-1], rs[0].d[sel]),
                       **_grouped_curves(traces)})
    return panels


def plot_time_responses(results, out_dir, *, name: str = "time_responses.png",
                        periods: float = 3.0, unit: str = "deg/s",
                        what: str = "azimuth rate") -> Path:
    """Output against time for each controller and frequency (Fig. 14 analogue, pod runs).

    Steady state, the last ``periods`` periods of each run (:func:`pod_panels`); runs that
    coincide are drawn once and named together.
    """
    panels = pod_panels(results, periods)
    fig, axes = plt.subplots(len(panels), 1, figsize=(10, 3.0 * len(panels)), squeeze=False)
    for ax, pan in zip(axes[:, 0], panels):
        _trace_panel(ax, pan["base"], "base rate", pan["curves"], unit, pan.get("styles"))
        ax.set_title(f"{what} in steady state against a {pan['freq_hz']:g} Hz base rotation "
                     f"of {pan['amplitude']:g} {unit}", fontsize=10)
        ax.set_ylabel(f"{what} ({unit})")
        ax.set_xlabel("time before the end of the run (s)")
    # the legend clear of the disturbance's own axis on the right
    return finish(fig, axes, Path(out_dir) / name, legend="outside", fontsize=7, legend_x=1.1)


def runs_panels(runs, periods: float = 3.0) -> list:
    """What :func:`plot_runs` draws, as data: one panel per disturbance.

    A sinusoid's panel holds the last ``periods`` periods of every run (in steady state,
    time before the end of the run); a step's panel every run from the step's onset (time
    after the step, t = 0 at the onset) over the shortest run's length, with its peak and
    recovery time. Runs that coincide within :data:`COINCIDE_TRACE` of the panel's largest
    output are one curve named together (:func:`group_traces`). Returns ``[{"key", "kind",
    "x_label", "disturbance": (t, d), "curves": [(label, t, y)]}]``.
    """
    panels = []
    for key in dict.fromkeys(r.disturbance.label for r in runs):
        rs = [r for r in runs if r.disturbance.label == key]
        d = rs[0].disturbance
        curves = []
        if d.kind == "sine":
            span = periods / d.freq_hz
            sel = rs[0].t_s >= rs[0].t_s[-1] - span
            dist = (rs[0].t_s[sel] - rs[0].t_s[-1], rs[0].d[sel])
            for r in rs:
                sel = r.t_s >= r.t_s[-1] - span
                curves.append((f"{r.controller} on {r.plant}", f"{r.value:.1f} dB",
                               r.t_s[sel] - r.t_s[-1], r.y[sel]))
            x_label = "time before the end of the run (s)"
        else:
            # the window fitted to the action: twice the slowest recovery (or five peak
            # times where a run does not recover), within the shortest run
            run_span = min(r.t_s[-1] - r.t_s[0] for r in rs)
            recs = [r.info.get("step_recovery_time_s") for r in rs]
            peaks = [r.info.get("step_peak_time_s") or 0.0 for r in rs]
            action = max([2.0 * x for x in recs if x] + [5.0 * x for x in peaks if x]
                         + [0.0])
            span = min(run_span, action) if action > 0 else run_span
            sel = rs[0].t_s - rs[0].t_s[0] <= span
            dist = (rs[0].t_s[sel] - rs[0].t_s[0], rs[0].d[sel])
            for r in rs:
                sel = r.t_s - r.t_s[0] <= span
                rec = r.info.get("step_recovery_time_s")
                rec = "not within the run" if rec is None else f"{rec:.3g} s"
                curves.append((f"{r.controller} on {r.plant}",
                               f"peak {r.info.get('step_peak', float('nan')):.3g}, "
                               f"recovered {rec}", r.t_s[sel] - r.t_s[0], r.y[sel]))
            x_label = "time after the step (s)"
        panels.append({"key": key, "kind": d.kind, "x_label": x_label, "at": d.at,
                       "amplitude": d.amplitude, "disturbance": dist,
                       **_grouped_curves(curves)})
    return panels


def plot_runs(runs, out_dir, *, name: str = "time_responses.png", periods: float = 3.0,
              step_spec=None) -> Path:
    """Output against time of sampled-loop runs (:class:`qdesign.sim.record.Run`).

    One panel per disturbance (:func:`runs_panels`): sinusoids in steady state, steps from
    their onset with each run's peak and recovery time (to 2% of its peak deviation).
    ``step_spec`` (a ``[specs.step]``): its band drawn on a step panel of the same place
    and size (:func:`draw_step_envelope`).
    """
    panels = runs_panels(runs, periods)
    fig, axes = plt.subplots(len(panels), 1, figsize=(10, 3.0 * len(panels)), squeeze=False)
    units = {r.units for r in runs if r.units}
    unit = f" ({units.pop()})" if len(units) == 1 else " (problem units)"
    for ax, pan in zip(axes[:, 0], panels):
        _trace_panel(ax, pan["disturbance"], "disturbance", pan["curves"],
                     styles=pan.get("styles"))
        ax.set_title(f"disturbance: {pan['key']}, amplitude {pan['amplitude']:g}", fontsize=10)
        if step_spec is not None and pan["kind"] == "step" and pan["curves"] and \
                step_spec.at == pan["at"] and step_spec.amplitude == pan["amplitude"]:
            t_end = max(t[-1] for _, t, _ in pan["curves"])
            draw_step_envelope(ax, step_spec, t_end, first_sign(pan["curves"][0][2]))
        ax.set_ylabel(f"plant output{unit}")
        ax.set_xlabel(pan["x_label"])
    # the legend clear of the disturbance's own axis on the right
    return finish(fig, axes, Path(out_dir) / name, legend="outside", fontsize=7, legend_x=1.1)


def plot_suppression(sweep: dict, out_dir, *, name: str = "suppression.png",
                     extra: dict | None = None) -> Path:
    """Suppression in dB against Hz per controller, simulated and linear (Fig. 13 analogue).

    ``extra`` maps labels to ``(freqs_hz, dB)`` curves drawn dotted.
    """
    fig, ax = plt.subplots(figsize=(9, 5))
    f = sweep["freqs_hz"]
    for i, (c, vals) in enumerate(sweep["sim"].items()):
        st = style(i)
        ax.semilogx(f, vals, "o", color=st["color"], label=f"{c} (simulated)")
        if c in sweep.get("linear", {}):
            ax.semilogx(f, sweep["linear"][c], **st, label=f"{c} (linear)")
    for label, (fx, vals) in (extra or {}).items():
        ax.semilogx(fx, vals, ":", label=label)
    ax.set_xlabel("disturbance frequency (Hz)")
    ax.set_ylabel("suppression |omega_az| / |base rate| (dB)")
    ax.set_title("Disturbance suppression of the azimuth axis")
    return finish(fig, ax, Path(out_dir) / name, legend="outside")


def plot_coupling(couplings, out_dir, *, name: str = "coupling.png") -> Path:
    """Cross-coupling of the axes in dB against Hz (Figs. 8-9 analogue), with the -25 dB line."""
    fig, axes = plt.subplots(1, len(couplings), figsize=(5 * len(couplings), 4), squeeze=False)
    for ax, c in zip(axes[0], couplings):
        other = "azimuth" if c["driven"] == "el" else "elevation"
        driven = "elevation" if c["driven"] == "el" else "azimuth"
        ax.semilogx(c["freqs_hz"], c["coupling_db"], "o-", label=f"{other} / {driven}")
        ax.axhline(-25.0, color="r", ls="--", label="-25 dB (paper)")
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("coupling (dB)")
        ax.set_title(f"cross-coupling into the {other} axis")
    return finish(fig, axes, Path(out_dir) / name)


def group_curves(curves: dict, tol_db: float = COINCIDE_DB) -> list:
    """``[(labels, curve), ...]``: curves (in dB) within ``tol_db`` of a group's first, merged."""
    groups = []
    for label, c in curves.items():
        for g in groups:
            if np.max(np.abs(g[1] - c)) < tol_db:
                g[0].append(label)
                break
        else:
            groups.append([[label], c])
    return [(labels, c) for labels, c in groups]


def s_clo_data(problem, comparison) -> dict:
    """What :func:`plot_s_clo` draws, as data (the tests read it, not pixels).

    The frequency grid (Hz, to Nyquist), the baseline, the grouped linear |S_clo| curves (dB)
    and the simulated rejection markers: each design's simulated output over the simulated
    output of the loop without the DOB (dB, ``simulated_rejection_db``).
    """
    nyq_hz = 0.5 / problem.dt_s
    f = np.logspace(np.log10(min(comparison.freqs_hz) / 10), np.log10(nyq_hz), 600)
    w = 2 * np.pi * f
    L = freqresp(problem.L, w)
    curves, sims = {}, {}
    for label, d in comparison.designs.items():
        row = next(r for r in comparison.rows if r["method"] == label)
        if d.Q is None or row["status"] not in ("optimal", "optimal_inaccurate"):
            continue
        curves[label] = db((1 - freqresp(d.Q, w)) / (1 + L))
        if row.get("simulated_rejection_db"):
            sims[label] = {float(k): v for k, v in row["simulated_rejection_db"].items()}
    return {"f_hz": f, "nyquist_hz": nyq_hz, "baseline": db(1 / (1 + L)),
            "groups": group_curves(curves), "simulated": sims}


def plot_s_clo(problem, comparison, out_dir, *, name: str = "s_clo.png") -> Path:
    """The closed loop's rejection with each DOB: linear ``|S_clo|`` above, simulated below.

    Top: the linear ``|S_clo| = |1 - Q| / |1 + L|`` (eq. (24)) of each design against
    ``|1 / (1 + L)|`` without the DOB, to Nyquist; designs within :data:`COINCIDE_DB` of each
    other are one curve, named together. Bottom: the simulated rejection, the output with the
    DOB over the output of the loop without it in the simulated runs (which for a pod also
    carry the base coupling and friction), one marker per design and frequency: 0 dB is the
    loop without the DOB, lower is better.
    """
    data = s_clo_data(problem, comparison)
    f = data["f_hz"]
    sim = bool(data["simulated"])
    fig, axes = plt.subplots(2 if sim else 1, 1, figsize=(9, 7 if sim else 4.6), sharex=True,
                             squeeze=False)
    ax = axes[0, 0]
    ax.semilogx(f, data["baseline"], "k-", lw=1.8, label="no DOB: |1/(1+L)|")
    colour = {}
    for i, (labels, c) in enumerate(data["groups"]):
        st = style(i)
        ax.semilogx(f, c, **st, label=" = ".join(labels))
        colour.update({lb: st["color"] for lb in labels})
    ax.set_ylabel("|S_clo| (dB),\nlinear model")
    ax.set_title(f"Rejection with the DOB, problem '{problem.name}' (to Nyquist, "
                 f"{data['nyquist_hz']:g} Hz)", fontsize=10)
    axs = [ax]
    if sim:
        ax2 = axes[1, 0]
        ax2.axhline(0.0, color="k", lw=1.8, label="no DOB (0 dB)")
        # one marker set per group of coinciding designs whose simulations agree as well
        sets = []
        for labels, _ in data["groups"]:
            members = [lb for lb in labels if lb in data["simulated"]]
            while members:
                first = data["simulated"][members[0]]
                same = [lb for lb in members if all(abs(data["simulated"][lb][x] - v)
                                                    < COINCIDE_DB for x, v in first.items())]
                sets.append((same, first))
                members = [lb for lb in members if lb not in same]
        n = max(1, len(sets))
        for k, (labels, pts) in enumerate(sets):
            x = np.array(list(pts)) * 10 ** (0.03 * (k - (n - 1) / 2))  # side by side
            ax2.semilogx(x, list(pts.values()), "o", color=colour.get(labels[0], "C0"),
                         label=" = ".join(labels))
        ax2.set_ylabel("rejection vs no DOB (dB),\nsimulated")
        axs.append(ax2)
    axs[-1].set_xlabel("frequency (Hz)")
    return finish(fig, axs, Path(out_dir) / name, legend="outside", fontsize=7)


def plot_margins(problem, comparison, out_dir, *, name: str = "margins.png") -> Path:
    """Disk margin against frequency of each loop; with data, the measured loops' Nyquist.

    Left: the disk margin (skew 0, :mod:`qdesign.loop.margins`) of the sampled nominal loop of each
    design and of the loop without DOB, against frequency up to Nyquist (lines), and at the
    measured points (markers). Right, when the problem has measurements: the measured loops
    ``L`` with the DOB near -1, and the boundaries ``|1/(1 + L) - 1/2| = 1/alpha`` of the
    critical disks for disk margins 0.5 and 1 (a loop whose points stay outside the disk of
    ``alpha`` has at least that disk margin there).
    """
    T = problem.dt_s
    data = bool(problem.measurements)
    fig, axes = plt.subplots(2 if data else 1, 1, figsize=(10, 9.5 if data else 4.8),
                             squeeze=False)
    axd = axes[0, 0]
    loops = [(f"{problem.controller_name}, no DOB", make_controller("C", problem, T))]
    for label, d in comparison.designs.items():
        row = next(r for r in comparison.rows if r["method"] == label)
        if d.Q is None or row["status"] not in ("optimal", "optimal_inaccurate"):
            continue
        loops.append((label, make_controller("C+dobc", problem, T, Q=d)))
    # loops whose disk margin agrees within COINCIDE_MARGIN at every frequency and every
    # measured point: drawn once, named together
    groups = []  # [[labels], margins]
    for label, c in loops:
        m = loop_margins(problem, c, curves=True)
        curves = [m["nominal"].get("_curve", (None, np.zeros(0)))[1]] + [
            rec["_curve"][1] for rec in m["data"].values() if "_curve" in rec]
        g = next((g for g in groups if len(g[2]) == len(curves) and all(
            a.shape == b.shape and (a.size == 0 or np.nanmax(np.abs(a - b)) < COINCIDE_MARGIN)
            for a, b in zip(g[2], curves))), None) if groups else None
        if g is None or label == loops[0][0]:
            groups.append([[label], m, curves])
        else:
            g[0].append(label)
    for i, (labels, m, _) in enumerate(groups):
        st = {"color": "k", "ls": "-", "lw": 1.8} if i == 0 else style(i - 1)
        label = " = ".join(labels)
        nom = m["nominal"]
        if "_curve" in nom:
            w, a = nom["_curve"]
            axd.semilogx(w / (2 * np.pi), a, **st, label=f"{label} (min {nom['disk_margin']:.3g})")
        for mname, rec in m["data"].items():
            if "_curve" in rec:
                w, a = rec["_curve"]
                axd.semilogx(w / (2 * np.pi), a, "o", ms=3, color=st["color"],
                             label=f"{label}, data {mname}")
        if data and i:
            ax = axes[1, 0]
            for mname, rec in m["data"].items():
                if "_nyquist" in rec:
                    _, lv = rec["_nyquist"]
                    ax.plot(lv.real, lv.imag, ".-", ms=3, lw=0.8, color=st["color"],
                            label=f"{label}: {mname}")
    axd.set_xlabel("frequency (Hz)")
    axd.set_ylabel("disk margin alpha (skew 0)")
    axd.set_title("Disk margin, sampled loop" + (" (model: lines, data: markers)" if data else ""),
                  fontsize=10)
    axd.set_ylim(0, 2.5)
    axd.axvline(0.5 / T, color="0.6", lw=0.8, ls=":")
    ax_list = [axd]
    if data:
        ax = axes[1, 0]
        th = np.linspace(0, 2 * np.pi, 400)
        for alpha, ls in ((0.5, "--"), (1.0, ":")):  # |1/(1+L) - 1/2| = 1/alpha
            s = 0.5 + np.exp(1j * th) / alpha
            lv = 1 / s - 1
            ax.plot(lv.real, lv.imag, color="0.5", ls=ls, lw=0.8,
                    label=f"disk margin {alpha:g} boundary")
        ax.plot([-1], [0], "k+", ms=10)
        ax.set_xlim(-3, 1)
        ax.set_ylim(-2, 2)
        ax.set_aspect("equal")
        ax.set_xlabel("Re L")
        ax.set_ylabel("Im L")
        ax.set_title("Measured loops with the DOB near -1", fontsize=10)
        ax_list.append(ax)
    return finish(fig, ax_list if len(ax_list) > 1 else axd, Path(out_dir) / name,
                  legend="outside", fontsize=7)


def plot_open_loop(problem, designs, out_dir, *, name: str = "open_loop.png",
                   approximation=None) -> Path:
    """Open loop C P_n and each design's pseudo open loop Q/(1-Q) (Fig. 12 analogue).

    Designs whose Q/(1-Q) agree within :data:`COINCIDE_DB` and 1 degree are one curve.
    """
    f = np.logspace(-2, np.log10(0.5 / problem.dt_s), 800)
    w = 2 * np.pi * f
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    L = freqresp(problem.L, w)
    a1.semilogx(f, db(L), "k", lw=1.8, label="C P_n")
    a2.semilogx(f, np.degrees(np.unwrap(np.angle(L))), "k", lw=1.8, label="C P_n")
    groups = []  # designs whose Q/(1-Q) agree within COINCIDE_DB and 1 degree: one curve
    for label, d in designs.items():
        if d.Q is None:
            continue
        q = freqresp(d.Q, w)
        mag, ph = db(q / (1 - q)), np.degrees(np.unwrap(np.angle(q / (1 - q))))
        g = next((g for g in groups if np.max(np.abs(g[1] - mag)) < COINCIDE_DB
                  and np.max(np.abs(g[2] - ph)) < 1.0), None)
        if g is None:
            groups.append([[label], mag, ph])
        else:
            g[0].append(label)
    for i, (labels, mag, ph) in enumerate(groups):
        label = " = ".join(labels)
        a1.semilogx(f, mag, **style(i), label=f"{label}: Q/(1-Q)")
        a2.semilogx(f, ph, **style(i), label=label)
    if approximation is not None:
        lab, sys = approximation
        a1.semilogx(f, db(freqresp(sys, w)), color="0.4", ls=(0, (1, 1)), label=lab)
    a1.axhline(0.0, color="0.5", lw=0.8)
    a1.set_ylabel("magnitude (dB)")
    a2.set_ylabel("phase (deg)")
    a2.set_xlabel("frequency (Hz)")
    a1.set_title("Open loop and pseudo open loops")
    return finish(fig, (a1, a2), Path(out_dir) / name, legend="outside")


def plot_weights(problem, out_dir, *, name: str = "fig10_11_weights.png") -> Path:
    """Figs. 10-11: ``|S|`` and ``|T|`` of the loop against ``1/|W_P|`` and ``1/|W_M|``."""
    f = np.logspace(-2, 3, 800)
    w = 2 * np.pi * f
    Lw = freqresp(problem.L, w)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    a1.semilogx(f, db(1 / (1 + Lw)), **style(0), label="|S| = |1/(1 + L)|")
    a1.semilogx(f, db(1 / freqresp(problem.weights["W_P"], w)), **style(1), label="1/|W_P|")
    a2.semilogx(f, db(Lw / (1 + Lw)), **style(0), label="|T|")
    a2.semilogx(f, db(1 / freqresp(problem.weights["W_M"], w)), **style(1), label="1/|W_M|")
    a1.set_ylabel("dB")
    a2.set_ylabel("dB")
    a2.set_xlabel("frequency (Hz)")
    a1.set_title("Figs. 10-11: closed-loop sensitivity and complementary sensitivity vs weights")
    return finish(fig, (a1, a2), Path(out_dir) / name)


def render(jobs) -> list[Path]:
    """Draw figures (zero-argument callables returning the path written), on every core.

    Drawing is single-threaded work, so the figures of one command are drawn by
    :func:`qdesign.core.parallel.fork_map`, the costliest first (a job's ``cost``, 1 unless
    set: the longest one started last is what the others wait for); the paths come back in
    the order of ``jobs``.
    """
    jobs = list(jobs)
    if len(jobs) > 1:
        load(plt)  # pyplot imported once, before the workers fork
    order = sorted(range(len(jobs)), key=lambda i: -getattr(jobs[i], "cost", 1.0))
    out = {order[j]: path for j, path in fork_map(lambda j: jobs[order[j]](), len(jobs))}
    return [out[i] for i in range(len(jobs))]


# a time-domain figure draws every sample of every run: on the paper's comparison 35500 points
# and 0.68 s, against 0.32-0.52 s for each frequency-domain one (3000-27000 points)
TIME_FIGURE_COST = 2.0


class _Job:
    """A figure to draw: ``fn(*args, **kwargs)`` writes ``path``."""

    cost = 1.0  # relative drawing time (render draws the costliest first)

    def __init__(self, path, fn, *args, **kwargs):
        self.path, self.fn, self.args, self.kwargs = Path(path), fn, args, kwargs

    def costing(self, cost: float) -> _Job:
        """Set the relative drawing time; the job itself is returned."""
        self.cost = float(cost)
        return self

    def __call__(self) -> Path:
        written = self.fn(*self.args, **self.kwargs)
        if Path(written) != self.path:
            raise RuntimeError(f"{self.fn.__name__} wrote {written}, not {self.path}")
        return written


def step_spec_data(problem, designs: dict) -> dict:
    """``{label: (t_s, y)}``: each design's step response of ``[specs.step]`` on P_n.

    At the samples of the loop that runs (:func:`qdesign.loop.timespec.step_certificate`), and
    the loop without the DOB under the controller's name, over three recovery times or past
    every design's worst sample, whichever is longer.
    """
    spec = problem.specs.step
    T = problem.dt_s
    n0 = int(np.ceil(3 * (spec.recovery_time_s or 0.05) / T))
    out = {problem.controller_name: step_certificate(
        build_loop(problem, make_controller("C", problem, T), dt=T), spec, n0)}
    for label, d in designs.items():
        try:
            dob = d.discretize(problem=problem)
            ctl = make_controller("C+dobc", problem, dob.dt, Q=dob)
            out[label] = step_certificate(build_loop(problem, ctl, dt=dob.dt), spec, n0)
        except ProblemError:
            continue
    # the window: three recovery times, and past every design's worst sample (a slow mode that
    # breaks the band late must show)
    n = n0
    for r in out.values():
        if "y" in r:
            worst = int(np.argmax(np.abs(r["y"]) / spec.bounds(r["t_s"])))
            n = max(n, min(int(1.2 * worst) + 10, r["y"].size))
    return {k: (r["t_s"][:n], r["y"][:n]) for k, r in out.items() if "y" in r}


def draw_step_envelope(ax, spec, t_end, s: float = 1.0, scale: float = 1.0) -> None:
    """The band of ``[specs.step]`` on ``ax`` up to ``t_end`` (time in s times ``scale``).

    ``|y| <= peak_max`` (``-undershoot_max <= s y <= peak_max`` with an undershoot bound, ``s``
    the sign of the response's first deviation), then ``|y| <= recovery_band`` from
    ``recovery_time_s`` on.
    """
    t_rec = (spec.recovery_time_s if spec.recovery_time_s is not None else np.inf) * scale
    upper = spec.peak_max
    lower = spec.peak_max if spec.undershoot_max is None else spec.undershoot_max
    if upper is not None:
        ax.hlines(s * upper, 0, min(t_rec, t_end), colors="k", lw=1.0, label="spec: peak")
        ax.hlines(-s * lower, 0, min(t_rec, t_end), colors="k", lw=1.0, ls=":",
                  label="spec: undershoot" if spec.undershoot_max is not None else None)
    if spec.recovery_band is not None and t_rec < t_end:
        band = spec.recovery_band
        ax.hlines([s * band, -s * min(band, lower if lower is not None else band)], t_rec, t_end,
                  colors="k", lw=1.0, ls="--", label="spec: recovery band")


def plot_step_spec(problem, designs: dict, out_dir) -> Path:
    """``step_specs.png``: the load step of ``[specs.step]`` on P_n with its envelope.

    Every design's sampled response (markers at the samples the spec is judged on) and the
    loop without the DOB; the envelope is the spec itself: ``|y| <= peak_max``, then
    ``|y| <= recovery_band`` from ``recovery_time_s`` on.
    """
    spec = problem.specs.step
    data = step_spec_data(problem, designs)
    fig, ax = plt.subplots(figsize=(8.0, 4.2))
    for i, (label, (t, y)) in enumerate(data.items()):
        ax.step(t * 1e3, y, where="post", label=label, **style(i))
    t_end = max(t[-1] for t, _ in data.values()) * 1e3
    draw_step_envelope(ax, spec, t_end, first_sign(next(iter(data.values()))[1]), scale=1e3)
    ax.set_xlabel("time after the step (ms)")
    ax.set_ylabel("plant output y")
    ax.set_title(f"{problem.name}: {spec.describe()} (sampled loop on P_n, at the samples)",
                 fontsize=9)
    return finish(fig, ax, Path(out_dir) / "step_specs.png", legend="outside")


def compare_figures(problem, result, out_dir) -> list[Path]:
    """The figures of ``qdesign compare`` for what the problem has (drawn by :func:`render`)."""
    out_dir = Path(out_dir)
    designs = {k: d for k, d in result.designs.items() if d.Q is not None}
    jobs = [_Job(out_dir / "q_bounds.png", plot_q_bounds, problem, list(designs.values()),
                 out_dir, labels=list(designs))]
    if problem.L is not None:
        jobs.append(_Job(out_dir / "open_loop.png", plot_open_loop, problem, designs, out_dir))
        jobs.append(_Job(out_dir / "s_clo.png", plot_s_clo, problem, result, out_dir))
    if problem.controller is not None:
        jobs.append(_Job(out_dir / "margins.png", plot_margins, problem, result, out_dir))
    if problem.measurements:
        jobs.append(_Job(out_dir / "measured.png", plot_measured, problem, out_dir))
    if problem.specs is not None and problem.specs.step is not None:
        jobs.append(_Job(out_dir / "step_specs.png", plot_step_spec, problem, designs, out_dir))
    if result.sim_runs:

        relabelled = labelled_runs(result.sim_runs, problem.controller_name)
        if problem.pod is not None:
            jobs.append(_Job(out_dir / "time_responses.png", plot_time_responses, relabelled,
                             out_dir).costing(TIME_FIGURE_COST))
        else:
            spec = problem.specs.step if problem.specs is not None else None
            jobs.append(_Job(out_dir / "time_responses.png", plot_runs,
                             [r for r in relabelled if r.plant == "nominal"], out_dir,
                             step_spec=spec).costing(TIME_FIGURE_COST))
            beyond = plants_runs(relabelled, problem.controller_name)
            if beyond:
                jobs.append(_Job(out_dir / "plants_responses.png", plot_runs, beyond, out_dir,
                                 name="plants_responses.png").costing(TIME_FIGURE_COST))
    return render(jobs)


def labelled_runs(sim_runs: dict, controller_name: str) -> list:
    """Every run of a comparison (``{label: runs}``), each named as the figures name it.

    The loop without the DOB keeps its controller's name; a design's runs are ``DOBC
    (<label>)``.
    """
    return [dataclasses.replace(r, controller=label if label == controller_name
                                else f"DOBC ({label})")
            for label, rs in sim_runs.items() for r in rs]


def plants_runs(runs, controller_name: str, default: str = "socp") -> list:
    """What ``plants_responses.png`` draws: two loops on every plant, or nothing.

    The loop without the DOB and the default design (``DOBC (socp)``, else the first design
    simulated) on every plant, when any plant beyond ``P_n`` was simulated.
    """
    if all(r.plant == "nominal" for r in runs):
        return []
    dobs = [r.controller for r in runs if r.controller != controller_name]
    pick = f"DOBC ({default})" if f"DOBC ({default})" in dobs else (dobs[0] if dobs else None)
    return [r for r in runs if r.controller in (controller_name, pick)]


def simulate_figures(problem, runs, out_dir, *, params=None, names=(), Q=None) -> list[Path]:
    """The figures of ``qdesign simulate --plot``."""
    if problem.pod is None:
        return [plot_runs(runs, out_dir)]

    out = [plot_time_responses(runs, out_dir)]
    out.append(plot_suppression(sweep_suppression(problem, params, names, Q=Q), out_dir))
    cpl = [cross_coupling(problem, params, driven="el"), cross_coupling(problem, params,
                                                                         driven="az")]
    out.append(plot_coupling(cpl, out_dir))
    return out
