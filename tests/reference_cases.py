"""Reference problems and values, each with where its numbers come from.

All frequencies in rad/s. Values "from the paper" are Section IV of Ren, Qiao, Nie, Mao,
"Robust DOBC for Stabilization Loop of a Two-Axes Gimbal System".
"""

import control as ct
import numpy as np

from qdesign.core.lti import zpk_to_ss

s = ct.tf("s")

# --- from the paper, Section IV -------------------------------------------------------------
PAPER_Q_POLES = (-7.433e04, -59.46)  # printed Q = 4.0451e06 / ((s + 7.433e04)(s + 59.46))
PAPER_Q_GAIN = 4.0451e06
PAPER_K = (1.658e04 * s + 4.045e06) / (s**2 + 7.434e04 * s + 3.717e05)  # printed K


def paper_without_loop():
    """The paper's weights W_PD, W_MD alone: no controller, no loop, no sample time."""
    from qdesign.problem import embedded_data, problem_from_dict

    data = embedded_data("paper")
    for k in ("controller", "pseudo_plant", "loop", "pod", "disturbance", "monte_carlo"):
        data.pop(k, None)
    for k in ("W_P", "W_M"):
        data["weights"].pop(k, None)
    return problem_from_dict(data, name="paper_without_loop")


def paper_printed_q():
    """The paper's printed Q, realised as a cascade (state space)."""
    return zpk_to_ss([], list(PAPER_Q_POLES), PAPER_Q_GAIN)


# Q(0) of the printed Q: 4.0451e6 / (7.433e4 * 59.46) = 0.91525 (arithmetic on the paper's numbers)
PAPER_Q_DC = 4.0451e06 / (7.433e04 * 59.46)

# --- from the issues (#2, #3), reproduced by qdesign's own rho sweep -------------------------
# eq. (35) cost of the paper's printed Q: "about 5.09" (issue #2); qdesign's certified value.
PAPER_Q_COST = 5.0906
# The H-inf optimum of eq. (35) for the paper's weights, hinfsyn with rho -> 0: "about 5.051"
# (issue #3); hinfsyn's gamma at rho = 1e-6 in qdesign's sweep is 5.05109.
PAPER_HINF_LIMIT = 5.0511
# |W_PD(inf)| = 5 from W_PD = 5 (s + 60)/(s + 5): the asymptotic lower bound (issue #2).
PAPER_GAMMA_LB = 5.0

# --- known answers from closed forms -------------------------------------------------------
# peak of 1/(s^2 + 2 zeta s + 1): 1 / (2 zeta sqrt(1 - zeta^2)) at omega = sqrt(1 - 2 zeta^2)
ZETA = 0.1
RESONANT = 1 / (s**2 + 2 * ZETA * s + 1)
RESONANT_PEAK = 1.0 / (2 * ZETA * np.sqrt(1 - ZETA**2))
RESONANT_PEAK_OMEGA = np.sqrt(1 - 2 * ZETA**2)

# The paper problem as a file (the embedded one, W_P and W_M left out), for file-level tests.
PAPER_TOML = (
    "name = 'paper_copy'\n"
    "[plant]\nnum = [2.2]\nden = [7.5e-5, 0.076, 1.0]\n"
    "[controller]\nnum = [6.072, 157.3, 550.0]\nden = [2.08, 2.9, 1.0]\n"
    "[pseudo_plant]\nnum = [1.0]\nden = [1e-4, 0.004, 1.0]\n"
    "[weights.W_PD]\nnum = [5.0, 300.0]\nden = [1.0, 5.0]\n"
    "[weights.W_MD]\nnum = [0.05, 1.0]\nden = [3.8]\n"
)


