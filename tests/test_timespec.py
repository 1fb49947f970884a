"""Time-domain specifications as exact convex constraints (issue #32): a load step's peak and
recovery, and the rms of the command noise, imposed in the sampled loop and certified on the
exported filters here, independently of the design code (python-control and scipy only).

The axes are not the paper's: a belt axis of relative degree 3 and a double integrator, both
with a 1 kHz loop and one sample of computation delay (experiments/problems), and the paper
itself with its DOB modelling the loop's four samples of delay.
"""

import json
import tomllib
from pathlib import Path

import control as ct
import numpy as np
import pytest
from test_loop_design import exported_loop_parts

import qdesign as qd
from qdesign.cli import main
from qdesign.loop.timespec import judge
from qdesign.problem import embedded_data, problem_from_dict

# its module fixtures are made once: one worker runs the module (--dist loadgroup)
pytestmark = pytest.mark.xdist_group("timespec")

PROBLEMS = Path(__file__).resolve().parents[1] / "experiments" / "problems"

# the belt axis's default design (checked below): a unit step of load peaks at |y| = 1.14 at
# 20 ms and is back within 0.1 only after 209 ms; asked: peak <= 1, back within 0.1 by 50 ms
BELT_STEP = {"peak_max": 1.0, "recovery_band": 0.1, "recovery_time_s": 0.05}
# its default command noise for 1e-3 rms sensor noise: 0.0152 rms; asked: 0.012
BELT_NOISE = {"noise_rms": 1e-3, "rms_max": 0.012}
# the spec designs beyond the `belt` fixture's (the default basis, 32 Laguerre functions) on 24:
# the same constraints imposed, binding and certified, about 2.3x faster (3.1 s -> 1.4 s for
# both specs on the belt axis, measured)
SPEC_ORDER = 24


def _data(name):
    return tomllib.loads((PROBLEMS / f"{name}.toml").read_text())


def _problem(name, **specs):
    data = _data(name)
    if specs:
        data["specs"] = specs
    return problem_from_dict(data, name=name)


@pytest.fixture(scope="module")
def belt():
    """The belt axis: its default design and the design with both specs."""
    p0 = _problem("belt_axis_rd3")
    p = _problem("belt_axis_rd3", step=BELT_STEP, noise=BELT_NOISE)
    return p, qd.design_socp(p0), qd.design_socp(p)


def _exported(design, tmp_path):
    src = tmp_path / "d.json"
    src.write_text(design.to_json())
    out = tmp_path / "exp"
    assert main(["export", str(src), "--out", str(out)]) == 0
    return json.loads((out / "filters.json").read_text())


def _loop_from_export(problem, data):
    """``(y/d, u/n)`` of the sampled loop with the exported cascades, built here.

    ``y = P_d (z^-D u + d)`` and ``u = -K (y + n)`` (test_loop_design.exported_loop_parts).
    """
    Pd, K, delay = exported_loop_parts(problem, data)
    y_d = ct.feedback(Pd, ct.series(K, delay))
    u_n = -ct.feedback(K, ct.series(delay, Pd))
    return y_d, u_n


def test_the_default_design_misses_both_specs(belt):
    p, d0, _ = belt
    r = judge(p, d0)
    step, noise = r["td:step"]["nominal"], r["td:noise"]["nominal"]
    assert step["peak"] > 1.1 and step["recovery_time_s"] > 0.2
    assert noise["rms"] > 0.015
    assert r["td:step"]["ratio"] > 3.0 and r["td:noise"]["ratio"] > 1.2


def test_the_spec_design_meets_them_in_the_loop_built_from_its_export(belt, tmp_path):
    p, d0, d = belt
    assert d.status in qd.result.SOLUTION_PRESENT, d.info.get("status_reason")
    assert d.spec["verdict"] == "met", d.spec["reason"]
    # both bind: at their cones' level (held lower where the solver ends a few 1e-5 above
    # it, 3e-4 here; 1% is what the test allows on any machine), certified on the shipped
    # filters
    for k in ("td:step", "td:noise"):
        assert 0.99 <= d.constraints[k] <= 1.0
        assert d.info["certificates"][k]["method"] == "time_domain"
    # the price in eq. (35): above the default's, by a few per cent
    assert d0.verified_gamma < d.verified_gamma < 1.2 * d0.verified_gamma
    y_d, u_n = _loop_from_export(p, _exported(d, tmp_path))
    t = np.arange(4000) * 1e-3
    y = ct.forced_response(y_d, T=t, U=np.ones(t.size)).outputs
    assert np.max(np.abs(y)) <= BELT_STEP["peak_max"] * (1 + 1e-6)
    late = t >= BELT_STEP["recovery_time_s"]
    assert np.max(np.abs(y[late])) <= BELT_STEP["recovery_band"] * (1 + 1e-6)
    assert np.max(np.abs(y[late])) >= 0.99 * BELT_STEP["recovery_band"]  # it binds
    # the command noise: an H2 norm from the Gramian of the loop built here
    rms = BELT_NOISE["noise_rms"] * float(ct.norm(u_n, 2))
    np.testing.assert_allclose(rms, BELT_NOISE["rms_max"] * d.constraints["td:noise"],
                               rtol=1e-6, atol=0)
    np.testing.assert_allclose(rms, d.info["time_specs"]["td:noise"]["nominal"]["rms"],
                               rtol=1e-8, atol=0)


