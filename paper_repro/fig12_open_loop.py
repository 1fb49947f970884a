"""Fig. 12: the open loop C_v G_v, the pseudo open loops Q/(1-Q), and the paper's 50/(0.5s+1)."""

from _common import FIGURES

import qdesign as qd
from qdesign.repro import fig12

p = qd.load_problem("paper")
print("wrote", fig12(p, {"hinf": qd.design_hinf(p), "socp": qd.design_socp(p)}, FIGURES))
