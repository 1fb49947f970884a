"""Fig. 13: disturbance suppression against frequency for the four controllers."""

from _common import FIGURES

import qdesign as qd
from qdesign.harness.plots import plot_suppression
from qdesign.harness.runs import sweep_suppression
from qdesign.sim.pod import params

p = qd.load_problem("paper")
sweep = sweep_suppression(p, params(p), Q=qd.design_hinf(p).Q)
print("wrote", plot_suppression(sweep, FIGURES, name="fig13_suppression.png"))
