"""Which filter to ship (issue #29, item 5): the lowest order within 1% / 5% of the default,
as the filters run, from the rows' certified numbers only."""

import json
from pathlib import Path

import pytest

import qdesign as qd
from qdesign.harness.report import compare_report
from qdesign.harness.shippable import describe, recommend, running_gamma

# the paper's comparison a test reads (conftest's paper_comparison) is made once
pytestmark = pytest.mark.xdist_group("paper_comparison")


def _row(method, gamma, order, *, status="optimal", spec="met", mc=1.0, dt=0.001,
         implemented=None, objective=("eq35",), stable=True):
    return {"method": method, "status": status, "spec": spec, "verified_gamma": gamma,
            "order": order, "monte_carlo": {"fraction_stable": mc}, "dt_s": dt,
            "implemented": implemented, "objective": list(objective),
            "sampled_loop": {"stable": stable}}


def test_the_lowest_order_within_the_tolerance_is_shipped():
    rows = [_row("socp", 1.000, 34), _row("socp-order-6", 1.004, 4),
            _row("low2", 1.03, 2), _row("low1", 1.2, 1)]
    rec = recommend(rows)
    assert rec["method"] == "socp-order-6"
    assert [p["method"] for p in rec["picks"]] == ["socp-order-6", "low2"]
    assert rec["picks"][0]["sections"] == 2 and abs(rec["picks"][0]["excess"] - 0.004) < 1e-12
    assert rec["default"]["sections"] == 17
    text = describe(rec)
    assert text.startswith("ship socp-order-6: order 4") and "within 5%: low2" in text


def test_what_is_worse_where_it_counts_is_never_shipped():
    rows = [_row("socp", 1.0, 34),
            _row("violates", 1.0, 2, status="constraint_violated"),
            _row("worse-spec", 1.0, 2, spec="no_margin"),
            _row("fewer-stable", 1.0, 2, mc=0.9),
            _row("unstable-loop", 1.0, 2, stable=False),
            _row("other-objective", 0.5, 2, objective=("eq27",))]
    rec = recommend(rows)
    assert rec["method"] == "socp"  # none of the low ones qualifies: the default itself


def test_a_continuous_q_is_judged_as_it_runs_sampled():
    # hinf's continuous gamma 0.95 is not what its sampled filter gets (1.08 certified)
    rows = [_row("socp", 1.0, 34), _row("hinf", 0.95, 2, dt=None,
                                        implemented={"costs": {"eq35": 1.08}})]
    assert running_gamma(rows[1]) == 1.08
    rec = recommend(rows)
    assert [p["method"] for p in rec["picks"]] == ["socp", "socp"]
    assert recommend([_row("hinf", 1.0, 2)]) is None  # no default row: nothing to say


def test_report_recommends_from_the_rows(paper_comparison):
    data = paper_comparison.to_dict()
    rec = recommend(data["rows"])
    assert data["recommendation"] == rec
    text = compare_report(data)
    assert "## Which filter to ship" in text
    assert f"**Ship `{rec['method']}`**" in text
    # on the paper at 1 kHz the order-6 design in z is within 1% of the default (5.3653 vs
    # 5.3665, both certified)
    assert rec["method"] == "socp-order-6"
    row = next(r for r in data["rows"] if r["method"] == "socp-order-6")
    assert row["order"] <= 6 + qd.load_problem("paper").loop.dob_delay + 1
    # the command the page gives designs that very Q again (same process: same numbers)
    cmd = "qdesign design P --max-order 6 --search quick --json D.json"
    assert row["route"] == "socp" and row["options"] == {"max_order": 6, "search": "quick"}
    assert f"`{cmd}`" in text
    again = qd.design_low_order(qd.load_problem("paper"), 6, search="quick")
    assert again.info["low_order"]["search"] == "quick"
    assert abs(again.verified_gamma - row["verified_gamma"]) <= 1e-9 * row["verified_gamma"]
    assert again.order == row["order"]


def test_a_bad_search_is_refused(paper, capsys):
    from qdesign.cli import main

    with pytest.raises(qd.ProblemError, match="search must be one of full, quick, got 'fast'"):
        qd.design_low_order(paper, 4, search="fast")
    assert main(["design", "paper", "--search", "quick"]) == 2
    assert "--search applies to the low-order search: give --max-order K" in \
        capsys.readouterr().err


@pytest.mark.slow  # a whole compare of the measured axis (15 s); the paper's is in the default run
def test_on_a_measured_axis_compare_ships_three_biquads(tmp_path, capsys):
    from qdesign.cli import main

    problem = Path(__file__).resolve().parents[1] / "experiments" / "problems" / \
        "measured_axis.toml"
    assert main(["compare", str(problem), "--out", str(tmp_path), "--no-sim"]) == 0
    out = capsys.readouterr().out
    assert "ship socp-order-6: order" in out
    report = (tmp_path / "report.md").read_text()
    assert "**Ship `socp-order-6`**" in report
    rec = json.loads((tmp_path / "compare.json").read_text())["recommendation"]
    assert rec["picks"][0]["excess"] < 0.01 and rec["picks"][0]["order"] <= 8
