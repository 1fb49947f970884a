import warnings
from pathlib import Path

import control as ct
import numpy as np
import pytest
from reference_cases import OWN_PROBLEMS, PAPER_HINF_LIMIT, PAPER_TOML

import qdesign as qd
from qdesign import problem_from_toml_text
from qdesign.certified.verify import grid_costs
from qdesign.core.grid import log_grid
from qdesign.core.lti import relative_degree
from qdesign.core.options import SocpOptions
from qdesign.routes.basis import fir_basis, kautz_basis, laguerre_basis, poles_basis


@pytest.fixture(scope="module", params=sorted(OWN_PROBLEMS))
def own(request):
    p = problem_from_toml_text(OWN_PROBLEMS[request.param], name=request.param)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        h = qd.design_hinf(p)
    return p, h


def _dense_check(problem, d, factor=10):
    """The certificate holds on a grid `factor` times denser than the design grid."""
    lo = min(s["grid_points"] for s in d.info["iterations"])
    band = qd.grid.band_rad_s(problem)
    w = log_grid(band[0] / 10, band[1] * 1e3, factor * lo)
    g = grid_costs(problem, d.Q, w)["eq35"]
    assert g.max() <= d.verified_gamma * (1 + 1e-9)


def test_paper_default_within_0p1_percent(paper):
    d = qd.design_socp(paper, continuous=True)
    assert d.status == qd.result.OPTIMAL and d.stable
    assert d.relative_degree >= paper.relative_degree
    # issue #3: within 0.1% of the hinfsyn optimum with rho -> 0 (about 5.051)
    np.testing.assert_allclose(d.verified_gamma, PAPER_HINF_LIMIT, rtol=1e-3, atol=0)
    assert d.verified_gamma >= d.gamma_lower_bound
    assert d.info["within_tolerance"] and d.verified_gamma <= d.gamma * (1 + 1e-3)
    _dense_check(paper, d)


def test_own_problems_against_hinf(own):
    p, h = own
    assert h.stable
    ref = h.info["gamma_rho_limit_estimate"]
    d = qd.design_socp(p)
    # rd2_resonant_weight sits on its asymptotic bound (gamma = |W_PD(inf)| = 0.5) and Clarabel
    # reports it optimal_inaccurate: reported as such, and certified all the same
    assert d.status in qd.result.SOLUTION_PRESENT and d.stable
    assert d.relative_degree >= p.relative_degree
    assert relative_degree(d.Q) == d.relative_degree
    assert d.verified_gamma >= d.gamma_lower_bound
    _dense_check(p, d)
    # within 0.5% of hinfsyn's optimum (its gamma at the smallest rho, an upper bound on the
    # eq. (35) infimum), or better
    assert d.verified_gamma <= ref * (1 + 5e-3)
    if h.info["rho_converged"]:
        # and never below it beyond tolerance
        assert d.verified_gamma >= ref * (1 - 1e-3)
    else:
        # hinfsyn broke down before its limit (rd3: its gamma stalls 6% up, and drops no further
        # at rho < 1e-7); the asymptotic lower bound then certifies the socp design instead
        assert d.verified_gamma <= d.gamma_lower_bound * (1 + 1e-2)


@pytest.mark.parametrize("basis, kwargs", [
    ("poles", {}), ("laguerre", {}), ("kautz", {}), ("fir", {"dt": 1e-3}),
    ("laguerre", {"dt": 1e-3}),
])
def test_64_terms_solve(paper, basis, kwargs):
    d = qd.design_socp(paper, basis=basis, order=64, **kwargs, **(
        {} if "dt" in kwargs else {"continuous": True}))
    assert d.status in qd.result.SOLUTION_PRESENT, d.info
    assert d.stable and d.verified_gamma >= PAPER_HINF_LIMIT * (1 - 1e-3)
    if kwargs.get("dt"):
        assert ct.isdtime(d.Q, strict=True) and d.relative_degree >= 1
    else:
        assert d.relative_degree >= 2


def test_hard_eq29_is_infeasible_and_says_why(paper):
    d = qd.design_socp(paper, continuous=True, formulation="separate", hard=["eq29"])
    assert d.status == qd.result.INFEASIBLE and d.Q is None
    assert "|W_PD(inf)| = 5" in d.info["error"]


def test_separate_soft_matches_eq29(paper):
    d = qd.design_socp(paper, continuous=True, formulation="separate", hard=["eq34"])
    assert d.status == qd.result.OPTIMAL
    assert d.constraints["eq34"] <= 1 + 1e-3
    np.testing.assert_allclose(d.verified_gamma, d.constraints["eq29"], rtol=1e-12, atol=0)


def test_q0_equals_one(paper):
    d = qd.design_socp(paper, continuous=True, q0=True)
    assert d.status == qd.result.OPTIMAL
    np.testing.assert_allclose(float(ct.dcgain(d.Q)), 1.0, rtol=0, atol=1e-6)
    assert d.verified_gamma >= PAPER_HINF_LIMIT


