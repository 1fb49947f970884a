"""Saved designs judged exactly, compare.json holding each Q, and report.md made from
compare.json alone (issue #19 items 4 and 5)."""

import json
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qdesign as qd
from qdesign.cli import main
from qdesign.harness.report import STATUS_MEANING, report_from_json

# one worker runs this module and test_compare under pytest-xdist (--dist loadgroup): the
# paper's comparison they read (conftest's paper_comparison) is made once
pytestmark = pytest.mark.xdist_group("paper_comparison")


@pytest.fixture(scope="module")
def compared(paper_cli_compare):
    """The CLI's comparison of the paper with a saved order-3 Q (conftest: shared with
    test_compare)."""
    c = paper_cli_compare
    assert c["rc"] == 0, c["stderr"]
    return c["low"], c["saved"], c["out"], c["data"]


def test_a_saved_design_is_judged_exactly_as_saved(compared):
    low, _, _, data = compared
    row = next(r for r in data["rows"] if r["method"] == "mine")
    # the same Q (its state space as saved), certified again: the same costs
    q = row["q"]
    assert q["order"] == low.order and q["dt_s"] == 0.001
    np.testing.assert_allclose(np.array(q["q_ss"]["A"], float), low.Q.A, rtol=0, atol=0)
    for k in ("eq29", "eq34", "eq35"):
        np.testing.assert_allclose(row["constraints"][k], low.constraints[k], rtol=1e-9, atol=0)
    assert row["status"] == "optimal" and row["sampled_loop"]["stable"]


def test_compare_json_holds_each_q(compared):
    _, _, _, data = compared
    for r in data["rows"]:
        if r["status"] in ("optimal", "optimal_inaccurate"):
            q = r["q"]
            assert set(q) >= {"order", "dc_gain", "fastest_pole_rad_s", "zpk", "q_ss"}
            Q = qd.lti.ss_from_dict(q["q_ss"], q["dt_s"])
            np.testing.assert_allclose(qd.lti.freqresp(Q, np.array([0.0]))[0].real,
                                       q["dc_gain"], rtol=1e-9, atol=1e-12)


def test_report_is_regenerated_identically_from_compare_json(compared, tmp_path):
    _, _, out, data = compared
    written = (out / "report.md").read_text()
    assert report_from_json(out / "compare.json") == written
    assert main(["report", str(out / "compare.json"), "--out", str(tmp_path / "r.md")]) == 0
    assert (tmp_path / "r.md").read_text() == written
    # every design, its status and what it means; the numbers are compare.json's
    for r in data["rows"]:
        assert f"`{r['method']}`" in written
        assert STATUS_MEANING[r["status"]] in written
        assert f"{r['verified_gamma']:.6g}" in written
        if r["objective"] != ["eq35"]:  # gamma names what it is the norm of
            assert f"{r['verified_gamma']:.6g} ({'+'.join(r['objective'])})" in written
        if r["constraints"].get("eq35") is not None:
            assert f"{r['constraints']['eq35']:.4g}" in written
        m = r["margins"]["nominal"]
        assert f"{m['disk_margin']:.3g}" in written
    assert "None applies" not in written and "[5.051089163" in written
    assert "- [margins.png](margins.png)" in written
    assert re.search(r"sample time 0\.001 s; delay 1 \+ 3 samples", written)


@pytest.mark.parametrize("content, message", [
    ("{}", "is not a qdesign compare.json"),
    ("[", "is not JSON"),
])
def test_report_of_a_bad_file(tmp_path, capsys, content, message):
    f = tmp_path / "c.json"
    f.write_text(content)
    assert main(["report", str(f)]) == 2
    assert message in capsys.readouterr().err


def test_simulate_runs_the_saved_q(compared, tmp_path):
    low, saved, _, _ = compared
    out = tmp_path / "s.json"
    assert main(["simulate", "paper", "--design", str(saved), "--freq-hz", "3",
                 "--controller", "zero-type+dobc", "--json", str(out)]) == 0
    q = json.loads(out.read_text())["q"]
    assert q["order"] == low.order and q["dt_s"] == 0.001
    np.testing.assert_allclose(q["verified_gamma"], low.verified_gamma, rtol=1e-9, atol=0)


def test_compare_design_flag_errors(tmp_path, capsys, compared):
    _, saved, _, _ = compared
    assert main(["compare", "paper", "--out", str(tmp_path / "o"), "--design", "nope"]) == 2
    assert "give NAME=DESIGN.json" in capsys.readouterr().err
    assert main(["compare", "paper", "--out", str(tmp_path / "o"), "--design",
                 f"socp={saved}"]) == 2
    assert "the name is taken" in capsys.readouterr().err


