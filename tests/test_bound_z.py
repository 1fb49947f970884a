"""A lower bound of eq. (35) for designs in z (issue #31): below independent discrete optima,
within a stated gap of them, on the paper at 1 kHz and on axes that are not the paper's."""

from pathlib import Path

import control as ct
import numpy as np
import pytest

import qdesign as qd
from qdesign.core.lti import freqresp
from qdesign.routes.bound_z import discrete_lower_bound, discrete_weight
from qdesign.routes.twoblock import two_block_infimum

PROBLEMS = Path(__file__).resolve().parents[1] / "experiments" / "problems"

# problem and the gap the bound is within, to a larger design of qdesign's own (64 Laguerre
# functions beside the optimum's poles, 93-98 in all: paper 5.365198, belt 0.6873942, the
# double integrator at 1 kHz 0.5194345, gaps 1.1e-5, 2.2e-5, 3.7e-5, each asserted at about
# four times that; bounds with the weights' fit of degree 16 over the poles at -0.9 and 0.9:
# 5.365139, 0.687379, 0.519415; over the pole at -0.9 alone they were 5.365010, 0.687324,
# 0.519413, with the polynomial fit of degree 12 5.364849, 0.687229, 0.519400, with the former
# warp series 5.36279, 0.686652, 0.519346)
CASES = [("paper", 5e-5), ("belt_axis_rd3.toml", 1e-4),
         # the double integrator's designs in z take 20 s to certify: the same property at
         # the paper's and the belt axis's size runs by default
         pytest.param("double_integrator_1khz.toml", 1.5e-4, marks=pytest.mark.slow)]


def _load(name):
    return qd.load_problem(name if name == "paper" else str(PROBLEMS / name))


def test_the_float_two_block_test_is_the_certified_continuous_infimum(write_problem):
    # no inner factor, continuous weights: the state-space test against the Arb bisection on
    # the polynomials (nehari.py), on the paper's weights with W_MD made proper by a pole at
    # 1e5 rad/s (a state space has no improper weight)
    p = qd.load_problem(write_problem(
        "[plant]\nnum = [1.0]\nden = [0.01, 1.0]\n"
        "[controller]\nnum = [1.0]\nden = [1.0]\n"
        "[weights.W_PD]\nnum = [5.0, 300.0]\nden = [1.0, 5.0]\n"
        "[weights.W_MD]\nnum = [0.05, 1.0]\nden = [3.8e-5, 3.8]\n"))
    lo, hi, _, _ = two_block_infimum(ct.ss(p.W_PD), ct.ss(p.W_MD), [])
    ref = qd.lower_bound(p)
    # the pole lowers the paper's 5.05108916 by 5e-4: it is the same problem near enough
    assert ref.lo == pytest.approx(5.0484, rel=1e-4, abs=0)
    np.testing.assert_allclose(lo, ref.lo, rtol=1e-6, atol=0)
    np.testing.assert_allclose(hi, ref.hi, rtol=1e-6, atol=0)


def test_the_state_space_two_block_test_agrees_with_the_polynomial_one_on_a_delay():
    # a zero of order 2 at s = 1 and a pair in the right half plane: the infimum the former
    # polynomial step gave (the roots of m m~ and f f~, residues at the antistable poles) for
    # these weights, 59.0442501 and 57.7881788 (qdesign 0.x, bound_z.two_block_infimum)
    W1, W2 = ct.ss(ct.tf([5.0, 300.0], [1.0, 5.0])), ct.ss(ct.tf([0.05, 1.0], [3.8e-3, 3.8]))
    lo, hi, _, _ = two_block_infimum(W1, W2, [1.0, 1.0])
    assert lo <= hi <= lo * (1 + 1e-7)
    # to 3e-7: the brackets of both steps are 1e-7 wide, and each end rounds on its own
    np.testing.assert_allclose(lo, 59.0442501, rtol=3e-7, atol=0)
    lo, _, _, _ = two_block_infimum(W1, W2, [1.0, 2 + 3j, 2 - 3j])
    np.testing.assert_allclose(lo, 57.7881788, rtol=3e-7, atol=0)


