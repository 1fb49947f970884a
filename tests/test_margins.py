"""Margins of the loop that runs (issue #17): classical and disk margins, checked against
python-control's disk_margins and against perturbed sampled loops."""

import control as ct
import numpy as np
import pytest

import qdesign as qd
from qdesign.loop.margins import disk_alpha, loop_margins, margins_on_points, sampled_open_loop
from qdesign.sim.controllers import make_controller
from qdesign.sim.sampled import build_loop

# its module fixtures are made once: one worker runs the module (--dist loadgroup), the one
# that makes the paper's comparison one of its tests reads (conftest's paper_comparison)
pytestmark = pytest.mark.xdist_group("paper_comparison")


@pytest.mark.parametrize("dt", [0.0, 1e-3])
def test_pointwise_disk_margin_is_python_controls(dt):
    s = ct.tf("s")
    L = ct.ss(50 * (s + 10) / (s * (s + 2) * (s + 40)))
    if dt:
        L = ct.c2d(L, dt, "zoh")
    w = np.logspace(-1, np.log10(np.pi / dt) - 0.01 if dt else 3, 400)
    x = np.exp(1j * w * dt) if dt else 1j * w
    lv = np.asarray(L(x)).ravel()
    ref = ct.disk_margins(L, w, skew=0.0, returnall=True)[0]
    np.testing.assert_allclose(disk_alpha(lv), ref, rtol=1e-9, atol=0)
    rec = margins_on_points(lv, w, dt or 1.0)
    np.testing.assert_allclose(rec["disk_margin"], np.min(ref), rtol=1e-9, atol=0)
    assert rec["judged_on"] == "data at 400 points"


@pytest.fixture(scope="module")
def paper_loop():
    p = qd.load_problem("paper")
    d = qd.design_socp(p)
    c = make_controller("C+dobc", p, p.dt_s, Q=d)
    return p, c, loop_margins(p, c)["nominal"]


def _radius(problem, controller, gain=1.0, extra=0):
    """Spectral radius of the sampled loop with the plant's gain and delay perturbed."""
    P = ct.tf(problem.plant) * gain
    loop = build_loop(problem, controller, plant=P,
                      extra_delay_samples=problem.loop.extra_delay_samples + extra)
    return loop.spectral_radius()


def test_sampled_gain_and_delay_margins_are_those_of_the_perturbed_loop(paper_loop):
    p, c, m = paper_loop
    assert m["stable"] and m["judged_on"].startswith("model, ")
    gm = 10 ** (m["gain_margin_db"] / 20)
    # the gain margin: stable just below it, unstable just above (the loop's own poles)
    assert _radius(p, c, gain=gm * 0.98) < 1.0 < _radius(p, c, gain=gm * 1.02)
    # the delay margin in samples: every whole delay below it keeps the loop, the next does not
    n = m["delay_margin_samples"]
    assert n > 1
    assert _radius(p, c, extra=int(np.floor(n))) < 1.0
    assert _radius(p, c, extra=int(np.floor(n)) + 1) > 1.0 or n % 1 > 0.9


def test_disk_margin_holds_for_every_real_gain_in_its_disk(paper_loop):
    p, c, m = paper_loop
    alpha = m["disk_margin"]
    lo, hi = (2 - alpha) / (2 + alpha), (2 + alpha) / (2 - alpha)
    rng = np.random.default_rng(0)
    for g in rng.uniform(lo, hi, 25):  # a Monte Carlo inside the disk's gain range: all stable
        assert _radius(p, c, gain=float(g)) < 1.0, g
    # and the disk margin is at most what the classical gain margin allows
    assert m["disk_gain_margin_db"] <= m["gain_margin_db"] + 1e-9


def test_open_loop_is_the_sampled_loop(paper_loop):
    p, c, _ = paper_loop
    L = sampled_open_loop(p, c)
    # 1 + L = 0 at the closed loop's poles: the characteristic loop's radius matches
    cl = ct.feedback(L, 1)
    rho = np.max(np.abs(np.linalg.eigvals(ct.ss(cl).A)))
    np.testing.assert_allclose(rho, build_loop(p, c).spectral_radius(), rtol=0, atol=1e-6)


