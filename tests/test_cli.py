import json
import subprocess
import sys

import pytest
from reference_cases import PAPER_TOML

from qdesign.cli import main


def test_design_writes_contract(tmp_path, capsys):
    out = tmp_path / "sub" / "d.json"
    rc = main(["design", "paper", "--method", "hinf", "--json", str(out), "--plot",
               str(tmp_path / "figs")])
    assert rc == 0
    data = json.loads(out.read_text())
    assert data["method"] == "hinf" and data["status"] == "optimal" and data["stable"] is True
    assert (tmp_path / "figs" / "q_bounds.png").stat().st_size > 10_000
    assert "verified gamma" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [
    (["design", "nope.toml"], "no problem file at nope.toml"),
    (["design", "paper", "--method", "foo"], "invalid choice: 'foo'"),
    (["design", "paper", "--rho", "-1"], "must be a positive finite number"),
    (["design", "paper", "--rho", "nan"], "must be a positive finite number"),
    (["design", "paper", "--order", "0"], "must be at least 1"),
    (["design", "paper", "--order", "1"], "below the plant's relative degree 2"),
    (["design"], "the following arguments are required: problem"),
])
def test_bad_input_exit_2_one_line(tmp_path, capsys, args, message):
    out = tmp_path / "o.json"
    rc = None
    try:
        rc = main([*args, "--json", str(out)] if len(args) > 1 else args)
    except SystemExit as exc:
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def test_bad_problem_file_via_subprocess(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(PAPER_TOML.replace("den = [7.5e-5, 0.076, 1.0]", "den = [nan, 1.0]"))
    out = tmp_path / "o.json"
    cmd = [sys.executable, "-m", "qdesign.cli", "design", str(bad), "--json", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip() == "qdesign: error: plant.den[0] is nan: NaN and inf are not allowed"
    assert not out.exists() and r.stdout == ""
