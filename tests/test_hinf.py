import json
import time

import control as ct
import numpy as np
import pytest
from reference_cases import (
    PAPER_HINF_LIMIT,
    PAPER_K,
    PAPER_Q_DC,
    PAPER_Q_GAIN,
    PAPER_Q_POLES,
    paper_printed_q,
)

import qdesign as qd
from qdesign import hinf
from qdesign.core.lti import freqresp, is_stable, relative_degree, ss_from_dict


def test_paper_design_meets_issue_2(paper_hinf):
    d = paper_hinf
    assert d.status == qd.result.OPTIMAL and d.stable and is_stable(d.Q)
    np.testing.assert_allclose(d.verified_gamma, 5.05, rtol=1e-2, atol=0)
    # within 0.1% of the rho -> 0 limit of hinfsyn (issue #3: about 5.051)
    np.testing.assert_allclose(d.verified_gamma, PAPER_HINF_LIMIT, rtol=1e-3, atol=0)
    np.testing.assert_allclose(float(ct.dcgain(d.Q)), 0.915, rtol=0, atol=2e-3)
    dominant = min(np.abs(ct.poles(d.Q)))
    np.testing.assert_allclose(dominant, 59.5, rtol=5e-3, atol=0)
    assert d.relative_degree >= 2 and relative_degree(d.Q) == d.relative_degree
    assert d.verified_gamma >= d.gamma_lower_bound
    assert d.info["gamma_over_limit"] < 5e-3  # default rho within 0.5% of the limit


def test_json_q_reevaluated_independently(paper, paper_hinf):
    data = json.loads(paper_hinf.to_json())
    for key in ("problem", "method", "status", "gamma", "verified_gamma", "gamma_lower_bound",
                "q", "q_ss", "constraints", "stable", "relative_degree", "solve_time_s", "info"):
        assert key in data
    assert set(data["constraints"]) >= {"eq29", "eq34", "eq35"}
    assert data["q"]["dt"] is None
    # zpk from the JSON, evaluated by polynomials on a dense grid
    z = [complex(*r) for r in data["q"]["zeros"]]
    p = [complex(*r) for r in data["q"]["poles"]]
    w = np.logspace(-3, 7, 200_000)
    x = 1j * w
    q = data["q"]["gain"] * np.prod([x - zi for zi in z] or [np.ones_like(x)], axis=0) / \
        np.prod([x - pi for pi in p], axis=0)
    wpd = 5 * (x + 60) / (x + 5)
    wmd = (0.05 * x + 1) / 3.8
    cost = np.max(np.hypot(np.abs(wpd * (1 - q)), np.abs(wmd * q)))
    np.testing.assert_allclose(cost, data["verified_gamma"], rtol=1e-3, atol=0)
    # the state-space form says the same
    Qss = ss_from_dict(data["q_ss"])
    np.testing.assert_allclose(freqresp(Qss, w[::1000]), q[::1000], rtol=1e-8, atol=0)


def test_reduction_is_certified(paper):
    d = qd.design_hinf(paper, order=2)
    assert d.order <= 2 and d.stable and d.relative_degree == 2
    c = qd.certify(paper, d.Q)
    np.testing.assert_allclose(d.verified_gamma, c["eq35"].norm, rtol=1e-12, atol=0)


def test_explicit_rho_trades_gamma(paper, paper_hinf):
    big = qd.design_hinf(paper, rho=1.0)
    assert big.info["rho"] == 1.0 and big.info["rho_converged"]
    # a larger control weight costs gamma: the regularised optimum rises with rho
    assert big.gamma > paper_hinf.gamma > PAPER_HINF_LIMIT * (1 - 1e-4)
    assert big.verified_gamma > paper_hinf.verified_gamma


