"""Experiments on the simulated pod: suppression runs, frequency sweeps, cross-coupling.

Section IV's experiment: the platform turns the base in azimuth with a sinusoidal rate of
10 deg/s amplitude at 0.5 to 10 Hz, the reference is 0, and the azimuth inertial rate is
measured for each controller. The elevation axis is held by the problem's controller (the
zero-type C_v) in every run.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..certified.status import LOOP_UNSTABLE, SOLUTION_PRESENT
from ..core.errors import ProblemError, SolverError
from ..core.podparams import GimbalParams
from ..routes import design
from ..sim.controllers import CONTROLLERS, Controller, Filter, canonical_controller, make_controller
from ..sim.linear import predicted_rate_response
from ..sim.pod import params as pod_params
from ..sim.podsim import default_timing, simulate
from ..sim.record import fit_sinusoid

__all__ = ["design_q_for_dob", "run_controllers", "sweep_suppression", "cross_coupling",
           "DEFAULT_FREQS_HZ", "SWEEP_FREQS_HZ"]

DEFAULT_FREQS_HZ = (0.5, 3.0, 10.0)
SWEEP_FREQS_HZ = (0.5, 0.7, 1.0, 1.5, 2.0, 3.0, 5.0, 7.0, 10.0)


def design_q_for_dob(problem, method: str = "hinf"):
    """A certified Q for the DOB from the chosen route (its default settings).

    A design whose DOB destabilises the problem's sampled loop (``loop_unstable``) is
    returned as it is, for the caller to report.

    Raises
    ------
    SolverError
        If the route returns no certified, admissible Q.
    """
    d = design(problem, method)
    if d.status == LOOP_UNSTABLE:  # a Q all the same: simulate reports it, runs the others
        return d
    if d.status not in SOLUTION_PRESENT:
        raise SolverError(f"the {method} design failed ({d.status}: "
                          f"{d.info.get('status_reason') or d.info.get('error', '')}): no Q "
                          "for the DOB")
    return d


def run_controllers(problem, params: GimbalParams | None = None, controllers=CONTROLLERS,
                    freqs_hz=DEFAULT_FREQS_HZ, Q=None, seed: int = 0) -> list:  # noqa: N803
    """Simulate each controller at each frequency.

    Returns
    -------
    list of qdesign.sim.record.Run
        Each run, its ``predicted`` the linear prediction of its suppression (dB) for the
        same loop with friction reduced to its viscous part.
    """
    P = params or pod_params(problem)
    T = P.sample_time_s
    names = [canonical_controller(problem, n) for n in controllers]
    for f in freqs_hz:
        if not (np.isfinite(f) and 0 < f < 0.5 / T):
            raise ProblemError(f"freq_hz must lie in (0, {0.5 / T:g}) Hz, got {f}")
    out = []
    elev = make_controller("C", problem, T)
    for name in names:
        c = make_controller(name, problem, T, Q=Q if name == "C+dobc" else None)
        for f in freqs_hz:
            r = simulate(P, c, f, elevation_controller=elev, seed=seed)
            pred = 20 * np.log10(abs(predicted_rate_response(P.linear(), c, f)[0]))
            out.append(dataclasses.replace(r, predicted=float(pred)))
    return out


def sweep_suppression(problem, params=None, controllers=CONTROLLERS, freqs_hz=SWEEP_FREQS_HZ,
                      Q=None) -> dict:  # noqa: N803
    """Suppression (dB) against frequency for each controller: the analogue of Fig. 13.

    Returns
    -------
    dict
        ``{"freqs_hz": [...], "sim": {controller: [dB, ...]}, "linear": {...}}``.
    """
    runs = run_controllers(problem, params, controllers, freqs_hz, Q)
    sim, lin = {}, {}
    for r in runs:
        sim.setdefault(r.controller, []).append(r.value)
        lin.setdefault(r.controller, []).append(r.predicted)
    return {"freqs_hz": list(freqs_hz), "sim": sim, "linear": lin}


def cross_coupling(problem, params=None, freqs_hz=(1.0, 2.0, 5.0, 10.0, 20.0, 30.0),
                   driven: str = "el", torque_Nm: float = 0.05) -> dict:  # noqa: N803
    """Cross-coupling of the axes, as Figs. 8-9: ``|omega_other| / |omega_driven|`` in dB.

    The base is still; the ``driven`` axis gets a sinusoidal torque with its loop open, the
    other axis is held by the problem's controller, and both inertial rates are fitted at the drive
    frequency. The coupling comes from the rigid body alone (products of inertia and the
    velocity terms), friction and noise off.
    """
    P = (params or pod_params(problem)).linear()
    T = P.sample_time_s

    none = Controller("open", Filter(np.zeros((0, 0)), np.zeros(0), np.zeros(0), 0.0))
    held = make_controller("C", problem, T)
    out = []
    for f in freqs_hz:
        settle, dur = default_timing(f)
        az_c, el_c = (none, held) if driven == "az" else (held, none)
        r = simulate(P, az_c, f, elevation_controller=el_c, amplitude_deg_s=0.0,
                     drive_torque=(driven, torque_Nm, f), settle_s=settle, duration_s=dur)
        win = r.t_s >= r.settle_s
        a_az, _ = fit_sinusoid(r.t_s[win], r.y[win], f)
        a_el, _ = fit_sinusoid(r.t_s[win], r.traces["omega_ey_deg_s"][win], f)
        drv, oth = (a_az, a_el) if driven == "az" else (a_el, a_az)
        out.append(20 * np.log10(oth / drv))
    return {"driven": driven, "freqs_hz": list(freqs_hz), "coupling_db": out}