def test_the_noise_rms_is_the_gramian_of_the_sampled_loop(belt):
    """``control.norm(., 2)`` against the Lyapunov equation solved by scipy, and a simulation."""
    p, d0, _ = belt
    rec = judge(p, d0)["td:noise"]["nominal"]
    loop = qd.sim.sampled.build_loop(p, qd.sim.controllers.make_controller(
        "C+dobc", p, 1e-3, Q=d0.discretize()), dt=1e-3)
    A, Bn, _, _, Cu, Dk, _, _ = loop.closed_loop(None)
    from scipy.linalg import solve_discrete_lyapunov

    W = solve_discrete_lyapunov(A, Bn @ Bn.T)
    rms = 1e-3 * float(np.sqrt((Cu @ W @ Cu.T)[0, 0] + Dk**2))
    # two Lyapunov solvers (slycot's, scipy's) on one loop agree to its conditioning: 1e-10
    # on one default design, 2.7e-8 on the next (the optimum's poles moved in their 8th digit)
    np.testing.assert_allclose(rec["rms"], rms, rtol=1e-6, atol=0)
    # 200 000 samples of white noise through the loop: the sample rms within 1%
    n = np.random.default_rng(1).standard_normal(200_000) * 1e-3
    u = ct.forced_response(ct.ss(A, Bn, Cu, [[Dk]], 1e-3), U=n).outputs
    np.testing.assert_allclose(np.sqrt(np.mean(u[1000:] ** 2)), rms, rtol=0.01, atol=0)


def test_tightening_each_spec_changes_the_design():
    faster = _problem("belt_axis_rd3", step={**BELT_STEP, "recovery_time_s": 0.04})
    base = _problem("belt_axis_rd3", step=BELT_STEP)
    a, b = qd.design_socp(base, order=SPEC_ORDER), qd.design_socp(faster, order=SPEC_ORDER)
    for d in (a, b):
        assert d.status in qd.result.SOLUTION_PRESENT
        assert 0.99 <= d.constraints["td:step"] <= 1.0
    assert b.verified_gamma > a.verified_gamma * (1 + 1e-3)
    assert b.info["time_specs"]["td:step"]["nominal"]["recovery_time_s"] <= 0.04
    quiet = _problem("belt_axis_rd3", noise={**BELT_NOISE, "rms_max": 0.010})
    c = qd.design_socp(quiet, order=SPEC_ORDER)
    assert c.status in qd.result.SOLUTION_PRESENT
    assert 0.99 * 0.010 <= c.info["time_specs"]["td:noise"]["nominal"]["rms"] <= 0.010


# the belt axis's default design swings back by 0.27 after its 1.14 peak (checked below)
BELT_UNDERSHOOT = {"peak_max": 1.2, "undershoot_max": 0.05}


def test_an_undershoot_bound_binds_and_holds_in_the_loop_built_from_the_export(belt, tmp_path):
    """``undershoot_max``: the swing against the first deviation, imposed as the band
    ``-0.05 <= s y <= 1.2`` sample by sample; met in the loop closed from the exported
    sections, binding, and tightened it changes the design."""
    p, d0, _ = belt
    spec_p = _problem("belt_axis_rd3", step=BELT_UNDERSHOOT)
    before = judge(spec_p, d0)["td:step"]["nominal"]
    assert before["undershoot"] > 0.25 and before["peak"] > 1.1  # the default misses it
    d = qd.design_socp(spec_p, order=SPEC_ORDER)
    assert d.status in qd.result.SOLUTION_PRESENT and d.spec["verdict"] == "met", d.spec
    assert 0.99 <= d.constraints["td:step"] <= 1.0
    y_d, _ = _loop_from_export(spec_p, _exported(d, tmp_path))
    t = np.arange(4000) * 1e-3
    y = ct.forced_response(y_d, T=t, U=np.ones(t.size)).outputs
    s = np.sign(y[np.flatnonzero(np.abs(y) > 1e-9 * np.abs(y).max())[0]])
    assert np.max(s * y) <= BELT_UNDERSHOOT["peak_max"] * (1 + 1e-6)
    assert np.max(-s * y) <= BELT_UNDERSHOOT["undershoot_max"] * (1 + 1e-6)
    assert np.max(-s * y) >= 0.99 * BELT_UNDERSHOOT["undershoot_max"]  # it binds
    assert "undershoot 0.05" in str(d)
    tighter = qd.design_socp(_problem("belt_axis_rd3", step={**BELT_UNDERSHOOT,
                                                              "undershoot_max": 0.02}),
                             order=SPEC_ORDER)
    assert tighter.status in qd.result.SOLUTION_PRESENT
    assert tighter.verified_gamma > d.verified_gamma * (1 + 1e-3)
    assert tighter.info["time_specs"]["td:step"]["nominal"]["undershoot"] <= 0.02 * (1 + 1e-6)


# the belt axis's default design in z: a Laguerre pole at z = 0.568, time constant 1.77 ms
BELT_TAU_S = 1.2e-3


def _section_time_constants(data, dt):
    """``-dt / ln|z|`` of every pole of the exported Q_d sections (numpy's roots, z != 0)."""
    out = []
    for row in np.asarray(data["filters"]["Q"]["sos"], float):
        for z in np.roots(row[3:6]):
            if abs(z) > 0:
                out.append(-dt / np.log(abs(z)))
    return np.array(out)


