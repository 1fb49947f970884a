"""Figures (matplotlib, Agg): Hz and dB on the axes, as people read them.

Kept out of the library core: the CLI and the scripts call these; the design routes do not.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from .grid import band_rad_s, log_grid
from .lti import freqresp

__all__ = ["plot_q_bounds", "save_figure"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def db(x) -> np.ndarray:
    """20 log10 |x|."""
    return 20.0 * np.log10(np.maximum(np.abs(x), 1e-300))


def save_figure(fig, path: Path) -> Path:
    """Write a figure atomically (a temporary file renamed into place)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=120)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def plot_q_bounds(problem, designs, out_dir, *, name: str = "q_bounds.png",
                  labels=None) -> Path:
    """|Q| and |1 - Q| in dB against Hz with the bounds gamma/|W_MD| and gamma/|W_PD|.

    The analogue of the paper's Figs. 10-11 for the Q filter: a design with cost gamma has
    ``|Q| <= gamma / |W_MD|`` and ``|1 - Q| <= gamma / |W_PD|`` at every frequency (eq. (35)).

    Parameters
    ----------
    problem : Problem
    designs : Design or list of Design
        Designs with a Q (continuous or discrete); each gets its own bound at its certified
        eq. (35) cost.
    labels : list of str, optional
        Legend names (default: each design's method).
    out_dir : path
        Existing directory for the PNG.
    name : str
        File name.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    plt = _plt()
    designs = designs if isinstance(designs, (list, tuple)) else [designs]
    lo, hi = band_rad_s(problem, margin_decades=1.0)
    omega = log_grid(lo, hi, 1500)
    f_hz = omega / (2 * np.pi)
    wpd = freqresp(problem.W_PD, omega)
    wmd = freqresp(problem.W_MD, omega)
    fig, axes = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    labels = labels or [d.method for d in designs]
    for i, (d, name_i) in enumerate(zip(designs, labels)):
        if d.Q is None:
            continue
        color = f"C{i}"
        w = omega
        if d.Q.isdtime(strict=True):
            w = omega[omega < np.pi / d.Q.dt]
        q = freqresp(d.Q, w)
        g = d.constraints.get("eq35", d.verified_gamma)
        label = f"{name_i} (order {d.order}, eq. 35 = {g:.4f})"
        axes[0].semilogx(w / (2 * np.pi), db(q), color=color, label=f"|Q|, {label}")
        axes[0].semilogx(f_hz, db(g / wmd), "--", color=color, lw=0.8,
                         label=f"gamma/|W_MD|, {name_i}")
        axes[1].semilogx(w / (2 * np.pi), db(1 - q), color=color, label=f"|1-Q|, {label}")
        axes[1].semilogx(f_hz, db(g / wpd), "--", color=color, lw=0.8,
                         label=f"gamma/|W_PD|, {name_i}")
    axes[0].set_ylabel("|Q| (dB)")
    axes[0].set_title(f"Q filter against the eq. (35) bounds, problem '{problem.name}'")
    axes[1].set_ylabel("|1 - Q| (dB)")
    axes[1].set_xlabel("frequency (Hz)")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="best", ncol=2 if len(designs) > 2 else 1)
    axes[0].set_ylim(bottom=max(axes[0].get_ylim()[0], -120))
    axes[1].set_ylim(bottom=max(axes[1].get_ylim()[0], -80))
    fig.tight_layout()
    path = save_figure(fig, Path(out_dir) / name)
    plt.close(fig)
    return path


CONTROLLER_STYLE = {"pid": ("C0", "PID"), "pid-i": ("C1", "PID-I"),
                    "zero-type": ("C2", "zero-type"), "zero-type+dobc": ("C3", "zero-type + DOBC")}


def plot_time_responses(results, out_dir, *, name: str = "time_responses.png",
                        periods: float = 3.0) -> Path:
    """Azimuth inertial rate against time for each controller and frequency (Fig. 14 analogue).

    Parameters
    ----------
    results : list of SimResult
    out_dir : path
    periods : float
        Periods of the disturbance shown, at the end of each run.
    """
    plt = _plt()
    freqs = sorted({r.freq_hz for r in results})
    fig, axes = plt.subplots(len(freqs), 1, figsize=(9, 3.0 * len(freqs)), squeeze=False)
    for ax, f in zip(axes[:, 0], freqs):
        rs = [r for r in results if r.freq_hz == f]
        t_end = rs[0].t_s[-1]
        t0 = t_end - periods / f
        base = rs[0]
        sel = base.t_s >= t0
        ax.plot(base.t_s[sel], base.base_deg_s[sel], color="0.6", lw=1, label="base rate")
        spare = iter(f"C{i}" for i in range(4, 10))
        for j, r in enumerate(rs):
            color, label = CONTROLLER_STYLE.get(r.controller, (None, r.controller))
            color = color or next(spare)
            # overlapping designs stay visible: a different dash for each curve
            ls = ("-", "--", ":", "-.")[j % 4]
            ax.plot(r.t_s[sel], r.omega_az_deg_s[sel], color=color, lw=1.2, ls=ls,
                    label=f"{label}: {r.suppression_db:.1f} dB")
        ax.set_title(f"disturbance {f:g} Hz, 10 deg/s amplitude")
        ax.set_ylabel("azimuth rate (deg/s)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    path = save_figure(fig, Path(out_dir) / name)
    plt.close(fig)
    return path


def plot_suppression(sweep: dict, out_dir, *, name: str = "suppression.png",
                     extra: dict | None = None) -> Path:
    """Suppression in dB against Hz per controller, simulated and linear (Fig. 13 analogue).

    ``extra`` maps labels to ``(freqs_hz, dB)`` curves drawn dotted (e.g. linear |S_clo| of
    each Q design).
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 5))
    f = sweep["freqs_hz"]
    for c, vals in sweep["sim"].items():
        color, label = CONTROLLER_STYLE.get(c, (None, c))
        ax.semilogx(f, vals, "o-", color=color, label=f"{label} (simulated)")
        if c in sweep.get("linear", {}):
            ax.semilogx(f, sweep["linear"][c], "--", color=color, label=f"{label} (linear)")
    for label, (fx, vals) in (extra or {}).items():
        ax.semilogx(fx, vals, ":", label=label)
    ax.set_xlabel("disturbance frequency (Hz)")
    ax.set_ylabel("suppression |omega_az| / |base rate| (dB)")
    ax.set_title("Disturbance suppression of the azimuth axis")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = save_figure(fig, Path(out_dir) / name)
    plt.close(fig)
    return path