@pytest.mark.xdist_group("closed_loop")  # one worker makes the shared design
def test_closed_loop_formulation(paper_closed_loop):
    d = paper_closed_loop
    # Clarabel may end this one optimal_inaccurate; it is reported so, and certified
    assert d.status in qd.result.SOLUTION_PRESENT
    assert d.constraints["eq31"] <= 1 + 1e-3
    # eq. (27) can not go below |W_P(inf)| = 3.333 (S_clo -> 1 at high frequency)
    assert d.constraints["eq27"] >= 3.333 * (1 - 1e-6)


def test_unknown_basis_and_formulation(paper):
    with pytest.raises(qd.ProblemError, match="unknown basis 'foo'"):
        qd.design_socp(paper, continuous=True, basis="foo")
    with pytest.raises(qd.ProblemError, match="unknown formulation 'bar'"):
        qd.design_socp(paper, continuous=True, formulation="bar")
    with pytest.raises(qd.ProblemError, match="the fir basis is discrete"):
        qd.design_socp(paper, continuous=True, basis="fir")


def test_bases_have_their_relative_degree():
    bases = (poles_basis(1.0, 1e3, 5, 3), laguerre_basis(10.0, 5, 2), kautz_basis(10.0, 0.5, 6, 2))
    for b in bases:
        for k in range(b.size):
            assert relative_degree(b.realize(np.eye(b.size)[k])) >= b.relative_degree
    f = fir_basis(6, 1e-3)
    assert all(relative_degree(f.realize(np.eye(6)[k])) == k + 1 for k in range(6))


def test_laguerre_is_orthonormal():
    b = laguerre_basis(100.0, 4, 1)
    w = np.linspace(-1e6, 1e6, 2_000_001)
    P = b.evaluate(w)
    G = (P.T @ P.conj()).real * (w[1] - w[0]) / (2 * np.pi)
    np.testing.assert_allclose(G, np.eye(4), rtol=0, atol=2e-3)


def test_inaccurate_is_not_success_cvxpy(paper, monkeypatch):
    import cvxpy as cp

    def fake_solve(self, *args, **kwargs):
        for v in self.variables():
            v.value = np.full(v.shape, 0.01) if v.shape else 5.0
        self._status = cp.OPTIMAL_INACCURATE
        return 5.0

    monkeypatch.setattr(cp.Problem, "solve", fake_solve)
    d = qd.design_socp(paper, continuous=True, order=8, backend="cvxpy")
    assert d.status != qd.result.OPTIMAL
    attempts = d.info["iterations"][0]["attempts"]
    assert [a["status"] for a in attempts] == ["optimal_inaccurate", "optimal_inaccurate"]


class _FakeSolution:
    def __init__(self, sol, status):
        self.x, self.iterations, self.solve_time = sol.x, sol.iterations, sol.solve_time
        self.status = status


def _clarabel_reporting(status, monkeypatch):
    """Make Clarabel itself (third-party) end with ``status`` (its real solution kept)."""
    import clarabel

    real = clarabel.DefaultSolver

    class Solver:
        def __init__(self, *args):
            self.inner = real(*args)

        def solve(self):
            return _FakeSolution(self.inner.solve(), status)

    monkeypatch.setattr(clarabel, "DefaultSolver", Solver)


def test_inaccurate_is_not_success_clarabel(paper, monkeypatch):
    _clarabel_reporting("AlmostSolved", monkeypatch)
    d = qd.design_socp(paper, continuous=True, order=8)
    assert d.status == qd.result.INACCURATE
    assert [a["status"] for a in d.info["iterations"][0]["attempts"]] == ["AlmostSolved"] * 2
    assert "inaccurate" in d.info["status_reason"]


def test_solver_failure_is_reported(paper, monkeypatch):
    _clarabel_reporting("NumericalError", monkeypatch)
    d = qd.design_socp(paper, continuous=True, order=8)
    assert d.status == qd.result.SOLVER_ERROR and d.Q is None and d.verified_gamma is None
    assert "NumericalError" in d.info["error"]


def test_grid_socp_goes_through_the_retry(paper, monkeypatch):
    from qdesign.routes.socp import GridSOCP, make_basis

    _clarabel_reporting("AlmostSolved", monkeypatch)
    res = GridSOCP(paper, make_basis(paper, order=8), np.logspace(-2, 6, 100)).solve()
    assert res.status == qd.result.INACCURATE
    assert [a["status"] for a in res.info["attempts"]] == ["AlmostSolved"] * 2


def test_a_retry_never_repeats_a_solve(paper, monkeypatch):
    """The exchange's rounds solve unscaled cones without retry; its last round, inaccurate, is
    retried with the other scaling only (the same solve again ends where it did)."""
    from qdesign.core.cone import cone_program
    from qdesign.routes.solvers import SCALE_POWERS, clarabel_backend

    real, seen = clarabel_backend.solve, []

    def solve(terms, T, keep, equalities, scale_power, opts):
        cp = cone_program(terms, T, keep, equalities, scale_power)
        seen.append((cp.A.shape, cp.A.data.tobytes(), cp.b.tobytes(), scale_power))
        status, x, info = real(terms, T, keep, equalities, scale_power, opts)
        return ("AlmostSolved" if scale_power == SCALE_POWERS[0] else status), x, info

    monkeypatch.setattr(clarabel_backend, "solve", solve)
    d = qd.design_socp(paper, options=SocpOptions(exchange_min_points=200))  # by exchange
    assert len(seen) == len(set(seen)) and d.info["iterations"][0]["exchange_rounds"] >= 2
    # the last round: the first scaling (made inaccurate), then the other one only (its own
    # status is Clarabel's: solved here, possibly almost solved elsewhere)
    attempts = d.info["iterations"][0]["attempts"]
    assert [a["scale_power"] for a in attempts] == list(SCALE_POWERS)
    assert attempts[0]["status"] == "AlmostSolved"
    assert d.status in qd.result.SOLUTION_PRESENT and d.certified


