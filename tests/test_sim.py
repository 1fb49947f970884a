import dataclasses
import json
import re
from pathlib import Path

import control as ct
import numpy as np
import pytest
from reference_cases import paper_printed_q

import qdesign as qd
from qdesign import sim
from qdesign.cli import main
from qdesign.harness.runs import cross_coupling, run_controllers
from qdesign.sim.friction import friction_array, friction_step, stribeck_g

# its module fixtures are made once: one worker runs the module (--dist loadgroup)
pytestmark = pytest.mark.xdist_group("sim")

P0 = sim.GimbalParams()  # the pod's parameters, with the paper's loop (1 kHz, 1 + 3 samples)


@pytest.fixture(scope="module")
def hinf_q(paper_hinf):
    return paper_hinf.Q


def _open():
    """A zero controller: both loops open."""
    return sim.controllers.Controller(
        "open", sim.controllers.Filter(np.zeros((0, 0)), np.zeros(0), np.zeros(0), 0.0))


def test_linearised_axis_is_G_v(paper):
    # analytic small-signal model of the simulator against G_v of Section IV
    w = np.logspace(-1, np.log10(2 * np.pi * 500), 200)
    G = np.asarray(sim.current_to_rate(P0)(1j * w)).ravel()
    Gv = np.asarray(paper.plant(1j * w)).ravel()
    np.testing.assert_allclose(20 * np.log10(np.abs(G / Gv)), 0.0, rtol=0, atol=0.05)
    np.testing.assert_allclose(np.degrees(np.angle(G / Gv)), 0.0, rtol=0, atol=0.5)


@pytest.mark.parametrize("f", [1.0, 10.0, 50.0])
def test_simulated_open_loop_is_G_v(paper, f):
    # the nonlinear simulator itself (friction viscous, base still): |omega / i_ref| = |G_v ZOH|
    P = P0.linear()
    T = P.sample_time_s
    r = sim.simulate(P, _open(), f, amplitude_deg_s=0.0, settle_s=2.0, duration_s=4.0,
                     current_command=(0.01, f))
    win = r.t_s >= 2.0
    amp, _ = sim.fit_sinusoid(r.t_s[win], r.y[win] * np.pi / 180, f)
    wj = 2j * np.pi * f
    zoh = abs((1 - np.exp(-wj * T)) / (wj * T))
    expect = abs(complex(np.asarray(paper.plant(wj)).ravel()[0])) * zoh * 0.01
    np.testing.assert_allclose(20 * np.log10(amp / expect), 0.0, rtol=0, atol=0.1)


@pytest.mark.parametrize("name", ["zero-type", "zero-type+dobc"])
@pytest.mark.parametrize("f", [0.5, 3.0, 10.0])
def test_halving_the_step_changes_less_than_0p1_db(paper, hinf_q, name, f):
    c = sim.make_controller(name, paper, P0.sample_time_s, Q=hinf_q)
    a = sim.simulate(P0, c, f, substeps=2)
    b = sim.simulate(P0, c, f, substeps=4)
    assert abs(a.value - b.value) < 0.1


@pytest.mark.parametrize("name", ["pid", "pid-i", "zero-type", "zero-type+dobc"])
def test_linear_theory_within_0p5_db(paper, hinf_q, name):
    P = P0.linear()
    for r in run_controllers(paper, P, [name], (0.5, 3.0, 10.0), Q=hinf_q):
        assert abs(r.value - r.predicted) < 0.5, (r.freq_hz, r.value, r.predicted)


def test_dobc_improves_on_zero_type_at_each_frequency(paper, hinf_q):
    runs = run_controllers(paper, P0, ["zero-type", "zero-type+dobc"], (0.5, 3.0, 10.0),
                           Q=hinf_q)
    by = {(r.controller, r.freq_hz): r.value for r in runs}
    for f in (0.5, 3.0, 10.0):
        assert by[("zero-type+dobc", f)] < by[("zero-type", f)] - 1.0


def test_printed_q_also_works_in_the_dob(paper):
    c = sim.make_controller("zero-type+dobc", paper, P0.sample_time_s, Q=paper_printed_q())
    z = sim.make_controller("zero-type", paper, P0.sample_time_s)
    a, b = sim.simulate(P0, c, 0.5), sim.simulate(P0, z, 0.5)
    assert a.value < b.value - 10.0


