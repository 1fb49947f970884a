"""The second hostile round (issue #20): reserved names, inputs that are not files or are too
large, outputs that would overwrite inputs, tampered design JSONs, outputs written as one set."""

import copy
import json
import os
import random
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from reference_cases import DC_MOTOR, PAPER_TOML
from test_cli import assert_contract, run

import qdesign as qd
from qdesign.core.io import publish

# one worker runs this module under pytest-xdist (--dist loadgroup): its module
# fixtures are computed once, not once per worker
pytestmark = pytest.mark.xdist_group("hostile")


@pytest.mark.parametrize("table, message", [
    ("[[plants]]\nname = 'W_T'\nnum = [2.0]\nden = [9e-5, 0.091, 1.0]\n",
     "plants\\[0\\].name 'W_T' is reserved"),
    ("[[measurements]]\nname = 'nominal'\nfreq_hz = [1, 2, 3, 4, 5, 6, 7, 8]\n"
     "re = [2.2, 2.1, 2.0, 1.9, 1.8, 1.7, 1.6, 1.5]\n"
     "im = [-0.1, -0.2, -0.3, -0.4, -0.5, -0.6, -0.7, -0.8]\n",
     "measurements\\[0\\].name 'nominal' is reserved"),
    ("[loop]\ndt_s = 0.001\n[disturbance]\nfreq_hz = [1.0, 500.0]\n",
     "disturbance.freq_hz 500 is not below the Nyquist frequency 500 Hz"),
])
def test_problem_file_refusals(table, message):
    with pytest.raises(qd.ProblemError, match=message):
        qd.problem_from_toml_text(PAPER_TOML + table)


@pytest.mark.parametrize("make", ["fifo", "device", "huge"])
def test_inputs_that_are_not_regular_files_or_too_large(tmp_path, make, monkeypatch):
    if make == "fifo":
        path = tmp_path / "p.toml"
        os.mkfifo(path)
        message = "is not a regular file"
    elif make == "device":
        path, message = Path("/dev/zero"), "is not a regular file"
    else:
        import qdesign.core.io as qio

        monkeypatch.setattr(qio, "MAX_INPUT_BYTES", 1000)
        path = tmp_path / "p.toml"
        path.write_text(PAPER_TOML + "#" * 2000 + "\n")
        message = "more than the 0 MiB an input may be"
    rc, _, err = run(["design", str(path)])  # a FIFO would block here: it is never opened
    assert rc == 2 and message in err
    assert_contract(rc, err)


def test_outputs_never_overwrite_inputs(tmp_path):
    problem = tmp_path / "p.toml"
    problem.write_text(PAPER_TOML)
    before = problem.read_text()
    rc, _, err = run(["design", str(problem), "--order", "8", "--json", str(problem)])
    assert rc == 2 and "is an input of this command" in err and problem.read_text() == before
    # a measurement CSV the problem reads, as simulate's --json
    csv = tmp_path / "sweep.csv"
    csv.write_text("freq_hz,re,im\n" + "".join(f"{k},{50 - k},{-k}\n" for k in range(1, 9)))
    measured = tmp_path / "m.toml"
    measured.write_text(DC_MOTOR + "[[measurements]]\nname = 'bench'\nfile = 'sweep.csv'\n")
    rc, _, err = run(["simulate", str(measured), "--json", str(csv)])
    assert rc == 2 and "is an input of this command" in err and csv.read_text().startswith(
        "freq_hz")
    # export into the directory that holds its design, under a name it writes
    d = qd.design_socp(qd.load_problem(problem), order=8)
    src = tmp_path / "filters.json"
    src.write_text(d.to_json())
    rc, _, err = run(["export", str(src), "--out", str(tmp_path)])
    assert rc == 2 and "holds filters.json, an input" in err
    assert json.loads(src.read_text())["method"] == "socp"


def test_publish_writes_one_set(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "compare.json").write_text("old")
    (out / "a.png").write_text("old")

    def failing(tmp):
        (tmp / "a.png").write_text("new")
        raise KeyboardInterrupt  # interrupted before the set is complete

    with pytest.raises(KeyboardInterrupt):
        publish(out, failing, last="compare.json")
    assert (out / "compare.json").read_text() == "old" and (out / "a.png").read_text() == "old"
    assert sorted(p.name for p in out.iterdir()) == ["a.png", "compare.json"]  # no temp left

    def ok(tmp):
        return [tmp / n for n in ("a.png", "compare.json") if (tmp / n).write_text("new")]

    written = publish(out, ok, last="compare.json")
    assert [p.name for p in written] == ["a.png", "compare.json"]  # the record last
    assert (out / "compare.json").read_text() == "new"


