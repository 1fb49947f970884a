"""The certified lower bound of eq. (35) and the Nehari route (issue #11)."""

import control as ct
import numpy as np
import pytest
from reference_cases import DC_MOTOR, OWN_PROBLEMS

import qdesign as qd
from qdesign.core.lti import freqresp

REFERENCE = {"paper": None, **OWN_PROBLEMS, "dc_motor": DC_MOTOR}


def _problem(name):
    if name == "paper":
        return qd.load_problem("paper")
    return qd.problem_from_toml_text(REFERENCE[name], name=name)


def test_paper_bracket_is_certified_and_narrow(paper):
    b = qd.lower_bound(paper)
    assert b.certified and b.kind == "nehari"
    assert b.width < 1e-9
    # within 0.01% of the socp default (issue #11), which it must lie below
    s = qd.design_socp(paper, continuous=True)
    assert b.lo <= s.verified_gamma <= b.lo * (1 + 1e-4)
    # hinfsyn's own gamma as rho -> 0 (5.05109 at rho = 1e-6, issue #3) is the same infimum
    np.testing.assert_allclose(b.lo, 5.0511, rtol=2e-5, atol=0)


@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_bound_lies_below_every_certified_design(name):
    p = _problem(name)
    b = qd.lower_bound(p)
    assert b.certified
    for method in ("hinf", "socp", "nehari"):
        from qdesign.routes import design

        # the bound is of continuous Qs (a design in z is judged up to Nyquist only)
        d = design(p, method, **({"continuous": True} if method == "socp" else {}))
        if d.certified and d.verified_gamma is not None:
            assert d.verified_gamma >= b.lo, (name, method)
            # and it is the bound the design reports its gap against
            assert d.gamma_lower_bound == b.lo and d.gap >= 0


def test_analytic_case_is_the_pointwise_bound():
    # W_PD = 10/(s+1), W_MD = 1: the pointwise bound 10/sqrt(101) at DC is the infimum (the
    # cost has slack away from DC, so Q(0) = 100/101 with a roll-off reaches it)
    text = ("[plant]\nnum = [1.0]\nden = [1.0, 1.0]\n"
            "[weights.W_PD]\nnum = [10.0]\nden = [1.0, 1.0]\n"
            "[weights.W_MD]\nnum = [1.0]\nden = [1.0]\n")
    b = qd.lower_bound(qd.problem_from_toml_text(text))
    assert b.certified and b.kind == "pointwise"
    exact = 10 / np.sqrt(101)
    np.testing.assert_allclose(b.lo, exact, rtol=1e-8, atol=0)
    np.testing.assert_allclose(b.hi, exact, rtol=1e-8, atol=0)


def _hinfsyn_bisection(Wpd, Wmd, rtol=1e-11):
    """The model-matching optimum of ||[W_PD (1 - Q); W_MD Q]|| over stable proper Q by
    slycot's Riccati solver (sb10ad, suboptimal test at each gamma), bisected."""
    import slycot

    # generalized plant: w -> z1 = W_PD (w - u), z2 = W_MD u, y = w
    A1, B1, C1, D1 = (getattr(ct.ss(Wpd), k) for k in "ABCD")
    A2, B2, C2, D2 = (getattr(ct.ss(Wmd), k) for k in "ABCD")
    n1, n2 = A1.shape[0], A2.shape[0]
    A = np.block([[A1, np.zeros((n1, n2))], [np.zeros((n2, n1)), A2]])
    B = np.block([[B1, -B1], [np.zeros((n2, 1)), B2]])
    C = np.block([[C1, np.zeros((1, n2))], [np.zeros((1, n1)), C2], [np.zeros((1, n1 + n2))]])
    D = np.block([[D1, -D1], [np.zeros((1, 1)), D2], [np.ones((1, 1)), np.zeros((1, 1))]])
    n = A.shape[0]

    def feasible(g):
        try:
            slycot.sb10ad(n, 2, 3, 1, 1, g, A, B, C, D, job=4)
            return True
        except Exception:  # noqa: BLE001 - sb10ad refuses a gamma below the optimum
            return False

    lo, hi = 1e-6, 1.0
    while not feasible(hi):
        hi *= 2
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if feasible(mid) else (mid, hi)
    return hi


def test_bound_agrees_with_slycot_riccati_on_proper_weights():
    # proper weights, W_PD strictly proper: the infimum over proper Q (the Riccati problem)
    # is the one over admissible Q (G(inf) = 0); slycot's sb10ad decides each gamma
    Wpd = ct.tf([20.0], [1.0, 2.0])
    Wmd = ct.tf([1.0, 4.0], [1.0, 40.0])
    text = ("[plant]\nnum = [1.0]\nden = [1.0, 1.0]\n"
            "[weights.W_PD]\nnum = [20.0]\nden = [1.0, 2.0]\n"
            "[weights.W_MD]\nnum = [1.0, 4.0]\nden = [1.0, 40.0]\n")
    b = qd.lower_bound(qd.problem_from_toml_text(text))
    ref = _hinfsyn_bisection(Wpd, Wmd)
    assert b.kind == "nehari"
    np.testing.assert_allclose(b.lo, ref, rtol=1e-8, atol=0)


