"""A disk margin as a target (issue #26 item 2): ``[specs.margin] disk_min`` imposed in the
design in z on every loop and certified, checked here on the exported filters with
python-control and numpy alone.

The independent check closes each loop from the exported second-order sections, the ZOH of the
true plant, the Tustin controller and the loop's delay (tests/test_loop_design), and reads the
balanced disk margin ``1 / max |S - 1/2|`` (Seiler, Packard and Gahinet 2020, skew 0) on
40 000 frequencies up to Nyquist, refined around its minimum: a grid value, which is at least
the exact margin, so ``alpha_grid >= disk_min`` is necessary for the certificate to be right
and ``alpha_grid <= alpha_certified (1 + 1e-6)`` checks the certified value is not above it.

Axes (none the paper's): the belt axis of relative degree 3 at 1 kHz (experiments/problems),
the 26 kHz axis of tests/test_high_rate with five perturbed plants (modes near and above
Nyquist, a delay, +30% gain), and the measured axis of two sweeps (experiments/problems).
"""

import json
import re
import sys
import tomllib
from pathlib import Path

import control as ct
import numpy as np
import pytest
from test_loop_design import _ss_of_sos

import qdesign as qd
from qdesign import loopcheck
from qdesign.cli import main
from qdesign.problem import problem_from_dict

sys.path.insert(0, str(Path(__file__).parent))
from conftest import stalling_solve  # noqa: E402
from test_high_rate import _models, _toml, exported_loop  # noqa: E402

PROBLEMS = Path(__file__).resolve().parents[1] / "experiments" / "problems"
pytestmark = pytest.mark.xdist_group("high_rate")


def _loop_factors(data, P, C, delay):
    """``(z -> L(z), closed-loop spectral radius)`` of the exported DOB on plant ``P``."""
    _, _, Pd, Cd, _, _, radius = exported_loop(data, P, C, delay)

    def resp(sys, z):  # C (zI - A)^-1 B + D on many points, in numpy alone
        A, B, C, D = (np.asarray(M, float) for M in (sys.A, sys.B, sys.C, sys.D))
        if A.size == 0:
            return np.full(z.shape, D[0, 0], complex)
        lam, V = np.linalg.eig(A)
        if np.linalg.cond(V) < 1e6:  # distinct, well-separated poles: partial fractions
            r = (C @ V)[0] * np.linalg.solve(V, B)[:, 0]
            return (r / (z[:, None] - lam)).sum(axis=1) + D[0, 0]
        out = np.empty(z.shape, complex)  # otherwise a batched solve, in chunks
        for i in range(0, z.size, 2000):
            M = z[i:i + 2000, None, None] * np.eye(A.shape[0]) - A
            out[i:i + 2000] = (C @ np.linalg.solve(
                M, np.broadcast_to(B, (M.shape[0], *B.shape))))[:, 0, 0] + D[0, 0]
        return out

    def sections(name, z):  # the exported cascade itself, section by section
        zi = 1.0 / z
        out = np.ones(z.shape, complex)
        for b0, b1, b2, a0, a1, a2 in data["filters"][name]["sos"]:
            out *= (b0 + zi * (b1 + zi * b2)) / (a0 + zi * (a1 + zi * a2))
        return out

    def L(z):
        z = np.atleast_1d(z)
        k = (resp(Cd, z) + sections("Q_Pn_inv", z)) / (1.0 - sections("Q", z))
        return resp(Pd, z) * k * z ** -delay

    return L, radius


def _disk_from_grid(L, dt):
    """Smallest ``1 / |1/(1+L) - 1/2|`` on a dense grid up to Nyquist, refined at its minimum."""
    nyq = np.pi / dt
    w = np.unique(np.concatenate([np.logspace(np.log10(nyq) - 6, np.log10(nyq), 20000),
                                  np.linspace(nyq / 20000, nyq, 20000)]))[:-1]

    def alpha(w):
        return 1.0 / np.abs(1.0 / (1.0 + L(np.exp(1j * w * dt))) - 0.5)

    a = alpha(w)
    i = int(np.argmin(a))
    fine = np.linspace(w[max(i - 1, 0)], w[min(i + 1, w.size - 1)], 2001)
    return float(min(a[i], alpha(fine).min()))