def test_a_stalled_solve_is_retried_at_the_other_scaling(paper, monkeypatch):
    """Clarabel stopping for lack of progress (InsufficientProgress) at the first scaling: the
    other scaling is tried, as for an inaccurate solve (a belt axis with a step envelope and
    an rms bound stalled on one machine's BLAS and solved there at 0.5); stalled at both, the
    design is a solver error that names it."""
    from qdesign.routes.solvers import SCALE_POWERS, clarabel_backend

    real = clarabel_backend.solve

    def stall_first(terms, T, keep, equalities, scale_power, opts):
        status, x, info = real(terms, T, keep, equalities, scale_power, opts)
        return ("InsufficientProgress" if scale_power == SCALE_POWERS[0] else status), x, info

    monkeypatch.setattr(clarabel_backend, "solve", stall_first)
    d = qd.design_socp(paper, continuous=True, order=8)
    attempts = d.info["iterations"][0]["attempts"]
    assert [a["scale_power"] for a in attempts] == list(SCALE_POWERS)
    assert attempts[0]["status"] == "InsufficientProgress"
    assert d.status in qd.result.SOLUTION_PRESENT and d.certified

    _clarabel_reporting("InsufficientProgress", monkeypatch)
    d = qd.design_socp(paper, continuous=True, order=8)
    assert d.status == qd.result.SOLVER_ERROR and d.Q is None
    assert [a["status"] for a in d.info["iterations"][0]["attempts"]] == \
        ["InsufficientProgress"] * 2
    assert "InsufficientProgress" in d.info["error"]


@pytest.mark.parametrize("formulation, hard", [("eq35", ()), ("separate", ("eq34",))])
def test_backends_agree(paper, formulation, hard):
    a = qd.design_socp(paper, continuous=True, order=12, formulation=formulation, hard=hard)
    b = qd.design_socp(paper, continuous=True, order=12, formulation=formulation, hard=hard,
                       backend="cvxpy")
    # the same grid optimum; the certified values of (possibly different) optimal theta agree
    # to the certificate tolerance (the separate optimum is degenerate: eq29 sits at 5)
    np.testing.assert_allclose(a.gamma, b.gamma, rtol=1e-6, atol=0)
    np.testing.assert_allclose(a.verified_gamma, b.verified_gamma, rtol=1e-3, atol=0)


MULTI = PAPER_TOML + (
    # G_v with the viscous friction of the other direction: a slower, lower-gain axis
    "[[plants]]\nname = 'ccw'\nnum = [2.0]\nden = [9.0e-5, 0.091, 1.0]\n"
    "[[plants]]\nname = 'fast'\nnum = [2.6]\nden = [6.0e-5, 0.061, 1.0]\n"
)


def test_multi_model_robust_stability():
    p = problem_from_toml_text(MULTI, name="multi")
    assert [n for n, _, _ in p.plants] == ["ccw", "fast"]
    d = qd.design_socp(p)  # in z, at the derived dt its controller's loop runs at
    assert d.status in qd.result.SOLUTION_PRESENT and d.stable and d.dt == p.dt_s
    for name in ("ccw", "fast"):
        assert d.constraints[f"rs:{name}"] <= 1 + 1e-3
    # Delta_i = P_i/P_n - 1 on a grid up to Nyquist, against the certified value
    w = np.logspace(-2, np.log10(np.pi / d.dt), 4000)
    for name, P_i, _ in p.plants:
        delta = qd.lti.freqresp(P_i, w) / qd.lti.freqresp(p.plant, w) - 1
        g = np.abs(delta * qd.lti.freqresp(d.Q, w)).max()
        assert g <= d.constraints[f"rs:{name}"] * (1 + 1e-9)


def test_multi_model_tight_enough_to_bind():
    # a plant 3x off in gain: |Delta| = 2 at low frequency, so |Q| <= 1/2 there
    text = PAPER_TOML + "[[plants]]\nname = 'x3'\nnum = [6.6]\nden = [7.5e-5, 0.076, 1.0]\n"
    d = qd.design_socp(problem_from_toml_text(text))
    assert d.constraints["rs:x3"] <= 1 + 1e-3
    assert abs(float(ct.dcgain(d.Q))) <= 0.5 * (1 + 1e-3)
    free = qd.design_socp(problem_from_toml_text(PAPER_TOML))
    assert d.verified_gamma > free.verified_gamma  # the extra model costs performance