@pytest.fixture(scope="module")
def design_dict():
    return qd.design_socp(qd.load_problem("paper"), order=8).to_dict()


def _tamper(d, where, value):
    d = copy.deepcopy(d)
    keys = where.split(".")
    node = d
    for k in keys[:-1]:
        node = node[k]
    node[keys[-1]] = value
    return d


TAMPERED = [
    ("q", None, "q and q_ss must be tables"),
    ("q_ss", [1, 2], "q and q_ss must be tables"),
    ("q_ss.A", [[float("nan")]], "not a finite number|not a state-space system"),
    ("q_ss.D", [[1e308]], "not a finite number of sane size|not a state-space system"),
    ("q_ss.C", "x", "not a state-space system"),
    ("constraints.eq35", -1.0, "constraints must map cost keys to finite numbers >= 0"),
    ("constraints", [1], "constraints must map"),
    ("status", "infeasible", "the design is infeasible, not an admissible Q"),
    ("status", "great", "is not a qdesign status"),
    ("q.dt", -1.0, "q.dt must be a sample time"),
    ("problem_data", 3, "problem_data must be a table"),
    ("info", [], "info must be a table"),
]


@pytest.mark.parametrize("where, value, message", TAMPERED)
def test_tampered_design_json_is_refused_before_anything_is_written(
        design_dict, tmp_path, where, value, message):
    src = tmp_path / "d.json"
    src.write_text(json.dumps(_tamper(design_dict, where, value)).replace("NaN", "NaN"))
    out = tmp_path / "out"
    rc, _, err = run(["export", str(src), "--out", str(out)])
    assert rc == 2, err
    assert_contract(rc, err, [out])
    import re

    assert re.search(message, err), err


def test_deeply_nested_design_json(tmp_path):
    src = tmp_path / "d.json"
    src.write_text("[" * 100_000 + "]" * 100_000)
    rc, _, err = run(["export", str(src), "--out", str(tmp_path / "o")])
    assert rc == 2 and ("nested too deeply" in err or "not a qdesign design JSON" in err)
    assert_contract(rc, err, [tmp_path / "o"])


LEAVES = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
                   st.floats(allow_nan=False), st.text(max_size=5), st.just([]),
                   st.just({}))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(st.sampled_from(["q", "q_ss", "q_ss.A", "q_ss.B", "q_ss.C", "q_ss.D", "q.dt",
                        "constraints", "status", "method", "problem_data", "info"]), LEAVES)
