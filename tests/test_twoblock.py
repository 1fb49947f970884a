"""The two-block step of the bound in z in state space (qdesign.routes.twoblock): its factors
hold their defining identities on the axis, the bilinear map is the substitution, and the
bound it gives tightens with the weights' fit where the polynomial step broke down."""

from pathlib import Path

import control as ct
import numpy as np
import pytest

import qdesign as qd
from qdesign.core.errors import ProblemError
from qdesign.core.options import SocpOptions
from qdesign.routes import bound_z
from qdesign.routes.socp import GAP_FIT_ORDERS
from qdesign.routes.twoblock import TwoBlock, two_block_infimum, z_to_s

PROBLEMS = Path(__file__).resolve().parents[1] / "experiments" / "problems"


def _resp(sys, s):
    A, B, C, D = sys
    if not A.size:
        return np.full(s.size, D[0, 0], complex)
    x = np.linalg.solve(s[:, None, None] * np.eye(A.shape[0])[None] - A[None],
                        np.broadcast_to(B, (s.size,) + B.shape))
    return (C[None] @ x)[:, 0, 0] + D[0, 0]


def _abcd(sys):
    s = ct.ss(sys)
    return tuple(np.atleast_2d(np.asarray(x, float)) for x in (s.A, s.B, s.C, s.D))


def test_z_to_s_is_the_bilinear_substitution():
    # H(z) of order 5 with a pole pair near z = 1: H_s(j w) = H((1 + j w)/(1 - j w))
    Hz = ct.tf([1.0, -0.3, 0.02, 0.1, 0.0, 0.05], np.poly([0.99, 0.5, -0.6, 0.9 + 0.05j,
                                                           0.9 - 0.05j]).real, 1.0)
    A, B, C, D = _abcd(Hz)
    Hs = z_to_s(A, B, C, D)
    w = np.geomspace(1e-4, 1e4, 200)
    z = (1 + 1j * w) / (1 - 1j * w)
    np.testing.assert_allclose(_resp(Hs, 1j * w), Hz(z), rtol=1e-10, atol=0)


def test_the_factors_hold_their_identities_on_the_axis():
    # M outer (its zeros in the left half plane), |N| = |V1 V2| / sqrt(|V1|^2 + |V2|^2) on the
    # axis, its norm the pointwise floor, and no F (no level decided) below that floor
    V1, V2 = (_abcd(ct.tf(n, d)) for n, d in (([5.0, 300.0], [1.0, 5.0]),
                                              ([0.05, 1.0], [3.8e-3, 3.8])))
    tb = TwoBlock(V1, V2, [1.0, 2 + 3j, 2 - 3j])
    assert np.all(tb.zeros_M.real < 0)
    w = np.geomspace(1e-2, 1e5, 300)
    v1, v2 = _resp(V1, 1j * w), _resp(V2, 1j * w)
    m = np.sqrt(np.abs(v1) ** 2 + np.abs(v2) ** 2)
    np.testing.assert_allclose(np.abs(_resp(tb.N, 1j * w)), np.abs(v1 * v2) / m, rtol=1e-9,
                               atol=0)
    floor = tb.floor()
    assert floor == pytest.approx(np.max(np.abs(v1 * v2) / m), rel=1e-3, abs=0)
    assert floor >= np.max(np.abs(v1 * v2) / m) * (1 - 1e-9)  # the grid is below the peak
    assert tb.antistable(floor * 0.99) is None  # no F below the floor
    assert tb.hankel(floor * 0.99) == np.inf


def test_a_weight_that_is_not_stable_is_refused():
    V = _abcd(ct.tf([1.0], [1.0, -1.0]))
    with pytest.raises(ProblemError, match="the two-block weights must be stable"):
        TwoBlock(V, V, [1.0])


def test_weights_that_vanish_together_at_nyquist_are_refused():
    V = _abcd(ct.tf([1.0], [1.0, 1.0]))  # strictly proper: 0 at s = inf, which is z = -1
    with pytest.raises(ProblemError, match="both vanish at Nyquist"):
        two_block_infimum(V, V, [1.0])


