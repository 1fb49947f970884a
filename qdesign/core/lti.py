"""Small helpers over python-control: coefficients <-> LTI objects, relative degree, zpk.

Interconnections are built in state space (never by multiplying polynomials): the Q filters
met here have poles spread over ten decades, where polynomial coefficients lose all accuracy.
"""

from __future__ import annotations

import warnings

import numpy as np

from .errors import ProblemError
from .heavy import ct, sla

__all__ = [
    "diagonal_scaling",
    "section_ss",
    "sorted_roots",
    "tf_from_coeffs",
    "relative_degree",
    "zeros",
    "improper_degree",
    "freqresp",
    "ss_response",
    "response_and_derivative",
    "Resolvent",
    "balance",
    "zpk_data",
    "zpk_to_ss",
    "weighted",
    "stack_outputs",
    "ss_to_dict",
    "ss_from_dict",
    "is_stable",
    "pair_roots",
    "dc_gain",
]

# A zero this much larger in modulus than the largest pole is taken for a numerical
# artefact of ab08nd (a zero at infinity), not a finite zero.
_INFINITE_ZERO_RATIO = 1e8


def _strip(coeffs: np.ndarray) -> np.ndarray:
    """Drop leading zeros of a coefficient vector (descending powers)."""
    nz = np.flatnonzero(coeffs)
    return coeffs[nz[0]:] if nz.size else coeffs[:0]


def tf_from_coeffs(num, den, *, what: str = "transfer function", dt=None) -> ct.TransferFunction:
    """Build a SISO transfer function from coefficient lists in descending powers of s.

    Parameters
    ----------
    num, den : sequence of float
        Numerator and denominator coefficients, highest power first.
    what : str
        Name used in error messages (e.g. ``"plant"``, ``"weights.W_PD"``).
    dt : float or None
        Sample time for a discrete-time system (None: continuous).

    Returns
    -------
    control.TransferFunction
        The system; improper systems are allowed (weights such as the paper's W_MD).

    Raises
    ------
    ProblemError
        If a list is empty, not numeric, holds NaN or inf, or the denominator is all zero.

    Examples
    --------
    >>> G = tf_from_coeffs([2.2], [7.5e-5, 0.076, 1.0], what="plant")
    >>> relative_degree(G)
    2
    """
    arrays = {}
    for label, c in (("num", num), ("den", den)):
        try:
            a = np.asarray(c, dtype=float).ravel()
        except (TypeError, ValueError):
            raise ProblemError(f"{what}.{label} must be a list of numbers, got {c!r}") from None
        if a.size == 0:
            raise ProblemError(f"{what}.{label} is empty")
        if not np.all(np.isfinite(a)):
            raise ProblemError(f"{what}.{label} holds NaN or inf: {list(a)}")
        arrays[label] = a
    den_s = _strip(arrays["den"])
    if den_s.size == 0:
        raise ProblemError(f"{what}.den is all zero")
    num_s = _strip(arrays["num"])
    if num_s.size == 0:
        num_s = np.zeros(1)
    return ct.tf(num_s, den_s) if dt is None else ct.tf(num_s, den_s, dt)


def improper_degree(W: ct.TransferFunction) -> int:
    """Return deg(num) - deg(den) of a SISO transfer function (> 0 means improper)."""
    num = _strip(np.atleast_1d(np.squeeze(W.num[0][0])).astype(float))
    den = _strip(np.atleast_1d(np.squeeze(W.den[0][0])).astype(float))
    return (num.size - 1) - (den.size - 1)


def sorted_roots(roots) -> np.ndarray:
    """Roots by real part, then imaginary part, real parts compared to 1e-9 of the largest.

    A conjugate pair keeps its order when rounding moves one real part by an ulp
    (``np.sort_complex`` would swap the pair).
    """
    r = np.asarray(roots, complex).ravel()
    if r.size < 2:
        return r
    scale = max(float(np.max(np.abs(r))), 1e-300)
    return r[np.lexsort((r.imag, np.round(r.real / scale, 9)))]


