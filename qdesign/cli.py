"""Command-line front end (argparse). No math here: it parses, calls the library, reports.

Exit status: 0 when the run succeeded, 1 when it ran and failed (a solver, a diverging
simulation, a design that is not certified or breaks the problem's conditions: reported as
such, one line on stderr), 2 on bad input (one line on stderr, no traceback, no file
written). Arguments, output paths and the problem file are checked before any numerical work;
``--help`` and argument errors do not import the numerical stack.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import threading
import warnings
from pathlib import Path

from ._version import __version__
from .core.errors import ProblemError, QDesignError
from .core.threads import limit_by_environment

__all__ = ["main", "build_parser"]

METHODS = ("hinf", "socp", "nehari")
BASES = ("poles", "laguerre", "laguerre_fir", "nehari", "kautz", "fir")
FORMULATIONS = ("eq35", "separate", "closed_loop", "pointwise")
# the largest of qdesign.routes.socp's basis limits (the CLI imports no numerics at its door); the
# route refuses an order above its basis' own limit
MAX_ORDER_ARG = 256


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line and exit status 2."""

    def error(self, message):  # noqa: D102
        self.exit(2, f"qdesign: error: {' '.join(message.split())}\n")


def _number(text: str, lo: float, hi: float, what: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v) or not lo < v <= hi:
        raise argparse.ArgumentTypeError(f"{what} must be a finite number in ({lo:g}, {hi:g}], "
                                         f"got {text!r}")
    return v


def _positive_float(text: str) -> float:
    return _number(text, 0.0, 1e12, "the value")


def _rejection_db(text: str) -> float:
    return _number(text, 0.0, 120.0, "a rejection in dB")


def _cover_safety(text: str) -> float:
    v = _number(text, 0.0, 10.0, "a safety factor")
    if v < 1.0:
        raise argparse.ArgumentTypeError(f"a safety factor below 1 would not cover the data, "
                                         f"got {text!r}")
    return v


def _sample_time(text: str) -> float:
    v = _number(text, 0.0, 10.0, "a sample time in seconds")
    if v < 1e-7:
        raise argparse.ArgumentTypeError(f"a sample time below 1e-7 s is not supported, got "
                                         f"{text!r}")
    return v


def _freq_hz(text: str) -> float:
    v = _number(text, 0.0, 1e9, "a frequency in Hz")
    if v < 1e-4:
        raise argparse.ArgumentTypeError(f"a disturbance below 1e-4 Hz would need a simulation "
                                         f"of years, got {text!r}")
    return v


def _int_in(lo: int, hi: int):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if not lo <= v <= hi:
            if v < lo and lo == 1:
                raise argparse.ArgumentTypeError(f"must be at least 1, got {v}")
            raise argparse.ArgumentTypeError(f"must lie in [{lo}, {hi}], got {v}")
        return v

    return parse


