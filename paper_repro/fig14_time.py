"""Fig. 14: time responses at 0.5, 3 and 10 Hz for the four controllers."""

from _common import FIGURES

import qdesign as qd
from qdesign.repro import fig14
from qdesign.sim import GimbalParams

p = qd.load_problem("paper")
print("wrote", fig14(p, qd.design_hinf(p).Q, GimbalParams(), FIGURES))