def test_the_realisation_in_s_is_the_certified_weight():
    # the weight step 2 takes is built factor by factor; step 1 certifies the expanded num/den:
    # they are the same function on the circle (the check raises otherwise)
    p = qd.load_problem(str(PROBLEMS / "double_integrator_1khz.toml"))
    for W in (p.W_PD, p.W_MD):
        V = bound_z.discrete_weight(W, p.loop_dt_s, 24)
        th = np.linspace(0.0, np.pi, 2001)[:-1]
        v = np.abs(np.polyval(V.num, np.exp(1j * th)) / np.polyval(V.den, np.exp(1j * th)))
        np.testing.assert_allclose(np.abs(_resp(V.ss, 1j * np.tan(th / 2))), v, rtol=1e-8,
                                   atol=0)


def test_a_higher_fit_tightens_the_bound_below_every_certified_design(monkeypatch):
    # on the paper at 1 kHz: degree 16 5.365139, 24 5.3651566 (the polynomial step had given
    # 5.36679 at 24, above designs certified at 5.3652: wrong). Each is a certified lower bound:
    # below the default design's certified cost, and the default design's gap is judged by 16
    monkeypatch.setattr(bound_z, "_CACHE", {})
    p = qd.load_problem("paper")
    b16 = bound_z.discrete_lower_bound(p)
    b24 = bound_z.discrete_lower_bound(p, fit_order=24)
    assert b16.info["fit_order"] == 16 and b24.info["fit_order"] == 24
    # to 1e-6: the fit's linear program and the certificate's kappa move the 8th digit between
    # versions (5.36513927 -> 5.36513962 with the fit by exchange); 16 and 24 lie 3.2e-6 apart
    np.testing.assert_allclose(b16.lo, 5.365139, rtol=1e-6, atol=0)
    np.testing.assert_allclose(b24.lo, 5.3651566, rtol=1e-6, atol=0)
    d = qd.design_socp(p)
    assert b16.lo < b24.lo < d.verified_gamma
    assert d.gamma_lower_bound == b16.lo


def test_fit_order_out_of_range_is_refused():
    p = qd.load_problem("paper")
    for k in (-1, bound_z.MAX_FIT_ORDER + 1):
        with pytest.raises(ProblemError, match=r"fit_order must be an integer in \[0, 32\]"):
            bound_z.discrete_lower_bound(p, fit_order=k)


@pytest.mark.parametrize("name", ["paper", "dc_motor.toml", "belt_axis_rd3.toml"])
def test_gap_1e5_is_reached_by_a_tighter_bound(name):
    # the default designs in z are 1.2e-5 / 2.2e-5 / 2.2e-5 above the bound of degree 16 and
    # 8.4e-6 / 8.8e-6 / 8.1e-6 above the one of degree 24 / 28 / 24, which --gap asks for
    # before it doubles the basis (docs/bound.md); dc_motor is 1.05e-5 above degree 24's, so
    # which of the two fits ends it is a matter of the last digits: either holds
    p = qd.load_problem(name if name == "paper" else str(PROBLEMS / name))
    d = qd.design_socp(p, gap=1e-5)
    ref = d.info["gap_refinement"]
    assert ref["reached"] is True and d.gap <= 1e-5 and len(ref["rounds"]) == 1
    assert d.info["bound"]["fit_order"] in GAP_FIT_ORDERS
    assert d.info["bound"]["fit_order"] == ref["rounds"][0]["bound_fit_order"]
    assert d.gamma_lower_bound == d.info["bound"]["lo"] < d.verified_gamma


def test_the_notch_poles_sit_beside_the_zeros_on_the_circle():
    from qdesign.routes.bound_z import notch_poles

    di = qd.load_problem(str(PROBLEMS / "double_integrator_1khz.toml"))  # zero at z = -1
    np.testing.assert_allclose(notch_poles(di, radius=0.975), [-0.975], rtol=1e-12, atol=0)
    assert notch_poles(qd.load_problem("paper")).size == 0  # no zero on the circle
    # the default basis in z carries it beside the optimum's poles
    from qdesign.routes.socp import make_basis

    poles = np.linalg.eigvals(make_basis(di, "nehari", 8, di.loop_dt_s).A)
    assert np.min(np.abs(poles + 0.975)) < 1e-9
    poles = np.linalg.eigvals(make_basis(di, "nehari", 8, di.loop_dt_s,
                                         options=SocpOptions(notch_radius=0.99)).A)
    assert np.min(np.abs(poles + 0.99)) < 1e-9 and np.min(np.abs(poles + 0.975)) > 1e-3


