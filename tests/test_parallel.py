"""Workers by fork (qdesign.core.parallel) and BLAS threads under control (qdesign.core.threads)."""

import os
import subprocess
import sys

import pytest

import qdesign as qd
from qdesign.core.parallel import fork_map, jobs


def _square(i):
    return i * i


def test_fork_map_gives_every_result_once(monkeypatch):
    for n_jobs in ("1", "2"):
        monkeypatch.setenv("QDESIGN_JOBS", n_jobs)
        assert sorted(fork_map(_square, 7)) == [(i, i * i) for i in range(7)]


def _frozen(i):
    import gc

    return gc.get_freeze_count()


def test_workers_see_the_callers_objects_frozen_and_the_caller_gets_them_back(monkeypatch):
    import gc

    monkeypatch.setenv("QDESIGN_JOBS", "2")
    assert gc.get_freeze_count() == 0
    counts = dict(fork_map(_frozen, 2))
    # the objects of this test process (thousands: pytest, numpy, qdesign) are frozen in both
    assert min(counts.values()) > 1000
    assert gc.get_freeze_count() == 0


def _fails(i):
    if i == 2:
        raise qd.ProblemError("case 2 is bad")
    return i


def test_an_error_in_a_worker_is_raised_here(monkeypatch):
    monkeypatch.setenv("QDESIGN_JOBS", "2")
    with pytest.raises(qd.ProblemError, match="case 2 is bad"):
        list(fork_map(_fails, 4))


@pytest.mark.parametrize("value", ["0", "-1", "two", "1.5"])
def test_bad_job_count_is_refused(monkeypatch, value):
    monkeypatch.setenv("QDESIGN_JOBS", value)
    with pytest.raises(qd.ProblemError, match="QDESIGN_JOBS must be a positive integer"):
        jobs()


def test_compare_is_the_same_with_and_without_workers(monkeypatch, write_problem):
    """Every number of a comparison is the same computed in workers or in this process."""
    from reference_cases import DC_MOTOR

    import qdesign.harness.comparison as cmp_mod

    p = qd.load_problem(write_problem(DC_MOTOR))
    # three routes are enough to see a difference the workers make (the low-order row, the
    # costliest, runs through the same fork_map)
    every = cmp_mod.variants(p)
    monkeypatch.setattr(cmp_mod, "variants", lambda prob: [v for v in every if v[0] in
                                                          ("hinf", "socp", "nehari")])
    out = {}
    for n_jobs in ("1", "2"):
        monkeypatch.setenv("QDESIGN_JOBS", n_jobs)
        r = qd.compare(p, mc_samples=20, simulate=False)
        d = r.to_dict()
        for row in d["rows"]:
            row.pop("solve_time_s", None)
        d.pop("timings_s", None)
        out[n_jobs] = d
    assert out["1"]["rows"] == out["2"]["rows"]


def test_blas_is_limited_when_entered_before_numpy():
    """The CLI enters blas_threads before any numerics are imported: the limit must hold."""
    code = ("from qdesign.core.threads import blas_threads\n"
            "with blas_threads():\n"
            "    import numpy\n"
            "    from threadpoolctl import threadpool_info\n"
            "    print(sorted({i['num_threads'] for i in threadpool_info()"
            " if i['user_api'] == 'blas'}))\n")
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    env.pop("QDESIGN_BLAS_THREADS", None)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=True).stdout
    assert out.strip() == "[1]"


def test_cli_limits_blas_through_the_environment():
    """The CLI sets the BLAS variables before numpy loads, and keeps the user's own."""
    code = ("import os\nfrom qdesign.cli import main\nmain(['design', 'nope.toml'])\n"
            "print(os.environ.get('OPENBLAS_NUM_THREADS'), os.environ.get('MKL_NUM_THREADS'))\n")
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    env.pop("QDESIGN_BLAS_THREADS", None)
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**env, "MKL_NUM_THREADS": "3"})
    assert run.stdout.split() == ["1", "3"]
    assert "no problem file at nope.toml" in run.stderr


@pytest.mark.parametrize("value", ["-2", "many", "1.5", "none", "4097",
                                   "123456789012345678901234567890"])
def test_bad_blas_thread_count_is_refused(monkeypatch, value):
    """Issue #30: 30 digits was an internal error and 'none' was taken for 'all'."""
    from qdesign.core.threads import configured_threads

    monkeypatch.setenv("QDESIGN_BLAS_THREADS", value)
    with pytest.raises(qd.ProblemError, match="QDESIGN_BLAS_THREADS must be a positive integer "
                                              "up to 4096 or 'all', got"):
        configured_threads()


def test_blas_thread_count_words(monkeypatch):
    from qdesign.core.threads import configured_threads

    for value, n in (("", 1), ("3", 3), ("all", None), ("0", None)):
        monkeypatch.setenv("QDESIGN_BLAS_THREADS", value)
        assert configured_threads() == n


def test_a_bad_blas_thread_count_is_one_line_at_the_door(monkeypatch, capsys):
    """Refused before anything else, --help included (the parser's choices load numpy)."""
    from qdesign.cli import main

    monkeypatch.setenv("QDESIGN_BLAS_THREADS", "many")
    assert main(["--help"]) == 2
    err = capsys.readouterr().err
    assert err == "qdesign: error: QDESIGN_BLAS_THREADS must be a positive integer up to 4096 " \
                  "or 'all', got 'many'\n"
