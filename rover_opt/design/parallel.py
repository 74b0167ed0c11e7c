"""Where a sweep's or a compare's jobs run: inline (one worker), in a pool of processes
(``concurrent.futures``, spawned, Ctrl-C left to the parent) or on dask.distributed (a local
cluster or a scheduler's address). Ipopt runs in processes, never threads. All three have the
same small interface: ``submit(fn, arg)``, ``wait(futures) -> done``, ``close(kill)``."""

from __future__ import annotations

import multiprocessing as mp
import signal
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any

from rover_opt.core.errors import ArgumentError

#: The most workers a sweep or compare may ask for.
MAX_WORKERS = 64
EXECUTORS = ("pool", "dask")


class _Inline:
    """One worker: solve in this process (Ctrl-C reaches Ipopt through sigint_flag)."""

    def __init__(self) -> None:
        self.workers = 1

    def submit(self, fn: Callable, arg: Any):
        f: Future = Future()
        try:
            f.set_result(fn(arg))
        except BaseException as e:
            if isinstance(e, KeyboardInterrupt):
                raise
            f.set_exception(e)
        return f

    def wait(self, futures: set) -> set:
        return set(futures)

    def close(self, kill: bool = False) -> None:
        pass


def _ignore_sigint() -> None:
    """Worker processes leave Ctrl-C to their parent, which stops them: a worker's Ipopt
    must not turn it into a 'not converged' point that would be stored."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class _Pool:
    def __init__(self, workers: int):
        self.workers = workers
        self.ex = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"),
                                      initializer=_ignore_sigint)

    def submit(self, fn: Callable, arg: Any):
        return self.ex.submit(fn, arg)

    def wait(self, futures: set) -> set:
        return wait(futures, return_when=FIRST_COMPLETED).done

    def close(self, kill: bool = False) -> None:
        if kill:  # interrupted: the points in flight are abandoned, not awaited
            for p in list(getattr(self.ex, "_processes", {}).values()):
                p.terminate()
        self.ex.shutdown(wait=kill, cancel_futures=True)


class _Dask:
    def __init__(self, workers: int, scheduler: str | None):
        try:  # dask loads only for the executor that uses it (an optional, heavy extra)
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise ArgumentError("executor", "dask needs dask.distributed: "
                              "pip install 'rover_opt[dask]'") from None
        if scheduler:
            try:
                self.client = Client(scheduler, timeout="10s")
            except (OSError, ValueError, TypeError) as e:  # TimeoutError is an OSError
                raise ArgumentError("scheduler", f"cannot connect to {scheduler[:80]!r} "
                                f"({str(e)[:120]})") from None
            self.cluster = None
        else:
            self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                        dashboard_address=None)
            self.client = Client(self.cluster)
        self.workers = workers

    def submit(self, fn: Callable, arg: Any):
        return self.client.submit(fn, arg, pure=False)

    def wait(self, futures: set) -> set:
        from dask.distributed import wait as dask_wait  # loaded with the client, above

        return set(dask_wait(list(futures), return_when="FIRST_COMPLETED").done)

    def close(self, kill: bool = False) -> None:
        self.client.close()  # cancels what is in flight
        if self.cluster is not None:
            self.cluster.close()


def make_executor(kind: str, workers: int, scheduler: str | None = None):
    """'pool' (processes; inline when workers == 1) or 'dask'."""
    if kind == "dask":
        return _Dask(workers, scheduler)
    return _Inline() if workers == 1 else _Pool(workers)
