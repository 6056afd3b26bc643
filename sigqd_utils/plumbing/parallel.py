"""One Executor for independent jobs: local processes, or a Dask cluster.

``executor()`` yields a ``concurrent.futures.Executor``: a process pool with
one worker per core by default (each worker exits when the process that made the pool
dies, ``die_with_parent``), or ``distributed.Client(address).get_executor()``
when a scheduler address is given (argument, or the environment variable
SIGQD_DASK_SCHEDULER, which ``sigqd reproduce --scheduler``
sets). Jobs must be importable functions of picklable arguments, and must not
depend on where they run: the same job gives the same result on either.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from contextlib import contextmanager

from sigqd_utils.plumbing.checks import check_int

SCHEDULER_ENV = "SIGQD_DASK_SCHEDULER"
PR_SET_PDEATHSIG = 1  # linux/prctl.h
WATCH_SECONDS = 1.0  # how often a worker without prctl looks for its parent


def die_with_parent(parent: int) -> None:
    """A pool worker's initializer: exit when the process that made the pool dies (a
    ``kill -9`` of a run leaves no worker computing on). Linux: the kernel's parent-death
    signal (SIGKILL); elsewhere a daemon thread that polls the parent's pid."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0:
            if os.getppid() != parent:  # it died before the signal was armed
                os._exit(1)
            return

    def watch():
        while os.getppid() == parent:
            time.sleep(WATCH_SECONDS)
        os._exit(1)
    threading.Thread(target=watch, daemon=True).start()


def scheduler_address(scheduler: str | None = None) -> str | None:
    """The Dask scheduler to use: ``scheduler``, else $SIGQD_DASK_SCHEDULER, else None."""
    address = scheduler or os.environ.get(SCHEDULER_ENV) or None
    if address is not None and "://" not in address:
        raise ValueError(f"Dask scheduler address must look like tcp://HOST:8786, got {address!r}")
    return address


def describe(scheduler: str | None = None, workers: int | None = None) -> str:
    address = scheduler_address(scheduler)
    return f"Dask cluster at {address}" if address else \
        f"{workers or os.cpu_count()} local processes"


@contextmanager
def executor(scheduler: str | None = None, workers: int | None = None):
    """Yield an Executor (see the module docstring); closed on exit.

    ``workers`` sets the local pool size (default: one per core); a Dask
    cluster brings its own workers.
    """
    address = scheduler_address(scheduler)
    if address is None:
        if workers is not None:
            check_int("workers", workers)
        # spawn: a fresh interpreter per worker, safe with torch and numba threads; each
        # worker dies with this process (die_with_parent)
        pool = ProcessPoolExecutor(max_workers=workers or os.cpu_count(),
                                   mp_context=multiprocessing.get_context("spawn"),
                                   initializer=die_with_parent, initargs=(os.getpid(),))
        with pool:
            yield pool
        return
    from distributed import Client

    try:
        client = Client(address, timeout="10s")
    except OSError as err:
        raise ValueError(f"cannot reach the Dask scheduler at {address} ({err}); start it "
                         f"or unset {SCHEDULER_ENV}") from None
    with client:
        yield client.get_executor(pure=False)


def run_jobs(pool: Executor | None, fn, jobs, bar=None) -> list:
    """[fn(*args) for args in jobs], through ``pool`` (or here, when None), in order;
    ``bar`` (a progress bar, or None) counts each job as it finishes."""
    def tick():
        if bar is not None:
            bar.update(1)
    if pool is None:
        out = []
        for args in jobs:
            out.append(fn(*args))
            tick()
        return out
    futures = [pool.submit(fn, *args) for args in jobs]
    for _ in as_completed(futures):
        tick()
    return [f.result() for f in futures]