@pytest.mark.parametrize("extra, message", [
    ("[[plants]]\nnum = [1.0]\nden = [1.0, 1.0]\n", "relative degree 1, below P_n's 2"),
    ("[[plants]]\nnum = [2.2]\nden = [7.5e-5, 0.076, 1.0]\n", "equals the nominal plant"),
    ("[[plants]]\nnum = [1.0]\nden = [1.0, -1.0, 1.0]\n", "Delta = P/P_n - 1 has poles in the"),
    ("[[plants]]\nname = 'a'\nnum = [1.0]\nden = [1.0, 1.0, 1.0]\n"
     "[[plants]]\nname = 'a'\nnum = [2.0]\nden = [1.0, 1.0, 1.0]\n", "duplicate name 'a'"),
    ("plants = 3\n", "plants must be an array of tables"),
])
def test_bad_extra_plants(extra, message):
    text = extra + PAPER_TOML if extra.startswith("plants =") else PAPER_TOML + extra
    with pytest.raises(qd.ProblemError, match=message):
        problem_from_toml_text(text)


# slow (13 s: eq. (32) on the whole grid); eq. (31) held by a formulation is tested at small
# size by test_closed_loop_formulation
@pytest.mark.slow
def test_pointwise_formulation_implies_eq31(paper):
    d = qd.design_socp(paper, continuous=True, formulation="pointwise")
    assert d.status in qd.result.SOLUTION_PRESENT
    # eq. (32) pointwise bounds |W_M T_clo| <= 1 by the triangle inequality
    assert d.constraints["eq31"] <= 1 + 1e-3
    # eq. (27) cannot go below |W_P(inf)| = 3.333
    assert d.constraints["eq27"] >= 3.333 * (1 - 1e-6)


def test_discrete_kautz(paper):
    d = qd.design_socp(paper, basis="kautz", order=16, dt=1e-3)
    assert d.status in qd.result.SOLUTION_PRESENT and ct.isdtime(d.Q, strict=True)
    assert d.relative_degree >= 1 and d.stable


def test_grid_resolve_with_new_weights(paper):
    from qdesign.routes.socp import GridSOCP, make_basis

    g = GridSOCP(paper, make_basis(paper), np.logspace(-3, 7, 100))
    base = g.solve()
    tighter = g.solve(W_PD=ct.tf([5.0, 450.0], [1.0, 5.0]))  # DC weight 90 instead of 60
    assert base.status == tighter.status == qd.result.OPTIMAL
    assert tighter.gamma > base.gamma
    np.testing.assert_allclose(base.gamma, PAPER_HINF_LIMIT, rtol=1e-3, atol=0)
    with pytest.raises(qd.ProblemError, match="unknown weights: W_X"):
        g.solve(W_X=ct.tf([1.0], [1.0]))


def test_pole_above_nyquist_is_refused(paper):
    with pytest.raises(qd.ProblemError, match="above Nyquist"):
        qd.design_socp(paper, basis="laguerre", dt=1e-3, pole=1e4)


# --- measured frequency responses (issue #9) ------------------------------------------------

def _sweep(num, den, freqs):
    P = ct.tf(num, den)
    return [complex(P(2j * np.pi * f)) for f in freqs]


FREQS = [0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0]


def _measured_problem(tmp_path, gain=2.6):
    # CCW: the viscous friction of the other direction; a second sweep inline, of a stiffer
    # axis with more gain (both plausible sine sweeps of G_v)
    ccw = _sweep([2.0], [9.0e-5, 0.091, 1.0], FREQS)
    fast = _sweep([gain], [6.0e-5, 0.061, 1.0], FREQS)
    csv = "freq_hz,re,im\n" + "".join(f"{f},{v.real},{v.imag}\n" for f, v in zip(FREQS, ccw))
    (tmp_path / "axis_ccw.csv").write_text(csv)
    text = PAPER_TOML + (
        "[[measurements]]\nname = 'ccw'\nfile = 'axis_ccw.csv'\n"
        f"[[measurements]]\nname = 'fast'\nfreq_hz = {FREQS}\n"
        f"re = {[v.real for v in fast]}\nim = {[v.imag for v in fast]}\n")
    path = tmp_path / "measured.toml"
    path.write_text(text)
    return path


def test_measured_responses_are_imposed_and_hold_from_the_json(tmp_path):
    import json

    path = _measured_problem(tmp_path)
    p = qd.load_problem(path)
    assert [m.name for m in p.measurements] == ["ccw", "fast"]
    d = qd.design_socp(p, continuous=True)
    assert d.status in qd.result.SOLUTION_PRESENT and d.certified
    assert d.cost_method("rs:ccw") == "data" and d.cost_method("rs:fast") == "data"
    # re-evaluated from the JSON's Q: every measured point satisfies |Delta_i Q| <= 1
    data = json.loads(d.to_json())
    Q = qd.lti.ss_from_dict(data["q_ss"])
    for m in p.measurements:
        delta = m.response / qd.lti.freqresp(p.plant, m.omega_rad_s) - 1
        vals = np.abs(delta * qd.lti.freqresp(Q, m.omega_rad_s))
        assert vals.max() <= 1 + 1e-3, m.name
        np.testing.assert_allclose(vals.max(), data["constraints"][f"rs:{m.name}"], rtol=1e-9,
                                   atol=0)


