"""Margins of the loop that runs (issue #17): classical and disk margins, checked against
python-control's disk_margins and against perturbed sampled loops."""

import control as ct
import numpy as np
import pytest

import qdesign as qd
from qdesign.margins import disk_alpha, loop_margins, margins_on_points, sampled_open_loop
from qdesign.sim.controllers import make_controller
from qdesign.sim.sampled import build_loop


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
    from qdesign.lti import freqresp
    from qdesign.margins import _loop_response, _model_grid

    p, c, _ = paper_loop
    loop = build_loop(p, c)
    w = _model_grid(loop.dt)[::50]
    np.testing.assert_allclose(_loop_response(loop, c, w), freqresp(sampled_open_loop(p, c), w),
                               rtol=1e-7, atol=1e-12)