def test_a_high_order_q_is_summarised_in_the_text():
    d = qd.design_socp(qd.load_problem("paper"), basis="laguerre", order=16)
    text = str(d)
    assert d.order > 8 and "factors in the JSON" in text and "Q = " not in text
    assert "16 poles at" in text and "1 at z = 0" in text  # the Laguerre pole and the delay
    low = qd.design_hinf(qd.load_problem("paper"))
    assert "Q = " in str(low)  # a low order keeps its factors


@pytest.fixture(scope="module")
def paper_compared(paper, paper_comparison):
    return paper, paper_comparison


def test_s_clo_figure_data_one_quantity_per_axis_grouped_to_nyquist(paper_compared):
    """Issue #19: the figure's data, not its pixels: the grid ends at Nyquist, coinciding
    designs are one curve named together, each curve is the |S_clo| of its design."""
    from qdesign.harness.plots import COINCIDE_DB, s_clo_data

    p, res = paper_compared
    data = s_clo_data(p, res)
    np.testing.assert_allclose(data["f_hz"][-1], 0.5 / p.dt_s, rtol=1e-12, atol=0)
    labels = [lb for g, _ in data["groups"] for lb in g]
    assert len(data["groups"]) < len(labels)  # hinf, socp-continuous and nehari coincide
    w = 2 * np.pi * data["f_hz"]
    L = qd.lti.freqresp(p.L, w)
    for group, curve in data["groups"]:
        for lb in group:
            own = 20 * np.log10(np.abs((1 - qd.lti.freqresp(res.designs[lb].Q, w)) / (1 + L)))
            assert np.max(np.abs(own - curve)) < COINCIDE_DB, lb
    assert data["simulated"] == {}  # not simulated: no markers of another quantity


def test_step_response_peak_and_recovery_from_its_onset():
    from qdesign.sim.record import RECOVERY_BAND, step_response

    t = np.linspace(0.0, 5.0, 5001)
    y = np.exp(-t) * np.sin(4 * t)  # a known transient that settles to 0
    rec = step_response(t, y, 0.0)
    i = int(np.argmax(np.abs(y)))
    np.testing.assert_allclose(rec["step_peak"], abs(y[i]), rtol=0, atol=0)
    np.testing.assert_allclose(rec["step_peak_time_s"], t[i], rtol=0, atol=0)
    band = RECOVERY_BAND * abs(y[i])
    after = t >= rec["step_recovery_time_s"]
    assert np.all(np.abs(y[after]) <= band) and np.abs(y[~after]).max() > band


def test_step_panel_starts_at_the_step(write_problem):
    from reference_cases import DC_MOTOR

    from qdesign.harness.plots import runs_panels
    from qdesign.harness.simulation import generic_runs
    from qdesign.sim.controllers import make_controller

    p = qd.load_problem(write_problem(DC_MOTOR))
    d = qd.design_socp(p, order=12)
    runs = generic_runs(p, make_controller("PI", p, p.dt_s), p.disturbance_freqs_hz) + \
        generic_runs(p, make_controller("PI+dobc", p, p.dt_s, Q=d), p.disturbance_freqs_hz)
    step = next(pan for pan in runs_panels(runs) if pan["kind"] == "step")
    assert step["x_label"] == "time after the step (s)"
    for label, t, y in step["curves"]:
        assert t[0] == 0.0 and y[0] == 0.0 and "peak" in label and "recovered" in label
    # the runs last differently long: each is drawn from its onset over the shortest
    assert len({round(t[-1], 9) for _, t, _ in step["curves"]}) == 1
    r = next(r for r in runs if r.disturbance.kind == "step")
    assert {"step_peak", "step_recovery_time_s", "step_recovery_band"} <= set(r.summary())


