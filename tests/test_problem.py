import control as ct
import numpy as np
import pytest
from reference_cases import PAPER_TOML

import qdesign as qd
from qdesign import ProblemError, load_problem
from qdesign.lti import freqresp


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
    text = _replace("plant", "num = [1.0]\nden = [0.01, 0.0, 0.0]")
    p = load_problem(write_problem(text))
    assert p.relative_degree == 2


def test_loop_overrides_controller(write_problem):
    text = PAPER_TOML + "[loop]\nnum = [50.0]\nden = [0.5, 1.0]\n"
    p = load_problem(write_problem(text))
    np.testing.assert_allclose(freqresp(p.L, np.array([2.0])), 50 / (1 + 1j), rtol=1e-12, atol=0)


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
    (_replace("plant", "num = ['a']\nden = [1.0]"), "plant.num must be a list of numbers"),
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
]


@pytest.mark.parametrize("text, message", BAD)
def test_bad_problem(write_problem, text, message):
    with pytest.raises(ProblemError, match=message):
        load_problem(write_problem(text))


def test_missing_file(tmp_path):
    with pytest.raises(ProblemError, match="no problem file at"):
        load_problem(tmp_path / "nope.toml")


def test_problem_error_is_value_error():
    assert issubclass(qd.ProblemError, ValueError)
    assert issubclass(qd.SolverTimeout, qd.SolverError)


def test_weights_are_lti(paper):
    assert all(isinstance(w, ct.TransferFunction) for w in paper.weights.values())