def zeros(sys) -> np.ndarray:
    """Finite transmission zeros of a SISO state-space system (QZ on the Rosenbrock pencil).

    ``control.zeros`` (slycot ab08nd) misses the finite zeros of a Q whose poles span
    -59 to -4e11 (it returns none for such a cascade); the generalized eigenvalues of
    ``[[A, B], [C, D]] - s [[I, 0], [0, 0]]`` keep them. Eigenvalues larger than ``1e8``
    times the largest pole are images of zeros at infinity and are dropped.
    """
    sys = ct.ss(sys)
    n = sys.nstates
    if n == 0:
        return np.zeros(0, complex)
    M = np.block([[sys.A, sys.B], [sys.C, sys.D]])
    N = np.zeros_like(M)
    N[:n, :n] = np.eye(n)
    with np.errstate(divide="ignore", invalid="ignore"):
        ev = sla.eigvals(M, N)
    scale = max(1.0, float(np.max(np.abs(np.linalg.eigvals(sys.A)))))
    ev = ev[np.isfinite(ev)]
    ev = ev[np.abs(ev) < _INFINITE_ZERO_RATIO * scale]
    # a strictly proper system of relative degree r has at most n - r finite zeros; the
    # pencil's images of the zeros at infinity can fall below the ratio (a hinf Q with C B = 0
    # exactly gave a pair at +-1.45e13 beside poles up to 3.5e5, and its zpk a gain of 0):
    # the largest beyond n - r go, r read from the Markov parameters
    keep = n - _markov_degree(sys)
    if ev.size > keep:
        ev = ev[np.argsort(np.abs(ev), kind="stable")[:max(keep, 0)]]
    return sorted_roots(ev)


def _markov_degree(sys) -> int:
    """The first ``k`` with ``C A^(k-1) B != 0`` exactly (0 when ``D`` is not), at most n.

    Exactly: a Markov parameter that the realisation's structure makes zero is 0.0 in
    floating point; one that is small only against a wide spread of poles (4e11 beside 59)
    is not, and a tolerance would take it for zero. So this bounds the relative degree from
    below, never above it.
    """
    if float(sys.D[0, 0]) != 0.0:
        return 0
    A, B, C = (np.asarray(M, float) for M in (sys.A, sys.B, sys.C))
    v = B
    for k in range(1, sys.nstates + 1):
        if float((C @ v)[0, 0]) != 0.0:
            return k
        v = A @ v
    return sys.nstates


def relative_degree(sys) -> int:
    """Relative degree of a SISO system: number of poles minus number of finite zeros.

    Parameters
    ----------
    sys : control.TransferFunction or control.StateSpace
        SISO system, continuous or discrete (for discrete systems this is the delay in samples).

    Returns
    -------
    int
        ``deg(den) - deg(num)``; negative for an improper transfer function. A zero system
        has relative degree ``sys.nstates + 1`` by convention.

    Notes
    -----
    For state space, the finite zeros are those of :func:`zeros`.
    """
    if isinstance(sys, ct.TransferFunction):
        num = _strip(np.atleast_1d(np.squeeze(sys.num[0][0])).astype(float))
        den = _strip(np.atleast_1d(np.squeeze(sys.den[0][0])).astype(float))
        if num.size == 0:
            return den.size
        return (den.size - 1) - (num.size - 1)
    sys = ct.ss(sys)
    n = sys.nstates
    if abs(sys.D[0, 0]) > 0:
        return 0
    if n == 0:
        return 1
    return n - zeros(sys).size


