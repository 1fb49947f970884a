"""A high-rate servo axis (issue #26): robust in the sampled loop that runs, on every plant.

The axis is built here from known models: a velocity plant of relative degree 2 (motor pole
at 10 rad/s, current loop at 100 Hz) in a 26.4 kHz loop (dt = 37.9 us) with one sample of
computation delay, a lead-PI with a notch at 5 kHz, and five true plants with lightly damped
modes at 5, 11, 12.5 and 18 kHz (above Nyquist, 13.2 kHz), one with a 10 us delay (Pade) and
one with 30% more gain, given as ``[[plants]]``. Sampled, P_n has a zero at -0.992.

The exported second-order sections are closed with each true plant here, with python-control
alone (ZOH plant, Tustin controller, the loop's delay, ``u = C(-y) - d_hat``), independently
of the design code.
"""

import json

import control as ct
import numpy as np
import pytest
from conftest import stalling_solve

import qdesign as qd
from qdesign.cli import main

# one worker runs this module under pytest-xdist (--dist loadgroup): its module
# fixtures are computed once, not once per worker
pytestmark = pytest.mark.xdist_group("high_rate")

DT = 3.79e-5


def _arr(x):
    return "[" + ", ".join(f"{v:.15g}" for v in np.atleast_1d(np.squeeze(x))) + "]"


def _mode(f_hz, f_zero_hz=None, zeta=0.02, zeta_zero=0.05):
    s = ct.tf("s")
    w, wz = 2 * np.pi * f_hz, 2 * np.pi * (f_zero_hz or 1.15 * f_hz)
    return (s**2 / wz**2 + 2 * zeta_zero * s / wz + 1) / (s**2 / w**2 + 2 * zeta * s / w + 1)


def _models():
    s = ct.tf("s")
    wc = 2 * np.pi * 100.0
    Pn = 2000.0 / (s + 10) * wc / (s + wc)
    pade = ct.tf(*ct.pade(1e-5, 2))
    plants = {"m5k": Pn * _mode(5000.0), "m11k": Pn * _mode(11000.0),
              "m18k": Pn * _mode(18000.0, 16000.0), "m11k_delay": Pn * _mode(11000.0) * pade,
              "gain": 1.3 * Pn * _mode(12500.0)}
    wn = 2 * np.pi * 5000.0
    C = ct.tf(4.0 * (s + 2 * np.pi * 50) / s * (s / (2 * np.pi * 200) + 1)
              / (s / (2 * np.pi * 1600) + 1)
              * (s**2 + 0.1 * wn * s + wn**2) / (s**2 + wn * s + wn**2))
    return Pn, C, {k: ct.tf(P) for k, P in plants.items()}


def _toml(carry=None):
    Pn, C, plants = _models()
    text = (f'name = "high_rate_rd2"\n[plant]\nnum = {_arr(Pn.num[0][0])}\n'
            f'den = {_arr(Pn.den[0][0])}\n[controller]\nname = "PIN"\n'
            f'num = {_arr(C.num[0][0])}\nden = {_arr(C.den[0][0])}\n'
            "[weights.W_PD]\nnum = [0.5, 1256.0]\nden = [1.0, 12.56]\n"
            "[weights.W_MD]\nnum = [1.0, 3000.0]\nden = [0.1, 60000.0]\n"
            f"[loop]\ndt_s = {DT}\ncomputation_delay_samples = 1\n")
    if carry is not None:
        text += f"carry_zero_radius = {carry}\n"
    for k, P in plants.items():
        text += f'[[plants]]\nname = "{k}"\nnum = {_arr(P.num[0][0])}\nden = {_arr(P.den[0][0])}\n'
    return text


def _ss_of_sos(sos, dt):
    sys = ct.ss([], [], [], [[1.0]], dt)
    for b0, b1, b2, a0, a1, a2 in sos:
        sys = ct.series(sys, ct.ss(ct.tf([b0, b1, b2], [a0, a1, a2], dt)))
    return sys


