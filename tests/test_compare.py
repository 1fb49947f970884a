"""The comparison harness on the paper and on problems that are not the paper's."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from reference_cases import DC_MOTOR, DOUBLE_INTEGRATOR, PAPER_HINF_LIMIT, RD3_NO_CONTROLLER

import qdesign as qd
from qdesign import comparison as cmp
from qdesign import montecarlo as mc
from qdesign import sim
from qdesign.cli import main
from qdesign.problem.costs import table_columns

# one worker runs this module and test_report under pytest-xdist (--dist loadgroup): the
# paper's comparison they read (conftest's paper_comparison) is made once
pytestmark = pytest.mark.xdist_group("paper_comparison")


@pytest.fixture(scope="module")
def result(paper_comparison):
    return paper_comparison


def test_rows_and_certified_costs(paper, result):
    methods = [r["method"] for r in result.rows]
    assert methods == ["hinf", "socp", "socp-order-6", "socp-continuous", "nehari",
                       "socp-closed-loop", "socp-eq35+eq31", "socp-q0"]
    by = {r["method"]: r for r in result.rows}
    for m in ("hinf", "socp-continuous", "nehari"):
        np.testing.assert_allclose(by[m]["verified_gamma"], PAPER_HINF_LIMIT, rtol=2e-3, atol=0)
    # in z at 1 kHz with the computation delay inside the DOB: 5.3665 (qdesign's own discrete
    # SOCP, 32 Laguerre functions; the independent discrete SOCP reached 5.367)
    for m in ("socp", "socp-order-6", "socp-eq35+eq31", "socp-q0"):
        np.testing.assert_allclose(by[m]["verified_gamma"], 5.3665, rtol=1e-2, atol=0)
        assert by[m]["dt_s"] == 0.001 and by[m]["sampled_loop"]["stable"]
    assert by["socp-order-6"]["order"] <= by["socp"]["order"] - 20  # the filter to ship
    for m in ("hinf", "socp", "socp-continuous", "nehari", "socp-eq35+eq31", "socp-q0"):
        assert by[m]["certified"]
        # the row's costs are the certificate of the design's Q, recomputed here
        certs = qd.certify(paper, result.designs[m].Q)
        for k in table_columns():
            np.testing.assert_allclose(by[m]["constraints"][k], certs[k].norm, rtol=1e-9, atol=0)
        np.testing.assert_allclose(by[m]["rs_margin"], 1 / certs["eq31"].norm, rtol=1e-12,
                                   atol=0)
    assert by["socp-eq35+eq31"]["constraints"]["eq31"] <= 1 + 1e-3
    np.testing.assert_allclose(qd.lti.dc_gain(result.designs["socp-q0"].Q), 1.0, rtol=0,
                               atol=1e-6)


def test_gap_column(result):
    by = {r["method"]: r for r in result.rows}
    assert result.bound["certified"]
    for m in ("hinf", "socp-continuous", "nehari"):
        np.testing.assert_allclose(by[m]["gap"], by[m]["verified_gamma"] / result.bound["lo"] - 1,
                                   rtol=1e-12, atol=0)
    assert by["nehari"]["gap"] < 1e-4 < by["hinf"]["gap"]
    # a design in z is judged up to Nyquist only, by its own bound in z (qdesign.routes.bound_z)
    for m in ("socp", f"socp-order-{cmp.SHIP_ORDER}"):
        np.testing.assert_allclose(by[m]["gap"], by[m]["verified_gamma"]
                                   / by[m]["gamma_lower_bound"] - 1, rtol=1e-12, atol=0)
        assert 0.0 < by[m]["gap"] < 0.002  # 0.07% on the machine
        assert by[m]["gamma_lower_bound"] < by["socp"]["verified_gamma"]
    # constrained variants have no bound that applies to them
    assert by["socp-eq35+eq31"]["gap"] is None and by["socp-closed-loop"]["gap"] is None
    assert "gap" in result.table() and "certified lower bound" in result.table()


def test_dob_rejection_is_one_minus_q(result):
    d = result.designs["hinf"]
    row = next(r for r in result.rows if r["method"] == "hinf")
    for f in ("0.5", "3", "10"):
        q = qd.lti.freqresp(d.Q, np.array([2 * np.pi * float(f)]))[0]
        np.testing.assert_allclose(row["dob_rejection_db"][f], 20 * np.log10(abs(1 - q)), rtol=0,
                                   atol=1e-9)


def test_monte_carlo_without_spread_is_the_nominal_loop(paper, write_problem):
    from reference_cases import PAPER_TOML

    # the paper's problem with its loop and pod but no spread: every sample is P_n
    text = PAPER_TOML + ("[loop]\ndt_s = 0.001\ncomputation_delay_samples = 1\n"
                         "extra_delay_samples = 3\n[pod]\nmodel = 'two-axes-gimbal'\n"
                         "drive = 'simple'\n[disturbance]\nat = 'base'\namplitude = 10.0\n"
                         "freq_hz = [0.5, 3.0, 10.0]\n[monte_carlo]\nsamples = 3\n"
                         "gain = [1.0, 1.0]\ntime_constants = [1.0, 1.0]\n"
                         "extra_delay_samples = [3, 3]\n")
    p = qd.load_problem(write_problem(text))
    P = sim.pod.params(p)
    c = sim.make_controller("C", p, P.sample_time_s)
    res = mc.monte_carlo(p, c, response="pod")
    assert res["fraction_stable"] == 1.0
    # the drive="simple" axis is exactly G_v, so the nominal prediction is the known answer
    ref = sim.predicted_rate_response(P.linear(), c, (0.5, 3.0, 10.0))
    for f, v in zip(("0.5", "3", "10"), 20 * np.log10(np.abs(ref))):
        np.testing.assert_allclose(res["worst_rejection_db"][f], v, rtol=0, atol=0.05)


def test_monte_carlo_counts_unstable_loops(write_problem):
    from reference_cases import PAPER_TOML

    text = PAPER_TOML + ("[loop]\ndt_s = 0.001\n[monte_carlo]\nsamples = 2\n"
                         "extra_delay_samples = [30, 30]\n")
    p = qd.load_problem(write_problem(text))
    c = sim.make_controller("C", p, p.dt_s)
    assert mc.monte_carlo(p, c)["fraction_stable"] == 0.0  # 30 samples of delay: unstable


def test_monte_carlo_draws_in_a_fixed_order(paper):
    # gain, then each time constant (slowest first), then the delay: the paper's numbers
    # depend on it (issue #9: they do not move)
    a = mc.draw_samples(paper, 3, 0)
    rng = np.random.default_rng(0)
    for s in a:
        assert s.gain == rng.uniform(0.7, 1.3)
        assert s.scales == (rng.uniform(0.7, 1.3), rng.uniform(0.5, 2.0))
        assert s.extra_delay_samples == int(rng.integers(0, 7))


def test_noise_measures(paper, result):
    row = next(r for r in result.rows if r["method"] == "hinf")
    q500 = 20 * np.log10(abs(qd.lti.freqresp(result.designs["hinf"].Q,
                                              np.array([2 * np.pi * 499.5]))[0]))
    np.testing.assert_allclose(row["noise"]["q_gain_db_at_hz"]["499.5"], q500, rtol=0, atol=1e-9)
    assert 0 < row["noise"]["noise_rms_gain"] < 10


def test_cli_compare_writes_everything(paper_cli_compare):
    # conftest: `qdesign compare paper --out DIR --mc-samples 5 --design mine=low.json
    # --routes hinf,socp,socp-closed-loop`
    c = paper_cli_compare
    out = c["out"]
    assert c["rc"] == 0, c["stderr"]
    data = json.loads((out / "compare.json").read_text())
    assert data["problem"] == "paper" and data["bound"]["certified"]
    row = data["rows"][0]
    for key in ("method", "verified_gamma", "certified", "gap", "constraints", "rs_margin",
                "suppression_db", "order", "solve_time_s"):
        assert key in row
    assert set(row["constraints"]) == set(table_columns())
    assert set(row["suppression_db"]) == {"0.5", "3", "10"}
    with open(out / "compare.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == cmp.csv_columns(_Cols(data))
    assert len(rows) == len(data["rows"])
    for name in ("q_bounds.png", "s_clo.png", "open_loop.png", "time_responses.png"):
        assert (out / name).stat().st_size > 20_000
    # issue #29: a legend no longer widens the canvas (time_responses was 2856 px wide)
    from qdesign.harness.plots import MAX_FIGURE_WIDTH_PX

    assert png_width(out / "time_responses.png") <= MAX_FIGURE_WIDTH_PX
    # the table and the progress: the three routes asked for and the saved design
    assert [r["method"] for r in data["rows"]] == ["hinf", "socp", "socp-closed-loop", "mine"]
    assert "hinf" in c["stdout"] and "mine" in c["stdout"] and "[1/4]" in c["stderr"]


class _Cols:
    """Just what csv_columns reads of a Comparison."""

    def __init__(self, data):
        self.rows = data["rows"]
        self.freqs_hz = data["freqs_hz"]


# --- problems that are not the paper's (issue #9) ---------------------------------------------

# the double integrator is the slow one (12 s); the DC motor holds the same property with a
# controller on a continuous Q and one in z (every route with the slow cases: the belt axis
# compares every route by default, tests/test_loop_design), the relative-degree-3 problem
# without a controller on the routes whose rows differ there (its low-order search, 5 s,
# with the slow cases)
@pytest.mark.parametrize("text, closed, routes", [
    (DC_MOTOR, True, "hinf,socp"), (RD3_NO_CONTROLLER, False, "hinf,socp,nehari"),
    pytest.param(DC_MOTOR, True, None, marks=pytest.mark.slow),
    pytest.param(RD3_NO_CONTROLLER, False, None, marks=pytest.mark.slow),
    pytest.param(DOUBLE_INTEGRATOR, True, None, marks=pytest.mark.slow)])
def test_compare_on_own_problems(write_problem, tmp_path, capsys, text, closed, routes):
    # the default cases without the figures (--no-figures; the figures of a problem that is
    # not the paper's: the belt axis in tests/test_loop_design and the slow cases here)
    path = write_problem(text)
    out = tmp_path / "out"
    rc = main(["compare", str(path), "--out", str(out)]
              + ([] if routes is None else ["--routes", routes, "--no-figures"]))
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert "Traceback" not in captured.err
    data = json.loads((out / "compare.json").read_text())
    for row in data["rows"]:
        assert row["status"] in ("optimal", "optimal_inaccurate"), row
        assert row["monte_carlo"]["fraction_stable"] is not None
        assert row["dob_rejection_db"]
        if closed:
            assert row["suppression_db"] and row["linear_suppression_db"]
            for f, v in row["suppression_db"].items():  # a linear plant: sim = prediction
                assert abs(v - row["linear_suppression_db"][f]) < 0.1
        else:
            assert row["rs_margin"] is None and not row["suppression_db"]
    if not closed:
        assert "closed-loop columns" in captured.out and "need one" in captured.out
        assert "loop" in data["rows"][0]["monte_carlo"] and "1 + Delta" in \
            data["rows"][0]["monte_carlo"]["loop"]
    if routes is None:
        assert (out / "q_bounds.png").exists()
    else:  # the same tables, no figure written or linked
        assert sorted(p.name for p in out.iterdir()) == ["compare.csv", "compare.json",
                                                         "report.md"]
        assert ".png" not in (out / "report.md").read_text()


def test_compare_with_measurements_reports_the_measured_loop(write_problem, tmp_path, capsys):
    import control as ct

    f = [0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0]
    P = ct.tf([45.0], [4.4e-5, 0.023, 1.0])
    r = [complex(P(2j * np.pi * x)) for x in f]
    text = DC_MOTOR + (f"[[measurements]]\nname = 'sweep'\nfreq_hz = {f}\n"
                       f"re = {[v.real for v in r]}\nim = {[v.imag for v in r]}\n")
    # a continuous Q and one in z (each row's measured loop is the same code)
    res = qd.compare(qd.load_problem(write_problem(text)), simulate=False, mc_samples=10,
                     routes=["hinf", "socp"])
    assert len(res.rows) == 2
    for row in res.rows:
        if row["status"] not in ("optimal", "optimal_inaccurate"):
            continue
        ml = row["measured_loops"]["sweep"]
        assert ml["stable_on_data"] and ml["resolution"]["points"] == len(f)
        assert "rs:sweep" in row["constraints"]


@pytest.mark.xdist_group("nyquist")  # with test_nyquist's reader of paper_x3: one group
def test_compare_exit_rule_and_strict(write_problem, tmp_path, capsys, monkeypatch, paper_x3):
    from conftest import paper_x3_toml

    # a plant 3x off in gain, as a measurement the hinf route cannot impose: it fails
    out = tmp_path / "o"
    path = str(write_problem(paper_x3_toml()))
    import qdesign.harness.comparison as cmp_mod

    # the exit rule reads the rows, whichever they are: three routes, two failing (the
    # comparison made once, conftest's: each run gets it)
    monkeypatch.setattr(cmp_mod, "compare", lambda *a, **k: paper_x3[1])
    monkeypatch.setattr(cmp_mod, "compare_figures", lambda *a, **k: [])  # drawn above
    rc = main(["compare", path, "--out", str(out), "--no-sim", "--mc-samples", "5"])
    err = capsys.readouterr().err
    # made and written: exit 0, the failed designs named with their status
    assert rc == 0 and (out / "compare.json").exists()
    assert "without an admissible Q" in err and "hinf (constraint_violated)" in err
    # --strict on the same comparison (made once: the second run gets the first result)
    rc = main(["compare", path, "--out", str(out), "--no-sim", "--mc-samples", "5",
               "--strict"])
    assert rc == 1 and "hinf (constraint_violated)" in capsys.readouterr().err


def test_cli_compare_bad_input(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["compare", "paper", "--out", str(f)]) == 2
    assert "exists and is not a directory" in capsys.readouterr().err
    assert main(["compare", "paper", "--mc-samples", "-1"]) == 2
    assert "must be at least 1" in capsys.readouterr().err
    out = tmp_path / "o"
    for routes, named in (("socp,bogus", "routes bogus:"), ("", "routes (none):")):
        assert main(["compare", "paper", "--out", str(out), "--routes", routes]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Traceback" not in err and not out.exists()
        assert named in err
        assert "not a row of this problem's comparison; choose from hinf, socp," in err


def test_compare_designs_only_the_routes_asked_for(paper):
    res = qd.compare(paper, simulate=False, mc_samples=5, routes=["socp", "hinf"])
    # in the variants' order, whatever the order asked; the loop without DOB is still judged
    assert [r["method"] for r in res.rows] == ["hinf", "socp"]
    assert res.settings["routes"] == ["hinf", "socp"]
    assert res.baseline and set(res.designs) == {"hinf", "socp"}


@pytest.mark.parametrize("kwargs, message", [({"mc_samples": -1}, "mc_samples must lie in"),
                                             ({"mc_samples": 2.5}, "must be an integer"),
                                             ({"seed": -3}, "seed must lie in"),
                                             ({"routes": ["socp-order-99"]},
                                              "routes socp-order-99: not a row")])
def test_library_compare_refuses_bad_arguments(paper, kwargs, message):
    with pytest.raises(qd.ProblemError, match=message):
        qd.compare(paper, **kwargs)
def png_width(path) -> int:
    """The width in pixels of a PNG, from its IHDR chunk."""
    import struct

    head = Path(path).read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">I", head[16:20])[0]



def test_figures_are_drawn_costliest_first_and_returned_in_order(tmp_path, monkeypatch):
    # in this process (QDESIGN_JOBS=1), so the order they ran in is seen here
    from qdesign.harness import plots

    monkeypatch.setenv("QDESIGN_JOBS", "1")
    ran = []

    def draw(path):
        ran.append(path.name)
        return path

    jobs = [plots._Job(tmp_path / "a.png", draw, tmp_path / "a.png"),
            plots._Job(tmp_path / "b.png", draw, tmp_path / "b.png").costing(
                plots.TIME_FIGURE_COST),
            plots._Job(tmp_path / "c.png", draw, tmp_path / "c.png")]
    assert plots.render(jobs) == [tmp_path / "a.png", tmp_path / "b.png", tmp_path / "c.png"]
    assert ran == ["b.png", "a.png", "c.png"]
