from pathlib import Path

import control as ct
import numpy as np
import pytest
from reference_cases import (
    PAPER_GAMMA_LB,
    PAPER_Q_COST,
    RESONANT,
    RESONANT_PEAK,
    RESONANT_PEAK_OMEGA,
    paper_printed_q,
)

import qdesign as qd
from qdesign import verify
from qdesign.certified.verify import cost_systems, gamma_lower_bound, grid_costs, hinf_norm
from qdesign.core.lti import zpk_to_ss

PROBLEMS = Path(__file__).resolve().parents[1] / "experiments" / "problems"

s = ct.tf("s")


def test_exact_norm_closed_form():
    c = hinf_norm(RESONANT)
    assert c.stable and c.method == "exact" and c.certified
    # an upper bound: rounded up by EXACT_MARGIN (1e-8), never below the closed form
    assert RESONANT_PEAK <= c.norm <= RESONANT_PEAK * (1 + 1.1e-8)
    np.testing.assert_allclose(c.peak_omega_rad_s, RESONANT_PEAK_OMEGA, rtol=1e-5, atol=0)
    assert c.grid_norm <= c.norm * (1 + 1e-9)
    assert 0 <= c.gap < 1e-4


def test_unstable_has_no_norm():
    # python-control's norm prints 1.0 for this L-inf norm; an unstable system has no H-inf norm
    c = hinf_norm(1 / (s - 1))
    assert not c.stable and c.norm is None and c.max_pole_real == pytest.approx(1.0, abs=1e-12)


def test_multi_output_norm():
    sys = ct.ss(ct.tf([[[1.0]], [[2.0]]], [[[1.0, 1.0]], [[1.0, 1.0]]]))
    c = hinf_norm(sys)
    assert np.sqrt(5.0) <= c.norm <= np.sqrt(5.0) * (1 + 1.1e-8)


def test_paper_asymptotic_bound(paper):
    lb = gamma_lower_bound(paper)
    np.testing.assert_allclose(lb["asymptotic"], PAPER_GAMMA_LB, rtol=1e-12, atol=0)
    assert lb["value"] >= lb["pointwise"]
    assert any("cannot both be below 1" in n for n in lb["notes"])


def test_printed_q_cost(paper):
    Q = paper_printed_q()
    certs = qd.certify(paper, Q)
    np.testing.assert_allclose(certs["eq35"].norm, PAPER_Q_COST, rtol=2e-5, atol=0)
    # the stacked cost is at least each of its rows, and at most their root-sum-square
    assert certs["eq35"].norm >= max(certs["eq29"].norm, certs["eq34"].norm) * (1 - 1e-9)
    assert certs["eq35"].norm <= np.hypot(certs["eq29"].norm, certs["eq34"].norm) * (1 + 1e-9)


def test_costs_agree_with_grid(paper):
    Q = paper_printed_q()
    w = np.logspace(-2, 5, 500)
    g = grid_costs(paper, Q, w)
    for k, sysk in cost_systems(paper, Q).items():
        resp = np.asarray(sysk(1j * w)).reshape(sysk.noutputs, 1, -1)
        np.testing.assert_allclose(np.sqrt((np.abs(resp[:, 0]) ** 2).sum(0)), g[k],
                                   rtol=1e-8, atol=1e-12, err_msg=k)


def test_unstable_q_is_reported(paper):
    Q = zpk_to_ss([], [3.0, -59.0], 100.0)
    certs = qd.certify(paper, Q)
    assert all(not c.stable and c.norm is None for c in certs.values())


def test_discrete_certificate_is_a_rigorous_bound(paper):
    Q = paper_printed_q()
    Qd = ct.c2d(Q, 1e-4, "tustin")
    cd = qd.certify(paper, Qd, ["eq35"])["eq35"]
    assert cd.method == "bound" and cd.stable and cd.certified
    np.testing.assert_allclose(cd.norm, PAPER_Q_COST, rtol=5e-3, atol=0)
    # an upper bound of the supremum: at least the cost on a 10^6-point grid of [0, Nyquist]
    w = np.concatenate([np.linspace(0.0, np.pi / 1e-4, 500_000),
                        np.logspace(-4, np.log10(np.pi / 1e-4), 500_000)])
    g = grid_costs(paper, Qd, w, keys=("eq35",))["eq35"]
    assert cd.norm >= g.max()
    # and a tight one: within the default bound tolerance (1e-6) of the best value it saw
    assert cd.norm <= cd.grid_norm * (1 + 1e-6 + 1e-8)


