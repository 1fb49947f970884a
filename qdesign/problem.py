"""Problem files: loading and validating the TOML description of a Q-filter design problem.

A problem file holds transfer functions as tables with ``num`` and ``den`` (coefficients
in descending powers of s)::

    name = "paper"
    [plant]            # nominal plant P_n of the DOB (required)
    [controller]       # feedback controller C (optional)
    [pseudo_plant]     # P~ of eq. (26) for the hinfsyn route (optional)
    [loop]             # optional L overriding C*P_n in eqs. (27)-(33)
    [weights.W_PD]     # weight on 1-Q, eq. (29) (required)
    [weights.W_MD]     # weight on Q, eq. (34) (required; may be improper)
    [weights.W_P]      # closed-loop weights of eq. (23) (optional)
    [weights.W_M]
    [weights.W_T]      # bound on |Delta| for robust stability ||W_T Q|| < 1 (optional)
    [[plants]]         # more plants Q must keep the DOB stable for (optional, repeatable):
    name = "ccw"       #   multi-model robustness, |Delta_i Q| < 1 with Delta_i = P_i/P_n - 1
    num = [...]
    den = [...]

The name ``paper`` selects the embedded problem of the paper's Section IV.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path

import control as ct
import numpy as np

from .errors import ProblemError
from .lti import improper_degree, relative_degree, tf_from_coeffs

__all__ = ["Problem", "load_problem", "problem_from_dict", "problem_from_toml_text",
           "embedded_data",
           "EMBEDDED_PROBLEMS"]

EMBEDDED_PROBLEMS = ("paper",)

TOP_LEVEL_KEYS = {"name", "description", "plant", "controller", "pseudo_plant", "loop",
                  "weights", "design", "plants"}
WEIGHT_NAMES = ("W_PD", "W_MD", "W_P", "W_M", "W_T")
REQUIRED_WEIGHTS = ("W_PD", "W_MD")

# A pole or zero with real part above -_AXIS_TOL * max(1, |p|) counts as on the axis.
_AXIS_TOL = 1e-9


@dataclass(frozen=True)
class Problem:
    """A validated Q-filter design problem.

    Attributes
    ----------
    name : str
        Problem name (the file's ``name``, or the file stem).
    plant : control.TransferFunction
        Nominal plant ``P_n`` (proper, minimum phase: ``P_n^-1`` must be stable).
    weights : dict[str, control.TransferFunction]
        ``W_PD`` and ``W_MD`` always; ``W_P``, ``W_M`` and ``W_T`` when given.
    controller : control.TransferFunction or None
        Feedback controller ``C``.
    pseudo_plant : control.TransferFunction or None
        ``P~`` of eq. (26) for the hinfsyn route.
    loop : control.TransferFunction or None
        Open loop ``L`` of eqs. (27)-(33) when it overrides ``C P_n``.
    plants : tuple of (str, control.TransferFunction, control.TransferFunction)
        Extra plants ``(name, P_i, Delta_i)`` with ``Delta_i = P_i / P_n - 1``, for
        multi-model robust stability (the ``[[plants]]`` array).
    design : dict
        Free-form options of the design routes (the ``[design]`` table).
    source : str
        Where the problem came from (``"embedded:paper"`` or a path).
    """

    name: str
    plant: ct.TransferFunction
    weights: dict
    controller: ct.TransferFunction | None = None
    pseudo_plant: ct.TransferFunction | None = None
    loop: ct.TransferFunction | None = None
    plants: tuple = ()
    design: dict = field(default_factory=dict)
    description: str = ""
    source: str = ""

    @property
    def W_PD(self) -> ct.TransferFunction:  # noqa: N802 - the paper's symbol
        """Weight on ``1 - Q`` of eq. (29)."""
        return self.weights["W_PD"]

    @property
    def W_MD(self) -> ct.TransferFunction:  # noqa: N802
        """Weight on ``Q`` of eq. (34)."""
        return self.weights["W_MD"]

    @cached_property
    def L(self) -> ct.TransferFunction | None:  # noqa: N802
        """Open loop of eqs. (27)-(33): the ``[loop]`` table, else ``C P_n``, else None."""
        if self.loop is not None:
            return self.loop
        if self.controller is not None:
            return ct.tf(ct.series(ct.ss(self.controller), ct.ss(self.plant)))
        return None

    @property
    def relative_degree(self) -> int:
        """Relative degree of ``P_n``; every admissible Q has at least this one."""
        return relative_degree(self.plant)


def _check_finite(obj, path="") -> None:
    """Reject NaN and inf anywhere in the parsed file (tomllib accepts ``nan`` and ``inf``)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            _check_finite(v, f"{path}.{k}" if path else k)
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            _check_finite(v, f"{path}[{i}]")
    elif isinstance(obj, float) and not math.isfinite(obj):
        raise ProblemError(f"{path} is {obj}: NaN and inf are not allowed")


def _fmt_roots(roots) -> str:
    return ", ".join(f"{complex(r).real:.6g}{complex(r).imag:+.6g}j" if abs(complex(r).imag) > 0
                     else f"{complex(r).real:.6g}" for r in roots)


def _closed_rhp(roots) -> np.ndarray:
    roots = np.atleast_1d(np.asarray(roots, complex))
    return roots[roots.real >= -_AXIS_TOL * np.maximum(1.0, np.abs(roots))]


def _tf_table(data: dict, key: str, what: str) -> ct.TransferFunction:
    table = data.get(key)
    if not isinstance(table, dict):
        raise ProblemError(f"[{what}] must be a table with 'num' and 'den'")
    for k in ("num", "den"):
        if k not in table:
            raise ProblemError(f"[{what}] has no '{k}' list")
    unknown = set(table) - {"num", "den"}
    if unknown:
        raise ProblemError(f"[{what}] has unknown keys: {', '.join(sorted(unknown))}")
    return tf_from_coeffs(table["num"], table["den"], what=what)


def problem_from_dict(data: dict, *, name: str = "problem", source: str = "") -> Problem:
    """Validate a parsed problem file and build a :class:`Problem`.

    Parameters
    ----------
    data : dict
        The parsed TOML document.
    name : str
        Fallback name when the document has none.
    source : str
        Where it came from, for messages.

    Returns
    -------
    Problem

    Raises
    ------
    ProblemError
        On a missing required table, NaN or inf, an empty or all-zero denominator, an
        improper plant, a plant with zeros in the closed right half plane (``P_n^-1`` must
        be stable), a weight with a pole in the closed right half plane, an improper
        ``W_PD``, or a pseudo plant of lower relative degree than the plant.
    """
    if not isinstance(data, dict):
        raise ProblemError("a problem file must be a TOML table")
    _check_finite(data)
    unknown = set(data) - TOP_LEVEL_KEYS
    if unknown:
        raise ProblemError(f"unknown top-level keys: {', '.join(sorted(unknown))}")
    if "plant" not in data:
        raise ProblemError("missing required table [plant]")
    weights_data = data.get("weights")
    if not isinstance(weights_data, dict):
        raise ProblemError("missing required table [weights] (with W_PD and W_MD)")
    for w in REQUIRED_WEIGHTS:
        if w not in weights_data:
            raise ProblemError(f"missing required table [weights.{w}]")
    unknown_w = set(weights_data) - set(WEIGHT_NAMES)
    if unknown_w:
        raise ProblemError(f"unknown weights: {', '.join(sorted(unknown_w))}; "
                           f"known: {', '.join(WEIGHT_NAMES)}")

    plant = _tf_table(data, "plant", "plant")
    if not np.any(np.squeeze(plant.num[0][0])):
        raise ProblemError("plant numerator is zero: P_n^-1 does not exist")
    r_plant = relative_degree(plant)
    if r_plant < 0:
        raise ProblemError(f"plant is improper (relative degree {r_plant}): "
                           "numerator degree exceeds denominator degree")
    bad = _closed_rhp(ct.zeros(plant))
    if bad.size:
        raise ProblemError(f"plant has zeros in the closed right half plane ({_fmt_roots(bad)}): "
                           "non-minimum-phase, P_n^-1 would be unstable")

    weights = {}
    for w in WEIGHT_NAMES:
        if w not in weights_data:
            continue
        W = _tf_table(weights_data, w, f"weights.{w}")
        if not np.any(np.squeeze(W.num[0][0])):
            raise ProblemError(f"weights.{w} is identically zero")
        bad = _closed_rhp(ct.poles(W))
        if bad.size:
            raise ProblemError(f"weights.{w} has poles in the closed right half plane "
                               f"({_fmt_roots(bad)}): a weight must be stable")
        weights[w] = W
    if improper_degree(weights["W_PD"]) > 0:
        raise ProblemError("weights.W_PD is improper: W_PD (1 - Q) would be unbounded, "
                           "since 1 - Q tends to 1 at high frequency")
    excess_md = improper_degree(weights["W_MD"])

    controller = _tf_table(data, "controller", "controller") if "controller" in data else None
    if controller is not None and relative_degree(controller) < 0:
        raise ProblemError("controller is improper")
    loop = _tf_table(data, "loop", "loop") if "loop" in data else None
    if loop is not None and relative_degree(loop) < 0:
        raise ProblemError("loop is improper")

    pseudo = _tf_table(data, "pseudo_plant", "pseudo_plant") if "pseudo_plant" in data else None
    if pseudo is not None:
        r_pseudo = relative_degree(pseudo)
        if r_pseudo < r_plant:
            raise ProblemError(f"pseudo_plant has relative degree {r_pseudo}, below the plant's "
                               f"{r_plant}: Q = P~K/(1+P~K) would make Q P_n^-1 improper")
        if r_pseudo < excess_md:
            raise ProblemError(f"pseudo_plant has relative degree {r_pseudo}, below the excess "
                               f"{excess_md} of W_MD: W_MD P~ of eq. (36) would be improper")
        for kind, roots in (("poles", ct.poles(pseudo)), ("zeros", ct.zeros(pseudo))):
            bad = _closed_rhp(roots)
            if bad.size:
                raise ProblemError(f"pseudo_plant has {kind} in the closed right half plane "
                                   f"({_fmt_roots(bad)}): eq. (26) needs P~ stable and minimum "
                                   "phase")

    plants = []
    extra = data.get("plants", [])
    if not isinstance(extra, list) or not all(isinstance(t, dict) for t in extra):
        raise ProblemError("plants must be an array of tables ([[plants]]) with num and den")
    for i, table in enumerate(extra):
        pname = table.get("name", f"plant{i + 1}")
        what = f"plants[{i}] ({pname})"
        if not isinstance(pname, str) or not pname:
            raise ProblemError(f"plants[{i}].name must be a non-empty string")
        if any(pname == n for n, _, _ in plants):
            raise ProblemError(f"plants[{i}]: duplicate name {pname!r}")
        body = {k: v for k, v in table.items() if k != "name"}
        P_i = _tf_table({"p": body}, "p", what)
        if relative_degree(P_i) < r_plant:
            raise ProblemError(f"{what} has relative degree {relative_degree(P_i)}, below P_n's "
                               f"{r_plant}: Delta = P/P_n - 1 would be improper")
        # Delta_i = (N_i D_n - N_n D_i) / (N_n D_i); minreal on these small polynomials removes
        # the poles P_i shares with P_n (an integrator, say)
        n_i, d_i = np.squeeze(P_i.num[0][0]), np.squeeze(P_i.den[0][0])
        n_n, d_n = np.squeeze(plant.num[0][0]), np.squeeze(plant.den[0][0])
        num = np.polysub(np.polymul(n_i, d_n), np.polymul(n_n, d_i))
        Delta = ct.minreal(ct.tf(num, np.polymul(n_n, d_i)), verbose=False)
        if not np.any(np.abs(np.squeeze(Delta.num[0][0])) > 0):
            raise ProblemError(f"{what} equals the nominal plant")
        bad = _closed_rhp(ct.poles(Delta))
        if bad.size:
            raise ProblemError(f"{what}: Delta = P/P_n - 1 has poles in the closed right half "
                               f"plane ({_fmt_roots(bad)}); the small-gain test needs it stable")
        plants.append((pname, P_i, Delta))

    design = data.get("design", {})
    if not isinstance(design, dict):
        raise ProblemError("[design] must be a table")
    pname = data.get("name", name)
    if not isinstance(pname, str) or not pname:
        raise ProblemError("name must be a non-empty string")
    return Problem(name=pname, plant=plant, weights=weights, controller=controller,
                   pseudo_plant=pseudo, loop=loop, plants=tuple(plants), design=dict(design),
                   description=str(data.get("description", "")), source=source)


def embedded_data(name: str) -> dict:
    """The parsed TOML of an embedded problem, to modify and pass to :func:`problem_from_dict`.

    Examples
    --------
    >>> d = embedded_data("paper")
    >>> d["weights"]["W_PD"]["num"]
    [5.0, 300.0]
    """
    if name not in EMBEDDED_PROBLEMS:
        raise ProblemError(f"no embedded problem {name!r}; known: {', '.join(EMBEDDED_PROBLEMS)}")
    text = resources.files("qdesign.problems").joinpath(f"{name}.toml").read_text("utf-8")
    return tomllib.loads(text)


def problem_from_toml_text(text: str, *, name: str = "problem", source: str = "") -> Problem:
    """Parse and validate a problem given as TOML text (see :func:`problem_from_dict`)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError(f"{source or name} is not valid TOML: {exc}") from None
    return problem_from_dict(data, name=name, source=source)


def load_problem(spec: str | Path) -> Problem:
    """Load a problem by embedded name (``"paper"``) or from a TOML file.

    Parameters
    ----------
    spec : str or pathlib.Path
        ``"paper"`` or the path of a problem file.

    Returns
    -------
    Problem

    Raises
    ------
    ProblemError
        If the file does not exist, is not valid TOML, or fails validation.

    Examples
    --------
    >>> p = load_problem("paper")
    >>> p.name, p.relative_degree
    ('paper', 2)
    """
    if isinstance(spec, str) and spec in EMBEDDED_PROBLEMS:
        text = resources.files("qdesign.problems").joinpath(f"{spec}.toml").read_text("utf-8")
        source, stem = f"embedded:{spec}", spec
    else:
        path = Path(spec)
        if not path.is_file():
            raise ProblemError(f"no problem file at {path} (and not an embedded name: "
                               f"{', '.join(EMBEDDED_PROBLEMS)})")
        text = path.read_text("utf-8")
        source, stem = str(path), path.stem
    return problem_from_toml_text(text, name=stem, source=source)
