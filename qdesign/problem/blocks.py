"""A controller as engineers write it: zeros, poles and gain, or second-order sections, in s or z.

A ``[controller]`` table is one of

* ``num`` and ``den`` (descending powers of s; with ``dt_s``, of z): :mod:`qdesign.core.coeffs`;
* ``zeros_rad_s``, ``poles_rad_s`` and ``gain`` (in s), or ``zeros_z``, ``poles_z``, ``gain``
  and ``dt_s`` (in z): each root a number (real) or ``[re, im]`` (the pair ``re +- j im``),
  ``gain`` the factor of ``prod(s - z_i) / prod(s - p_i)`` (MATLAB's ``zpk`` convention);
* ``sections`` (and an optional ``gain``): rows ``[b0, b1, b2, a0, a1, a2]``, in s
  ``(b0 s^2 + b1 s + b2) / (a0 s^2 + a1 s + a2)``, in z (with ``dt_s``) scipy's ``sos``,
  ``(b0 + b1 z^-1 + b2 z^-2) / (a0 + a1 z^-1 + a2 z^-2)``.

A PID with four notches at 26 kHz is a degree-10 polynomial with coefficients from 0.07 to
7e41; as sections each factor keeps its own few digits. So the block is never multiplied out:
its state space is the series of its sections (:meth:`Block.matrices`, numpy only, so a bad
file is refused before python-control is imported), its poles and zeros are its sections'
roots, and a block in z gets its continuous equivalent by the inverse bilinear map in state
space (``A = (2/T)(A_d + I)^-1 (A_d - I)``, ...), whose Tustin discretisation at ``T`` (every
sampled loop's) is the block as given, to rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.errors import ProblemError

__all__ = ["Block", "is_block_table", "block_table", "BLOCK_KEYS", "multiplied_out",
           "ROOT_RTOL"]

# a plant given factored is multiplied out (the DOB inverts its polynomial model): refused when
# the product's roots move by more than this, relative to their size
ROOT_RTOL = 1e-6

ZPK_S = ("zeros_rad_s", "poles_rad_s")
ZPK_Z = ("zeros_z", "poles_z")
BLOCK_KEYS = (*ZPK_S, *ZPK_Z, "gain", "sections")


def is_block_table(table) -> bool:
    """True when a table gives its block as zeros/poles/gain or as sections."""
    return isinstance(table, dict) and any(k in table for k in BLOCK_KEYS)


def _finite(x, what):
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise ProblemError(f"{what} must be a finite number, got {x!r}")
    return float(x)


def _roots(raw, what) -> np.ndarray:
    """A list of roots, ``x`` real or ``[re, im]`` a conjugate pair, as complex numbers."""
    if not isinstance(raw, list):
        raise ProblemError(f"{what} must be a list of roots (a number, or [re, im] for the "
                           "pair re +- j im)")
    out = []
    for i, r in enumerate(raw):
        if isinstance(r, list):
            if len(r) != 2:
                raise ProblemError(f"{what}[{i}] must be [re, im], got {len(r)} numbers")
            re, im = _finite(r[0], f"{what}[{i}][0]"), _finite(r[1], f"{what}[{i}][1]")
            out += [complex(re, abs(im)), complex(re, -abs(im))] if im else [re, re]
        else:
            out.append(complex(_finite(r, f"{what}[{i}]")))
    return np.asarray(out, complex)


def _pair_sections(zeros: np.ndarray, poles: np.ndarray, z_domain: bool) -> np.ndarray:
    """Rows ``[b0, b1, b2, a0, a1, a2]`` of monic second-order factors, roots paired."""

    def quads(roots):
        roots = list(roots)
        cplx = [r for r in roots if r.imag > 0]
        reals = sorted((r.real for r in roots if r.imag == 0), key=abs)
        out = [[1.0, -2 * r.real, abs(r) ** 2] for r in cplx]
        while len(reals) >= 2:
            a, b = reals.pop(0), reals.pop(0)
            out.append([1.0, -(a + b), a * b])
        if reals:
            out.append([0.0, 1.0, -reals[0]])
        return out

    nq, dq = quads(zeros), quads(poles)
    n = max(len(nq), len(dq))
    one = [0.0, 0.0, 1.0]
    rows = []
    for i in range(n):
        b = nq[i] if i < len(nq) else one
        a = dq[i] if i < len(dq) else one
        rows.append(b + a)
    rows = np.asarray(rows, float).reshape(-1, 6)
    if z_domain:
        # descending powers of z, degree 2 each; divided by z^2 they are the same numbers in
        # powers of z^-1 (scipy's sos). A factor whose denominator has degree < 2 is shifted
        # so that a0 != 0 (its numerator has at most its degree: shifted alike, the ratio
        # keeps its value)
        for r in rows:
            shift = int(np.flatnonzero(r[3:] != 0)[0])
            r[:3] = np.concatenate([r[shift:3], np.zeros(shift)])
            r[3:] = np.concatenate([r[3 + shift:], np.zeros(shift)])
    return rows


def _section_matrices(b, a):
    """A minimal realisation of ``(b0 x^2 + b1 x + b2) / (a0 x^2 + a1 x + a2)`` (x = s or z).

    Leading zeros of ``a`` lower the degree (in s); common trailing zeros (a common factor x)
    cancel, so a first-order section in z written with ``b2 = a2 = 0`` has one state.
    """
    b, a = np.asarray(b, float), np.asarray(a, float)
    while a[-1] == 0.0 and b[-1] == 0.0:
        a, b = a[:-1], b[:-1]
    lead = int(np.flatnonzero(a != 0)[0])
    a, b = a[lead:], b[lead:] if not np.any(b[:lead]) else b
    if b.size > a.size:
        raise ProblemError("a section has more zeros than poles (improper)")
    b = np.concatenate([np.zeros(a.size - b.size), b]) / a[0]
    a = a / a[0]
    n = a.size - 1
    if n == 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[b[-1]]])
    D = b[0]
    c = b[1:] - D * a[1:]
    A = np.zeros((n, n))
    A[0, :] = -a[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    return A, B, c.reshape(1, n), np.array([[D]])


def _series(parts):
    """The series of SISO ``(A, B, C, D)`` realisations, first to last, in numpy."""
    A, B, C, D = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[1.0]])
    for A2, B2, C2, D2 in parts:  # u -> [first ... last] -> y: the next one takes y
        n1, n2 = A.shape[0], A2.shape[0]
        A = np.block([[A, np.zeros((n1, n2))], [B2 @ C, A2]])
        B = np.vstack([B, B2 @ D])
        C = np.hstack([D2 @ C, C2])
        D = D2 @ D
    return A, B, C, D


@dataclass(frozen=True)
class Block:
    """A SISO block kept factored: second-order sections and a gain, in s or in z.

    Attributes
    ----------
    sections : numpy.ndarray
        ``(n, 6)`` rows ``[b0, b1, b2, a0, a1, a2]`` (in s: descending powers of s; in z:
        scipy's ``sos``, powers of z^-1).
    gain : float
    dt : float or None
        The sample time of a block in z, None in s.
    what : str
        Its name in messages.
    """

    sections: np.ndarray
    gain: float
    dt: float | None
    what: str

    def _factor(self, row):
        """``(num, den)`` of one section in descending powers of its variable (s or z)."""
        return np.trim_zeros(np.asarray(row[:3], float), "f"), \
            np.trim_zeros(np.asarray(row[3:], float), "f")

    def zeros(self) -> np.ndarray:
        """Finite zeros, section by section (in s, or in z for a block in z)."""
        out = [np.roots(self._factor(r)[0]) for r in self.sections]
        return np.concatenate(out) if out else np.zeros(0, complex)

    def poles(self) -> np.ndarray:
        """Poles, section by section."""
        out = [np.roots(self._factor(r)[1]) for r in self.sections]
        return np.concatenate(out) if out else np.zeros(0, complex)

    @property
    def is_zero(self) -> bool:
        """True when the gain or a section's numerator is zero."""
        return self.gain == 0.0 or any(not np.any(r[:3]) for r in self.sections)

    @property
    def relative_degree(self) -> int:
        """Poles minus zeros (in z: of the block as a function of z)."""
        n_p = sum(self._factor(r)[1].size - 1 for r in self.sections)
        if self.dt is None:
            return n_p - sum(self._factor(r)[0].size - 1 for r in self.sections)
        # in z^-1 a section b0 + b1 z^-1 + b2 z^-2 over a0 + ...: proper iff a0 != 0; each
        # leading zero b0 = 0 is one sample of delay
        return sum(int(np.flatnonzero(np.asarray(r[:3]) != 0)[0]) for r in self.sections)

    def matrices_in_own_domain(self):
        """``(A, B, C, D)`` of the series of sections, in s or z as given (numpy only)."""
        parts = []
        for r in self.sections:
            b, a = (np.asarray(r[:3], float), np.asarray(r[3:], float))
            parts.append(_section_matrices(b, a))
        A, B, C, D = _series(parts)
        return A, B, C * self.gain, D * self.gain

    def matrices(self):
        """``(A, B, C, D)`` in s: as given, or the inverse bilinear map of a block in z.

        Raises
        ------
        ProblemError
            If a block in z has a pole at z = -1 (no continuous equivalent).
        """
        A, B, C, D = self.matrices_in_own_domain()
        if self.dt is None or A.size == 0:
            return A, B, C, D
        T = self.dt
        Ip = A + np.eye(A.shape[0])
        if np.min(np.abs(np.linalg.eigvals(Ip))) < 1e-9:
            raise ProblemError(f"{self.what} has a pole at z = -1: it has no continuous "
                               "equivalent (Tustin maps z = -1 to s = infinity)")
        X = np.linalg.solve(Ip, np.hstack([A - np.eye(A.shape[0]), B]))  # (A+I)^-1 [A-I, B]
        Ac, Bc = (2.0 / T) * X[:, :-1], (2.0 / T) * X[:, -1:]
        Cc = 2.0 * np.linalg.solve(Ip.T, C.T).T
        Dc = D - C @ X[:, -1:]
        return Ac, Bc, Cc, Dc

    def response(self, x) -> np.ndarray:
        """The block at ``x`` (``s`` values for a block in s, ``z`` for one in z)."""
        x = np.asarray(x, complex)
        out = np.full(x.shape, self.gain, complex)
        for r in self.sections:
            num, den = self._factor(r)
            if self.dt is not None:  # powers of z^-1
                xi = 1.0 / x
                out *= np.polyval(np.asarray(r[:3], float)[::-1], xi) / \
                    np.polyval(np.asarray(r[3:], float)[::-1], xi)
            else:
                out *= np.polyval(num, x) / np.polyval(den, x)
        return out


def block_table(table: dict, what: str, extra_keys=()) -> Block:
    """Parse zeros/poles/gain or sections (in s, or in z with ``dt_s``) into a :class:`Block`."""
    if "num" in table or "den" in table:
        raise ProblemError(f"[{what}] gives num/den and a factored form: give one")
    known = {*BLOCK_KEYS, "dt_s", *extra_keys}
    unknown = set(table) - known
    if unknown:
        raise ProblemError(f"[{what}] has unknown keys: {', '.join(sorted(unknown))}")
    dt = None
    if "dt_s" in table:
        dt = table["dt_s"]
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) \
                or not 1e-7 <= dt <= 10.0:
            raise ProblemError(f"{what}.dt_s must be a sample time from 1e-7 to 10 s, got "
                               f"{dt!r}")
        dt = float(dt)
    zpk_s, zpk_z = [k for k in ZPK_S if k in table], [k for k in ZPK_Z if k in table]
    if "sections" in table and (zpk_s or zpk_z):
        raise ProblemError(f"[{what}] gives sections and zeros/poles: give one")
    if zpk_s and dt is not None:
        raise ProblemError(f"[{what}] has dt_s: a block in z takes zeros_z and poles_z "
                           "(z-plane roots), not zeros_rad_s / poles_rad_s")
    if zpk_z and dt is None:
        raise ProblemError(f"[{what}] gives zeros_z / poles_z: a block in z needs its dt_s")
    gain = _finite(table.get("gain", 1.0), f"{what}.gain")
    if "sections" in table:
        raw = table["sections"]
        if not isinstance(raw, list) or not raw or not all(
                isinstance(r, list) and len(r) == 6 for r in raw):
            raise ProblemError(f"{what}.sections must be a non-empty list of rows [b0, b1, b2, "
                               "a0, a1, a2]")
        rows = np.asarray([[_finite(x, f"{what}.sections[{i}]") for x in r]
                           for i, r in enumerate(raw)], float)
        for i, r in enumerate(rows):
            if not np.any(r[3:]):
                raise ProblemError(f"{what}.sections[{i}] has a zero denominator")
            if dt is not None and r[3] == 0.0:
                raise ProblemError(f"{what}.sections[{i}]: a0 = 0 in z^-1 is not causal")
            if dt is None and np.trim_zeros(r[:3], "f").size > np.trim_zeros(r[3:], "f").size:
                raise ProblemError(f"{what}.sections[{i}] is improper (more zeros than poles)")
    else:
        if "gain" not in table:
            raise ProblemError(f"[{what}] gives zeros and poles: it needs its gain too")
        keys = ZPK_Z if dt is not None else ZPK_S
        zeros = _roots(table.get(keys[0], []), f"{what}.{keys[0]}")
        poles = _roots(table.get(keys[1], []), f"{what}.{keys[1]}")
        if zeros.size > poles.size:
            raise ProblemError(f"[{what}] has {zeros.size} zeros and {poles.size} poles: "
                               "improper")
        rows = _pair_sections(zeros, poles, dt is not None)
    blk = Block(rows, gain, dt, what)
    if blk.is_zero:
        raise ProblemError(f"{what} is identically zero")
    return blk