def _dense_response(sys, x, out):
    """Batched LU solves, in chunks of bounded memory."""
    n, m = sys.nstates, sys.ninputs
    eye = np.eye(n)
    chunk = max(1, int(2e6 // (n * n + n * m)))
    for i in range(0, x.size, chunk):
        xs = x[i:i + chunk]
        M = xs[:, None, None] * eye - sys.A
        X = np.linalg.solve(M, np.broadcast_to(sys.B, (xs.size, n, m)))
        out[:, :, i:i + chunk] = np.moveaxis(np.matmul(sys.C, X), 0, -1) + sys.D[:, :, None]
    return out


def _modal_response(sys, x):
    """``C V (x - Lambda)^-1 V^-1 B + D``, O(n) per point, or None when it is not accurate.

    Used only when the eigenvectors are well conditioned and the modal values agree with
    dense solves at test points to 1e-10 (repeated poles, Jordan blocks fall back).
    """
    try:
        lam, V = np.linalg.eig(sys.A)
        if not np.isfinite(lam).all() or np.linalg.cond(V) > 1e6:
            return None
        Cv, Bv = sys.C @ V, np.linalg.solve(V, sys.B)
    except np.linalg.LinAlgError:
        return None
    idx = np.unique(np.linspace(0, x.size - 1, 8).astype(int))
    ref = _dense_response(sys, x[idx], np.empty((sys.noutputs, sys.ninputs, idx.size), complex))

    def modal(xs):
        inv = 1.0 / (xs[None, :] - lam[:, None])  # (n, points)
        return np.einsum("pn,nm,nk->pmk", Cv, Bv, inv) + sys.D[:, :, None]

    test = modal(x[idx])
    if np.max(np.abs(test - ref)) > 1e-10 * max(np.max(np.abs(ref)), 1e-300):
        return None
    return modal(x)


def _triangular_blocks(A):
    """Diagonal blocks ``[(start, size)]`` (sizes 1 and 2) of a block lower-triangular A, or None.

    Every basis network is lower triangular (Kautz: with 2x2 blocks), and so is a discrete DOB
    filter ``(z P_nd)^-1`` in series with ``z Q_d`` (a 2x2 block of the plant first).
    """
    n = A.shape[0]
    if n == 0 or np.any(np.triu(A, 2)):
        return None
    sup = np.flatnonzero(np.diagonal(A, 1))
    if sup.size and np.any(np.diff(sup) < 2):
        return None  # a 3x3 or larger coupled block
    blocks, j = [], 0
    starts = set(sup.tolist())
    while j < n:
        size = 2 if j in starts else 1
        blocks.append((j, size))
        j += size
    return blocks


_ROW_RTOL = 8 * np.finfo(float).eps


def _couplings(A, blocks):
    """Per diagonal block, how its rows read the earlier states (the pattern, read once).

    ``("none",)``; ``("one", k)``: one earlier state (an FIR shift register);
    ``("scaled", rho)``: a 1x1 block whose row, left of the previous state, is ``rho`` times
    the previous row (to ``8 eps``): its sum is ``rho`` times the previous one plus one term,
    O(1) per point where the dense row costs O(n) (a Laguerre network, continuous or discrete:
    a cascade of all-pass sections, whose feedthroughs fill the lower triangle geometrically);
    ``("rows", index)``: the earlier states read, a slice where they are contiguous.
    """
    nonzero = A != 0
    out = []
    for b, (j, size) in enumerate(blocks):
        nz = np.flatnonzero(nonzero[j:j + size, :j].any(axis=0))
        if nz.size == 0:
            out.append(("none",))
            continue
        if nz.size == 1:
            out.append(("one", int(nz[0])))
            continue
        if size == 1 and b and blocks[b - 1][1] == 1 and out[-1][0] != "none":
            row, prev = A[j, :j - 1], A[j - 1, :j - 1]
            k = int(np.argmax(np.abs(prev)))
            if prev[k] != 0:
                rho = row[k] / prev[k]
                if np.max(np.abs(row - rho * prev)) <= _ROW_RTOL * np.max(np.abs(row)):
                    out.append(("scaled", float(rho)))
                    continue
        lo, hi = int(nz[0]), int(nz[-1]) + 1
        out.append(("rows", slice(lo, hi) if hi - lo == nz.size else nz))
    return out


def _forward_solve(A, rhs, x, blocks, couplings):
    """``(x I - A)^-1 rhs`` per point for block lower-triangular A; rhs ``(n, m, points)``.

    Forward substitution over the 1x1 and 2x2 diagonal blocks; ``rhs`` is overwritten.
    """
    X = rhs
    m = X.shape[1]
    coupled = None  # the previous 1x1 row's sum over the earlier states
    inverse = {}  # 1 / (x - a) per diagonal value (a Laguerre network repeats one pole)
    for (j, size), how in zip(blocks, couplings):
        r = X[j:j + size]
        kind = how[0]
        if kind == "one":  # a chain (FIR shift register)
            term = A[j:j + size, how[1]][:, None, None] * X[how[1]][None]
            r += term
            coupled = term[0] if size == 1 else None
        elif kind == "scaled":
            coupled = how[1] * coupled + A[j, j - 1] * X[j - 1]
            r[0] += coupled
        elif kind == "rows":
            idx = how[1]
            cols = A[j:j + size, idx]
            prev = X[idx]
            count = prev.shape[0]
            s = (cols @ prev.reshape(count, -1)).reshape(size, m, x.size)
            r += s
            coupled = s[0] if size == 1 else None
        if size == 1:
            a = A[j, j]
            inv = inverse.get(a)
            if inv is None:
                inv = inverse[a] = 1.0 / (x - a)
            np.multiply(r[0], inv, out=X[j])
        else:  # (x I - [[a, b], [c, d]])^-1 = [[x - d, b], [c, x - a]] / det
            a, b_, c, d = A[j, j], A[j, j + 1], A[j + 1, j], A[j + 1, j + 1]
            xa, xd = x - a, x - d
            det = xa * xd - b_ * c
            r0 = (xd * r[0] + b_ * r[1]) / det
            X[j + 1] = (c * r[0] + xa * r[1]) / det
            X[j] = r0
    return X


def _block_forward(sys, x, blocks):
    """``C (x I - A)^-1 B + D`` by forward substitution over 1x1 and 2x2 diagonal blocks."""
    n, m, p = sys.nstates, sys.ninputs, sys.noutputs
    X = np.empty((n, m, x.size), complex)
    X[...] = sys.B[:, :, None]
    X = _forward_solve(sys.A, X, x, blocks, _couplings(sys.A, blocks))
    return (sys.C @ X.reshape(n, -1)).reshape(p, m, x.size) + sys.D[:, :, None]


class Resolvent:
    """``(x I - A)^-1 B`` of one SISO system at many sets of points, its structure read once.

    A block lower-triangular A (every basis network, a Q built on one, the DOB filters) is
    solved by forward substitution (:func:`_couplings` says how each row is read); any other
    by batched LU solves.
    """

    def __init__(self, sys):
        self.sys = ct.ss(sys)
        A = self.sys.A
        self.blocks = _triangular_blocks(A) if self.sys.nstates else None
        self.couplings = None if self.blocks is None else _couplings(A, self.blocks)
        self.CA = self.sys.C @ A

    def _solve(self, rhs, x):
        if self.blocks is not None:
            return _forward_solve(self.sys.A, rhs, x, self.blocks, self.couplings)
        n = self.sys.nstates
        out = np.empty_like(rhs)
        chunk = max(1, int(2e6 // (n * n + n)))  # batched LU solves in bounded memory
        eye = np.eye(n)
        for i in range(0, x.size, chunk):
            M = x[i:i + chunk, None, None] * eye - self.sys.A
            out[:, :, i:i + chunk] = np.moveaxis(
                np.linalg.solve(M, np.moveaxis(rhs[:, :, i:i + chunk], -1, 0)), 0, -1)
        return out

    def response_and_derivative(self, x) -> tuple[np.ndarray, np.ndarray]:
        """``G(x)`` and ``x G'(x)`` at complex points ``x`` (two 1-D arrays).

        ``x G'(x) = -C X_1 - C A X_2`` with ``X_1 = (x I - A)^-1 B`` and
        ``X_2 = (x I - A)^-1 X_1``: the response of the order-2n system ``[[A, 0], [I, A]]``
        (the derivative's realisation in :mod:`qdesign.certified.bound_discrete`) from two
        solves of order n.
        """
        sys = self.sys
        x = np.atleast_1d(np.asarray(x, complex)).ravel()
        if sys.nstates == 0:
            return np.full(x.shape, complex(sys.D[0, 0])), np.zeros(x.shape, complex)
        X1 = np.empty((sys.nstates, 1, x.size), complex)
        X1[...] = sys.B[:, :, None]
        X1 = self._solve(X1, x)
        X2 = self._solve(X1.copy(), x)
        cx1 = (sys.C @ X1[:, 0, :])[0]
        return cx1 + sys.D[0, 0], -(cx1 + (self.CA @ X2[:, 0, :])[0])


def response_and_derivative(sys, x) -> tuple[np.ndarray, np.ndarray]:
    """A SISO system's ``G(x)`` and ``x G'(x)`` at complex points ``x``.

    See :meth:`Resolvent.response_and_derivative` (build one to evaluate many point sets).
    """
    return Resolvent(sys).response_and_derivative(x)


def _state_space(sys) -> ct.StateSpace:
    """``sys`` itself when it is a state space (only read here), else ``control.ss(sys)``.

    ``control.ss`` of a state space builds a copy (its signal names, 0.1-0.2 ms); the
    responses below are asked for tens of thousands of times in a comparison.
    """
    return sys if isinstance(sys, ct.StateSpace) else ct.ss(sys)


def ss_response(sys, x) -> np.ndarray:
    """``C (x I - A)^-1 B + D`` at complex points ``x``, shape ``(p, m, len(x))``.

    Block lower-triangular A with 1x1 and 2x2 diagonal blocks (every basis network, the DOB
    filters): forward substitution, O(n^2) per point at most. Larger
    systems on many points: the modal form when it is accurate (checked against dense solves).
    Otherwise batched LU solves: the same accuracy as python-control's per-point evaluation
    (slycot tb05ad) at a fraction of its cost on dense grids.
    """
    sys = _state_space(sys)
    x = np.atleast_1d(np.asarray(x, complex)).ravel()
    n, m, p = sys.nstates, sys.ninputs, sys.noutputs
    out = np.empty((p, m, x.size), complex)
    if n == 0:
        out[:] = sys.D[:, :, None]
        return out
    blocks = _triangular_blocks(sys.A)
    if blocks is not None:
        return _block_forward(sys, x, blocks)
    if n >= 8 and x.size >= 64:
        res = _modal_response(sys, x)
        if res is not None:
            return res
    return _dense_response(sys, x, out)


def freqresp(sys, omega) -> np.ndarray:
    """Complex frequency response of a SISO system at ``omega`` (rad/s).

    Continuous systems are evaluated at ``s = j omega``, discrete ones at
    ``z = exp(j omega dt)``. Improper transfer functions (weights) are evaluated directly.

    Returns
    -------
    numpy.ndarray
        Complex array of the shape of ``omega``.
    """
    omega = np.asarray(omega, dtype=float)
    x = 1j * omega if not ct.isdtime(sys, strict=True) else np.exp(1j * omega * sys.dt)
    if isinstance(sys, ct.TransferFunction):
        num = np.squeeze(sys.num[0][0]).astype(float)
        den = np.squeeze(sys.den[0][0]).astype(float)
        return np.polyval(np.atleast_1d(num), x) / np.polyval(np.atleast_1d(den), x)
    sys = _state_space(sys)
    if sys.noutputs == 1 and sys.ninputs == 1:
        return ss_response(sys, x.ravel())[0, 0].reshape(omega.shape)
    raise ValueError("freqresp expects a SISO system")


def diagonal_scaling(M) -> np.ndarray:
    """The diagonal scaling (LAPACK gebal) of square ``M`` (powers of 2, no permutation), or ones.

    scipy's ``matrix_balance(separate=True)`` casts the scale factors to int for the
    permutation it separates (unused here) and warns when a factor overflows; such a scaling
    is no scaling to apply, and ones are returned.
    """
    M = np.asarray(M, float)
    with np.errstate(invalid="ignore", over="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        _, (scale, _) = sla.matrix_balance(M, permute=False, separate=True)
    if not (np.all(np.isfinite(scale)) and np.all(scale > 0)):
        return np.ones(M.shape[0])
    return scale


def balance(sys: ct.StateSpace) -> ct.StateSpace:
    """Diagonal state scaling (LAPACK gebal on the system matrix) to improve conditioning.

    The realisation hinfsyn returns near its singular limit has entries of 1e14; a plain
    similarity scaling brings the closed-loop eigenvalues back to full accuracy.
    """
    sys = ct.ss(sys)
    n = sys.nstates
    if n == 0:
        return sys
    k = max(sys.noutputs, sys.ninputs)
    M = np.zeros((n + k, n + k))  # gebal needs a square matrix: pad the system matrix
    M[:n, :n], M[:n, n:n + sys.ninputs], M[n:n + sys.noutputs, :n] = sys.A, sys.B, sys.C
    t = diagonal_scaling(M)[:n]
    Ti = 1.0 / t
    return ct.ss((sys.A * t) * Ti[:, None], sys.B * Ti[:, None], sys.C * t, sys.D, sys.dt)


def dc_gain(sys) -> float:
    """``Q(0)`` (``Q(1)`` for a discrete system), real part, without python-control warnings."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return float(np.real(ct.dcgain(sys)))


def is_stable(sys) -> bool:
    """True when every pole is in the open left half plane (inside the unit disc if discrete)."""
    p = np.atleast_1d(ct.poles(sys))
    if p.size == 0:
        return True
    if ct.isdtime(sys, strict=True):
        return bool(np.all(np.abs(p) < 1.0))
    return bool(np.all(p.real < 0.0))


def zpk_data(sys) -> tuple[np.ndarray, np.ndarray, float]:
    """Zeros, poles and gain ``k`` of ``k prod(s - z) / prod(s - p)`` for a SISO system.

    The gain is the first non-zero Markov parameter (``D`` or ``C A^(r-1) B``), which is
    exact in state space, unlike the leading coefficient of an expanded polynomial.
    """
    sys = ct.ss(sys)
    poles = np.linalg.eigvals(sys.A) if sys.nstates else np.zeros(0, complex)
    r = relative_degree(sys)
    if r == 0:
        gain = float(sys.D[0, 0])
    elif r > sys.nstates:
        return np.zeros(0, complex), poles, 0.0
    else:
        gain = float((sys.C @ np.linalg.matrix_power(sys.A, r - 1) @ sys.B)[0, 0])
    return zeros(sys), sorted_roots(poles), gain


def pair_roots(roots) -> list[np.ndarray]:
    """Roots grouped as real singletons and conjugate pairs (the one pairing of qdesign).

    Roots whose imaginary part is below ``1e-9 |r|`` count as real; each other root is paired
    with the nearest conjugate of the rest. (scipy.signal has no public ``cplxpair``, and
    ``zpk2sos`` puts two real poles in one second-order section, whose coefficients lose the
    smaller pole's accuracy when the two are decades apart, as hinfsyn's Q poles are.)
    """
    roots = list(np.atleast_1d(np.asarray(roots, complex)))
    groups = []
    while roots:
        r = roots.pop(0)
        if abs(r.imag) > 1e-9 * max(1.0, abs(r)) and roots:
            j = int(np.argmin([abs(x - np.conj(r)) for x in roots]))
            c = roots.pop(j)
            groups.append(np.array([complex(r.real, abs(r.imag)), complex(c.real, -abs(r.imag))]))
        else:
            groups.append(np.array([complex(r.real, 0.0)]))
    return groups


def _pair_sections(poles, zeros):
    """``[(num, den), ...]``: the roots as first- and second-order sections.

    Pole sections are the real poles and conjugate pairs; conjugate zero pairs go first, each
    into the quadratic pole section nearest in modulus with room for two (two real poles
    merge into one quadratic when none has room), then real zeros into the nearest section
    with room for one. Sections pair roots of similar size, so every section's coefficients
    stay well scaled.
    """
    secs = [{"p": list(g), "z": []} for g in pair_roots(poles)]

    def room(sec):
        return len(sec["p"]) - len(sec["z"])

    def dist(sec, r):
        return abs(np.log(max(abs(sec["p"][0]), 1e-300) / max(abs(r), 1e-300)))

    groups = sorted(pair_roots(zeros), key=len, reverse=True)
    for g in groups:
        fit = [sec for sec in secs if room(sec) >= len(g)]
        if not fit and len(g) == 2:
            free = sorted((sec for sec in secs if len(sec["p"]) == 1 and not sec["z"]),
                          key=lambda sec: dist(sec, g[0]))
            if len(free) < 2:
                raise ProblemError("zpk zeros outnumber the poles they can be paired with")
            a, b = free[0], free[1]
            secs.remove(a)
            secs.remove(b)
            secs.append({"p": a["p"] + b["p"], "z": []})
            fit = [secs[-1]]
        if not fit:
            raise ProblemError("zpk zeros outnumber the poles they can be paired with")
        min(fit, key=lambda sec: dist(sec, g[0]))["z"].extend(g)
    return [(np.real(np.poly(sec["z"])) if sec["z"] else np.array([1.0]),
             np.real(np.poly(sec["p"]))) for sec in secs]


# a section's numerator and denominator closer than this (relative) to a common root are left
# to python-control, whose realisation (slycot td04ad) is minimal: the companion form is not
_SECTION_COMMON_ROOT = 1e-8


def section_ss(num, den, dt=None) -> ct.StateSpace:
    """State space of one section ``num/den`` (proper, degree at most 2), companion form.

    ``A = [[-a1, -a2], [1, 0]]``, ``B = [1, 0]^T``, ``C = [b1 - b0 a1, b2 - b0 a2]``,
    ``D = b0`` for the monic ``den``: exact in the section's own coefficients. Why not
    ``control.ss(control.tf(num, den))``: its conversion (common denominator, slycot td04ad)
    costs 2 ms a section against 0.08 ms here, and the cascades of sections behind every
    zpk and exported filter made it 6% of the test suite's time. A section whose numerator
    shares a root with its denominator (:data:`_SECTION_COMMON_ROOT`), or of higher degree,
    goes to python-control, which cancels it.
    """
    num = np.atleast_1d(np.asarray(num, float))
    den = np.atleast_1d(np.asarray(den, float))
    num, den = _strip(num), _strip(den)
    n = den.size - 1
    if num.size == 0 or den.size == 0 or n > 2 or num.size - 1 > n or _common_root(num, den):
        return ct.ss(ct.tf(num, den) if dt is None else ct.tf(num, den, dt))
    num, den = num / den[0], den / den[0]
    b = np.concatenate([np.zeros(n + 1 - num.size), num])
    d = b[0]
    c = b[1:] - d * den[1:]
    if n == 0:
        A, B, C = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
    else:
        A = np.vstack([-den[1:], np.eye(n)[:-1]]) if n == 2 else -den[1:].reshape(1, 1)
        B = np.eye(n)[:, :1]
        C = c.reshape(1, n)
    args = (A, B, C, [[d]]) if dt is None else (A, B, C, [[d]], dt)
    return ct.ss(*args)


def _common_root(num: np.ndarray, den: np.ndarray) -> bool:
    """Whether a root of ``num`` lies within :data:`_SECTION_COMMON_ROOT` of one of ``den``."""
    if num.size < 2 or den.size < 2:
        return False
    zs, ps = np.roots(num), np.roots(den)
    scale = max(np.max(np.abs(ps)), np.max(np.abs(zs)), 1e-300)
    return bool(np.min(np.abs(zs[:, None] - ps[None, :])) <= _SECTION_COMMON_ROOT * scale)


def zpk_to_ss(zeros, poles, gain: float, dt=None) -> ct.StateSpace:
    """State-space realisation of ``gain * prod(s - z) / prod(s - p)`` as a cascade of sections.

    Each section is a first- or second-order block with its own (small) coefficients, so
    that a pole at -7e4 next to one at -59 keeps full relative accuracy; python-control's
    ``zpk`` expands the polynomials first, which does not.

    Raises
    ------
    ProblemError
        If there are more zeros than poles (improper).
    """
    zeros = np.atleast_1d(np.asarray(zeros, dtype=complex))
    poles = np.atleast_1d(np.asarray(poles, dtype=complex))
    if zeros.size > poles.size:
        raise ProblemError(f"zpk with {zeros.size} zeros and {poles.size} poles is improper")
    blocks = [section_ss(num, den, dt) for num, den in _pair_sections(poles, zeros)]
    sys = ct.ss([], [], [], [[gain]]) if dt is None else ct.ss([], [], [], [[gain]], dt)
    for b in blocks:
        sys = ct.series(sys, b)
    return balance(sys)


def weighted(W: ct.TransferFunction, G, *, keep_input: bool = False) -> ct.StateSpace:
    """Proper state-space realisation of ``W G`` where ``W`` may be improper.

    ``W = q(s) + r(s)/d(s)`` by polynomial division; ``s^k G = (A, B, C A^k, C A^(k-1) B)``
    when the relative degree of ``G`` is at least ``k``, so the improper part needs no
    realisation of its own (eq. (34): the paper's W_MD is improper).

    Parameters
    ----------
    W : control.TransferFunction
        SISO weight, proper or improper.
    G : LTI system
        SISO system.
    keep_input : bool
        If True, return the two-output system ``[G; W G]`` whose first states are those of
        ``G`` (used to share the states of P~ in the generalized plant of eq. (36)).

    Returns
    -------
    control.StateSpace

    Raises
    ------
    ProblemError
        If ``W G`` is improper, i.e. ``G`` has relative degree below the excess of ``W``.
    """
    G = ct.ss(G)
    num = _strip(np.atleast_1d(np.squeeze(W.num[0][0])).astype(float))
    den = _strip(np.atleast_1d(np.squeeze(W.den[0][0])).astype(float))
    excess = (num.size - 1) - (den.size - 1)
    A, B, C, D = G.A, G.B, G.C, G.D
    n = G.nstates
    if excess > 0:
        r_G = relative_degree(G)
        if r_G < excess:
            raise ProblemError(
                f"weight with {excess} more zeros than poles times a system of relative degree "
                f"{r_G} is improper"
            )
        q, rem = np.polydiv(num, den)  # q has degree `excess`
        C_poly = q[-1] * C
        D_poly = q[-1] * D
        CAk = C.copy()
        for k in range(1, excess + 1):
            D_poly = D_poly + q[-1 - k] * (CAk @ B)  # C A^(k-1) B
            CAk = CAk @ A
            C_poly = C_poly + q[-1 - k] * CAk
        # polydiv's rounding: python-control's tf -> ss (scipy's normalize) drops leading
        # terms within 1e-14 of zero once den is monic, with a BadCoefficients warning a
        # user cannot act on; they are dropped here first (the remainder of a division by
        # a constant, 9e-10 for 1/P_n of the belt axis, is all rounding: no remainder)
        rem = _strip(rem)
        tiny = np.abs(rem / den[0]) <= 1e-14
        rem = rem[int(np.argmin(tiny)):] if not tiny.all() else rem[:0]
    else:
        C_poly, D_poly, rem = np.zeros_like(C), np.zeros_like(D), num
    if rem.size and np.any(rem):
        R = ct.ss(ct.tf(rem, den))
        Ar, Br, Cr, Dr = R.A, R.B, R.C, R.D
    else:
        Ar, Br, Cr, Dr = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.zeros((1, 1))
    m = Ar.shape[0]
    A_out = np.block([[A, np.zeros((n, m))], [Br @ C, Ar]])
    B_out = np.vstack([B, Br @ D])
    C_out = np.hstack([C_poly + Dr @ C, Cr])
    D_out = D_poly + Dr @ D
    if keep_input:
        C_out = np.vstack([np.hstack([C, np.zeros((1, m))]), C_out])
        D_out = np.vstack([D, D_out])
    return ct.ss(A_out, B_out, C_out, D_out, G.dt)


def stack_outputs(*systems) -> ct.StateSpace:
    """Stack SISO systems that share one input into a single-input, multi-output system."""
    systems = [ct.ss(s) for s in systems]
    has_states = any(s.nstates for s in systems)
    A = sla.block_diag(*[s.A for s in systems]) if has_states else np.zeros((0, 0))
    B = np.vstack([s.B for s in systems]) if A.size else np.zeros((0, 1))
    C = sla.block_diag(*[s.C for s in systems]) if A.size else np.zeros((len(systems), 0))
    D = np.vstack([s.D for s in systems])
    return ct.ss(A, B, C, D, systems[0].dt)


def ss_to_dict(sys) -> dict:
    """State-space matrices as nested lists (JSON), full float precision."""
    sys = ct.ss(sys)
    return {k: np.asarray(getattr(sys, k), float).tolist() for k in ("A", "B", "C", "D")}


def ss_from_dict(d: dict, dt=None) -> ct.StateSpace:
    """Inverse of :func:`ss_to_dict`."""
    A = np.asarray(d["A"], float).reshape(len(d["A"]), -1) if d["A"] else np.zeros((0, 0))
    n = A.shape[0]
    B = np.asarray(d["B"], float).reshape(n, -1) if n else np.zeros((0, 1))
    C = np.asarray(d["C"], float).reshape(-1, n) if n else np.zeros((1, 0))
    D = np.asarray(d["D"], float).reshape(C.shape[0] if n else 1, -1)
    return ct.ss(A, B, C, D) if dt is None else ct.ss(A, B, C, D, dt)
