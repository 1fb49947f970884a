"""Measured data as a loop condition (issue #17): the Nyquist condition on data, a margin on
either condition, and every route judged by the same conditions."""

from pathlib import Path

import control as ct
import numpy as np
import pytest

import qdesign as qd
from qdesign.core.lti import freqresp

# its module fixtures are made once: one worker runs the module (--dist loadgroup)
pytestmark = pytest.mark.xdist_group("nyquist")

PROBLEMS = Path(__file__).resolve().parent.parent / "experiments" / "problems"


def _with(condition=None, margin=None):
    """measured_axis.toml with its two sweeps under another condition or margin."""
    text = (PROBLEMS / "measured_axis.toml").read_text()
    extra = "".join([f'condition = "{condition}"\n' if condition else "",
                     f"margin = {margin}\n" if margin else ""])
    for f in ("sweep_cw.csv", "sweep_ccw.csv"):
        text = text.replace(f'file = "{f}"\n', f'file = "{f}"\n{extra}')
    return qd.problem_from_toml_text(text, name="measured_axis", base_dir=PROBLEMS)


def _on_data(p, Q, m):
    """Delta, N_c and N = N_c + Q Delta at the points below Nyquist, computed here.

    For a Q in z, those of the sampled loop it runs in, from python-control alone: the data
    through a ZOH and the loop's D samples of delay, against the DOB's model z^-d P_nd, and
    the controller Tustin-discretised.
    """
    w = m.omega_rad_s
    if not Q.isdtime(strict=True):
        P = m.response
        delta = P / freqresp(p.plant, w) - 1
        n_c = 1 + P * freqresp(p.controller, w)
        return delta, n_c, n_c + freqresp(Q, w) * delta
    T = Q.dt
    keep = w <= np.pi / T
    w = w[keep]
    z = np.exp(1j * w * T)
    P = m.response[keep] * (1 - 1 / z) / (1j * w * T) * z ** -p.loop.delay_samples
    model = ct.c2d(ct.ss(p.plant), T, "zoh")(z).ravel() * z ** -p.loop.dob_delay
    delta = P / model - 1
    n_c = 1 + P * ct.c2d(ct.ss(p.controller), T, "tustin")(z).ravel()
    return delta, n_c, n_c + Q(z).ravel() * delta


@pytest.fixture(scope="module")
def pair():
    small, nyq = _with(), _with("nyquist")
    return small, nyq, qd.design_socp(small), qd.design_socp(nyq)


def test_the_nyquist_condition_reaches_a_lower_eq35_certified_on_the_data(pair):
    small, nyq, d_small, d_nyq = pair
    # Clarabel ends the last Nyquist round 'AlmostSolved' on some machines (optimal_inaccurate:
    # the Q is certified all the same), 'Solved' on others
    assert d_small.status in qd.result.SOLUTION_PRESENT
    assert d_nyq.status in qd.result.SOLUTION_PRESENT
    # the reference problem's own sweeps: lower than with small gain on the same data
    assert d_nyq.constraints["eq35"] < d_small.constraints["eq35"] * (1 - 1e-3)
    assert len(d_nyq.info["nyquist_rounds"]) >= 2
    used = False
    for m in nyq.measurements:
        delta, n_c, N = _on_data(nyq, d_nyq.Q, m)
        turn = np.abs(np.unwrap(np.angle(N / n_c)))
        assert turn.max() < np.pi and np.abs(N).min() > 0  # winds as the loop without DOB
        np.testing.assert_allclose(d_nyq.constraints[f"rs:{m.name}"], turn.max() / np.pi,
                                   rtol=1e-9, atol=0)
        used |= np.abs(delta * freqresp(d_nyq.Q, m.omega_rad_s[:delta.size])).max() > 1
    assert used  # where |Delta Q| > 1: small gain would have refused this Q
    # and the sampled loop on the data, by qdesign.loop.margins: stable there, with a disk margin
    from qdesign.loop.margins import loop_margins
    from qdesign.sim.controllers import make_controller

    c = make_controller("C+dobc", nyq, nyq.dt_s, Q=d_nyq)
    for rec in loop_margins(nyq, c)["data"].values():
        assert rec["disk_margin"] > 0