def test_coupling_sign_and_size(paper):
    # both loops open, friction off, base still: a torque on elevation turns azimuth the other
    # way, phi'' = -(M_ae / M_aa) theta'' with M_ae = K_yz at theta = 0 (rigid body)
    P = P0.linear().with_(friction=dataclasses.replace(P0.linear().friction, model="off"))
    open_ = _open()
    r = sim.simulate(P, open_, 1.0, amplitude_deg_s=0.0, drive_torque=("el", 0.01, 0.0),
                     settle_s=0.0, duration_s=0.2)
    ratio = r.y[-1] / r.traces["omega_ey_deg_s"][-1]
    expect = -P.K_yz / (P.J_az + P.J_ez)
    np.testing.assert_allclose(ratio, expect, rtol=1e-2, atol=0)
    r2 = sim.simulate(P.with_(K_yz=-P.K_yz), open_, 1.0, amplitude_deg_s=0.0,
                      drive_torque=("el", 0.01, 0.0), settle_s=0.0, duration_s=0.2)
    np.testing.assert_allclose(r2.y[-1] / r2.traces["omega_ey_deg_s"][-1], -expect, rtol=2e-2,
                               atol=0)


def test_coupling_below_minus_25_db_within_30_hz(paper):
    for driven in ("el", "az"):
        c = cross_coupling(paper, P0, freqs_hz=(2.0, 10.0, 30.0), driven=driven)
        assert max(c["coupling_db"]) < -25.0
    # and it grows with the product of inertia: twice K_yz, about +6 dB at 30 Hz
    a = cross_coupling(paper, P0, freqs_hz=(30.0,))["coupling_db"][0]
    b = cross_coupling(paper, P0.with_(K_yz=2 * P0.K_yz), freqs_hz=(30.0,))["coupling_db"][0]
    np.testing.assert_allclose(b - a, 20 * np.log10(2), rtol=0, atol=0.3)


def test_friction_depends_on_direction():
    fp = friction_array(P0.friction)
    assert stribeck_g(fp, 0.1) != stribeck_g(fp, -0.1)
    for model in ("stribeck", "viscous", "lugre"):
        f = friction_array(dataclasses.replace(P0.friction, model=model))
        # steady sliding: LuGre's bristles settle at z = g(v)/sigma0 sign(v)
        zp = zn = 0.0
        for _ in range(2000):
            Fp, kp, zp = friction_step(f, 0.2, zp, 1e-4)
            Fn, kn, zn = friction_step(f, -0.2, zn, 1e-4)
        Tp, Tn = Fp + kp * 0.2, Fn + kn * -0.2
        assert Tp > 0 > Tn  # friction opposes the motion
        assert abs(Tp) != pytest.approx(abs(Tn), rel=1e-3)  # and differs with direction
        if model == "lugre":
            np.testing.assert_allclose(Fp, stribeck_g(fp, 0.2), rtol=1e-6, atol=0)
            np.testing.assert_allclose(Fn, -stribeck_g(fp, -0.2), rtol=1e-6, atol=0)


def test_loop_delay_estimate(paper):
    d = sim.estimate_loop_delay(paper, P0)
    np.testing.assert_allclose(d["crossover_hz"], 13.85, rtol=2e-3, atol=0)
    np.testing.assert_allclose(d["delay_pm_s"], 4.73e-3, rtol=5e-3, atol=0)
    assert d["extra_delay_samples"] == P0.extra_delay_samples == 3


@pytest.mark.parametrize("delay_s", [0.0, 0.0045])
def test_margins_with_a_delay_are_python_controls_of_the_exact_response(paper, delay_s):
    """The margins of L e^{-s T} as control.stability_margins reads them from dense data
    (its spline's error far below the 1e-8 asserted: 1e-11 apart on 40 000 points), and a
    delay only turns the phase: PM(T) = PM(0) - w_c T, at the same crossover."""
    L = ct.series(ct.ss(paper.controller), ct.ss(paper.plant))
    w = np.logspace(-1, 4, 5000)
    pm, gm_db, wc = sim.linear.margins_with_delay(L, delay_s, np.logspace(-1, 4, 500))
    resp = np.asarray(L(1j * w)).ravel() * np.exp(-1j * w * delay_s)
    gm, pm_ref, _, _, wc_ref, _ = ct.stability_margins(
        (np.abs(resp), np.degrees(np.unwrap(np.angle(resp))), w))
    np.testing.assert_allclose([pm, wc], [pm_ref, wc_ref], rtol=1e-8, atol=0)
    if delay_s:
        np.testing.assert_allclose(gm_db, 20 * np.log10(gm), rtol=1e-8, atol=0)
        pm0, _, wc0 = sim.linear.margins_with_delay(L, 0.0, np.logspace(-1, 4, 500))
        np.testing.assert_allclose(pm, pm0 - np.degrees(wc0 * delay_s), rtol=1e-10, atol=0)
    else:
        assert gm_db == np.inf and not np.isfinite(gm)  # no phase crossover without it