def exported_loop(data, P, C, delay):
    """``(F_u, F_y, P_d, C_d, K, z^-delay, radius)`` of the exported DOB on plant ``P``.

    Built from the exported SOS with python-control alone: ZOH plant, Tustin controller,
    ``K = (C_d + F_y) / (1 - F_u)`` (``u = -K y``), the delay on the command; the radius from
    the closed loop's state space (every state of every factor kept: internal stability).
    """
    dt = data["dt"]
    Fu = _ss_of_sos(data["filters"]["Q"]["sos"], dt)
    Fy = _ss_of_sos(data["filters"]["Q_Pn_inv"]["sos"], dt)
    Pd = ct.c2d(ct.ss(P), dt, "zoh")
    Cd = ct.c2d(ct.ss(C), dt, "tustin")
    one = ct.ss([], [], [], [[1.0]], dt)
    line = ct.ss(np.eye(delay, k=-1), np.eye(delay, 1), np.eye(1, delay, delay - 1), [[0.0]],
                 dt) if delay else one
    K = ct.series(ct.parallel(Cd, Fy), ct.feedback(one, Fu, sign=1))
    radius = float(np.max(np.abs(np.linalg.eigvals(ct.feedback(Pd, ct.series(K, line)).A))))
    return Fu, Fy, Pd, Cd, K, line, radius


def _loops(data, P, C, delay, f_hz):
    """``(radius with the DOB, |d -> y| with the DOB over without, at f_hz)`` on plant P.

    The radius from the closed loop's state space (every state of every factor kept:
    internal stability); the gains from each factor's response at ``z = e^{j w dt}``, the
    loop closed in the scalars (the closed loop's 40 states evaluated at one point near
    z = 1 lose the digits that matter).
    """
    dt = data["dt"]
    Fu, Fy, Pd, Cd, K, line, radius = exported_loop(data, P, C, delay)
    z = np.exp(1j * 2 * np.pi * np.asarray(f_hz) * dt)
    p, c = Pd(z).ravel(), Cd(z).ravel()
    k = (c + Fy(z).ravel()) / (1.0 - Fu(z).ravel())  # u = -k y
    with_dob, without = p / (1 + p * k * z**-delay), p / (1 + p * c * z**-delay)
    return radius, np.abs(with_dob / without)


@pytest.fixture(scope="module")
def exported(high_rate_exported):
    """The axis's default design and its export (conftest: shared with test_diskspec)."""
    return high_rate_exported


def test_the_sampling_zero_near_minus_one_is_carried_not_inverted(exported):
    d, data = exported
    zeros = [complex(*x) for x in d.info["q_structure"]["zeros"]]
    # the ZOH of P_n at 37.9 us has one zero, at -0.992 (scipy: c2d of the model)
    assert len(zeros) == 1 and abs(zeros[0] + 0.992) < 1e-3
    # no pole of the shipped measurement filter sits near the unit circle
    Fy = _ss_of_sos(data["filters"]["Q_Pn_inv"]["sos"], data["dt"])
    assert np.max(np.abs(ct.poles(Fy))) < 0.9


def test_every_true_plant_stays_stable_and_the_dob_still_rejects(exported):
    d, data = exported
    assert d.status == qd.result.OPTIMAL and d.dt == DT
    _, C, plants = _models()
    for name, P in plants.items():
        radius, gain = _loops(data, P, C, 1, [1.0, 5.0])
        assert radius < 1.0, name
        # the radius the design reported on that plant: one loop, two constructions (the
        # slowest pole, the PI's at 50 Hz, sets both: exp(-2 pi 50 dt) = 0.988)
        np.testing.assert_allclose(radius, d.info["sampled_loop"]["plants"][name], rtol=0,
                                   atol=1e-6, err_msg=name)
        # the DOB on top of the PI: 0.0062 at 1 Hz and 0.015 at 5 Hz on every plant here
        assert np.all(gain < 0.03), (name, gain)


