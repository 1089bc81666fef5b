"""Issue 28: a Dask nanny starts its workers with MALLOC_TRIM_THRESHOLD_=65536, which fixes glibc's
mmap threshold at 128 KiB; each block of a run's log then maps fresh pages (35-50 % more CPU per
Fig. 10 run, benchmarks/bench_malloc_thresholds.py). ``malloc_thresholds`` widens the thresholds
for the runs and puts them back. Observed here through glibc itself: whether a 1 MiB allocation
is served by mmap (mallinfo2's bytes in mmapped chunks), in processes started with and without
the nanny's variable."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc: Linux only")

PROBE = textwrap.dedent('''
    import ctypes, json

    class MallInfo2(ctypes.Structure):
        _fields_ = [(name, ctypes.c_size_t) for name in ("arena", "ordblks", "smblks", "hblks", "hblkhd",
                                                         "usmblks", "fsmblks", "uordblks", "fordblks", "keepcost")]

    libc = ctypes.CDLL(None)
    libc.mallinfo2.restype = MallInfo2
    libc.malloc.restype = ctypes.c_void_p
    libc.free.argtypes = [ctypes.c_void_p]

    def mmapped(size=1 << 20):
        """Whether an allocation of ``size`` bytes is an mmap of its own."""
        before = libc.mallinfo2().hblkhd
        p = libc.malloc(size)
        grown = libc.mallinfo2().hblkhd - before
        libc.free(p)
        return grown >= size
''')

STEPS = PROBE + textwrap.dedent('''
    from armcosim.campaign import malloc_thresholds as mt

    seen = {"fixed": mt.fixed_by_environment(), "at start": mmapped()}
    seen["widened"] = mt.widen()
    seen["after widen"] = mmapped()
    mt.restore()
    seen["after restore"] = mmapped()
    seen["widened always"] = mt.widen(always=True)
    seen["after widen always"] = mmapped()
    print(json.dumps(seen))
''')


def _steps(**env: str) -> dict:
    clean = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}
    done = subprocess.run([sys.executable, "-c", STEPS], env={**clean, **env}, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


def test_a_nannys_fixed_threshold_is_widened_for_the_runs_and_put_back():
    seen = _steps(MALLOC_TRIM_THRESHOLD_="65536")
    assert seen == {"fixed": True, "at start": True,  # the nanny's fixed 128 KiB: 1 MiB is an mmap
                    "widened": True, "after widen": False,  # from the heap, reused run after run
                    "after restore": True,  # as the process started
                    "widened always": True, "after widen always": False}


def test_a_process_with_glibcs_defaults_is_left_alone_unless_it_is_the_campaigns_own():
    seen = _steps()
    assert seen["fixed"] is False and seen["widened"] is False  # nothing fixed it: nothing to widen
    assert seen["widened always"] is True and seen["after widen always"] is False  # a local pool's worker


def test_a_threshold_the_user_set_for_mmap_too_is_left_as_set():
    seen = _steps(MALLOC_TRIM_THRESHOLD_="65536", MALLOC_MMAP_THRESHOLD_="131072")
    assert seen["fixed"] is False and seen["widened"] is False and seen["after widen"] is True


def test_a_local_pools_worker_widens_them_at_its_start():
    """Its parent's environment may have fixed them (a LocalCluster's nanny wrote the variable into
    the environment of the process that made it, before this fix)."""
    code = PROBE + "from armcosim.campaign.runs import start_local_worker\n" \
                   "before = mmapped()\nstart_local_worker('fig10', None)\nprint(json.dumps([before, mmapped()]))\n"
    done = subprocess.run([sys.executable, "-c", code], env={**os.environ, "MALLOC_TRIM_THRESHOLD_": "65536"},
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout.splitlines()[-1]) == [True, False]
