"""The command line's contract: one line, exit 2 (bad input) or 1 (a failed run), no traceback,
nothing written; and what a successful run writes (issue #8)."""

import contextlib
import io
import json
import os
import re
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference_cases import PAPER_TOML

from qdesign.cli import main


def run(argv):
    """``main(argv)`` with stdout and stderr captured: ``(rc, out, err)``."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def assert_contract(rc, err, written=()):
    """A failed run: one line on stderr, no traceback, none of ``written`` on disk."""
    assert rc in (1, 2), rc
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and lines[0].startswith("qdesign: ")
    for path in written:
        assert not Path(path).exists(), path


def test_design_writes_contract(tmp_path):
    out = tmp_path / "sub" / "d.json"
    rc, text, _ = run(["design", "paper", "--method", "hinf", "--json", str(out), "--plot",
                       str(tmp_path / "figs")])
    assert rc == 0
    data = json.loads(out.read_text())
    assert data["method"] == "hinf" and data["status"] == "optimal" and data["stable"] is True
    assert data["certified"] is True and data["constraint_methods"]["eq35"] == "exact"
    assert data["problem_data"]["name"] == "paper" and data["gap"] > 0
    assert (tmp_path / "figs" / "q_bounds.png").stat().st_size > 10_000
    assert "verified gamma (certified)" in text
    # Q in factored form, the README's: gain / ((s + p1)(s + p2)...), its dominant pole the
    # paper's (59.46 rad/s; the fast poles' digits are not asserted: they lie decades above
    # the band, where the cost does not see them)
    assert re.search(r"Q = [0-9.]+e\+[0-9]+ / \(\(s \+ 59\.46[0-9]*\) \(s \+ [0-9.e+]+\)", text)


def test_outputs_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        out = tmp_path / "d.json"
        assert run(["design", "paper", "--json", str(out)])[0] == 0
        assert stat.S_IMODE(out.stat().st_mode) == 0o644
        os.umask(0o077)
        out2 = tmp_path / "d2.json"
        assert run(["design", "paper", "--json", str(out2)])[0] == 0
        assert stat.S_IMODE(out2.stat().st_mode) == 0o600
    finally:
        os.umask(old)


def _paper_with(table, body):
    """PAPER_TOML with the body of ``[table]`` replaced."""
    out, skip = [], False
    for line in PAPER_TOML.splitlines():
        if line.startswith("["):
            skip = line.strip() == f"[{table}]"
            out.append(line)
            if skip:
                out.append(body)
            continue
        if not skip:
            out.append(line)
    return "\n".join(out) + "\n"


HOSTILE_FILES = {
    "binary": b"\x00\x01\x02\xff\xfe",
    "latin1": "# caf\u00e9 au lait\n".encode("latin-1") + PAPER_TOML.encode(),
    "utf16": PAPER_TOML.encode("utf-16"),
    "bool_coefficient": _paper_with("plant", "num = [true]\nden = [1.0, 1.0]").encode(),
    "string_coefficient": _paper_with("plant", "num = ['2.2']\nden = [1.0, 1.0]").encode(),
    "nested_list": _paper_with("plant", "num = [[2.2]]\nden = [1.0, 1.0]").encode(),
    "scalar": _paper_with("plant", "num = 2.2\nden = [1.0, 1.0]").encode(),
    "overflow": _paper_with("plant", "num = [2.2]\nden = [1e308, 1.0]").encode().replace(
        b"1e308", b"1e309"),
    "subnormal": _paper_with("plant", "num = [2.2]\nden = [1e-320, 1.0, 1.0]").encode(),
    "huge_degree": _paper_with("plant", "num = [1.0]\nden = [" + ", ".join(["1.0"] * 401)
                               + "]").encode(),
    "relative_degree_400": _paper_with("plant", "num = [1.0]\nden = [" +
                                       ", ".join(["1.0"] * 401) + "]").encode(),
    "not_toml": b"[plant\nnum = 1",
    "empty": b"",
}


@pytest.mark.parametrize("name", sorted(HOSTILE_FILES))
@pytest.mark.parametrize("command", ["design", "compare", "simulate", "bound"])
def test_hostile_problem_files(tmp_path, name, command):
    path = tmp_path / "p.toml"
    path.write_bytes(HOSTILE_FILES[name])
    out = tmp_path / "o"
    argv = [command, str(path)] + (["--out", str(out)] if command == "compare" else
                                   ["--json", str(out)])
    rc, _, err = run(argv)
    assert rc == 2
    assert_contract(rc, err, [out])


def test_unreadable_problem_file(unreadable_problem):
    path, message = unreadable_problem
    rc, _, err = run(["design", str(path)])
    assert_contract(rc, err)
    assert rc == 2 and message in err


@pytest.mark.parametrize("argv, message", [
    (["design", "nope.toml"], "no problem file at nope.toml"),
    (["design", "paper", "--method", "foo"], "invalid choice: 'foo'"),
    (["design", "paper", "--rho", "-1"], "must be a finite number in (0, 1e+12]"),
    (["design", "paper", "--rho", "nan"], "must be a finite number"),
    (["design", "paper", "--order", "0"], "must be at least 1"),
    (["design", "paper", "--order", "100000"], "must lie in [1, 256]"),
    (["design", "paper", "--order", "1024"], "must lie in [1, 256]"),
    (["design", "paper", "--method", "hinf", "--order", "1"],
     "below the plant's relative degree 2"),
    (["design", "paper", "--grid-points", "0"], "must lie in [8, 200000]"),
    (["design", "paper", "--method", "hinf", "--dt", "0.001"],
     "--dt does not apply to --method hinf"),
    (["design", "paper", "--method", "socp", "--rho", "1"], "--rho does not apply"),
    (["design", "paper", "--method", "socp", "--hard", "eq99"], "invalid choice: 'eq99'"),
    (["design"], "the following arguments are required: problem"),
    (["simulate", "paper", "--freq-hz", "1e-9"], "would need a simulation of years"),
    (["simulate", "paper", "--friction", "magic"], "invalid choice: 'magic'"),
    (["compare", "paper", "--mc-samples", "0"], "must be at least 1"),
    (["export", "nope.json", "--dt", "0.001", "--out", "x"], "does not exist"),
    (["export", "nope.json", "--dt", "-1", "--out", "x"], "a sample time in seconds"),
    (["bound", "paper", "--rtol", "2"], "rtol must be positive and finite and at most 0.1"),
])
def test_bad_arguments_exit_2_one_line(tmp_path, argv, message):
    out = tmp_path / "o.json"
    full = [*argv, "--json", str(out)] if argv[0] in ("design", "simulate") and len(argv) > 1 \
        else argv
    rc, _, err = run(full)
    assert rc == 2 and message in err
    assert_contract(rc, err, [out])


@pytest.mark.parametrize("argv_tail", [
    ["--json", "/proc/x.json"],
    ["--json", "FILE/below/d.json"],
    ["--plot", "/proc/figs"],
    ["--json", "OK.json", "--plot", "/proc/figs"],
])
def test_unwritable_outputs_are_refused_before_any_work(tmp_path, argv_tail):
    (tmp_path / "FILE").write_text("x")
    tail = [a.replace("FILE", str(tmp_path / "FILE")).replace("OK.json", str(tmp_path / "ok.json"))
            for a in argv_tail]
    rc, out, err = run(["design", "paper", *tail])
    assert rc == 2 and out == ""  # refused before the design ran
    assert_contract(rc, err, [tmp_path / "ok.json"])


def test_compare_out_below_a_file(tmp_path):
    (tmp_path / "f").write_text("x")
    rc, out, err = run(["compare", "paper", "--out", str(tmp_path / "f" / "sub")])
    assert rc == 2 and out == "" and "is not a directory" in err
    assert_contract(rc, err)


def test_subprocess_one_line_no_warnings(tmp_path):
    # a W_T the hinf route must re-weight: slycot warns on the way; none of it may print
    bad = tmp_path / "wt.toml"
    bad.write_text(PAPER_TOML + "[weights.W_T]\nnum = [2.0, 10.0]\nden = [0.002, 1.0]\n")
    r = subprocess.run([sys.executable, "-m", "qdesign.cli", "design", str(bad), "--method",
                        "hinf"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stderr == ""
    assert "Warning" not in r.stdout
    nan = tmp_path / "nan.toml"
    nan.write_text(_paper_with("plant", "num = [2.2]\nden = [nan, 1.0]"))
    out = tmp_path / "o.json"
    r = subprocess.run([sys.executable, "-m", "qdesign.cli", "design", str(nan), "--json",
                        str(out)], capture_output=True, text=True)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip() == "qdesign: error: plant.den[0] is nan: NaN and inf are not allowed"
    assert not out.exists()


def test_help_does_not_import_the_numerical_stack():
    code = ("import sys, contextlib, io\nfrom qdesign.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n    rc = main(['--help'])\n"
            "mods = [m for m in ('numpy', 'scipy', 'control', 'cvxpy', 'matplotlib') "
            "if m in sys.modules]\nprint(rc, mods)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.stdout.strip() == "0 ['numpy']" or r.stdout.strip() == "0 []", r.stdout
    code = code.replace("['--help']", "['design', 'paper', '--order', '0']")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert "control" not in r.stdout and "scipy" not in r.stdout


def test_init_writes_a_template_that_designs(tmp_path):
    path = tmp_path / "my_axis.toml"
    rc, text, _ = run(["init", str(path)])
    assert rc == 0 and path.exists()
    for method in ("hinf", "socp"):
        rc, text, err = run(["design", str(path), "--method", method])
        assert rc == 0, err
        assert "optimal" in text
    rc, _, err = run(["init", str(path)])
    assert rc == 2 and "exists; pass --force" in err
    assert run(["init", str(path), "--force"])[0] == 0


def test_bound_command(tmp_path):
    out = tmp_path / "b.json"
    rc, text, _ = run(["bound", "paper", "--json", str(out)])
    assert rc == 0 and "certified" in text
    data = json.loads(out.read_text())
    assert data["certified"] and data["relative_width"] < 1e-9


# --- property tests: generated problem files and argument lists ---------------------------

VALUES = st.one_of(
    st.booleans(), st.text(max_size=5), st.integers(-10**400, 10**400),
    st.floats(allow_nan=True, allow_infinity=True), st.lists(st.floats(), max_size=3),
    st.lists(st.lists(st.integers(), max_size=2), max_size=2),
    st.just([1.0, 1.0]), st.just([1.0]), st.just([0.0]), st.just([]),
    st.just([1e-320, 1.0]), st.just([5.0, 300.0]), st.just([1.0, -3.0]),
)
KEYS = st.sampled_from(["plant", "controller", "weights", "pseudo_plant", "open_loop", "loop",
                        "plants", "measurements", "monte_carlo", "disturbance", "pod", "design",
                        "name", "junk"])


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, float):
        return {float("inf"): "inf", float("-inf"): "-inf"}.get(v, "nan" if v != v else repr(v))
    if isinstance(v, int):
        return str(v)
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


@st.composite
def problem_files(draw):
    """Mostly the paper with one table or value broken, sometimes something else entirely."""
    kind = draw(st.sampled_from(["replace", "append", "raw"]))
    if kind == "raw":
        return draw(st.binary(max_size=60))
    if kind == "append":
        key = draw(KEYS)
        body = "\n".join(f"{k} = {_toml_value(draw(VALUES))}"
                         for k in draw(st.lists(st.sampled_from(
                             ["num", "den", "name", "dt_s", "model", "samples", "freq_hz",
                              "gain", "at", "x"]), min_size=1, max_size=3, unique=True)))
        return (PAPER_TOML + f"[{key}]\n{body}\n").encode("utf-8", "replace")
    table = draw(st.sampled_from(["plant", "controller", "weights.W_PD", "weights.W_MD",
                                  "pseudo_plant"]))
    num, den = draw(VALUES), draw(VALUES)
    return _paper_with(table, f"num = {_toml_value(num)}\nden = {_toml_value(den)}").encode(
        "utf-8", "replace")


def _problem_file_keeps_the_contract(content):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "p.toml"
        path.write_bytes(content)
        out = Path(d) / "o.json"
        rc, _, err = run(["design", str(path), "--method", "socp", "--order", "4",
                          "--grid-points", "40", "--json", str(out)])
        if rc == 0:
            json.loads(out.read_text())
        else:
            assert_contract(rc, err, [out])


# each example designs (0.2 s): 60 by default, 300 with the slow cases
_FILES = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                    HealthCheck.data_too_large])


@settings(max_examples=60, **_FILES)
@given(problem_files())
def test_property_problem_files_keep_the_contract(content):
    _problem_file_keeps_the_contract(content)


@pytest.mark.slow
@settings(max_examples=300, **_FILES)
@given(problem_files())
def test_property_problem_files_keep_the_contract_at_length(content):
    _problem_file_keeps_the_contract(content)


ARGS = st.lists(st.sampled_from([
    "--method", "hinf", "socp", "nehari", "fir", "--basis", "--order", "0", "-3", "2.5",
    "100000", "--dt", "0", "1e-12", "abc", "--rho", "inf", "--grid-points", "7", "--hard",
    "eq29", "eq99", "--q0", "--formulation", "closed_loop", "bogus", "--max-order", "99",
    "--gap", "-1", "--timeout-s", "nan", "--plot", "/proc/x", "--freq-hz", "--seed",
    "--no-figures", "--no-sim",
]), max_size=6)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(["design", "simulate", "compare", "bound", "export", "init"]), ARGS)
def test_property_arguments_keep_the_contract(command, args):
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "o.json"
        argv = [command, "paper" if command not in ("export", "init") else str(Path(d) / "x"),
                *args, "--json", str(out), "--order", "0"]
        rc, _, err = run(argv)  # --order 0 makes every argument list invalid: no design runs
        assert rc == 2
        assert_contract(rc, err, [out])


def test_the_cli_order_limit_is_the_routes():
    from qdesign import cli, socp

    assert cli.MAX_ORDER_ARG == max(socp.max_order(b) for b in socp.BASES)


def test_the_default_route_line_says_where_q_is_designed():
    rc, out, _ = run(["design", "paper", "--continuous", "--order", "8"])
    first = out.splitlines()[0]
    assert rc == 0 and "designs Q in s (--continuous)" in first and "Q_d in z" not in first
    rc, out, _ = run(["design", "paper", "--order", "8"])
    assert rc == 0 and "designs Q_d in z at the problem's sample time" in out