def test_q_bounds_data_grouped_to_nyquist_outlier_off_the_scale(paper_compared):
    """The eq. (35) bound of socp-closed-loop (judged by eq. (27), 26.1 against 5.05) is
    drawn and marked but does not set the scale; every |Q| curve is inside the scale."""
    from qdesign.harness.plots import COINCIDE_DB, OUTLIER_RATIO, q_bounds_data

    p, res = paper_compared
    designs = {k: d for k, d in res.designs.items() if d.Q is not None}
    data = q_bounds_data(p, list(designs.values()), list(designs))
    np.testing.assert_allclose(data["f_hz"][-1], 0.5 / p.dt_s, rtol=1e-12, atol=0)
    names = [n for c in data["curves"] for n in c[0]]
    assert len(data["curves"]) < len(names) == len(designs)  # coinciding designs grouped
    for parts, w, q_db, _ in data["curves"]:
        for part in parts:
            own = qd.plots.db(qd.lti.freqresp(designs[part.split(" (")[0]].Q, w))
            assert np.max(np.abs(own - q_db)) < COINCIDE_DB, part
    (lo0, hi0), (lo1, hi1) = data["ylim"]
    gmin = min(b[0] for b in data["bounds"])
    outliers = [b for b in data["bounds"] if b[2]]
    assert [b[1] for b in outliers] == [["socp-closed-loop"]]
    assert all(b[0] > OUTLIER_RATIO * gmin for b in outliers)
    assert np.max(outliers[0][3]) > hi0 and np.max(outliers[0][4]) > hi1  # off the scale
    for _, _, q_db, omq_db in data["curves"]:
        assert lo0 <= q_db.min() and q_db.max() <= hi0
        assert lo1 <= omq_db.min() and omq_db.max() <= hi1
    for b in data["bounds"]:
        if not b[2]:
            assert b[3].max() <= hi0 and b[4].max() <= hi1


def test_coinciding_time_traces_are_one_curve_named_together():
    from types import SimpleNamespace

    from qdesign.harness.plots import COINCIDE_TRACE, pod_panels

    t = np.linspace(0.0, 4.0, 4001)
    base = 10 * np.sin(2 * np.pi * t)

    def run(name, y, s_db):
        return SimpleNamespace(freq_hz=1.0, t_s=t, y=y, d=base, value=s_db, controller=name,
                               disturbance=SimpleNamespace(amplitude=10.0), info={})

    y = np.sin(2 * np.pi * t - 1)
    runs = [run("zero-type", 3 * y, -10.0), run("DOBC (a)", y, -20.0),
            run("DOBC (b)", y + 0.5 * COINCIDE_TRACE * 3, -20.04),  # within 1% of the largest
            run("DOBC (c)", y + 2.0 * COINCIDE_TRACE * 3, -19.0)]  # not
    (pan,) = pod_panels(runs, periods=2.0)
    labels = [lb for lb, _, _ in pan["curves"]]
    assert labels == ["zero-type: -10.0 dB", "DOBC (a = b): -20.0 dB", "DOBC (c): -19.0 dB"]
    for _, tt, _ in pan["curves"]:  # steady state: the last two periods, before the end
        np.testing.assert_allclose([tt[0], tt[-1]], [-2.0, 0.0], rtol=0, atol=1e-12)


def test_a_design_keeps_its_style_in_every_panel():
    # two panels that group differently: in the second, a and b coincide and c follows them;
    # c is drawn in its own style (its place among the traces, 3) in both, not the second's 2
    from types import SimpleNamespace

    from qdesign.harness.plots import pod_panels

    t = np.linspace(0.0, 4.0, 4001)

    def run(f, name, y):
        return SimpleNamespace(freq_hz=f, t_s=t, y=y, d=np.sin(t), value=-10.0, controller=name,
                               disturbance=SimpleNamespace(amplitude=1.0), info={})

    y = np.sin(2 * np.pi * t)
    runs = [run(1.0, "zero-type", 3 * y), run(1.0, "DOBC (a)", y), run(1.0, "DOBC (b)", 2 * y),
            run(1.0, "DOBC (c)", -y), run(2.0, "zero-type", 3 * y), run(2.0, "DOBC (a)", y),
            run(2.0, "DOBC (b)", y), run(2.0, "DOBC (c)", -y)]
    first, second = pod_panels(runs, periods=2.0)
    assert first["styles"] == [0, 1, 2, 3] and second["styles"] == [0, 1, 3]
    assert second["curves"][2][0].startswith("DOBC (c)")


def test_table_headers_say_what_each_column_is(paper_compared):
    """Two header lines: what the column is, then its equation or unit and which way is good;
    a status column with a header; the legend decodes every cost column."""
    from qdesign.problem.costs import COST_COLUMNS, COST_LABELS, table_columns

    _, res = paper_compared
    lines = res.table().splitlines()
    how = lines[1].split()
    assert how[:2] == ["method", "status"]
    for k in table_columns():
        assert COST_COLUMNS[k] in lines[0] and f"{k} <=1" in lines[1]
        assert f"{COST_COLUMNS[k]} = {COST_LABELS[k]}" in res.table()
    assert "rs marg" in lines[0] and "eq31 >=1" in lines[1]
    for r in res.rows:
        row = next(ln for ln in lines[2:] if ln.startswith(r["method"] + " "))
        assert row.split()[1] == r["status"]


