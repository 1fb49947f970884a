"""A controller as engineers have it (issue #26 item 4): zeros/poles/gain or second-order
sections, in s or in z at the loop's rate, kept factored in state space.

The reference is a PID with four notches in a 26 kHz loop (the issue's controller): as one
num/den in s its polynomial has coefficients from 0.07 to 7e41. Here it is written factor by
factor, its response is compared with the product of its factors evaluated one by one
(numpy, at each frequency: no polynomial), and the same controller given four ways designs
the same DOB.
"""

import math

import control as ct
import numpy as np
import pytest
import scipy.signal as sig

import qdesign as qd
from qdesign.core.lti import freqresp
from qdesign.problem import problem_from_toml_text

DT = 3.79e-5
NOTCHES_HZ = (3000.0, 5200.0, 7900.0, 11000.0)


def _factors():
    """``[(num, den), ...]`` in s of the PID with four notches (each small, well scaled)."""
    wi, wd, wf = 2 * np.pi * 60.0, 2 * np.pi * 300.0, 2 * np.pi * 6000.0
    out = [([2.0, 2.0 * wi], [1.0, 0.0]),                       # PI
           ([1.0 / wd, 1.0], [1.0 / wf, 1.0])]                  # lead (the D part, filtered)
    for f in NOTCHES_HZ:
        w = 2 * np.pi * f
        out.append(([1.0, 0.05 * w, w * w], [1.0, 0.8 * w, w * w]))
    return out


def _response(w):
    s = 1j * np.asarray(w)
    out = np.ones(s.shape, complex)
    for num, den in _factors():
        out *= np.polyval(num, s) / np.polyval(den, s)
    return out


def _sections_s():
    rows = []
    for num, den in _factors():
        rows.append([0.0] * (3 - len(num)) + list(num) + [0.0] * (3 - len(den)) + list(den))
    return rows


def _toml(controller: str) -> str:
    return ('name = "notched"\n[plant]\nnum = [1.2566e6]\nden = [1.0, 638.3, 6283.2]\n'
            f"[controller]\n{controller}\n"
            "[weights.W_PD]\nnum = [0.5, 1256.0]\nden = [1.0, 12.56]\n"
            "[weights.W_MD]\nnum = [1.0, 3000.0]\nden = [0.1, 60000.0]\n"
            f"[loop]\ndt_s = {DT}\ncomputation_delay_samples = 1\n")


def _rows(rows):
    return "[" + ", ".join("[" + ", ".join(f"{x:.17g}" for x in r) + "]" for r in rows) + "]"


def _zpk_s():
    zeros, poles, k = [], [], 1.0
    for num, den in _factors():
        z, p, g = sig.tf2zpk(num, den)
        zeros += list(z)
        poles += list(p)
        k *= g
    return zeros, poles, k


def _roots_toml(roots):
    out = []
    for r in roots:
        if abs(r.imag) < 1e-12 * max(1.0, abs(r)):
            out.append(f"{r.real:.17g}")
        elif r.imag > 0:
            out.append(f"[{r.real:.17g}, {r.imag:.17g}]")
    return "[" + ", ".join(out) + "]"


def _forms():
    zeros, poles, k = _zpk_s()
    sos_z = np.vstack([sig.zpk2sos(*sig.bilinear_zpk(*sig.tf2zpk(n, d), fs=1.0 / DT))
                       for n, d in _factors()])
    return {
        "sections_s": f"sections = {_rows(_sections_s())}",
        "zpk_s": (f"zeros_rad_s = {_roots_toml(zeros)}\npoles_rad_s = {_roots_toml(poles)}\n"
                  f"gain = {k:.17g}"),
        "sections_z": f"dt_s = {DT}\nsections = {_rows(sos_z)}",
    }


@pytest.mark.parametrize("form", ["sections_s", "zpk_s", "sections_z"])
def test_a_factored_controller_is_the_product_of_its_factors(form):
    p = problem_from_toml_text(_toml(_forms()[form]), name="n")
    assert isinstance(p.controller, ct.StateSpace) and p.controller.nstates == 10
    w = np.logspace(0, math.log10(np.pi / DT), 400)
    if form.endswith("_z"):
        # in z: the loop runs Tustin of the continuous equivalent, which is the sections
        # given; they are the bilinear map of the factors in s (scipy), so on the unit circle
        Cd = ct.c2d(p.controller, DT, "tustin")
        z = np.exp(1j * w * DT)
        warped = 2.0 / DT * np.tan(w * DT / 2.0)
        np.testing.assert_allclose(freqresp(Cd, w), _response(warped), rtol=1e-7, atol=0)
        np.testing.assert_allclose(Cd(z).ravel(), _response(warped), rtol=1e-7, atol=0)
    else:
        np.testing.assert_allclose(freqresp(p.controller, w), _response(w), rtol=1e-9, atol=0)


