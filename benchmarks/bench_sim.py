"""Wall time of a 10 s simulated run (1 kHz control) as a ratio to real time, one run each.

Run: python benchmarks/bench_sim.py. Prints a table; no timed tests exist.
"""

import time
import warnings

import qdesign as qd
from qdesign import sim


def main():
    warnings.simplefilter("ignore")
    p = qd.load_problem("paper")
    P = sim.GimbalParams()
    Q = qd.design_hinf(p).Q
    Qs = qd.design_socp(p).Q
    elev = sim.make_controller("zero-type", p, P.sample_time_s)
    print("10 s of simulated time, LuGre friction, gyro noise, both axes, 2 substeps/ms:")
    cases = [(name, None) for name in ("pid", "pid-i", "zero-type")]
    cases += [("zero-type+dobc", ("hinf", Q)), ("zero-type+dobc", ("socp", Qs))]
    for name, q in cases:
        c = sim.make_controller(name, p, P.sample_time_s, Q=q[1] if q else None)
        best = min(_timed(P, c, elev) for _ in range(3))
        label = name + (f" (Q from {q[0]}, order {q[1].nstates})" if q else "")
        print(f"  {label:40s} {best:6.3f} s   ratio to real time {best / 10.0:.3f}")
    c = sim.make_controller("zero-type", p, P.sample_time_s)
    best = min(_timed(P, c, elev, substeps=4) for _ in range(3))
    label = "zero-type, 4 substeps/ms"
    print(f"  {label:40s} {best:6.3f} s   ratio to real time {best / 10.0:.3f}")


def _timed(P, c, elev, substeps=2):
    t = time.perf_counter()
    sim.simulate(P, c, 3.0, elevation_controller=elev, settle_s=2.0, duration_s=10.0,
                 substeps=substeps)
    return time.perf_counter() - t


if __name__ == "__main__":
    main()
