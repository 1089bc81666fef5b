"""SIGINT and SIGTERM in a campaign: the campaign decides, its workers leave them alone.

Ctrl-C (and a SIGTERM sent to the process group) reaches every worker too. The campaign decides
what happens: no new run starts, the runs in flight finish (local pool) or are cancelled (Dask),
and every finished run is recorded. A worker that reacted itself printed a KeyboardInterrupt
traceback when idle and cut its run short when busy; a Dask worker that died of it made the
scheduler print its losses. The local pool calls :func:`leave_signals` as its initializer; a
LocalCluster's workers load this module as their preload, which calls :func:`dask_setup`.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
from collections.abc import Iterator

STOPPING = (signal.SIGINT, signal.SIGTERM)


def leave_signals() -> None:
    """Ignore SIGINT and SIGTERM in this process (a worker's; from its main thread only)."""
    if threading.current_thread() is threading.main_thread():
        for number in STOPPING:
            signal.signal(number, signal.SIG_IGN)


class _CancelledOnPurpose(logging.Filter):
    """Drops the worker's warning that a task ended cancelled: the campaign cancelled it on
    SIGINT, and says so in its one line."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not (record.getMessage().startswith("Async instruction for")
                    and record.getMessage().endswith("ended with CancelledError"))


class _SchedulerClosing(logging.Filter):
    """Drops a LocalCluster worker's traceback of a heartbeat that found the scheduler gone.

    The scheduler lives in the campaign's own process: it is gone only when the campaign closes
    the cluster (a worker still closing under load sends one more heartbeat, and distributed logs
    the closed stream as an ERROR with its traceback) or when that process died, which says so
    itself. Either way the worker's traceback tells the user nothing (seen in CI: a plain script's
    campaign printed one after its table)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith("Failed to communicate with scheduler during heartbeat")


def dask_setup(worker) -> None:
    """Dask's preload hook, run in each worker process of a LocalCluster as it starts."""
    leave_signals()
    logging.getLogger("distributed.worker.state_machine").addFilter(_CancelledOnPurpose())
    logging.getLogger("distributed.worker").addFilter(_SchedulerClosing())


class _LostScheduler(logging.Filter):
    """Drops the client's tracebacks of a connection to the scheduler that closed: the campaign
    says in one line that it lost the cluster, how many runs it recorded, and how to go on."""

    def filter(self, record: logging.LogRecord) -> bool:
        if record.exc_info and record.exc_info[0] is not None:
            import asyncio

            from distributed.comm.core import CommClosedError

            return not issubclass(record.exc_info[0], (CommClosedError, OSError, asyncio.CancelledError))
        return True


class _ClientGone(logging.Filter):
    """Drops a LocalCluster's scheduler (this process's) reporting to the campaign's client after the
    client closed: "Closed comm ... while trying to write {'op': 'key-in-memory', ...}" (CRITICAL,
    with a traceback), once for every run that ended while the campaign closed its cluster (in a
    test run, 270 lines after a SIGTERM with 1000 runs). Its client is the campaign's own, gone on purpose."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith("Closed comm %r while trying to write")


class _ReconnectFailed(logging.Filter):
    """Drops the client's "Failed to reconnect to scheduler after 10.00 seconds, closing": a
    campaign that loses its scheduler says so itself, in its one line. The client logs it from its
    own thread when its reconnect times out, which may be after the campaign has left its Dask
    block (under load it came after, and made a second line), so this filter stays once set."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith("Failed to reconnect to scheduler")


_RECONNECT_FAILED = _ReconnectFailed()


@contextlib.contextmanager
def lost_scheduler_quiet() -> Iterator[None]:
    """While a campaign runs on Dask: the client's reports of a lost scheduler left to it, and its
    own LocalCluster's scheduler's reports to the client it closed."""
    logging.getLogger("distributed.client").addFilter(_RECONNECT_FAILED)  # once: a filter is kept in a list once
    quiet, gone = _LostScheduler(), _ClientGone()
    loggers = [logging.getLogger(name) for name in ("distributed.client", "distributed.batched")]
    for lg in loggers:
        lg.addFilter(quiet)
    logging.getLogger("distributed.scheduler").addFilter(gone)  # a LocalCluster's, in this process
    try:
        yield
    finally:
        for lg in loggers:
            lg.removeFilter(quiet)
        logging.getLogger("distributed.scheduler").removeFilter(gone)


@contextlib.contextmanager
def noted() -> Iterator[threading.Event]:
    """SIGINT and SIGTERM set the event yielded instead of raising where they land.

    A KeyboardInterrupt raised inside a Dask client call (a result, a release) hit a bug of
    ``distributed.utils.sync`` that printed a NameError traceback, and could land between a run's
    result and its row. Outside the main thread (where handlers cannot be set) the event is
    never set, and the signals act as before. A second signal acts as before too: the way to stop
    at once rather than after the runs in flight.
    """
    event = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield event
        return
    previous = {number: signal.getsignal(number) for number in STOPPING}

    def restore() -> None:
        for number, handler in previous.items():
            signal.signal(number, handler)

    def note(*_) -> None:  # the first one is noted; a second one acts as before (to force a stop)
        event.set()
        restore()

    for number in STOPPING:
        signal.signal(number, note)
    try:
        yield event
    finally:
        restore()