def test_property_tampered_designs_keep_the_contract(design_dict, tmp_path, where, value):
    src = tmp_path / "d.json"
    src.write_text(json.dumps(_tamper(design_dict, where, value)))
    out = tmp_path / "prop_out"
    rc, _, err = run(["export", str(src), "--out", str(out)])
    if rc == 0:  # a harmless change (a method label): the export is the design's own
        assert (out / "filters.json").exists()
        for p in out.iterdir():
            p.unlink()
        out.rmdir()
    else:
        assert_contract(rc, err, [out])


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGHUP"])
def test_a_signal_ends_compare_and_its_workers_with_one_line(tmp_path, sig):
    import signal
    import subprocess
    import sys
    import time

    import psutil

    out = tmp_path / "o"
    proc = subprocess.Popen([sys.executable, "-m", "qdesign.cli", "compare", "paper", "--out",
                             str(out), "--mc-samples", "5", "--jobs", "2"],
                            stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    parent = psutil.Process(proc.pid)
    children = []
    t0 = time.time()
    while time.time() - t0 < 60 and not children:  # wait until the workers run
        children = parent.children(recursive=True)
        time.sleep(0.05)
    assert children, "compare started no worker"
    time.sleep(0.3)
    proc.send_signal(getattr(signal, sig))
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + getattr(signal, sig)
    lines = err.strip().splitlines()
    assert lines[-1].startswith(f"qdesign: terminated ({sig})") and "Traceback" not in err
    gone, alive = psutil.wait_procs(children, timeout=5)
    assert not alive, alive
    assert not (out / "compare.json").exists()
    assert not any(p.name.startswith(".qdesign-") for p in out.iterdir()) if out.exists() \
        else True


@pytest.mark.parametrize("wrapped, code, line", [
    ("terminated", 143, "qdesign: terminated (SIGTERM)"),
    ("interrupt", 130, "qdesign: interrupted")])
def test_a_signal_wrapped_by_an_import_ends_the_run_as_the_signal(monkeypatch, capsys, wrapped,
                                                                   code, line):
    """A signal during an import (matplotlib's, in compare's figures) reached the handler
    inside ``__set_name__``, which Python wraps in a RuntimeError: compare said "internal
    error" and exit 1 (the signal test at 2.56 s met it); it ends as the signal does."""
    import signal

    import qdesign.cli as cli

    def raises(args):
        cause = cli._Terminated(signal.SIGTERM) if wrapped == "terminated" else \
            KeyboardInterrupt()
        raise RuntimeError("Error calling __set_name__ on '_deprecated_property'") from cause

    monkeypatch.setitem(cli.COMMANDS, "design", raises)
    assert cli.main(["design", "paper"]) == code
    err = capsys.readouterr().err
    assert err.strip().startswith(line) and err.count("\n") == 1 and "internal" not in err


def test_a_measurement_equal_to_the_nominal_plant_designs():
    import control as ct
    import numpy as np

    f = [0.5, 1, 2, 5, 10, 20, 50, 100]
    P = ct.tf([2.2], [7.5e-5, 0.076, 1.0])
    r = [complex(P(2j * np.pi * x)) for x in f]
    p = qd.problem_from_toml_text(PAPER_TOML + (
        f"[[measurements]]\nname = 'same'\nfreq_hz = {f}\nre = {[v.real for v in r]}\n"
        f"im = {[v.imag for v in r]}\n"))
    # |Delta Q| = 0 at every point: the condition holds for any Q (continuous); in z, at the
    # derived dt, what is left is the ZOH's aliasing the sampled model error neglects (2e-7
    # at these points below 1% of Nyquist)
    d = qd.design_socp(p, order=8, continuous=True)
    assert d.status == qd.result.OPTIMAL and d.constraints["rs:same"] < 1e-9
    z = qd.design_socp(p, order=8)
    assert z.status == qd.result.OPTIMAL and z.constraints["rs:same"] < 1e-5


@pytest.mark.parametrize("setting, message", [
    ("max_iter = 'many'", "Clarabel setting max_iter = 'many' is not valid"),
    ("no_such = 1", "unknown Clarabel setting 'no_such'"),
])
def test_bad_solver_options_are_one_line(tmp_path, setting, message):
    path = tmp_path / "p.toml"
    path.write_text(PAPER_TOML + f"[design.socp.solver_options]\n{setting}\n")
    rc, _, err = run(["design", str(path), "--order", "8"])
    assert rc == 2 and message in err
    assert_contract(rc, err)


def test_a_measured_frequency_of_1e308_is_refused():
    f = [1, 2, 3, 4, 5, 6, 7, 1e308]
    with pytest.raises(qd.ProblemError, match="freq_hz\\[7\\] = 1e\\+308 is above the supported"):
        qd.problem_from_toml_text(PAPER_TOML + (
            f"[[measurements]]\nname = 'far'\nfreq_hz = {f}\nre = {[2.0] * 8}\n"
            f"im = {[-0.1] * 8}\n"))


@pytest.mark.parametrize("setting, message", [
    ("gyro_bandwidth_hz = 0.0", "pod.gyro_bandwidth_hz must be positive"),
    ("L_H = 0.0", "pod.L_H must be positive"),
    ("J_az = -0.01", "pod.J_az must be positive"),
    ("gyro_noise_deg_s_rthz = -1.0", "pod.gyro_noise_deg_s_rthz must be >= 0"),
])
def test_pod_parameters_are_range_checked(setting, message):
    text = PAPER_TOML + f"[pod]\nmodel = 'two-axes-gimbal'\n{setting}\n"
    with pytest.raises(qd.ProblemError, match=message):
        qd.problem_from_toml_text(text)


_NOTHING_ABOVE_1 = (st.floats(0.05, 3.0), st.floats(0.5, 2.0), st.floats(0.5, 3.0),
                    st.sampled_from(["socp", "hinf", "nehari"]))


@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(*_NOTHING_ABOVE_1)
def test_property_nothing_above_1_is_called_met(wt_gain, plant_gain, plant_lag, method):
    """Issue #20: whatever the weights, a design whose status carries a Q has every condition
    of the problem (W_T, [[plants]]) at most 1 by its certificate; above 1 it says violated.

    Three examples by default; ``-m slow`` runs forty (the same property, more of the space)."""
    _nothing_above_1_is_called_met(wt_gain, plant_gain, plant_lag, method)


@pytest.mark.slow
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(*_NOTHING_ABOVE_1)
def test_property_nothing_above_1_is_called_met_slow(wt_gain, plant_gain, plant_lag, method):
    """The property above on forty examples (small sibling: the default run's three)."""
    _nothing_above_1_is_called_met(wt_gain, plant_gain, plant_lag, method)


def _nothing_above_1_is_called_met(wt_gain, plant_gain, plant_lag, method):
    from qdesign.problem.costs import costs_for
    from qdesign.routes import design

    # gain 1 and lag 1 is P_n itself, refused as such (tests/test_socp.py); hypothesis finds it
    assume(abs(plant_gain - 1.0) + abs(plant_lag - 1.0) > 1e-6)
    text = PAPER_TOML + (
        f"[weights.W_T]\nnum = [{wt_gain * 0.002}, {wt_gain}]\nden = [0.002, 1.0]\n"
        f"[[plants]]\nname = 'other'\nnum = [{2.2 * plant_gain}]\n"
        f"den = [{7.5e-5 * plant_lag}, {0.075 * plant_lag + 0.001}, 1.0]\n")
    p = qd.problem_from_toml_text(text)
    kw = {"order": 8} if method == "socp" else {}
    d = design(p, method, **kw)
    conds = [k for k, c in costs_for(p).items() if c.condition]
    if d.status in qd.result.SOLUTION_PRESENT:
        assert all(d.constraints[k] <= 1.0 for k in conds), (d.status, d.constraints)
    if any(d.constraints.get(k) is not None and d.constraints[k] > 1.0 for k in conds):
        assert d.status not in qd.result.SOLUTION_PRESENT


@pytest.mark.parametrize("args, message", [
    # each ran for minutes before (order 1024: over 15 min; laguerre at dt 1e-7: 208 s)
    (["design", "paper", "--method", "socp", "--order", "1024"], "must lie in [1, 256]"),
    (["design", "paper", "--method", "socp", "--order", "200"],
     "order of the nehari basis must lie in [1, 128], got 200"),
    (["design", "paper", "--basis", "laguerre", "--dt", "1e-7"],
     "dt = 1e-07 s puts Nyquist (5e+06 Hz) 31416x above the problem's fastest corner"),
    (["design", "paper", "--dt", "1e-5"], "a design in z is supported to 100x"),
])
def test_arguments_that_would_run_for_minutes_are_refused_at_the_door(args, message):
    rc, _, err = run(args)
    assert rc == 2 and message in err
    assert_contract(rc, err)


def test_the_nyquist_limit_is_in_the_library_too():
    from qdesign.routes.socp import MAX_NYQUIST_RATIO

    p = qd.load_problem("paper")  # fastest corner 1000 rad/s
    dt_ok = np.pi / (MAX_NYQUIST_RATIO * 1000.0) * 1.01
    assert qd.socp.design_domain(p, dt=dt_ok)[0] == dt_ok
    with pytest.raises(qd.ProblemError, match="supported to 100x"):
        qd.design_socp(p, dt=dt_ok / 1.02)


# one random time in each third of a run (about 4.5 s: two routes write the whole set as
# eight do, the phases of a run are the same: start-up, workers, the writes)
_RNG = random.Random(20)
SIGNAL_TIMES = [round(_RNG.uniform(a, a + 1.4), 2) for a in (0.2, 1.6, 3.0)]
_COMPARE = ["compare", "paper", "--mc-samples", "5", "--no-sim", "--jobs", "2", "--routes",
            "hinf,socp"]


@pytest.fixture(scope="module")
def old_set():
    """A previous output set of ``qdesign compare paper``: the committed docs/paper (written
    by that command, with the time domain: one figure more than the runs below write)."""
    docs = Path(__file__).resolve().parents[1] / "docs" / "paper"
    return {p.name: p.read_bytes() for p in docs.iterdir()}


@pytest.mark.parametrize("delay_s", SIGNAL_TIMES + [0.05])
def test_a_signal_at_any_time_leaves_the_old_set_or_the_new_one(tmp_path, old_set, delay_s):
    """Signals at random times (seeded), from start-up to the last write: exit 0 with the new
    set, or 128+15 with one line; compare.json is the old record with the old figures, the new
    one with its set, or absent; no temporary directory, no worker, input unchanged."""
    import signal
    import subprocess
    import sys
    import time

    import psutil

    out = tmp_path / "o"
    out.mkdir()
    for name, data in old_set.items():
        (out / name).write_bytes(data)
    old = old_set
    args = [sys.executable, "-m", "qdesign.cli", *_COMPARE, "--out", str(out)]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    parent = psutil.Process(proc.pid)
    time.sleep(delay_s)
    kids = parent.children(recursive=True) if proc.poll() is None else []
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode in (0, 128 + signal.SIGTERM, -signal.SIGTERM), \
        (proc.returncode, err[-800:])
    assert "Traceback" not in err
    if proc.returncode == 128 + signal.SIGTERM:
        assert err.strip().splitlines()[-1].startswith("qdesign: terminated (SIGTERM)")
    _, alive = psutil.wait_procs(kids, timeout=5)
    assert not alive, alive
    names = {p.name for p in out.iterdir()}
    assert not any(n.startswith(".qdesign-") for n in names)
    if "compare.json" in names:
        rec = (out / "compare.json").read_bytes()
        if rec == old["compare.json"]:  # not replaced: every file is the old one
            assert all((out / n).read_bytes() == old[n] for n in names), delay_s
        else:  # replaced last: every file of the set is there
            assert names >= set(old), delay_s


def _sweep_toml(f_hz, loop=""):
    import control as ct

    P3 = ct.tf([6.6], [7.5e-5, 0.076, 1.0])
    r = [complex(P3(2j * np.pi * x)) for x in f_hz]
    return PAPER_TOML + loop + ("[[measurements]]\nname = 'hi'\n" f"freq_hz = {f_hz}\n"
                                f"re = {[v.real for v in r]}\nim = {[v.imag for v in r]}\n")


def test_data_entirely_above_nyquist_are_refused_never_certified_at_0():
    """Issue #30: a measurement whose every point lies above the loop's Nyquist frequency
    reported rs:<name> = 0.0, certified, on no point; it is refused, naming why."""
    f = [600.0, 700.0, 800.0, 1000.0, 1500.0, 2000.0, 3000.0, 4000.0]
    with pytest.raises(qd.ProblemError, match=r"measurements \(hi\): every point \(600-4000 "
                                              r"Hz\) lies at or above the Nyquist frequency "
                                              r"500 Hz of dt = 0.001 s"):
        qd.problem_from_toml_text(_sweep_toml(f, "[loop]\ndt_s = 0.001\n"))
    # without [loop] the loop runs at the derived dt: the default design, in z, refuses it
    p = qd.problem_from_toml_text(_sweep_toml([x * 10 for x in f]))
    assert p.loop_dt_s * 6000 >= 1.0
    with pytest.raises(qd.ProblemError, match=r"every point \(6000-40000 Hz\) lies at or "
                                              r"above the Nyquist frequency 2500 Hz"):
        qd.design_socp(p)


_BENCH = Path(__file__).resolve().parents[1] / "experiments" / "problems" / "bench_sweep.csv"


def test_init_from_never_writes_over_a_figure_it_did_not_make(tmp_path):
    """Issue #30: init --from wrote <name>_measured.png over a file of the user's."""
    mine = tmp_path / "axis_measured.png"
    mine.write_bytes(b"the user's own figure")
    rc, _, err = run(["init", str(tmp_path / "axis.toml"), "--from", str(_BENCH)])
    assert rc == 2 and err.count("\n") == 1
    assert "axis_measured.png exists (init writes the measured-response figure there)" in err
    assert mine.read_bytes() == b"the user's own figure"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["axis_measured.png"]


def test_init_from_quotes_paths_and_names_in_toml(tmp_path):
    """Paths with an apostrophe or a double quote wrote TOML that did not load."""
    d = tmp_path / "it's \"here\""
    d.mkdir()
    sweep = d / "sweep 'a' \"b\".csv"
    sweep.write_bytes(_BENCH.read_bytes())
    target = d / 'ax"is.toml'
    rc, _, err = run(["init", str(target), "--from", str(sweep)])
    assert rc == 0, err
    p = qd.load_problem(target)
    assert p.name == 'ax"is' and p.measurements[0].source == str(sweep)


def test_two_concurrent_inits_into_one_target_give_one_success(tmp_path):
    """Two runs racing for one name: one writes the set, the other says the name is taken."""
    import subprocess
    import sys

    target = tmp_path / "race.toml"
    # (--no-figures: the race is for the target's name; a TOML and its figure published as
    # one set: test_publish_writes_one_set and test_fit's init tests)
    args = [sys.executable, "-m", "qdesign.cli", "init", str(target), "--from", str(_BENCH),
            "--no-figures"]
    procs = [subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    outs = [p.communicate(timeout=120) for p in procs]
    rcs = sorted(p.returncode for p in procs)
    assert rcs == [0, 2], outs
    err = next(e for (_, e), p in zip(outs, procs) if p.returncode == 2)
    assert "exists" in err and err.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["race.toml"]
    assert qd.load_problem(target).measurements


def _unstable_but_consistent(d):
    """The design record with Q replaced by an unstable filter, q and q_ss agreeing."""
    import control as ct

    from qdesign.core.lti import ss_to_dict

    Q = ct.ss(ct.tf([0.5, 0.0], [1.0, -1.2], 1e-3))
    d = copy.deepcopy(d)
    d["q_ss"] = ss_to_dict(Q)
    d["q"] = {"zeros": [[0.0, 0.0]], "poles": [[1.2, 0.0]], "gain": 0.5, "dt": 1e-3}
    return d


@pytest.mark.parametrize("edit, message", [
    # the state space scaled, its factors not: two descriptions of different filters
    (lambda d: _tamper(d, "q_ss.C", [[2 * c for c in d["q_ss"]["C"][0]]]),
     "q \\(factors\\) and q_ss \\(state space\\) describe different filters"),
    # the problem's dt or the DOB's delay changed after the design
    (lambda d: _tamper(d, "problem_data.loop.dt_s", 0.002),
     "problem_data does not match its problem_sha256"),
    (lambda d: _tamper(d, "problem_data.loop.dob_delay_samples", 3),
     "problem_data does not match its problem_sha256"),
    # Q's own dt changed (q and q_ss agree on the unit circle): not the loop it was made for
    (lambda d: _tamper(_tamper(d, "q.dt", 0.002), "q_ss.dt", 0.002),
     "designed in z at dt = 0.002 s, but its problem's loop runs at 0.001 s"),
    # an unstable Q still marked optimal
    (_unstable_but_consistent, "status optimal but its Q is unstable"),
])
def test_a_tampered_design_is_refused_by_export_compare_and_simulate(
        design_dict, tmp_path, edit, message):
    """Issue #30: design JSONs whose parts disagree were exported, compared and simulated
    (exit 0, files written); each is refused with one line, exit 2, nothing written."""
    import re

    src = tmp_path / "d.json"
    src.write_text(json.dumps(edit(design_dict)))
    with pytest.raises(qd.ProblemError, match=message):
        qd.Design.from_json(src)
    for args, outs in ((["export", str(src), "--out", str(tmp_path / "e")], [tmp_path / "e"]),
                       (["compare", "paper", "--design", f"mine={src}", "--out",
                         str(tmp_path / "c")], [tmp_path / "c"]),
                       (["simulate", "paper", "--design", str(src), "--json",
                         str(tmp_path / "s.json")], [tmp_path / "s.json"])):
        rc, _, err = run(args)
        assert rc == 2, (args, err)
        assert_contract(rc, err, outs)
        assert re.search(message, err), err



def _sweep_text(f, p, sep="\n"):
    return "freq_hz,re,im" + sep + "".join(
        f"{float(a)!r},{float(b.real)!r},{float(b.imag)!r}{sep}" for a, b in zip(f, p))


_F = np.logspace(0.0, 3.0, 40)
_P = 2.2 / (7.5e-5 * (2j * np.pi * _F) ** 2 + 0.076 * (2j * np.pi * _F) + 1.0)


@pytest.mark.parametrize("text, message", [
    # each ended in "internal error (ValueError: max() arg is an empty sequence)" or an SVD
    # error of LAPACK before (issue #30's malformed CSVs)
    (_sweep_text(_F, _P * 1e300), "|response| = 1.99e+300 at freq_hz[0] is outside the "
                                  "supported 1e-100 to 1e+100: state it in other units"),
    (_sweep_text(_F, _P * 1e-300), "is outside the supported 1e-100 to 1e+100"),
    (_sweep_text(np.r_[5e-324, _F[1:]], _P),
     "freq_hz[0] = 4.94066e-324 is below the supported 1e-09 Hz"),
    ("freq_hz,mag_db\n" + "".join(f"{a!r},{float(20 * np.log10(abs(b)))!r}\n"
                                  for a, b in zip(_F.tolist(), _P.tolist())),
     "a magnitude without a phase: the conditions need the complex response"),
])
def test_malformed_sweeps_get_their_one_line_error(tmp_path, text, message):
    sweep = tmp_path / "s.csv"
    sweep.write_text(text, newline="")
    rc, _, err = run(["init", str(tmp_path / "axis.toml"), "--from", str(sweep)])
    assert rc == 2 and message in err, err
    assert_contract(rc, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.csv"]


@pytest.mark.parametrize("case", ["cr_line_ends", "noiseless", "undamped"])
def test_sweeps_that_are_odd_but_valid_give_a_problem(tmp_path, case):
    """CR-only line ends (a csv error before), a noiseless sweep of a model (|Delta| ~ 1e-16:
    HiGHS read the cover's LP rows of 1e18 as infinite, "no weight covers"), an undamped
    resonance (every fit degenerate at order 1: max() of nothing)."""
    sep, p = "\n", _P
    if case == "cr_line_ends":
        sep = "\r"
    elif case == "undamped":
        w0 = 2 * np.pi * 101.3  # between the points
        p = w0 ** 2 / ((2j * np.pi * _F) ** 2 + w0 ** 2)
    sweep = tmp_path / "s.csv"
    sweep.write_text(_sweep_text(_F, p, sep), newline="")
    target = tmp_path / "axis.toml"
    rc, out, err = run(["init", str(target), "--from", str(sweep)])
    assert rc == 0, err
    prob = qd.load_problem(target)
    assert prob.measurements[0].freq_hz.size == _F.size
    text = target.read_text()
    if case == "undamped":  # poles on the axis are said, not called stable
        assert "marginally stable (2 pole(s) on the imaginary axis" in text
        poles = np.roots(np.ravel(prob.plant.den[0][0]))
        np.testing.assert_allclose(np.abs(poles), 2 * np.pi * 101.3, rtol=1e-6, atol=0)
    else:
        assert ", stable and minimum phase (" in text


def _init_gives_a_problem_or_one_line(d, sweep):
    """init --from on ``sweep`` into ``d``: a problem that loads, or one line and nothing."""
    rc, _, err = run(["init", str(d / "axis.toml"), "--from", str(sweep)])
    assert rc in (0, 2), err
    if rc == 2:
        assert_contract(rc, err)
        assert sorted(p.name for p in d.iterdir()) == [sweep.name]
    else:
        assert qd.load_problem(d / "axis.toml").measurements


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.floats(allow_nan=True, allow_infinity=True, width=64),
                          st.floats(allow_nan=True, allow_infinity=True, width=64),
                          st.floats(allow_nan=True, allow_infinity=True, width=64)),
                min_size=0, max_size=30),
       st.sampled_from(["\n", "\r", "\r\n"]), st.booleans())
