"""Fig. 13: disturbance suppression against frequency for the four controllers."""

from _common import FIGURES

import qdesign as qd
from qdesign.repro import fig13
from qdesign.sim import GimbalParams

p = qd.load_problem("paper")
print("wrote", fig13(p, qd.design_hinf(p).Q, GimbalParams(), FIGURES))
