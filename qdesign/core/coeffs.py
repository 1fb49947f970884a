"""Coefficient lists of a problem file, checked with numpy alone (no python-control yet).

A transfer function is a table ``{num = [...], den = [...]}`` in descending powers of s. Every
check that needs only the numbers (types, ranges, sizes, roots) lives here, so that a bad
problem file is refused before the numerical stack is imported.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import ProblemError

__all__ = ["coefficients", "Rational", "rational_table", "MAX_DEGREE", "COEFF_MIN", "COEFF_MAX",
           "AXIS_TOL", "fmt_roots"]

# Largest polynomial degree of any transfer function in a problem file.
MAX_DEGREE = 30
# Non-zero coefficients must lie in [COEFF_MIN, COEFF_MAX] in magnitude: products of two stay
# far from overflow and subnormals, and no physical model needs more range.
COEFF_MIN, COEFF_MAX = 1e-100, 1e100
# A root with real part above -AXIS_TOL * max(1, |r|) counts as on the imaginary axis.
AXIS_TOL = 1e-9


def coefficients(value, what: str) -> np.ndarray:
    """A coefficient list as a float array, leading zeros dropped.

    Raises
    ------
    ProblemError
        Unless ``value`` is a non-empty list of real numbers (not booleans, strings or nested
        lists), each finite and zero or of magnitude in ``[COEFF_MIN, COEFF_MAX]``, of
        degree at most :data:`MAX_DEGREE`.
    """
    if not isinstance(value, (list, tuple)):
        raise ProblemError(f"{what} must be a list of numbers, got {type(value).__name__} "
                           f"{value!r}")
    if not value:
        raise ProblemError(f"{what} is empty")
    out = []
    for i, c in enumerate(value):
        if isinstance(c, bool) or not isinstance(c, (int, float)):
            raise ProblemError(f"{what}[{i}] must be a real number, got "
                               f"{type(c).__name__} {c!r}")
        try:
            c = float(c)
        except OverflowError:  # a TOML integer beyond the float range
            c = math.inf
        if not math.isfinite(c):
            raise ProblemError(f"{what}[{i}] is {c}: NaN and inf are not allowed")
        if c != 0.0 and not COEFF_MIN <= abs(c) <= COEFF_MAX:
            raise ProblemError(f"{what}[{i}] = {c!r} is outside the supported magnitude range "
                               f"[{COEFF_MIN:g}, {COEFF_MAX:g}] (rescale the units)")
        out.append(c)
    a = np.asarray(out, float)
    nz = np.flatnonzero(a)
    a = a[nz[0]:] if nz.size else a[:0]
    if a.size - 1 > MAX_DEGREE:
        raise ProblemError(f"{what} has degree {a.size - 1}, above the supported maximum "
                           f"{MAX_DEGREE}")
    return a


def fmt_roots(roots) -> str:
    """Roots as short text: ``-1, -2+3j, -2-3j``."""
    return ", ".join(f"{complex(r).real:.6g}{complex(r).imag:+.6g}j"
                     if abs(complex(r).imag) > 0 else f"{complex(r).real:.6g}" for r in roots)


def closed_rhp(roots) -> np.ndarray:
    """The roots in the closed right half plane (the imaginary axis included)."""
    roots = np.atleast_1d(np.asarray(roots, complex))
    return roots[roots.real >= -AXIS_TOL * np.maximum(1.0, np.abs(roots))]


class Rational:
    """A SISO rational function as numpy coefficient arrays (descending powers of s).

    Attributes
    ----------
    num, den : numpy.ndarray
        Numerator and denominator; ``den`` is never zero, ``num`` may be (empty array).
    what : str
        Its name in messages.
    """

    def __init__(self, num: np.ndarray, den: np.ndarray, what: str):
        self.num, self.den, self.what = num, den, what

    @property
    def is_zero(self) -> bool:
        """True when the numerator is identically zero."""
        return self.num.size == 0

    @property
    def relative_degree(self) -> int:
        """``deg(den) - deg(num)`` (negative: improper)."""
        if self.is_zero:
            return self.den.size
        return (self.den.size - 1) - (self.num.size - 1)

    def zeros(self) -> np.ndarray:
        """Finite zeros (numpy roots of the numerator)."""
        return np.roots(self.num) if self.num.size > 1 else np.zeros(0, complex)

    def poles(self) -> np.ndarray:
        """Poles (numpy roots of the denominator)."""
        return np.roots(self.den) if self.den.size > 1 else np.zeros(0, complex)

    def value(self, s) -> np.ndarray:
        """The function at complex points ``s``."""
        s = np.asarray(s, complex)
        num = np.polyval(self.num, s) if self.num.size else np.zeros_like(s)
        return num / np.polyval(self.den, s)

    def require_stable(self, kind: str = "poles", why: str = "") -> None:
        """Raise unless every pole (or zero) lies in the open left half plane."""
        roots = self.poles() if kind == "poles" else self.zeros()
        bad = closed_rhp(roots)
        if bad.size:
            raise ProblemError(f"{self.what} has {kind} in the closed right half plane "
                               f"({fmt_roots(bad)}){': ' + why if why else ''}")


def rational_table(table, what: str, extra_keys=()) -> Rational:
    """Parse a ``{num, den}`` table into a :class:`Rational` (degree and range checked)."""
    if not isinstance(table, dict):
        raise ProblemError(f"[{what}] must be a table with 'num' and 'den'")
    for k in ("num", "den"):
        if k not in table:
            raise ProblemError(f"[{what}] has no '{k}' list")
    unknown = set(table) - {"num", "den", *extra_keys}
    if unknown:
        raise ProblemError(f"[{what}] has unknown keys: {', '.join(sorted(unknown))}")
    num = coefficients(table["num"], f"{what}.num")
    den = coefficients(table["den"], f"{what}.den")
    if den.size == 0:
        raise ProblemError(f"{what}.den is all zero")
    return Rational(num, den, what)


def cancel_common(num: np.ndarray, den: np.ndarray, rtol: float = 1e-7):
    """Remove the roots ``num`` and ``den`` share (to ``rtol``), e.g. a common integrator.

    Used for ``Delta = P_i / P_n - 1`` of two plants with the same poles at the origin,
    whose numerator then vanishes there; the small polynomials of a problem file keep their
    roots accurate enough for this.
    """
    zn = list(np.roots(num)) if num.size > 1 else []
    zd = list(np.roots(den)) if den.size > 1 else []
    kept_d = []
    for p in zd:
        dist = [abs(p - z) for z in zn]
        if dist and min(dist) <= rtol * max(1.0, abs(p)):
            zn.pop(int(np.argmin(dist)))
        else:
            kept_d.append(p)
    k = num[0] / den[0]
    n = np.real(np.poly(zn)) * k if zn else np.array([k])
    d = np.real(np.poly(kept_d)) if kept_d else np.array([1.0])
    return n, d