def test_property_any_csv_gives_a_problem_or_one_line(tmp_path_factory, rows, sep, header):
    """Whatever numbers a CSV holds, init --from writes a problem or says why in one line
    (exit 2), never an internal error, and writes nothing when it refuses."""
    d = tmp_path_factory.mktemp("csv")
    text = ("freq_hz,re,im" + sep if header else "") + "".join(
        f"{a!r},{b!r},{c!r}{sep}" for a, b, c in rows)
    sweep = d / "s.csv"
    sweep.write_text(text, newline="")
    _init_gives_a_problem_or_one_line(d, sweep)



_ANY_SWEEP = (st.integers(8, 80), st.floats(-5.0, 6.0), st.floats(0.3, 5.0),
              st.lists(st.floats(-8.0, 10.0), min_size=1, max_size=5),
              st.lists(st.floats(-8.0, 10.0), max_size=3), st.floats(-100.0, 100.0),
              st.floats(0.0, 0.5), st.floats(0.0, 1e-3))


@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                               HealthCheck.function_scoped_fixture])
@given(*_ANY_SWEEP)
def test_property_any_sweep_gives_a_problem_or_one_line(tmp_path_factory, n, f0, decades,
                                                         poles, zeros, gain_db, noise, delay):
    """Sweeps of any stable model (poles and zeros at 1e-8 to 1e10 rad/s, any gain), measured
    over any band from 1e-5 Hz, with noise and a delay: init --from writes a problem that
    loads, or says why in one line and writes nothing.

    Three examples by default (each is a fit, about 1.5 s); ``-m slow`` runs forty."""
    _any_sweep_gives_a_problem_or_one_line(tmp_path_factory, n, f0, decades, poles, zeros,
                                           gain_db, noise, delay)


