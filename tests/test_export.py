"""Discrete DOB filters and their export: SOS, C99, numpy, re-certified (issue #10)."""

import importlib.util
import json
import shutil
import subprocess

import numpy as np
import pytest
import scipy.signal as ss
from reference_cases import OWN_PROBLEMS

import qdesign as qd
from qdesign.certified.result import Design
from qdesign.cli import main
from qdesign.core.discrete import sos_response
from qdesign.loop.export import export_design

# one worker runs this module under pytest-xdist (--dist loadgroup): its module
# fixtures are computed once, not once per worker
pytestmark = pytest.mark.xdist_group("export")

DT = 1e-3
N = 10_000


@pytest.fixture(scope="module")
def designs(paper, paper_hinf):
    # socp designs in z at the paper's 1 kHz; hinf and the continuous low-order Q are sampled
    # (the export's properties hold for any continuous Q of few states: the quick search's,
    # half the full one's evaluations; the full search is tested in test_socp)
    return {"hinf": paper_hinf, "socp": qd.design_socp(paper),
            "socp4": qd.design_low_order(paper, 4, continuous=True, search="quick")}


# the sampled hinf Q costs 8% more on eq. (35) at 1 kHz with the DOB's computation delay
CONT = {"max_degradation": 0.2}


def test_json_round_trip(designs, tmp_path):
    d = designs["hinf"]
    path = tmp_path / "d.json"
    path.write_text(d.to_json())
    back = Design.from_json(path)
    assert back.method == "hinf" and back.status == d.status and back.certified
    assert back.constraints == d.constraints
    w = np.logspace(-1, 5, 50)
    np.testing.assert_allclose(qd.lti.freqresp(back.Q, w), qd.lti.freqresp(d.Q, w), rtol=1e-13,
                               atol=0)
    assert back.problem_object().name == "paper"


# float64 sections of well-conditioned filters: 2e-10 (hinf) to 1e-7 (socp, order 33) here;
# the bounds leave two decades for other BLAS and CPUs (export's own refusal is at 1e-5)
@pytest.mark.parametrize("name, rtol", [("hinf", 1e-8), ("socp", 1e-6), ("socp4", 1e-6)])
def test_sos_equals_discretize_on_the_unit_circle(designs, name, rtol):
    d = designs[name]
    dob = d.discretize(DT)
    sos = dob.sos()
    z = np.exp(1j * np.linspace(1e-4, np.pi, 3000))
    for key, sys in (("Q", dob.Q_d), ("Q_Pn_inv", dob.Q_Pn_inv)):
        ref = np.asarray(sys(z)).ravel()
        err = np.max(np.abs(sos_response(sos[key], z) - ref)) / np.max(np.abs(ref))
        assert err < rtol, (name, key, err)


def _compile(out, tmp_path, ctype):
    gcc = shutil.which("gcc") or shutil.which("cc")
    assert gcc, "the system C compiler is needed for this test"
    fmt = "%.17g"
    harness = tmp_path / "harness.c"
    harness.write_text(f"""
#include <stdio.h>
#include "qdesign_filters.h"
int main(void) {{
    qd_Q_state q; qd_QPinv_state f;
    for (int kind = 0; kind < 2; ++kind) {{   /* 0: impulse, 1: step */
        qd_Q_reset(&q); qd_QPinv_reset(&f);
        for (int k = 0; k < {N}; ++k) {{
            qd_real x = kind ? (qd_real)1 : (qd_real)(k == 0);
            printf("{fmt} {fmt}\\n", (double)qd_Q_step(&q, x), (double)qd_QPinv_step(&f, x));
        }}
    }}
    return 0;
}}
""")
    exe = tmp_path / "harness"
    subprocess.run([gcc, "-std=c99", "-O2", "-Wall", "-Werror", "-I", str(out),
                    str(out / "qdesign_filters.c"), str(harness), "-o", str(exe), "-lm"],
                   check=True, capture_output=True, text=True)
    data = np.loadtxt(subprocess.run([str(exe)], capture_output=True, text=True,
                                     check=True).stdout.splitlines())
    return data[:N], data[N:]


@pytest.mark.parametrize("name, float32, rtol", [
    ("hinf", False, 1e-12), ("socp", False, 1e-12), ("hinf", True, 1e-5), ("socp4", True, 1e-5)])
def test_c_implementation_matches_sosfilt(designs, tmp_path, name, float32, rtol):
    out = tmp_path / "out"
    res = export_design(designs[name], DT, out, float32=float32, max_degradation=0.2)
    assert {p.name for p in res.written} == {"filters.json", "qdesign_filters.h",
                                             "qdesign_filters.c", "qdesign_filters.py"}
    impulse, step = _compile(out, tmp_path, "float" if float32 else "double")
    x_imp = np.zeros(N)
    x_imp[0] = 1.0
    x_step = np.ones(N)
    for col, key in enumerate(("Q", "Q_Pn_inv")):
        sos = res.sos[key]
        for got, x in ((impulse[:, col], x_imp), (step[:, col], x_step)):
            ref = ss.sosfilt(sos, x)
            err = np.max(np.abs(got - ref)) / np.max(np.abs(ref))
            assert err < rtol, (name, key, err)