def test_printed_k_and_q_disagree(paper):
    """The paper's K through Q = P~K/(1+P~K) is not its printed Q: it is not even stable."""
    L = ct.series(ct.ss(PAPER_K), ct.ss(paper.pseudo_plant))
    Q_from_K = ct.feedback(L, 1)
    assert not is_stable(Q_from_K)
    # the K that the printed Q implies, K = Q / ((1 - Q) P~), cancels the poles of P~ and has
    # an s^2 term 404.5 s^2 in its numerator that the printed K lacks
    Qp = paper_printed_q()
    np.testing.assert_allclose(float(ct.dcgain(Qp)), PAPER_Q_DC, rtol=1e-12, atol=0)
    K_implied = ct.tf(PAPER_Q_GAIN * np.array([1e-4, 0.004, 1.0]),
                      np.poly(PAPER_Q_POLES) - np.array([0, 0, PAPER_Q_GAIN]))
    num = np.squeeze(K_implied.num[0][0])
    np.testing.assert_allclose(num, [404.51, 16180.4, 4.0451e6], rtol=1e-6, atol=0)
    L_imp = ct.series(ct.ss(K_implied), ct.ss(paper.pseudo_plant))
    w = np.logspace(-1, 5, 300)
    np.testing.assert_allclose(freqresp(ct.feedback(L_imp, 1), w), freqresp(Qp, w),
                               rtol=1e-6, atol=0)


def test_generalized_plant_closes_to_eq_36(paper):
    P = hinf.generalized_plant(paper.pseudo_plant, paper.W_PD, paper.W_MD, 0.01)
    K = ct.ss(ct.tf([3.0], [0.01, 1.0]))
    CL = P.lft(K, 1, 1)  # outputs z1..z3 from w
    w = np.logspace(-1, 4, 100)
    Pt, k = freqresp(paper.pseudo_plant, w), freqresp(K, w)
    S = 1 / (1 + Pt * k)
    resp = np.asarray(CL(1j * w)).reshape(3, 1, -1)[:, 0]
    np.testing.assert_allclose(resp[0], freqresp(paper.W_PD, w) * S, rtol=1e-9, atol=0)
    np.testing.assert_allclose(resp[1], freqresp(paper.W_MD, w) * Pt * k * S, rtol=1e-9, atol=0)
    np.testing.assert_allclose(resp[2], 0.01 * k * S, rtol=1e-9, atol=0)


def test_default_pseudo_plant_for_double_integrator(write_problem):
    from reference_cases import OWN_PROBLEMS

    p = qd.load_problem(write_problem(OWN_PROBLEMS["rd2_double_integrator"]))
    Pt = hinf.default_pseudo_plant(p)
    assert relative_degree(Pt) >= 2 and np.all(ct.poles(Pt).real < 0)
    d = qd.design_hinf(p)
    assert d.stable and d.relative_degree >= 2 and d.verified_gamma >= d.gamma_lower_bound
    # the central controller above the optimal gamma stays well conditioned down to rho =
    # 1e-5: the sweep converges and the certified cost reaches the certified infimum (2.0185,
    # qdesign bound) within 0.1% (2.0192 here; at the optimal gamma itself the sweep broke
    # down at 2.32)
    assert d.info["rho_converged"] and d.status == qd.result.OPTIMAL
    assert d.verified_gamma <= d.gamma_lower_bound * (1 + 1e-3)


W_T_TOO_TIGHT = "[weights.W_T]\nnum = [2.0, 10.0]\nden = [0.002, 1.0]\n"


def test_w_t_is_imposed_or_the_status_says_it_fails(write_problem):
    from reference_cases import PAPER_TOML

    # ||W_T Q|| with this W_T is about 97 for the unconstrained Q: the route must impose it
    p = qd.load_problem(write_problem(PAPER_TOML + W_T_TOO_TIGHT))
    free = qd.design_hinf(qd.load_problem(write_problem(PAPER_TOML, name="free.toml")))
    assert qd.certify(p, free.Q, ["rs:W_T"])["rs:W_T"].norm > 10
    d = qd.design_hinf(p)
    v = d.constraints["rs:W_T"]
    if d.status in qd.result.SOLUTION_PRESENT:
        assert v <= 1.0
        assert d.info["condition_rounds"]
    else:
        assert d.status == qd.result.VIOLATED and v > 1.0
        assert "rs:W_T" in d.info["status_reason"]


