"""Section IV's margins (10.2 dB, 54.3 deg, 14.3 Hz) and the loop delay that gives them."""

import _common  # noqa: F401

import qdesign as qd
from qdesign.sim import estimate_loop_delay
from qdesign.sim.pod import params

p = qd.load_problem("paper")
d = estimate_loop_delay(p, params(p))
print(f"crossover {d['crossover_hz']:.3f} Hz (paper 14.3), phase margin without delay "
      f"{d['pm_no_delay_deg']:.2f} deg (paper 54.3)")
print(f"delay for 54.3 deg: {d['delay_pm_s'] * 1e3:.3f} ms; for 10.2 dB: "
      f"{d['delay_gm_s'] * 1e3:.3f} ms; simulator extra delay {d['extra_delay_samples']} samples")