def test_the_same_controller_four_ways_designs_the_same_dob():
    """num/den (the polynomial), sections and zpk in s, sections in z: one loop, one DOB."""
    C = ct.tf([1.0], [1.0])
    for num, den in _factors():
        C = C * ct.tf(num, den)
    numden = (f"num = [{', '.join(f'{x:.17g}' for x in C.num[0][0])}]\n"
              f"den = [{', '.join(f'{x:.17g}' for x in C.den[0][0])}]")
    assert max(abs(x) for x in C.num[0][0]) > 1e30  # the ill-conditioned polynomial
    designs = {}
    for name, form in {"numden": numden, **_forms()}.items():
        # 12 Laguerre functions: the same loop gives the same design at any basis size (the
        # default nehari basis adds the optimum's 40 poles, and its loop radii agree to 1.3e-6)
        designs[name] = qd.design_socp(problem_from_toml_text(_toml(form), name="n"),
                                       basis="laguerre", order=12)
    ref = designs["sections_s"]
    assert ref.status == qd.result.OPTIMAL and ref.info["sampled_loop"]["stable"]
    for name, d in designs.items():
        assert d.status == ref.status, name
        np.testing.assert_allclose(d.verified_gamma, ref.verified_gamma, rtol=1e-6, atol=0,
                                   err_msg=name)
        np.testing.assert_allclose(d.info["sampled_loop"]["spectral_radius"],
                                   ref.info["sampled_loop"]["spectral_radius"], rtol=1e-7,
                                   atol=0, err_msg=name)


def test_a_zpk_controller_in_z_is_its_sampled_factors():
    # a PI in z at the loop's rate: 0.5 (z - 0.99) / (z - 1), and a notch pair inside
    w = 2 * np.pi * 4000.0 * DT
    text = _toml(f"dt_s = {DT}\nzeros_z = [0.99, [{0.98 * math.cos(w):.17g}, "
                 f"{0.98 * math.sin(w):.17g}]]\npoles_z = [1.0, [{0.7 * math.cos(w):.17g}, "
                 f"{0.7 * math.sin(w):.17g}]]\ngain = 0.5")
    p = problem_from_toml_text(text, name="z")
    assert p.loop.dt_s == DT
    Cd = ct.c2d(p.controller, DT, "tustin")
    zs = np.exp(1j * np.linspace(0.01, 3.1, 300))
    zz = [0.99, 0.98 * np.exp(1j * w), 0.98 * np.exp(-1j * w)]
    pp = [1.0, 0.7 * np.exp(1j * w), 0.7 * np.exp(-1j * w)]
    expect = 0.5 * np.prod([zs - z for z in zz], axis=0) / np.prod([zs - q for q in pp], axis=0)
    np.testing.assert_allclose(Cd(zs).ravel(), expect, rtol=1e-9, atol=0)