def test_constant_weights_with_a_delay_have_the_known_infimum(write_problem):
    # |W_PD| = 2, |W_MD| = 3: 1 - Q_d = 1 at z = inf, so by the maximum modulus principle
    # sup |M Q - R| >= R and the infimum is |W_PD| = 2 (Q = 0), above the pointwise 6/sqrt(13)
    p = qd.load_problem(write_problem(
        "[plant]\nnum = [1.0]\nden = [0.01, 1.0]\n"
        "[controller]\nnum = [1.0]\nden = [1.0]\n"
        "[weights.W_PD]\nnum = [2.0]\nden = [1.0]\n"
        "[weights.W_MD]\nnum = [3.0]\nden = [1.0]\n"
        "[loop]\ndt_s = 0.001\ncomputation_delay_samples = 1\n"))
    b = discrete_lower_bound(p)
    assert b.lo <= 2.0
    np.testing.assert_allclose(b.lo, 2.0, rtol=3e-6, atol=0)  # kappa = 1 - 1e-6 on both


@pytest.mark.parametrize("name, gap", CASES)
def test_the_bound_is_below_an_independent_discrete_optimum_and_near_it(name, gap):
    p = _load(name)
    b = discrete_lower_bound(p)
    d = qd.design_socp(p, order=64)  # 64 Laguerre functions beside the poles, not 8
    assert d.status in qd.result.SOLUTION_PRESENT and d.certified
    assert b.lo <= d.verified_gamma
    assert d.verified_gamma / b.lo - 1.0 < gap
    default = qd.design_socp(p)
    assert default.gamma_lower_bound == pytest.approx(b.lo, rel=1e-12, abs=0)
    assert 0.0 <= default.gap < 2 * gap  # the default basis (8 Laguerre functions) is close
    assert default.info["bound"]["kind"] == "nehari-z"


@pytest.mark.parametrize("name", ["paper", "double_integrator_1khz.toml"])
def test_the_discrete_weights_lie_below_the_continuous_ones(name):
    p = _load(name)
    T = p.loop_dt_s
    th = np.linspace(0.0, np.pi, 50001)
    z = np.exp(1j * th)
    for W in (p.W_PD, p.W_MD):
        V = discrete_weight(W, T)
        v = np.abs(np.polyval(V.num, z) / np.polyval(V.den, z))
        w = np.abs(freqresp(W, th / T))
        assert np.all(v <= w * (1 + 1e-12))
        assert V.kappa >= 1 - 1e-5  # Tustin below a falling weight, cos^k s^k under a rising one
        assert np.max(v[th < 0.1] / w[th < 0.1]) > 1 - 1e-4  # tight where the loop acts


def test_zeros_the_design_carries_enter_as_they_constrain(write_problem):
    belt = discrete_lower_bound(_load("belt_axis_rd3.toml"))
    assert any("outside the circle" in c for c in belt.constraints)
    di = discrete_lower_bound(_load("double_integrator_1khz.toml"))
    assert any("on the circle" in c for c in di.constraints)
    assert di.delay_samples == 2


def test_no_bound_in_z_where_the_problem_changes_the_infimum():
    from qdesign.routes.nehari import bound_applies

    p = _load("measured_axis.toml")  # conditions on its measurements
    assert "conditions" in bound_applies(p, ["eq35"], [], p.loop_dt_s)
    s = _load("belt_axis_specs.toml")
    assert "[specs]" in bound_applies(s, ["eq35"], [], s.loop_dt_s)
    assert qd.design_socp(s).gamma_lower_bound is None


