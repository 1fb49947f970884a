"""Designs for the loop that runs them (issue #16): Q_d in z, checked in the sampled loop,
exported unchanged, and the exported cascades closed with the problem's controller here,
independently of the design code (python-control and scipy only)."""

import json
import re
from pathlib import Path

import control as ct
import numpy as np
import pytest

import qdesign as qd
from qdesign.cli import main

PROBLEMS = Path(__file__).resolve().parents[1] / "experiments" / "problems"
# the paper at 1 kHz with its delays; problems that are not the paper's: a relative-degree-3
# belt axis and a double integrator with 1 kHz loops and one sample of computation delay
# (their sampled plants have zeros at -2.0 and -1), a measured axis at 2 kHz
CASES = ["paper", "belt_axis_rd3.toml", "double_integrator_1khz.toml", "measured_axis.toml"]


def _spec(name):
    return name if name == "paper" else str(PROBLEMS / name)


def _ss_of_sos(sos, dt):
    sys = ct.ss([], [], [], [[1.0]], dt)
    for b0, b1, b2, a0, a1, a2 in sos:
        sys = ct.series(sys, ct.ss(ct.tf([b0, b1, b2], [a0, a1, a2], dt)))
    return sys


def exported_loop_parts(problem, data):
    """``(P_d, K, z^-D)`` of the problem's sampled loop with the exported cascades.

    Built here from the SOS with python-control alone: ZOH plant, Tustin controller,
    ``z^-delay`` on the command, ``u = C(-y) - d_hat``, ``d_hat = F_y y - F_u u``, i.e.
    ``u = -K y`` with ``K = (C + F_y) / (1 - F_u)``; every state of every factor is kept.
    """
    dt = data["dt"]
    Fu = _ss_of_sos(data["filters"]["Q"]["sos"], dt)
    Fy = _ss_of_sos(data["filters"]["Q_Pn_inv"]["sos"], dt)
    Pd = ct.c2d(ct.ss(problem.plant), dt, "zoh")
    C = ct.c2d(ct.ss(problem.controller), dt, "tustin")
    one = ct.ss([], [], [], [[1.0]], dt)
    n = problem.loop.delay_samples
    delay = ct.ss(np.eye(n, k=-1), np.eye(n, 1), np.eye(1, n, n - 1), [[0.0]], dt) if n \
        else one
    K = ct.series(ct.parallel(C, Fy), ct.feedback(one, Fu, sign=1))
    return Pd, K, delay


def _loop_radius_from_export(problem, data):
    """Spectral radius of that loop (internal stability: every state kept)."""
    Pd, K, delay = exported_loop_parts(problem, data)
    loop = ct.feedback(ct.series(delay, Pd), K)
    return float(np.max(np.abs(np.linalg.eigvals(loop.A))))


@pytest.mark.parametrize("name", CASES)
def test_design_export_and_the_loop_from_the_exported_sections(name, tmp_path):
    problem = qd.load_problem(_spec(name))
    design_json = tmp_path / "d.json"
    assert main(["design", _spec(name), "--json", str(design_json)]) == 0
    out = tmp_path / "exp"
    assert main(["export", str(design_json), "--out", str(out)]) == 0  # no --dt, no --force
    d = qd.Design.from_json(design_json)
    assert d.dt == problem.loop.dt_s and d.info["sampled_loop"]["stable"]
    data = json.loads((out / "filters.json").read_text())
    assert data["dt"] == problem.loop.dt_s and data["method"].startswith("z:")
    # export changes no certified cost (rounding of the coefficients only)
    for k, v in data["costs"]["implemented"].items():
        np.testing.assert_allclose(v, d.constraints[k], rtol=1e-6, atol=0, err_msg=k)
    rho = _loop_radius_from_export(problem, data)
    assert rho < 1.0
    # the same radius as the design reported (one loop, two independent constructions); the
    # double integrator's loop has a cluster of poles near z = 1, which moves as the square
    # root of the realisations' rounding (1e-3 between the two)
    np.testing.assert_allclose(rho, d.info["sampled_loop"]["spectral_radius"], rtol=0,
                               atol=2e-3)