def plot_coupling(couplings, out_dir, *, name: str = "coupling.png") -> Path:
    """Cross-coupling of the axes in dB against Hz (Figs. 8-9 analogue), with the -25 dB line."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(couplings), figsize=(5 * len(couplings), 4), squeeze=False)
    for ax, c in zip(axes[0], couplings):
        other = "azimuth" if c["driven"] == "el" else "elevation"
        driven = "elevation" if c["driven"] == "el" else "azimuth"
        ax.semilogx(c["freqs_hz"], c["coupling_db"], "o-", label=f"{other} / {driven}")
        ax.axhline(-25.0, color="r", ls="--", label="-25 dB (paper)")
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("coupling (dB)")
        ax.set_title(f"cross-coupling into the {other} axis")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    path = save_figure(fig, Path(out_dir) / name)
    plt.close(fig)
    return path


def plot_s_clo(problem, comparison, out_dir, *, name: str = "s_clo.png") -> Path:
    """|S_clo| of each design against the loop without DOB (Fig. 13 analogue).

    Lines: linear ``|S_clo| = |1 - Q| / |1 + L|`` (eq. (24)) and ``|1 / (1 + L)|``; markers:
    the simulated suppression of the pod (which also carries the base coupling and friction).
    """
    plt = _plt()
    f = np.logspace(-1, np.log10(200.0), 600)
    w = 2 * np.pi * f
    L = freqresp(problem.L, w)
    fig, ax = plt.subplots(figsize=(8, 5))
    ax.semilogx(f, db(1 / (1 + L)), "k-", lw=1.5, label="no DOB: |1/(1+L)|")
    base = comparison.sim_runs.get("zero-type")
    if base:
        ax.semilogx([r.freq_hz for r in base], [r.suppression_db for r in base], "ks",
                    label="no DOB, simulated")
    for i, (label, d) in enumerate(comparison.designs.items()):
        if d.Q is None:
            continue
        color = f"C{i}"
        ax.semilogx(f, db((1 - freqresp(d.Q, w)) / (1 + L)), color=color,
                    ls=("-", "--", ":", "-.")[i % 4], label=f"{label}: |S_clo|")
        runs = comparison.sim_runs.get(label)
        if runs:
            ax.semilogx([r.freq_hz for r in runs], [r.suppression_db for r in runs], "o",
                        color=color, label=f"{label}, simulated")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("magnitude (dB)")
    ax.set_title(f"Closed-loop sensitivity with the DOB, problem '{problem.name}'")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path = save_figure(fig, Path(out_dir) / name)
    plt.close(fig)
    return path


def plot_open_loop(problem, designs, out_dir, *, name: str = "open_loop.png",
                   approximation=None) -> Path:
    """Open loop C P_n and each design's pseudo open loop Q/(1-Q) (Fig. 12 analogue)."""
    plt = _plt()
    f = np.logspace(-2, np.log10(500.0), 800)
    w = 2 * np.pi * f
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    L = freqresp(problem.L, w)
    a1.semilogx(f, db(L), "k", label="C P_n")
    a2.semilogx(f, np.degrees(np.unwrap(np.angle(L))), "k", label="C P_n")
    for i, (label, d) in enumerate(designs.items()):
        if d.Q is None:
            continue
        q = freqresp(d.Q, w)
        Lq = q / (1 - q)
        a1.semilogx(f, db(Lq), color=f"C{i}", label=f"{label}: Q/(1-Q)")
        a2.semilogx(f, np.degrees(np.unwrap(np.angle(Lq))), color=f"C{i}", label=label)
    if approximation is not None:
        lab, sys = approximation
        a1.semilogx(f, db(freqresp(sys, w)), "k:", label=lab)
    a1.axhline(0.0, color="0.5", lw=0.8)
    a1.set_ylabel("magnitude (dB)")
    a2.set_ylabel("phase (deg)")
    a2.set_xlabel("frequency (Hz)")
    a1.set_title("Open loop and pseudo open loops")
    for ax in (a1, a2):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    path = save_figure(fig, Path(out_dir) / name)
    plt.close(fig)
    return path