def _add_design_args(d) -> None:
    from .problem.costs import hardable_keys

    d.add_argument("problem", help="'paper' or the path of a problem TOML file")
    d.add_argument("--method", choices=METHODS, default=None,
                   help="design route: socp (convex, the default: it imposes every condition "
                        "a problem states and designs in z at the problem's sample time), "
                        "hinf (the paper's eq. (36) via hinfsyn), nehari (the exact eq. (35) "
                        "optimum, rolled off)")
    d.add_argument("--basis", choices=BASES, default=None,
                   help="socp: basis for Q (default in z: nehari, the optimum's poles and 8 "
                        "Laguerre functions, where the bound in z applies, else laguerre; "
                        "continuous: poles)")
    d.add_argument("--dt", type=_sample_time, default=None, metavar="SECONDS",
                   help="socp: design Q_d in z at this sample time (default: the problem's "
                        "[loop] dt_s when it states one)")
    d.add_argument("--continuous", action="store_true",
                   help="socp: a continuous Q even when the problem has a sample time")
    d.add_argument("--formulation", choices=FORMULATIONS, default=None,
                   help="socp: eq35 (stacked cost), separate (eqs. 29, 34), closed_loop "
                        "(27, 31), pointwise (27 with the bound of eq. 32)")
    d.add_argument("--hard", action="append", default=[], metavar="COST",
                   choices=hardable_keys(),
                   help="socp: hold this cost <= 1 instead of <= gamma (repeatable)")
    d.add_argument("--q0", action="store_true", help="socp: impose Q(0) = 1")
    d.add_argument("--grid-points", type=_int_in(8, 200_000), default=None,
                   help="socp: points of the initial frequency grid")
    d.add_argument("--rho", type=_positive_float, default=None,
                   help="hinf: control weight of the regularised problem (default: swept)")
    d.add_argument("--order", type=_int_in(1, MAX_ORDER_ARG), default=None,
                   help="hinf: reduce Q to at most this order; socp: number of basis functions")
    d.add_argument("--max-order", type=_int_in(1, 64), default=None, metavar="K",
                   help="socp: a certified Q of at most K states (pole relocation)")
    d.add_argument("--search", choices=("full", "quick"), default=None,
                   help="socp --max-order: how hard the pole search works (default full; "
                   "quick: fewer evaluations, compare's low-order row)")
    d.add_argument("--gap", type=_positive_float, default=None, metavar="TOL",
                   help="socp: refine order and grid until the certified gap to the eq. (35) "
                        "lower bound is below TOL")
    d.add_argument("--timeout-s", type=_positive_float, default=None,
                   help="time limit of each hinfsyn call in seconds")
    d.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the design JSON")
    d.add_argument("--plot", type=Path, default=None, metavar="DIR", help="write PNG figures")