def test_a_q_whose_curvature_peaks_at_dc_gets_a_tight_bound(paper):
    """The local bounds of ||Q_ww|| (qdesign.certified.bound_discrete: above 1e-3, 1e-2 and
    1e-1 of Nyquist): the paper's printed Q with a lag-lead at 0.01 rad/s, sampled at 1 kHz,
    has |Q_ww| near 1e2 at DC and far less above. With the global norm alone its eq. (35)
    bound spent the 400 000-interval budget at 2% above the grid value (5.190 for 5.091)."""
    from qdesign.certified.bound_discrete import _derivative_systems, _QOnCircle
    from qdesign.core.lti import ss_response

    T = 1e-3
    Qd = ct.c2d(ct.ss(paper_printed_q() * ct.tf([1.0, 0.0101], [1.0, 0.01])), T, "tustin")
    c = qd.certify(paper, Qd, ["eq35"])["eq35"]
    assert c.method == "bound" and c.certified and "budget" not in c.note
    # above the cost on a dense grid, and within the bound tolerance (1e-6) of its best value
    w = np.concatenate([np.linspace(0.0, np.pi / T, 400_000),
                        np.logspace(-4, np.log10(np.pi / T), 400_000)])
    g = grid_costs(paper, Qd, w, keys=("eq35",))["eq35"]
    assert g.max() <= c.norm <= c.grid_norm * (1 + 1e-6 + 1e-8)
    # each local bound holds on a dense grid above its frequency, far below the global norm
    qc = _QOnCircle(Qd)
    qc.localize()
    assert len(qc.s2_above) == 3
    _, D2 = _derivative_systems(Qd)
    qww = T * T * np.abs(ss_response(D2, np.exp(1j * w * T))).ravel()
    for ws, bound in qc.s2_above:
        assert qww[w >= ws].max() <= bound
    assert qc.s2_above[-1][1] < 1e-4 * qc.S2


def test_discrete_fir_design_bound_holds_on_a_dense_grid(paper):
    d = qd.design_socp(paper, basis="fir", order=48, dt=1e-3)
    assert d.status in qd.result.SOLUTION_PRESENT and d.certified
    assert d.cost_method("eq35") == "bound"
    w = np.linspace(0.0, np.pi / 1e-3, 1_000_000)
    g = grid_costs(paper, d.Q, w, keys=("eq35",))["eq35"]
    assert d.verified_gamma >= g.max()


def test_derivative_norms_of_fir_match_ab13dd():
    from qdesign.certified.bound_discrete import _derivative_systems, derivative_norms

    taps = np.array([0.0, 0.3, -0.2, 0.5, 0.1])
    Q = ct.ss(ct.tf(taps, [1.0, 0, 0, 0, 0], 1e-3))
    fir = derivative_norms(Q)  # the FIR path: trigonometric polynomials, Bernstein bound
    D1, D2 = _derivative_systems(Q)
    exact = (ct.linfnorm(Q)[0], 1e-3 * ct.linfnorm(D1)[0], 1e-6 * ct.linfnorm(D2)[0])
    for a, b in zip(fir, exact):
        assert b * (1 - 1e-9) <= a <= b * 1.02  # a rigorous bound, within 2% of the norm


def test_slycot_failure_is_a_grid_value_not_certified(monkeypatch):
    def fail(*args, **kwargs):
        raise ValueError("QR algorithm did not converge")

    monkeypatch.setattr(ct, "linfnorm", fail)
    # the Hamiltonian test decides where ab13dd fails: a bound, above the closed-form peak
    c = hinf_norm(RESONANT)
    assert c.method == "bound" and c.certified and "did not converge" in c.note
    assert RESONANT_PEAK <= c.norm <= RESONANT_PEAK * (1 + 1e-9) * (1 + 1e-8) * (1 + 1e-12)
    # where it cannot decide either, the grid value, labelled
    import qdesign.certified.verify as v

    monkeypatch.setattr(v, "_hamiltonian_bound", lambda *a, **k: None)
    c = hinf_norm(RESONANT)
    assert c.stable and c.method == "grid" and not c.certified
    assert "did not converge" in c.note and "not certified" in c.note
    # the refined grid peak of the closed form, from below
    np.testing.assert_allclose(c.norm, RESONANT_PEAK, rtol=1e-6, atol=0)
    assert c.norm <= RESONANT_PEAK * (1 + 1e-12)


