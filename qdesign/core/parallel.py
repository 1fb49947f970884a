"""Independent pieces of one command on the machine's cores, by fork.

A comparison designs and measures half a dozen variants, and draws four figures; each is
single-threaded work (BLAS is held to one thread, matplotlib holds the GIL), so two cores do
it in about half the time. The workers are forked from the calling process, so they inherit
the imported modules, the problem and every closure: nothing is imported again and only the
results travel back (pickled). Where fork is not available or not safe (not Linux), with one
core or one piece, everything runs in the calling process in order; the numbers are the same
either way (each piece is deterministic and computed alone).

``QDESIGN_JOBS`` sets the number of worker processes (default: the cores, at most 4;
``1``: no workers).
"""

from __future__ import annotations

import contextlib
import gc
import multiprocessing
import os
import signal
import sys

from .threads import env_count

__all__ = ["fork_map", "jobs", "in_worker", "ENV", "signals_held"]

ENV = "QDESIGN_JOBS"
MAX_DEFAULT_JOBS = 4
_STATE: dict = {}


def jobs() -> int:
    """Worker processes to use: ``QDESIGN_JOBS``, default the cores (at most 4)."""
    return env_count(ENV, str(max(1, min(os.cpu_count() or 1, MAX_DEFAULT_JOBS))))


_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


@contextlib.contextmanager
def signals_held():
    """SIGTERM and SIGHUP held for the block (a fork), delivered when it ends.

    A Python signal handler that runs inside fork's own hooks (logging's lock release after
    a fork) has its exception ignored: a SIGTERM at that moment was lost, the run went on to
    its end with a traceback on stderr. A forked child inherits the mask and unblocks it.
    """
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _worker_init():
    """Workers take the default SIGTERM/SIGHUP (the pool ends them with the parent)."""
    for sig in _SIGNALS:
        signal.signal(sig, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _SIGNALS)  # blocked while the parent forked


def _call(i):
    _STATE["worker"] = True
    return i, _STATE["fn"](i)


def in_worker() -> bool:
    """True inside a worker of :func:`fork_map` (the cores are taken: no more threads)."""
    return bool(_STATE.get("worker"))


def fork_map(fn, n: int, workers: int | None = None):
    """Yield ``(i, fn(i))`` for ``i`` in ``range(n)``, in the order they finish.

    ``fn`` runs in forked workers (see the module docstring) and its results must pickle; an
    exception in a worker is raised here. With fork unavailable or one job, in this process
    and in order. ``workers`` (default :func:`jobs`) caps the processes.
    """
    workers = min(jobs() if workers is None else max(1, int(workers)), n)
    if workers < 2 or sys.platform != "linux":
        for i in range(n):
            yield i, fn(i)
        return

    _STATE["fn"] = fn
    # the objects the workers inherit are frozen for the pool's life (CPython's advice for a
    # fork without exec, gc.freeze): a worker's collections of the oldest generation no longer
    # walk the caller's 200 000 objects (90 ms each on the paper's comparison), nor touch
    # their pages. This process takes them back when the pool ends (gc.unfreeze): nothing of
    # a long session is kept from its collector
    gc.freeze()
    try:
        # SIGTERM/SIGHUP held while the pool forks (signals_held), delivered inside the
        # pool's block, whose exit ends the workers
        held = signals_held()
        held.__enter__()
        try:
            pool = multiprocessing.get_context("fork").Pool(workers, initializer=_worker_init)
        except BaseException:
            held.__exit__(None, None, None)
            raise
        with pool:
            held.__exit__(None, None, None)
            try:
                yield from pool.imap_unordered(_call, range(n))
            except Exception:
                # a worker's exception: the other workers end their pieces and exit before
                # the pool's exit terminates them. A worker killed while it holds the result
                # queue's lock (putting its own result) leaves Pool.terminate's task handler
                # waiting on that lock forever: the test of this path hung once in CI that way
                pool.close()
                pool.join()
                raise
    finally:
        gc.unfreeze()
        _STATE.clear()
