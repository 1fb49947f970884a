import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from sweep_cases import must_not_run, socp_case, square

import qdesign as qd
from qdesign.harness.sweep import case_id, load_results, run_sweep

HERE = Path(__file__).resolve().parent
CASES = [{"order": o, "grid_points": g, "pause_s": 0.4} for o in (6, 8, 10, 12) for g in (100, 150)]


def _results(records):
    return [(r["case"], r["result"]) for r in records]


def test_serial_sweep_and_skip_on_rerun(tmp_path):
    cases = [{"x": i} for i in range(5)]
    recs = run_sweep(square, cases, tmp_path, backend="serial", progress=False)
    assert [r["result"]["y"] for r in recs] == [0, 1, 4, 9, 16]
    assert len(list((tmp_path / "cases").glob("*.json"))) == 5
    again = run_sweep(must_not_run, cases, tmp_path, backend="serial", progress=False)
    assert _results(again) == _results(recs)


def test_case_id_is_stable_and_order_free():
    assert case_id({"a": 1, "b": 2.0}) == case_id({"b": 2.0, "a": 1})
    assert case_id({"a": 1}) != case_id({"a": 2})


# slow (15 s: a loky sweep killed and rerun); that a killed run leaves nothing behind and
# resumes is tested at small size by test_killing_only_the_parent_leaves_no_workers and by
# test_hostile's signals at random times
@pytest.mark.slow
def test_killed_sweep_resumes_to_the_same_results(tmp_path):
    killed, clean = tmp_path / "killed", tmp_path / "clean"
    script = (f"import sys; sys.path.insert(0, {str(HERE)!r})\n"
              "from sweep_cases import socp_case\nfrom qdesign.harness.sweep import run_sweep\n"
              f"run_sweep(socp_case, {CASES!r}, {str(killed)!r}, backend='loky', n_jobs=2, "
              "progress=False)\n")
    proc = subprocess.Popen([sys.executable, "-c", script], start_new_session=True)
    deadline = time.time() + 120
    try:
        while time.time() < deadline:
            done = list((killed / "cases").glob("*.json")) if (killed / "cases").exists() else []
            if len(done) >= 3:
                break
            if proc.poll() is not None:
                pytest.fail("the sweep finished before it could be killed")
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)  # the whole group: parent and loky workers
    finally:
        proc.wait(30)
    part = [r for r in load_results(killed, CASES) if r is not None]
    assert 3 <= len(part) < len(CASES)
    resumed = run_sweep(socp_case, CASES, killed, backend="serial", progress=False)
    reference = run_sweep(socp_case, CASES, clean, backend="serial", progress=False)
    assert _results(resumed) == _results(reference)
    assert not list((killed / "cases").glob(".tmp-*"))
    for r in resumed:  # every file is complete JSON
        json.loads((killed / "cases" / f"{r['id']}.json").read_text())


def test_dask_local_cluster_on_loopback(tmp_path):
    cases = [{"x": i} for i in range(4)]
    a = run_sweep(square, cases, tmp_path / "dask", backend="dask", n_jobs=2, progress=False)
    b = run_sweep(square, cases, tmp_path / "serial", backend="serial", progress=False)
    assert _results(a) == _results(b)


def test_bad_sweeps(tmp_path):
    with pytest.raises(qd.ProblemError, match="unknown backend 'mpi'"):
        run_sweep(square, [{"x": 1}], tmp_path, backend="mpi")
    with pytest.raises(qd.ProblemError, match="duplicate cases"):
        run_sweep(square, [{"x": 1}, {"x": 1}], tmp_path, backend="serial")


def test_truncated_case_file_is_recomputed(tmp_path):
    cases = [{"x": i} for i in range(3)]
    run_sweep(square, cases, tmp_path, backend="serial", progress=False)
    path = tmp_path / "cases" / f"{case_id(cases[1])}.json"
    text = path.read_text()
    path.write_text(text[: len(text) // 2])  # cut short, as by a full disk or an editor
    assert load_results(tmp_path, cases)[1] is None
    again = run_sweep(square, cases, tmp_path, backend="serial", progress=False)
    assert [r["result"]["y"] for r in again] == [0, 1, 4]
    assert json.loads(path.read_text())["result"] == {"y": 1}


def _group_members(pgid: int) -> list[int]:
    """Live (non-zombie) processes of the process group ``pgid``, from /proc."""
    members = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()  # after "pid (comm) "
        state, pgrp = fields[0], int(fields[2])
        if pgrp == pgid and state != "Z":
            members.append(int(entry.name))
    return members


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
def test_killing_only_the_parent_leaves_no_workers(tmp_path):
    cases = [{"order": 6, "grid_points": 100, "pause_s": 30.0 + i} for i in range(2)]
    script = (f"import sys; sys.path.insert(0, {str(HERE)!r})\n"
              "from sweep_cases import socp_case\nfrom qdesign.harness.sweep import run_sweep\n"
              f"run_sweep(socp_case, {cases!r}, {str(tmp_path)!r}, backend='loky', n_jobs=2, "
              "progress=False)\n")
    proc = subprocess.Popen([sys.executable, "-c", script], start_new_session=True)
    try:
        deadline = time.time() + 60
        while time.time() < deadline and len(_group_members(proc.pid)) < 3:
            time.sleep(0.1)  # parent and two workers (plus loky's resource tracker)
        assert len(_group_members(proc.pid)) >= 3, "the workers never started"
        os.kill(proc.pid, signal.SIGKILL)  # the parent alone, as an OOM killer would
        proc.wait(30)
        deadline = time.time() + 15
        while time.time() < deadline and _group_members(proc.pid):
            time.sleep(0.1)
        left = _group_members(proc.pid)
        assert left == [], f"workers outlived the sweep: {left}"
    finally:
        for pid in _group_members(proc.pid):
            os.kill(pid, signal.SIGKILL)


def test_a_case_computed_by_other_code_is_computed_again(tmp_path, capsys):
    # a directory resumed after qdesign (or the sweep's own file) changed had returned the old
    # numbers as new: a record whose code id differs, or that has none, is recomputed
    from qdesign.harness.sweep import code_id

    cases = [{"x": i} for i in range(3)]
    recs = run_sweep(square, cases, tmp_path, backend="serial", progress=False)
    assert {r["code"] for r in recs} == {code_id(square)}
    for i, edit in ((0, lambda r: r.update(code="0" * 16)), (2, lambda r: r.pop("code"))):
        path = tmp_path / "cases" / f"{case_id(cases[i])}.json"
        record = json.loads(path.read_text())
        edit(record)
        record["result"] = {"y": -1}  # what the other code had computed
        path.write_text(json.dumps(record))
    again = run_sweep(square, cases, tmp_path, backend="serial", progress=True)
    assert [r["result"]["y"] for r in again] == [0, 1, 4]
    assert "2 case(s) in" in capsys.readouterr().err
    assert code_id(square) != code_id(json.dumps)  # the function's own file is part of it
