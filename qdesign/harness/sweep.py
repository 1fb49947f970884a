"""Parallel, resumable sweeps: one result file per case, written as each case finishes.

A sweep is a function and a list of cases (dicts of keyword arguments). Each case's result
goes to ``OUT/cases/<id>.json`` (``id`` a hash of the case) by an atomic rename as soon as
the case is done, so a run that is killed loses only the cases in flight and a rerun skips
what is on disk; a case file that cannot be read back (cut short by hand, say) counts as
missing and is recomputed, and so does one computed by other code (:func:`code_id`: qdesign's
own source and the file that defines the sweep's function; a directory resumed after an
upgrade or an edit had returned the old numbers as new). Cases run in local processes
(``backend="loky"``: joblib's process executor, each worker exiting when the sweep's process
dies), on a dask.distributed cluster (``backend="dask"``: a scheduler address, or a
LocalCluster on loopback when none is given), or in this process (``backend="serial"``).
Workers run with one BLAS thread.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import os
import sys
import threading
import time
from concurrent.futures import as_completed
from functools import lru_cache
from pathlib import Path

from tqdm import tqdm

from .._version import __version__
from ..core.errors import DependencyError, ProblemError
from ..core.heavy import optional
from ..core.io import check_output_dir, write_text
from ..core.options import check_count
from ..core.threads import blas_threads

__all__ = ["case_id", "code_id", "run_sweep", "load_results", "BACKENDS", "MAX_JOBS"]

BACKENDS = ("loky", "dask", "serial")
MAX_JOBS = 256


def case_id(case: dict) -> str:
    """A stable 16-hex-digit id of a case (its canonical JSON)."""
    text = json.dumps(case, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def code_id(fn) -> str:
    """16 hex digits naming the code a sweep's results come from.

    A hash of qdesign's version and source files and of the file that defines ``fn`` (where
    it has one): a case on disk with another code id is computed again.
    """
    h = hashlib.sha1(_package_digest().encode())
    try:
        h.update(Path(inspect.getsourcefile(fn)).read_bytes())
    except (TypeError, OSError):  # a builtin, or a function defined where no file is
        h.update(getattr(fn, "__qualname__", repr(fn)).encode())
    return h.hexdigest()[:16]


@lru_cache(maxsize=1)
def _package_digest() -> str:
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha1(__version__.encode())
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _path(out_dir: Path, case: dict) -> Path:
    return Path(out_dir) / "cases" / f"{case_id(case)}.json"


def _run_one(fn, case: dict, out_dir: str, code: str) -> str:
    """Run one case (one BLAS thread) and write its result atomically; returns the case id."""
    t0 = time.perf_counter()
    with blas_threads():
        result = fn(**case)
    record = {"id": case_id(case), "case": case, "result": result,
              "wall_time_s": time.perf_counter() - t0, "code": code}
    write_text(_path(Path(out_dir), case), json.dumps(record, allow_nan=False, default=float))
    return record["id"]


def _read(path: Path):
    """A case record, or None when the file is missing or not a complete record."""
    try:
        record = json.loads(path.read_text("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return record if isinstance(record, dict) and "result" in record else None


def load_results(out_dir, cases) -> list:
    """The records of the cases that are on disk, in the order of ``cases`` (None if missing)."""
    return [_read(_path(Path(out_dir), case)) for case in cases]


def _watch_parent(parent: int) -> None:
    """In a worker: exit as soon as the sweep's process is gone (it was killed)."""
    def watch():
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(0.2)

    threading.Thread(target=watch, daemon=True).start()


def _run_loky(todo, fn, out, n_jobs, bar, code) -> None:
    loky = optional("joblib.externals.loky")
    if loky is None:
        raise DependencyError("backend 'loky' needs joblib: pip install 'qdesign[experiments]'")
    ex = loky.get_reusable_executor(max_workers=n_jobs, initializer=_watch_parent,
                               initargs=(os.getpid(),), reuse=False)
    try:
        futures = [ex.submit(_run_one, fn, c, str(out), code) for c in todo]
        for f in as_completed(futures):
            f.result()
            bar.update(1)
    finally:
        ex.shutdown(wait=True, kill_workers=True)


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
        ``"loky"`` (local processes), ``"dask"`` or ``"serial"``.
    n_jobs : int
        Parallel workers (loky) or LocalCluster workers (dask), 1 to :data:`MAX_JOBS`.
    scheduler : str, optional
        Address of a running dask scheduler (``tcp://...``); default: a LocalCluster on
        127.0.0.1 for the duration of the sweep.
    progress : bool
        Show a progress bar on stderr (tqdm).

    Returns
    -------
    list of dict
        ``{"id", "case", "result", "wall_time_s", "code"}`` per case (``code``:
        :func:`code_id` of the code that computed it).

    Raises
    ------
    ProblemError
        On an unknown backend, a bad ``n_jobs``, duplicate cases or an unusable ``out_dir``.
    """
    if backend not in BACKENDS:
        raise ProblemError(f"unknown backend {backend!r}; choose from {', '.join(BACKENDS)}")
    n_jobs = check_count(n_jobs, "n_jobs", upper=MAX_JOBS)
    cases = list(cases)
    if not all(isinstance(c, dict) for c in cases):
        raise ProblemError("every case must be a dict of keyword arguments")
    ids = [case_id(c) for c in cases]
    if len(set(ids)) != len(ids):
        raise ProblemError("the sweep has duplicate cases")
    out = Path(out_dir)
    check_output_dir(out, "out_dir")
    (out / "cases").mkdir(parents=True, exist_ok=True)
    for stale in (out / "cases").glob(".*.tmp"):  # a killed run's half-written files
        stale.unlink()
    code = code_id(fn)
    on_disk = [_read(_path(out, c)) for c in cases]
    todo = [c for c, r in zip(cases, on_disk) if r is None or r.get("code") != code]
    other = sum(r is not None and r.get("code") != code for r in on_disk)
    with tqdm(total=len(cases), initial=len(cases) - len(todo), disable=not progress,
              unit="case", desc="sweep") as bar:
        if other:
            bar.write(f"sweep: {other} case(s) in {out} were computed by other code (qdesign "
                      "or the sweep's own file changed): computing them again", file=sys.stderr)
        if todo:
            if backend == "serial":
                for c in todo:
                    _run_one(fn, c, str(out), code)
                    bar.update(1)
            elif backend == "loky":
                _run_loky(todo, fn, out, n_jobs, bar, code)
            else:
                _run_dask(todo, fn, out, n_jobs, scheduler, bar, code)
    return load_results(out, cases)


def _run_dask(todo, fn, out, n_jobs, scheduler, bar, code) -> None:
    distributed = optional("dask.distributed")
    if distributed is None:
        raise DependencyError("backend 'dask' needs dask.distributed: pip install "
                              "'qdesign[experiments]'")

    cluster = None
    if scheduler is None:
        cluster = distributed.LocalCluster(n_workers=n_jobs, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
    client = distributed.Client(scheduler or cluster)
    try:
        futures = [client.submit(_run_one, fn, c, str(out), code, pure=False) for c in todo]
        for f in distributed.as_completed(futures):
            f.result()
            bar.update(1)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
