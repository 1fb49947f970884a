"""Figs. 8-9: cross-coupling of the two axes (simulated pod)."""

from _common import FIGURES

import qdesign as qd
from qdesign.harness.plots import plot_coupling
from qdesign.harness.repro import COUPLING_FREQS_HZ
from qdesign.harness.runs import cross_coupling
from qdesign.sim.pod import params

p = qd.load_problem("paper")
c = [cross_coupling(p, params(p), driven=d, freqs_hz=COUPLING_FREQS_HZ) for d in ("el", "az")]
for x in c:
    print(x["driven"], [f"{v:.1f}" for v in x["coupling_db"]], "dB at", x["freqs_hz"], "Hz")
print("wrote", plot_coupling(c, FIGURES, name="fig8_9_coupling.png"))