def test_an_impossible_measured_requirement_is_infeasible(tmp_path):
    # a measured plant of the opposite sign: |Delta| = 2, so |Q| <= 1/2 at every measured
    # point, down to 1e-9 Hz; with Q(0) = 1 that needs a pole below 1e-8 rad/s, which no
    # admissible Q of the basis has: the same data with an impossible requirement
    freqs = [1e-9] + FREQS[1:]
    bad = _sweep([-2.2], [7.5e-5, 0.076, 1.0], freqs)
    text = PAPER_TOML + (f"[[measurements]]\nname = 'flipped'\nfreq_hz = {freqs}\n"
                         f"re = {[v.real for v in bad]}\nim = {[v.imag for v in bad]}\n")
    d = qd.design_socp(problem_from_toml_text(text), q0=True)
    assert d.status == qd.result.INFEASIBLE and d.Q is None
    assert "infeasible" in d.info["error"]
    # without Q(0) = 1 the same data are met
    ok = qd.design_socp(problem_from_toml_text(text))
    assert ok.status in qd.result.SOLUTION_PRESENT and ok.constraints["rs:flipped"] <= 1 + 1e-3


@pytest.mark.parametrize("body, message", [
    ("file = 'missing.csv'", "does not exist"),
    ("freq_hz = [1, 2, 3, 2, 5, 6, 7, 8]\nre = [1,1,1,1,1,1,1,1]\nim = [0,0,0,0,0,0,0,0]",
     "strictly increasing"),
    ("freq_hz = [-1, 2, 3, 4, 5, 6, 7, 8]\nre = [1,1,1,1,1,1,1,1]\nim = [0,0,0,0,0,0,0,0]",
     "frequencies must be positive"),
    ("freq_hz = [1, 2, 3, 4, 5, 6, 7, nan]\nre = [1,1,1,1,1,1,1,1]\nim = [0,0,0,0,0,0,0,0]",
     "NaN and inf are not allowed"),
    ("freq_hz = [1, 2, 3]\nre = [1,1,1]\nim = [0,0,0]", "fewer than the minimum 8"),
    ("freq_hz = [1, 2, 3, 4, 5, 6, 7, 8]\ngain = [1,1,1,1,1,1,1,1]", "are not one of"),
])
def test_bad_measurements(tmp_path, body, message):
    path = tmp_path / "p.toml"
    path.write_text(PAPER_TOML + f"[[measurements]]\nname = 'm'\n{body}\n")
    with pytest.raises(qd.ProblemError, match=message):
        qd.load_problem(path)


@pytest.mark.parametrize("csv, message", [
    ("freq_hz,re\n" + "".join(f"{f},1\n" for f in range(1, 10)), "are not one of"),
    ("freq_hz,gain,phase\n" + "".join(f"{f},1,0\n" for f in range(1, 10)), "are not one of"),
    ("freq_hz,re,im\n1,1,0\n2,x,0\n" + "".join(f"{f},1,0\n" for f in range(3, 10)),
     "not a number"),
    ("freq_hz,re,im\n" + "".join(f"{f},1,0\n" for f in range(1, 5)), "fewer than the minimum"),
    ("freq_hz,mag_db,phase_deg\n" + "".join(f"{f},0,inf\n" for f in range(1, 10)),
     "NaN and inf are not allowed"),
])
def test_bad_measurement_files(tmp_path, csv, message):
    (tmp_path / "m.csv").write_text(csv)
    path = tmp_path / "p.toml"
    path.write_text(PAPER_TOML + "[[measurements]]\nname = 'm'\nfile = 'm.csv'\n")
    with pytest.raises(qd.ProblemError, match=message):
        qd.load_problem(path)


def test_measurement_from_frd(paper):
    P = ct.tf([2.0], [9.0e-5, 0.091, 1.0])
    w = 2 * np.pi * np.array(FREQS)
    frd = ct.frd(np.array([complex(P(1j * x)) for x in w]), w)
    p = paper.with_measurements(qd.from_frd("ccw", frd))
    d = qd.design_socp(p, order=12)
    assert "rs:ccw" in d.constraints and d.constraints["rs:ccw"] <= 1 + 1e-3


# --- low order (issue #10) ------------------------------------------------------------------

# the quick search by default (the same search on a smaller budget), the full one
# with the slow cases (and in docs/low_order.md's table, experiments/04_low_order.py)
@pytest.mark.parametrize("search", ["quick", pytest.param("full", marks=pytest.mark.slow)])
def test_paper_max_order_4_within_0p1_percent(paper, search):
    ref = qd.design_socp(paper, continuous=True)
    d = qd.design_low_order(paper, 4, continuous=True, search=search)
    assert d.status == qd.result.OPTIMAL and d.certified and d.order <= 4
    assert d.relative_degree >= paper.relative_degree
    assert d.verified_gamma <= ref.verified_gamma * (1 + 1e-3)
    log = d.info["low_order"]
    # its seeds come from the fixed poles' design (loworder.design_low_order), not the default
    seed = qd.design_socp(paper, continuous=True, basis="poles")
    assert log["reference"]["order"] == seed.order
    certified = [it["verified_gamma"] for it in log["iterations"] if "verified_gamma" in it]
    assert all(v is not None for v in certified)
    kept = [it for it in log["iterations"] if it.get("kept")]
    if kept:  # a pole a zero cancels was dropped: fewer states for at most 1e-5 of the cost
        assert d.verified_gamma == kept[-1]["verified_gamma"]
        assert d.verified_gamma <= min(certified) * (1 + 1e-5)
    else:  # the best certified iterate
        assert d.verified_gamma == min(certified)


