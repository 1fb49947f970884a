"""Measured frequency responses of the axis: ``[[measurements]]`` tables, CSV files, FRD.

A servo engineer has of the axis what a sine sweep gives: the plant's complex response at a
list of frequencies. Each measurement becomes the robust-stability condition of the loop
``1 + Delta Q`` of eq. (17) at its own frequencies, ``|Delta_i(j omega) Q(j omega)| <= 1``
with ``Delta_i = P_meas,i / P_n - 1``.

Three ways to give one::

    [[measurements]]              # a CSV file, path relative to the problem file
    name = "ccw"
    file = "axis_ccw.csv"         # header: freq_hz,re,im  or  freq_hz,mag_db,phase_deg

    [[measurements]]              # inline arrays, and the loop condition on them
    name = "cw"
    condition = "nyquist"         # or "small_gain" (the default); margin = 2 asks for more
    through_loop = true           # measured through the digital loop (ZOH and delays in it)
    freq_hz = [1.0, 2.0, ...]
    re = [...]
    im = [...]                    # (or mag_db and phase_deg)

and in the library :func:`from_frd` with a ``control.FrequencyResponseData``.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.errors import ProblemError
from ..core.io import read_text

__all__ = ["Measurement", "parse_measurement", "from_frd", "nyquist_refusal", "MIN_POINTS",
           "MAX_POINTS", "COLUMN_SETS", "OPTIONAL_COLUMNS", "DEFAULT_MIN_COHERENCE"]

# Fewer points cannot say anything about a loop between them; more are not a sine sweep.
MIN_POINTS = 8
MAX_POINTS = 100_000
# no servo sweep reaches this; 2 pi f must stay a finite number of rad/s with room to spare
MAX_FREQ_HZ = 1e9
# nor this (a denormal 5e-324 Hz is a unit slip); 1 nHz keeps the powers of w normal floats
MIN_FREQ_HZ = 1e-9
# |P| within this range in the sweep's own units: the fit squares |P| and its inverse
# (1e300 overflowed there); a response outside is a unit slip, stated in other units
MAX_RESPONSE = 1e100
COLUMN_SETS = (("freq_hz", "re", "im"), ("freq_hz", "mag_db", "phase_deg"))
# optional columns beside either set: the sweep's coherence (0 to 1) per point, and a mask
# (use = 1 keeps a point, 0 leaves it out)
OPTIONAL_COLUMNS = ("coherence", "use")
# a point whose coherence is below this is noise, not plant: left out unless the table says
# otherwise (min_coherence = 0 keeps every point)
DEFAULT_MIN_COHERENCE = 0.5
CONDITIONS = ("small_gain", "nyquist")
MAX_MARGIN = 100.0  # a margin of 100 asks |Delta Q| <= 0.01: beyond, ask for a smaller Q


@dataclass(frozen=True)
class Measurement:
    """A measured plant frequency response.

    Attributes
    ----------
    name : str
        Its name; the cost it gives is ``rs:<name>``.
    omega_rad_s : numpy.ndarray
        Strictly increasing positive frequencies (rad/s).
    response : numpy.ndarray
        Complex plant response at those frequencies.
    source : str
        Where it came from (a file path, ``inline`` or ``frd``).
    condition : str
        What the design must hold at its points (``condition = ...`` in the table):
        ``"small_gain"``, ``|Delta Q| <= 1/margin`` (eq. (17), the DOB's own loop), or
        ``"nyquist"``, the characteristic ``N = (1 + P C) + Q Delta`` of the loop with the DOB,
        affine in Q, which must turn less than 180 degrees from ``N_c = 1 + P C`` (the loop
        without the DOB) along the points, so that it winds around 0 as N_c does, and with
        ``margin`` keep ``|N / N_c| >= 1 - 1/margin``.
    margin : float
        ``>= 1``; 1 asks for the condition itself.
    reference : numpy.ndarray or None
        ``nyquist``: ``N_ref / N_c`` at the points, the half plane's centre in the current
        round of the socp route (None: the loop without the DOB).
    through_loop : bool
        The data were measured through the digital loop (from the command as computed to
        the sampled measurement): they hold the ZOH and the loop's delays already
        (``through_loop = true``). Default False: a response of the continuous plant, to
        which the sampled loop's ZOH and delays are added
        (:func:`qdesign.problem.costs.sampled_model_error`).
    coherence : numpy.ndarray or None
        The sweep's coherence at the points kept (a ``coherence`` column), or None: it
        weights the fit of ``P_n`` (:func:`qdesign.problem.fit.nominal`).
    excluded : dict
        Points of the file left out, by reason: ``{"coherence": n, "use": n}`` (a
        ``coherence`` column below ``min_coherence``, a ``use`` column of 0), and
        ``min_coherence``; empty when every point is kept. What is left out is left out
        everywhere: the fit, the cover, the conditions and the figures.
    """

    name: str
    omega_rad_s: np.ndarray
    response: np.ndarray
    source: str = "inline"
    condition: str = "small_gain"
    margin: float = 1.0
    reference: np.ndarray | None = None
    through_loop: bool = False
    excluded: dict = dataclasses.field(default_factory=dict)
    coherence: np.ndarray | None = None

    def __post_init__(self):
        # the library checks what the file's parser checks (a Measurement made directly, or
        # changed by dataclasses.replace, gets the same one-line reasons)
        what = f"measurement {self.name!r}"
        if not isinstance(self.name, str) or not self.name.strip():
            raise ProblemError(f"a measurement needs a non-empty string name, got {self.name!r}")
        if self.condition not in CONDITIONS:
            raise ProblemError(f"{what}: condition {str(self.condition)[:40]!r} is not one of "
                               f"{', '.join(CONDITIONS)}")
        m = self.margin
        if isinstance(m, bool) or not isinstance(m, (int, float, np.floating)) or \
                not math.isfinite(m) or not 1.0 <= m <= MAX_MARGIN:
            raise ProblemError(f"{what}: margin must be a number from 1 to {MAX_MARGIN:g}, "
                               f"got {m!r}")
        if not isinstance(self.through_loop, (bool, np.bool_)):
            raise ProblemError(f"{what}: through_loop must be True or False, got "
                               f"{self.through_loop!r}")
        w, r = np.asarray(self.omega_rad_s), np.asarray(self.response)
        if w.ndim != 1 or r.shape != w.shape or w.size < MIN_POINTS:
            raise ProblemError(f"{what}: omega_rad_s and response must be 1-d arrays of one "
                               f"length, at least {MIN_POINTS} points")
        if self.coherence is not None:
            c = np.asarray(self.coherence, float)
            if c.shape != w.shape or not np.all((c >= 0) & (c <= 1)):
                raise ProblemError(f"{what}: coherence must be one value in [0, 1] per point")

    @property
    def freq_hz(self) -> np.ndarray:
        """The frequencies in Hz."""
        return self.omega_rad_s / (2 * np.pi)

    def resolution(self) -> dict:
        """The frequency resolution the data rests on: spacing in decades and in Hz."""
        w = self.omega_rad_s
        dec = np.diff(np.log10(w))
        return {"points": int(w.size), "f_min_hz": float(w[0] / (2 * np.pi)),
                "f_max_hz": float(w[-1] / (2 * np.pi)),
                "max_step_decades": float(dec.max()), "min_step_decades": float(dec.min())}

    def to_dict(self) -> dict:
        """Inline form (``freq_hz``, ``re``, ``im``), for the JSON of a design."""
        out = {"name": self.name, "freq_hz": self.freq_hz.tolist(),
               "re": self.response.real.tolist(), "im": self.response.imag.tolist()}
        if self.condition != "small_gain" or self.margin != 1.0:
            out.update(condition=self.condition, margin=self.margin)
        if self.through_loop:
            out["through_loop"] = True
        if self.coherence is not None:  # kept points only; their floor with them
            out["coherence"] = np.asarray(self.coherence, float).tolist()
            out["min_coherence"] = float((self.excluded or {}).get("min_coherence", 0.0))
        return out


def _numbers(values, what: str) -> np.ndarray:
    if not isinstance(values, (list, tuple)):
        raise ProblemError(f"{what} must be a list of numbers")
    out = []
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ProblemError(f"{what}[{i}] must be a real number, got {v!r}")
        v = float(v)
        if not math.isfinite(v):
            raise ProblemError(f"{what}[{i}] is {v}: NaN and inf are not allowed")
        out.append(v)
    return np.asarray(out, float)


def _mask(columns: dict, what: str, min_coherence: float | None) -> tuple[np.ndarray, dict]:
    """The points kept by the optional columns (:data:`OPTIONAL_COLUMNS`), and what went."""
    n = columns["freq_hz"].size
    keep = np.ones(n, bool)
    out = {}
    if "use" in columns:
        use = columns["use"]
        if use.size != n or not np.all((use == 0) | (use == 1)):
            raise ProblemError(f"{what}: the use column must hold 0 or 1 at every point")
        keep &= use == 1
        out["use"] = int(np.sum(use == 0))
    if "coherence" in columns:
        coh = columns["coherence"]
        if coh.size != n or np.any(coh < 0) or np.any(coh > 1):
            raise ProblemError(f"{what}: coherence must lie in [0, 1] at every point")
        floor = DEFAULT_MIN_COHERENCE if min_coherence is None else min_coherence
        low = coh < floor
        out["coherence"] = int(np.sum(low & keep))
        out["min_coherence"] = float(floor)
        keep &= ~low
    return keep, out


def _build(name: str, columns: dict, what: str, source: str,
           min_coherence: float | None = None) -> Measurement:
    """Check the columns and form the complex response of the points kept.

    One of :data:`COLUMN_SETS`, and any of :data:`OPTIONAL_COLUMNS` beside it.
    """
    columns = dict(columns)
    if "freq_hz" not in columns or not set(OPTIONAL_COLUMNS) & set(columns):
        return _build_columns(name, columns, what, source)  # it names what is missing
    keep, excluded = _mask(columns, what, min_coherence)
    coherence = columns.get("coherence")
    for k in OPTIONAL_COLUMNS:
        columns.pop(k, None)
    if not keep.all():
        if keep.sum() < MIN_POINTS:
            raise ProblemError(f"{what}: {int(keep.sum())} points kept (coherence, use), "
                               f"fewer than the minimum {MIN_POINTS}")
        columns = {k: v[keep] if v.size == keep.size else v for k, v in columns.items()}
    m = _build_columns(name, columns, what, source)
    return dataclasses.replace(m, excluded=excluded,
                               coherence=None if coherence is None else coherence[keep])


def _build_columns(name: str, columns: dict, what: str, source: str) -> Measurement:
    keys = set(columns)
    match = [c for c in COLUMN_SETS if set(c) == keys]
    if keys in ({"freq_hz", "mag_db"}, {"freq_hz", "mag"}):
        raise ProblemError(f"{what}: a magnitude without a phase: the conditions need the "
                           f"complex response (add phase_deg, or give re and im)")
    if not match:
        raise ProblemError(f"{what}: columns {', '.join(sorted(keys)) or 'none'} are not one "
                           f"of {' or '.join(','.join(c) for c in COLUMN_SETS)}")
    f = columns["freq_hz"]
    n = f.size
    for k, v in columns.items():
        if v.size != n:
            raise ProblemError(f"{what}: {k} has {v.size} values, freq_hz has {n}")
    if n < MIN_POINTS:
        raise ProblemError(f"{what}: {n} points, fewer than the minimum {MIN_POINTS}")
    if n > MAX_POINTS:
        raise ProblemError(f"{what}: {n} points, more than the maximum {MAX_POINTS}")
    if np.any(f <= 0):
        first = int(np.argmax(f <= 0))
        raise ProblemError(f"{what}: frequencies must be positive (freq_hz[{first}]"
                           f" = {f[first]:g})")
    if np.any(f < MIN_FREQ_HZ):
        first = int(np.argmax(f < MIN_FREQ_HZ))
        raise ProblemError(f"{what}: freq_hz[{first}] = {f[first]:g} is below the supported "
                           f"{MIN_FREQ_HZ:g} Hz")
    if np.any(f > MAX_FREQ_HZ):
        first = int(np.argmax(f > MAX_FREQ_HZ))
        raise ProblemError(f"{what}: freq_hz[{first}] = {f[first]:g} is above the supported "
                           f"{MAX_FREQ_HZ:g} Hz")
    step = np.diff(f)
    if np.any(step <= 0):
        i = int(np.argmax(step <= 0)) + 1
        raise ProblemError(f"{what}: frequencies must be strictly increasing (freq_hz[{i}] = "
                           f"{f[i]:g} after {f[i - 1]:g})")
    if "re" in columns:
        resp = columns["re"] + 1j * columns["im"]
    else:
        resp = 10 ** (columns["mag_db"] / 20) * np.exp(1j * np.radians(columns["phase_deg"]))
    if np.any(np.abs(resp) == 0) or not np.all(np.isfinite(resp)):
        raise ProblemError(f"{what}: the response must be finite and non-zero at every point")
    mag = np.abs(resp)
    if mag.max() > MAX_RESPONSE or mag.min() < 1.0 / MAX_RESPONSE:
        i = int(np.argmax(mag)) if mag.max() > MAX_RESPONSE else int(np.argmin(mag))
        raise ProblemError(f"{what}: |response| = {mag[i]:.3g} at freq_hz[{i}] is outside the "
                           f"supported {1.0 / MAX_RESPONSE:g} to {MAX_RESPONSE:g}: state it in "
                           "other units")
    return Measurement(name, 2 * np.pi * f, resp, source)


def _read_csv(path: Path, what: str) -> dict:
    text = read_text(path, f"{what} file")
    # splitlines: CR-only line ends (old Mac exports) are lines too; csv.reader on the raw
    # text raised its own error on them
    rows = [r for r in csv.reader(text.splitlines())
            if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    if not rows:
        raise ProblemError(f"{what}: {path} holds no data")
    header = [h.strip().lower() for h in rows[0]]
    if len(set(header)) != len(header):
        raise ProblemError(f"{what}: {path} repeats a column name in its header")
    data = {h: [] for h in header}
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ProblemError(f"{what}: {path} row {line} has {len(row)} fields, the header "
                               f"{len(header)}")
        for h, cell in zip(header, row):
            try:
                v = float(cell)
            except ValueError:
                raise ProblemError(f"{what}: {path} row {line}, column {h}: not a number "
                                   f"({cell.strip()!r})") from None
            if not math.isfinite(v):
                raise ProblemError(f"{what}: {path} row {line}, column {h} is {v}: NaN and "
                                   "inf are not allowed")
            data[h].append(v)
    return {h: np.asarray(v, float) for h, v in data.items()}


def parse_measurement(table, index: int, base_dir: Path | None) -> Measurement:
    """Parse one ``[[measurements]]`` table (a file or inline arrays).

    Raises
    ------
    ProblemError
        On a missing or bad name, a missing file, unknown columns, NaN or inf,
        non-increasing or non-positive frequencies, or fewer than :data:`MIN_POINTS` points.
    """
    if not isinstance(table, dict):
        raise ProblemError("measurements must be an array of tables ([[measurements]])")
    name = table.get("name")
    if not isinstance(name, str) or not name.strip():
        raise ProblemError(f"measurements[{index}] needs a non-empty string 'name'")
    what = f"measurements[{index}] ({name})"
    body = {k: v for k, v in table.items()
            if k not in ("name", "condition", "margin", "through_loop", "min_coherence")}
    min_coh = table.get("min_coherence")
    if min_coh is not None and (isinstance(min_coh, bool) or not isinstance(
            min_coh, (int, float)) or not 0.0 <= min_coh <= 1.0):
        raise ProblemError(f"{what}: min_coherence must be a number from 0 to 1, got "
                           f"{min_coh!r}")
    through = table.get("through_loop", False)
    if not isinstance(through, bool):
        raise ProblemError(f"{what}: through_loop must be true or false, got {through!r}")
    condition = table.get("condition", "small_gain")
    if condition not in CONDITIONS:
        raise ProblemError(f"{what}: condition {str(condition)[:40]!r} is not one of "
                           f"{', '.join(CONDITIONS)}")
    margin = table.get("margin", 1.0)
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or \
            not math.isfinite(margin) or not 1.0 <= margin <= MAX_MARGIN:
        raise ProblemError(f"{what}: margin must be a number from 1 to {MAX_MARGIN:g}, got "
                           f"{margin!r}")
    if "file" in body:
        if set(body) != {"file"}:
            raise ProblemError(f"{what}: give either 'file' or inline arrays, not both")
        if not isinstance(body["file"], str) or not body["file"]:
            raise ProblemError(f"{what}: 'file' must be a path string")
        path = Path(body["file"])
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        m = _build(name, _read_csv(path, what), what, str(path), min_coh)
    else:
        columns = {k: _numbers(v, f"{what}.{k}") for k, v in body.items()}
        m = _build(name, columns, what, "inline", min_coh)
    return dataclasses.replace(m, condition=condition, margin=float(margin),
                               through_loop=through)


def from_frd(name: str, frd) -> Measurement:
    """A measurement from a ``control.FrequencyResponseData`` (SISO, frequencies in rad/s)."""
    omega = np.asarray(frd.omega, float)
    data = frd.frdata if hasattr(frd, "frdata") else frd.fresp  # python-control >= 0.10.2
    resp = np.asarray(data, complex).reshape(-1)
    if resp.size != omega.size:
        raise ProblemError(f"measurement {name!r}: the FRD must be SISO")
    return _build(name, {"freq_hz": omega / (2 * np.pi), "re": resp.real, "im": resp.imag},
                  f"measurement {name!r}", "frd")


def nyquist_refusal(m: Measurement, dt: float) -> str | None:
    """Why measurement ``m`` cannot be judged in a loop sampled at ``dt``, or None.

    A condition on data holds at the measured points below Nyquist; with none there, nothing
    can be certified (the sampled loop sees those responses aliased), and a condition
    "certified" at 0 on no point would be a certificate of nothing.
    """
    nyq_hz = 0.5 / dt
    f = m.omega_rad_s / (2 * np.pi)
    if f.size and float(f.min()) >= nyq_hz:
        return (f"measurements ({m.name}): every point ({float(f.min()):g}-{float(f.max()):g} "
                f"Hz) lies at or above the Nyquist frequency {nyq_hz:g} Hz of dt = {dt:g} s: "
                "the sampled loop sees them aliased and no condition can be judged on them "
                "(measure below Nyquist, or drop the entry)")
    return None

