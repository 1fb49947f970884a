"""Write bench_sweep.csv: a noisy sweep of a motor bench with a flexible coupling (run once;
the CSV is committed). No test reads it: it is the README's example of ``init --from``.

The "measured" bench: a rigid body (integrator and a 16 Hz pole), an antiresonance at 53 Hz
and a resonance at 77 Hz of the coupling, a 0.25 ms transport delay, multisine-like
2% complex noise per point, 11 to 250 Hz in 150 log-spaced points:
    P = 400 / (s (s/100 + 1)) * (w_r/w_a)^2 (s^2 + 2 0.03 w_a s + w_a^2)
        / (s^2 + 2 0.04 w_r s + w_r^2) * exp(-0.25e-3 s)
"""

from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
rng = np.random.default_rng(2026)
f = np.logspace(np.log10(11.0), np.log10(250.0), 150)
s = 2j * np.pi * f
wa, wr = 2 * np.pi * 53.0, 2 * np.pi * 77.0
p = (400.0 / (s * (s / 100.0 + 1)) * (wr / wa) ** 2 * (s ** 2 + 2 * 0.03 * wa * s + wa ** 2)
     / (s ** 2 + 2 * 0.04 * wr * s + wr ** 2) * np.exp(-0.25e-3 * s))
p = p * (1 + 0.02 * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)))
rows = ["freq_hz,mag_db,phase_deg"] + [
    f"{fi:.6g},{20 * np.log10(abs(pi)):.6f},{np.degrees(np.angle(pi)):.5f}"
    for fi, pi in zip(f, p)]
(HERE / "bench_sweep.csv").write_text("\n".join(rows) + "\n")
print(f"wrote {HERE / 'bench_sweep.csv'}")
