"""The loop simulated beyond P_n: the [[plants]] and a model of each measured sweep (issue #29).

The sweeps are made here from a known truth (the DC motor of reference_cases with a 1500 rad/s
resonance it lacks, a 0.2 ms delay, 0.5% complex noise), so each test knows what the model
of a sweep should be and how the loop on the true plant responds.
"""

import json

import control as ct
import numpy as np
import pytest
from reference_cases import DC_MOTOR
from test_compare import png_width

import qdesign as qd
from qdesign.cli import main
from qdesign.harness.loopplants import MEASURED_FIT_TOLERANCE, loop_plants, measured_model
from qdesign.harness.plots import MAX_FIGURE_WIDTH_PX, labelled_runs, plants_runs, plot_runs
from qdesign.harness.report import compare_report, plant_rows
from qdesign.harness.simulation import generic_runs
from qdesign.sim.controllers import make_controller

# its module fixtures are made once: one worker runs the module (--dist loadgroup)
pytestmark = pytest.mark.xdist_group("loopplants")

F_HZ = np.logspace(np.log10(0.5), np.log10(800.0), 60)
WR, ZETA, TAU_S = 1500.0, 0.05, 2e-4
HOT = "[[plants]]\nname = 'hot'\nnum = [40.0]\nden = [4.4e-5, 0.023, 1.0]\n"


def truth(s, k=1.1, tau=TAU_S):
    """The measured axis: the motor, its resonance and a delay (what the sweep came from)."""
    return (k * 50.0 / ((0.02 * s + 1) * (0.002 * s + 1)) * WR**2 / (s**2 + 2 * ZETA * WR * s
                                                                   + WR**2) * np.exp(-s * tau))


def true_plant(k=1.1):
    """The truth as an LTI system: the delay as a Pade approximation of order 12."""
    rational = ct.tf([k * 50.0 * WR**2], np.polymul(np.polymul([0.02, 1.0], [0.002, 1.0]),
                                                     [1.0, 2 * ZETA * WR, WR**2]))
    return ct.series(ct.tf(*ct.pade(TAU_S, 12)), rational)


def sweep_toml(resp, name="sweep", through_loop=False) -> str:
    """A [[measurements]] table of ``resp`` at F_HZ (0.5% complex noise, seeded)."""
    rng = np.random.default_rng(7)
    noisy = resp * (1 + 0.005 * (rng.standard_normal(resp.size)
                                 + 1j * rng.standard_normal(resp.size)) / np.sqrt(2))
    return (f"[[measurements]]\nname = '{name}'\nfreq_hz = {F_HZ.tolist()}\n"
            f"re = {noisy.real.tolist()}\nim = {noisy.imag.tolist()}\n"
            + ("through_loop = true\n" if through_loop else ""))


def _close_to_truth(lp, rtol):
    w = 2 * np.pi * F_HZ
    got = np.asarray(lp.plant(1j * w)).ravel()
    err = np.abs(got / truth(1j * w) - 1)
    assert err.max() < rtol, err.max()


def test_a_sweeps_model_is_the_plant_it_was_measured_from(write_problem):
    p = qd.load_problem(write_problem(DC_MOTOR + sweep_toml(truth(2j * np.pi * F_HZ))))
    plants, notes = loop_plants(p)
    assert [lp.name for lp in plants] == ["nominal", "sweep (fit)"] and notes == []
    lp = plants[1]
    # the model against the truth at every measured frequency: within the noise's few %
    _close_to_truth(lp, rtol=0.03)
    # the error it reports is that of the model simulated, at the measured points
    m = p.measurements[0]
    err = np.abs(np.asarray(lp.plant(1j * m.omega_rad_s)).ravel() / m.response - 1)
    np.testing.assert_allclose(lp.fit_rms, np.sqrt(np.mean(err**2)), rtol=1e-9, atol=0)
    np.testing.assert_allclose(lp.fit_max, err.max(), rtol=1e-9, atol=0)
    assert lp.fit_rms < MEASURED_FIT_TOLERANCE


def test_data_measured_through_the_loop_get_the_hold_and_delays_divided_out(write_problem):
    """``through_loop = true``: the data hold the ZOH and the loop's delay (1 sample here);
    the model simulated is the continuous plant, which the loop samples and delays again."""
    dt, w = 5e-4, 2 * np.pi * F_HZ
    x = w * dt
    held = truth(1j * w) * (1 - np.exp(-1j * x)) / (1j * x) * np.exp(-1j * x)
    p = qd.load_problem(write_problem(DC_MOTOR + sweep_toml(held, through_loop=True)))
    lp = loop_plants(p)[0][1]
    _close_to_truth(lp, rtol=0.03)
    # taken as it is (the hold and delay in the model), it would be far from the truth
    raw = qd.load_problem(write_problem(DC_MOTOR + sweep_toml(held), name="raw.toml"))
    with pytest.raises(AssertionError):
        _close_to_truth(measured_model(raw, raw.measurements[0]), rtol=0.03)


def test_the_loop_on_a_sweeps_model_responds_as_on_the_true_plant(write_problem):
    """The step load and the sinusoids on the model of the sweep against the true plant
    (its delay a Pade of order 12), the DOB of the default design in both: peak within 2%,
    sinusoid gains within 0.3 dB."""
    p = qd.load_problem(write_problem(DC_MOTOR + sweep_toml(truth(2j * np.pi * F_HZ))))
    lp = loop_plants(p)[0][1]
    d = qd.design_socp(p)
    c = make_controller("C+dobc", p, p.dt_s, Q=d)
    on_model = generic_runs(p, c, p.disturbance_freqs_hz, plant=lp.plant, plant_name=lp.name)
    on_truth = generic_runs(p, c, p.disturbance_freqs_hz, plant=true_plant())
    for a, b in zip(on_model, on_truth):
        if a.disturbance.kind == "step":
            np.testing.assert_allclose(a.info["step_peak"], b.info["step_peak"], rtol=0.02,
                                       atol=0)
        else:
            np.testing.assert_allclose(a.value, b.value, rtol=0, atol=0.3)


