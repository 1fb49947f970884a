"""The speed table: every row measured in one run, written to RESULTS.md and docs/speed.md.

Run: ``python benchmarks/run.py`` (about half an hour on two cores, the test suite's two runs
included). Options: ``--quick`` (fewer repeats, no previous-release rows), ``--idle`` (no busy
process), ``--no-page`` (RESULTS.md only), ``--no-suite`` (no test-suite rows).

Every time is the median of ``--repeat`` runs, and is shown beside a ratio taken in the same
run: to the row it is compared with, and to the hinf route (``design_hinf`` on the paper,
default threads, under the same load). Unless ``--idle``, one other process keeps one core
busy for the whole run, as on a laptop doing something else; that is where BLAS threads that
spin against each other cost most. The previous-release rows run the release before this one
(``--baseline``, a commit of this repository checked out in a temporary git worktree) in a
subprocess with ``OPENBLAS_NUM_THREADS=1``, its best setting, on the same problems.

No test is timed; this script is how the docs' speed table (docs/speed.md, linked from the
README) is made.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "RESULTS.md"
PAGE = ROOT / "docs" / "speed.md"
BEGIN, END = "<!-- speed-table:begin -->", "<!-- speed-table:end -->"
# the last commit before the round that made the speed work (issue #12's measurements)
BASELINE = "1b30e50"
LARGE = {"order 128 poles, 20000-point grid": {"order": 128, "n_grid": 20000,
                                               "continuous": True},
         "FIR, 160 taps at 1 kHz": {"basis": "fir", "order": 160, "dt": 0.001}}
# the previous release had no delay inside the DOB: its FIR problem is the paper's with
# [loop] dob_delay_samples = 0 (the same basis, so the same optimum)
SAME_AS_BEFORE = {"FIR, 160 taps at 1 kHz": {"dob_delay_samples": 0}}
ERRORS = [["design", "nope.toml"], ["design", "paper", "--order", "0"],
          ["design", "paper", "--method", "hinf", "--order", "1"],
          ["design", "paper", "--method", "hinf", "--rho", "-1"],
          ["design", "BAD", "--method", "socp"], ["simulate", "paper", "--freq-hz", "1e-9"],
          ["compare", "paper", "--out", "/proc/x"], ["export", "nope.json"],
          ["design", "paper", "--json", "/proc/x.json"]]
BAD_TOML = "[plant]\nnum = [true]\nden = [1.0, 1.0]\n[weights.W_PD]\nnum = [1.0]\nden = [1.0]\n"


def cli() -> list[str]:
    exe = shutil.which("qdesign")
    return [exe] if exe else [sys.executable, "-m", "qdesign.cli"]


def median_time(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def run_process(argv, env=None, cwd=None, timeout=1800):
    """``(seconds, CompletedProcess)`` of one whole process."""
    t = time.perf_counter()
    proc = subprocess.run(argv, env=env, cwd=cwd, capture_output=True, text=True,
                          timeout=timeout)
    return time.perf_counter() - t, proc


def clean_env(**extra) -> dict:
    """This environment without any thread setting, plus ``extra``."""
    env = {k: v for k, v in os.environ.items()
           if not (k.endswith("_NUM_THREADS") or k in ("QDESIGN_BLAS_THREADS", "QDESIGN_JOBS",
                                                      "VECLIB_MAXIMUM_THREADS"))}
    env.update(extra)
    return env


SINGLE = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


class Busy:
    """One process spinning on one core; :meth:`paused` stops it for an idle measurement."""

    def __init__(self, enabled: bool):
        self.proc = subprocess.Popen([sys.executable, "-c", "while True: pass"]) \
            if enabled else None

    @contextmanager
    def paused(self):
        import signal

        if self.proc is not None:
            self.proc.send_signal(signal.SIGSTOP)
        try:
            yield
        finally:
            if self.proc is not None:
                self.proc.send_signal(signal.SIGCONT)

    def stop(self):
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()


@contextmanager
def busy_core(enabled: bool):
    """One process spinning on one core for the duration."""
    busy = Busy(enabled)
    try:
        yield busy
    finally:
        busy.stop()


class Table:
    def __init__(self):
        self.rows = []

    def add(self, what, config, seconds, vs=None, vs_label="", hinf=None, check=""):
        ratio = f"{seconds / vs:.3g}x {vs_label}".strip() if vs else ""
        x_hinf = f"{seconds / hinf:.2f}" if hinf else ""
        self.rows.append([what, config, f"{seconds:.3g}", ratio, x_hinf, check])
        print(" | ".join(self.rows[-1]), flush=True)

    def markdown(self) -> list[str]:
        head = ["what", "configuration", "time (s)", "ratio", "x hinf", "check"]
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(r) + " |" for r in self.rows]
        return lines


# --- in-process rows: the routes with default, single and unlimited BLAS threads ------------

def route_rows(table, repeat):
    import warnings

    from threadpoolctl import threadpool_limits

    import qdesign as qd

    warnings.simplefilter("ignore")
    p = qd.load_problem("paper")
    out = {}
    for name, fn in (("design_hinf", lambda: qd.design_hinf(p)),
                     ("design_socp", lambda: qd.design_socp(p))):
        fn()  # warm: imports, numba and lru caches
        t_def, d = median_time(fn, repeat)
        with threadpool_limits(limits=1, user_api="blas"):
            t_one, d1 = median_time(fn, repeat)
        os.environ["QDESIGN_BLAS_THREADS"] = "all"
        try:
            t_all, _ = median_time(fn, max(1, repeat // 2))
        finally:
            del os.environ["QDESIGN_BLAS_THREADS"]
        hinf = out.get("design_hinf", t_def)
        same = abs(d.verified_gamma / d1.verified_gamma - 1) <= 1e-9
        table.add(f"{name}(paper)", "default threads", t_def, t_one, "single", hinf,
                  f"gamma {d.verified_gamma:.6f}, same as single: {'yes' if same else 'NO'}")
        table.add(f"{name}(paper)", "forced single thread", t_one, hinf=hinf)
        table.add(f"{name}(paper)", "no limit (QDESIGN_BLAS_THREADS=all)", t_all, t_one,
                  "single", hinf)
        out[name] = t_def
    # the continuous design the default design in z is measured against (issue #31: within 2x)
    cont = lambda: qd.design_socp(p, continuous=True)  # noqa: E731
    cont()
    t_c, dc = median_time(cont, repeat)
    r = out["design_socp"] / t_c
    table.add("design_socp(paper, continuous=True)", "default threads", t_c,
              hinf=out["design_hinf"],
              check=f"gamma {dc.verified_gamma:.6f}; the default design in z takes "
                    f"{r:.2f}x this ({'within' if r <= 2 else 'ABOVE'} 2x)")
    # the rows above repeat one design of one problem: its bound, the optimum's poles and the
    # certificate's norms come from the caches after the first. A new problem (the CLI, a
    # sweep) computes them: both designs again with every cache emptied and a fresh problem
    t_zc, _ = median_time(lambda: cold(lambda: qd.design_socp(qd.load_problem("paper"))),
                          repeat)
    t_cc, _ = median_time(lambda: cold(lambda: qd.design_socp(qd.load_problem("paper"),
                                                              continuous=True)), repeat)
    rc = t_zc / t_cc
    table.add("design_socp(paper)", "cold: a new problem, no caches (the bound in z, the "
              "optimum's poles, the certificate's norms computed)", t_zc, t_cc,
              "the continuous design, cold", out["design_hinf"],
              f"{'within' if rc <= 2 else 'ABOVE'} 2x of the continuous design, cold")
    table.add("design_socp(paper, continuous=True)", "cold: a new problem, no caches", t_cc,
              hinf=out["design_hinf"])
    return out["design_hinf"]


def cold(fn):
    """``fn()`` with the caches of derived values emptied first (what a new problem pays)."""
    from qdesign.certified import bound_discrete
    from qdesign.routes import bound_z, nehari

    bound_z._CACHE.clear()
    bound_z._POLES_CACHE.clear()
    nehari._lower_bound_cached.cache_clear()
    bound_discrete._NORMS.clear()
    bound_discrete._LOCAL_S2.clear()
    return fn()


def low_order_rows(table, hinf, repeat):
    """``--max-order 4`` on the paper over one default socp design, both timed here."""
    import warnings

    import qdesign as qd

    warnings.simplefilter("ignore")
    p = qd.load_problem("paper")
    for label, kw in (("in z at 1 kHz (the default)", {}), ("continuous", {"continuous": True})):
        qd.design_socp(p, **kw)  # warm
        t_ref, ref = median_time(lambda kw=kw: qd.design_socp(p, **kw), repeat)
        t, d = median_time(lambda kw=kw: qd.design_low_order(p, 4, **kw),
                           max(1, repeat // 2))
        states = d.info.get("order_without_delays", d.order)
        table.add("design_low_order(paper, 4)", label, t, t_ref,
                  "one default socp design", hinf,
                  f"{d.status}, {states} states, certified {d.verified_gamma:.6f}, "
                  f"{d.verified_gamma / ref.verified_gamma - 1:+.1e} from the order-"
                  f"{ref.order} design")


def bound_z_rows(table, hinf):
    """The bound in z of the paper at 1 kHz (issue #31), and ``--gap`` 1e-4 and 1e-5 against it."""
    import time
    import warnings

    import qdesign as qd
    from qdesign import bound_z

    warnings.simplefilter("ignore")
    p = qd.load_problem("paper")
    bound_z._CACHE.clear()
    t0 = time.perf_counter()
    b = bound_z.discrete_lower_bound(p)
    t_b = time.perf_counter() - t0
    table.add("discrete_lower_bound(paper)", "in z at 1 kHz, cold", t_b, hinf=hinf,
              check=f"[{b.lo:.7g}, {b.hi:.7g}], {b.steps} steps")
    for target in (1e-4, 1e-5):
        t0 = time.perf_counter()
        d = qd.design_socp(p, gap=target)
        t_g = time.perf_counter() - t0
        reached = d.info.get("gap_refinement", {}).get("reached")
        table.add(f"design_socp(paper, gap={target:g})", "in z at 1 kHz", t_g, hinf=hinf,
                  check=f"gap {d.gap:.2e} at order {d.info.get('order')}, target "
                        f"{'reached' if reached else 'NOT reached'}, bound of fit degree "
                        f"{d.info['bound'].get('fit_order')}")
    # --gap 1e-5 on the other reference problems with a sample time (docs/bound.md's table)
    for name in GAP_PROBLEMS:
        q = qd.load_problem(str(ROOT / "experiments" / "problems" / name))
        t0 = time.perf_counter()
        d = qd.design_socp(q, gap=1e-5)
        t_g = time.perf_counter() - t0
        reached = d.info.get("gap_refinement", {}).get("reached")
        table.add(f"design_socp({name.removesuffix('.toml')}, gap=1e-05)",
                  f"in z at {1e-3 / q.loop_dt_s:g} kHz", t_g, hinf=hinf,
                  check=f"gap {d.gap:.2e} at order {d.info.get('order')}, target "
                        f"{'reached' if reached else 'NOT reached'}, bound of fit degree "
                        f"{d.info['bound'].get('fit_order')}")
    # and a continuous one whose infimum is an asymptote (the roll-off raised)
    q = qd.load_problem(str(ROOT / "experiments" / "problems" / "rd3_triple_lag.toml"))
    t0 = time.perf_counter()
    d = qd.design_socp(q, continuous=True, gap=1e-5)
    t_g = time.perf_counter() - t0
    reached = d.info.get("gap_refinement", {}).get("reached")
    table.add("design_socp(rd3_triple_lag, continuous, gap=1e-05)", "continuous", t_g,
              hinf=hinf, check=f"gap {d.gap:.2e} at order {d.info.get('order')}, target "
                               f"{'reached' if reached else 'NOT reached'}")


GAP_PROBLEMS = ("dc_motor.toml", "belt_axis_rd3.toml", "double_integrator.toml",
                "double_integrator_1khz.toml")


def large_rows(table, hinf, baseline_dir, rev):
    import warnings

    import qdesign as qd
    from qdesign.core.options import SocpOptions

    warnings.simplefilter("ignore")
    for label, kw in LARGE.items():
        data = qd.embedded_data("paper")
        data["loop"].update(SAME_AS_BEFORE.get(label, {}))
        p = qd.problem_from_dict(data, name="paper")
        t_new, d = median_time(lambda kw=kw, p=p: qd.design_socp(p, **kw), 1)
        t_full, f = median_time(lambda kw=kw, p=p: qd.design_socp(
            p, options=SocpOptions(exchange=False), **kw), 1)
        table.add(f"design_socp, {label}", "this release", t_new, t_full, "full-grid solve",
                  hinf, f"{d.status}, certified gamma {d.verified_gamma:.6f}")
        table.add(f"design_socp, {label}", "exchange off (every grid point in one SOCP)",
                  t_full, hinf=hinf, check=f"{f.status}, gamma {f.verified_gamma:.6f}, "
                  f"{_rel(d.verified_gamma, f.verified_gamma)}")
        if baseline_dir is None:
            continue
        t_old, old = baseline_design(baseline_dir, kw)
        if old is None:
            table.add(f"design_socp, {label}", f"previous release ({rev})", t_old,
                      hinf=hinf, check="failed")
            continue
        table.add(f"design_socp, {label}", f"previous release ({rev})", t_old, t_new,
                  "this release", hinf, f"{old['status']}, gamma {old['verified_gamma']:.6f}, "
                  f"{_rel(d.verified_gamma, old['verified_gamma'])}")


def _rel(a, b) -> str:
    r = abs(a / b - 1)
    return f"differs from this release by {r:.1e} ({'within' if r <= 1e-4 else 'ABOVE'} 1e-4)"


def baseline_design(worktree, kw) -> tuple[float, dict | None]:
    old = {k: v for k, v in kw.items() if k != "continuous"}  # that release was continuous
    code = ("import json, time, warnings\nwarnings.simplefilter('ignore')\nimport qdesign as qd\n"
            "p = qd.load_problem('paper')\nqd.design_socp(p)\n"
            f"t = time.perf_counter()\nd = qd.design_socp(p, **{old!r})\n"
            "print(json.dumps({'t': time.perf_counter() - t, 'status': d.status, "
            "'verified_gamma': d.verified_gamma}))\n")
    env = clean_env(PYTHONPATH=str(worktree), **SINGLE)
    _, proc = run_process([sys.executable, "-c", code], env=env, cwd=worktree, timeout=3600)
    try:
        out = json.loads(proc.stdout.strip().splitlines()[-1])
    except (IndexError, json.JSONDecodeError):
        return float("nan"), None
    return out["t"], out


# --- whole-process rows ----------------------------------------------------------------------

def start_rows(table, repeat, hinf):
    with tempfile.TemporaryDirectory() as tmp:
        bad = Path(tmp) / "bad.toml"
        bad.write_text(BAD_TOML)
        t_help = statistics.median(run_process(cli() + ["--help"])[0] for _ in range(repeat))
        table.add("qdesign --help", "whole process", t_help, hinf=hinf,
                  check="under 0.3 s" if t_help < 0.3 else "OVER 0.3 s")
        t_sub = statistics.median(run_process(cli() + ["design", "--help"])[0]
                                  for _ in range(repeat))
        table.add("qdesign design --help", "whole process", t_sub, hinf=hinf)
        worst, which = 0.0, ""
        for argv in ERRORS:
            argv = [str(bad) if a == "BAD" else a for a in argv]
            times = []
            for _ in range(repeat):
                t, proc = run_process(cli() + argv)
                if proc.returncode != 2 or "Traceback" in proc.stderr:
                    raise SystemExit(f"{argv}: expected exit 2 and one line, got "
                                     f"{proc.returncode}: {proc.stderr}")
                times.append(t)
            t = statistics.median(times)
            if t > worst:
                worst, which = t, " ".join(a if a != str(bad) else "bad.toml" for a in argv)
        table.add(f"slowest of {len(ERRORS)} argument errors", f"whole process ({which})",
                  worst, hinf=hinf, check="under 0.5 s" if worst < 0.5 else "OVER 0.5 s")


def hinf_command(tmp, repeat, tag):
    """``qdesign design paper --method hinf --json OUT`` as a process: its median time."""
    times = []
    for k in range(repeat):
        t, proc = run_process(cli() + ["design", "paper", "--method", "hinf", "--json",
                                       str(Path(tmp) / f"hinf-{tag}{k}.json")])
        if proc.returncode != 0:
            raise SystemExit(f"qdesign design paper --method hinf failed: {proc.stderr}")
        times.append(t)
    return statistics.median(times)


HINF_COMMAND = "qdesign design paper --method hinf --json OUT"
WITHIN_HINF_COMMAND = 4.0  # issue #31: compare within 4x of one hinf design


def _against_command(t, t_cmd):
    r = t / t_cmd
    return (f"{'within' if r <= WITHIN_HINF_COMMAND else 'ABOVE'} {WITHIN_HINF_COMMAND:g}x "
            "of one hinf design as a command, same load")


def compare_rows(table, repeat, hinf, busy):
    """``qdesign compare paper`` against one hinf design: both as whole processes (what a user
    waits for: imports, the designs, their certificates and loop checks, the files written),
    with and without the busy core; ``x hinf`` stays the in-process ``design_hinf``."""
    results = {}
    cmd = "one hinf design as a command"
    with tempfile.TemporaryDirectory() as tmp:
        if busy.proc is not None:
            with busy.paused():
                t_cmd_idle = hinf_command(tmp, repeat, "idle")
                times = [run_process(cli() + ["compare", "paper", "--out",
                                              str(Path(tmp) / f"idle{k}")])[0]
                         for k in range(repeat)]
            t = statistics.median(times)
            table.add(HINF_COMMAND, "whole process, no other load (the busy process stopped)",
                      t_cmd_idle, hinf=hinf, check="imports, design, certificates, sampled "
                      "loop, JSON")
            table.add("qdesign compare paper --out DIR", "whole process, default, no other "
                      "load (the busy process stopped)", t, t_cmd_idle, cmd, hinf,
                      check=f"{'under' if t < 8 else 'OVER'} 8 s; "
                            + _against_command(t, t_cmd_idle))
        t_cmd = hinf_command(tmp, repeat, "busy")
        table.add(HINF_COMMAND, "whole process, default", t_cmd, hinf=hinf)
        for config, env, n in (("default", clean_env(), repeat),
                               ("forced single thread (OPENBLAS_NUM_THREADS=1 ...)",
                                clean_env(**SINGLE), repeat),
                               ("no limit (QDESIGN_BLAS_THREADS=all)",
                                clean_env(QDESIGN_BLAS_THREADS="all"), 1)):
            times = []
            for k in range(n):
                out = Path(tmp) / f"{len(results)}-{k}"
                t, proc = run_process(cli() + ["compare", "paper", "--out", str(out)], env=env)
                if proc.returncode != 0:
                    raise SystemExit(f"compare failed ({config}): {proc.stderr}")
                times.append(t)
            rows = json.loads((out / "compare.json").read_text())["rows"]
            for r in rows:
                r.pop("solve_time_s", None)
            results[config] = (statistics.median(times), rows)
    rows_def = results["default"][1]
    t_one, rows_one = results["forced single thread (OPENBLAS_NUM_THREADS=1 ...)"]
    same = rows_def == rows_one
    for config, (t, rows) in results.items():
        if config == "default":
            table.add("qdesign compare paper --out DIR", f"whole process, {config}", t, t_cmd,
                      cmd, hinf, f"{_against_command(t, t_cmd)}; {t / t_one:.3g}x single "
                      f"thread, same numbers: {'yes' if same else 'NO'}")
            continue
        table.add("qdesign compare paper --out DIR", f"whole process, {config}", t,
                  None if config.startswith("forced") else t_one,
                  "" if config.startswith("forced") else "single", hinf)


def sim_rows(table, hinf):
    import warnings

    import qdesign as qd
    from qdesign import sim
    from qdesign.sim import pod

    warnings.simplefilter("ignore")
    p = qd.load_problem("paper")
    P = pod.params(p)
    Q = qd.design_hinf(p).Q
    elev = sim.make_controller("C", p, P.sample_time_s)
    c = sim.make_controller("C+dobc", p, P.sample_time_s, Q=Q)

    def run():
        return sim.simulate(P, c, 3.0, elevation_controller=elev, settle_s=2.0,
                            duration_s=10.0)

    run()  # numba compiles (or loads its cache) once
    t, r = median_time(run, 3)
    table.add("pod simulation, 12 s of simulated time at 1 kHz (C+dobc, hinf Q)",
              "numba kernel", t, 12.0, "real time", hinf, f"suppression {r.value:.2f} dB")


def _ten_plant_axis() -> str:
    """The 26 kHz relative-degree-2 axis of tests/test_high_rate.py with ten 14-state plants.

    Each true plant is P_n (2 states) times five lightly damped modes drawn (seeded) from
    3 kHz to 1.5x Nyquist (10 states) times a second-order Pade delay of 5-15 us (2 states),
    given as second-order sections (one num/den would reach coefficients of 1e105).
    """
    import control as ct
    import numpy as np

    sys.path.insert(0, str(ROOT / "tests"))
    from test_high_rate import _mode, _models, _toml

    rng = np.random.default_rng(26)
    Pn = _models()[0]
    text = _toml().split("[[plants]]")[0]
    for i in range(10):
        factors = [Pn] + [_mode(f, f * rng.uniform(1.05, 1.3))
                          for f in rng.uniform(3000.0, 1.5 * 0.5 / 3.79e-5, 5)]
        factors.append(ct.tf(*ct.pade(rng.uniform(5e-6, 1.5e-5), 2)))
        rows = []
        for F in factors:
            n, d = np.atleast_1d(F.num[0][0]), np.atleast_1d(F.den[0][0])
            row = np.concatenate([np.zeros(3 - n.size), n, np.zeros(3 - d.size), d])
            rows.append("[" + ", ".join(f"{x:.17g}" for x in row) + "]")
        text += f'[[plants]]\nname = "p{i}"\nsections = [{", ".join(rows)}]\n'
    return text


def plants_rows(table, hinf):
    """The default design with ten 14-state [[plants]] entries, and compare on a measured axis."""
    import warnings

    import qdesign as qd

    warnings.simplefilter("ignore")
    text = _ten_plant_axis()
    margin = "\n[specs.margin]\ndisk_min = 0.3\n"
    for label, extra in (("default (in z)", ""), ("with [specs.margin] disk_min = 0.3", margin)):
        p = qd.problem_from_toml_text(text + extra, name="high_rate_ten_plants")
        states = max(ct_states(P) for _, P, _ in p.plants)
        t, d = median_time(lambda p=p: qd.design_socp(p), 1)
        radii = d.info.get("sampled_loop", {}).get("plants", {})
        disk = d.info.get("time_specs", {}).get("dm:disk") or d.info.get("disk_margin") or {}
        table.add("design_socp, 26 kHz axis with ten [[plants]]",
                  f"{label}, {len(p.plants)} plants of {states} states", t, hinf=hinf,
                  check=f"{d.status}, certified {d.verified_gamma:.6f}, sampled loop stable on "
                        f"{sum(r < 1 for r in radii.values())} of {len(radii)} plants"
                        + (f", smallest disk margin {disk['alpha']:.3f}" if disk.get("alpha")
                           else "") + f"; {'under' if t < 60 else 'OVER'} 60 s")
    with tempfile.TemporaryDirectory() as tmp:
        spec = ROOT / "experiments" / "problems" / "measured_axis.toml"
        t, proc = run_process(cli() + ["compare", str(spec), "--out", tmp])
        table.add("qdesign compare measured_axis.toml --out DIR",
                  "whole process, default (two sweeps)", t, hinf=hinf,
                  check="exit 0" if proc.returncode == 0 else f"exit {proc.returncode}")


def ct_states(P) -> int:
    import control as ct

    return int(ct.ss(P).nstates)


def readme_pytest_argv() -> list[str]:
    """The pytest command of the README's quick start (as ``.ci/run`` reads it), as argv."""
    import shlex

    text = (ROOT / "README.md").read_text()
    block = text.split("## Quick start", 1)[1].split("```")[1]
    line = next(ln for ln in block.splitlines() if "pytest" in ln)
    cmd = next(part.strip() for part in line.split("&&") if "pytest" in part)
    argv = shlex.split(cmd)
    if argv[:3] != ["python3", "-m", "pytest"]:
        raise SystemExit(f"the README's test command is not python3 -m pytest: {cmd!r}")
    return [sys.executable, *argv[1:]]


def suite_rows(table, hinf, busy):
    """The README's default test suite, whole process, with and without the busy core."""
    argv = readme_pytest_argv() + ["-q", "-p", "no:cacheprovider"]
    for config in ("no other load (the busy process stopped)", "one other core busy"):
        if config.startswith("no other") and busy.proc is None:
            continue
        ctx = busy.paused() if config.startswith("no other") else contextmanager(
            lambda: (yield))()
        with ctx:
            t, proc = run_process(argv, cwd=ROOT, timeout=3600)
        last = (proc.stdout.strip().splitlines() or [""])[-1]
        table.add("default test suite (README's command)", f"whole process, {config}", t,
                  hinf=hinf, check=f"{last.strip('= ')}; "
                                   f"{'under' if t < 300 else 'OVER'} 5 min")


def worktree_of(rev):
    tmp = Path(tempfile.mkdtemp(prefix="qdesign-baseline-"))
    proc = subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tmp), rev],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        shutil.rmtree(tmp, ignore_errors=True)
        print(f"no previous-release rows: {proc.stderr.strip()}", file=sys.stderr)
        return None
    return tmp


