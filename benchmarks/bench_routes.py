"""Wall time of the hinf and socp routes on the paper problem, as ratios taken in one run.

Run: python benchmarks/bench_routes.py [--quick]. Prints a table; no timed tests exist.
Each timing is the best of `repeat` runs of the whole design call (certification included).
"""

import argparse
import time
import warnings

import numpy as np

import qdesign as qd
from qdesign.socp import GridSOCP, make_basis


def best_of(fn, repeat):
    times = []
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="smaller sweeps")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    p = qd.load_problem("paper")
    t_hinf, h = best_of(lambda: qd.design_hinf(p), args.repeat)
    t_socp, s = best_of(lambda: qd.design_socp(p), args.repeat)
    print(f"hinf route: {t_hinf:.3f} s (verified gamma {h.verified_gamma:.6f})")
    print(f"socp route: {t_socp:.3f} s (verified gamma {s.verified_gamma:.6f}, default basis)")
    print(f"ratio socp / hinf = {t_socp / t_hinf:.2f}")
    grids = [1000, 2000, 5000] if args.quick else [1000, 2000, 5000, 10000, 20000]
    orders = [8, 16, 32] if args.quick else [8, 16, 32, 64, 128]
    print("\nsocp time against initial grid size (order 24), ratio to 1000 points:")
    base = None
    for n in grids:
        t, d = best_of(lambda: qd.design_socp(p, n_grid=n), 1)
        base = base or t
        print(f"  {n:6d} points: {t:7.3f} s  x{t / base:5.2f}  gamma {d.verified_gamma:.6f}")
    print("\nsocp time against order (default grid), ratio to order 8:")
    base = None
    for k in orders:
        t, d = best_of(lambda: qd.design_socp(p, order=k), 1)
        base = base or t
        print(f"  order {k:4d}: {t:7.3f} s  x{t / base:5.2f}  gamma {d.verified_gamma:.6f}  "
              f"{d.status}")
    # re-solves with changed weight values (a sweep over the W_PD corner): GridSOCP keeps the
    # evaluated, orthonormalised basis and calls Clarabel directly
    import control as ct

    print("\nre-solve with new W_PD values (GridSOCP, default basis), grid values only:")
    for n in (100, 200, 400):
        g = GridSOCP(p, make_basis(p), np.logspace(-3, 7, n))
        ts, gam = [], None
        for c in (50.0, 60.0, 70.0, 80.0, 90.0):
            W = ct.tf([5.0, 5.0 * c], [1.0, 5.0])
            t = time.perf_counter()
            gam = g.solve(W_PD=W).gamma
            ts.append(time.perf_counter() - t)
        print(f"  {n:4d} points: {min(ts) * 1e3:6.1f} ms per re-solve (best of 5), "
              f"ratio to the hinf route {min(ts) / t_hinf:.3f}; gamma at corner 90: {gam:.6f}")


if __name__ == "__main__":
    main()