def test_balanced_retry_is_kept(monkeypatch):
    real = ct.linfnorm
    calls = []

    def first_fails(sys, tol=1e-10):
        calls.append(1)
        if len(calls) == 1:
            raise ValueError("QR algorithm did not converge")
        return real(sys, tol=tol)

    monkeypatch.setattr(ct, "linfnorm", first_fails)
    c = hinf_norm(RESONANT)
    assert c.method == "exact" and c.certified and len(calls) == 2
    assert RESONANT_PEAK <= c.norm <= RESONANT_PEAK * (1 + 1.1e-8)


def test_forced_slycot_failure_labels_the_design(monkeypatch, capsys):
    from reference_cases import paper_without_loop

    def fail(*args, **kwargs):
        raise ValueError("QR algorithm did not converge")

    # the paper's weights without its loop: the design's own certificates are what fails here
    # (a sampled loop's would spend the bound's interval budget on the fallbacks' norms)
    paper = paper_without_loop()
    # every certificate fails: ab13dd, and the two fallbacks (tested on their own below)
    monkeypatch.setattr(ct, "linfnorm", fail)
    monkeypatch.setattr(verify, "_truncation_bound", lambda *a, **k: None)
    monkeypatch.setattr(verify, "_hamiltonian_bound", lambda *a, **k: None)
    d = qd.design_socp(paper, continuous=True, order=4)
    assert d.status == qd.result.UNCERTIFIED and not d.certified
    assert d.cost_method("eq35") == "grid"
    text = str(d)
    assert "grid value, not certified" in text and "(certified)" not in text
    data = d.to_dict()
    assert data["certified"] is False and data["constraint_methods"]["eq35"] == "grid"
    assert any("not certified" in n for n in d.info["notes"])
    import qdesign.routes
    from qdesign.cli import main

    # the command line prints the same design (made once: the route returns it)
    monkeypatch.setattr(qdesign.routes, "design", lambda *a, **k: d)
    assert main(["design", "paper", "--method", "socp", "--continuous", "--order", "4"]) == 1
    out = capsys.readouterr()
    assert "grid value, not certified" in out.out and "(certified)" not in out.out
    assert "design failed: uncertified" in out.err


def test_truncation_bound_is_an_upper_bound():
    """||S|| <= ||S_r|| + 2 sum(tail) (Glover 1984), on a system with a known norm."""
    from qdesign.certified.verify import _truncation_bound
    from qdesign.core.options import CertifyOptions

    # 1/(s^2 + 0.2 s + 1) (norm 5.02519, test_exact_norm_closed_form) in series with 20 fast,
    # nearly uncontrollable modes: a realisation with small Hankel singular values to cut
    base = ct.ss(ct.tf([1.0], [1.0, 0.2, 1.0]))
    fast = ct.ss(np.diag(-np.logspace(3, 5, 20)), np.full((20, 1), 1e-6), np.ones((1, 20)),
                 [[1.0]])
    S = ct.series(fast, base)
    exact = float(ct.linfnorm(S)[0])
    opt = CertifyOptions()
    value, w_pk, order, tail = _truncation_bound(S, exact, opt, lambda v: v >= exact * (1 - 1e-9))
    assert order < S.nstates and tail <= exact * opt.norm_tol
    assert exact * (1 - 1e-9) <= value <= exact * (1 + 1e-6)
    np.testing.assert_allclose(w_pk, 1.0, rtol=0.02, atol=0)


# --- the library's door (issue #20): names resolved, arguments checked at the entry ----------

def test_entries_take_a_problem_name():
    assert qd.design_socp("paper", order=8).status == qd.result.OPTIMAL
    assert qd.lower_bound("paper").certified
    assert set(qd.certify("paper", ct.tf([10.0], [1.0, 10.0]) * ct.tf([50.0], [1.0, 50.0]),
                          keys=["eq35"])) == {"eq35"}