def test_q_poles_are_imposed_by_the_basis_and_certified_on_the_shipped_sections(belt,
                                                                                 tmp_path):
    """``[specs.q_poles] time_constant_max_s``: the default misses 1.2 ms (its slowest pole,
    one of the discrete optimum's, 13.65 ms; 1.77 ms with 32 Laguerre functions); the spec
    design's Laguerre pole is kept at 1/1.2 ms, certified on its sections in Arb, and the
    exported sections' poles (numpy's roots) agree; tightening it costs eq. (35)."""
    p, d0, _ = belt
    spec_p = _problem("belt_axis_rd3", q_poles={"time_constant_max_s": BELT_TAU_S})
    before = judge(spec_p, d0)["td:q_poles"]
    # qdesign.routes.bound_z.optimum_poles: -dt / ln|z| of its slowest, 0.0136502 s (measured)
    np.testing.assert_allclose(before["nominal"]["time_constant_s"], 1.36502e-2, rtol=1e-3,
                               atol=0)
    assert before["ratio"] > 1.4
    lag = judge(spec_p, qd.design_socp(_problem("belt_axis_rd3"), basis="laguerre"))
    np.testing.assert_allclose(lag["td:q_poles"]["nominal"]["time_constant_s"], 1.7697e-3,
                               rtol=1e-3, atol=0)
    d = qd.design_socp(spec_p)
    # optimal, or optimal_inaccurate where Clarabel ends "almost solved" on another machine
    assert d.status in qd.result.SOLUTION_PRESENT and d.spec["verdict"] == "met", d.spec
    assert 0.99 <= d.constraints["td:q_poles"] <= 1.0
    assert d.info["certificates"]["td:q_poles"]["method"] == "ball_arithmetic"
    # numpy's roots of a section's double pole are good to sqrt(eps) only: 1e-7 here
    tau = _section_time_constants(_exported(d, tmp_path), 1e-3)
    assert tau.size >= 30 and tau.max() <= BELT_TAU_S * (1 + 1e-7)
    np.testing.assert_allclose(tau.max(), d.info["time_specs"]["td:q_poles"]["nominal"][
        "time_constant_s"], rtol=1e-7, atol=0)
    assert "longest time constant 1.2 ms" in str(d)
    faster = qd.design_socp(_problem("belt_axis_rd3", q_poles={"time_constant_max_s": 0.8e-3}))
    assert faster.spec["verdict"] == "met"
    assert faster.verified_gamma > d.verified_gamma * (1 + 1e-4)


def test_the_pole_certificate_bounds_known_sections():
    """Known poles: a pair r e^{+-j theta}, a double real pole, z = 0, and one outside."""
    from qdesign.loop.timespec import q_poles_certificate
    from qdesign.problem.settings import QPolesSpec

    dt, r, th = 1e-3, 0.9, 0.3
    pair = [1.0, 0.0, 0.0, 1.0, -2 * r * np.cos(th), r * r]
    s = complex(np.log(r), th) / dt
    zeta, tau = -s.real / abs(s), -1 / s.real
    rec = q_poles_certificate([pair], dt, QPolesSpec(damping_min=0.1, time_constant_max_s=1))
    assert rec["certified"] and rec["poles"] == 2
    assert rec["damping"] <= zeta and rec["time_constant_s"] >= tau  # bounds, the safe way
    np.testing.assert_allclose([rec["damping"], rec["time_constant_s"]], [zeta, tau],
                               rtol=1e-12, atol=0)
    np.testing.assert_allclose(rec["ratio"], 0.1 / rec["damping"], rtol=1e-15, atol=0)
    a = 0.6  # (1 - a z^-1)^2: a double root, its ball may be complex, its damping ~1
    double = q_poles_certificate([[1.0, 0, 0, 1.0, -2 * a, a * a]], dt,
                                 QPolesSpec(time_constant_max_s=1.0))
    np.testing.assert_allclose(double["time_constant_s"], -dt / np.log(a), rtol=1e-6, atol=0)
    assert double["damping"] > 1 - 1e-6
    delay = q_poles_certificate([[0.0, 1.0, 0.0, 1.0, 0.0, 0.0]], dt, QPolesSpec(0.5))
    assert delay["poles"] == 0 and delay["ratio"] == 0.0
    out = q_poles_certificate([[1.0, 0, 0, 1.0, -1.01, 0.0]], dt, QPolesSpec(0.5))
    assert out["ratio"] == np.inf and "not certified inside the unit circle" in out["reason"]


def test_q_poles_that_a_basis_cannot_have_are_refused():
    with pytest.raises(qd.ProblemError, match="damping_min = 0.8 is above the Kautz basis's "
                                              "damping 0.7"):
        qd.design_socp(_problem("belt_axis_rd3", q_poles={"damping_min": 0.8}), basis="kautz")
    with pytest.raises(qd.ProblemError, match="beyond half the Nyquist frequency"):
        qd.design_socp(_problem("belt_axis_rd3", q_poles={"time_constant_max_s": 0.6e-3}))


def test_another_routes_q_is_judged_on_its_poles():
    h = qd.design_hinf(_problem("belt_axis_rd3", q_poles={"time_constant_max_s": 1e-3}))
    rec = h.info["time_specs"]["td:q_poles"]
    assert rec["method"] == "ball_arithmetic" and rec["nominal"]["poles"] >= 1
    np.testing.assert_allclose(h.constraints["td:q_poles"], rec["ratio"], rtol=0, atol=0)
    assert rec["ratio"] > 1  # its slowest pole (7.1 ms) is not within 1 ms: judged, not met


def test_a_step_spec_no_q_can_meet_is_named_infeasible():
    # before Q_d's delay acts the response is the loop's without the DOB: the first sample
    # after the step is P_nd's response alone (|y| = 7.7e-4 at 1 ms on the belt axis)
    p = _problem("belt_axis_rd3", step={"peak_max": 1e-4})
    d = qd.design_socp(p)
    assert d.status == qd.result.INFEASIBLE and d.Q is None
    assert "infeasible for every admissible Q" in d.info["error"]
    assert "before Q_d's" in d.info["error"]


@pytest.mark.slow  # 20 s (its designs in z certify slowly); the belt axis's spec runs by default
def test_the_double_integrator_meets_a_step_spec():
    p = _problem("double_integrator_1khz",
                 step={"peak_max": 0.06, "recovery_band": 0.01, "recovery_time_s": 0.15})
    d0 = qd.design_socp(_problem("double_integrator_1khz"))
    r0 = judge(p, d0)["td:step"]
    assert r0["ratio"] > 2.0  # the default: back within 0.01 only after 252 ms
    d = qd.design_socp(p)
    assert d.status in qd.result.SOLUTION_PRESENT
    rec = d.info["time_specs"]["td:step"]
    assert rec["certified"] and rec["ratio"] <= 1.0
    assert rec["nominal"]["peak"] <= 0.06 and rec["nominal"]["recovery_time_s"] <= 0.15