def _design_and_export(text, tmp):
    tmp.mkdir(parents=True, exist_ok=True)
    spec = tmp / "p.toml"
    spec.write_text(text)
    assert main(["design", str(spec), "--json", str(tmp / "d.json")]) == 0
    assert main(["export", str(tmp / "d.json"), "--out", str(tmp / "exp")]) == 0
    return (qd.Design.from_json(tmp / "d.json"),
            json.loads((tmp / "exp" / "filters.json").read_text()))


# --- the belt axis: the nominal loop, exact cones ----------------------------------------------

def test_the_judges_grid_is_the_loop_from_its_factors():
    """exact_on_model's grid beside ab13dd (qdesign.loop.diskspec.factored_gain): the loop
    from its factors' responses is |S - 1/2| of the loop's state space, at every point of
    its grid (Nyquist, where the DOB's filters have a pole, from the state space), on the
    belt axis's default design and on its hot plant."""
    from qdesign.certified.verify import loop_grid
    from qdesign.core.lti import ss_response
    from qdesign.loop.diskspec import _return_difference, factored_gain
    from qdesign.sim.controllers import make_controller
    from qdesign.sim.sampled import build_loop

    p = qd.load_problem(PROBLEMS / "belt_axis_rd3.toml")
    d = qd.design_socp(p)
    ctl = make_controller("C+dobc", p, p.dt_s, Q=d.discretize(p.dt_s, problem=p))
    for plant in (None, ct.tf([1.04e8], [1.0, 2220.0, 444000.0, 8000000.0])):
        H = _return_difference(p, ctl, plant)
        w = loop_grid(H)
        g = factored_gain(build_loop(p, ctl, plant=plant), ctl, H, w)
        ref = np.abs(ss_response(H, np.exp(1j * w * H.dt))[0, 0])
        assert np.all(np.isfinite(g)) and w[-1] == np.pi / H.dt
        # two evaluations of one loop in floating point (rounding of the 70-state resolvent)
        np.testing.assert_allclose(g, ref, rtol=1e-8, atol=1e-12)


def test_the_judges_grid_falls_back_to_the_state_space(monkeypatch):
    """Where a factor's response is not finite (a pole on a point: a DOB filter's at z = -1
    after Tustin) or its solve is singular (test_blocks met one), factored_gain takes those
    points, or all of them, from the loop's state space."""
    from qdesign.certified.verify import loop_grid
    from qdesign.core.lti import ss_response
    from qdesign.loop import diskspec
    from qdesign.sim.controllers import make_controller
    from qdesign.sim.sampled import build_loop

    p = qd.load_problem(PROBLEMS / "belt_axis_rd3.toml")
    d = qd.design_socp(p)
    ctl = make_controller("C+dobc", p, p.dt_s, Q=d.discretize(p.dt_s, problem=p))
    H = diskspec._return_difference(p, ctl, None)
    w = loop_grid(H)
    loop = build_loop(p, ctl)
    ref = np.abs(ss_response(H, np.exp(1j * w * H.dt))[0, 0])
    real = diskspec._loop_response

    def pole_at_nyquist(lp, c, ww):
        v = real(lp, c, ww)
        return np.where(ww == np.pi / H.dt, np.inf, v)

    def singular(lp, c, ww):
        raise np.linalg.LinAlgError("Singular matrix")

    for fake in (pole_at_nyquist, singular):
        monkeypatch.setattr(diskspec, "_loop_response", fake)
        g = diskspec.factored_gain(loop, ctl, H, w)
        np.testing.assert_allclose(g, ref, rtol=1e-8, atol=1e-12)