@pytest.mark.slow
def test_max_order_is_never_worse_than_the_hinf_routes_q_of_that_order():
    """Issue #31: on rd2_resonant_weight the search seeded by balanced truncations of the
    high-order Q ended at order 5 and 1.728, where the hinf route's order-4 Q certifies
    0.5002 (its infimum is 0.5); the hinf and Nehari Qs' poles are now seeds.

    With the slow cases (order 6, 5 s); the same property by default at order 3 on the paper's
    weights (the Nehari Q cut to three states, below)."""
    from pathlib import Path

    p = qd.load_problem(Path(__file__).resolve().parents[1] / "experiments" / "problems"
                        / "rd2_resonant_weight.toml")
    h = qd.design_hinf(p)
    assert h.order <= 6
    n = qd.design_nehari(p)
    assert n.order <= 6
    d = qd.design_low_order(p, 6, continuous=True)
    assert d.status in qd.result.SOLUTION_PRESENT and d.certified and d.order <= 6
    # the hinf and Nehari Qs lie in the fixed-pole bases of their poles: their best residues
    # are at most their grid costs, and the route certifies within its tolerance of the grid
    # (1e-3); here 0.500001 against 0.500164 (hinf) and 0.500005 (Nehari), so a regression to
    # 1.728 or 0.534 fails by far
    assert d.verified_gamma <= h.verified_gamma * (1 + p.options.socp.tol)
    assert d.verified_gamma <= n.verified_gamma * (1 + p.options.socp.tol)


def test_max_order_is_never_worse_than_the_nehari_q_cut_to_that_order():
    """Issue #31: the paper's weights without a loop (no controller: no sample time). Its
    Nehari Q (four states, two in near cancellations) cut to three by balanced truncation
    certifies 5.051094, where ``--max-order 3`` had ended at 5.051358 (order 2); the cut Q's
    poles are now a seed, so the route is never worse than it."""
    import warnings

    from reference_cases import paper_without_loop

    from qdesign.certified.verify import certify
    from qdesign.core.lti import relative_degree

    p = paper_without_loop()
    assert p.loop_dt_s is None
    n = qd.design_nehari(p)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cut = ct.balred(ct.ss(n.Q), 3, method="truncate")
    # the route's own order-3 Q: admissible (relative degree 2), stable and certified
    assert relative_degree(cut) >= p.q_relative_degree
    c = certify(p, cut)["eq35"]
    assert c.stable and c.certified
    d = qd.design_low_order(p, 3)
    assert d.status in qd.result.SOLUTION_PRESENT and d.certified and d.order <= 3
    assert d.verified_gamma <= c.norm * (1 + p.options.socp.tol)
    # and above the certified infimum, as every Q is (nehari.lower_bound: 5.05108916)
    assert d.verified_gamma >= qd.lower_bound(p).lo


def test_the_low_order_search_in_z_takes_seeds_from_both_high_order_xs():
    """On the default basis in z (the optimum's poles) the search also scores the truncations
    of a 32-function Laguerre X: on dc_motor at order 4 the optimum's X alone seeded 0.713222,
    the Laguerre X's seeds 0.705925 (both measured on a 2-core Zen 5 EPYC)."""
    p = qd.load_problem(Path(__file__).resolve().parents[1] / "experiments" / "problems"
                        / "dc_motor.toml")
    d = qd.design_low_order(p, 4)
    assert d.status in qd.result.SOLUTION_PRESENT and d.certified
    assert d.info["order_without_delays"] <= 4
    # between the two, with room for another machine's search path
    assert d.verified_gamma < 0.7070
    assert d.verified_gamma >= d.gamma_lower_bound


@pytest.mark.parametrize("hard", [(), ("eq31",)])
def test_the_scores_exchange_is_the_whole_grids_optimum(paper, hard):
    """The low-order search scores a pole set by exchange from the last score's working sets
    (qdesign.routes.loworder._Scorer): each score is the optimum of every point of its grid,
    to the solver's accuracy, on a path of nearby pole sets as Nelder-Mead walks it."""
    from qdesign.routes.basis import fixed_pole_basis
    from qdesign.routes.loworder import SCORE_POINTS, _Scorer
    from qdesign.routes.socp import SCORE_SPEC_ROWS, GridSOCP

    omega = log_grid(1e-2, 1e6, SCORE_POINTS)
    opt = paper.options.socp
    score = _Scorer(paper, omega, "eq35", hard, False, opt)
    base = np.array([-60.0 + 90.0j, -60.0 - 90.0j, -400.0, -3000.0])
    rng = np.random.default_rng(7)
    for step in range(6):
        poles = base * np.exp(0.05 * step * rng.standard_normal())
        poles = np.where(np.abs(poles.imag) > 0, poles, poles.real * (1 + 0.1 * step))
        whole = GridSOCP(paper, fixed_pole_basis(poles, paper.q_relative_degree), omega,
                         "eq35", hard, options=opt, spec_rows=SCORE_SPEC_ROWS).solve()
        # Clarabel's tolerances are 1e-8; the exchange's 1e-8 (relative)
        np.testing.assert_allclose(score(poles), whole.gamma, rtol=1e-6, atol=0)
    # and the working sets kept are a few points of each cost, not the grid
    assert score.working and all(w.size < omega.size / 4 for w in score.working.values())


