"""Figs. 10-11: |S| and |T| of C_v G_v against the weights W_P and W_M."""

from _common import FIGURES

import qdesign as qd
from qdesign.harness.plots import plot_weights

print("wrote", plot_weights(qd.load_problem("paper"), FIGURES))
