"""Write the two sine-sweep files of measured_axis.toml (run once; the CSVs are committed).

The "measured" DC motor has a structural resonance the nominal model lacks, at 1500 rad/s
(zeta 0.05), and a gain 10% above (clockwise) or 5% below (counter-clockwise) the nominal 50:
    P_meas = k 50 / ((0.02 s + 1)(0.002 s + 1)) * w_r^2 / (s^2 + 2 zeta w_r s + w_r^2)
sampled at 60 log-spaced frequencies from 0.5 Hz to 800 Hz.
"""

from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
f = np.logspace(np.log10(0.5), np.log10(800.0), 60)
s = 2j * np.pi * f
wr, zeta = 1500.0, 0.05
for name, k in (("sweep_cw.csv", 1.10), ("sweep_ccw.csv", 0.95)):
    p = k * 50.0 / ((0.02 * s + 1) * (0.002 * s + 1)) * wr**2 / (s**2 + 2 * zeta * wr * s + wr**2)
    rows = ["freq_hz,mag_db,phase_deg"] + [
        f"{fi:.6g},{20 * np.log10(abs(pi)):.6f},{np.degrees(np.angle(pi)):.5f}"
        for fi, pi in zip(f, p)]
    (HERE / name).write_text("\n".join(rows) + "\n")
    print(f"wrote {HERE / name}")