@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_nehari_route_within_1e4_of_the_bound(name):
    p = _problem(name)
    d = qd.design_nehari(p)
    assert d.status == qd.result.OPTIMAL and d.certified and d.stable
    assert d.relative_degree >= p.relative_degree
    assert d.gap is not None and 0 <= d.gap <= 1e-4, (name, d.gap)
    assert d.order >= 1 and d.info["bandwidth_rad_s"] > 0


def test_paper_nehari_q_is_the_papers_shape(paper):
    d = qd.design_nehari(paper)
    poles = np.sort(np.abs(np.linalg.eigvals(d.Q.A)))
    # the exact optimum has the paper's dominant pole 59.46 (its Q: 59.46 and 7.433e4)
    assert abs(poles[0] / 59.46 - 1) < 1e-3
    np.testing.assert_allclose(qd.lti.dc_gain(d.Q), 0.9159, rtol=1e-3, atol=0)


@pytest.mark.xdist_group("closed_loop")  # one worker makes the shared design
def test_no_bound_where_it_does_not_apply(paper_closed_loop, write_problem):
    from reference_cases import PAPER_TOML

    d = paper_closed_loop
    assert d.gamma_lower_bound is None and d.gap is None
    assert "objective is eq27" in d.info["bound"]
    multi = qd.load_problem(write_problem(
        PAPER_TOML + "[[plants]]\nname = 'ccw'\nnum = [2.0]\nden = [9.0e-5, 0.091, 1.0]\n"))
    d = qd.design_socp(multi, order=4, continuous=True)
    assert d.gamma_lower_bound is None and "conditions" in d.info["bound"]


def test_bound_is_below_a_dense_grid_of_any_q(paper):
    # the bracket's lower end: no Q beats it, the printed Q and a crude one included
    b = qd.lower_bound(paper)
    w = np.logspace(-3, 7, 20000)
    for Q in (qd.lti.zpk_to_ss([], [-7.433e4, -59.46], 4.0451e6),
              ct.ss(ct.tf([1.0], [1e-4, 2e-2, 1.0]))):
        q = freqresp(Q, w)
        cost = np.hypot(np.abs(freqresp(paper.W_PD, w) * (1 - q)),
                        np.abs(freqresp(paper.W_MD, w) * q))
        assert cost.max() >= b.lo


# docs/bench/bench.toml without its sweep (written by the README's `init --from`): a W_MD with a
# lightly damped pole pair (the bench's 77 Hz resonance) on which the Nehari construction
# broke down (its Q certified eq. (35) = 6.71 against the certified infimum 0.5967) while W_MD's
# poles were rooted from Q's expanded numerator instead of kept as Q's zeros
BENCH = """
name = "bench"
[plant]
num = [36225.69046874666]
den = [1.0, 92.80299432424589, 264.7694053677804]
[weights.W_PD]
num = [0.5, 62.39616497880311]
den = [1.0, 0.623961649788031]
[weights.W_MD]
num = [1.7361925383166172, 148.81182891821373, 16829.24633612968]
den = [1.0, 53.20843176585876, 229042.69977897723]
"""


def test_nehari_reaches_the_infimum_on_a_lightly_damped_weight():
    p = qd.problem_from_toml_text(BENCH)
    d = qd.design_nehari(p)
    lb = qd.lower_bound(p)
    assert d.status == "optimal" and d.certified
    # certified eq. (35) within 1e-5 of the certified infimum (the roll-off costs ~5e-7 here)
    assert lb.lo <= d.constraints["eq35"] <= lb.hi * (1 + 1e-5)
    # W_MD's lightly damped poles are zeros of Q to rounding (|Q| is about 1 in the band)
    z = np.roots(p.W_MD.den[0][0])
    np.testing.assert_allclose([abs(complex(d.Q(zi))) for zi in z], 0.0, rtol=0, atol=1e-6)


def test_a_nehari_q_far_above_the_infimum_is_not_called_optimal(monkeypatch):
    """The guard: a construction that breaks down (here: Q scaled by 1.2, as a misplaced
    zero would leave it) certifies far above the infimum and is optimal_inaccurate."""
    p = qd.problem_from_toml_text(BENCH)
    build = qd.nehari._nehari_q

    def broken(problem, gamma):
        Q, sigma, rem = build(problem, gamma)
        return 1.2 * Q, sigma, rem

    monkeypatch.setattr(qd.nehari, "_nehari_q", broken)
    d = qd.design_nehari(p)
    lb = qd.lower_bound(p)
    assert d.constraints["eq35"] > lb.hi * (1 + qd.nehari.NEHARI_GAP_RTOL)
    assert d.status == "optimal_inaccurate"
    assert "above the certified infimum" in d.info["status_reason"]
    # the other routes reach the infimum's neighbourhood on the same problem
    s = qd.design_socp(p)
    assert s.status == "optimal" and s.constraints["eq35"] <= lb.hi * 1.01