@pytest.mark.parametrize("integrators", [1, 2])
def test_pid_tuning_meets_crossover_and_margin(paper, integrators):
    C, info = sim.tune_pid(paper, integrators)
    ref = sim.controllers._margins(ct.series(paper.controller, paper.plant))
    np.testing.assert_allclose(info["omega_c_rad_s"], ref[1], rtol=1e-3, atol=0)
    np.testing.assert_allclose(info["pm_deg"], ref[0], rtol=0, atol=0.1)
    # the closed loop with the simulation's delay is stable (discrete, with the gyro)
    T = P0.sample_time_s
    Pd = ct.c2d(ct.series(sim.current_to_rate(P0), ct.ss(sim.linear.gyro_model(P0))), T, "zoh")
    L = ct.c2d(ct.ss(C), T, "tustin") * Pd * ct.tf([1], [1] + [0] * 4, T)
    assert np.abs(ct.poles(ct.feedback(L, 1))).max() < 1


def test_bad_simulation_inputs(paper, hinf_q):
    with pytest.raises(qd.ProblemError, match="unknown controller 'foo'"):
        sim.make_controller("foo", paper, 1e-3)
    with pytest.raises(qd.ProblemError, match="needs a Q filter"):
        sim.make_controller("zero-type+dobc", paper, 1e-3)
    with pytest.raises(qd.ProblemError, match="discrete Q has dt = 0.002 s"):
        sim.make_controller("zero-type+dobc", paper, 1e-3, Q=ct.c2d(hinf_q, 0.002))
    with pytest.raises(qd.ProblemError, match="freq_hz must lie in"):
        run_controllers(paper, P0, ["zero-type"], (600.0,))


def test_diverging_pod_raises_simulation_diverged(paper, hinf_q):
    # 40 samples of extra delay destabilise the zero-type loop: a run that fails, not bad input
    c = sim.make_controller("zero-type", paper, P0.sample_time_s)
    with pytest.raises(qd.SimulationDiverged, match="diverged at t = ") as e:
        sim.simulate(P0.with_(extra_delay_samples=40), c, 3.0)
    assert not isinstance(e.value, qd.ProblemError) and e.value.t_s > 0


def test_cli_simulate_contract(tmp_path, capsys):
    out = tmp_path / "s.json"
    rc = main(["simulate", "paper", "--controller", "zero-type", "--freq-hz", "3",
               "--json", str(out)])
    assert rc == 0
    data = json.loads(out.read_text())
    assert set(data) >= {"runs", "params"}
    (run,) = data["runs"]
    # the one run record of every simulated loop (qdesign.sim.record.Run.summary)
    assert set(run) == {"controller", "plant", "disturbance", "freq_hz", "gain_db",
                        "predicted_gain_db", "rms", "peak", "units"}
    assert data["model"] == "two-axes-gimbal"
    assert run["controller"] == "zero-type" and run["freq_hz"] == 3.0
    assert run["plant"] == "pod" and run["disturbance"] == "sine 3 Hz at base"
    assert run["units"] == "deg/s" and run["gain_db"] < -10
    # the prediction of the same loop with friction reduced to its viscous part
    P = sim.params_for_problem(qd.load_problem("paper")).linear()
    c = sim.make_controller("zero-type", qd.load_problem("paper"), P.sample_time_s)
    expect = 20 * np.log10(abs(sim.predicted_rate_response(P, c, 3.0)[0]))
    np.testing.assert_allclose(run["predicted_gain_db"], expect, rtol=0, atol=1e-9)


@pytest.mark.parametrize("args, message", [
    (["simulate", "paper", "--controller", "lqr"], "unknown controller 'lqr'"),
    (["simulate", "paper", "--freq-hz", "0"], "a frequency in Hz must be a finite number"),
    (["simulate", "paper", "--freq-hz", "700"], "not below the Nyquist frequency 500 Hz"),
    (["simulate", "paper", "--freq-hz", "1e-9"], "would need a simulation of years"),
    (["simulate", "paper", "--extra-delay-samples", "-1"], "must lie in [0, 1000]"),
])
def test_cli_simulate_bad_input(tmp_path, capsys, args, message):
    out = tmp_path / "o.json"
    try:
        rc = main([*args, "--json", str(out)])
    except SystemExit as exc:
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize("name", ["zero-type", "zero-type+dobc"])
def test_controller_as_lti_matches_K_eff(paper, hinf_q, name):
    c = sim.make_controller(name, paper, 1e-3, Q=hinf_q)
    w = np.logspace(-1, np.log10(3000.0), 40)
    K = np.asarray(c.as_lti(1e-3)(np.exp(1j * w * 1e-3))).ravel()
    # 1e-4: with the DOB's delay in the command's filter the two DOB filters no longer share
    # Q_d's states, and the hinf Q's pole at 7.4e4 rad/s (z ~ 1e-32) conditions the closure
    np.testing.assert_allclose(K, -c.K_eff(w, 1e-3), rtol=1e-4, atol=1e-10)