def remove_worktree(path):
    if path is not None:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(path)],
                       capture_output=True)
        shutil.rmtree(path, ignore_errors=True)


def cpu_model() -> str:
    """The processor's name (``/proc/cpuinfo`` on Linux), its family and model where given.

    ``platform.processor()`` says ``x86_64`` on Linux; timings differ 1.8x between two
    2-core x86_64 machines of this project (an AMD EPYC and an Intel Xeon), so the table
    names the machine it was taken on.
    """
    fields = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            fields.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    name = fields.get("model name") or platform.processor() or platform.machine()
    if "cpu family" in fields and "model" in fields:
        name += f", family {fields['cpu family']} model {fields['model']}"
    return f"{name}, {platform.machine()}"


def write(table, args, t_total):
    import numpy
    from threadpoolctl import threadpool_info

    blas = sorted({f"{i['internal_api']} {i.get('version')}" for i in threadpool_info()
                   if i["user_api"] == "blas"})
    cpu = cpu_model()
    head = (f"Measured {datetime.now(UTC):%Y-%m-%d} by `python benchmarks/run.py"
            f"{' --quick' if args.quick else ''}{' --idle' if args.idle else ''}` in "
            f"{t_total / 60:.0f} min: {os.cpu_count()} cores ({cpu}), "
            f"Python {platform.python_version()}, numpy {numpy.__version__} ({', '.join(blas)}); "
            f"{'no other load' if args.idle else 'one other process busy on one core throughout'}"
            f"; medians of {args.repeat} runs (1 for the large problems and the unlimited "
            "rows). `x hinf`: the time over `design_hinf(paper)`'s with default threads in the "
            "same run (in process); the `ratio` of `qdesign compare paper` (no limit and single "
            f"thread aside) is to one hinf design run as a command (`{HINF_COMMAND}`) under "
            "the same load, process to process.")
    table_md = table.markdown()
    RESULTS.write_text("# Speed\n\n" + head + "\n\n" + "\n".join(table_md) + "\n\n"
                       + "Generated by `benchmarks/run.py`; do not edit by hand.\n")
    print(f"wrote {RESULTS}")
    if args.no_page:
        return
    text = PAGE.read_text()
    if BEGIN not in text or END not in text:
        print(f"{PAGE} has no {BEGIN} ... {END} block: not updated", file=sys.stderr)
        return
    block = "\n".join([BEGIN, head, "", *table_md, END])
    text = re.sub(re.escape(BEGIN) + r".*?" + re.escape(END), lambda m: block, text,
                  flags=re.S)
    PAGE.write_text(text)
    print(f"updated {PAGE}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 repeats, no previous release")
    ap.add_argument("--idle", action="store_true", help="no busy process")
    ap.add_argument("--repeat", type=int, default=None)
    ap.add_argument("--baseline", default=BASELINE, help="commit of the previous release")
    ap.add_argument("--no-page", action="store_true")
    ap.add_argument("--no-suite", action="store_true", help="leave out the test suite's rows")
    args = ap.parse_args()
    args.repeat = args.repeat or (3 if args.quick else 5)
    # stopped by SIGTERM or SIGHUP, the run unwinds as on an error: the previous release's
    # worktree is removed and the busy process stopped (they were left behind in /tmp)
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, lambda signum, frame: sys.exit(128 + signum))
    t0 = time.perf_counter()
    table = Table()
    base = None if args.quick else worktree_of(args.baseline)
    try:
        with busy_core(not args.idle) as busy:
            hinf = route_rows(table, args.repeat)
            start_rows(table, args.repeat, hinf)
            compare_rows(table, max(3, args.repeat // 2 + 1), hinf, busy)
            sim_rows(table, hinf)
            low_order_rows(table, hinf, args.repeat)
            bound_z_rows(table, hinf)
            large_rows(table, hinf, base, args.baseline)
            plants_rows(table, hinf)
            if not args.no_suite:
                suite_rows(table, hinf, busy)
    finally:
        remove_worktree(base)
    write(table, args, time.perf_counter() - t0)


if __name__ == "__main__":
    main()