def test_a_margin_on_small_gain_is_held():
    p = _with(margin=2)
    d = qd.design_socp(p)
    assert d.status == "optimal"
    for m in p.measurements:
        delta, _, _ = _on_data(p, d.Q, m)
        q = freqresp(d.Q, m.omega_rad_s[:delta.size])
        assert np.abs(delta * q).max() <= 0.5  # |Delta Q| <= 1/margin
        np.testing.assert_allclose(d.constraints[f"rs:{m.name}"], 2 * np.abs(delta * q).max(),
                                   rtol=1e-9, atol=0)


def test_a_margin_on_the_nyquist_condition_keeps_the_distance():
    p = _with("nyquist", margin=2)
    # on 16 Laguerre functions: the margin is held the same way on any basis (the default's
    # 34 functions took 7.3 s here, 16 take 2.6 s; the default basis: the `pair` tests)
    d = qd.design_socp(p, order=16)
    assert d.status == "optimal"
    for m in p.measurements:
        _, n_c, N = _on_data(p, d.Q, m)
        assert np.abs(N / n_c).min() >= 0.5  # 1 - 1/margin
        assert np.abs(np.unwrap(np.angle(N / n_c))).max() < np.pi


def test_every_route_is_judged_by_the_same_conditions(pair):
    """hinf designs without the data; its Q is judged on them exactly as socp's."""
    _, nyq, _, _ = pair
    h = qd.design_hinf(nyq)
    for m in nyq.measurements:
        _, n_c, N = _on_data(nyq, h.Q, m)
        turn = np.abs(np.unwrap(np.angle(N / n_c))).max() / np.pi
        np.testing.assert_allclose(h.constraints[f"rs:{m.name}"], turn, rtol=1e-9, atol=0)
    # the small-gain form of the same data refuses hinf's Q; the loop's own condition not
    small = _with()
    assert qd.design_hinf(small).status == "constraint_violated"
    assert h.status == "optimal"


@pytest.mark.parametrize("line, message", [
    ('condition = "bode"', "condition 'bode' is not one of small_gain, nyquist"),
    ("margin = 0.5", "margin must be a number from 1 to 100, got 0.5"),
    ("margin = true", "margin must be a number from 1 to 100, got True"),
    ("margin = 1e3", "margin must be a number from 1 to 100, got 1000.0"),
])
def test_bad_conditions_are_refused(line, message):
    text = (PROBLEMS / "measured_axis.toml").read_text().replace(
        'file = "sweep_cw.csv"\n', f'file = "sweep_cw.csv"\n{line}\n')
    with pytest.raises(qd.ProblemError, match=message.replace("(", r"\(")):
        qd.problem_from_toml_text(text, base_dir=PROBLEMS)


# conftest's paper_x3 is shared with test_compare's exit-rule test: xdist joins the names of a
# test's groups, so both carry both modules' names and make one group of their own
@pytest.mark.xdist_group("paper_comparison")
def test_designs_without_an_admissible_q_get_their_margins(paper_x3):
    # conftest: the paper's loop with a "measured" plant 3x the nominal gain (|Delta| = 2):
    # the hinf and Nehari Qs keep the sampled loop stable but cannot impose the data
    _, res = paper_x3
    bad = [r for r in res.rows if r["status"] == "constraint_violated"]
    assert "hinf" in {r["method"] for r in bad}
    for r in bad:
        nom = r["margins"]["nominal"]
        assert nom["disk_margin"] > 0 and set(r["margins"]["data"]) == {"x3"}


