"""Parallel, resumable sweeps: one result file per case, written as each case finishes.

A sweep is a function and a list of cases (dicts of keyword arguments). Each case's result
goes to ``OUT/cases/<id>.json`` (``id`` a hash of the case) by an atomic rename as soon as
the case is done, so a run that is killed loses only the cases in flight and a rerun skips
what is on disk. Cases run in local processes through joblib (``backend="loky"``), on a
dask.distributed cluster (``backend="dask"``: a scheduler address, or a LocalCluster on
loopback when none is given), or in this process (``backend="serial"``).
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from .errors import ProblemError

__all__ = ["case_id", "run_sweep", "load_results", "BACKENDS"]

BACKENDS = ("loky", "dask", "serial")


def case_id(case: dict) -> str:
    """A stable 16-hex-digit id of a case (its canonical JSON)."""
    text = json.dumps(case, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def _path(out_dir: Path, case: dict) -> Path:
    return Path(out_dir) / "cases" / f"{case_id(case)}.json"


def _run_one(fn, case: dict, out_dir: str) -> str:
    """Run one case and write its result atomically; returns the case id."""
    t0 = time.perf_counter()
    result = fn(**case)
    record = {"id": case_id(case), "case": case, "result": result,
              "wall_time_s": time.perf_counter() - t0}
    path = _path(Path(out_dir), case)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".json")
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(record, fh, allow_nan=False, default=float)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return record["id"]


class _Progress:
    """A one-line text progress bar on stderr."""

    def __init__(self, total: int, done: int, enabled: bool):
        self.total, self.done, self.enabled = total, done, enabled
        self.t0 = time.perf_counter()
        self.show()

    def step(self):
        self.done += 1
        self.show()

    def show(self):
        if not self.enabled or self.total == 0:
            return
        n = 30
        k = int(n * self.done / self.total)
        el = time.perf_counter() - self.t0
        sys.stderr.write(f"\r[{'#' * k}{'.' * (n - k)}] {self.done}/{self.total} cases, "
                         f"{el:.0f} s")
        if self.done == self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def load_results(out_dir, cases) -> list:
    """The records of the cases that are on disk, in the order of ``cases`` (None if missing)."""
    out = []
    for case in cases:
        p = _path(Path(out_dir), case)
        out.append(json.loads(p.read_text()) if p.exists() else None)
    return out


def run_sweep(fn, cases, out_dir, *, backend: str = "loky", n_jobs: int = 2,
              scheduler: str | None = None, progress: bool = True) -> list:
    """Run ``fn(**case)`` for every case not yet on disk; return all records in case order.

    Parameters
    ----------
    fn : callable
        Module-level function returning a JSON-serialisable dict.
    cases : list of dict
        Keyword arguments of ``fn``, one dict per case.
    out_dir : path
        Where ``cases/<id>.json`` are written.
    backend : str
        ``"loky"`` (joblib, local processes), ``"dask"`` or ``"serial"``.
    n_jobs : int
        Parallel workers (loky) or LocalCluster workers (dask).
    scheduler : str, optional
        Address of a running dask scheduler (``tcp://...``); default: a LocalCluster on
        127.0.0.1 for the duration of the sweep.
    progress : bool
        Show a progress bar on stderr.

    Returns
    -------
    list of dict
        ``{"id", "case", "result", "wall_time_s"}`` per case.
    """
    if backend not in BACKENDS:
        raise ProblemError(f"unknown backend {backend!r}; choose from {', '.join(BACKENDS)}")
    cases = list(cases)
    ids = [case_id(c) for c in cases]
    if len(set(ids)) != len(ids):
        raise ProblemError("the sweep has duplicate cases")
    out = Path(out_dir)
    (out / "cases").mkdir(parents=True, exist_ok=True)
    for stale in (out / "cases").glob(".tmp-*"):  # a killed run's half-written files
        stale.unlink()
    todo = [c for c in cases if not _path(out, c).exists()]
    bar = _Progress(len(cases), len(cases) - len(todo), progress)
    if todo:
        if backend == "serial":
            for c in todo:
                _run_one(fn, c, str(out))
                bar.step()
        else:
            import joblib

            jobs = (joblib.delayed(_run_one)(fn, c, str(out)) for c in todo)
            if backend == "loky":
                par = joblib.Parallel(n_jobs=n_jobs, return_as="generator_unordered")
                for _ in par(jobs):
                    bar.step()
            else:
                _run_dask(jobs, n_jobs, scheduler, bar)
    return load_results(out, cases)


def _run_dask(jobs, n_jobs, scheduler, bar) -> None:
    import joblib
    from dask.distributed import Client, LocalCluster

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=n_jobs, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
    client = Client(scheduler or cluster)
    try:
        with joblib.parallel_config(backend="dask"):
            par = joblib.Parallel(n_jobs=-1, return_as="generator_unordered")
            for _ in par(jobs):
                bar.step()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
