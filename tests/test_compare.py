import csv
import json

import control as ct
import numpy as np
import pytest
from reference_cases import PAPER_HINF_LIMIT, PAPER_TOML

import qdesign as qd
from qdesign import comparison as cmp
from qdesign import sim
from qdesign.cli import CSV_COLUMNS, main


@pytest.fixture(scope="module")
def result(paper):
    return qd.compare(paper, simulate=False, mc_samples=20)


def test_rows_and_certified_costs(paper, result):
    methods = [r["method"] for r in result.rows]
    assert methods == list(cmp.VARIANTS)
    by = {r["method"]: r for r in result.rows}
    for m in ("hinf", "socp", "socp-eq35+eq31", "socp-q0"):
        np.testing.assert_allclose(by[m]["verified_gamma"], PAPER_HINF_LIMIT, rtol=2e-3, atol=0)
        # the row's costs are the certificate of the design's Q, recomputed here
        certs = qd.certify(paper, result.designs[m].Q)
        for k in ("eq27", "eq29", "eq30", "eq34", "eq35"):
            np.testing.assert_allclose(by[m]["constraints"][k], certs[k].norm, rtol=1e-9, atol=0)
        np.testing.assert_allclose(by[m]["rs_margin"], 1 / certs["eq30"].norm, rtol=1e-12, atol=0)
    assert by["socp-eq35+eq31"]["constraints"]["eq30"] <= 1 + 1e-3
    np.testing.assert_allclose(float(ct.dcgain(result.designs["socp-q0"].Q)), 1.0, rtol=0,
                               atol=1e-6)


def test_linear_rejection_has_the_known_answer(paper, result):
    # in the nominal continuous loop, S_clo = (1 - Q)/(1 + L): eq. (24)
    d = result.designs["hinf"]
    row = next(r for r in result.rows if r["method"] == "hinf")
    for f in ("0.5", "3", "10"):
        w = 2 * np.pi * float(f)
        q = qd.lti.freqresp(d.Q, np.array([w]))[0]
        lw = qd.lti.freqresp(paper.L, np.array([w]))[0]
        np.testing.assert_allclose(row["s_clo_db"][f], 20 * np.log10(abs((1 - q) / (1 + lw))),
                                   rtol=0, atol=1e-9)
    np.testing.assert_allclose(result.baseline["s_db"]["3"],
                               20 * np.log10(abs(1 / (1 + qd.lti.freqresp(
                                   paper.L, np.array([2 * np.pi * 3.0]))[0]))),
                               rtol=0, atol=1e-9)


def test_monte_carlo_without_spread_is_the_nominal_loop(paper, monkeypatch):
    P = sim.GimbalParams()
    monkeypatch.setattr(cmp, "MONTE_CARLO", {"gain": (1.0, 1.0), "tau_mech": (1.0, 1.0),
                                             "tau_elec": (1.0, 1.0),
                                             "extra_delay_samples": (3, 3)})
    c = sim.make_controller("zero-type", paper, P.sample_time_s)
    mc = cmp.monte_carlo(paper, c, P.with_(drive="simple"), n=3)
    assert mc["fraction_stable"] == 1.0
    # the drive="simple" axis is exactly G_v, so the nominal prediction is the known answer
    ref = sim.predicted_rate_response(P.with_(drive="simple").linear(), c, cmp.COMPARE_FREQS_HZ)
    for f, v in zip(("0.5", "3", "10"), 20 * np.log10(np.abs(ref))):
        np.testing.assert_allclose(mc["worst_suppression_db"][f], v, rtol=0, atol=0.05)


def test_monte_carlo_counts_unstable_loops(paper, monkeypatch):
    # 30 samples of delay destabilise every loop
    monkeypatch.setattr(cmp, "MONTE_CARLO", {"gain": (1.0, 1.0), "tau_mech": (1.0, 1.0),
                                             "tau_elec": (1.0, 1.0),
                                             "extra_delay_samples": (30, 30)})
    c = sim.make_controller("zero-type", paper, 1e-3)
    assert cmp.monte_carlo(paper, c, sim.GimbalParams(), n=2)["fraction_stable"] == 0.0


def test_noise_measures(paper, result):
    row = next(r for r in result.rows if r["method"] == "hinf")
    q500 = 20 * np.log10(abs(qd.lti.freqresp(result.designs["hinf"].Q,
                                              np.array([2 * np.pi * 500.0]))[0]))
    np.testing.assert_allclose(row["noise"]["q_gain_db_at_hz"]["500"], q500, rtol=0, atol=1e-9)
    assert 0 < row["noise"]["noise_rms_gain"] < 10


def test_cli_compare_writes_everything(tmp_path, capsys):
    out = tmp_path / "cmp"
    rc = main(["compare", "paper", "--out", str(out), "--mc-samples", "5"])
    assert rc == 0
    data = json.loads((out / "compare.json").read_text())
    assert data["problem"] == "paper"
    row = data["rows"][0]
    for key in ("method", "verified_gamma", "constraints", "rs_margin", "suppression_db",
                "order", "solve_time_s"):
        assert key in row
    assert set(row["constraints"]) == {"eq27", "eq29", "eq30", "eq34", "eq35"}
    assert set(row["suppression_db"]) == {"0.5", "3", "10"}
    with open(out / "compare.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == CSV_COLUMNS and len(rows) == len(data["rows"])
    for name in ("q_bounds.png", "s_clo.png", "open_loop.png", "time_responses.png"):
        assert (out / name).stat().st_size > 20_000
    captured = capsys.readouterr()
    assert "hinf" in captured.out and "[1/5]" in captured.err  # table and progress


def test_cli_compare_bad_input(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["compare", "paper", "--out", str(f)]) == 2
    assert "exists and is not a directory" in capsys.readouterr().err
    p = tmp_path / "noctl.toml"
    p.write_text(PAPER_TOML.replace("[controller]\nnum = [6.072, 157.3, 550.0]\n"
                                    "den = [2.08, 2.9, 1.0]\n", ""))
    out = tmp_path / "o"
    assert main(["compare", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "needs the problem's [controller]" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.slow
def test_repro_report_holds_every_number(tmp_path):
    assert main(["repro", "--out", str(tmp_path)]) == 0
    text = (tmp_path / "REPORT.md").read_text()
    for needle in ("10.2 dB", "54.3 deg", "14.3 Hz", "20 Hz", "50/(0.5s+1)", "7.433e04",
                   "59.46", "4.0451e06", "1.658e04", "-25 dB", "-11 dB"):
        assert needle in text, needle
    assert text.count("| differs |") >= 5
