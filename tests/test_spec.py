"""Issue #29: a verdict beside the status, saying whether the problem's spec is met."""

import dataclasses
import json
from pathlib import Path

import pytest

import qdesign as qd
from qdesign import spec

PROBLEMS = Path(__file__).resolve().parents[1] / "experiments" / "problems"

# with test_compare and test_report: the paper comparison (conftest) is made once
pytestmark = pytest.mark.xdist_group("paper_comparison")


@pytest.fixture(scope="module")
def measured():
    """The measured axis: its default design holds rs:cw at 0.999999 (no margin of its own)."""
    p = qd.load_problem(PROBLEMS / "measured_axis.toml")
    return p, qd.design_socp(p)


def test_every_requirement_below_one_is_met():
    d = qd.design_socp(qd.load_problem(PROBLEMS / "belt_axis_rd3.toml"))
    assert d.status == qd.result.OPTIMAL
    v = d.spec
    assert v["verdict"] == spec.MET
    assert all(d.constraints[k] <= 1.0 for k in ("eq35", "eq29", "eq34"))
    (worst, value), = v["worst"].items()
    assert value == max(d.constraints[k] for k in ("eq35", "eq29", "eq34"))
    assert f"{worst} = {value:.4g}" in v["reason"]


def test_a_condition_at_one_is_met_with_no_margin(measured):
    p, d = measured
    assert d.status == qd.result.OPTIMAL  # the solver did its job ...
    v = d.spec  # ... and the verdict says the certificate has nothing to spare
    assert v["verdict"] == spec.NO_MARGIN
    assert set(v["worst"]) == {"rs:cw"} and d.constraints["rs:cw"] >= 1 - spec.NO_MARGIN_RTOL
    assert "give the entry a margin" in v["reason"]
    assert str(d).splitlines()[1].startswith("  spec: no_margin: met with no margin left")


def test_a_margin_asked_for_is_not_no_margin(measured, write_problem):
    # with margin = 1.25 on cw the condition is 1.25 |Delta Q| <= 1: met at 1 with its margin
    text = (PROBLEMS / "measured_axis.toml").read_text().replace(
        'file = "sweep_cw.csv"\n', 'file = "sweep_cw.csv"\nmargin = 1.25\n')
    path = write_problem(text)
    for name in ("sweep_cw.csv", "sweep_ccw.csv"):
        (path.parent / name).write_bytes((PROBLEMS / name).read_bytes())
    p = qd.load_problem(path)
    assert spec.condition_margins(p.data)["rs:cw"] == 1.25
    d = qd.design_socp(p)
    assert d.status == qd.result.OPTIMAL and d.constraints["rs:cw"] <= 1.0
    assert d.spec["verdict"] == spec.MET, d.spec


def test_weights_no_q_can_meet_are_not_met_with_the_bound(paper):
    d = qd.design_socp(paper, continuous=True)
    assert d.status == qd.result.OPTIMAL
    v = d.spec
    assert v["verdict"] == spec.NOT_MET
    assert set(v["worst"]) == {"eq35", "eq29", "eq34"} & {k for k in d.constraints
                                                          if d.constraints[k] > 1}
    assert f"eq35 = {d.constraints['eq35']:.4g} > 1" in v["reason"]
    assert "W_PD asks for more rejection" in v["reason"]
    assert d.gamma_lower_bound > 1 and "no Q can meet eq35" in v["reason"]


def test_an_unstable_loop_a_grid_value_and_no_q(measured):
    _, d = measured
    unstable = dataclasses.replace(d, status=qd.result.LOOP_UNSTABLE,
                                   info={**d.info, "sampled_loop": {"spectral_radius": 1.25}})
    assert unstable.spec["verdict"] == spec.NOT_MET
    assert "sampled loop is unstable" in unstable.spec["reason"] and "1.25" in \
        unstable.spec["reason"]
    certs = {k: {**c, "method": "grid"} for k, c in d.info["certificates"].items()}
    grid = dataclasses.replace(d, status=qd.result.UNCERTIFIED, certified=False,
                               info={**d.info, "certificates": certs})
    assert grid.spec["verdict"] == spec.NOT_CERTIFIED and "grid values" in grid.spec["reason"]
    none = dataclasses.replace(d, status=qd.result.INFEASIBLE, Q=None,
                               info={"status_reason": "eq29 <= 1 is infeasible"})
    assert none.spec == {"verdict": spec.NO_Q, "worst": {},
                         "reason": "no admissible Q (infeasible: eq29 <= 1 is infeasible)"}


def test_the_json_carries_the_verdict_and_reading_it_back_recomputes_it(measured, tmp_path):
    _, d = measured
    data = d.to_dict()
    assert data["spec"] == d.spec
    data["spec"] = {"verdict": "met", "reason": "typed", "worst": {}}  # tampered
    path = tmp_path / "d.json"
    path.write_text(json.dumps(data))
    back = qd.Design.from_json(path)
    assert back.spec["verdict"] == spec.NO_MARGIN


def test_compare_shows_the_verdict_in_its_table_csv_and_report(paper_comparison, tmp_path):
    from qdesign.harness.comparison import csv_columns, csv_rows
    from qdesign.harness.report import compare_report

    res = paper_comparison
    for r in res.rows:
        d = res.designs[r["method"]]
        assert r["spec"] == d.spec["verdict"] and r["spec_reason"] == d.spec["reason"]
    lines = res.table().splitlines()
    assert lines[1].split()[:3] == ["method", "status", "spec"]
    for r in res.rows:
        row = next(ln for ln in lines if ln.split()[:1] == [r["method"]])
        assert row.split()[1:3] == [r["status"], r["spec"]]
    assert "spec" in csv_columns(res)
    assert [c["spec"] for c in csv_rows(res)] == [r["spec"] for r in res.rows]
    md = compare_report(json.loads(json.dumps(res.to_dict())))
    assert "## Is the spec met?" in md
    for r in res.rows:
        assert f"- `{r['method']}`: **{r['spec']}**: {r['spec_reason']}" in md
