import os
import warnings

import pytest
from hypothesis import settings

import qdesign as qd
from qdesign.core.threads import limit_by_environment

# BLAS as the command line runs it: its thread variables set before numpy loads (one thread
# unless QDESIGN_BLAS_THREADS says otherwise), for the library and for the tests' own
# reference numerics alike; two OpenBLAS threads per worker beside a busy core spin against
# each other (the suite took 10% longer so)
limit_by_environment()

# One process per design in the suite: pytest-xdist's workers are its parallelism, and worker
# processes of compare inside them would only contend for the same cores. The tests of the
# workers themselves ask for them (``--jobs 2``, ``QDESIGN_JOBS`` set by monkeypatch).
os.environ.setdefault("QDESIGN_JOBS", "1")

# The property tests draw the same examples on every machine and in every run (derandomize):
# the default run is reproducible, its time too (an unlucky draw of hard examples had one
# property take 7.6 s for 1.7 s); the -m slow variants cover more of each space.
settings.register_profile("qdesign", derandomize=True)
settings.load_profile("qdesign")


@pytest.fixture(scope="session")
def paper():
    return qd.load_problem("paper")


@pytest.fixture(scope="session")
def paper_hinf(paper):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return qd.design_hinf(paper)


@pytest.fixture(scope="session")
def paper_cli_compare(tmp_path_factory):
    """``qdesign compare paper --out DIR --mc-samples 5 --design mine=low.json --routes
    hinf,socp,socp-closed-loop`` run once (with the time domain and every figure) for the
    modules of the ``paper_comparison`` group: a continuous Q, one in z, one judged by another
    objective (eq. (27)) and a saved one; every route is compared by ``paper_comparison``.

    Returns a dict: ``low`` (the saved order-3 Q in z), ``saved`` (its JSON), ``out`` (the
    directory), ``data`` (compare.json), ``rc``, ``stdout`` and ``stderr`` of the command.
    """
    import contextlib
    import io
    import json

    from qdesign.cli import main

    d = tmp_path_factory.mktemp("cmp")
    low = qd.design_low_order(qd.load_problem("paper"), 3)
    saved = d / "low.json"
    saved.write_text(low.to_json())
    out = d / "out"
    so, se = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        rc = main(["compare", "paper", "--out", str(out), "--mc-samples", "5",
                   "--design", f"mine={saved}", "--routes", "hinf,socp,socp-closed-loop"])
    return {"low": low, "saved": saved, "out": out, "rc": rc, "stdout": so.getvalue(),
            "stderr": se.getvalue(), "data": json.loads((out / "compare.json").read_text())
            if rc == 0 else None}


@pytest.fixture(scope="session")
def paper_closed_loop(paper):
    """The paper's continuous socp design of eq. (27) with eq. (31) held (about 8 s)."""
    return qd.design_socp(paper, continuous=True, formulation="closed_loop", hard=["eq31"])


@pytest.fixture(scope="session")
def paper_comparison(paper):
    """``qd.compare(paper)`` without the time domain, made once for the modules that read it
    (their xdist group, ``paper_comparison``, keeps them on one worker)."""
    return qd.compare(paper, simulate=False, mc_samples=5, jobs=1)


# the paper's loop with a "measured" plant 3x the nominal gain (|Delta| = 2): the hinf and
# Nehari Qs keep the sampled loop stable but cannot impose the data, the socp one can
X3_FREQ_HZ = [0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0]


def paper_x3_toml() -> str:
    """The paper's problem file with the measurement ``x3`` of ``6.6 / (7.5e-5 s^2 + 0.076 s
    + 1)`` (the nominal gain times 3) at :data:`X3_FREQ_HZ`."""
    import control as ct
    import numpy as np
    from reference_cases import PAPER_TOML

    r = [complex(ct.tf([6.6], [7.5e-5, 0.076, 1.0])(2j * np.pi * x)) for x in X3_FREQ_HZ]
    return PAPER_TOML + ("[[measurements]]\nname = 'x3'\n" f"freq_hz = {X3_FREQ_HZ}\n"
                         f"re = {[v.real for v in r]}\nim = {[v.imag for v in r]}\n")


@pytest.fixture(scope="session")
def paper_x3():
    """``(problem, comparison)`` of :func:`paper_x3_toml`: hinf, socp and nehari compared
    without the time domain, made once for the two tests that read it (their xdist group:
    ``nyquist_paper_comparison``)."""
    p = qd.problem_from_toml_text(paper_x3_toml(), name="paper_x3")
    return p, qd.compare(p, simulate=False, mc_samples=2, jobs=1,
                         routes=["hinf", "socp", "nehari"])


@pytest.fixture(scope="session")
def high_rate_exported(tmp_path_factory):
    """The 26 kHz axis of tests/test_high_rate designed and exported by the CLI, made once for
    the modules of the ``high_rate`` xdist group: ``(Design, filters.json as a dict)``."""
    import json

    from test_high_rate import _toml

    from qdesign.cli import main

    tmp = tmp_path_factory.mktemp("hr")
    spec = tmp / "hr.toml"
    spec.write_text(_toml())
    assert main(["design", str(spec), "--json", str(tmp / "d.json")]) == 0
    assert main(["export", str(tmp / "d.json"), "--out", str(tmp / "exp")]) == 0
    return (qd.Design.from_json(tmp / "d.json"),
            json.loads((tmp / "exp" / "filters.json").read_text()))


@pytest.fixture
def write_problem(tmp_path):
    def _write(text, name="p.toml"):
        path = tmp_path / name
        path.write_text(text)
        return path

    return _write


@pytest.fixture
def unreadable_problem(tmp_path):
    """``(path, message)``: a problem file this process cannot read, and what the error says.

    Root reads every file whatever its mode, so there the path is a directory instead.
    """
    import os

    from reference_cases import PAPER_TOML

    path = tmp_path / "p.toml"
    path.write_text(PAPER_TOML)
    path.chmod(0)
    if os.access(path, os.R_OK):
        path.chmod(0o644)
        path = tmp_path / "dir.toml"
        path.mkdir()
        yield path, "is a directory"
    else:
        yield path, "permission denied"
        path.chmod(0o644)


@pytest.fixture
def refused_design(tmp_path, capsys):
    """``refused(text, message)``: ``qdesign design`` on a problem file refuses it in one line.

    Exit status 2, one line on stderr holding ``message``, no design JSON written.
    """
    from qdesign.cli import main

    def _refused(text, message):
        f = tmp_path / "bad.toml"
        f.write_text(text)
        out = tmp_path / "d.json"
        rc = main(["design", str(f), "--json", str(out)])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and len(err.splitlines()) == 1 and message in err, err
        assert not out.exists()

    return _refused


def stalling_solve(real, failed, unequal):
    """A stand-in for ``qdesign.routes.socp.solve`` that fails every solve whose working sets
    differ.

    ``unequal(terms)`` says whether they do; each failed solve's terms' sizes go to
    ``failed``. The rest go to ``real``.
    """
    from qdesign.certified.result import SOLVER_ERROR
    from qdesign.routes.solvers import SOCPResult

    def stalling(terms, n, **kw):
        if unequal(terms):
            failed.append({t.offsets[0].size for t in terms})
            return SOCPResult(SOLVER_ERROR, None, None, "InsufficientProgress", 0.0, {})
        return real(terms, n, **kw)

    return stalling
