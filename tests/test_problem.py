import control as ct
import numpy as np
import pytest
from reference_cases import PAPER_TOML

import qdesign as qd
from qdesign import ProblemError, load_problem
from qdesign.core.lti import freqresp


def _replace(table, new):
    """PAPER_TOML with one table's body replaced (or removed when new is None)."""
    out, skip = [], False
    for line in PAPER_TOML.splitlines():
        if line.startswith("["):
            skip = line.strip() == f"[{table}]"
            if skip and new is not None:
                out.append(line)
                out.append(new)
            continue_ = skip
            if continue_:
                continue
        elif skip:
            continue
        out.append(line)
    return "\n".join(out) + "\n"


def test_paper_is_section_iv(paper):
    s = 1j * np.array([0.0, 10.0, 1000.0])
    w = s.imag
    Gv = 2.2 / ((0.075 * s + 1) * (0.001 * s + 1))
    Cv = 550 * (0.24 * s + 1) * (0.046 * s + 1) / ((1.6 * s + 1) * (1.3 * s + 1))
    np.testing.assert_allclose(freqresp(paper.plant, w), Gv, rtol=1e-12, atol=0)
    np.testing.assert_allclose(freqresp(paper.controller, w), Cv, rtol=1e-12, atol=0)
    np.testing.assert_allclose(freqresp(paper.W_PD, w), 5 * (s + 60) / (s + 5), rtol=1e-12, atol=0)
    np.testing.assert_allclose(freqresp(paper.W_MD, w), (0.05 * s + 1) / 3.8, rtol=1e-12, atol=0)
    np.testing.assert_allclose(freqresp(paper.weights["W_P"], w), (3.333 * s + 65) / (s + 0.65),
                               rtol=1e-12, atol=0)
    np.testing.assert_allclose(freqresp(paper.weights["W_M"], w), (0.008 * s + 1) / 2,
                               rtol=1e-12, atol=0)
    np.testing.assert_allclose(freqresp(paper.pseudo_plant, w), 1 / (1e-4 * s**2 + 0.004 * s + 1),
                               rtol=1e-12, atol=0)
    assert paper.name == "paper" and paper.relative_degree == 2
    assert paper.source == "embedded:paper"


def test_file_equals_embedded(write_problem, paper):
    p = load_problem(write_problem(PAPER_TOML))
    assert p.name == "paper_copy"
    w = np.logspace(-2, 4, 50)
    np.testing.assert_allclose(freqresp(p.plant, w), freqresp(paper.plant, w), rtol=1e-12, atol=0)


def test_double_integrator_plant_is_allowed(write_problem):
    from reference_cases import DOUBLE_INTEGRATOR

    p = load_problem(write_problem(DOUBLE_INTEGRATOR))
    assert p.relative_degree == 2 and p.controller_name == "lead"
    # C_v does not stabilise 1/(J s^2): the same plant with the paper's controller is refused
    text = _replace("plant", "num = [1.0]\nden = [0.01, 0.0, 0.0]")
    with pytest.raises(ProblemError, match="does not stabilise"):
        load_problem(write_problem(text))


def test_open_loop_overrides_controller(write_problem):
    text = PAPER_TOML + "[open_loop]\nnum = [50.0]\nden = [0.5, 1.0]\n"
    p = load_problem(write_problem(text))
    np.testing.assert_allclose(freqresp(p.L, np.array([2.0])), 50 / (1 + 1j), rtol=1e-12, atol=0)


def test_paper_states_its_loop(paper):
    # Section IV: 1 kHz; the margins need one sample of computation and three of loop delay
    assert paper.dt_s == 0.001 and not paper.dt_is_default
    assert paper.loop.computation_delay_samples == 1 and paper.loop.extra_delay_samples == 3
    assert paper.pod is not None and paper.pod.model == "two-axes-gimbal"
    assert paper.disturbance.at == "base" and paper.disturbance.freq_hz == (0.5, 3.0, 10.0)
    assert paper.monte_carlo.time_constants == ((0.7, 1.3), (0.5, 2.0))
    assert paper.controller_name == "zero-type"