@pytest.mark.slow
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                HealthCheck.function_scoped_fixture])
@given(*_ANY_SWEEP)
def test_property_any_sweep_gives_a_problem_or_one_line_slow(tmp_path_factory, n, f0, decades,
                                                              poles, zeros, gain_db, noise,
                                                              delay):
    """The property above on forty examples (small sibling: the default run's three)."""
    _any_sweep_gives_a_problem_or_one_line(tmp_path_factory, n, f0, decades, poles, zeros,
                                           gain_db, noise, delay)


def _any_sweep_gives_a_problem_or_one_line(tmp_path_factory, n, f0, decades, poles, zeros,
                                           gain_db, noise, delay):
    d = tmp_path_factory.mktemp("sweep")
    f = np.logspace(f0, f0 + decades, n)
    s = 2j * np.pi * f
    p = 10 ** (gain_db / 20) * np.exp(-s * delay)
    for a in poles:
        p = p / (s / 10 ** a + 1)
    for a in zeros:
        p = p * (s / 10 ** a + 1)
    p = p * (1 + noise * np.random.default_rng(n).standard_normal(n))
    sweep = d / "s.csv"
    sweep.write_text(_sweep_text(f, p))
    _init_gives_a_problem_or_one_line(d, sweep)


def _library_calls():
    """Issue #30's library inputs, each with the one-line reason it must raise."""
    import dataclasses

    import control as ct

    from qdesign import fit, margins
    from qdesign.core.options import HinfOptions, SocpOptions
    from qdesign.problem.measurement import from_frd

    m = from_frd("m", ct.frd(_P, 2 * np.pi * _F))
    P = ct.tf([2.2], [7.5e-5, 0.076, 1.0])
    paper = qd.load_problem("paper")
    L = ct.ss(ct.tf([0.1], [1.0, -0.9], 1e-3))
    return [
        (lambda: fit.nominal(m, max_order=10 ** 6), "max_order must be an integer from 1 to 20"),
        (lambda: fit.nominal(m, band_hz=(100.0, 1.0)), "band_hz must be two increasing"),
        (lambda: fit.nominal(m, band_hz="low"), "band_hz must be two increasing"),
        (lambda: fit.cover(m, ct.c2d(P, 1e-3)), "P_n must be continuous (dt = 0)"),
        (lambda: fit.cover(m, "P"), "P_n must be a control.TransferFunction or StateSpace"),
        (lambda: fit.cover(m, P, plants=["hot"]), "plants[0] must be a control.Transfer"),
        (lambda: fit.suggest_weights("P", P), "P_n must be a control.TransferFunction"),
        (lambda: fit.suggest_weights(P, P, band_hz=(np.nan, 1.0)), "band_hz must be two"),
        (lambda: paper.with_measurements("abc"), "with_measurements takes Measurement objects"),
        (lambda: dataclasses.replace(m, margin=0.5), "margin must be a number from 1 to 100"),
        (lambda: dataclasses.replace(m, margin=float("nan")), "margin must be a number from 1"),
        (lambda: dataclasses.replace(m, condition="bogus"), "condition 'bogus' is not one of"),
        (lambda: margins.disk_alpha("x"), "loop values must be an array of numbers"),
        (lambda: margins.disk_gain_phase(float("nan")), "a disk margin is a number >= 0"),
        (lambda: margins.disk_gain_phase(-1.0), "a disk margin is a number >= 0"),
        (lambda: margins.margins_of_system("L"), "L must be a discrete control.TransferFunction"),
        (lambda: margins.margins_of_system(L, np.array([])), "at least 2 points"),
        (lambda: margins.margins_on_points(np.ones(5), np.arange(1.0, 6.0), 0.0),
         "the sample time T must be a positive number"),
        (lambda: margins.margins_on_points(np.ones(5), np.ones(3), 1e-3), "of one length"),
        (lambda: margins.model_grid(float("nan")), "the sample time T must be a positive"),
        (lambda: margins.loop_margins(paper, "C"), "controller must be a qdesign.sim.controllers"),
        (lambda: margins.sampled_open_loop(paper, None), "controller must be a qdesign.sim"),
        (lambda: qd.design_socp(paper, options=HinfOptions()),
         "options must be a qdesign.core.options.SocpOptions, got a HinfOptions"),
        (lambda: qd.design_hinf(paper, options=SocpOptions()),
         "options must be a qdesign.core.options.HinfOptions, got a SocpOptions"),
    ]