def test_a_measured_condition_the_route_cannot_impose_is_violated(write_problem):
    from reference_cases import PAPER_TOML

    # a "measured" plant 3x the nominal gain: |Delta| = 2, so |Q| <= 1/2 is needed, which the
    # unconstrained hinf Q (Q(0) = 0.92) breaks and the route cannot impose on data
    f = [0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0]
    import control as ct

    P3 = ct.tf([6.6], [7.5e-5, 0.076, 1.0])
    r = [complex(P3(2j * np.pi * x)) for x in f]
    text = PAPER_TOML + ("[[measurements]]\nname = 'x3'\n"
                         f"freq_hz = {f}\nre = {[v.real for v in r]}\nim = {[v.imag for v in r]}\n")
    p = qd.load_problem(write_problem(text))
    d = qd.design_hinf(p)
    assert d.status == qd.result.VIOLATED and d.constraints["rs:x3"] > 1
    assert "the hinf route cannot impose measured data" in d.info["status_reason"]
    n = qd.design_nehari(p)  # nor can the Nehari route, and it says so under its own name
    assert n.status == qd.result.VIOLATED and n.constraints["rs:x3"] > 1
    assert "the nehari route cannot impose measured data" in n.info["status_reason"]


@pytest.mark.parametrize("name", ["paper", "rd1_lag", "rd2_double_integrator",
                                  "rd2_resonant_weight", "rd3_triple_lag", "dc_motor"])
def test_order_k_never_returns_more_states(name, write_problem):
    from reference_cases import DC_MOTOR, OWN_PROBLEMS

    if name == "paper":
        p = qd.load_problem("paper")
    else:
        p = qd.load_problem(write_problem(DC_MOTOR if name == "dc_motor"
                                          else OWN_PROBLEMS[name]))
    for k in [p.q_relative_degree] + ([3] if name == "paper" else []):
        d = qd.design_hinf(p, order=k)
        if d.Q is None:
            assert d.status == qd.result.UNSTABLE and "order" in d.info["error"]
            continue
        assert d.order <= k, (name, k, d.order)
        assert d.relative_degree >= p.relative_degree
        c = qd.certify(p, d.Q, ["eq35"])["eq35"]
        np.testing.assert_allclose(d.verified_gamma, c.norm, rtol=1e-12, atol=0)


def _sleep_forever(*args, **kwargs):
    time.sleep(60)


def test_hang_becomes_timeout(paper, monkeypatch):
    monkeypatch.setattr(hinf, "suboptimal_hinfsyn", _sleep_forever)
    P = hinf.generalized_plant(paper.pseudo_plant, paper.W_PD, paper.W_MD, 0.01)
    with pytest.raises(qd.SolverTimeout, match="did not return within 0.5 s"):
        hinf.hinfsyn_with_timeout(P, timeout_s=0.5)


def _raise(*args, **kwargs):
    raise ValueError("bad data")


def test_hinfsyn_error_is_reported(paper, monkeypatch):
    monkeypatch.setattr(hinf, "suboptimal_hinfsyn", _raise)
    d = qd.design_hinf(paper)
    assert d.status == qd.result.SOLVER_ERROR and d.Q is None and "bad data" in d.info["error"]
    assert d.verified_gamma is None
    json.loads(d.to_json())  # still valid JSON, no NaN


def test_order_below_relative_degree_is_refused(paper):
    with pytest.raises(qd.ProblemError, match="below the plant's relative degree"):
        qd.design_hinf(paper, order=1)


@pytest.mark.parametrize("kwargs, message", [
    ({"rho": float("inf")}, "rho must be positive and finite"),
    ({"rho": -1.0}, "rho must be positive"),
    ({"rho": True}, "rho must be a number"),
    ({"order": 2.7}, "order must be an integer"),
    ({"order": 100000}, "order must lie in"),
    ({"timeout_s": 0.0}, "timeout_s must be positive"),
])
def test_bad_arguments_are_refused_at_the_door(paper, kwargs, message):
    with pytest.raises(qd.ProblemError, match=message):
        qd.design_hinf(paper, **kwargs)


def test_near_cancellations_are_removed_or_reported(paper_hinf):
    d = paper_hinf
    # the pair of P~'s poles that K cancels is removed (order 5 -> 3) and nothing near is left
    assert "pole_zero_cancellation" in d.info["simplification"]
    assert "near_cancellations_kept" not in d.info["simplification"]
