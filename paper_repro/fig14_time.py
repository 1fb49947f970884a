"""Fig. 14: time responses at 0.5, 3 and 10 Hz for the four controllers."""

from _common import FIGURES

import qdesign as qd
from qdesign.harness.plots import plot_time_responses
from qdesign.harness.runs import run_controllers
from qdesign.sim.pod import params

p = qd.load_problem("paper")
runs = run_controllers(p, params(p), Q=qd.design_hinf(p).Q)
print("wrote", plot_time_responses(runs, FIGURES, name="fig14_time.png"))