# --- the sampled-data loop of any problem (issue #9) ------------------------------------------

@pytest.fixture(scope="module")
def motor(tmp_path_factory):
    from reference_cases import DC_MOTOR

    path = tmp_path_factory.mktemp("motor") / "dc_motor.toml"
    path.write_text(DC_MOTOR + "[[plants]]\nname = 'hot'\nnum = [40.0]\n"
                               "den = [5e-5, 0.025, 1.0]\n")
    return qd.load_problem(path)


@pytest.mark.parametrize("name", ["PI", "PI+dobc"])
def test_sampled_loop_agrees_with_its_linear_prediction(motor, name):
    from qdesign.harness.simulation import generic_runs

    d = qd.design_socp(motor)  # in z at the motor's 2 kHz: the Design carries its filters
    c = sim.make_controller(name, motor, motor.dt_s, Q=d)
    for plant_name, P_i in [("nominal", None), ("hot", motor.plants[0][1])]:
        runs = generic_runs(motor, c, motor.disturbance_freqs_hz, plant=P_i,
                            plant_name=plant_name)
        sines = [r for r in runs if r.quantity == "gain_db"]
        assert len(sines) == 3 and runs[-1].quantity == "final_value"
        for r in sines:  # issue #9: simulation and sampled-data prediction within 0.1 dB
            assert abs(r.value - r.predicted) < 0.1, (plant_name, r.disturbance.label)
        step = runs[-1]
        np.testing.assert_allclose(step.value, step.predicted, rtol=0, atol=1e-3)


def test_dob_improves_the_motor_at_low_frequency(motor):
    from qdesign.harness.simulation import generic_predictions

    d = qd.design_hinf(motor)
    base = generic_predictions(motor, sim.make_controller("PI", motor, motor.dt_s),
                               motor.disturbance_freqs_hz)
    dob = generic_predictions(motor, sim.make_controller("PI+dobc", motor, motor.dt_s, Q=d.Q),
                              motor.disturbance_freqs_hz)
    # at 1 Hz the DOB's |1 - Q| adds its rejection to the PI's
    assert dob["1"] < base["1"] - 10.0


def test_sampled_loop_with_a_sensor_and_output_disturbance(write_problem):
    from reference_cases import DC_MOTOR

    from qdesign.harness.simulation import generic_runs

    text = DC_MOTOR.replace("[disturbance]\n", "[disturbance]\nat = 'output'\n") + \
        "[loop.sensor]\nnum = [1.0]\nden = [2e-4, 1.0]\n"
    p = qd.load_problem(write_problem(text))
    d = qd.design_hinf(p)
    c = sim.make_controller("PI+dobc", p, p.dt_s, Q=d.Q)
    for r in generic_runs(p, c, (2.0, 20.0)):
        if r.quantity == "gain_db":
            assert abs(r.value - r.predicted) < 0.1


def test_a_diverging_sampled_loop_is_a_failed_run_not_bad_input(motor):
    from qdesign.sim.record import Disturbance
    from qdesign.sim.sampled import build_loop

    c = sim.make_controller("PI", motor, motor.dt_s)
    loop = build_loop(motor, c, extra_delay_samples=200)  # 0.1 s of delay: unstable
    assert loop.spectral_radius() > 1
    with pytest.raises(qd.SimulationDiverged, match="spectral radius") as e:
        loop.simulate(Disturbance("sine", "input", 1.0, 5.0))
    assert not isinstance(e.value, qd.ProblemError)


