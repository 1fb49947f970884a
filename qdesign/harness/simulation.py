"""``qdesign simulate``: the problem's own sampled loop, or the ``[pod]`` model it selects.

Without ``[pod]``, each controller (the problem's, with and without the DOB by default) runs
in the sampled-data loop of :mod:`qdesign.sim.sampled` on the nominal plant, on every
``[[plants]]`` entry and on a model of each measured sweep (:mod:`qdesign.harness.loopplants`),
against each disturbance of ``[disturbance]``; the linear prediction is printed beside
each simulated value. With ``[pod] model = "two-axes-gimbal"``, the nonlinear pod of
:mod:`qdesign.sim.podsim` is simulated instead (the paper's four controllers).
"""

from __future__ import annotations

import dataclasses
import sys

from ..certified.records import clean
from ..certified.status import SOLUTION_PRESENT
from ..core.errors import ProblemError, SimulationDiverged
from ..core.heavy import ct
from ..core.io import write_json
from ..loop.saved import judge_saved, load_saved
from ..sim import pod
from ..sim.controllers import canonical_controller, make_controller
from ..sim.linear import current_to_rate, gyro_model
from ..sim.prediction import predicted_quantity
from ..sim.record import RECOVERY_BAND, Disturbance
from ..sim.sampled import MAX_SAMPLES, SampledLoop, build_loop
from .loopplants import describe_fit, loop_plants
from .plots import simulate_figures
from .runs import design_q_for_dob, run_controllers

__all__ = ["generic_runs", "generic_predictions", "run_simulate_command", "disturbances"]


def disturbances(problem, freqs_hz):
    """The :class:`qdesign.sim.record.Disturbance` list: sinusoids, then a step if asked."""
    at = problem.disturbance.at if problem.disturbance.at != "base" else "input"
    out = [Disturbance("sine", at, problem.disturbance.amplitude, float(f)) for f in freqs_hz]
    if problem.disturbance.step:
        out.append(Disturbance("step", at, problem.disturbance.amplitude))
    return out


def generic_runs(problem, controller, freqs_hz, *, plant=None, plant_name="nominal",
                 extra_delay_samples=None, seed: int = 0) -> list:
    """Simulated runs of the problem's own loop with ``controller``."""
    loop = build_loop(problem, controller, plant=plant, plant_name=plant_name,
                      extra_delay_samples=extra_delay_samples)
    return [loop.simulate(d, seed=seed) for d in disturbances(problem, freqs_hz)]


def generic_predictions(problem, controller, freqs_hz) -> dict:
    """The linear sampled-data prediction (dB) of the problem's loop at each frequency."""
    loop = build_loop(problem, controller)
    sines = [d for d in disturbances(problem, freqs_hz) if d.kind == "sine"]
    return {f"{d.freq_hz:g}": predicted_quantity(loop, d) for d in sines}


def _controllers(problem, requested):
    if problem.controller is None:
        raise ProblemError("simulate needs the problem's [controller] (the loop to close)")
    default = ["pid", "pid-i", "C", "C+dobc"] if problem.pod is not None else ["C", "C+dobc"]
    return [canonical_controller(problem, n) for n in (requested or default)]


def _check_frequencies(problem, freqs, dt):
    nyq = 0.5 / dt
    for f in freqs:
        if not f < nyq:
            raise ProblemError(f"--freq-hz {f:g} is not below the Nyquist frequency {nyq:g} Hz "
                               f"of dt = {dt:g} s")
        samples = (2.0 + 6.0 / f) / dt
        if samples > MAX_SAMPLES:
            raise ProblemError(f"--freq-hz {f:g} needs a run of about {samples:.3g} samples at "
                               f"dt = {dt:g} s (more than {MAX_SAMPLES})")


def _pod_stability(problem, P, controller):
    """Refuse to report a pod run whose linearised loop is unstable."""
    loop = SampledLoop(current_to_rate(P.linear()), ct.ss(gyro_model(P)),
                       controller.as_lti(P.sample_time_s), P.sample_time_s,
                       P.computation_delay_samples + P.extra_delay_samples)
    rho = loop.spectral_radius()
    if rho >= 1.0:
        raise SimulationDiverged(
            f"the {controller.name} loop of the pod is unstable: closed-loop spectral radius "
            f"{rho:.6g} >= 1 with {loop.delay} samples of delay (linearised axis)",
            t_s=0.0, loop=controller.name)


def _simulate_pod(problem, args, names, freqs, q):

    changes = {}
    if args.extra_delay_samples is not None:
        changes["extra_delay_samples"] = args.extra_delay_samples
    P = pod.params(problem, **changes)
    if args.friction is not None:
        P = P.with_(friction=dataclasses.replace(P.friction, model=args.friction))
    for n in names:
        _pod_stability(problem, P, make_controller(n, problem, P.sample_time_s,
                                                   Q=q if q else None))
    runs = run_controllers(problem, P, names, freqs, Q=q if q else None, seed=args.seed)
    print(f"{'controller':16s} {'freq (Hz)':>9s} {'suppression (dB)':>17s} {'linear (dB)':>12s} "
          f"{'rms (deg/s)':>12s} {'peak (deg/s)':>13s}")
    for r in runs:
        print(f"{r.controller:16s} {r.freq_hz:9.3g} {r.value:17.2f} {r.predicted:12.2f} "
              f"{r.rms:12.4f} {r.peak:13.4f}")
    payload = {"model": "two-axes-gimbal", "runs": [r.summary() for r in runs],
               "params": P.to_dict()}
    return payload, runs, P