def test_a_q_with_sixteen_poles_at_z_0_has_its_plants_conditions_certified(write_problem):
    # laguerre_fir: 16 Laguerre functions and 16 FIR taps (a 16-fold pole at z = 0). Its
    # Delta_d Q_d = z^-D P_d F_y - Q_d realised in series has entries of 1e8 (F_y's gain
    # against P_d's at 26 kHz): the grid read it 1e-2 off and ab13dd 3e-4 low, and every
    # rs:<plant> was a grid value (uncertified). Scaled first, and bounded by the
    # Hamiltonian test in z where ab13dd still reads low: each one certified
    p = qd.load_problem(write_problem(_toml()))
    d = qd.design_socp(p, basis="laguerre_fir")
    assert d.status == qd.result.OPTIMAL and d.certified
    # each against |Delta_d Q_d| from python-control alone (ZOH plants, the same delay on
    # both sides: Delta_d = P_d / P_nd - 1) on a dense grid to Nyquist: at or above its
    # largest value, within 1e-5 of it
    Pn, _, plants = _models()
    w = np.linspace(np.pi / DT / 40000, np.pi / DT * (1 - 1e-5), 40000)
    z = np.exp(1j * w * DT)
    q = np.asarray(d.Q(z)).ravel()
    pnd = ct.c2d(ct.ss(Pn), DT, "zoh")(z).ravel()
    for name, P in plants.items():
        c = d.info["certificates"][f"rs:{name}"]
        assert c["method"] in ("exact", "bound") and c["certified"], (name, c["note"])
        grid = float(np.max(np.abs((ct.c2d(ct.ss(P), DT, "zoh")(z).ravel() / pnd - 1) * q)))
        assert grid * (1 - 1e-9) <= c["norm"] <= grid * (1 + 1e-5), (name, c["norm"], grid)


def test_inverting_the_sampling_zero_is_found_unstable_on_the_true_plants(write_problem):
    # carry_zero_radius = 1 inverts the zero at -0.992 (qdesign before issue #26): every
    # small-gain condition |Delta_d,i Q_d| <= 1 holds in the sampled loop (that of the DOB
    # alone, eq. (17) in z), yet the measurement filter gets a pole at -0.992, ringing at
    # Nyquist, flagged, and the loop with the controller is at the edge of stability on the
    # true plants (three of five unstable when the conditions used the continuous Delta_i;
    # here one at radius 1.00014, which another machine's rounding may put just inside):
    # every loop that is unstable is named in a loop_unstable status
    p = qd.load_problem(write_problem(_toml(carry=1.0)))
    d = qd.design_socp(p)
    assert all(v <= 1.0 for k, v in d.constraints.items() if k.startswith("rs:"))
    rec = d.info["sampled_loop"]
    assert any(f["filter"] == "Q_Pn_inv" and f["radius"] > 0.99 and f["freq_hz"] > 0.9 * 0.5 / DT
               for f in rec["dob_filter_poles"]["flagged"])
    # at the edge: 0.988 on every plant with the zero carried (the PI's pole), 1.0001 here
    assert max(rec["plants"].values()) > 0.999
    bad = [k for k, v in rec["plants"].items() if v >= 1.0]
    if bad:
        assert d.status == qd.result.LOOP_UNSTABLE
        assert all(k in d.info["status_reason"] for k in bad)
        assert f"{len(bad)} of 5 [[plants]] entries" in d.info["status_reason"]
    assert all(v < 1.0 for v in rec["plants_without_dob"].values())


@pytest.mark.parametrize("value", [0.0, -0.5, 1.5, "0.9", True])
def test_a_bad_carry_radius_is_refused(write_problem, value):
    text = _toml().replace("computation_delay_samples = 1\n",
                           f"computation_delay_samples = 1\ncarry_zero_radius = "
                           f"{json.dumps(value)}\n")
    with pytest.raises(qd.ProblemError, match=r"loop.carry_zero_radius must be a number in "
                                              r"\(0, 1\]"):
        qd.load_problem(write_problem(text))


def _sweeps(through_loop, noise=0.01, seed=0):
    """``[[measurements]]`` of the five true plants: 120 points from 1 Hz to 0.98 Nyquist.

    Continuous responses ``P_i(j w)`` (as an analyser driving the plant sees them), or,
    ``through_loop``, the sampled loop's own (ZOH, one sample of delay), each with 1% complex
    noise of a known seed.
    """
    rng = np.random.default_rng(seed)
    f = np.geomspace(1.0, 0.98 * 0.5 / DT, 120)
    w = 2 * np.pi * f
    text = ""
    for name, P in _models()[2].items():
        if through_loop:
            z = np.exp(1j * w * DT)
            r = ct.c2d(ct.ss(P), DT, "zoh")(z).ravel() / z
        else:
            r = P(1j * w).ravel()
        r = r * (1 + noise * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)))
        text += (f'[[measurements]]\nname = "{name}"\n'
                 + ("through_loop = true\n" if through_loop else "")
                 + f"freq_hz = {_arr(f)}\nre = {_arr(r.real)}\nim = {_arr(r.imag)}\n")
    return text