def test_measured_loops_have_margins_on_their_points():
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "experiments" / "problems" / "measured_axis.toml"
    p = qd.load_problem(path)
    d = qd.design_socp(p)
    m = loop_margins(p, make_controller("C+dobc", p, p.dt_s, Q=d))
    assert set(m["data"]) == {"cw", "ccw"}
    for rec in m["data"].values():
        assert rec["judged_on"].startswith("data at ") and 0 < rec["disk_margin"] < 2
    base = loop_margins(p, make_controller("C", p, p.dt_s))
    assert set(base["data"]) == {"cw", "ccw"}


def test_loop_response_from_factors_is_the_open_loop(paper_loop):
    from qdesign.core.lti import freqresp
    from qdesign.loop.margins import _loop_response, model_grid

    p, c, _ = paper_loop
    loop = build_loop(p, c)
    w = model_grid(loop.dt)[::50]
    np.testing.assert_allclose(_loop_response(loop, c, w), freqresp(sampled_open_loop(p, c), w),
                               rtol=1e-7, atol=1e-12)


def test_both_gain_margins_of_a_conditionally_stable_loop():
    """Issue #29: a loop with a phase crossover below its gain crossover breaks both ways: a
    gain reduction of 14.8 dB and an increase of 29.7 dB. Both are reported with their
    direction, they are python-control's stability_margins crossings, the closed loop changes
    stability at each, and the disk margin's gain interval (control.disk_margins) lies inside."""
    s = ct.tf("s")
    L = ct.ss(3 * (s + 1) ** 2 / (s**3 * (0.02 * s + 1) ** 2))
    w = np.logspace(-2, 4, 6000)
    m = margins_on_points(np.asarray(L(1j * w)).ravel(), w, 1.0)
    up, dn = m["gain_margin_upper_db"], m["gain_margin_lower_db"]
    assert up > 0 > dn and m["gain_margin_lower_hz"] < m["gain_crossover_hz"] < \
        m["gain_margin_upper_hz"]
    gains = ct.stability_margins(L, returnall=True)[0]
    ref_up = 20 * np.log10(min(g for g in gains if g > 1))
    ref_dn = 20 * np.log10(max(g for g in gains if 1e-6 < g < 1))  # not the 1e-14 at DC
    np.testing.assert_allclose([up, dn], [ref_up, ref_dn], rtol=1e-3, atol=0)

    def worst_pole(k):
        return np.max(np.real(ct.poles(ct.feedback(k * L, 1))))

    for db in (up, dn):
        k = 10 ** (db / 20)
        assert worst_pole(k / 1.02 if db > 0 else k * 1.02) < 0 < \
            worst_pole(k * 1.02 if db > 0 else k / 1.02)
    _, dgm, _ = ct.disk_margins(L, w, skew=0.0)
    np.testing.assert_allclose(m["disk_gain_interval_db"], [-dgm, dgm], rtol=1e-9, atol=0)
    assert dn < -dgm and dgm < up


def test_the_table_shows_both_gain_margins_and_none_without_an_admissible_q(paper_comparison):
    import dataclasses

    res = paper_comparison
    lines = res.table().splitlines()
    assert "GM up" in lines[0] and "GM dn" in lines[0]
    row = next(r for r in res.rows if r["method"] == "socp")
    nom = row["margins"]["nominal"]
    assert nom["gain_margin_upper_db"] > 0 or nom["gain_margin_upper_db"] is None
    # the same row, its status made constraint_violated: the margins columns go blank
    bad = dict(row, status="constraint_violated")
    for rows, blank in (([row], False), ([bad], True)):
        text = dataclasses.replace(res, rows=rows).table().splitlines()
        line = next(ln for ln in text if ln.startswith("socp "))
        for name, key in (("GM up", "gain_margin_upper_db"), ("GM dn", "gain_margin_lower_db"),
                          ("PM", "phase_margin_deg")):
            end = text[0].index(f" {name} ") + 1 + len(name)  # right-aligned under its name
            cell = line[end - 6:end].strip()
            want = "-" if blank or nom[key] is None else f"{nom[key]:.3g}"
            assert cell == want, (name, cell, want)