def multiplied_out(blk: Block) -> tuple[np.ndarray, np.ndarray]:
    """``(num, den)`` in descending powers of s of a block in s, its roots checked.

    For a plant: qdesign's plant models are polynomial (``P_n^-1``, ``Delta = P / P_n - 1``
    are formed from them), so a factored plant is multiplied out here, and refused when the
    product no longer holds the roots it was given (each within :data:`ROOT_RTOL`).
    """
    if blk.dt is not None:
        raise ProblemError(f"{blk.what} is given in z: a plant is continuous (zeros_rad_s, "
                           "poles_rad_s or sections in s)")
    num, den = np.array([blk.gain]), np.array([1.0])
    for r in blk.sections:
        b, a = blk._factor(r)  # noqa: SLF001 - the block's own factors
        num, den = np.polymul(num, b), np.polymul(den, a)
    # one common factor centres the coefficients' magnitudes on 1 (num/den unchanged): a
    # monic product of fourteen factors at 1e5 rad/s has coefficients to 1e70 and beyond
    mags = np.abs(np.concatenate([num, den]))
    mags = mags[mags > 0]
    scale = math.sqrt(float(mags.max()) * float(mags.min()))
    num, den = num / scale, den / scale
    for kind, poly, given in (("zeros", num, blk.zeros()), ("poles", den, blk.poles())):
        got = np.roots(poly) if poly.size > 1 else np.zeros(0, complex)
        for g in given:
            miss = float(np.min(np.abs(got - g))) / max(abs(g), 1.0) if got.size else np.inf
            if miss > ROOT_RTOL:
                raise ProblemError(
                    f"{blk.what}: multiplied out, its polynomial moves a root {g:.6g} by "
                    f"{miss:.2g} (relative; at most {ROOT_RTOL:g}): the plant model is "
                    "polynomial in qdesign; give a lower-order or better-scaled model")
    return num, den