@pytest.mark.parametrize("controller, message", [
    ("sections = [[1.0, 2.0, 3.0, 1.0, 2.0]]", "rows \\[b0, b1, b2, a0, a1, a2\\]"),
    ("sections = []", "non-empty list of rows"),
    ("sections = [[1.0, 2.0, 3.0, 0.0, 1.0, 2.0]]", "improper"),
    ("sections = [[1.0, 2.0, 3.0, 0.0, 0.0, 0.0]]", "zero denominator"),
    ("sections = [[0.0, 0.0, 0.0, 1.0, 2.0, 3.0]]", "identically zero"),
    (f"dt_s = {DT}\nsections = [[1.0, 0.5, 0.0, 0.0, 1.0, 0.0]]", "a0 = 0 in z\\^-1"),
    (f"dt_s = {DT}\nsections = [[1.0, 0.5, 0.0, 1.0, 1.0, 0.0]]", "pole at z = -1"),
    ("zeros_rad_s = [-1.0]\npoles_rad_s = [0.0]", "needs its gain"),
    ("zeros_rad_s = [-1.0, -2.0]\npoles_rad_s = [0.0]\ngain = 1.0", "improper"),
    ("zeros_rad_s = [[-1.0, 2.0, 3.0]]\npoles_rad_s = [0.0, -1.0, -2.0]\ngain = 1.0",
     "must be \\[re, im\\]"),
    ("zeros_rad_s = [\"a\"]\npoles_rad_s = [0.0]\ngain = 1.0", "must be a finite number"),
    (f"dt_s = {DT}\nzeros_rad_s = [-1.0]\npoles_rad_s = [0.0]\ngain = 1.0",
     "takes zeros_z and poles_z"),
    ("zeros_z = [0.9]\npoles_z = [1.0]\ngain = 1.0", "needs its dt_s"),
    ("sections = [[0.0, 1.0, 1.0, 0.0, 1.0, 0.0]]\nzeros_rad_s = [-1.0]",
     "sections and zeros/poles"),
    ("num = [1.0]\nsections = [[0.0, 1.0, 1.0, 0.0, 1.0, 0.0]]", "num/den and a factored"),
    ("sections = [[0.0, 1.0, 1.0, 0.0, 1.0, 0.0]]\nq = 1", "unknown keys: q"),
    ("sections = [[0.0, 0.0, -1.0, 0.0, 1.0, 0.0]]", "does not stabilise"),
])
def test_bad_factored_controllers_are_refused_with_their_reason(controller, message):
    with pytest.raises(qd.ProblemError, match=message):
        problem_from_toml_text(_toml(controller), name="bad")


def test_the_cli_refuses_a_bad_factored_controller_in_one_line(refused_design):
    refused_design(_toml("zeros_z = [0.9]\npoles_z = [1.0]\ngain = 1.0"), "needs its dt_s")


# --- plants given factored: multiplied out, their roots checked -------------------------------

PLANT = '[plant]\nnum = [1.2566e6]\nden = [1.0, 638.3, 6283.2]'


def _with_plant(plant: str, extra: str = "") -> str:
    return _toml(_forms()["sections_s"]).replace(PLANT, plant) + extra


def test_a_factored_plant_is_the_same_plant():
    ref = problem_from_toml_text(_toml(_forms()["sections_s"]), name="r")
    roots = np.roots([1.0, 638.3, 6283.2])
    zpk = problem_from_toml_text(_with_plant(
        f"[plant]\npoles_rad_s = [{roots[0]:.17g}, {roots[1]:.17g}]\ngain = 1.2566e6"), name="z")
    sos = problem_from_toml_text(_with_plant(
        "[plant]\nsections = [[0.0, 0.0, 1.2566e6, 1.0, 638.3, 6283.2]]"), name="s")
    w = np.logspace(0, 5, 50)
    for p in (zpk, sos):
        np.testing.assert_allclose(freqresp(p.plant, w), freqresp(ref.plant, w), rtol=1e-12,
                                   atol=0)
    # a [[plants]] entry too: a resonance at 9 kHz on top of P_n, as two sections
    wn = 2 * np.pi * 9000.0
    extra = ("[[plants]]\nname = \"mode\"\nsections = [[0.0, 0.0, 1.2566e6, 1.0, 638.3, "
             f"6283.2], [0.0, 0.0, {wn * wn:.17g}, 1.0, {0.04 * wn:.17g}, {wn * wn:.17g}]]\n")
    p = problem_from_toml_text(_toml(_forms()["sections_s"]) + extra, name="m")
    (name, Pi, _), = p.plants
    s = 1j * w
    expect = 1.2566e6 / (s * s + 638.3 * s + 6283.2) * wn**2 / (s * s + 0.04 * wn * s + wn**2)
    np.testing.assert_allclose(freqresp(Pi, w), expect, rtol=1e-10, atol=0)


@pytest.mark.parametrize("plant, message", [
    (f"[plant]\ndt_s = {DT}\nsections = [[0.0, 1.0, 0.0, 1.0, -0.9, 0.0]]",
     "a plant is continuous"),
    # twenty poles at -1000: the product polynomial cannot hold them (np.roots spreads them)
    ("[plant]\npoles_rad_s = [" + ", ".join(["-1000.0"] * 20) + "]\ngain = 1e60",
     "moves a root"),
])
def test_bad_factored_plants_are_refused_with_their_reason(plant, message):
    with pytest.raises(qd.ProblemError, match=message):
        problem_from_toml_text(_with_plant(plant), name="bad")