@pytest.mark.parametrize("through_loop", [False, True])
def test_from_sweeps_every_true_plant_stays_stable(write_problem, tmp_path, through_loop):
    # the same axis with its five plants given as noisy sweeps instead of models: the data
    # conditions are judged in the sampled loop (Delta_d with the ZOH and the delay, or the
    # data as measured through the loop), and the exported DOB is stable on every true plant
    text = _toml().split("[[plants]]")[0] + _sweeps(through_loop)
    spec = write_problem(text)
    assert main(["design", str(spec), "--json", str(tmp_path / "d.json")]) == 0
    assert main(["export", str(tmp_path / "d.json"), "--out", str(tmp_path / "exp")]) == 0
    d = qd.Design.from_json(tmp_path / "d.json")
    assert d.status == qd.result.OPTIMAL
    assert "reach 98% of Nyquist" in d.info["certificates"]["rs:m11k"]["note"]
    data = json.loads((tmp_path / "exp" / "filters.json").read_text())
    _, C, plants = _models()
    for name, P in plants.items():
        radius, gain = _loops(data, P, C, 1, [1.0, 5.0])
        assert radius < 1.0 and np.all(gain < 0.05), (name, radius, gain)


def test_through_loop_must_be_a_boolean(write_problem):
    text = _toml().split("[[plants]]")[0] + _sweeps(True).replace("through_loop = true",
                                                                  'through_loop = "yes"', 1)
    with pytest.raises(qd.ProblemError, match=r"measurements\[0\] \(m5k\): through_loop must "
                                              r"be true or false, got 'yes'"):
        qd.load_problem(write_problem(text))


def _controller_in_z_toml(extra_loop="", dt=DT, den_z=None):
    """The axis with its controller given in z (the Tustin sections a drive holds) at dt."""
    _, C, _ = _models()
    Cd = ct.tf(ct.c2d(ct.ss(C), DT, "tustin"))
    num, den = Cd.num[0][0], Cd.den[0][0] if den_z is None else den_z
    head, rest = _toml().split("[weights.W_PD]")
    head = head.split("[controller]")[0] + (f'[controller]\nname = "PIN"\ndt_s = {dt}\n'
                                            f"num = {_arr(num)}\nden = {_arr(den)}\n")
    rest = rest.replace(f"[loop]\ndt_s = {DT}\n", f"[loop]\n{extra_loop}")
    return head + "[weights.W_PD]" + rest, Cd


def test_a_controller_given_in_z_runs_unchanged(write_problem):
    text, Cd = _controller_in_z_toml()
    p = qd.load_problem(write_problem(text))
    assert p.loop.dt_s == DT  # the loop runs at the controller's own rate
    # the loop runs the controller as given: the simulator's Tustin of its continuous
    # equivalent reproduces it (7e-10 here; 1e-7 leaves room for other BLAS)
    from qdesign.sim.controllers import make_controller

    w = 2 * np.pi * np.array([1.0, 100.0, 1e3, 5e3, 1.2e4])
    z = np.exp(1j * w * DT)
    ran = make_controller("C", p, DT).C.freq(z)
    np.testing.assert_allclose(ran, Cd(z).ravel(), rtol=1e-7, atol=0)
    d = qd.design_socp(p, order=16)  # (a design in that loop; 16 functions: 3.7 s -> 1.3 s)
    assert d.status == qd.result.OPTIMAL and d.dt == DT


@pytest.mark.parametrize("kind, message", [
    ("mismatch", r"controller.dt_s = 3.79e-05 s differs from loop.dt_s = 0.0001 s"),
    ("minus_one", r"controller has a pole at z = -1: it has no continuous equivalent"),
    ("bad_dt", r"controller.dt_s must be a sample time from 1e-7 to 10 s, got -1"),
])
def test_a_bad_controller_in_z_is_refused(write_problem, kind, message):
    if kind == "mismatch":
        text, _ = _controller_in_z_toml(extra_loop="dt_s = 0.0001\n")
    elif kind == "minus_one":
        # (z + 1)(z - 0.5)(z - 0.9)(z - 0.2)
        text, _ = _controller_in_z_toml(den_z=[1.0, -0.6, -0.87, 0.64, -0.09])
    else:
        text, _ = _controller_in_z_toml(dt=-1)
    with pytest.raises(qd.ProblemError, match=message):
        qd.load_problem(write_problem(text))