@pytest.mark.parametrize("kwargs, message", [
    ({"radius": 1.0}, r"the notch radius must lie in \(0, 1\), got 1.0"),
    ({"radius": -0.5}, r"the notch radius must lie in \(0, 1\), got -0.5"),
])
def test_a_notch_radius_off_the_disk_is_refused(kwargs, message):
    from qdesign.routes.bound_z import notch_poles

    with pytest.raises(ProblemError, match=message):
        notch_poles(qd.load_problem(str(PROBLEMS / "double_integrator.toml")), **kwargs)


def test_the_notch_poles_need_a_sample_time():
    from qdesign.routes.bound_z import notch_poles

    with pytest.raises(ProblemError, match=r"the notch poles in z need a sample time"):
        notch_poles(qd.load_problem(str(PROBLEMS / "rd1_lag.toml")))


@pytest.mark.parametrize("kwargs, message", [
    ({"notch_radius": 1.0}, r"design.socp.notch_radius must be positive and finite and at "
                            r"most 0.9999, got 1.0"),
    ({"nehari_rolloff": 0.0}, r"design.socp.nehari_rolloff must be positive and finite and "
                              r"at most 1e\+08, got 0.0"),
])
def test_a_basis_option_out_of_range_is_refused(kwargs, message):
    with pytest.raises(ProblemError, match=message):
        SocpOptions(**kwargs)


@pytest.mark.parametrize("name", ["double_integrator.toml", "double_integrator_1khz.toml"])
def test_gap_sharpens_the_notch_where_q_must_vanish_on_the_circle(name):
    # the double integrators' Q_d vanish at z = -1: their default designs are 5.6e-5 / 6.2e-5
    # above the bound with the notch at 0.975, and --gap 1e-5 first designs at the same order
    # with it at 0.997 (GAP_NOTCH_RADIUS): 8.9e-6 / 9.8e-6, against 3.5e-5 / 3.3e-5 before
    from qdesign.routes.socp import GAP_NOTCH_RADIUS

    p = qd.load_problem(str(PROBLEMS / name))
    d = qd.design_socp(p, gap=1e-5)
    rounds = d.info["gap_refinement"]["rounds"]
    assert rounds[0]["notch_radius"] == 0.975 and rounds[0]["next"] == "notch radius 0.997"
    assert rounds[1]["notch_radius"] == GAP_NOTCH_RADIUS and rounds[1]["order"] == 8
    assert d.status == qd.result.OPTIMAL and d.certified and d.info["sampled_loop"]["stable"]
    assert 0.0 <= d.gap < 1.5e-5 < rounds[0]["gap"]  # 9.8e-6 with the delay: near 1e-5


def test_gap_raises_the_continuous_roll_off_where_the_infimum_is_an_asymptote():
    # rd3_triple_lag's infimum (0.8) is reached only as Q's bandwidth grows: 2.5e-5 with the
    # roll-off at 100x the fastest fixed pole, 1.0e-6 at 1e4x (GAP_NEHARI_ROLLOFF)
    from qdesign.routes.socp import GAP_NEHARI_ROLLOFF

    p = qd.load_problem(str(PROBLEMS / "rd3_triple_lag.toml"))
    d = qd.design_socp(p, continuous=True, gap=1e-5)
    rounds = d.info["gap_refinement"]["rounds"]
    assert rounds[0]["nehari_rolloff"] == 100.0 and rounds[0]["gap"] > 1e-5
    assert rounds[0]["next"] == "roll-off 10000"
    assert rounds[1]["nehari_rolloff"] == GAP_NEHARI_ROLLOFF and rounds[1]["order"] == 24
    assert d.info["gap_refinement"]["reached"] is True and 0.0 <= d.gap < 5e-6
