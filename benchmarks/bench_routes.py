"""Wall time of the hinf and socp routes on the paper problem, as ratios taken in one run.

Run: python benchmarks/bench_routes.py [--quick]. Prints a table; no timed tests exist.
Each timing is the best of `repeat` runs of the whole design call (certification included).
"""

import argparse
import time
import warnings

import numpy as np

import qdesign as qd
from qdesign.convex import solve_socp
from qdesign.socp import _terms, make_basis
from qdesign.grid import band_rad_s, log_grid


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
    print("\nsocp time against grid size (order 24), ratio to 1000 points:")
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
    # a re-solve with changed weight values: the grid SOCP alone (no certification)
    b = make_basis(p)
    lo, hi = band_rad_s(p)
    w = log_grid(lo, hi * 1e5, 1500)
    phi = b.evaluate(w)
    terms = _terms(p, phi, w, "eq35", ())
    t_re, _ = best_of(lambda: solve_socp(terms, b.size, phi_for_scaling=phi), args.repeat)
    print(f"\nre-solve of the grid SOCP with new weight values (assembly + Clarabel): {t_re * 1e3:.0f} ms"
          f"; ratio to the hinf route {t_re / t_hinf:.2f}")


if __name__ == "__main__":
    main()