# --- qdesign's own reference problems for the two routes (issue #3) ---------------------------
# Plants of relative degree 1 to 3 and weights of several shapes. The reference value of each
# is computed, not stored: the hinfsyn route's gamma at its smallest rho (an upper bound on the
# eq. (35) optimum, within ~0.01% of it), against which the socp route is checked.
OWN_PROBLEMS = {
    "rd1_lag": (
        "[plant]\nnum = [1.0]\nden = [0.01, 1.0]\n"
        "[weights.W_PD]\nnum = [0.5, 25.0]\nden = [1.0, 0.5]\n"  # 0.5 (s+50)/(s+0.5)
        "[weights.W_MD]\nnum = [0.01, 1.0]\nden = [2.0]\n"  # improper, excess 1
    ),
    "rd2_double_integrator": (
        "[plant]\nnum = [1.0]\nden = [0.01, 0.0, 0.0]\n"  # 1/(J s^2), J = 0.01
        "[weights.W_PD]\nnum = [2.0, 20.0]\nden = [1.0, 0.1]\n"  # 2 (s+10)/(s+0.1)
        "[weights.W_MD]\nnum = [1e-4, 0.02, 1.0]\nden = [4.0]\n"  # (s/100+1)^2/4, excess 2
    ),
    "rd2_resonant_weight": (
        "[plant]\nnum = [2.2]\nden = [7.5e-5, 0.076, 1.0]\n"
        # W_PD = 0.5 (s^2 + 30 s + 900)/(s^2 + 3 s + 900): emphasis peak of 5 at 30 rad/s
        "[weights.W_PD]\nnum = [0.5, 15.0, 450.0]\nden = [1.0, 3.0, 900.0]\n"
        "[weights.W_MD]\nnum = [0.02, 1.0]\nden = [1.0, 5000.0]\n"  # proper, rising
    ),
    "rd3_triple_lag": (
        "[plant]\nnum = [1.0]\nden = [1.0, 3.0, 3.0, 1.0]\n"  # 1/(s+1)^3
        "[weights.W_PD]\nnum = [0.8, 16.0]\nden = [1.0, 0.2]\n"  # 0.8 (s+20)/(s+0.2)
        "[weights.W_MD]\nnum = [0.5]\nden = [1.0]\n"  # constant
    ),
}


# --- own axes end to end (issue #9) -----------------------------------------------------------
# A DC motor velocity loop: P = 50 / ((0.02 s + 1)(0.002 s + 1)), PI controller
# C = 0.05 (0.02 s + 1)/(0.02 s) (cancels the 50 rad/s pole; crossover ~125 rad/s).
DC_MOTOR = (
    "name = 'dc_motor'\n"
    "[plant]\nnum = [50.0]\nden = [4e-5, 0.022, 1.0]\n"
    "[controller]\nname = 'PI'\nnum = [0.001, 0.05]\nden = [0.02, 0.0]\n"
    "[weights.W_PD]\nnum = [0.5, 100.0]\nden = [1.0, 1.0]\n"
    "[weights.W_MD]\nnum = [0.0016667, 0.5]\nden = [1.0]\n"
    "[loop]\ndt_s = 0.0005\ncomputation_delay_samples = 1\n"
    "[disturbance]\nfreq_hz = [1.0, 5.0, 20.0]\n"
    "[monte_carlo]\nsamples = 40\nextra_delay_samples = [0, 2]\n"
)
# relative degree 3, no controller: only what needs none can be compared
RD3_NO_CONTROLLER = "name = 'rd3'\n" + OWN_PROBLEMS["rd3_triple_lag"] + \
    "[monte_carlo]\nsamples = 30\n"
# a double integrator 1/(J s^2) with a PD-type lead controller
DOUBLE_INTEGRATOR = (
    "name = 'double_integrator'\n"
    "[plant]\nnum = [1.0]\nden = [0.01, 0.0, 0.0]\n"
    "[controller]\nname = 'lead'\nnum = [0.5, 10.0]\nden = [0.01, 1.0]\n"
    "[weights.W_PD]\nnum = [0.5, 5.0]\nden = [1.0, 0.05]\n"
    "[weights.W_MD]\nnum = [1e-4, 0.02, 1.0]\nden = [4.0]\n"
    "[loop]\ndt_s = 0.001\n"
    "[monte_carlo]\nsamples = 30\n"
)
