"""glibc's malloc thresholds in a process that runs campaign runs.

A Dask nanny starts its workers with ``MALLOC_TRIM_THRESHOLD_=65536`` (Dask's
``distributed.nanny.pre-spawn-environ``, so that freed memory goes back to the system). Setting
any malloc threshold turns glibc's sliding mmap threshold off: every allocation above 128 KiB is
then a fresh ``mmap`` whose pages are faulted in again, and a run allocates such arrays on every
block of its log. A Fig. 10 run took 35-50 % more CPU so (``benchmarks/bench_malloc_thresholds.py``).
While a campaign runs, such a process gets the thresholds glibc's sliding rule would reach on
its own (mmap from 32 MiB, trim above 64 MiB); they are put back when the campaign is done. A
process of the campaign's own gets them from its start, whatever its environment: a local pool's
worker (its initializer) and a LocalCluster's (this module is its preload: ``dask_setup``). Without
a variable glibc's sliding threshold would get there too, but only after some runs' worth of
fresh mmaps, and a Dask worker runs its tasks in a thread of its own, whose malloc arena faulted
in some 2400 pages a Fig. 10 run against 110 in a local worker (measured with getrusage's minor
faults, 200-run campaigns; 180 once widened)."""

from __future__ import annotations

import ctypes
import os
import sys

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # mallopt's parameters (malloc.h)
RUN_MMAP_THRESHOLD = 32 << 20  # glibc's ceiling of its sliding mmap threshold on 64-bit
RUN_TRIM_THRESHOLD = 2 * RUN_MMAP_THRESHOLD  # as the sliding rule keeps it: twice the mmap threshold
GLIBC_MMAP_THRESHOLD = 128 << 10  # glibc's fixed mmap threshold once any threshold is set
GLIBC_TRIM_THRESHOLD = 128 << 10


def _libc():
    """The C library, where it is glibc (mallopt and malloc_trim); None elsewhere."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(None)
        libc.mallopt, libc.malloc_trim  # noqa: B018 - musl has no malloc_trim
    except (OSError, AttributeError):
        return None
    return libc


def fixed_by_environment() -> bool:
    """True when this process started with a trim threshold and no mmap threshold of its own:
    the case (a Dask nanny's workers) where glibc's sliding mmap threshold is off and no one chose
    the fixed 128 KiB it falls back to."""
    return "MALLOC_TRIM_THRESHOLD_" in os.environ and "MALLOC_MMAP_THRESHOLD_" not in os.environ


def widen(always: bool = False) -> bool:
    """Raise the thresholds for the runs (see the module's docstring) where the environment fixed
    them, or ``always`` (a process of the campaign's own: the sliding threshold reaches them only
    after some runs' worth of mmaps); True if they were changed."""
    libc = _libc()
    if libc is None or not (always or fixed_by_environment()):
        return False
    return bool(libc.mallopt(M_MMAP_THRESHOLD, RUN_MMAP_THRESHOLD)) and bool(
        libc.mallopt(M_TRIM_THRESHOLD, RUN_TRIM_THRESHOLD))


def restore() -> None:
    """The thresholds this process started with (its environment's trim threshold, glibc's fixed
    mmap threshold), and the memory freed meanwhile handed back to the system."""
    libc = _libc()
    if libc is None or not fixed_by_environment():
        return
    try:
        trim = int(os.environ["MALLOC_TRIM_THRESHOLD_"])
    except ValueError:  # glibc read it as it could; its own default is the nearest guess
        trim = GLIBC_TRIM_THRESHOLD
    libc.mallopt(M_MMAP_THRESHOLD, GLIBC_MMAP_THRESHOLD)
    libc.mallopt(M_TRIM_THRESHOLD, trim)
    libc.malloc_trim(0)


def dask_setup(worker) -> None:
    """Dask's preload hook, in each worker process of a campaign's LocalCluster as it starts."""
    widen(always=True)