@pytest.mark.parametrize("name", ["a|b", "two\nlines", "x" * 41, "-lead", "", "tab\there"])
def test_a_saved_design_name_that_would_break_the_tables_is_refused(name, paper):
    """Issue #30: a name with ``|`` or a line break broke report.md's table; refused at the
    door (library and CLI) with the rule."""
    from qdesign.harness.comparison import check_label

    with pytest.raises(qd.ProblemError, match="must be 1-40 letters, digits or _ . [+] -"):
        check_label(name)
    with pytest.raises(qd.ProblemError, match="saved design name must be 1-40 letters"):
        qd.compare(paper, simulate=False, saved={name: None})


def test_report_text_from_a_json_is_escaped(compared):
    """Whatever compare.json holds (an edited file), the report's tables keep their shape."""
    from qdesign.harness.report import compare_report

    data = json.loads(json.dumps(compared[3]))
    data["rows"][0]["method"] = "evil|name\nsplit"
    data["rows"][0]["status_reason"] = "a | b\nc"
    data["rows"][0]["spec_reason"] = "x | y"
    md = compare_report(data)
    table = [ln for ln in md.splitlines() if ln.startswith("| ")]
    widths = {len(re.findall(r"(?<!\\)\|", ln)) for ln in table if "---" not in ln}
    assert len(widths) == 1  # every row of the designs table has the header's cells
    assert "`evil\\|name split`" in md and "x \\| y" in md


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                HealthCheck.function_scoped_fixture])
@given(st.text(max_size=60), st.text(max_size=60))
def test_property_any_name_or_reason_keeps_the_tables_shape(compared, name, reason):
    """Issue #30's names, open-ended: any text as a method name or a reason in compare.json
    leaves every row of report.md's table with the header's cells; a name is either a valid
    label or refused at the door with the rule."""
    from qdesign.harness.comparison import check_label
    from qdesign.harness.report import compare_report

    try:
        check_label(name)
    except qd.ProblemError as exc:
        assert "must be 1-40 letters, digits or _ . + -" in str(exc)
    data = json.loads(json.dumps(compared[3]))
    data["rows"][0]["method"] = name
    data["rows"][0]["status_reason"] = reason
    data["rows"][0]["spec_reason"] = reason
    md = compare_report(data)
    table = [ln for ln in md.splitlines() if ln.startswith("| ")]
    widths = {len(re.findall(r"(?<!\\)\|", ln)) for ln in table if "---" not in ln}
    assert len(widths) == 1, (name, reason)


@pytest.mark.parametrize("lims", [(5e-4, 500.0), (3.0, 20.0), (0.02, 0.05)])
def test_log_axes_are_labelled_with_plain_numbers_at_the_ticks_matplotlib_labels(lims):
    # plain_log_labels writes what matplotlib's LogFormatterSciNotation writes as mathtext
    # ($\mathdefault{10^{2}}$, $\mathdefault{2\times10^{1}}$) as plain numbers, at the same
    # ticks: decades over a wide span, the minor ticks too over a narrow one
    from qdesign.core.heavy import plt
    from qdesign.harness.plots import plain_log_labels

    labels = []
    for plain in (False, True):
        fig, ax = plt.subplots()
        ax.semilogx(lims, [0.0, 1.0])
        ax.set_xlim(*lims)
        if plain:
            plain_log_labels(ax.xaxis)
        fig.canvas.draw()
        labels.append([[t.get_text() for t in ticks] for ticks in
                       (ax.get_xticklabels(), ax.get_xticklabels(minor=True))])
        plt.close(fig)
    (mathtext, plain) = labels
    # decades labelled always, minor ticks over less than a decade (measured, matplotlib 3.11)
    assert any(plain[0]) and any(plain[1]) == (lims[1] / lims[0] < 10)
    for default, ours in zip(mathtext, plain):
        assert [bool(t) for t in default] == [bool(t) for t in ours]
        assert all("$" not in t for t in ours)
        for t_default, t_ours in zip(default, ours):
            if t_default:  # the same number: 10^{-2} is 0.01, 2\times10^{1} is 20
                m = re.fullmatch(r"\$\\mathdefault\{(?:(\d+)\\times)?10\^\{(-?\d+)\}\}\$",
                                 t_default)
                assert m is not None, t_default
                value = float(m.group(1) or 1) * 10.0 ** int(m.group(2))
                assert float(t_ours) == pytest.approx(value, rel=1e-12, abs=0)