def test_an_unstable_sampled_loop_outranks_a_violated_condition():
    # the belt axis (its continuous optima destabilise its 1 kHz loop) with a "measured"
    # plant at 3x the gain, which the Nehari route cannot impose: loop_unstable, the violated
    # condition kept beside it, no margins read of an unstable loop
    text = (PROBLEMS / "belt_axis_rd3.toml").read_text()
    f = [0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 200.0]
    P3 = ct.tf([2.4e8], [1.0, 2220.0, 444000.0, 8.0e6])
    r3 = [complex(P3(2j * np.pi * x)) for x in f]
    text += (f"[[measurements]]\nname = 'x3'\nfreq_hz = {f}\n"
             f"re = {[v.real for v in r3]}\nim = {[v.imag for v in r3]}\n")
    p = qd.problem_from_toml_text(text, name="belt_x3")
    d = qd.design_nehari(p)
    assert d.status == "loop_unstable" and d.info["sampled_loop"]["spectral_radius"] > 2.0
    assert d.info["status_before_loop_check"]["status"] == "constraint_violated"
    assert "rs:x3" in d.info["status_before_loop_check"]["reason"]
    # compare's row of that design (the comparison's own measuring of one variant, not the
    # whole comparison: every other route is compared in tests/test_compare.py)
    from qdesign import comparison

    ctx = comparison._context(p, False, 2, None)
    _, row, runs, _ = comparison._variant(p, [("nehari", "saved", {"design": d})], 0, None,
                                          ctx)
    assert row["status"] == "loop_unstable" and row.get("margins") is None and runs is None


def _independent_socp(p, n=60, pole=1500.0):
    """eq. (35) with |Delta Q| <= 1 at the measured points, from scratch in cvxpy: a Laguerre
    basis of its own (relative degree 2), 800 log points, no qdesign numerics but freqresp."""
    import cvxpy as cp

    w = np.logspace(-2, 5, 800)

    def basis(s):
        return np.stack([(pole / (s + pole)) ** 2 * ((pole - s) / (pole + s)) ** k
                         for k in range(n)], 1)

    th, t = cp.Variable(n), cp.Variable()
    q = basis(1j * w) @ th
    a, b = cp.multiply(freqresp(p.W_PD, w), 1 - q), cp.multiply(freqresp(p.W_MD, w), q)
    cons = [cp.norm(cp.vstack([cp.real(a), cp.imag(a), cp.real(b), cp.imag(b)]), 2, axis=0)
            <= t]
    for m in p.measurements:
        d = m.response / freqresp(p.plant, m.omega_rad_s) - 1
        cons.append(cp.abs(cp.multiply(d, basis(1j * m.omega_rad_s) @ th)) <= 1)
    prob = cp.Problem(cp.Minimize(t), cons)
    prob.solve(solver=cp.CLARABEL)
    assert prob.status == "optimal"
    return prob.value


# slow (30 s: an independent 60-function SOCP); at small size the route's optimum is held to
# independent references by test_socp (paper, own problems against hinf and the bound)
@pytest.mark.slow
def test_with_data_the_route_is_near_an_independent_socp():
    """measured_axis as a continuous problem (its [loop] taken out, so that an independent
    SOCP needs no DOB structure in z): the default design within 1% of the independent
    optimum's grid value, --max-order 6 within 3% (issue #17)."""
    text = (PROBLEMS / "measured_axis.toml").read_text().replace(
        "dt_s = 0.0005\n", "").replace("computation_delay_samples = 1\n", "")
    p = qd.problem_from_toml_text(text, name="measured_axis_s", base_dir=PROBLEMS)
    ref = _independent_socp(p)
    # without [loop] the problem's controller runs at the derived dt: the continuous design
    # is asked for (--continuous)
    d = qd.design_socp(p, continuous=True)
    assert d.status in ("optimal", "loop_unstable") and d.certified
    assert d.constraints["eq35"] <= ref * 1.01
    # (the continuous Q is judged at the derived dt, where it destabilises the loop: the
    # property here is the optimum, its status says the rest)
    low = qd.design_low_order(p, 6, continuous=True)
    assert low.order <= 6 and low.status in ("optimal", "optimal_inaccurate", "loop_unstable")
    assert low.constraints["eq35"] <= ref * 1.03