def test_the_paper_with_its_delay_modelled_meets_a_recovery_spec():
    data = embedded_data("paper")
    data["loop"]["dob_delay_samples"] = 4
    data["specs"] = {"step": {"peak_max": 0.3, "recovery_band": 0.05, "recovery_time_s": 0.015}}
    p = problem_from_dict(data, name="paper")
    d = qd.design_socp(p)
    assert d.status == qd.result.OPTIMAL
    rec = d.info["time_specs"]["td:step"]["nominal"]
    assert rec["recovery_time_s"] <= 0.015 and rec["ratio"] <= 1.0
    assert any("the loop that runs, exactly" in n for n in d.info["notes"])


def test_a_loop_the_dob_does_not_model_is_judged_not_imposed():
    # the paper as given: the DOB models one of the loop's four samples of delay; the spec is
    # imposed on that model, and the loop that runs misses it: the status says so
    data = embedded_data("paper")
    data["specs"] = {"step": {"peak_max": 0.3, "recovery_band": 0.05, "recovery_time_s": 0.015}}
    d = qd.design_socp(problem_from_dict(data, name="paper"))
    assert any("dob_delay_samples = 4 makes them exact" in n for n in d.info["notes"])
    if d.status == qd.result.VIOLATED:
        assert "td:step" in d.info["status_reason"]
        assert d.spec["verdict"] == "not_met"
    else:  # or its DOB destabilises that loop outright
        assert d.status == qd.result.LOOP_UNSTABLE


def test_every_plant_is_judged_and_the_worst_counts(belt):
    p, _, d = belt
    data = _data("belt_axis_rd3")
    data["specs"] = {"step": BELT_STEP, "noise": BELT_NOISE}
    # the belt 30% stiffer: its load pole at 2600 rad/s instead of 2000
    data["plants"] = [{"name": "stiff", "num": [8.0e7 * 1.3],
                       "den": list(np.poly([-20.0, -200.0, -2600.0]))}]
    pp = problem_from_dict(data, name="belt_axis_rd3")
    r = judge(pp, d)
    assert set(r["td:step"]["plants"]) == {"stiff"}
    worst = max(r["td:step"]["nominal"]["ratio"], r["td:step"]["plants"]["stiff"]["ratio"])
    assert r["td:step"]["ratio"] == worst


def test_a_continuous_design_is_judged_on_the_specs(belt):
    # the double integrator's continuous Q has a pole at 5e-6 / sample from z = 1 that its
    # output barely sees: the tail's Gramian bound certifies it within 200 samples
    p = _problem("double_integrator_1khz", step={"peak_max": 0.1})
    d = qd.design_socp(p, continuous=True)
    rec = d.info["time_specs"]["td:step"]
    assert rec["certified"] and rec["nominal"]["horizon_samples"] <= 400
    assert 0.5 < d.constraints["td:step"] < 1.0  # peak 0.065 at 69 ms, and the tail's bound
    assert any("imposed only on a design in z" in n for n in d.info["notes"])
    # the belt axis's continuous Q destabilises its sampled loop: no value, the reason
    p, _, _ = belt
    d = qd.design_socp(p, continuous=True)
    assert d.status == qd.result.LOOP_UNSTABLE and "td:step" not in d.constraints
    assert "unstable" in d.info["time_specs"]["td:step"]["nominal"]["reason"]


def test_specs_travel_in_the_json_and_the_text(belt, tmp_path):
    _, _, d = belt
    path = tmp_path / "d.json"
    path.write_text(d.to_json())
    back = qd.Design.from_json(path)
    assert back.constraints["td:step"] == d.constraints["td:step"]
    assert back.spec["verdict"] == "met"
    text = str(d)
    assert "td:step: a step of 1 at the plant input" in text
    assert "on P_n: peak |y|" in text and "rms 0.012" in text


@pytest.mark.parametrize("specs, message", [
    ({"step": {"peak_max": 1.0, "at": "base"}}, "specs.step.at must be 'input' or 'output'"),
    ({"step": {"amplitude": 2.0}}, r"\[specs.step\] needs peak_max or recovery_band"),
    ({"step": {"recovery_band": 0.1}}, "recovery_band and recovery_time_s go together"),
    ({"step": {"peak_max": 0.1, "recovery_band": 0.2, "recovery_time_s": 0.1}},
     "recovery_band = 0.2 is above peak_max = 0.1"),
    ({"step": {"peak_max": 0.1, "recovery_band": 0.05, "recovery_time_s": 0.1,
               "horizon_s": 0.05}}, "horizon_s must be beyond recovery_time_s"),
    ({"step": {"peak_max": -1.0}}, "specs.step.peak_max"),
    ({"step": {"peak": 1.0}}, r"\[specs.step\] has unknown keys: peak"),
    ({"noise": {"noise_rms": 1e-3}}, r"\[specs.noise\] needs rms_max"),
    ({"noise": {"rms_max": 1.0}}, r"\[specs.noise\] needs noise_rms"),
    ({"noise": {"rms_max": 1.0, "signal": "torque"}}, "specs.noise.signal must be"),
    ({"overshoot": {}}, r"\[specs\] has unknown keys: overshoot"),
    ({"step": {"recovery_band": 0.1, "recovery_time_s": 0.05, "undershoot_max": 0.1}},
     "undershoot_max needs peak_max"),
    ({"step": {"peak_max": 1.0, "undershoot_max": -0.1}}, "specs.step.undershoot_max"),
    ({"step": {"peak_max": 1.0, "undershoot_max": True}}, "specs.step.undershoot_max"),
    ({"q_poles": {}}, r"\[specs.q_poles\] needs damping_min or time_constant_max_s"),
    ({"q_poles": {"damping_min": 1.5}}, "damping_min = 1.5 is above 1"),
    ({"q_poles": {"damping_min": 0.0}}, "specs.q_poles.damping_min must be positive"),
    ({"q_poles": {"time_constant_max_s": "1 ms"}}, "specs.q_poles.time_constant_max_s must be"),
    ({"q_poles": {"zeta": 0.5}}, r"\[specs.q_poles\] has unknown keys: zeta"),
    ({"objective": "overshoot", "step": {"peak_max": 1.0}},
     r"\[specs\] objective must be one of step, noise, q_poles \(the spec the design minimises\), "
     "got 'overshoot'"),
    ({"objective": 1, "step": {"peak_max": 1.0}}, r"\[specs\] objective must be one of"),
    ({"objective": "noise", "step": {"peak_max": 1.0}},
     r"\[specs\] objective = 'noise' needs a \[specs.noise\] table"),
    ({"objective": "step", "step": {"peak_max": 1.2, "undershoot_max": 0.05}},
     "objective = 'step' scales the step's envelope; it does not take "
     "specs.step.undershoot_max"),
])
def test_bad_specs_are_refused_with_their_reason(specs, message):
    with pytest.raises(qd.ProblemError, match=message):
        _problem("belt_axis_rd3", **specs)