def test_cli_simulate_own_plant(tmp_path, capsys, motor):
    out = tmp_path / "s.json"
    rc = main(["simulate", motor.source, "--json", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "PI+dobc" in text and "hot" in text and "step at input" in text
    data = json.loads(out.read_text())
    assert data["model"] == "sampled-data loop" and data["dt_s"] == 5e-4
    assert {r["plant"] for r in data["runs"]} == {"nominal", "hot"}
    for r in data["runs"]:
        if "gain_db" in r:
            assert abs(r["gain_db"] - r["predicted_gain_db"]) < 0.1


def test_cli_simulate_a_diverging_loop_is_a_row(tmp_path, capsys, motor):
    out = tmp_path / "s.json"
    rc = main(["simulate", motor.source, "--controller", "PI", "--extra-delay-samples", "300",
               "--json", str(out)])
    assert rc == 0  # a loop that diverges is reported, the others are run and written
    text = capsys.readouterr().out
    assert "diverged" in text and "spectral radius" in text
    data = json.loads(out.read_text())
    assert {d["plant"] for d in data["diverged"]} == {"nominal", "hot"}
    assert all(d["t_s"] > 0 for d in data["diverged"]) and data["runs"] == []


def test_cli_simulate_pod_with_thousands_of_samples_of_delay_exits_1(tmp_path, capsys):
    rc = main(["simulate", "paper", "--controller", "zero-type", "--extra-delay-samples",
               "1000", "--freq-hz", "3"])
    assert rc == 1
    err = capsys.readouterr().err
    assert "SimulationDiverged" in err and "spectral radius" in err


def test_every_simulated_loop_returns_the_one_run_record(motor, paper):
    """The pod and the sampled loop of any problem return the same record (issue #21), whose
    summary has the same keys; each measures its output the same way (record.measure)."""
    from qdesign.harness.simulation import generic_runs
    from qdesign.sim.record import Run, fit_sinusoid

    P = sim.params_for_problem(paper)
    pod_run = sim.simulate(P, sim.make_controller("zero-type", paper, P.sample_time_s), 3.0)
    (loop_run,) = generic_runs(motor, sim.make_controller("PI", motor, motor.dt_s), (3.0,))[:1]
    assert isinstance(pod_run, Run) and isinstance(loop_run, Run)
    assert set(pod_run.summary()) - {"predicted_gain_db"} == set(loop_run.summary()) - {
        "predicted_gain_db"}
    assert (pod_run.plant, pod_run.units, loop_run.plant, loop_run.units) == (
        "pod", "deg/s", "nominal", "")
    for r in (pod_run, loop_run):  # the value is the fitted gain of y over the disturbance
        win = r.t_s >= r.settle_s
        amp, _ = fit_sinusoid(r.t_s[win], r.y[win], 3.0)
        np.testing.assert_allclose(r.value, 20 * np.log10(amp / r.disturbance.amplitude),
                                   rtol=0, atol=1e-12)
        np.testing.assert_allclose(r.rms, np.sqrt(np.mean(r.y[win] ** 2)), rtol=1e-12, atol=0)
        assert r.t_s.shape == r.y.shape == r.u.shape == r.d.shape


@pytest.mark.parametrize("args, message", [
    (("ramp", "input", 1.0, 1.0), "a disturbance is a 'sine' or a 'step', got 'ramp'"),
    (("sine", "sensor", 1.0, 1.0), "enters at the plant's 'input' or 'output' or at the 'base'"),
    (("sine", "input", float("nan"), 1.0), "amplitude must be a finite number >= 0"),
    (("sine", "input", 1.0, None), "a sinusoid needs a frequency >= 0 in Hz, got None"),
])
def test_a_bad_disturbance_is_refused(args, message):
    from qdesign.sim.record import Disturbance

    with pytest.raises(qd.ProblemError, match=re.escape(message)):
        Disturbance(*args)


def test_simulate_prints_the_step_peak_and_recovery_of_its_json(tmp_path, capsys):
    """Issue #29: a step's printed peak is its JSON's step_peak (it printed the settled
    window's 1e-14), and its recovery time is printed beside it."""
    spec = Path(__file__).resolve().parents[1] / "experiments" / "problems" / "belt_axis_rd3.toml"
    assert main(["simulate", str(spec), "--json", str(tmp_path / "s.json")]) == 0
    out = capsys.readouterr().out
    steps = [r for r in json.loads((tmp_path / "s.json").read_text())["runs"]
             if r["disturbance"].startswith("step")]
    assert len(steps) == 2
    for r in steps:
        line = next(ln for ln in out.splitlines()
                    if ln.split()[:2] == [r["controller"], r["plant"]] and "step" in ln)
        cells = line.split()
        assert cells[-3] == "-"
        np.testing.assert_allclose(float(cells[-2]), r["step_peak"], rtol=1e-3, atol=0)
        np.testing.assert_allclose(float(cells[-1]), r["step_recovery_time_s"], rtol=1e-3,
                                   atol=0)
        assert r["step_peak"] > 0.5  # the printed value is the response, not the tail's 1e-14