# with the slow cases: every property but the default design's margin and the price is held
# by default on two plants of the same axis (the next test)
@pytest.mark.slow
def test_the_belt_axis_gets_the_disk_margin_it_asks_for(tmp_path):
    base = (PROBLEMS / "belt_axis_rd3.toml").read_text()
    p = qd.load_problem(PROBLEMS / "belt_axis_rd3.toml")
    d0, data0 = _design_and_export(base, tmp_path / "a")
    L0, _ = _loop_factors(data0, p.plant, p.controller, p.loop.delay_samples)
    # the default design's margin (1.372 here): below what is asked next
    assert _disk_from_grid(L0, data0["dt"]) < 1.45
    d, data = _design_and_export(base + "\n[specs.margin]\ndisk_min = 1.5\n", tmp_path / "b")
    assert d.status == qd.result.OPTIMAL and d.spec["verdict"] == "met"
    assert d.info["certificates"]["dm:disk"]["method"] == "exact"
    assert d.constraints["dm:disk"] <= 1.0
    L, radius = _loop_factors(data, p.plant, p.controller, p.loop.delay_samples)
    assert radius < 1.0
    alpha = _disk_from_grid(L, data["dt"])
    certified = 1.5 / d.constraints["dm:disk"]
    assert alpha >= 1.5 * (1 - 1e-9)
    # the certificate is an exact norm: the grid's margin is not below it (rounding only)
    np.testing.assert_allclose(alpha, certified, rtol=1e-5, atol=0)
    # what the margin costs: eq. (35) rises from 0.6875 to 0.751 (certified, this machine)
    assert d0.verified_gamma < d.verified_gamma < 0.8


# --- the 26 kHz axis: five perturbed plants, half planes round by round -------------------------

# the belt axis with a plant 30% hotter: the same property as on the 26 kHz axis below, on
# two plants of a small problem (by default; the 26 kHz axis with the slow cases)
HOT = "\n[[plants]]\nname = 'hot'\nnum = [1.04e8]\nden = [1.0, 2220.0, 444000.0, 8000000.0]\n"


def test_every_plant_of_the_belt_axis_keeps_the_disk_margin_asked_for(tmp_path):
    base = (PROBLEMS / "belt_axis_rd3.toml").read_text()
    p = qd.load_problem(PROBLEMS / "belt_axis_rd3.toml")
    d, data = _design_and_export(base + HOT + "\n[specs.margin]\ndisk_min = 1.3\n", tmp_path)
    # optimal here; another machine's Clarabel may end it "almost solved": certified the same
    assert d.status in qd.result.SOLUTION_PRESENT and d.spec["verdict"] == "met"
    rec = d.info["time_specs"]["dm:disk"]
    assert d.constraints["dm:disk"] <= 1.0 and rec["worst"] == "hot"
    plants = {"nominal": (p.plant, rec["nominal"]),
              "hot": (ct.tf([1.04e8], [1.0, 2220.0, 444000.0, 8000000.0]), rec["plants"]["hot"])}
    for name, (P, cert) in plants.items():
        L, radius = _loop_factors(data, P, p.controller, p.loop.delay_samples)
        assert radius < 1.0, name
        alpha = _disk_from_grid(L, data["dt"])
        assert cert["method"] == "exact"
        assert alpha >= 1.3 * (1 - 1e-9), (name, alpha)
        assert alpha <= cert["alpha"] * (1 + 1e-6), (name, alpha, cert["alpha"])
        # the certificate is an exact norm: the grid's margin is not below it (rounding only)
        np.testing.assert_allclose(alpha, cert["alpha"], rtol=1e-5, atol=0, err_msg=name)
    # the target binds on the hot plant (1.3000004 here; the nominal loop keeps 1.37): it is
    # imposed, not met by chance
    assert rec["plants"]["hot"]["alpha"] <= 1.3 * (1 + 1e-4) < rec["nominal"]["alpha"]


@pytest.fixture(scope="module")
def high_rate(tmp_path_factory):
    """The 26 kHz axis designed with a margin."""
    tmp = tmp_path_factory.mktemp("dm")
    return _design_and_export(_toml() + "\n[specs.margin]\ndisk_min = 0.45\n", tmp / "spec")