@pytest.mark.parametrize("case", range(24))
def test_library_inputs_raise_their_typed_one_line_error(case):
    """Issue #30: each raised a numpy, scipy or control internal (or returned) before."""
    calls = _library_calls()
    assert len(calls) == 24
    call, message = calls[case]
    with pytest.raises(qd.ProblemError) as info:
        call()
    assert message in str(info.value) and "\n" not in str(info.value)


def test_a_signal_inside_a_weakref_callback_still_ends_the_run_with_one_line():
    """A SIGTERM whose handler raises inside a weakref callback (matplotlib's transforms drop
    their children so while a figure is drawn) had its exception printed with a traceback and
    ignored, and the run went on; the CLI sends it again from outside the callback."""
    import subprocess
    import sys

    code = (
        "import os, signal, sys, weakref\n"
        "from qdesign import cli\n"
        "class Obj: pass\n"
        "def cb(ref):\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    for _ in range(1000): pass\n"
        "def fake(args):\n"
        "    o = Obj(); r = weakref.ref(o, cb); del o\n"
        "    for _ in range(10**7): pass\n"
        "    print('went on', flush=True)\n"
        "    return 0\n"
        "cli.COMMANDS['bound'] = fake\n"
        "sys.exit(cli.main(['bound', 'paper']))\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 143 and p.stdout == ""
    assert p.stderr == ("qdesign: terminated (SIGTERM); nothing of this run's outputs is left "
                        "half-written\n")
