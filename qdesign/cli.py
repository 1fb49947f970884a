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


def main(argv=None) -> int:
    """Run the CLI; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return {"design": _cmd_design}[args.command](args)
    except ProblemError as exc:
        print(f"qdesign: error: {exc}", file=sys.stderr)
        return 2
    except QDesignError as exc:
        print(f"qdesign: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