def test_continuous_optimum_that_destabilises_the_loop_is_found_at_design_time():
    p = qd.load_problem(_spec("belt_axis_rd3.toml"))
    d = qd.design_nehari(p)
    loop = d.info["sampled_loop"]
    assert d.status == qd.result.LOOP_UNSTABLE and loop["spectral_radius"] >= 1.0
    assert "spectral radius" in d.info["status_reason"]
    assert loop["spectral_radius_without_dob"] < 1.0
    z = qd.design_socp(p)  # the design in z holds the same loop
    assert z.status == qd.result.OPTIMAL and z.info["sampled_loop"]["spectral_radius"] < 1.0
    # the zero outside the unit circle of the sampled plant is carried by Q_d
    zeros = np.array([complex(*x) for x in z.info["q_structure"]["zeros"]])
    assert zeros.size == 1 and abs(zeros[0]) > 1.0
    np.testing.assert_allclose(abs(qd.lti.freqresp(z.Q, np.array([0.0]))[0]), 1.0, rtol=0.05,
                               atol=0)


def test_export_refuses_what_breaks_the_loop_and_writes_nothing(tmp_path, capsys):
    p = qd.load_problem(_spec("belt_axis_rd3.toml"))
    src = tmp_path / "h.json"
    src.write_text(qd.design_hinf(p).to_json())
    out = tmp_path / "o"
    rc = main(["export", str(src), "--out", str(out), "--force"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and not out.exists()
    # the design says so itself (loop_unstable, with the radius): nothing to export
    assert "loop_unstable, not an admissible Q" in err
    # far from the borderline (5.56 on one machine, 50.07 on another: the unstable pole is
    # the inverse of a sampling zero, whose size follows the rounding of the fast poles)
    radius = float(re.search(r"spectral radius ([0-9.e+]+) >= 1", err).group(1))
    assert radius > 2.0


def test_a_design_in_z_runs_only_at_its_sample_time(paper):
    d = qd.design_socp(paper, order=8)
    with pytest.raises(qd.ProblemError, match="designed in z at dt = 0.001 s and runs only"):
        d.discretize(5e-4)


def test_dob_delay_setting(write_problem):
    from reference_cases import DC_MOTOR

    base = qd.load_problem(write_problem(DC_MOTOR))
    assert base.loop.dob_delay == base.loop.computation_delay_samples == 1
    d1 = qd.design_socp(base, order=12)
    none = qd.load_problem(write_problem(DC_MOTOR.replace(
        "computation_delay_samples = 1", "computation_delay_samples = 1\ndob_delay_samples = 0")))
    d0 = qd.design_socp(none, order=12)
    # the delay inside the DOB costs rejection: Q_d carries it
    assert d1.info["q_structure"]["delay_samples"] == 1 and d0.info["q_structure"][
        "delay_samples"] == 0
    assert d0.verified_gamma < d1.verified_gamma
    with pytest.raises(qd.ProblemError, match="dob_delay_samples = 9 is more than"):
        qd.load_problem(write_problem(DC_MOTOR.replace(
            "computation_delay_samples = 1", "computation_delay_samples = 1\n"
                                             "dob_delay_samples = 9")))


@pytest.mark.parametrize("K", [2, 4])
def test_max_order_in_z_never_returns_more_states(K):
    p = qd.load_problem(_spec("belt_axis_rd3.toml"))
    d = qd.design_low_order(p, K)
    assert d.status in qd.result.SOLUTION_PRESENT and d.certified
    delays = d.info["q_structure"]["delay_samples"]
    assert d.order - delays <= K and d.info["order_without_delays"] <= K
    assert d.info["sampled_loop"]["stable"]


def test_low_order_in_z_reaches_the_high_order_design(paper):
    # on the paper at 1 kHz, 4 states in z come within 1e-3 of the 32-function design
    ref = qd.design_socp(paper)
    d = qd.design_low_order(paper, 4)
    assert d.info["order_without_delays"] <= 4
    assert d.verified_gamma <= ref.verified_gamma * (1 + 1e-3)


def test_export_closes_the_loop_with_the_exported_sections(paper_hinf, tmp_path, capsys):
    # the paper's hinf Q is admissible at 1 kHz; at 5 ms the same loop (4 samples of delay,
    # now 20 ms) is unstable with its DOB: refused even with --force, nothing written
    src = tmp_path / "h.json"
    src.write_text(paper_hinf.to_json())
    out = tmp_path / "o"
    rc = main(["export", str(src), "--dt", "0.005", "--out", str(out), "--force"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and not out.exists()
    assert "spectral radius 1.136" in err and "design it at this dt" in err


def _cli_compare(spec, out):
    """``qdesign compare SPEC --out OUT --mc-samples 5 --jobs 1``: ``(rc, stdout, stderr)``."""
    import contextlib
    import io

    so, se = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        rc = main(["compare", spec, "--out", str(out), "--mc-samples", "5", "--jobs", "1"])
    return rc, so.getvalue(), se.getvalue()


@pytest.fixture(scope="session")
def belt_compare(tmp_path_factory):
    """The CLI's comparison of the belt axis, with the time domain, made once for the tests
    of the ``belt_compare`` xdist group: ``(rc, stdout, stderr, out_dir)``."""
    out = tmp_path_factory.mktemp("belt") / "cmp"
    return (*_cli_compare(_spec("belt_axis_rd3.toml"), out), out)


# the double integrator is the slow one (17 s); the belt axis holds the property by default
@pytest.mark.xdist_group("belt_compare")
@pytest.mark.parametrize("name", ["belt_axis_rd3.toml", pytest.param(
    "double_integrator_1khz.toml", marks=pytest.mark.slow)])
def test_compare_and_simulate_exit_0_on_loops_that_are_not_the_papers(name, tmp_path, capsys,
                                                                      request):
    spec = _spec(name)
    if name == "belt_axis_rd3.toml":
        rc, _, err, out = request.getfixturevalue("belt_compare")
    else:
        out = tmp_path / "cmp"
        rc, _, err = _cli_compare(spec, out)
    assert rc == 0, err
    data = json.loads((out / "compare.json").read_text())
    by = {r["method"]: r for r in data["rows"]}
    assert by["socp"]["status"] == "optimal" and by["socp"]["sampled_loop"]["stable"]
    assert by["socp"]["margins"]["nominal"]["disk_margin"] > 0
    # a design whose DOB destabilises the loop is a row that says so, with its radius
    for r in data["rows"]:
        if r["status"] == "loop_unstable":
            assert r["sampled_loop"]["spectral_radius"] >= 1.0 and r["suppression_db"] == {}
    assert (out / "margins.png").exists()
    from test_compare import png_width

    from qdesign.harness.plots import MAX_FIGURE_WIDTH_PX

    assert png_width(out / "time_responses.png") <= MAX_FIGURE_WIDTH_PX
    assert main(["simulate", spec, "--json", str(tmp_path / "s.json")]) == 0
    runs = json.loads((tmp_path / "s.json").read_text())
    assert runs["q"]["dt_s"] == 0.001 and runs["q"]["status"] == "optimal"
    assert {r["controller"] for r in runs["runs"]} == {qd.load_problem(spec).controller_name,
                                                       qd.load_problem(spec).controller_name
                                                       + "+dobc"}


def test_the_belt_axis_without_its_loop_designs_compares_and_simulates(tmp_path, capsys):
    # issue #26: without [loop] the belt axis was designed continuous and judged at the
    # derived dt (loop_unstable, exit 1; compare and simulate aborted): now its default design
    # is made for that loop, in z, and every command ends with exit 0
    text = (PROBLEMS / "belt_axis_rd3.toml").read_text()
    text = text.replace("[loop]\ndt_s = 0.001\ncomputation_delay_samples = 1\n", "")
    assert "[loop]" not in text
    spec = tmp_path / "belt_noloop.toml"
    spec.write_text(text)
    p = qd.load_problem(spec)
    assert p.loop.dt_s is None and p.loop_dt_s == p.dt_s == 1e-4
    assert main(["design", str(spec), "--json", str(tmp_path / "d.json")]) == 0
    d = qd.Design.from_json(tmp_path / "d.json")
    assert d.status == qd.result.OPTIMAL and d.dt == p.dt_s
    assert d.info["sampled_loop"]["spectral_radius"] < 1.0
    # (every route on the belt axis with its loop: belt_compare above)
    assert main(["compare", str(spec), "--out", str(tmp_path / "c"), "--mc-samples", "5",
                 "--no-sim", "--no-figures", "--routes", "hinf,socp"]) == 0
    # the time domain: simulate, next, on the design made above
    # (simulate designing its own DOB is the same design_socp call as `design`'s)
    assert main(["simulate", str(spec), "--design", str(tmp_path / "d.json")]) == 0
    capsys.readouterr()


def _dob_of_row(p, r):
    """A row's DOB from compare.json: a Q in z from its free part X (the loop's own filters,
    qdesign.core.discrete.loop_filters), a continuous Q as its state space."""
    from qdesign.core.discrete import METHOD_LOOP, DiscreteDOB, loop_filters, loop_model
    from qdesign.core.lti import ss_from_dict

    q = r["q"]
    if q["q_structure"] is None:
        return ss_from_dict(q["q_ss"], q["dt_s"])
    dt = q["dt_s"]
    Fy, Qd, _ = loop_filters(p, ss_from_dict(q["q_structure"]["x_ss"], dt), loop_model(p, dt))
    return DiscreteDOB(dt, METHOD_LOOP, Qd, Fy)


@pytest.mark.xdist_group("belt_compare")
def test_the_rejection_column_is_the_dob_over_the_loop_without_it(belt_compare):
    """Issue #29: the table's rejection is |S_dob / S_C| at the disturbance frequencies (not
    the plant-unit |y/d| it showed as "suppression"), checked against an independent
    evaluation: the sampled open loops with and without the DOB (qdesign.loop.margins), closed
    here as (1 + L_C) / (1 + L_dob) at e^{j w T}, each Q rebuilt from compare.json."""
    from qdesign.loop.margins import sampled_open_loop
    from qdesign.sim.controllers import make_controller

    rc, stdout, err, out = belt_compare
    assert rc == 0, err
    p = qd.load_problem(_spec("belt_axis_rd3.toml"))
    rows = json.loads((out / "compare.json").read_text())["rows"]
    LC = sampled_open_loop(p, make_controller("C", p, p.dt_s))
    lines = stdout.splitlines()
    checked = 0
    for r in rows:
        if r["status"] not in qd.result.SOLUTION_PRESENT:
            continue
        LD = sampled_open_loop(p, make_controller("C+dobc", p, p.dt_s, Q=_dob_of_row(p, r)))
        for x, v in r["rejection_db"].items():
            z = np.exp(2j * np.pi * float(x) * p.dt_s)
            ref = 20 * np.log10(abs((1 + complex(LC(z))) / (1 + complex(LD(z)))))
            np.testing.assert_allclose(v, ref, rtol=0, atol=1e-6)
            line = next(ln for ln in lines if ln.split()[:1] == [r["method"]])
            assert f"{v:.4g}" in line.split()
            checked += 1
        assert r["rejection_db"]["0.5"] < -10  # the DOB rejects at low frequency
    assert checked >= 3
    head = next(i for i, ln in enumerate(lines) if "rej 0.5Hz" in ln)
    assert "dB vs C" in lines[head + 1]