def test_a_margin_on_a_plant_is_a_target_the_design_holds(write_problem):
    # m11k_delay and gain end at |Delta Q| = 1.0000 without a margin (no margin left); with
    # margin = 1.25 the design holds |Delta Q| <= 0.8 on them, checked here on a grid to
    # Nyquist from the models (the design's certificate is the rigorous bound)
    text = _toml()
    for name in ("m11k_delay", "gain"):
        text = text.replace(f'name = "{name}"\n', f'name = "{name}"\nmargin = 1.25\n')
    p = qd.load_problem(write_problem(text))
    d = qd.design_socp(p, order=16)  # (the margin holds on any basis: 3.4 s -> 1.6 s)
    assert d.status == qd.result.OPTIMAL
    Pn, _, plants = _models()
    w = np.linspace(1.0, np.pi / DT, 20000)
    q = d.Q(np.exp(1j * w * DT)).ravel()
    for name in ("m11k_delay", "gain"):
        assert d.constraints[f"rs:{name}"] <= 1.0
        delta = plants[name](1j * w).ravel() / Pn(1j * w).ravel() - 1
        assert np.max(np.abs(delta * q)) <= 0.8 * (1 + 1e-6), name
    assert "times its margin 1.25" in qd.costs.costs_for(p)["rs:gain"].label


@pytest.mark.parametrize("value", [0.5, 1e3, True, "2"])
def test_a_bad_plant_margin_is_refused(write_problem, value):
    text = _toml().replace('name = "gain"\n', f'name = "gain"\nmargin = {json.dumps(value)}\n')
    with pytest.raises(qd.ProblemError, match=r"plants\[4\] \(gain\): margin must be a number "
                                              r"from 1 to 100"):
        qd.load_problem(write_problem(text))


def test_the_measured_figure_says_how_far_the_data_reach(write_problem, tmp_path):
    from qdesign.harness.plots import measured_data, plot_measured

    p = qd.load_problem(write_problem(_toml().split("[[plants]]")[0] + _sweeps(False)))
    data = measured_data(p)
    np.testing.assert_allclose(data["nyquist_hz"], 0.5 / DT, rtol=1e-12, atol=0)
    assert all(abs(r - 0.98) < 1e-9 for r in data["reach"].values())
    # the sampled loop's error at the points: near Nyquist above the continuous one (2.3
    # against 0.89 at the last point of m11k: the ZOH, the delay and the sampling zero)
    f, dd = data["delta_sampled"]["m11k"]
    _, dc = data["delta"]["m11k"]
    assert f.size == dc.size and dd[-1] > 2 * dc[-1]
    assert plot_measured(p, tmp_path).stat().st_size > 10_000


def test_the_exchange_falls_back_to_one_working_set_when_its_own_sets_stall(monkeypatch,
                                                                           exported):
    """Per-cost working sets of very different sizes left Clarabel without progress on a
    ten-plant axis (solver_error); the exchange then puts every cost on their union. Here
    every solve on unequal sets is made to fail: the design still ends optimal, with the
    same gamma as without the failures, and says that it fell back."""
    import qdesign.routes.socp as socp

    p = qd.problem_from_toml_text(_toml())
    clean = exported[0]  # the same problem's default design, made without failures
    failed = []
    monkeypatch.setattr(socp, "solve", stalling_solve(
        socp.solve, failed, lambda terms: len({t.offsets[0].size for t in terms}) > 1))
    d = qd.design_socp(p)
    assert failed, "no solve ran on unequal working sets: the test tests nothing"
    assert d.status == qd.result.OPTIMAL
    np.testing.assert_allclose(d.verified_gamma, clean.verified_gamma, rtol=1e-3, atol=0)
    assert all(r < 1.0 for r in d.info["sampled_loop"]["plants"].values())
