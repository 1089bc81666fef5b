"""A campaign's runs on a pool of local worker processes (the ``local`` engine)."""

from __future__ import annotations

import contextlib
import multiprocessing
import queue
import sys
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from . import signals as campaign_signals
from .runs import run_one, start_local_worker

# workers start as fresh interpreters: forking a process that already runs threads (BLAS, Dask,
# libcosim) can deadlock, and Python 3.14 no longer forks by default either
_CONTEXT = multiprocessing.get_context("spawn")
# each pythonfmu instantiation leaves some memory behind in its process (their binary re-executes
# the slave script): where a campaign runs the pythonfmu kind, the local pool is replaced after this
# many runs per worker, so memory stays bounded. Not by ProcessPoolExecutor's max_tasks_per_child:
# on Python 3.11-3.14 its pool deadlocks for good once a worker retires (CPython gh-115634)
RUNS_PER_WORKER = 50


def run_locally(tasks, workers: int, path: str, sc, out_dir: Path, fmus: str, backend, fmu_kind, store, collect,
                recycle: int | None = None) -> bool:
    """Every task on a pool of local worker processes, each writing its log into ``out_dir`` (or
    ``store``); with ``recycle``, a new pool after that many runs per worker. SIGINT/SIGTERM starts
    no new run; those in flight end and are recorded; returns True."""
    size = len(tasks) if recycle is None else max(1, workers) * recycle
    try:
        for first in range(0, len(tasks), max(1, size)):
            if _run_pool(tasks[first:first + size], workers, path, sc, out_dir, fmus, backend, fmu_kind, store,
                         collect):
                return True
    except KeyboardInterrupt:  # between two pools: every run so far is recorded, none is in flight
        return True
    return False


@contextlib.contextmanager
def main_left_out() -> Iterator[None]:
    """Workers started meanwhile do not import the caller's ``__main__``.

    A spawned worker imports the parent's main script (so that functions defined there unpickle);
    a script that calls ``run_campaign`` without an ``if __name__ == "__main__":`` guard then ran
    its campaign again in every worker, which failed with RuntimeError and BrokenProcessPool
    tracebacks. The workers run armcosim's functions only, so the main module's ``__file__`` and
    ``__spec__`` (what multiprocessing looks at) are hidden while they start, and put back."""
    main = sys.modules.get("__main__")
    saved = {key: main.__dict__[key] for key in ("__file__", "__spec__") if main is not None and key in main.__dict__}
    try:
        for key in saved:
            if key == "__spec__":
                main.__spec__ = None
            else:
                del main.__dict__[key]
        yield
    finally:
        if main is not None:
            main.__dict__.update(saved)


def _run_pool(tasks, workers: int, path: str, sc, out_dir: Path, fmus: str, backend, fmu_kind, store,
              collect) -> bool:
    """One pool of local workers over ``tasks``, each given the campaign's scenario ``sc`` (the
    file at ``path``) once; True when SIGINT/SIGTERM stopped it."""
    pool = ProcessPoolExecutor(max_workers=max(1, workers), mp_context=_CONTEXT,
                               initializer=start_local_worker, initargs=(path, sc))
    try:
        with main_left_out():  # the workers start at the first submit (spawn): without the caller's script
            # the campaign built its FMUs before the pool started (scenario_fmus in run_campaign)
            futures = {pool.submit(run_one, path, t, str(out_dir), fmus, backend, fmu_kind, store, False): t
                       for t in tasks}
        # each future puts itself in the queue when done: taken one at a time, where waiting on the
        # pending set (concurrent.futures.wait) went over every pending future at every result
        finished: queue.SimpleQueue = queue.SimpleQueue()
        for f in futures:
            f.add_done_callback(finished.put)
        pending = set(futures)
        with campaign_signals.noted() as stop:
            while pending and not stop.is_set():
                try:
                    f = finished.get(timeout=0.1)
                except queue.Empty:
                    continue
                pending.discard(f)
                collect(futures[f], f, "campaign")
            if not stop.is_set():
                return False
            for f in pending:
                f.cancel()
            for f in [f for f in pending if not f.cancelled()]:
                collect(futures[f], f, "campaign (interrupted)")
            return True
    finally:
        # every result is in, or the campaign failed: then the runs still queued are cancelled
        # (the pool's own exit ran them all before the error showed) and those in flight end; the
        # workers are gone when the campaign returns (not ending on their own after it: 60-80 ms
        # of a 1-run campaign, but a caller would find the processes still there, and their CPU
        # not yet in its children's)
        pool.shutdown(wait=True, cancel_futures=True)