def test_numpy_reference_matches_sosfilt(designs, tmp_path):
    out = tmp_path / "out"
    res = export_design(designs["hinf"], DT, out, **CONT)
    spec = importlib.util.spec_from_file_location("qdesign_filters", out / "qdesign_filters.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    x = np.sin(np.arange(2000) * 0.01) + (np.arange(2000) % 97 == 0)
    for sos, arr in ((res.sos["Q"], mod.Q_SOS), (res.sos["Q_Pn_inv"], mod.Q_PN_INV_SOS)):
        np.testing.assert_allclose(mod.Cascade(arr).filter(x), ss.sosfilt(sos, x), rtol=1e-12,
                                   atol=1e-14)
    # the DOB: d_hat of the nominal sampled loop (its one sample of computation delay, which
    # the DOB's model carries) with no disturbance is zero
    dob = mod.DOB()
    Pd = qd.discrete.sampled_plant(qd.load_problem("paper"), DT)
    xs, est, u_prev = np.zeros(Pd.nstates), [], 0.0
    for k in range(500):
        y = float((Pd.C @ xs)[0])
        u = np.sin(0.05 * k)
        est.append(dob.estimate(y))
        dob.update(u)
        xs = Pd.A @ xs + Pd.B[:, 0] * u_prev
        u_prev = u
    assert np.max(np.abs(est)) < 1e-9


@pytest.mark.parametrize("name", ["hinf", "socp"])
def test_recertified_costs_agree_with_a_dense_grid_of_the_cascade(designs, tmp_path, name):
    out = tmp_path / "out"
    export_design(designs[name], DT, out, **CONT)
    data = json.loads((out / "filters.json").read_text())
    assert data["dt"] == DT and data["method"].startswith("zoh" if name == "hinf" else "z:")
    p = qd.load_problem("paper")
    sos = np.array(data["filters"]["Q"]["sos"])
    w = np.linspace(0.0, np.pi / DT, 200_001)
    q = sos_response(sos, np.exp(1j * w * DT))
    wpd, wmd = qd.lti.freqresp(p.W_PD, w), qd.lti.freqresp(p.W_MD, w)
    grid = {"eq29": np.abs(wpd * (1 - q)), "eq34": np.abs(wmd * q)}
    grid["eq35"] = np.hypot(grid["eq29"], grid["eq34"])
    for k, g in grid.items():
        bound = data["costs"]["discrete"][k]
        assert data["costs"]["discrete_method"][k] == "bound"
        assert g.max() <= bound <= g.max() * (1 + 1e-4), (k, g.max(), bound)
    checks = data["checks"]
    assert checks["Q_sections_stable"] and checks["Q_Pn_inv_sections_stable"]
    # the sections of an order-48 Q reproduce its DC gain to 1e-7 (zpk of a 48th-order filter)
    np.testing.assert_allclose(checks["Q_d_dc_gain"], checks["Q_dc_gain_design"], rtol=1e-6,
                               atol=0)


def test_fir_design_exports_its_taps(paper, tmp_path):
    d = qd.design_socp(paper, basis="fir", order=32, dt=DT)
    res = export_design(d, DT, tmp_path / "fir")
    data = json.loads((tmp_path / "fir" / "filters.json").read_text())
    taps = np.array(data["filters"]["Q"]["taps"])
    # 32 taps after one sample of delay, behind the DOB's one sample of computation delay
    assert taps[0] == taps[1] == 0.0 and taps.size == 34
    imp = np.zeros(40)
    imp[0] = 1.0
    np.testing.assert_allclose(ss.sosfilt(res.sos["Q"], imp)[:34], taps, rtol=1e-9, atol=1e-12)


def test_cli_export(designs, tmp_path, capsys):
    src = tmp_path / "h.json"
    src.write_text(designs["hinf"].to_json())
    out = tmp_path / "o"
    assert main(["export", str(src), "--dt", "0.001", "--out", str(out), "--max-degradation",
                 "0.2"]) == 0
    text = capsys.readouterr().out
    assert "eq35" in text and "change" in text and "wrote" in text
    assert (out / "qdesign_filters.c").exists()


def test_cli_export_refuses_an_unstable_inverse_and_writes_nothing(tmp_path, capsys):
    # a relative-degree-3 plant sampled fast has a sampling zero near -3.7: P_nd^-1 unstable
    p = qd.problem_from_toml_text(OWN_PROBLEMS["rd3_triple_lag"], name="rd3")
    src = tmp_path / "d.json"
    # (a Q on 12 fixed poles: the refusal is the plant's, the export of the default's 72
    # states the same path at 4x the time; the default nehari basis, rolled off at 2e6 rad/s,
    # is refused at this dt for its sections: 0.0015 off the filter in float64)
    src.write_text(qd.design_socp(p, basis="poles", order=12).to_json())
    out = tmp_path / "o"
    rc = main(["export", str(src), "--dt", "0.001", "--out", str(out), "--force", "--method",
               "exact"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
    assert "zeros on or outside the unit circle" in err and "would be unstable" in err
    assert not out.exists()
    # the separate filters are stable at every dt, and auto picks them here
    assert main(["export", str(src), "--dt", "0.001", "--out", str(out)]) == 0
    data = json.loads((out / "filters.json").read_text())
    assert data["method"].startswith("zoh-separate")


def test_cli_export_refuses_degradation_unless_forced(designs, tmp_path, capsys):
    src = tmp_path / "h.json"
    src.write_text(designs["hinf"].to_json())
    out = tmp_path / "o"
    rc = main(["export", str(src), "--dt", "0.001", "--out", str(out),
               "--max-degradation", "0.001"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "refused" in err and len(err.splitlines()) == 1 and not out.exists()
    assert main(["export", str(src), "--dt", "0.001", "--out", str(out), "--max-degradation",
                 "0.001", "--force"]) == 0
    assert (out / "filters.json").exists()


@pytest.mark.parametrize("content, message", [
    ("not json", "is not JSON"),
    ("{}", "is not a qdesign design JSON"),
])
def test_cli_export_bad_design_file(tmp_path, capsys, content, message):
    src = tmp_path / "d.json"
    src.write_text(content)
    rc = main(["export", str(src), "--dt", "0.001", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and not (tmp_path / "o").exists()


def test_snap_zeros_holds_each_exact_root_once_and_only_near_it():
    # a double zero at z = 1 split by the square root of rounding (as F_y's is), a distinct
    # slow zero 1e-3 away and a zero elsewhere: the two near 1 become exactly 1, nothing else
    from qdesign.core.discrete import EXACT_ZERO_RTOL, snap_zeros, unit_circle_poles

    zz = [1 - 2.5e-8, 1 + 2.5e-8, 1 - 1e-3, 0.5]
    out = snap_zeros(zz, [1.0, 1.0])
    assert sorted(out.real.tolist()) == [0.5, 1 - 1e-3, 1.0, 1.0]
    # a single exact root takes the nearest zero only; one farther than the tolerance none
    one = snap_zeros(zz, [1.0]).real.tolist()
    assert one.count(1.0) == 1 and sorted(one)[:2] == [0.5, 1 - 1e-3]
    assert len({x for x in one if abs(x - 1) < 1e-7}) == 2  # the other half of the pair kept
    far = 1 - 10 * EXACT_ZERO_RTOL
    assert snap_zeros([far], [1.0]).tolist() == [far]
    # the exact roots of a sampled plant: an integrator's z = 1 to the bit, an undamped mode's
    # e^{+-j w T}, a stable pole none
    import control as ct

    r = unit_circle_poles(ct.tf([1.0], [1.0, 0.0, 0.0]), 1e-3)
    assert r.tolist() == [1.0, 1.0]
    r = unit_circle_poles(ct.tf([1.0], [1.0, 0.0, 100.0 ** 2]) * ct.tf([1.0], [1.0, 5.0]), 1e-3)
    np.testing.assert_allclose(sorted(r, key=lambda x: x.imag),
                               [np.exp(-0.1j), np.exp(0.1j)], rtol=0, atol=1e-15)


def test_a_continuous_q_with_poles_far_beyond_nyquist_is_refused_with_what_to_do(tmp_path):
    # the continuous default's roll-off lies at 100x its fastest fixed pole (2e6 rad/s on the
    # relative-degree-3 axis): sampled at 1 ms its sections cannot hold the filter in float64,
    # and the refusal says why and what designs for that loop (Q in z at that sample time)
    from pathlib import Path

    p = qd.load_problem(Path(__file__).resolve().parents[1] / "experiments" / "problems"
                        / "rd3_triple_lag.toml")
    d = qd.design_socp(p)
    assert d.dt is None
    with pytest.raises(qd.ProblemError, match=r"reproduce the filter only to .* nothing "
                       r"written \(the continuous Q's fastest pole, .* rad/s, lies .* times "
                       r"above Nyquist at dt = 0\.001 s: design Q in z at that sample time "
                       r"instead, qdesign design PROBLEM --dt 0\.001\)"):
        export_design(d, 1e-3, tmp_path / "f")
    assert not (tmp_path / "f").exists()