@pytest.mark.parametrize("call, message", [
    (lambda: qd.certify("paper", None), "Q is None"),
    (lambda: qd.certify("paper", ct.ss(-np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2)))),
     "Q must be SISO, got 2 outputs and 2 inputs"),
    (lambda: qd.certify("paper", ct.tf([1.0], [1.0, 1.0]), keys=["eq99"]),
     "eq99 is not a cost of this problem"),
    (lambda: qd.certify("paper", "not a system"), "Q is not an LTI system"),
    (lambda: qd.design_socp(3.0), "expected a qdesign Problem, a problem name or a file path"),
    (lambda: qd.design_hinf(["paper"]), "expected a qdesign Problem"),
])
def test_bad_library_arguments(call, message):
    with pytest.raises(qd.ProblemError, match=message):
        call()


def test_numpy_integers_are_orders():
    d = qd.design_socp("paper", basis="poles", order=np.int64(8), continuous=True)
    assert d.status == qd.result.OPTIMAL and d.info["order"] == 8
    # the nehari basis: 8 fixed poles and the optimum's 5
    d = qd.design_socp("paper", order=np.int64(8), continuous=True)
    assert d.status == qd.result.OPTIMAL and d.info["order"] == 13


def _hp_gain(S, w, prec=256):
    """``|S(j w)|`` (single output) in ball arithmetic: the upper end of the enclosure."""
    import flint
    from flint import acb, acb_mat

    old, flint.ctx.prec = flint.ctx.prec, prec
    try:
        n = S.nstates
        A = acb_mat([[acb(float(x)) for x in row] for row in S.A])
        B = acb_mat([[acb(float(x))] for x in S.B[:, 0]])
        C = acb_mat([[acb(float(x)) for x in S.C[0]]])
        M = acb_mat([[acb(0, float(w)) if i == j else acb(0) for j in range(n)]
                     for i in range(n)]) - A
        v = (C * M.solve(B))[0, 0] + acb(float(S.D[0, 0]))
        return float(abs(v).upper())
    finally:
        flint.ctx.prec = old


@pytest.mark.parametrize("route", ["nehari", "hinf"])
def test_no_certified_value_below_a_256_bit_evaluation(paper, route):
    """Issue #20: an exact norm is rounded up; it is never below the cost in 256-bit arithmetic
    at and around its own peak (the same float system, evaluated as enclosures)."""
    from qdesign.problem.costs import costs_for
    from qdesign.routes import design

    d = design(paper, route)
    costs = costs_for(paper)
    for key in ("eq31", "eq29"):  # single-output costs, one of them decided at a finite peak
        cert = d.info["certificates"][key]
        assert cert["method"] == "exact"
        S = costs[key].system(paper, d.Q)
        w0 = cert["peak_omega_rad_s"]
        ws = [w0] if not w0 else w0 * np.logspace(-0.02, 0.02, 21)
        worst = max(_hp_gain(S, w) for w in ws) if w0 else 0.0
        assert cert["norm"] >= worst, (route, key, cert["norm"], worst)


def _lightly_damped(seed):
    """A stable single-input, two-output system with a sharp resonance (known from ab13dd)."""
    rng = np.random.default_rng(seed)
    wn, z = 10 ** rng.uniform(-1, 3), 10 ** rng.uniform(-3, -1)
    G = ct.tf([rng.uniform(0.5, 2), wn], [1, 2 * z * wn, wn ** 2]) * ct.tf([1], [1 / (3 * wn), 1])
    H = ct.tf([rng.uniform(0.1, 1), 1], [1 / wn, 1])
    return ct.ss(ct.tf([[G.num[0][0]], [H.num[0][0]]], [[G.den[0][0]], [H.den[0][0]]]))


@pytest.mark.parametrize("seed", range(6))
def test_hamiltonian_bound_is_an_upper_bound_at_the_norm(seed):
    """The second method (issue #20): from a coarse lower start it climbs to the norm, and the
    level it certifies is above ab13dd's value by at most its tolerance."""
    from qdesign.certified.verify import _gain_on, _hamiltonian_bound, _linfnorm
    from qdesign.core.grid import system_grid
    from qdesign.core.options import CertifyOptions

    sys = _lightly_damped(seed)
    exact, _, failure = _linfnorm(sys, 1e-12)
    assert not failure
    opt = CertifyOptions()
    start = float(np.max(_gain_on(sys, system_grid(sys, 300))))  # a grid value: below
    bound, _ = _hamiltonian_bound(sys, start, None, opt, lambda w: _gain_on(sys, w))
    tol = max(opt.norm_tol, 1e-9)
    top = max(exact * (1 + tol) ** 2, np.linalg.norm(sys.D, 2) * (1 + 1e-6))  # see the level
    assert exact * (1 - 1e-12) <= bound <= top * (1 + 1e-12)


