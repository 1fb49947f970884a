"""Command-line front end (argparse). No math here: it parses, calls the library, reports.

Exit status: 0 when the design succeeded, 1 when a solver failed (reported as such),
2 on bad input (one line on stderr, no traceback, no file written).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

from ._version import __version__
from .errors import ProblemError, QDesignError

__all__ = ["main", "build_parser"]


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line and exit status 2."""

    def error(self, message):  # noqa: D102
        self.exit(2, f"qdesign: error: {message}\n")


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not v > 0 or v != v or v == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text!r}")
    return v


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {v}")
    return v


def build_parser() -> argparse.ArgumentParser:
    """The ``qdesign`` argument parser."""
    p = _Parser(prog="qdesign", description="Q-filter design for disturbance observers.")
    p.add_argument("--version", action="version", version=f"qdesign {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    d = sub.add_parser("design", help="design a Q filter and certify it")
    d.add_argument("problem", help="'paper' or the path of a problem TOML file")
    d.add_argument("--method", choices=["hinf", "socp"], default="hinf",
                   help="design route (hinf: the paper's eq. (36) via hinfsyn; socp: convex)")
    d.add_argument("--basis", choices=["poles", "laguerre", "kautz", "fir"], default="poles",
                   help="socp: basis for Q")
    d.add_argument("--dt", type=_positive_float, default=None, metavar="SECONDS",
                   help="socp: sample time of a discrete design (fir, laguerre)")
    d.add_argument("--formulation", choices=["eq35", "separate", "closed_loop", "pointwise"],
                   default="eq35", help="socp: eq35 (stacked cost), separate (eqs. 29, 34), "
                   "closed_loop (27, 30), pointwise (27 with the bound of eq. 32)")
    d.add_argument("--hard", action="append", default=[], metavar="COST",
                   choices=["eq27", "eq29", "eq30", "eq34"],
                   help="socp: hold this cost <= 1 instead of <= gamma (repeatable)")
    d.add_argument("--q0", action="store_true", help="socp: impose Q(0) = 1")
    d.add_argument("--grid-points", type=_positive_int, default=None,
                   help="socp: points of the initial frequency grid")
    d.add_argument("--rho", type=_positive_float, default=None,
                   help="hinf: control weight of the regularised problem (default: swept)")
    d.add_argument("--order", type=_positive_int, default=None,
                   help="hinf: reduce Q to at most this order; socp: number of basis functions")
    d.add_argument("--timeout-s", type=_positive_float, default=60.0,
                   help="time limit of each hinfsyn call in seconds")
    d.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the design JSON")
    d.add_argument("--plot", type=Path, default=None, metavar="DIR", help="write PNG figures")

    m = sub.add_parser("simulate", help="simulate the gimbal pod with the four controllers")
    m.add_argument("problem", help="'paper' or the path of a problem TOML file")
    m.add_argument("--controller", action="append", default=None,
                   choices=["pid", "pid-i", "zero-type", "zero-type+dobc"],
                   help="controller to run (repeatable; default: all four)")
    m.add_argument("--freq-hz", action="append", type=_positive_float, default=None,
                   metavar="F", help="base disturbance frequency in Hz (repeatable; default: "
                   "0.5, 3 and 10)")
    m.add_argument("--q-method", choices=["hinf", "socp"], default="hinf",
                   help="route that designs the DOB's Q")
    m.add_argument("--friction", choices=["lugre", "stribeck", "viscous", "off"],
                   default="lugre", help="friction model")
    m.add_argument("--extra-delay-samples", type=int, default=None, metavar="N",
                   help="loop delay beyond ZOH and one sample of computation (default: the 3 "
                        "samples that give the paper's stated margins)")
    m.add_argument("--seed", type=int, default=0, help="seed of the gyro noise")
    m.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the runs JSON")
    m.add_argument("--plot", type=Path, default=None, metavar="DIR", help="write PNG figures")
    c = sub.add_parser("compare", help="both design routes side by side, certified and measured")
    c.add_argument("problem", help="'paper' or the path of a problem TOML file")
    c.add_argument("--out", type=Path, default=Path("compare_out"), metavar="DIR",
                   help="directory for compare.json, compare.csv and the figures")
    c.add_argument("--mc-samples", type=_positive_int, default=200,
                   help="Monte Carlo samples per design")
    c.add_argument("--no-sim", action="store_true", help="skip the time-domain simulation")
    c.add_argument("--seed", type=int, default=0)

    r = sub.add_parser("repro", help="regenerate paper_repro/REPORT.md and its figures")
    r.add_argument("--out", type=Path, default=Path("paper_repro"), metavar="DIR",
                   help="directory for REPORT.md and the figures")
    return p


def _check_output_paths(args) -> None:
    """Fail before any work if an output location cannot be written."""
    if args.json is not None:
        for parent in args.json.resolve().parents:
            if parent.exists() and not parent.is_dir():
                raise ProblemError(f"--json: {parent} is not a directory")
        if args.json.is_dir():
            raise ProblemError(f"--json: {args.json} is a directory")
    if args.plot is not None and args.plot.exists() and not args.plot.is_dir():
        raise ProblemError(f"--plot: {args.plot} exists and is not a directory")


def _write_json_atomic(path: Path, payload: dict) -> None:
    text = json.dumps(payload, indent=2, allow_nan=False)
    fd, tmp = tempfile.mkstemp(suffix=".json", dir=path.resolve().parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text + "\n")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _cmd_design(args) -> int:
    from .hinf import design_hinf
    from .problem import load_problem
    from .result import SOLUTION_PRESENT
    from .socp import DEFAULT_GRID_POINTS, design_socp

    _check_output_paths(args)
    problem = load_problem(args.problem)
    if args.method == "hinf":
        for flag in ("dt", "q0", "grid_points"):
            if getattr(args, flag):
                raise ProblemError(f"--{flag.replace('_', '-')} applies to --method socp only")
        design = design_hinf(problem, rho=args.rho, order=args.order, timeout_s=args.timeout_s)
    else:
        if args.rho is not None:
            raise ProblemError("--rho applies to --method hinf only")
        design = design_socp(problem, basis=args.basis, order=args.order, dt=args.dt,
                             formulation=args.formulation, hard=args.hard, q0=args.q0,
                             n_grid=args.grid_points or DEFAULT_GRID_POINTS)
    print(design)
    if design.status not in SOLUTION_PRESENT:
        print(f"qdesign: design failed: {design.status}: {design.info.get('error', '')}",
              file=sys.stderr)
        return 1
    if args.json is not None:
        args.json.resolve().parent.mkdir(parents=True, exist_ok=True)
        _write_json_atomic(args.json, design.to_dict())
        print(f"wrote {args.json}")
    if args.plot is not None:
        from .plots import plot_q_bounds

        args.plot.mkdir(parents=True, exist_ok=True)
        print(f"wrote {plot_q_bounds(problem, design, args.plot)}")
    return 0


def _cmd_simulate(args) -> int:
    import dataclasses

    from .problem import load_problem
    from .sim import GimbalParams
    from .sim.runs import DEFAULT_FREQS_HZ, design_q_for_dob, run_controllers

    _check_output_paths(args)
    if args.extra_delay_samples is not None and args.extra_delay_samples < 0:
        raise ProblemError(f"--extra-delay-samples must be >= 0, got {args.extra_delay_samples}")
    problem = load_problem(args.problem)
    if problem.controller is None:
        raise ProblemError("simulate needs the problem's [controller] (the zero-type C_v)")
    P = GimbalParams()
    P = P.with_(friction=dataclasses.replace(P.friction, model=args.friction))
    if args.extra_delay_samples is not None:
        P = P.with_(extra_delay_samples=args.extra_delay_samples)
    controllers = args.controller or ["pid", "pid-i", "zero-type", "zero-type+dobc"]
    freqs = args.freq_hz or list(DEFAULT_FREQS_HZ)
    q = design_q_for_dob(problem, args.q_method) if "zero-type+dobc" in controllers else None
    runs = run_controllers(problem, P, controllers, freqs, Q=q.Q if q else None, seed=args.seed)
    print(f"{'controller':16s} {'freq (Hz)':>9s} {'suppression (dB)':>17s} {'linear (dB)':>12s} "
          f"{'rms (deg/s)':>12s} {'peak (deg/s)':>13s}")
    for r, pred in runs:
        print(f"{r.controller:16s} {r.freq_hz:9.3g} {r.suppression_db:17.2f} {pred:12.2f} "
              f"{r.rms_deg_s:12.4f} {r.peak_deg_s:13.4f}")
    payload = {"runs": [r.summary() for r, _ in runs],
               "linear_prediction_db": [{"controller": r.controller, "freq_hz": r.freq_hz,
                                         "suppression_db": pred} for r, pred in runs],
               "q": None if q is None else {"method": q.method,
                                            "verified_gamma": q.verified_gamma,
                                            "order": q.order},
               "params": P.to_dict()}
    if args.json is not None:
        args.json.resolve().parent.mkdir(parents=True, exist_ok=True)
        from .result import _clean

        _write_json_atomic(args.json, _clean(payload))
        print(f"wrote {args.json}")
    if args.plot is not None:
        from .plots import plot_coupling, plot_suppression, plot_time_responses
        from .sim.runs import cross_coupling, sweep_suppression

        args.plot.mkdir(parents=True, exist_ok=True)
        print(f"wrote {plot_time_responses([r for r, _ in runs], args.plot)}")
        sweep = sweep_suppression(problem, P, controllers, Q=q.Q if q else None)
        print(f"wrote {plot_suppression(sweep, args.plot)}")
        cpl = [cross_coupling(problem, P, driven="el"), cross_coupling(problem, P, driven="az")]
        print(f"wrote {plot_coupling(cpl, args.plot)}")
    return 0


CSV_COLUMNS = ["method", "status", "verified_gamma", "gamma_lower_bound", "eq27", "eq29", "eq30",
               "eq34", "eq35", "rs_margin", "mc_fraction_stable", "mc_worst_0.5", "mc_worst_3",
               "mc_worst_10", "suppression_0.5", "suppression_3", "suppression_10",
               "linear_0.5", "linear_3", "linear_10", "noise_rms_gain", "q_gain_db_500hz",
               "order", "solve_time_s"]


def _csv_rows(rows):
    for r in rows:
        mc = r["monte_carlo"]
        worst = mc.get("worst_suppression_db", {}) or {}
        yield {"method": r["method"], "status": r["status"], "verified_gamma": r["verified_gamma"],
               "gamma_lower_bound": r["gamma_lower_bound"], **r["constraints"],
               "rs_margin": r["rs_margin"], "mc_fraction_stable": mc.get("fraction_stable"),
               **{f"mc_worst_{f}": worst.get(f) for f in ("0.5", "3", "10")},
               **{f"suppression_{f}": r["suppression_db"].get(f) for f in ("0.5", "3", "10")},
               **{f"linear_{f}": r["linear_suppression_db"].get(f) for f in ("0.5", "3", "10")},
               "noise_rms_gain": r["noise"].get("noise_rms_gain"),
               "q_gain_db_500hz": (r["noise"].get("q_gain_db_at_hz") or {}).get("500"),
               "order": r["order"], "solve_time_s": r["solve_time_s"]}


def _cmd_compare(args) -> int:
    import csv
    import io

    from .comparison import compare
    from .problem import load_problem

    if args.out.exists() and not args.out.is_dir():
        raise ProblemError(f"--out: {args.out} exists and is not a directory")
    problem = load_problem(args.problem)
    if problem.controller is None and not args.no_sim:
        raise ProblemError("compare simulates the pod, which needs the problem's [controller]; "
                           "give one or pass --no-sim")

    def say(msg):
        print(msg, file=sys.stderr, flush=True)

    result = compare(problem, simulate=not args.no_sim, mc_samples=args.mc_samples,
                     seed=args.seed, progress=say)
    print(result.table())
    args.out.mkdir(parents=True, exist_ok=True)
    payload = result.to_dict()
    _write_json_atomic(args.out / "compare.json", payload)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, lineterminator="\n")
    w.writeheader()
    from .result import _clean

    for row in _csv_rows(payload["rows"]):
        w.writerow({k: ("" if v is None else v) for k, v in _clean(row).items()})
    _write_text_atomic(args.out / "compare.csv", buf.getvalue())
    from .plots import plot_open_loop, plot_q_bounds, plot_s_clo, plot_time_responses

    designs = {k: d for k, d in result.designs.items() if d.Q is not None}
    written = [args.out / "compare.json", args.out / "compare.csv",
               plot_q_bounds(problem, list(designs.values()), args.out, labels=list(designs))]
    if problem.L is not None:
        written.append(plot_s_clo(problem, result, args.out))
        written.append(plot_open_loop(problem, designs, args.out))
    if result.sim_runs:
        runs = []
        for label, rs in result.sim_runs.items():
            for r in rs:
                runs.append(_relabel(r, label))
        written.append(plot_time_responses(runs, args.out))
    for path in written:
        print(f"wrote {path}")
    return 0


def _relabel(run, label):
    import dataclasses

    name = "zero-type" if label == "zero-type" else f"DOBC ({label})"
    return dataclasses.replace(run, controller=name)


def _write_text_atomic(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.resolve().parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _cmd_repro(args) -> int:
    from .repro import write_report

    if args.out.exists() and not args.out.is_dir():
        raise ProblemError(f"--out: {args.out} exists and is not a directory")
    for path in write_report(args.out, progress=lambda m: print(m, file=sys.stderr, flush=True)):
        print(f"wrote {path}")
    return 0


def main(argv=None) -> int:
    """Run the CLI; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        commands = {"design": _cmd_design, "simulate": _cmd_simulate, "compare": _cmd_compare,
                    "repro": _cmd_repro}
        return commands[args.command](args)
    except ProblemError as exc:
        print(f"qdesign: error: {exc}", file=sys.stderr)
        return 2
    except QDesignError as exc:
        print(f"qdesign: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