def test_a_nehari_seed_on_a_sampled_problem_keeps_its_poles_below_the_limit(paper):
    """The paper's Nehari Q cut to three states has its roll-off at 3.8e8 rad/s (1.2e5 x
    Nyquist of its 1 kHz loop): as a seed it comes down to the search band's top, so no
    low-order Q carries a pole whose sampled sections lose digits."""
    from qdesign.routes.loworder import SEED_NYQUIST_FACTOR, _route_seeds, _seed_pole_limit

    band = (np.log(1.0), np.log(1e6))
    limit = _seed_pole_limit(paper, band)
    np.testing.assert_allclose(limit, max(1e6, SEED_NYQUIST_FACTOR * np.pi / 1e-3), rtol=1e-12,
                               atol=0)
    free, held = _route_seeds(paper, "eq35", 3), _route_seeds(paper, "eq35", 3, limit)
    assert max(np.abs(free[-1])) > 1e8 and max(np.abs(held[-1])) <= limit * (1 + 1e-12)
    np.testing.assert_allclose(np.sort(np.abs(held[0])), np.sort(np.abs(free[0])), rtol=1e-12,
                               atol=0)  # the hinf route's poles as they are
    assert _seed_pole_limit(qd.problem_from_toml_text(
        "[plant]\nnum = [1.0]\nden = [1.0, 1.0]\n[weights.W_PD]\nnum = [1.0]\nden = [1.0]\n"
        "[weights.W_MD]\nnum = [1.0]\nden = [1.0]\n"), band) == np.inf


@pytest.mark.parametrize("kwargs, message", [
    ({"order": 0}, "order of the nehari basis must lie in"),
    ({"order": 2.7}, "order of the nehari basis must be an integer"),
    ({"order": 10_000}, "order of the nehari basis must lie in \\[1, 128\\]"),
    ({"n_grid": 0}, "grid_points must lie in"),
    ({"tol": -1.0}, "tol must be positive"),
    ({"max_iter": 0}, "max_iter must lie in"),
    ({"dt": 1e-3, "continuous": False}, "--dt and --continuous contradict each other"),
    ({"basis": "poles", "continuous": False}, "the poles basis is continuous"),
    ({"gap": 0.0}, "gap must be positive"),
    ({"hard": ["rs:W_T"]}, "not a cost|needs"),
    ({"hard": ["eq99"]}, "not a cost qdesign knows"),
])
def test_bad_arguments(paper, kwargs, message):
    kwargs = {"continuous": True, **kwargs}
    if "dt" in kwargs and kwargs["continuous"] is False:
        kwargs["continuous"] = True  # both given: the contradiction is the error
    with pytest.raises(qd.ProblemError, match=message):
        qd.design_socp(paper, **kwargs)


@pytest.mark.parametrize("kwargs, message", [
    ({"max_order": 1, "continuous": True}, "max_order 1 is below the relative degree 2"),
    ({"max_order": 0}, "max_order must lie in"),
    ({"max_order": 4, "dt": 1e-3, "continuous": True},
     "--dt and --continuous contradict each other"),
    ({"max_order": 4, "frobnicate": 1}, "unknown options: frobnicate"),
])
def test_bad_low_order_arguments(paper, kwargs, message):
    with pytest.raises(qd.ProblemError, match=message):
        qd.design_low_order(paper, kwargs.pop("max_order"), **kwargs)


# --- the exchange scheme and the gap (issues #11, #12) ----------------------------------------

def test_exchange_gives_the_full_grid_answer(paper):

    big = SocpOptions(grid_points=4000, exchange=True, exchange_min_points=2000)
    full = SocpOptions(grid_points=4000, exchange=False)
    a = qd.design_socp(paper, continuous=True, order=16, options=big)
    b = qd.design_socp(paper, continuous=True, order=16, options=full)
    step = a.info["iterations"][0]
    assert step["exchange_rounds"] >= 1 and step["exchange_converged"]
    assert step["working_points"] < 4000
    # the working set's optimum is below the full grid's, which no full-grid point of the
    # exchange's answer exceeds by more than exchange_rtol (1e-6); 3e-8: Clarabel's relative
    # gap tolerance (1e-8) on each of the two solves, with room
    rtol = big.exchange_rtol
    assert step["grid_gamma"] <= b.info["iterations"][0]["grid_gamma"] * (1 + 3e-8)
    assert b.info["iterations"][0]["grid_gamma"] <= step["grid_gamma"] * (1 + rtol + 3e-8)
    # two optima of the same grid problem differ between its points: 1e-5 off the grid
    np.testing.assert_allclose(a.verified_gamma, b.verified_gamma, rtol=1e-5, atol=0)