@pytest.mark.parametrize("in_z", [False, True], ids=["continuous", "in_z"])
def test_where_ab13dd_misreads_the_hamiltonian_test_decides(monkeypatch, in_z):
    """ab13dd made to read 10% low and the balanced truncation made to give up: the norm is
    still certified (method bound), above the true norm and within 1e-8 of it. In z the same
    through s = (z - 1)/(z + 1) (the same norm), the gains checked on the discrete system
    itself (before, a discrete norm ab13dd read low was a grid value: the Hamiltonian test was
    continuous only), its peak mapped back to rad/s below Nyquist."""
    import qdesign.certified.verify as v

    sys = _lightly_damped(3)
    dt = 0.2 / float(np.max(np.abs(ct.poles(sys))))  # the resonance well below Nyquist
    if in_z:
        sys = ct.c2d(sys, dt, "zoh")
    true, _, _ = v._linfnorm(sys, 1e-12)
    real = v._linfnorm
    monkeypatch.setattr(v, "_linfnorm", lambda s, tol: (lambda r: (0.9 * r[0], r[1], r[2]))(
        real(s, tol)))
    monkeypatch.setattr(v, "_truncation_bound", lambda *a, **k: None)
    c = v.hinf_norm(sys)
    assert c.method == "bound" and c.certified and "Hamiltonian test" in c.note
    # above by at most the test's level step (norm_tol, 1e-9 at least) and EXACT_MARGIN (1e-8)
    assert true <= c.norm <= true * (1 + 1e-9) * (1 + 1e-8) * (1 + 1e-12)
    if in_z:
        assert 0 < c.peak_omega_rad_s < np.pi / dt


def test_the_bilinear_map_keeps_the_response_on_the_circle():
    from qdesign.certified.verify import _bilinear_ss

    dt = 1e-3
    sys = ct.c2d(_lightly_damped(1), dt, "zoh")
    theta = np.linspace(0.01, np.pi - 0.01, 50)
    want = np.asarray(sys(np.exp(1j * theta)))[:, 0, :]
    got = np.asarray(_bilinear_ss(sys)(1j * np.tan(theta / 2)))[:, 0, :]
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)


def test_truncation_bound_in_z_is_an_upper_bound():
    """Discrete balanced truncation (slycot's ab09ad with dico 'D'; 'C' was passed for every
    system, and a discrete one was never bounded): ||S|| <= ||S_r|| + 2 sum(tail)."""
    from qdesign.certified.verify import _truncation_bound
    from qdesign.core.options import CertifyOptions

    base = ct.ss(ct.tf([1.0], [1.0, 0.2, 1.0]))
    fast = ct.ss(np.diag(-np.logspace(1, 2, 12)), np.full((12, 1), 1e-6), np.ones((1, 12)),
                 [[1.0]])
    S = ct.c2d(ct.series(fast, base), 0.01, "zoh")
    exact = float(ct.linfnorm(S)[0])
    opt = CertifyOptions()
    value, w_pk, order, tail = _truncation_bound(S, exact, opt, lambda v: v >= exact * (1 - 1e-9))
    assert order < S.nstates and tail <= exact * opt.norm_tol
    assert exact * (1 - 1e-9) <= value <= exact * (1 + 1e-6)


def test_the_nehari_q_flat_eq35_is_read_again_where_ab13dd_reads_low(paper):
    """Issue #30: ab13dd at tol 1e-10 read the Nehari Q's flat eq. (35) as 5.051066 where the
    gain at a grid point is 5.051094 (5.5e-6 above): the exact norm read again at tol 1e-12
    (5.0510942 on this machine) is certified, never the low reading: the value is asserted
    against a dense grid of the same system (at or above its peak, within 1e-6 of it), not
    against one machine's digits; the 50-digit check is the 256-bit test above."""
    from qdesign.certified.verify import _gain_on
    from qdesign.problem.costs import costs_for
    from qdesign.routes import design

    d = design(paper, "nehari")
    cert = d.info["certificates"]["eq35"]
    assert cert["method"] == "exact"
    S = costs_for(paper)["eq35"].system(paper, d.Q)
    w = np.logspace(2, 7, 20001)
    dense = float(np.max(_gain_on(ct.ss(S), w)))
    assert dense <= cert["norm"] <= dense * (1 + 1e-6)  # the low reading was 5.5e-6 below