def build_parser() -> argparse.ArgumentParser:
    """The ``qdesign`` argument parser."""
    p = _Parser(prog="qdesign", description="Q-filter design for disturbance observers.")
    p.add_argument("--version", action="version", version=f"qdesign {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_design_args(sub.add_parser("design", help="design a Q filter and certify it"))

    m = sub.add_parser("simulate", help="simulate the problem's loop (or its [pod] model)")
    m.add_argument("problem", help="'paper' or the path of a problem TOML file")
    m.add_argument("--controller", action="append", default=None, metavar="NAME",
                   help="controller to run (repeatable): the problem's controller by its name "
                        "or 'C', its '+dobc' variant, 'pid', 'pid-i' (default: the controller "
                        "with and without the DOB; all four for a [pod] problem)")
    m.add_argument("--freq-hz", action="append", type=_freq_hz, default=None, metavar="F",
                   help="disturbance frequency in Hz (repeatable; default: [disturbance])")
    m.add_argument("--design", type=Path, default=None, metavar="DESIGN.json",
                   help="run the DOB with this saved design's Q exactly (instead of designing "
                        "one with --q-method)")
    m.add_argument("--q-method", choices=METHODS, default="socp",
                   help="route that designs the DOB's Q (default socp: in z at the problem's "
                        "sample time)")
    m.add_argument("--friction", choices=["lugre", "stribeck", "viscous", "off"], default=None,
                   help="[pod] problems: friction model")
    m.add_argument("--extra-delay-samples", type=_int_in(0, 1000), default=None, metavar="N",
                   help="loop delay beyond ZOH and the computation delay (default: [loop])")
    m.add_argument("--seed", type=_int_in(0, 2**31 - 1), default=0, help="seed of the noise")
    m.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the runs JSON")
    m.add_argument("--plot", type=Path, default=None, metavar="DIR", help="write PNG figures")

    c = sub.add_parser("compare", help="every design route side by side, certified and measured")
    c.add_argument("problem", help="'paper' or the path of a problem TOML file")
    c.add_argument("--out", type=Path, default=Path("compare_out"), metavar="DIR",
                   help="directory for compare.json, compare.csv and the figures")
    c.add_argument("--mc-samples", type=_int_in(1, 100_000), default=None,
                   help="Monte Carlo samples per design (default: [monte_carlo])")
    c.add_argument("--no-sim", action="store_true", help="skip the time-domain simulation")
    c.add_argument("--no-figures", action="store_true",
                   help="write compare.json, compare.csv and report.md without the figures "
                        "(a sweep's runs: drawing them is most of a small comparison's time)")
    c.add_argument("--seed", type=_int_in(0, 2**31 - 1), default=None)
    c.add_argument("--design", action="append", default=None, metavar="NAME=DESIGN.json",
                   help="also judge a saved design (qdesign design --json), its Q exactly as "
                        "saved, as row NAME (repeatable)")
    c.add_argument("--routes", default=None, metavar="LABEL[,LABEL...]",
                   help="only these rows of the comparison, by label (e.g. hinf,socp; "
                        "default: every route; the loop without DOB and --design always)")
    c.add_argument("--strict", action="store_true",
                   help="exit 1 when any design has no admissible Q (default: exit 0 once the "
                        "comparison is made and written, each design's status in its row)")
    c.add_argument("--jobs", type=_int_in(1, 64), default=None,
                   help="processes for the independent designs and simulations (default: "
                        "QDESIGN_JOBS, else the cores, at most 4; 1: no worker processes)")

    r = sub.add_parser("repro", help="regenerate paper_repro/REPORT.md and its figures")
    r.add_argument("--out", type=Path, default=Path("paper_repro"), metavar="DIR",
                   help="directory for REPORT.md and the figures")

    e = sub.add_parser("export", help="discrete filters of a design: JSON, C99 and numpy")
    e.add_argument("design", type=Path, help="a design JSON (qdesign design --json)")
    e.add_argument("--dt", type=_sample_time, default=None, metavar="SECONDS",
                   help="sample time of the loop the filters run in (default: the design's "
                        "own for a Q designed in z, else the problem's [loop] dt_s)")
    e.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    e.add_argument("--method", choices=["auto", "exact", "separate"], default=None,
                   help="DOB filters: exact (Q_d P_nd^-1, the simulator's), separate "
                        "(ZOH(Q P_n^-1)) or auto (default: the problem's [loop] dob_filters)")
    e.add_argument("--float32", action="store_true",
                   help="single-precision C (coefficients re-certified after rounding)")
    e.add_argument("--max-degradation", type=_positive_float, default=None, metavar="REL",
                   help="refuse when the re-certified eq. (35) of the implemented Q_d grows "
                        "by more than this (default 0.05)")
    e.add_argument("--force", action="store_true",
                   help="write a continuous design even when the degradation is above the "
                        "limit (a filter that fails its own check, breaks a condition of the "
                        "problem or destabilises its sampled loop is refused all the same)")

    b = sub.add_parser("bound", help="certified lower bound of eq. (35) for a problem")
    b.add_argument("problem", help="'paper' or the path of a problem TOML file")
    b.add_argument("--rtol", type=_positive_float, default=1e-10,
                   help="relative width of the bracket to reach")
    b.add_argument("--fit-order", type=_int_in(0, 32), default=None, metavar="K",
                   help="degree of the weights' fit of the bound in z (default 16; higher is "
                        "tighter and slower: 24 takes about 1 s, 32 up to 15 s)")
    b.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the bound JSON")

    rp = sub.add_parser("report", help="the report.md of a comparison, from its compare.json")
    rp.add_argument("compare_json", type=Path, metavar="COMPARE.json")
    rp.add_argument("--out", type=Path, default=None, metavar="FILE",
                    help="write it here (default: print it)")

    i = sub.add_parser("init", help="write a commented problem file that designs: a template, "
                                    "or fitted to measured sweeps (--from)")
    i.add_argument("path", type=Path, help="the TOML file to write")
    i.add_argument("--force", action="store_true", help="overwrite an existing file")
    i.add_argument("--from", dest="sweeps", type=Path, action="append", default=None,
                   metavar="SWEEP.csv", help="a measured sweep (freq_hz,re,im or "
                   "freq_hz,mag_db,phase_deg), repeatable: fit P_n and W_MD to them and write "
                   "them as [[measurements]]; also writes <name>_measured.png beside the file")
    i.add_argument("--order", type=_int_in(1, 6), default=None,
                   help="--from: poles of P_n (default: the lowest that explains the band "
                   "within 5%% rms)")
    i.add_argument("--rel-degree", type=_int_in(1, 6), default=None,
                   help="--from: relative degree of P_n (default: estimated)")
    i.add_argument("--band-hz", type=_positive_float, nargs=2, default=None,
                   metavar=("LO", "HI"), help="--from: the band P_n is fitted in (default: "
                   "to a third of the first resonance)")
    i.add_argument("--cover-order", type=_int_in(1, 6), default=None,
                   help="--from: the highest order of the covering weight W_MD; the tightest "
                   "of orders 1 to it is kept (default 4)")
    i.add_argument("--integrators", type=_int_in(1, 3), default=None, metavar="K",
                   help="--from: poles at the origin of the plant (a position from a current): "
                   "the fit takes them out of the data first")
    i.add_argument("--bandwidth-hz", type=_positive_float, default=None, metavar="F",
                   help="--from: the DOB bandwidth W_PD asks for, where |W_PD| = 1 (default: "
                   "the crossover of P_n C, else the top of the trusted band)")
    i.add_argument("--rejection-db", type=_rejection_db, default=None, metavar="DB",
                   help="--from: the rejection W_PD asks for below the bandwidth (default 40)")
    i.add_argument("--cover-safety", type=_cover_safety, default=None,
                   metavar="FACTOR", help="--from: multiply the tightest W_MD by FACTOR, "
                   "1 to 10 (room for what the sweeps did not see; default 1)")
    i.add_argument("--controller", default=None, metavar="NUM/DEN",
                   help="--from: the loop's controller, coefficients in descending powers of "
                   "s, comma-separated (e.g. 0.001,0.05/0.02,0); W_PD follows its crossover")
    i.add_argument("--dt-s", type=_positive_float, default=None,
                   help="--from: the loop's sample time (s), written to [loop]")
    i.add_argument("--no-figures", action="store_true",
                   help="--from: write the problem file without <name>_measured.png (fits of "
                   "many sweeps from a script: drawing it is a third of a fit's time)")
    return p


# --- checks before any work ---------------------------------------------------------------

# the files each command may write into its --out / --plot directory
_WRITES = {"design": {"q_bounds.png"},
           "simulate": {"time_responses.png", "suppression.png", "coupling.png"},
           "compare": {"compare.json", "compare.csv", "q_bounds.png", "open_loop.png",
                       "s_clo.png", "time_responses.png", "margins.png", "measured.png",
                       "step_specs.png", "plants_responses.png", "report.md"},
           "export": {"filters.json", "qdesign_filters.h", "qdesign_filters.c",
                      "qdesign_filters.py"},
           "repro": {"REPORT.md", "report_values.json"}}


def _inputs(args) -> list:
    """The files a command reads: its problem file, the problem's measurement files, a design."""
    out = []
    spec = getattr(args, "problem", None)
    if spec is not None and Path(spec).is_file():
        out.append(Path(spec))
        try:
            from .problem import check_problem_file

            out += [Path(m.source) for m in check_problem_file(spec)["measurements"]
                    if m.source not in ("inline", "frd")]
        except ProblemError:
            pass  # the problem's own check reports it, with its message
    design = getattr(args, "design", None)
    if isinstance(design, list):  # compare --design NAME=PATH
        out += [Path(spec.partition("=")[2]) for spec in design if "=" in spec]
    elif design is not None:
        out.append(Path(design))
    return [p.resolve() for p in out if p.exists()]


def _check_outputs(args) -> None:
    """Outputs writable, and none of them an input of the same command."""
    from .core.io import check_output_dir, check_output_file

    inputs = _inputs(args)
    for flag in ("json",):
        if getattr(args, flag, None) is not None:
            path = Path(getattr(args, flag))
            check_output_file(path, f"--{flag}")
            if path.resolve() in inputs:
                raise ProblemError(f"--{flag} {path} is an input of this command: it would be "
                                   "overwritten; write the output elsewhere")
    for flag in ("plot", "out"):
        if getattr(args, flag, None) is not None:
            directory = Path(getattr(args, flag))
            check_output_dir(directory, f"--{flag}")
            names = _WRITES.get(args.command, set())
            hit = [p for p in inputs if p.parent == directory.resolve() and p.name in names]
            if hit:
                raise ProblemError(f"--{flag} {directory} holds {hit[0].name}, an input of this "
                                   "command that it would overwrite; write the output elsewhere")


def _check_problem(spec, order=None, what: str = "--order") -> None:
    """The problem file, validated with numpy alone (before any design), and ``--order``."""
    from .problem import check_problem_file

    parts = check_problem_file(spec)
    r = parts["q_relative_degree"]
    if order is not None and order < r:
        raise ProblemError(f"order {order} is below the plant's relative degree {r}: "
                           "Q P_n^-1 would be improper")


def _design_kwargs(args):
    """The keyword arguments of the chosen route, refusing flags of another route."""
    own = {"hinf": {"rho", "order", "timeout_s"},
           "socp": {"basis", "dt", "continuous", "formulation", "hard", "q0", "grid_points",
                    "order", "max_order", "gap", "search"},
           "nehari": set()}[args.method]
    flags = {"rho": args.rho, "order": args.order, "timeout_s": args.timeout_s,
             "basis": args.basis, "dt": args.dt, "continuous": args.continuous or None,
             "formulation": args.formulation,
             "hard": args.hard or None, "q0": args.q0 or None, "grid_points": args.grid_points,
             "max_order": args.max_order, "gap": args.gap, "search": args.search}
    for k, v in flags.items():
        if v is not None and k not in own:
            raise ProblemError(f"--{k.replace('_', '-')} does not apply to --method "
                               f"{args.method}")
    kw = {k: v for k, v in flags.items() if v is not None and k in own}
    if "search" in kw and "max_order" not in kw:
        raise ProblemError("--search applies to the low-order search: give --max-order K")
    if "grid_points" in kw:
        kw["n_grid"] = kw.pop("grid_points")
    return kw


# --- commands -------------------------------------------------------------------------------

def _cmd_design(args) -> int:
    _check_outputs(args)
    default_route = args.method is None
    args.method = args.method or "socp"
    kwargs = _design_kwargs(args)
    _check_problem(args.problem, kwargs.get("order") if args.method == "hinf" else None)
    from .certified.status import SOLUTION_PRESENT
    from .core.io import write_json
    from .problem import load_problem
    from .routes import design

    problem = load_problem(args.problem)
    if default_route:
        where = "Q in s (--continuous)" if kwargs.get("continuous") else \
            "Q_d in z at the problem's sample time"
        print(f"route: socp (the default: it imposes every condition the problem states and "
              f"designs {where}; the paper's hinfsyn route is --method hinf)")
    d = design(problem, args.method, **kwargs)
    print(d)
    if d.status not in SOLUTION_PRESENT:
        why = d.info.get("status_reason") or d.info.get("error", "")
        print(f"qdesign: design failed: {d.status}: {why}", file=sys.stderr)
        return 1
    if args.plot is not None:  # figures first: a failure to plot leaves no JSON behind
        from .harness.plots import plot_q_bounds

        print(f"wrote {plot_q_bounds(problem, d, args.plot)}")
    if args.json is not None:
        write_json(args.json, d.to_dict())
        print(f"wrote {args.json}")
    return 0


def _cmd_simulate(args) -> int:
    _check_outputs(args)
    _check_problem(args.problem)
    from .harness.simulation import run_simulate_command
    from .problem import load_problem

    problem = load_problem(args.problem)
    return run_simulate_command(problem, args)


def _cmd_compare(args) -> int:
    _check_outputs(args)
    _check_problem(args.problem)
    from .harness.comparison import run_compare_command
    from .problem import load_problem

    return run_compare_command(load_problem(args.problem), args)


def _cmd_repro(args) -> int:
    _check_outputs(args)
    from .harness.repro import write_report

    for path in write_report(args.out, progress=lambda m: print(m, file=sys.stderr, flush=True)):
        print(f"wrote {path}")
    return 0


def _cmd_export(args) -> int:
    _check_outputs(args)
    from .loop.export import run_export_command

    return run_export_command(args)


def _cmd_bound(args) -> int:
    _check_outputs(args)
    _check_problem(args.problem)
    from .core.io import write_json
    from .loop.timespec import infeasibility_reason
    from .problem import load_problem
    from .routes.bound_z import discrete_lower_bound
    from .routes.nehari import bound_applies, lower_bound

    problem = load_problem(args.problem)
    if args.fit_order is not None and not problem.loop_dt_s:
        raise ProblemError("--fit-order is the bound in z's: the problem has no [loop] dt_s")
    res = lower_bound(problem, rtol=args.rtol)
    print(res)
    cond = bound_applies(problem, ["eq35"], [])
    payload = {**res.to_dict(), "applies_to_designs": None if cond else
               ("continuous" if problem.loop_dt_s else "all"), "why_not": cond}
    if cond:  # the problem's conditions: no design of it is judged against the bound
        print(f"  applies to this problem's designs: none ({cond})")
    elif problem.loop_dt_s:
        print("  applies to this problem's continuous designs (--continuous, hinf, nehari)")
        zb = discrete_lower_bound(problem, **({} if args.fit_order is None else
                                               {"fit_order": args.fit_order}))
        print(zb)
        why_z = bound_applies(problem, ["eq35"], [], problem.loop_dt_s)
        print(f"  applies to this problem's designs in z at dt = {zb.dt:g} s"
              + (f": none ({why_z})" if why_z else " (the default socp design)"))
        payload["bound_z"] = {**zb.to_dict(), "applies": not why_z, "why_not": why_z}
    if problem.specs is not None and problem.specs.step is not None:
        spec_why = infeasibility_reason(problem, dt=problem.dt_s)
        print(f"  {spec_why}" if spec_why else
              "  [specs.step]: no sample before Q_d acts breaks it (feasibility beyond that is "
              "decided by the design: an infeasible SOCP on a basis is that basis' verdict)")
        payload["specs_infeasible"] = spec_why
    if args.json is not None:
        write_json(args.json, payload)
        print(f"wrote {args.json}")
    return 0 if res.certified else 1


def _cmd_report(args) -> int:
    from .core.io import check_output_file, write_text
    from .harness.report import report_from_json

    if args.out is not None:
        check_output_file(args.out, "--out")
        if args.out.resolve() == args.compare_json.resolve():
            raise ProblemError("--out is the compare.json it reads")
    text = report_from_json(args.compare_json)
    if args.out is None:
        print(text, end="")
    else:
        print(f"wrote {write_text(args.out, text)}")
    return 0


def _cmd_init(args) -> int:
    from .problem.template import write_template

    fit_flags = [f for f, v in (("--order", args.order), ("--rel-degree", args.rel_degree),
                                ("--band-hz", args.band_hz), ("--controller", args.controller),
                                ("--dt-s", args.dt_s), ("--cover-order", args.cover_order),
                                ("--cover-safety", args.cover_safety),
                                ("--bandwidth-hz", args.bandwidth_hz),
                                ("--rejection-db", args.rejection_db),
                                ("--integrators", args.integrators),
                                ("--no-figures", args.no_figures or None)) if v is not None]
    if not args.sweeps:
        if fit_flags:
            raise ProblemError(f"{fit_flags[0]} needs --from SWEEP.csv")
        print(f"wrote {write_template(args.path, force=args.force)}")
        return 0
    from .harness.fromsweep import write_fitted

    for line in write_fitted(args.path, args.sweeps, force=args.force, order=args.order,
                             rel_degree=args.rel_degree, band_hz=args.band_hz,
                             cover_order=args.cover_order, cover_safety=args.cover_safety,
                             bandwidth_hz=args.bandwidth_hz, rejection_db=args.rejection_db,
                             integrators=args.integrators or 0,
                             controller=args.controller,
                             dt_s=args.dt_s, figure=not args.no_figures):
        print(line)
    return 0


COMMANDS = {"design": _cmd_design, "simulate": _cmd_simulate, "compare": _cmd_compare,
            "repro": _cmd_repro, "export": _cmd_export, "bound": _cmd_bound, "init": _cmd_init,
            "report": _cmd_report}


class _Terminated(BaseException):  # noqa: N818 - a signal, like KeyboardInterrupt
    """SIGTERM or SIGHUP received: unwinds like an interrupt (workers end with the pool)."""

    def __init__(self, signum):
        super().__init__(signum)
        self.signum = signum


def _signal_in(exc):
    """The ``_Terminated`` or ``KeyboardInterrupt`` an exception wraps, or None.

    A signal whose handler raises while Python runs ``__set_name__`` (a class being made: a
    signal during an import, e.g. matplotlib's) arrives wrapped in a RuntimeError.
    """
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, (_Terminated, KeyboardInterrupt)):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def _one_line(exc) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def main(argv=None) -> int:
    """Run the CLI; returns the exit status."""
    try:  # the BLAS thread variables first: the parser's choices already load numpy
        limit_by_environment()
    except ProblemError as exc:
        print(f"qdesign: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help, --version (0) and usage errors (2), already printed
        return int(exc.code or 0)

    def terminated(signum, frame):  # SIGTERM / SIGHUP end the run as an interrupt does
        raise _Terminated(signum)

    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, terminated)
    sys.unraisablehook = _redelivering(sys.unraisablehook)
    try:
        with warnings.catch_warnings():
            # numpy's and slycot's warnings would print before the one-line result; what
            # matters of them is in the design's notes
            warnings.simplefilter("ignore")
            return COMMANDS[args.command](args)
    except ProblemError as exc:
        print(f"qdesign: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except QDesignError as exc:
        print(f"qdesign: {type(exc).__name__}: {_one_line(exc)}", file=sys.stderr)
        return 1
    except MemoryError:
        print("qdesign: out of memory (the request is too large for this machine)",
              file=sys.stderr)
        return 1
    except (KeyboardInterrupt, _Terminated) as exc:
        return _ended_by(exc)
    except BrokenPipeError:  # the reader of stdout went away (qdesign ... | head)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception as exc:  # noqa: BLE001 - a bug must still not print a traceback
        sig = _signal_in(exc)
        if sig is not None:
            return _ended_by(sig)
        print(f"qdesign: internal error ({type(exc).__name__}: {_one_line(exc)}); please "
              "report it with the command line", file=sys.stderr)
        return 1


def _redelivering(hook):
    """An unraisable hook that delivers a signal Python could not raise again, silently.

    A signal whose handler raises while Python runs a weakref callback or a ``__del__``
    (matplotlib's transforms drop their children that way while a figure is drawn) has its
    exception printed with a traceback and ignored, and the run went on. Sent again 10 ms
    later (by a timer thread: raised from here, it would run inside this hook and be ignored
    the same way), the handler runs in the program itself.
    """
    def handle(unraisable):
        exc = unraisable.exc_value
        signum = exc.signum if isinstance(exc, _Terminated) else \
            signal.SIGINT if isinstance(exc, KeyboardInterrupt) else None
        if signum is None:
            hook(unraisable)
            return
        timer = threading.Timer(0.01, os.kill, (os.getpid(), signum))
        timer.daemon = True
        timer.start()
    return handle


def _ended_by(exc) -> int:
    """The line and the exit status of a run ended by Ctrl-C, SIGTERM or SIGHUP."""
    if isinstance(exc, KeyboardInterrupt):
        print("qdesign: interrupted", file=sys.stderr)
        return 130
    name = signal.Signals(exc.signum).name
    print(f"qdesign: terminated ({name}); nothing of this run's outputs is left "
          "half-written", file=sys.stderr)
    return 128 + exc.signum


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
