"""The certificate record: a cost's certified value, or its grid value and why it is not.

Below both :mod:`qdesign.certified.verify` (exact norms, bounds of large systems) and
:mod:`qdesign.certified.bound_discrete` (the rigorous bound of a discrete Q), which build them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .heavy import ct

__all__ = ["Certificate", "CERTIFIED_METHODS", "max_pole_real", "unstable_certificate"]

# time_domain: a time-domain spec judged on the loop's exact samples with a rigorous tail bound
# (qdesign.loop.timespec); ball_arithmetic: Q's poles as python-flint balls around the roots of
# its shipped sections ([specs.q_poles])
CERTIFIED_METHODS = ("exact", "bound", "data", "time_domain", "ball_arithmetic")


@dataclass(frozen=True)
class Certificate:
    """The certified value of one cost, or the grid value with the reason it is not.

    Attributes
    ----------
    stable : bool
        Stability was checked first; an unstable system has ``norm = None``.
    norm : float or None
        The value reported (see ``method``).
    peak_omega_rad_s : float or None
        Frequency of the peak.
    grid_norm : float or None
        Largest value on an independent grid (never above ``norm`` beyond tolerance).
    gap : float or None
        ``(norm - grid_norm) / norm``.
    method : str
        ``exact``, ``bound``, ``data`` (certified) or ``grid`` (not certified).
    max_pole_real : float
        Largest real part of the poles (log-modulus / dt for discrete systems).
    note : str
        What happened when the value is not an exact norm.
    """

    stable: bool
    norm: float | None
    peak_omega_rad_s: float | None
    grid_norm: float | None
    gap: float | None
    method: str
    max_pole_real: float
    note: str = ""

    @property
    def certified(self) -> bool:
        """True when ``norm`` is an exact norm, a rigorous bound or exact data."""
        return self.stable and self.method in CERTIFIED_METHODS

    def to_dict(self) -> dict:
        """Plain-dict form (JSON-ready; None for missing values)."""
        return {**asdict(self), "certified": self.certified}


def max_pole_real(sys) -> float:
    """Largest real part of the poles (discrete: largest ``log|z| / dt``)."""
    p = np.atleast_1d(ct.poles(sys))
    if p.size == 0:
        return -np.inf
    if ct.isdtime(sys, strict=True):
        return float(np.max(np.log(np.maximum(np.abs(p), 1e-300))) / sys.dt)
    return float(np.max(p.real))


def unstable_certificate(sys, method: str = "exact") -> Certificate:
    """The certificate of an unstable system: no norm."""
    return Certificate(False, None, None, None, None, method, max_pole_real(sys))