def test_specs_need_a_controller():
    data = _data("rd1_lag")
    data["specs"] = {"step": {"peak_max": 1.0}}
    with pytest.raises(qd.ProblemError, match=r"\[specs\] are judged in the sampled loop"):
        problem_from_dict(data)


def test_the_cli_refuses_a_bad_spec_in_one_line(refused_design):
    refused_design((PROBLEMS / "belt_axis_rd3.toml").read_text()
                   + "\n[specs.step]\npeak_max = 0\n", "specs.step.peak_max")
    refused_design((PROBLEMS / "belt_axis_rd3.toml").read_text()
                   + "\n[specs]\nobjective = 'noise'\n[specs.step]\npeak_max = 1.0\n",
                   "[specs] objective = 'noise' needs a [specs.noise] table")


def test_qdesign_bound_names_an_infeasible_step_spec(tmp_path, capsys):
    text = (PROBLEMS / "belt_axis_rd3.toml").read_text() + "\n[specs.step]\npeak_max = 1e-4\n"
    f = tmp_path / "p.toml"
    f.write_text(text)
    out = tmp_path / "b.json"
    main(["bound", str(f), "--json", str(out)])
    said = capsys.readouterr().out
    assert "[specs.step] is infeasible for every admissible Q" in said
    assert "infeasible for every admissible Q" in json.loads(out.read_text())["specs_infeasible"]
    f.write_text((PROBLEMS / "belt_axis_specs.toml").read_text())
    main(["bound", str(f), "--json", str(out)])
    assert "no sample before Q_d acts breaks it" in capsys.readouterr().out
    assert json.loads(out.read_text())["specs_infeasible"] is None


def test_compare_sets_the_design_without_specs_beside_it(belt):
    from qdesign import comparison

    p, _, d = belt
    labels = [v[0] for v in comparison.variants(p)]
    assert labels.index("socp-no-specs") == labels.index("socp") + 1
    plain = comparison._design_one(p, "socp", {"_without_specs": True})
    assert plain.status == qd.result.VIOLATED  # judged on the specs it was not asked to meet
    assert plain.constraints["td:step"] > 3.0 and plain.constraints["td:noise"] > 1.2
    rows = [comparison._row(p, "socp", d, None), comparison._row(p, "socp-no-specs", plain,
                                                                  None)]
    assert all("td:step" in r["constraints"] for r in rows)
    assert rows[0]["constraint_methods"]["td:step"] == "time_domain"


def test_a_tail_bound_too_loose_for_the_band_is_not_a_violation():
    """A slow mode the output barely sees (radius 0.99999, gain 1e-7) keeps the tail's l2
    bound above the band for 20 000 samples while every sample is inside it: the value is
    the samples' largest ratio, labelled not certified, never a violation."""
    from types import SimpleNamespace

    from qdesign.loop.timespec import step_certificate
    from qdesign.problem.settings import StepSpec

    A = np.array([[0.5, 0.0, 0.5], [0.0, 0.99999, 1e-7], [0.0, 0.0, 1.0]])
    c = np.array([[1.0, 1.0, -1.0]])  # y -> 1 + 0.01 - 1 = 0.01
    loop = SimpleNamespace(plant=SimpleNamespace(nstates=2), sensor=None, dt=1e-3,
                           closed_loop=lambda dist: (A, None, c, 0.0, None, 0.0,
                                                     np.array([0.0, 0.0, 1.0]), 1))
    spec = StepSpec(peak_max=2.0, recovery_band=0.1, recovery_time_s=0.02)
    rec = step_certificate(loop, spec, 200)
    assert not rec["certified"] and "not within the band" in rec["reason"]
    assert rec["ratio"] == rec["samples_ratio"] <= 1.0
    np.testing.assert_allclose(rec["y_inf"], 0.01, rtol=1e-9, atol=0)


def test_the_step_envelope_drawn_is_the_spec_along_the_first_deviation():
    """Figure data (issue #32): the band of step_specs.png and time_responses.png's step panel
    is the spec's, mirrored when the response first deviates downwards."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from qdesign.harness.plots import draw_step_envelope
    from qdesign.problem.settings import StepSpec

    spec = StepSpec(peak_max=1.2, undershoot_max=0.05, recovery_band=0.1, recovery_time_s=0.05)
    for s in (1.0, -1.0):
        fig, ax = plt.subplots()
        draw_step_envelope(ax, spec, 0.2, s)
        segs = [seg for c in ax.collections for seg in c.get_segments()]
        got = sorted((float(a[0]), float(b[0]), float(a[1])) for a, b in segs)
        plt.close(fig)
        want = sorted([(0.0, 0.05, s * 1.2), (0.0, 0.05, -s * 0.05),
                       (0.05, 0.2, s * 0.1), (0.05, 0.2, -s * 0.05)])
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)


# --- a spec as the objective: minimised, eq. (35) held at most 1 ----------------------------------

@pytest.fixture(scope="module")
def belt_objectives():
    """The belt axis with both specs, the noise minimised, then the step's envelope."""
    return {obj: qd.design_socp(_problem("belt_axis_rd3", step=BELT_STEP, noise=BELT_NOISE,
                                         objective=obj)) for obj in ("noise", "step")}