def _generic_line(r) -> str:
    """One row of the sampled-loop table.

    A step prints its peak and recovery from the onset (the values of its JSON record), a
    sinusoid its settled rms and peak.
    """
    unit = " dB" if r.quantity == "gain_db" else "   "
    head = (f"{r.controller:14s} {r.plant:10s} {r.disturbance.label:22s} "
            f"{r.value:8.3f}{unit} {r.predicted:8.3f}{unit}")
    if r.disturbance.kind != "step":
        return f"{head} {r.rms:10.4g} {r.peak:10.4g}"
    rec = r.info.get("step_recovery_time_s")
    rec = "never" if rec is None else f"{rec:.4g}"
    return f"{head} {'-':>10s} {r.info['step_peak']:10.4g} {rec:>12s}"


def _simulate_generic(problem, args, names, freqs, q):
    plants, left_out = loop_plants(problem)
    runs, diverged = [], []
    for n in names:
        c = make_controller(n, problem, problem.dt_s, Q=q if q else None)
        for lp in plants:
            pname, P_i = lp.name, lp.plant
            try:
                runs += generic_runs(problem, c, freqs, plant=P_i, plant_name=pname,
                                     extra_delay_samples=args.extra_delay_samples,
                                     seed=args.seed)
            except SimulationDiverged as exc:  # a row that says so; the other loops go on
                diverged.append({"controller": c.name, "plant": pname, "t_s": exc.t_s,
                                 "message": " ".join(str(exc).split())})
    print(f"{'controller':14s} {'plant':10s} {'disturbance':22s} {'simulated':>11s} "
          f"{'linear':>11s} {'rms':>10s} {'peak':>10s} {'recovery (s)':>12s}")
    for r in runs:
        print(_generic_line(r))
    for dv in diverged:
        print(f"{dv['controller']:14s} {dv['plant']:10s} diverged: {dv['message']}")
    for lp in plants:
        if lp.source == "measurement":
            print(describe_fit(lp.to_dict()))
    for why in left_out:
        print(why)
    band = f"{100 * RECOVERY_BAND:g}%"
    print("simulated = gain of the output at the samples over the disturbance (sinusoid, dB) "
          "or its final value over the step; linear = the sampled-data prediction; rms, peak = "
          "of the output once settled (sinusoid) or, for a step, peak = its largest |y| from "
          f"the onset; recovery = time from the onset until |y - final| stays within {band} "
          "of the peak deviation (outputs in the problem's units)")
    payload = {"model": "sampled-data loop", "dt_s": problem.dt_s,
               "dt_default": problem.dt_is_default,
               "delay_samples": problem.loop.delay_samples if args.extra_delay_samples is None
               else problem.loop.computation_delay_samples + args.extra_delay_samples,
               "runs": [r.summary() for r in runs], "diverged": diverged,
               "plants": [lp.to_dict() for lp in plants], "plants_left_out": left_out}
    return payload, runs, None


def run_simulate_command(problem, args) -> int:
    """``qdesign simulate``: every input checked first, then the design, then the runs."""
    names = _controllers(problem, args.controller)
    if args.friction is not None and problem.pod is None:
        raise ProblemError("--friction applies to a [pod] model; this problem's plant is linear")
    freqs = list(args.freq_hz or problem.disturbance_freqs_hz)
    _check_frequencies(problem, freqs, problem.dt_s)
    q = None
    if "C+dobc" in names:
        if getattr(args, "design", None) is not None:  # the saved Q, judged again, as saved

            q = judge_saved(problem, load_saved(args.design))
        else:
            q = design_q_for_dob(problem, args.q_method)
    skipped = {}
    if q is not None and q.status not in SOLUTION_PRESENT:  # its loop is unstable: say so
        skipped = {n: q.info.get("status_reason", q.status) for n in names if n == "C+dobc"}
        names = [n for n in names if n != "C+dobc"]
        for why in skipped.values():
            print(f"{problem.controller_name}+dobc ({args.q_method} Q): not simulated: {why}")
    if problem.pod is not None:
        payload, runs, P = _simulate_pod(problem, args, names, freqs, q)
    else:
        payload, runs, P = _simulate_generic(problem, args, names, freqs, q)
    payload["q"] = None if q is None else {"method": q.method, "status": q.status,
                                          "verified_gamma": q.verified_gamma,
                                          "order": q.order, "certified": q.certified,
                                          "dt_s": q.dt,
                                          "sampled_loop": q.info.get("sampled_loop")}
    payload["not_simulated"] = skipped
    if args.plot is not None:
        for path in simulate_figures(problem, runs, args.plot, params=P, names=names,
                                     Q=q.Q if q else None):
            print(f"wrote {path}")
    if args.json is not None:
        write_json(args.json, clean(payload))
        print(f"wrote {args.json}")
    sys.stdout.flush()
    return 0