def test_ab13dd_low_at_every_tolerance_is_decided_by_the_hamiltonian_test(monkeypatch):
    """ab13dd made to read 4e-6 low at every tolerance (within grid_excess_rtol 1e-5 of the
    grid, which an earlier check took for rounding): the grid shows it, the Hamiltonian test
    certifies a value at or above the true norm; with that test undecided too, the value is
    the refined grid peak, labelled grid and not certified."""
    import qdesign.certified.verify as v

    sys = _lightly_damped(1)
    true, _, _ = v._linfnorm(sys, 1e-12)
    real = ct.linfnorm
    monkeypatch.setattr(ct, "linfnorm", lambda s, tol=1e-10: (lambda r: (
        r[0] * (1 - 4e-6), r[1]))(real(s, tol=tol)))
    c = v.hinf_norm(sys)
    assert c.method == "bound" and c.certified and "below the grid" in c.note
    assert true <= c.norm <= true * (1 + 1e-6) * (1 + 1e-8) * (1 + 1e-12)
    monkeypatch.setattr(v, "_hamiltonian_bound", lambda *a, **k: None)
    c = v.hinf_norm(sys)
    assert c.method == "grid" and not c.certified and "not certified" in c.note
    assert c.norm <= true * (1 + 1e-12)



def test_ab13dd_low_on_a_large_realisation_its_balanced_truncation_decides(monkeypatch):
    """ab13dd made to read 4e-6 low on the full realisation only (as it read 1e-8 low on the
    513-state eq. (35) of an order-128 poles Q on a Zen 5 EPYC) and the Hamiltonian test
    undecided: the balanced truncation, read to EXACT_MARGIN, bounds the norm from above.
    The system: the resonance of _lightly_damped in series with 20 fast, nearly
    uncontrollable modes (Hankel singular values below 1e-9), so S_r has fewer states."""
    import qdesign.certified.verify as v

    base = _lightly_damped(2)
    fast = ct.ss(np.diag(-np.logspace(4, 6, 20)), np.full((20, 1), 1e-6), np.ones((1, 20)),
                 [[1.0]])
    sys = ct.series(base, fast)
    true, _, _ = v._linfnorm(sys, 1e-12)
    real = ct.linfnorm
    monkeypatch.setattr(ct, "linfnorm", lambda s, tol=1e-10: (lambda r: (
        r[0] * (1 - 4e-6 * (s.nstates == sys.nstates)), r[1]))(real(s, tol=tol)))
    monkeypatch.setattr(v, "_hamiltonian_bound", lambda *a, **k: None)
    c = v.hinf_norm(sys)
    assert c.method == "bound" and c.certified, c.note
    assert "balanced truncation" in c.note and "below the grid" in c.note
    assert true * (1 - 1e-9) <= c.norm <= true * (1 + 1e-6)


def test_a_hamiltonian_undecided_below_1e_5_bounds_the_norm_at_1e_5(monkeypatch):
    """The last level tried, 1e-5 above the largest gain known: with ab13dd made to read 4e-6
    low, the truncation giving up and the Hamiltonian test undecided at every tighter level,
    the norm is still bounded (method bound), at or above the true norm, at most 1e-5 (and
    EXACT_MARGIN) above it."""
    import qdesign.certified.verify as v

    sys = _lightly_damped(4)
    true, _, _ = v._linfnorm(sys, 1e-12)
    real_norm, real_ham = ct.linfnorm, v._hamiltonian_bound
    monkeypatch.setattr(ct, "linfnorm", lambda s, tol=1e-10: (lambda r: (
        r[0] * (1 - 4e-6), r[1]))(real_norm(s, tol=tol)))
    monkeypatch.setattr(v, "_truncation_bound", lambda *a, **k: None)
    monkeypatch.setattr(v, "_hamiltonian_bound", lambda *a, tol=None, **k: None
                        if tol is None or tol < 1e-5 else real_ham(*a, tol=tol, **k))
    c = v.hinf_norm(sys)
    assert c.method == "bound" and c.certified, c.note
    assert true <= c.norm <= true * (1 + 1e-5) * (1 + 1e-8) * (1 + 1e-12)


