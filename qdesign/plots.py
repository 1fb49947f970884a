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


def plot_q_bounds(problem, designs, out_dir, *, name: str = "q_bounds.png") -> Path:
    """|Q| and |1 - Q| in dB against Hz with the bounds gamma/|W_MD| and gamma/|W_PD|.

    The analogue of the paper's Figs. 10-11 for the Q filter: a design with cost gamma has
    ``|Q| <= gamma / |W_MD|`` and ``|1 - Q| <= gamma / |W_PD|`` at every frequency (eq. (35)).

    Parameters
    ----------
    problem : Problem
    designs : Design or list of Design
        Designs with a Q (continuous or discrete); each gets its own bound at its gamma.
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
    for i, d in enumerate(designs):
        if d.Q is None:
            continue
        color = f"C{i}"
        w = omega
        if d.Q.isdtime(strict=True):
            w = omega[omega < np.pi / d.Q.dt]
        q = freqresp(d.Q, w)
        g = d.verified_gamma
        label = f"{d.method} (order {d.order}, gamma = {g:.4f})"
        axes[0].semilogx(w / (2 * np.pi), db(q), color=color, label=f"|Q|, {label}")
        axes[0].semilogx(f_hz, db(g / wmd), "--", color=color, label=f"gamma/|W_MD|, {d.method}")
        axes[1].semilogx(w / (2 * np.pi), db(1 - q), color=color, label=f"|1-Q|, {label}")
        axes[1].semilogx(f_hz, db(g / wpd), "--", color=color, label=f"gamma/|W_PD|, {d.method}")
    axes[0].set_ylabel("|Q| (dB)")
    axes[0].set_title(f"Q filter against the eq. (35) bounds, problem '{problem.name}'")
    axes[1].set_ylabel("|1 - Q| (dB)")
    axes[1].set_xlabel("frequency (Hz)")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    axes[0].set_ylim(bottom=max(axes[0].get_ylim()[0], -120))
    axes[1].set_ylim(bottom=max(axes[1].get_ylim()[0], -80))
    fig.tight_layout()
    path = save_figure(fig, Path(out_dir) / name)
    plt.close(fig)
    return path