@pytest.mark.slow
def test_every_true_plant_keeps_the_disk_margin_asked_for(high_rate, high_rate_exported):
    (_, data0), (d, data) = high_rate_exported, high_rate
    _, C, plants = _models()
    before = {k: _disk_from_grid(_loop_factors(data0, P, C, 1)[0], data0["dt"])
              for k, P in plants.items()}
    # without the target the +30% gain plant keeps only 0.31 (grid, this machine)
    assert before["gain"] < 0.35
    assert d.status in qd.result.SOLUTION_PRESENT and d.constraints["dm:disk"] <= 1.0
    # the disk is met; a small-gain condition may stay active (within 1% of 1, a condition
    # without a margin of its own): then the verdict says so, never the disk
    assert d.spec["verdict"] == "met" or (d.spec["verdict"] == "no_margin"
                                          and "disk" not in d.spec["reason"])
    for name, P in plants.items():
        L, radius = _loop_factors(data, P, C, 1)
        assert radius < 1.0, name
        alpha = _disk_from_grid(L, data["dt"])
        assert alpha >= 0.45 * (1 - 1e-9), (name, alpha)
        certified = d.info["time_specs"]["dm:disk"]["plants"][name]["alpha"]
        assert alpha <= certified * (1 + 1e-6), (name, alpha, certified)
        # the DOB still rejects at low frequency: |d -> y| with it over without, at 1 Hz
        z = np.exp(1j * 2 * np.pi * 1.0 * data["dt"])
        Cd = ct.c2d(ct.ss(C), data["dt"], "tustin")
        Pd = ct.c2d(ct.ss(P), data["dt"], "zoh")
        gain = abs((1 + complex(np.squeeze(Pd(z))) * complex(np.squeeze(Cd(z))) / z)
                   / (1 + L(np.array([z]))[0]))
        assert gain < 0.03, (name, gain)


def test_the_default_floor_judges_a_design_that_states_no_margin(high_rate_exported,
                                                               monkeypatch):
    d0, data0 = high_rate_exported
    dm = d0.info["disk_margin"]
    _, C, plants = _models()
    alpha = _disk_from_grid(_loop_factors(data0, plants["gain"], C, 1)[0], data0["dt"])
    assert dm["worst"] == "gain" and dm["disk_min"] == 0.25
    np.testing.assert_allclose(dm["alpha"], alpha, rtol=1e-5, atol=0)
    # 0.31 >= 0.25: the verdict's no_margin is the active small-gain condition's alone
    assert 0.25 < dm["alpha"] < 0.4
    assert d0.spec["verdict"] == "no_margin" and "disk margin" not in d0.spec["reason"]
    # the same design judged on a floor of 0.4: the disk's loop and the remedy named too
    monkeypatch.setattr(loopcheck, "DEFAULT_DISK_MIN", 0.4)
    again = loopcheck.checked(d0.problem_object(), d0)
    assert again.spec["verdict"] == "no_margin"
    assert re.search(r"disk margin is 0\.3\d+ on gain", again.spec["reason"])
    assert "[specs.margin]" in again.spec["reason"]
    assert re.search(r"disk margin 0\.3\d+ \(worst loop: gain, exact\)", str(again))


# --- measured data: the margin at the measured points --------------------------------------------