def test_defaults_assume_no_gimbal(write_problem):
    p = load_problem(write_problem(PAPER_TOML))  # the paper's transfer functions, no settings
    assert p.pod is None and p.loop.sensor is None and p.loop.delay_samples == 0
    assert p.disturbance.at == "input" and p.monte_carlo.extra_delay_samples is None
    # 20x the fastest corner (1000 rad/s = 159 Hz) on a 1-2-5 scale: 1/3183 s -> 2e-4 s
    assert p.dt_is_default and p.dt_s == 2e-4
    # a thirtieth, tenth and third of the 13.85 Hz crossover, two digits
    assert p.disturbance_freqs_hz == (0.46, 1.4, 4.6)


def test_controller_that_does_not_stabilise_is_refused(write_problem):
    text = _replace("controller", "num = [-1.0]\nden = [1.0]")
    with pytest.raises(ProblemError, match="the controller does not stabilise the nominal loop"):
        load_problem(write_problem(text))


def test_validation_needs_no_python_control(tmp_path):
    import subprocess
    import sys

    bad = tmp_path / "bad.toml"
    bad.write_text(_replace("plant", "num = [true]\nden = [1.0, 1.0]"))
    code = ("import sys\nfrom qdesign.problem import check_problem_file\n"
            "from qdesign.core.errors import ProblemError\n"
            f"try:\n    check_problem_file({str(bad)!r})\nexcept ProblemError as e:\n"
            "    print(e)\nprint('control' in sys.modules, 'scipy' in sys.modules)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    lines = r.stdout.strip().splitlines()
    assert lines[0] == "plant.num[0] must be a real number, got bool True"
    assert lines[1] == "False False"


BAD = [
    (_replace("plant", None), "missing required table \\[plant\\]"),
    (_replace("weights.W_PD", None), "missing required table \\[weights.W_PD\\]"),
    (_replace("weights.W_MD", None), "missing required table \\[weights.W_MD\\]"),
    ("[plant]\nnum = [1.0]\nden = [1.0, 1.0]\n", "missing required table \\[weights\\]"),
    (_replace("plant", "num = [nan]\nden = [1.0, 1.0]"), "plant.num\\[0\\] is nan"),
    (_replace("plant", "num = [1.0]\nden = [inf, 1.0]"), "plant.den\\[0\\] is inf"),
    (_replace("weights.W_PD", "num = [1.0]\nden = [-inf, 1.0]"), "is -inf"),
    (_replace("plant", "num = [1.0]\nden = []"), "plant.den is empty"),
    (_replace("plant", "num = [1.0]\nden = [0.0, 0.0]"), "plant.den is all zero"),
    (_replace("plant", "num = [1.0]"), "\\[plant\\] has no 'den' list"),
    (_replace("plant", "num = ['a']\nden = [1.0]"), "plant.num\\[0\\] must be a real number"),
    (_replace("plant", "num = [1.0, 2.0, 3.0]\nden = [1.0, 1.0]"), "plant is improper"),
    (_replace("plant", "num = [-1.0, 2.0]\nden = [1.0, 3.0, 1.0]"),
     "plant has zeros in the closed right half plane \\(2\\): non-minimum-phase"),
    (_replace("plant", "num = [1.0, 0.0, 4.0]\nden = [1.0, 3.0, 3.0, 1.0]"),
     "plant has zeros in the closed right half plane \\(.*2j.*\\)"),
    (_replace("plant", "num = [0.0]\nden = [1.0, 1.0]"), "plant numerator is zero"),
    (_replace("weights.W_PD", "num = [1.0]\nden = [1.0, -3.0]"),
     "weights.W_PD has poles in the closed right half plane \\(3\\)"),
    (_replace("weights.W_MD", "num = [1.0]\nden = [1.0, 0.0]"),
     "weights.W_MD has poles in the closed right half plane \\(0\\)"),
    (_replace("weights.W_PD", "num = [1.0, 0.0]\nden = [1.0]"), "weights.W_PD is improper"),
    (_replace("pseudo_plant", "num = [1.0]\nden = [1.0, 1.0]"),
     "pseudo_plant has relative degree 1, below the plant's 2"),
    (_replace("pseudo_plant", "num = [1.0]\nden = [1.0, -1.0, 1.0]"),
     "pseudo_plant has poles in the closed right half plane"),
    (PAPER_TOML + "[foo]\nx = 1\n", "unknown top-level keys: foo"),
    (PAPER_TOML.replace("[weights.W_MD]",
                        "[weights.W_X]\nnum = [1.0]\nden = [1.0]\n[weights.W_MD]"),
     "unknown weights: W_X"),
    (PAPER_TOML.replace("[plant]\nnum = [2.2]\nden = [7.5e-5, 0.076, 1.0]\n", "plant = 3\n"),
     "\\[plant\\] must be a table"),
    ("[plant\n", "is not valid TOML"),
    # types: a coefficient is a real number, a list a list
    (_replace("plant", "num = [true]\nden = [1.0, 1.0]"),
     "plant.num\\[0\\] must be a real number, got bool True"),
    (_replace("plant", "num = ['1']\nden = [1.0, 1.0]"),
     "plant.num\\[0\\] must be a real number, got str '1'"),
    (_replace("plant", "num = [[1.0]]\nden = [1.0, 1.0]"),
     "plant.num\\[0\\] must be a real number, got list"),
    (_replace("plant", "num = 1.0\nden = [1.0, 1.0]"),
     "plant.num must be a list of numbers, got float 1.0"),
    # ranges: overflow, subnormal and huge integers
    (_replace("plant", "num = [1e308]\nden = [1e-320, 1.0]"), "outside the supported magnitude"),
    (_replace("plant", "num = [1.0]\nden = [1e200, 1.0]"), "outside the supported magnitude"),
    (_replace("plant", "num = [1.0]\nden = [" + "9" * 400 + ", 1.0]"),
     "plant.den\\[0\\] is inf"),
    # sizes: a degree above the maximum
    (_replace("plant", "num = [1.0]\nden = [" + ", ".join(["1.0"] * 400) + "]"),
     "plant.den has degree 399, above the supported maximum 30"),
    # the new tables
    (PAPER_TOML + "[loop]\nnum = [1.0]\nden = [1.0]\n", "moved to \\[open_loop\\]"),
    (PAPER_TOML + "[loop]\ndt_s = -1.0\n", "loop.dt_s must be positive"),
    (PAPER_TOML + "[loop]\ndt_s = true\n", "loop.dt_s must be a number, got True"),
    (PAPER_TOML + "[loop]\nextra_delay_samples = 2.5\n",
     "loop.extra_delay_samples must be an integer"),
    (PAPER_TOML + "[loop]\nextra_delay_samples = 5000\n",
     "loop.extra_delay_samples must lie in \\[0, 1000\\]"),
    (PAPER_TOML + "[loop]\nsensor_noise_rms = -1\n", "sensor_noise_rms must be a finite"),
    (PAPER_TOML + "[loop.sensor]\nnum = [1.0]\nden = [1.0, -1.0]\n",
     "loop.sensor has poles in the closed right half plane"),
    (PAPER_TOML + "[loop]\nfoo = 1\n", "\\[loop\\] has unknown keys: foo"),
    (PAPER_TOML + "[monte_carlo]\ngain = [1.3, 0.7]\n", "low is above high"),
    # issue #30: a gain of 1e300 was an internal error downstream
    (PAPER_TOML + "[monte_carlo]\ngain = [0.5, 1e300]\n",
     r"monte_carlo.gain = \[0.5, 1e\+300\]: factors must lie in \[0.001, 1000\]"),
    (PAPER_TOML + "[monte_carlo]\ntime_constants = [1e-5, 2.0]\n", "factors must lie in"),
    (PAPER_TOML + "[monte_carlo]\nsamples = 0\n", "monte_carlo.samples must lie in"),
    (PAPER_TOML + "[monte_carlo]\ntime_constants = [[1, 2], [1, 2], [1, 2]]\n",
     "has 3 ranges; the plant has 2 non-zero poles"),
    (PAPER_TOML + "[disturbance]\nat = 'base'\n", "needs \\[pod\\]|of a \\[pod\\] model"),
    (PAPER_TOML + "[disturbance]\nat = 'top'\n", "disturbance.at must be one of"),
    (PAPER_TOML + "[pod]\nmodel = 'tripod'\n", "pod.model must be one of two-axes-gimbal"),
    (PAPER_TOML + "[pod]\nmodel = 'two-axes-gimbal'\nwheels = 3\n", "pod has no parameter"),
    (PAPER_TOML + "[pod]\nmodel = 'two-axes-gimbal'\nsample_time_s = 0.002\n",
     "set it in \\[loop\\]"),
    (PAPER_TOML + "[design.socp]\ngrid_points = 0\n", "design.socp.grid_points must lie in"),
    (PAPER_TOML + "[design.socp]\ntol = -1\n", "design.socp.tol must be positive"),
    (PAPER_TOML + "[design.hinf]\nfoo = 1\n", "\\[design.hinf\\] has unknown keys: foo"),
    (PAPER_TOML + "[design]\nbar = 1\n", "\\[design\\] has unknown keys: bar"),
]


@pytest.mark.parametrize("text, message", BAD)
def test_bad_problem(write_problem, text, message):
    with pytest.raises(ProblemError, match=message):
        load_problem(write_problem(text))


def test_missing_file(tmp_path):
    with pytest.raises(ProblemError, match="no problem file at"):
        load_problem(tmp_path / "nope.toml")


@pytest.mark.parametrize("content, message", [
    (b"\x00\x01\x02binary", "is not a text file"),
    ("# caf\u00e9\n".encode("latin-1") + PAPER_TOML.encode(), "is not UTF-8 text"),
    (PAPER_TOML.encode("utf-16"), "is not a text file|is not UTF-8 text"),
])
def test_undecodable_files(tmp_path, content, message):
    path = tmp_path / "p.toml"
    path.write_bytes(content)
    with pytest.raises(ProblemError, match=message):
        load_problem(path)


def test_unreadable_file(unreadable_problem):
    path, message = unreadable_problem
    with pytest.raises(ProblemError, match=message):
        load_problem(path)


def test_problem_error_is_value_error():
    assert issubclass(qd.ProblemError, ValueError)
    assert issubclass(qd.SolverTimeout, qd.SolverError)


def test_weights_are_lti(paper):
    assert all(isinstance(w, ct.TransferFunction) for w in paper.weights.values())


def test_what_is_kept_on_a_problem_is_not_kept_on_its_replacement():
    """qdesign.core.memo keeps a problem's corner frequencies and sampled model on the
    object: a problem made from it with another plant computes its own, and the first keeps
    its values."""
    import dataclasses

    from qdesign.core.discrete import loop_model
    from qdesign.core.grid import band_rad_s
    from qdesign.core.lti import dc_gain

    p = qd.load_problem("paper")
    band, model = band_rad_s(p), loop_model(p, 1e-3)
    # ten times the gain, poles ten times faster: a wider band, an inverse 10x smaller at DC
    other = dataclasses.replace(p, plant=ct.tf([2.2], [7.5e-7, 0.0076, 1.0]) * 10)
    assert band_rad_s(other)[1] > 5 * band[1]
    np.testing.assert_allclose(dc_gain(loop_model(other, 1e-3).inverse),
                               dc_gain(model.inverse) / 10, rtol=1e-6, atol=0)
    assert band_rad_s(p) == band and loop_model(p, 1e-3) is model
    assert band_rad_s(qd.load_problem("paper")) == band  # as a problem that kept nothing
