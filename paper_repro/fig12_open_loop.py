"""Fig. 12: the open loop C_v G_v, the pseudo open loops Q/(1-Q), and the paper's 50/(0.5s+1)."""

import control as ct
from _common import FIGURES

import qdesign as qd
from qdesign.harness.plots import plot_open_loop

p = qd.load_problem("paper")
designs = {"hinf": qd.design_hinf(p), "socp": qd.design_socp(p)}
print("wrote", plot_open_loop(p, designs, FIGURES, name="fig12_open_loop.png",
                              approximation=("paper: 50/(0.5s+1)", ct.tf([50.0], [0.5, 1.0]))))