def test_the_measured_axis_keeps_its_disk_margin_on_the_data(tmp_path):
    text = (PROBLEMS / "measured_axis.toml").read_text()
    for f in ("sweep_cw.csv", "sweep_ccw.csv"):
        text = text.replace(f'"{f}"', f'"{(PROBLEMS / f).as_posix()}"')
    p = qd.load_problem(PROBLEMS / "measured_axis.toml")
    d0, _ = _design_and_export(text, tmp_path / "a")
    d, data = _design_and_export(text + "\n[specs.margin]\ndisk_min = 0.6\n", tmp_path / "b")
    # without the target the clockwise sweep's loop keeps 0.46 at its points (this machine)
    assert d0.info["disk_margin"]["worst"] == "cw" and d0.info["disk_margin"]["alpha"] < 0.5
    assert d.status in qd.result.SOLUTION_PRESENT and d.constraints["dm:disk"] <= 1.0
    rec = d.info["time_specs"]["dm:disk"]
    assert rec["method"] == "data" and set(rec["data"]) == {"cw", "ccw"}
    # independently at the points below Nyquist: L = K P_meas zoh z^-D (one sample of delay)
    T = data["dt"]
    Fu = _ss_of_sos(data["filters"]["Q"]["sos"], T)
    Fy = _ss_of_sos(data["filters"]["Q_Pn_inv"]["sos"], T)
    C = ct.c2d(ct.ss(p.controller), T, "tustin")
    for m in p.measurements:
        keep = m.omega_rad_s < np.pi / T
        w = m.omega_rad_s[keep]
        z = np.exp(1j * w * T)
        k = (C(z).ravel() + Fy(z).ravel()) / (1.0 - Fu(z).ravel())
        L = k * m.response[keep] * (1 - 1 / z) / (1j * w * T) / z
        alpha = float(np.min(1.0 / np.abs(1.0 / (1.0 + L) - 0.5)))
        assert alpha >= 0.6 * (1 - 1e-9), m.name
        # the exported sections' rounding only
        np.testing.assert_allclose(alpha, rec["data"][m.name]["alpha"], rtol=1e-6, atol=0)


# --- bad input ----------------------------------------------------------------------------------

@pytest.mark.parametrize("margin, message", [
    ({}, r"\[specs.margin\] needs disk_min"),
    ({"disk_min": 0.0}, "specs.margin.disk_min"),
    ({"disk_min": -0.5}, "specs.margin.disk_min"),
    ({"disk_min": 2.0}, "disk_min = 2 must be below 2"),
    ({"disk_min": "0.5"}, "specs.margin.disk_min"),
    ({"disk_min": 0.5, "gain_db": 6}, r"\[specs.margin\] has unknown keys: gain_db"),
])
def test_bad_margin_specs_are_refused_with_their_reason(margin, message):
    data = tomllib.loads((PROBLEMS / "belt_axis_rd3.toml").read_text())
    data["specs"] = {"margin": margin}
    with pytest.raises(qd.ProblemError, match=message):
        problem_from_dict(data)


def test_the_cli_refuses_a_bad_margin_spec_in_one_line(refused_design):
    refused_design((PROBLEMS / "belt_axis_rd3.toml").read_text()
                   + "\n[specs.margin]\ndisk_min = 3\n", "disk_min = 3 must be below 2")


def test_a_margin_spec_needs_a_controller():
    data = tomllib.loads((PROBLEMS / "rd1_lag.toml").read_text())
    data["specs"] = {"margin": {"disk_min": 0.5}}
    with pytest.raises(qd.ProblemError, match=r"\[specs\] are judged in the sampled loop"):
        problem_from_dict(data)


def test_the_exchange_fallback_keeps_the_disk_on_its_own_points(monkeypatch):
    """Per-cost working sets that stall fall back to one shared set of the grid's costs; the
    disk's points index its own term (every loop's frequencies), never the grid's (an
    IndexError on the 26 kHz axis with --max-order before). Every solve whose grid costs have
    unequal sets is made to fail here: the design still holds the disk margin."""
    import qdesign.routes.socp as socp

    data = tomllib.loads((PROBLEMS / "belt_axis_rd3.toml").read_text())
    data["specs"] = {"margin": {"disk_min": 1.5}}
    p = problem_from_dict(data)
    failed = []
    monkeypatch.setattr(socp, "solve", stalling_solve(socp.solve, failed, lambda terms: len(
        {t.offsets[0].size for t in terms if not t.name.startswith("dm:")}) > 1))
    d = qd.design_socp(p, hard=("eq29",))
    assert failed, "no solve ran on unequal working sets: the test tests nothing"
    assert d.status in qd.result.SOLUTION_PRESENT and d.constraints["dm:disk"] <= 1.0
    assert any(it.get("exchange_shared_sets") for it in d.info["iterations"])