def test_a_norm_just_above_the_feedthrough_of_a_large_q_is_certified():
    """rd1_lag's eq. (29) with an order-128 poles Q on a 20000-point grid: 2e-8 above
    sigma_max(D) = 0.5 (W_PD(inf)) at 4.2e5 rad/s, 129 states. On a Zen 5 EPYC ab13dd read
    0.5 and the Hamiltonian test was undecided to 1e-6 (slow eigenvalues inside its rounding
    estimate): a grid value, status uncertified. Certified now, against python-control's
    response of the factors on a dense grid: at or above it, within 2e-5."""
    rd1 = qd.load_problem(str(PROBLEMS / "rd1_lag.toml"))
    d = qd.design_socp(rd1, order=128, n_grid=20000, continuous=True)
    assert d.status == qd.result.OPTIMAL and d.certified
    c = d.info["certificates"]["eq29"]
    w = np.concatenate([np.logspace(-3, 8, 20001),  # and densely around the certified peak
                        c["peak_omega_rad_s"] * np.logspace(-0.5, 0.5, 4001)])
    q = ct.frequency_response(d.Q, w).complex.ravel()
    dense = float(np.max(np.abs(ct.frequency_response(rd1.W_PD, w).complex.ravel() * (1 - q))))
    assert c["certified"] and dense * (1 - 1e-9) <= c["norm"] <= dense * (1 + 2e-5)

# --- [[plants]] of a double integrator: integrators the DOB's model shares ---------------------

DI_PLANTS = """
[[plants]]
name = "heavier"
num = [1.0]
den = [0.012, 0.0, 0.0]     # the mass 20% above the model's

[[plants]]
name = "lagging"
num = [1.0]
den = [2e-5, 0.01, 0.0, 0.0]  # an actuator lag of 2 ms the model lacks
"""


@pytest.fixture(scope="module")
def integrator_plants():
    from qdesign.problem import problem_from_toml_text

    root = __import__("pathlib").Path(__file__).parents[1]
    text = (root / "experiments/problems/double_integrator_1khz.toml").read_text()
    return problem_from_toml_text(text + DI_PLANTS)


def test_plants_sharing_the_models_integrators_are_certified_in_the_sampled_loop(
        integrator_plants, tmp_path):
    # both plants' sampled Delta_d Q_d are stable transfer functions, though their series
    # realisation z^-D P_d F_y - Q_d keeps the poles at z = 1 that F_y's zeros cancel; before,
    # the design ended solver_error (a cone scaled by 1e17 at Nyquist, where phi = 0) and then
    # "the realised Q is unstable" (the exact norm refused the realisation)
    from qdesign.problem.costs import sampled_plant_error

    p = integrator_plants
    d = qd.design_socp(p)
    assert d.status == "optimal", d.info.get("error")
    dob = d.discretize(d.dt, problem=p)
    # up to just below Nyquist: there Q_d's zero at z = -1 meets Delta_d's pole (P_nd's zero)
    # and the product of the two responses is 0 * inf, where the realisation is exact
    w = np.linspace(np.pi / d.dt / 20000, np.pi / d.dt * (1 - 1e-4), 20000)
    q = np.asarray(dob.Q_d(np.exp(1j * w * d.dt))).ravel()
    for name, P, _ in p.plants:
        c = d.info["certificates"][f"rs:{name}"]
        assert c["certified"] and c["method"] == "exact", c
        assert "removed from the realisation" in c["note"]
        # the exact norm against the frequency response of Delta_d on a dense grid: at least
        # the grid's peak (to rounding), and within 1e-3 of it
        grid = float(np.max(np.abs(sampled_plant_error(p, P, w, d.dt) * q)))
        assert grid * (1 - 1e-9) <= c["norm"] <= grid * (1 + 1e-3)
        assert c["norm"] < 1.0
    # outside the design code: the loop built from the design's filters as second-order
    # sections (float64, what an export writes) around each plant, every state kept, is
    # stable with room (measured radii 0.9956 and 0.9956)
    import types

    from test_loop_design import exported_loop_parts

    from qdesign.core.discrete import sos_of

    data = {"dt": d.dt, "filters": {"Q": {"sos": sos_of(dob.Q_d).tolist()},
                                    "Q_Pn_inv": {"sos": sos_of(dob.Q_Pn_inv).tolist()}}}
    for name, P, _ in p.plants:
        Pd, K, delay = exported_loop_parts(
            types.SimpleNamespace(plant=P, controller=p.controller, loop=p.loop), data)
        closed = ct.feedback(ct.series(delay, Pd), K)
        assert float(np.max(np.abs(np.linalg.eigvals(closed.A)))) < 1.0 - 1e-3, name


