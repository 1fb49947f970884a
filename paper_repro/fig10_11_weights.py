"""Figs. 10-11: |S| and |T| of C_v G_v against the weights W_P and W_M."""

from _common import FIGURES

import qdesign as qd
from qdesign.repro import fig10_11

print("wrote", fig10_11(qd.load_problem("paper"), FIGURES))