def test_a_spec_as_the_objective_is_minimised_with_eq35_held(belt, belt_objectives,
                                                              tmp_path):
    p, _, held = belt
    d = belt_objectives["noise"]
    # (optimal_inaccurate where Clarabel ends almost solved: certified all the same)
    assert d.status in qd.result.SOLUTION_PRESENT and d.certified, d.info.get("status_reason")
    assert d.info["objective"] == ["td:noise"] and d.gamma_lower_bound is None
    # gamma is the objective's ratio, certified on the shipped filters (the Gramian of the
    # loop that runs), and it equals the design's own value on the DOB's model (the loop
    # that runs is that model here: one sample of delay, no sensor) to the solver's digits
    # (1e-11 here; 1e-4 allows another machine's solver tolerance)
    assert d.verified_gamma == d.constraints["td:noise"]
    np.testing.assert_allclose(d.verified_gamma, d.gamma, rtol=1e-4, atol=0)
    # eq. (35) is the constraint now: held at most 1, and binding (the noise gives way to it)
    assert 0.99 <= d.constraints["eq35"] <= 1.0 and d.spec["verdict"] == "met"
    # minimised: well below the design that only holds rms <= 0.012 (ratio 1 there)
    assert d.verified_gamma < 0.5 * held.constraints["td:noise"]
    # the independent check: the loop built from the exported sections with python-control
    y_d, u_n = _loop_from_export(p, _exported(d, tmp_path))
    assert np.max(np.abs(ct.poles(y_d))) < 1.0  # the loop that runs is stable
    rms = BELT_NOISE["noise_rms"] * float(ct.norm(u_n, 2))
    np.testing.assert_allclose(rms / BELT_NOISE["rms_max"], d.verified_gamma, rtol=1e-6, atol=0)


def test_the_objectives_optimum_is_the_constraint_its_bound_can_be(belt_objectives):
    # the smallest rms with eq. (35) <= 1, asked as a constraint 2% above it: eq. (35) can
    # then be met (at most 1, certified); 2% below it, eq. (35) must exceed 1
    r = belt_objectives["noise"].verified_gamma * BELT_NOISE["rms_max"]
    above = qd.design_socp(_problem("belt_axis_rd3", step=BELT_STEP,
                                    noise={**BELT_NOISE, "rms_max": 1.02 * r}))
    below = qd.design_socp(_problem("belt_axis_rd3", step=BELT_STEP,
                                    noise={**BELT_NOISE, "rms_max": 0.98 * r}))
    # (optimal_inaccurate where Clarabel ends almost solved: certified all the same)
    assert above.status in qd.result.SOLUTION_PRESENT and above.certified
    assert above.verified_gamma <= 1.0
    assert below.status not in qd.result.SOLUTION_PRESENT or below.verified_gamma > 1.0


def test_the_step_envelope_as_the_objective_is_its_simulated_ratio(belt_objectives, tmp_path):
    d = belt_objectives["step"]
    p = _problem("belt_axis_rd3", step=BELT_STEP, noise=BELT_NOISE, objective="step")
    assert d.status in qd.result.SOLUTION_PRESENT and d.info["objective"] == ["td:step"]
    assert d.constraints["eq35"] <= 1.0 and d.constraints["td:noise"] <= 1.0
    # the smallest multiple of the envelope (|y| <= 1, then <= 0.1 from 50 ms) the response
    # fits in: 0.65 of it here (the design that holds the envelope: 1.0)
    assert d.verified_gamma < 0.8
    y_d, _ = _loop_from_export(p, _exported(d, tmp_path))
    assert np.max(np.abs(ct.poles(y_d))) < 1.0
    t = np.arange(4000) * 1e-3
    y = ct.forced_response(y_d, T=t, U=np.ones(t.size)).outputs
    bound = np.where(t >= BELT_STEP["recovery_time_s"], BELT_STEP["recovery_band"],
                     BELT_STEP["peak_max"])
    np.testing.assert_allclose(np.max(np.abs(y) / bound), d.verified_gamma, rtol=1e-6, atol=0)
    text = str(d)
    assert "verified gamma of the objective td:step (certified) = " in text


def test_an_objective_the_weights_leave_no_room_for_is_no_q():
    # eq. (35) held at most 1 with weights no Q meets (W_PD 4x): its certified infimum in z
    # (2.28 here) is above 1, so no Q of any basis meets them: infeasible before any solve
    from qdesign.routes.bound_z import discrete_lower_bound

    data = _data("belt_axis_rd3")
    data["weights"]["W_PD"]["num"] = [4 * c for c in data["weights"]["W_PD"]["num"]]
    data["specs"] = {"step": BELT_STEP, "objective": "step"}
    p = problem_from_dict(data, name="too_tight")
    d = qd.design_socp(p)
    assert d.Q is None and d.status == qd.result.INFEASIBLE
    assert d.spec["verdict"] == "no_q"
    lb = discrete_lower_bound(p, 1e-3).lo
    assert lb > 2.0
    assert f"certified infimum over every Q_d at dt = 0.001 s is {lb:.6g} > 1" in d.info["error"]
    # the same weights at their own scale leave room: no such refusal
    ok = _problem("belt_axis_rd3", step=BELT_STEP, objective="step")
    assert discrete_lower_bound(ok, 1e-3).lo < 1.0


@pytest.mark.slow  # the low-order search with [specs] (30 s); the route's rules run by default
def test_the_low_order_route_minimises_a_spec_and_certifies_it():
    p = _problem("belt_axis_rd3", step=BELT_STEP, noise=BELT_NOISE, objective="step")
    d = qd.design_low_order(p, 6, search="quick")
    assert d.status in qd.result.SOLUTION_PRESENT and d.order <= 7 and d.certified
    assert d.constraints["eq35"] <= 1.0 and d.verified_gamma == d.constraints["td:step"]
    assert d.verified_gamma < 1.0  # the envelope is met with room at six states