def test_exchange_on_a_discrete_fir(paper):
    """The FIR grid has a uniform part up to Nyquist; the exchange gives the full answer."""

    kw = {"basis": "fir", "order": 40, "dt": 1e-3}
    a = qd.design_socp(paper, options=SocpOptions(exchange_min_points=400), **kw)
    b = qd.design_socp(paper, options=SocpOptions(exchange=False), **kw)
    assert a.status == b.status == qd.result.OPTIMAL and a.certified and b.certified
    assert a.info["iterations"][-1]["working_points"] < a.info["iterations"][-1]["grid_points"]
    np.testing.assert_allclose(a.verified_gamma, b.verified_gamma, rtol=1e-5, atol=0)


def test_gap_refinement_reaches_its_target(paper):
    # on the fixed poles (5.9e-5 at 24 of them): the default nehari basis starts at 5.6e-7
    d = qd.design_socp(paper, continuous=True, basis="poles", gap=3e-5)
    assert d.gap is not None and d.gap <= 3e-5 and len(d.info["gap_refinement"]["rounds"]) >= 2
    assert d.info["gap_refinement"]["rounds"][-1]["gap"] == d.gap
    assert d.info["gap_refinement"]["reached"] is True


def test_gap_stops_before_a_round_past_its_time_limit(paper, monkeypatch):
    import qdesign.routes.socp as socp_mod

    monkeypatch.setattr(socp_mod, "GAP_TIME_LIMIT_S", 1e-3)  # any round predicts past it
    d = qd.design_socp(paper, continuous=True, gap=1e-9, order=12)
    ref = d.info["gap_refinement"]
    assert ref["reached"] is False and len(ref["rounds"]) == 1 and d.gap > 1e-9
    assert any("target gap 1e-09 not reached" in n and "limit" in n for n in d.info["notes"])


def test_gap_without_a_bound_says_why(paper):
    d = qd.design_socp(paper, continuous=True, gap=1e-4, hard=["eq31"], order=12)
    assert d.gap is None and d.gamma_lower_bound is None
    assert any("no bound" in n for n in d.info["notes"])


def test_a_point_where_a_term_vanishes_is_scaled_no_more_than_the_range():
    # phi = 0 at Nyquist (a Q_d carrying the sampling zero at z = -1): the point's cone was
    # scaled by 1e17, which stalled Clarabel (the double integrator with [[plants]])
    from qdesign.core.cone import POINT_SCALE_RANGE, Term, scaled_components

    M = np.array([[2.0, 0.0], [0.0, 1.0], [1e-17, 0.0]], complex)
    t = Term("rs:x", [np.zeros(3, complex)], [M], True)
    _, inv = scaled_components(t, np.eye(2), np.arange(2), 1.0)
    np.testing.assert_allclose(inv[:2], [0.5, 1.0], rtol=1e-12, atol=0)
    np.testing.assert_allclose(inv[2], 1.0 / (2.0 * POINT_SCALE_RANGE), rtol=1e-12, atol=0)


def test_a_low_order_search_the_certificate_contradicts_tries_the_next_seeds(monkeypatch):
    """When the certified cost of the searched poles lies more than TRUST_RTOL above the grid
    score they were chosen by (or nothing certifies), the next seeds are relocated on the
    refined grid and certified, and the lowest certified cost kept (the belt axis with [specs]
    at order 6 in z: 1.114 not_met from the first seed, 0.7695 met from the second). Forced
    here by a negative tolerance: every seed up to Budget.fallback_seeds is tried."""
    from qdesign.routes import loworder

    monkeypatch.setattr(loworder, "TRUST_RTOL", -1.0)
    p = qd.load_problem("paper")
    d = qd.design_low_order(p, 2)
    steps = [it["step"] for it in d.info["low_order"]["iterations"]]
    tried = 1 + steps.count("relocate (fallback)")
    seeds = len(d.info["low_order"]["seeds"])
    assert seeds >= loworder.Z_BUDGET.fallback_seeds  # else the count below proves nothing
    assert tried == loworder.Z_BUDGET.fallback_seeds
    certified = [it["verified_gamma"] for it in d.info["low_order"]["iterations"]
                 if it["step"].startswith("certify") and it["verified_gamma"] is not None]
    assert d.status in qd.result.SOLUTION_PRESENT and d.certified
    assert d.verified_gamma == pytest.approx(min(certified), rel=1e-12, abs=0.0)


@pytest.mark.slow  # the low-order search in z with [specs] and its fallback seeds (25 s)
def test_the_belt_axis_with_specs_at_order_6_in_z_meets_its_spec():
    p = qd.load_problem(Path(__file__).resolve().parents[1] / "experiments" / "problems"
                        / "belt_axis_specs.toml")
    d = qd.design_low_order(p, 6)
    assert d.status in qd.result.SOLUTION_PRESENT and d.certified
    assert d.spec["verdict"] == "met"
    # the first seed alone ended at 1.114 (eq. 29 at 1.0007) on a 2-core Zen 5 EPYC
    assert d.verified_gamma < 1.0