def test_a_sweep_no_model_explains_is_named_and_left_out(write_problem, tmp_path, capsys):
    rng = np.random.default_rng(3)
    resp = truth(2j * np.pi * F_HZ) * np.exp(1j * rng.uniform(-1.0, 1.0, F_HZ.size))
    path = write_problem(DC_MOTOR + sweep_toml(resp, name="scatter"))
    plants, notes = loop_plants(qd.load_problem(path))
    assert [lp.name for lp in plants] == ["nominal"]
    assert len(notes) == 1 and notes[0].startswith("scatter: not simulated: no model of up "
                                                   "to 12 poles explains the data")
    rc = main(["simulate", str(path), "--json", str(tmp_path / "s.json")])
    out = capsys.readouterr().out
    assert rc == 0 and notes[0] in out
    assert json.loads((tmp_path / "s.json").read_text())["plants_left_out"] == notes


# --- compare on every plant -------------------------------------------------------------------

@pytest.fixture(scope="module")
def motor(tmp_path_factory):
    """The DC motor with a [[plants]] entry and a measured sweep: compare, simulated (three
    routes, each with an admissible Q: every row is simulated on every plant by the same code)."""
    path = tmp_path_factory.mktemp("motor") / "motor.toml"
    path.write_text(DC_MOTOR + HOT + sweep_toml(truth(2j * np.pi * F_HZ)))
    p = qd.load_problem(path)
    return p, qd.compare(p, mc_samples=2, jobs=1, routes=["socp", "socp-continuous", "socp-q0"])


def test_compare_simulates_every_design_on_every_plant(motor):
    p, res = motor
    beyond = {"hot", "sweep (fit)"}
    assert set(res.baseline["on_plants"]) == beyond
    simulated = [r for r in res.rows if r.get("suppression_db")]
    assert len(simulated) >= 3
    for r in simulated:
        assert set(r["on_plants"]) == beyond
        for rec in r["on_plants"].values():
            assert rec["diverged"] is False and rec["step"]["step_peak"] > 0
    # the rejection column: the row's simulated |y/d| over the baseline's on the same plant
    pr = plant_rows(res.rows, res.baseline, res.freqs_hz)
    assert len(pr) == 2 * (1 + len(simulated))
    for e in pr:
        if e["reference"]:
            continue
        row = next(r for r in res.rows if r["method"] == e["design"])
        for f, v in e["rejection_db"].items():
            np.testing.assert_allclose(
                v, row["on_plants"][e["plant"]]["suppression_db"][f]
                - res.baseline["on_plants"][e["plant"]]["suppression_db"][f],
                rtol=0, atol=1e-12)
    # the socp row's step on 'hot' is that of its DOB closed with P_hot, simulated apart
    c = make_controller("C+dobc", p, p.dt_s, Q=res.designs["socp"])
    step = [r for r in generic_runs(p, c, p.disturbance_freqs_hz, plant=p.plants[0][1])
            if r.disturbance.kind == "step"][0]
    socp = next(r for r in res.rows if r["method"] == "socp")
    np.testing.assert_allclose(socp["on_plants"]["hot"]["step"]["step_peak"],
                               step.info["step_peak"], rtol=1e-9, atol=0)


def test_table_report_and_figure_show_the_other_plants(motor, tmp_path):
    _, res = motor
    text = res.table()
    assert "simulated beyond P_n" in text
    assert "sweep (fit): a model of" in text and "% rms" in text
    for e in plant_rows(res.rows, res.baseline, res.freqs_hz):
        assert any(ln.startswith(e["design"]) and e["plant"] in ln for ln in text.splitlines())
    md = compare_report(res.to_dict(), ["plants_responses.png"])
    assert "## On every plant" in md and "[plants_responses.png]" in md
    body = md[md.index("## On every plant"):md.index("## Which filter to ship")]
    assert sum(ln.startswith("| `") for ln in body.splitlines()) == len(
        plant_rows(res.rows, res.baseline, res.freqs_hz))
    # the figure's data: the loop without the DOB and the default design on every plant
    runs = labelled_runs(res.sim_runs, "PI")
    drawn = plants_runs(runs, "PI")
    assert {(r.controller, r.plant) for r in drawn} == {
        (c, pl) for c in ("PI", "DOBC (socp)") for pl in ("nominal", "hot", "sweep (fit)")}
    assert len(runs) > len(drawn)
    path = plot_runs(drawn, tmp_path, name="plants_responses.png")
    assert png_width(path) <= MAX_FIGURE_WIDTH_PX


def test_table_shows_each_step_peak_and_recovery(motor):
    """A problem with a step load: the table's step columns are each row's step record."""
    _, res = motor
    lines = res.table().splitlines()
    assert "step" in lines[0].split() and "recovery" in lines[0].split()
    end = lines[0].index(" step ") + len(" step")  # columns are right-aligned to their heads
    seen = 0
    for r in res.rows:
        if r.get("step"):
            row = next(ln for ln in lines[2:] if ln.startswith(r["method"] + " "))
            np.testing.assert_allclose(float(row[end - 9:end]), r["step"]["step_peak"],
                                       rtol=5e-3, atol=0)  # printed to 3 digits
            seen += 1
    assert seen >= 3