def test_the_low_order_search_keeps_q_poles_the_step_certificate_can_see(monkeypatch):
    # the search in z relocates poles within its band: with a step spec the band's slow end
    # is 8 time constants over the certificate's longest horizon (a slower pole leaves a tail
    # no bound fits in the band: the search ended uncertified on a mode at radius 0.99999)
    from qdesign import loworder
    from qdesign.loop.timespec import MAX_HORIZON_SAMPLES

    bands = []

    def caught(problem, seeds, make, score_of, band, *args, **kwargs):
        bands.append(band)
        raise RuntimeError("band caught")

    monkeypatch.setattr(loworder, "_search", caught)
    for p in (_problem("belt_axis_rd3", step=BELT_STEP), _problem("belt_axis_rd3",
                                                                   noise=BELT_NOISE)):
        with pytest.raises(RuntimeError, match="band caught"):  # (the seed on 16 functions)
            qd.design_low_order(p, 4, order=16)
    with_step, without = (float(np.exp(b[0])) for b in bands)
    np.testing.assert_allclose(with_step, loworder.TAIL_TIME_CONSTANTS
                               / (MAX_HORIZON_SAMPLES * 1e-3), rtol=1e-9, atol=0)
    np.testing.assert_allclose(without, 1e-6 * np.pi / 1e-3, rtol=1e-9, atol=0)


def test_a_spec_objective_runs_the_disk_margins_rounds_on_its_plants():
    # [specs.margin] with a [[plants]] entry: half planes round by round, each round judged by
    # the objective's grid value until the judge certifies the last (was None: a TypeError)
    data = _data("belt_axis_rd3")
    data["plants"] = [{"name": "hot", "num": [1.1 * c for c in data["plant"]["num"]],
                       "den": data["plant"]["den"]}]
    data["specs"] = {"noise": BELT_NOISE, "margin": {"disk_min": 0.8}, "objective": "noise"}
    d = qd.design_socp(problem_from_dict(data, name="belt_hot"), order=SPEC_ORDER)
    assert d.status in qd.result.SOLUTION_PRESENT and d.certified, d.info.get("status_reason")
    assert d.info["objective"] == ["td:noise"] and d.verified_gamma is not None
    assert d.constraints["dm:disk"] <= 1.0 and d.constraints["eq35"] <= 1.0
    assert len(d.info["nyquist_rounds"]) >= 2  # the half planes moved at least once
    assert "round(s) of half planes" in " ".join(d.info["notes"])


def test_a_low_order_search_without_a_feasible_seed_says_so():
    # the command noise minimised with the step's envelope and eq. (35) both held: no
    # balanced truncation's poles to six states hold them all (each seed's SOCP infeasible);
    # said so, not passed off as "no stable seed"
    d = qd.design_low_order(qd.load_problem(PROBLEMS / "belt_axis_min_noise.toml"), 6,
                            search="quick")
    assert d.Q is None and d.spec["verdict"] == "no_q"
    assert "balanced truncations' pole sets admits the problem's constraints" in \
        d.info["error"]


# the belt 20% softer ([[plants]] "soft"): the default design's step leaves the recovery band
# late on it (its band ratio 1.37), the nominal's is met
SOFT = {"name": "soft", "num": [8.0e7 * 0.8], "den": list(np.poly([-20.0, -200.0, -2000.0]))}


@pytest.fixture(scope="module")
def belt_soft():
    """The belt axis with [specs.step] and the soft plant: the problem and its design."""
    data = _data("belt_axis_rd3")
    data["specs"] = {"step": BELT_STEP}
    data["plants"] = [SOFT]
    p = problem_from_dict(data, name="belt_axis_rd3")
    return p, qd.design_socp(p, order=SPEC_ORDER)


def test_the_plants_linearised_step_is_exact_at_its_reference_and_its_slope(belt, belt_soft):
    """plant_step_rows at a design's Q gives the response of the loop built from the
    shipped filters (to 1e-9 of its peak), and its slope along Q itself the difference
    quotient of two responses (to second order)."""
    from qdesign.loop.timespec import plant_step_rows, step_certificate
    from qdesign.sim.controllers import make_controller
    from qdesign.sim.sampled import build_loop

    p, _ = belt_soft
    _, d0, _ = belt
    n = 400

    class Zero:
        dt = d0.dt

        @staticmethod
        def evaluate(w):
            return np.zeros((len(w), 0), complex)

    (name, y0, y_off, _), = plant_step_rows(p, Zero, n, d0.Q)
    dob = d0.discretize(d0.dt, problem=p)
    loop = build_loop(p, make_controller("C+dobc", p, d0.dt, Q=dob), plant=p.plants[0][1],
                      plant_name=name, dt=d0.dt)
    y = step_certificate(loop, p.specs.step, n)["y"][:n]
    np.testing.assert_allclose(y0, y, rtol=0, atol=1e-9 * np.max(np.abs(y)))
    eps = 1e-4
    (_, y1, _, _), = plant_step_rows(p, Zero, n, (1 + eps) * d0.Q)
    slope = y0 - y_off  # J theta_0: the derivative along Q_0
    np.testing.assert_allclose((y1 - y0) / eps, slope, rtol=0,
                               atol=1e-3 * np.max(np.abs(slope)))