def test_an_exported_double_integrator_keeps_its_plants_conditions(integrator_plants, tmp_path):
    # F_y's double zero at z = 1 split by 1e-6 in its sections (the shipped Delta_d Q_d kept
    # the plants' integrators: the export was refused); now the sections hold it exactly
    # (sos_of's exact_zeros), the factor is divided out of F_y and P_d before the product,
    # and the export writes filters whose conditions are certified
    import json
    import types

    from test_loop_design import exported_loop_parts

    from qdesign.cli import main
    from qdesign.problem.costs import sampled_plant_error

    p = integrator_plants
    d = qd.design_socp(p)
    src = tmp_path / "d.json"
    src.write_text(d.to_json())
    out = tmp_path / "exp"
    assert main(["export", str(src), "--out", str(out)]) == 0
    data = json.loads((out / "filters.json").read_text())
    # the double zero at z = 1, exactly, in one section of F_y: k (1 - 2 z^-1 + z^-2), whichever
    # section zpk2sos gives the gain (k times 1 and -2 is exact in floating point)
    assert sum(1 for r in data["filters"]["Q_Pn_inv"]["sos"]
               if r[1] == -2.0 * r[0] and r[2] == r[0]) == 1
    # each condition as exported against Delta_d Q_d of the exported sections on a dense grid
    # to DC (its peak there: 0.1659048 for the heavier mass), from below to 1e-4 above (the
    # realisation near DC is accurate to a few 1e-6, export.CANCELLED_RTOL); the design's
    # value within the same
    from qdesign.core.discrete import sos_response

    w = np.concatenate([[1e-6], np.logspace(-4, np.log10(np.pi / d.dt * (1 - 1e-4)), 20000)])
    z = np.exp(1j * w * d.dt)
    q = sos_response(np.array(data["filters"]["Q"]["sos"]), z)
    for name, P, _ in p.plants:
        v = data["costs"]["implemented"][f"rs:{name}"]
        grid = float(np.max(np.abs(sampled_plant_error(p, P, w, d.dt) * q)))
        assert grid * (1 - 1e-9) <= v <= grid * (1 + 1e-4), (name, v, grid)
        assert abs(v / d.constraints[f"rs:{name}"] - 1) <= 1e-4
    # outside the design code: the loop from the written sections around each plant is
    # stable with room (measured 0.9966 and 0.9965)
    for name, P, _ in p.plants:
        Pd, K, delay = exported_loop_parts(
            types.SimpleNamespace(plant=P, controller=p.controller, loop=p.loop), data)
        closed = ct.feedback(ct.series(delay, Pd), K)
        assert float(np.max(np.abs(np.linalg.eigvals(closed.A)))) < 1.0 - 1e-3, name


def test_an_export_that_leaves_a_plant_condition_unbounded_is_refused(integrator_plants,
                                                                     tmp_path, capsys):
    # a continuous Q of the double integrator runs as ZOH(Q P_n^-1), whose zeros at z = 1 do
    # not cancel the plants' integrators (the next test): the shipped Delta_d Q_d has a pole
    # there. One line, exit 2, nothing written (it was an internal error)
    from qdesign.cli import main

    src = tmp_path / "d.json"
    src.write_text(qd.design_socp(integrator_plants, continuous=True).to_json())
    out = tmp_path / "exp"
    assert main(["export", str(src), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "without a finite bound" in err and "rs:" in err
    assert not out.exists()


def test_a_pole_the_sampled_loop_keeps_gets_no_bound_and_a_note(integrator_plants):
    # a continuous Q runs with ZOH(Q P_n^-1) (the sampled P_n has its zero on the circle),
    # whose zeros at z = 1 do not cancel the plants' double integrator: Delta_d Q_d keeps a
    # pole there (its residue 1e-6 of the realisation's scale, not rounding). Named, never a
    # crash (it was a TypeError in the implemented costs)
    d = qd.design_socp(integrator_plants, continuous=True)
    imp = d.info["implemented"]
    assert set(imp["unbounded"]) == {"rs:heavier", "rs:lagging"}
    assert imp["costs"]["rs:heavier"] is None and imp["change"]["rs:heavier"] is None
    assert imp["certified"] is False
    assert any("rs:heavier has no finite bound in the loop that runs" in n
               for n in d.info["notes"])