def test_qdesign_bound_prints_both_bounds(capsys, tmp_path):
    import json

    from qdesign.cli import main

    out = tmp_path / "b.json"
    assert main(["bound", "paper", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "infimum over admissible Q_d at dt = 0.001 s" in text
    data = json.loads(out.read_text())
    assert data["bound_z"]["applies"] and 5.35 < data["bound_z"]["lo"] < 5.3665
    assert data["bound_z"]["fit_order"] == 16
    assert "with a fitted correction of degree 16 over poles at z = -0.9 and 0.9" in text


def test_qdesign_bound_takes_a_fit_order(capsys, tmp_path):
    import json

    from qdesign.cli import main

    out = tmp_path / "b.json"
    assert main(["bound", "paper", "--fit-order", "24", "--json", str(out)]) == 0
    assert "with a fitted correction of degree 24 over poles" in capsys.readouterr().out
    data = json.loads(out.read_text())["bound_z"]
    assert data["fit_order"] == 24
    np.testing.assert_allclose(data["lo"], 5.3651566, rtol=1e-6, atol=0)  # 16's: 5.365139


@pytest.mark.parametrize("argv, message", [
    (["bound", "paper", "--fit-order", "40", "--json", "{out}"],
     "argument --fit-order: must lie in [0, 32], got 40"),
    (["bound", str(PROBLEMS / "rd3_triple_lag.toml"), "--fit-order", "20", "--json", "{out}"],
     "--fit-order is the bound in z's: the problem has no [loop] dt_s"),
])
def test_qdesign_bound_refuses_a_fit_order_it_cannot_use(capsys, tmp_path, argv, message):
    from qdesign.cli import main

    out = tmp_path / "b.json"
    assert main([a.replace("{out}", str(out)) for a in argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not out.exists()


@pytest.mark.slow  # a 6000-point SOCP of its own (about a minute)
def test_the_bound_is_tight_for_its_own_discrete_weights():
    """With the discrete weights V themselves, an independent SOCP (cvxpy + Clarabel, 64
    Laguerre functions behind z^-2, 6000 points of the circle) reaches the bound within 1e-4:
    the gap the designs in z see (0.05% on the paper) is the weights' slack near Nyquist,
    not the Nehari step's."""
    import cvxpy as cp

    from qdesign.routes.basis import laguerre_basis

    p = qd.load_problem("paper")
    T = p.loop_dt_s
    b = discrete_lower_bound(p)
    V1, V2 = discrete_weight(p.W_PD, T), discrete_weight(p.W_MD, T)
    th = np.concatenate([np.linspace(1e-4, 0.2, 3000), np.linspace(0.2, np.pi, 3000)])
    z = np.exp(1j * th)
    basis = laguerre_basis(float(np.exp(-383.0 * T)), 64, 1, T)
    phi = basis.evaluate(th / T) * (1.0 / z)[:, None]  # z^-1 X, X strictly proper: z^-2 Q
    v1 = np.polyval(V1.num, z) / np.polyval(V1.den, z)
    v2 = np.polyval(V2.num, z) / np.polyval(V2.den, z)
    x, g = cp.Variable(64), cp.Variable()
    r1, r2 = v1 - cp.multiply(v1, phi @ x), cp.multiply(v2, phi @ x)
    cp.Problem(cp.Minimize(g), [cp.norm(cp.vstack([cp.real(r1), cp.imag(r1), cp.real(r2),
                                                   cp.imag(r2)]), 2, axis=0) <= g]
               ).solve(solver="CLARABEL")
    # the grid's optimum is at most the true one with V, which the bound is below
    assert b.lo <= g.value * (1 + 1e-6)
    assert g.value / b.lo - 1.0 < 1e-4


def test_a_fit_that_fails_falls_back_to_a_lower_degree_and_says_so(monkeypatch):
    # weights of high order lose their digits near z = 1 as polynomials in z, where the fits
    # of degree 16 and 12 cannot be certified (a weight of order 4 with a pole at 0.05 rad/s at
    # 1 kHz): the bound takes degree 6, then Tustin's weights alone, never no bound for that
    # reason
    from qdesign.core.errors import ProblemError
    from qdesign.routes import bound_z

    real = bound_z.discrete_weight

    def failing(W, T, order=bound_z.FIT_ORDER, low_pole=True):
        if order > 6:
            raise ProblemError("no discrete weight below the continuous one could be "
                               "certified on [0, Nyquist]")
        return real(W, T, order, low_pole)

    monkeypatch.setattr(bound_z, "discrete_weight", failing)
    monkeypatch.setattr(bound_z, "_CACHE", {})
    p = _load("paper")
    b = discrete_lower_bound(p)
    assert b.info["fit_order"] == 6
    assert any("fit of degree 16" in n and ", 12 (" in n and "uses degree 6" in n
               for n in b.notes)
    # a lower degree is a looser bound, still below the degree-16 one and above Tustin's
    monkeypatch.setattr(bound_z, "discrete_weight", real)
    monkeypatch.setattr(bound_z, "_CACHE", {})
    full = discrete_lower_bound(p)
    assert 5.35155 < b.lo < full.lo


def test_a_fit_over_both_poles_that_fails_is_tried_over_one(monkeypatch):
    # the pole at z = 0.9 costs the polynomials their digits near z = 1 first (the double
    # integrator with weights of order 4: no degree certified over both poles, degree 6 over
    # -0.9): the same degree over -0.9 alone comes next, and the record says which
    from qdesign.core.errors import ProblemError
    from qdesign.routes import bound_z

    real = bound_z.discrete_weight

    def failing(W, T, order=bound_z.FIT_ORDER, low_pole=True):
        if low_pole and order:
            raise ProblemError("no discrete weight below the continuous one could be "
                               "certified on [0, Nyquist]")
        return real(W, T, order, low_pole)

    monkeypatch.setattr(bound_z, "discrete_weight", failing)
    monkeypatch.setattr(bound_z, "_CACHE", {})
    b = discrete_lower_bound(_load("paper"))
    assert b.info == {"fit_order": 16, "fit_poles": [-0.9]}
    assert any("fit of degree 16 over both poles (no discrete weight" in n
               and "uses degree 16 over z = -0.9" in n for n in b.notes)
    assert "with a fitted correction of degree 16 over a pole at z = -0.9)" in str(b)
    # the bound of the one pole (5.365010) is below the two poles' (5.365139)
    monkeypatch.setattr(bound_z, "discrete_weight", real)
    monkeypatch.setattr(bound_z, "_CACHE", {})
    assert 5.36500 < b.lo < discrete_lower_bound(_load("paper")).lo


@pytest.mark.slow  # every fit's certificate runs out of pieces: about 80 s
def test_weights_of_order_four_with_a_pole_near_z_1_get_no_bound_and_say_why():
    # W_PD of order 4 with poles at 0.05-3 rad/s at 1 kHz: the weight's polynomials in z,
    # exact (fmpq), cannot be shown below W near z = 1 in Arb (the enclosure of f'' over a
    # piece there is 1e15 times f), for any fit down to Tustin's alone. The former float
    # polynomials were certified at degree 6, but they were 9e-4 off the weight they stood
    # for near z = 1, and step 2 realised neither exactly: no bound is what is shown
    import numpy as np

    text = (PROBLEMS / "double_integrator_1khz.toml").read_text()

    def lst(x):
        return "[" + ", ".join(f"{float(v):.12g}" for v in x) + "]"

    text = text.replace("num = [0.5, 5.0]\nden = [1.0, 0.05]",
                        f"num = {lst(0.5 * np.poly([-10, -20, -30, -40]))}\n"
                        f"den = {lst(np.poly([-0.05, -1, -2, -3]))}")
    p = qd.problem_from_toml_text(text)
    with pytest.raises(qd.ProblemError, match="no discrete weight below the continuous one "
                                              r"could be certified on \[0, Nyquist\]"):
        discrete_lower_bound(p)


def test_laguerre_and_fir_together_come_closer_to_the_bound_than_laguerre_alone(paper):
    # the same 32 coefficients: 16 Laguerre functions (Q's slow part) and 16 FIR taps (its
    # fast part up to Nyquist): 5.43e-5 from the bound in z where 32 Laguerre functions are
    # 2.80e-4 (measured here), asserted at twice the first and half the second
    lag = qd.design_socp(paper, basis="laguerre")
    both = qd.design_socp(paper, basis="laguerre_fir")
    assert both.status == qd.result.OPTIMAL and both.certified
    assert both.info["basis"] == "laguerre_fir" and both.order == lag.order
    assert 0.0 <= both.gap < 1.1e-4 and both.gap < lag.gap / 2


def test_the_laguerre_fir_basis_is_discrete(paper):
    with pytest.raises(qd.ProblemError, match="the laguerre_fir basis is discrete: give --dt"):
        qd.design_socp(paper, basis="laguerre_fir", continuous=True)


# every reference problem with a sample time: its default design in z (the nehari basis, the
# discrete optimum's poles and 8 Laguerre functions) and its gap to the bound in z, measured
# on a 2-core Zen 5 EPYC: paper 1.16e-5, dc_motor 2.17e-5, the belt axis 2.22e-5, the double
# integrator 5.64e-5, at 1 kHz with its delay 6.22e-5 (the notch at 0.975 beside their zero at
# z = -1; without it 8.60e-5, 6.67e-5) (32 Laguerre functions: 2.80e-4,
# 2.25e-3, 1.98e-4, 3.02e-3, 3.40e-3)
REFERENCE_Z = ["paper", "dc_motor.toml", "belt_axis_rd3.toml", "double_integrator.toml",
               "double_integrator_1khz.toml"]


@pytest.mark.parametrize("name", REFERENCE_Z)
def test_every_reference_problems_default_design_in_z_is_within_1e_4_of_its_bound(name):
    p = _load(name)
    d = qd.design_socp(p)
    assert d.dt == p.loop_dt_s and d.info["basis"] == "nehari"
    assert d.status == qd.result.OPTIMAL and d.certified and d.info["sampled_loop"]["stable"]
    assert d.info["bound"]["kind"] == "nehari-z"
    assert 0.0 <= d.gap < 1e-4


def test_the_optimums_poles_lie_inside_the_circle_in_conjugate_pairs():
    from qdesign.routes.bound_z import optimum_poles

    z = optimum_poles(_load("belt_axis_rd3.toml"))
    assert 20 <= z.size <= 60 and np.all(np.abs(z) < 1.0)
    # every complex pole has its conjugate among them, to rounding
    for zi in z[np.abs(z.imag) > 1e-9]:
        assert np.min(np.abs(z - np.conj(zi))) < 1e-9 * max(1.0, abs(zi))
    # a basis on them holds a design within 1e-4 of the bound on their own
    p = _load("belt_axis_rd3.toml")
    from qdesign.routes.basis import fixed_pole_basis_discrete
    from qdesign.routes.socp import _in_loop, design_on_basis

    d = design_on_basis(p, _in_loop(p, fixed_pole_basis_discrete(z, p.loop_dt_s),
                                    p.loop_dt_s))
    assert d.status == qd.result.OPTIMAL and d.certified and 0.0 <= d.gap < 1e-4


def test_the_optimums_poles_need_a_sample_time():
    from qdesign.routes.bound_z import optimum_poles

    p = _load("rd1_lag.toml")
    assert p.loop_dt_s is None
    with pytest.raises(qd.ProblemError, match=r"the optimum's poles in z need a sample time"):
        optimum_poles(p)


# every reference problem's default continuous design (the nehari basis: 24 fixed poles and
# the continuous Nehari optimum's, rolled off at 100x the fastest) and its gap to the
# certified infimum, measured on a 2-core Zen 5 EPYC: paper 5.60e-7, dc_motor 2.44e-6, the
# double integrator 2.64e-7, rd1_lag 1.35e-8, rd3_triple_lag 2.52e-5 (its infimum an
# asymptote), the belt axis 7.37e-7 (loop_unstable: too fast for its 1 kHz loop); on the fixed
# poles alone 5.9e-5, 4.0e-4, 7.5e-5, 6.3e-4, 1.1e-3, 1.4e-3. rd2_resonant_weight's design on
# the optimum's poles, 1.0e-6, ended optimal_inaccurate there (its solver "almost solved"),
# so the fixed poles' design (optimal, 4.9e-5) was made too and the lower certified one kept
REFERENCE_S = ["paper", "dc_motor.toml", "double_integrator.toml", "rd1_lag.toml",
               "rd2_resonant_weight.toml", "rd3_triple_lag.toml", "belt_axis_rd3.toml",
               "double_integrator_1khz.toml"]


@pytest.mark.parametrize("name", REFERENCE_S)
def test_every_reference_problems_default_continuous_design_is_within_1e_4(name):
    p = _load(name)
    d = qd.design_socp(p, continuous=True)
    assert d.dt is None and d.info["basis"] == "nehari"
    # which status a solver ends with (optimal or its "almost solved") is the machine's
    assert d.status in qd.result.SOLUTION_PRESENT | {qd.result.LOOP_UNSTABLE} and d.certified
    assert d.stable and d.relative_degree >= p.q_relative_degree  # the roll-off's structure
    assert d.info["bound"]["kind"] != "nehari-z"
    assert 0.0 <= d.gap < 1e-4


def test_a_design_on_the_optimums_poles_that_is_not_certified_gives_way(monkeypatch):
    # the plain basis is designed too and the certified one kept, with a note saying so
    import dataclasses

    from qdesign.routes import socp

    real = socp.design_on_basis

    def spoiled(problem, b, **kw):
        d = real(problem, b, **kw)
        if b.family == "nehari":
            return dataclasses.replace(d, certified=False, status=qd.result.UNCERTIFIED)
        return d

    monkeypatch.setattr(socp, "design_on_basis", spoiled)
    p = _load("dc_motor.toml")
    d = qd.design_socp(p, continuous=True)
    assert d.info["basis"] == "poles" and d.certified and d.status == qd.result.OPTIMAL
    assert any("the design on the nehari basis ended uncertified: the poles basis was designed "
               "too, and the poles one kept" in n for n in d.info["notes"])
    z = qd.design_socp(p)
    assert z.info["basis"] == "laguerre" and z.certified


def test_where_no_bound_applies_the_default_basis_in_z_is_laguerre():
    # conditions on measurements, [specs], a hard cost: the optimum of eq. (35) is not the
    # design's, and its poles are not taken
    assert qd.design_socp(_load("measured_axis.toml")).info["basis"] == "laguerre"
    p = _load("paper")
    assert qd.design_socp(p, formulation="separate").info["basis"] == "laguerre"
    assert qd.design_socp(p, q0=True).info["basis"] == "laguerre"


def test_where_the_optimums_poles_cannot_be_formed_the_basis_is_laguerre(monkeypatch):
    from qdesign.core.errors import SolverError
    from qdesign.routes import socp

    def failing(problem, dt=None, **kw):
        raise SolverError("the optimum's poles in z: the two-block step failed")

    monkeypatch.setattr(socp, "optimum_poles", failing)
    d = qd.design_socp(_load("paper"))
    assert d.info["basis"] == "laguerre" and d.order == 33 and d.certified


def test_a_bound_above_a_certified_design_is_not_reported(monkeypatch):
    # a bound in z is exact mathematics in floating point: where it comes out above a design
    # certified below it (a fit with a higher-degree denominator once gave 0.7675 on dc_motor,
    # whose designs certify 0.7043), the design says so and reports no gap
    from qdesign.routes import socp

    real = socp.reference_bound

    def too_high(problem, objective, hard, dt=None):
        value, info = real(problem, objective, hard, dt)
        return (value * 1.01 if value else value), info

    monkeypatch.setattr(socp, "reference_bound", too_high)
    d = qd.design_socp(_load("paper"))
    assert d.certified and d.gamma_lower_bound is None and d.gap is None
    assert d.info["bound"].startswith("no bound: the lower bound 5.41")
    assert f"lies above this design's certified {d.verified_gamma:.9g}" in d.info["bound"]
    assert d.info["bound"] in d.info["notes"]


def test_the_fit_lp_by_exchange_reaches_the_optimum_of_one_lp():
    # the working set's optimum is the optimum over every row (the weights' fit: cosines over
    # a positive ratio on 9000 points, 17 columns); compared with one HiGHS LP over them all
    from scipy import optimize

    from qdesign.routes.bound_z import _lp_by_exchange

    th = np.linspace(0.0, np.pi, 9000)
    ratio = 1.0 + 0.5 * np.cos(3 * th) ** 2 + 0.2 * np.sin(th / 2)
    A = np.cos(np.outer(th, np.arange(17))) / ratio[:, None]
    c = -A.sum(axis=0)
    x = _lp_by_exchange(c, A)
    one = optimize.linprog(c, A_ub=A, b_ub=np.ones(th.size), bounds=[(None, None)] * 17,
                           method="highs")
    assert np.max(A @ x) <= 1.0 + 1e-7
    assert c @ x == pytest.approx(one.fun, rel=1e-7, abs=1e-9)


def test_the_bracket_in_z_takes_few_decided_steps():
    # the secant on the Hankel norm: the paper's bracket to 1e-7 in at most 12 decided steps
    # (21 by bisection), its ends a level decided infeasible and one decided feasible
    b = discrete_lower_bound(_load("paper"))
    assert b.width <= 1e-7
    assert b.steps <= 12