def test_a_step_spec_is_imposed_on_every_plant(belt, belt_soft, tmp_path):
    """The design with [specs.step] and a [[plants]] entry meets the band on that plant too:
    1.37 for a design that imposes the nominal's rows only, at most 1 (to the solver's
    1e-4) in the loop built from the exported sections around the plant."""
    import types

    p, d = belt_soft
    _, d0, _ = belt
    r0 = judge(p, d0)["td:step"]["plants"]["soft"]["ratio"]
    assert r0 > 1.3
    assert d.status in qd.result.SOLUTION_PRESENT, d.info.get("status_reason")
    rounds = d.info["plant_step_rounds"]
    # the first round imposes the nominal's rows only: the plant out of its band (1.23 on
    # SPEC_ORDER functions, measured)
    assert len(rounds) >= 2 and rounds[0] > 1.1 and rounds[-1] <= 1.0 + 1e-4
    rec = d.info["time_specs"]["td:step"]
    assert rec["plants"]["soft"]["ratio"] <= 1.0 + 1e-4 and rec["certified"]
    assert d.spec["verdict"] in ("met", "no_margin"), d.spec["reason"]
    assert any("imposed on each [[plants]] entry" in n for n in d.info["notes"])
    soft = types.SimpleNamespace(plant=p.plants[0][1], controller=p.controller, loop=p.loop)
    exported = _exported(d, tmp_path)
    # the loop around the soft plant, every state of every exported section kept: stable
    Pd, K, delay = exported_loop_parts(soft, exported)
    closed = ct.feedback(ct.series(delay, Pd), K)
    assert float(np.max(np.abs(np.linalg.eigvals(closed.A)))) < 1.0 - 1e-3
    y_d, _ = _loop_from_export(soft, exported)
    t = np.arange(4000) * 1e-3
    y = ct.forced_response(y_d, T=t, U=np.ones(t.size)).outputs
    late = t >= BELT_STEP["recovery_time_s"]
    assert np.max(np.abs(y)) <= BELT_STEP["peak_max"] * (1 + 1e-4)
    assert np.max(np.abs(y[late])) <= BELT_STEP["recovery_band"] * (1 + 1e-4)
    assert np.max(np.abs(y[late])) >= 0.99 * BELT_STEP["recovery_band"]  # it binds there


def test_a_step_no_q_meets_on_a_plant_is_named_infeasible_before_any_solve():
    # the belt 3x stiffer in gain: 2 ms after the step, before Q_d acts, it is at 0.132
    # whatever Q is (the nominal at 0.044), so peak_max = 0.08 is infeasible on it alone
    data = _data("belt_axis_rd3")
    data["specs"] = {"step": {"peak_max": 0.08}}
    data["plants"] = [{"name": "hard", "num": [8.0e7 * 3.0],
                       "den": list(np.poly([-20.0, -200.0, -2000.0]))}]
    d = qd.design_socp(problem_from_dict(data, name="belt_axis_rd3"))
    assert d.status == qd.result.INFEASIBLE and d.Q is None
    assert "on [[plants]] 'hard'" in d.info["error"] and "|y| = 0.1322 > 0.08" in \
        d.info["error"], d.info["error"]


def _belt_q_poles_objective(**q_poles):
    # W_PD 1.2x the belt's: eq. (35) <= 1 is then reachable at order 4 only with Q's slowest
    # pole slow enough (10 ms: 0.83; 1 ms: 1.04), so the search's answer lies in between
    data = _data("belt_axis_rd3")
    data["weights"]["W_PD"]["num"] = [1.2 * c for c in data["weights"]["W_PD"]["num"]]
    data["specs"] = {"q_poles": q_poles or {"time_constant_max_s": 0.01},
                     "objective": "q_poles"}
    return problem_from_dict(data, name="belt_axis_rd3")


def test_q_poles_as_the_objective_finds_the_fastest_q_eq35_admits():
    """[specs] objective = "q_poles": the slowest time constant of Q's shipped poles over
    time_constant_max_s, certified in ball arithmetic; eq. (35) held at most 1 there, and a
    time constant 2% shorter admits no Q (the search's tolerance is 1%)."""
    from qdesign.loop.timespec import q_poles_certificate
    from qdesign.problem.settings import QPolesSpec

    p = _belt_q_poles_objective()
    d = qd.design_socp(p, order=4, basis="laguerre")
    assert d.status == qd.result.OPTIMAL and d.certified, d.info.get("status_reason")
    assert d.info["objective"] == ["td:q_poles"] and d.gamma_lower_bound is None
    assert 0.1 < d.verified_gamma < 1.0 and d.constraints["eq35"] <= 1.0
    dob = d.discretize(d.dt, problem=p)
    rec = q_poles_certificate(dob.sos()["Q"], d.dt, QPolesSpec(time_constant_max_s=0.01))
    assert rec["certified"]
    np.testing.assert_allclose(rec["time_constant_s"] / 0.01, d.verified_gamma, rtol=1e-9,
                               atol=0)
    assert "verified gamma of the objective td:q_poles (certified)" in str(d)
    # Q's slowest pole is the basis pole: its time constant is the design side's value
    pole = max(r["pole_rad_s"] for r in d.info["q_poles_search"]
               if r["verified_gamma"] is not None and r["verified_gamma"] <= 1.0)
    np.testing.assert_allclose(d.gamma, 1.0 / pole / 0.01, rtol=1e-6, atol=0)
    # binding: the basis pole 2% faster admits no Q (eq. (35) above 1)
    data = dict(p.data)
    data["specs"] = {"q_poles": {"time_constant_max_s": 0.01}}
    faster = qd.design_socp(problem_from_dict(data, name="belt_axis_rd3"), order=4,
                            basis="laguerre", pole=1.02 * pole)
    assert faster.Q is None or faster.constraints["eq35"] > 1.0


def test_q_poles_as_the_objective_needs_a_time_constant_and_the_full_order_route():
    with pytest.raises(qd.ProblemError, match="needs time_constant_max_s"):
        _belt_q_poles_objective(damping_min=0.7)
    p = _belt_q_poles_objective()
    with pytest.raises(qd.ProblemError, match="max_order does not take it"):
        qd.design_low_order(p, 4)
    with pytest.raises(qd.ProblemError, match="--gap does not apply"):
        qd.design_socp(p, gap=1e-3)
    from qdesign.harness.comparison import variants

    assert not [v for v in variants(p) if "max_order" in v[2]]  # compare leaves that row out
