"""What a campaign log's trip back to the client costs at the least, by the kernel's accounting.

A Dask campaign without ``--store`` sends every run's log (11.9 MB for a 40-s Fig. 10 run) from
the worker to the client, which writes it into ``-o``. Its goal (issue 28) is at most 20 ms of
CPU a run over a local pool, whose worker writes the log once and sends nothing. This script times
the parts of that trip that no orchestration can skip, on one real log, in this thread
(``time.thread_time``: user + system CPU), --repeats times each, interleaved:

* ``scratch``: the worker's round trip through a scratch file (written, read back, unlinked), in
  the default temporary folder and in /dev/shm (tmpfs) where there is one;
* ``receive``: the log's bytes received over a localhost TCP socket (``recv_into``; the sender
  is a thread of this process, not counted), into one buffer used again for every log, and into
  a fresh anonymous mapping for each (as Dask's comm allocates a buffer per message: its pages
  are faulted in and zeroed by the kernel as the bytes arrive);
* ``write``: those bytes written into a new file, as the client writes the log into ``-o``.

``receive + write`` is the client's floor for each log; Dask's comms and its event loop come on
top (``bench_campaign.py`` measures the whole campaign).
"""

from __future__ import annotations

import argparse
import mmap
import os
import socket
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path


def thread_cpu() -> float:
    """User + system CPU seconds of the calling thread (CLOCK_THREAD_CPUTIME_ID: getrusage's
    per-thread figures read 0.0 for a 12 MB write at times)."""
    return time.thread_time()


def a_campaign_log(folder: Path) -> bytes:
    """The bytes of one Fig. 10 log as a campaign's run writes it (no step times, no layout)."""
    from armcosim import scenario
    from armcosim.builder.native import build_natives
    from armcosim.cosim import master

    fmus = folder / "fmus"
    build_natives(fmus, progress=lambda s: None)
    res = master.run(scenario.load("fig10"), folder, fmus, log_name="fig10.mcap", layout=False, step_times=False)
    return res.log_path.read_bytes()


def scratch_trip(data: bytes, where: str | None) -> float:
    """CPU seconds of writing ``data`` to a scratch file in ``where``, reading it back, unlinking it."""
    with tempfile.TemporaryDirectory(dir=where) as folder:
        path = os.path.join(folder, "run.mcap")
        start = thread_cpu()
        with open(path, "wb") as fh:
            fh.write(data)
        with open(path, "rb") as fh:
            back = fh.read()
        os.unlink(path)
        spent = thread_cpu() - start
    assert len(back) == len(data)
    return spent


def received_and_written(data: bytes, folder: Path, repeats: int,
                         fresh: bool = False) -> tuple[list[float], list[float]]:
    """CPU seconds of receiving ``data`` over localhost TCP (into one buffer, or with ``fresh`` into
    a new anonymous mapping each time, counted with the receive), and of writing what came into a
    file, ``repeats`` times each."""
    server = socket.create_server(("127.0.0.1", 0))

    def send() -> None:
        with socket.create_connection(server.getsockname()) as out:
            for _ in range(repeats):
                out.sendall(data)

    sender = threading.Thread(target=send, daemon=True)
    sender.start()
    conn, _ = server.accept()
    buffer = bytearray(len(data))
    receive, write = [], []
    with conn, server:
        for i in range(repeats):
            start = thread_cpu()
            if fresh:
                buffer = mmap.mmap(-1, len(data))
            view, got = memoryview(buffer), 0
            while got < len(data):
                n = conn.recv_into(view[got:])
                if not n:
                    raise RuntimeError("the sender stopped early")
                got += n
            received = thread_cpu()
            path = folder / f"log{i}.mcap"
            with open(path, "wb") as fh:
                fh.write(buffer)
            receive.append(received - start)
            write.append(thread_cpu() - received)
            path.unlink()
            view.release()
    sender.join()
    return receive, write


def spread(seconds: list[float]) -> str:
    ms = [s * 1e3 for s in seconds]
    return f"{statistics.median(ms):.1f} ({min(ms):.1f}–{max(ms):.1f})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=30, help="measurements of each part (default 30)")
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error(f"--repeats {args.repeats}: at least 1")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        data = a_campaign_log(folder)
        places = {"default temporary folder": None}
        if os.path.isdir("/dev/shm"):
            places["/dev/shm (tmpfs)"] = "/dev/shm"
        scratch: dict[str, list[float]] = {name: [] for name in places}
        for _ in range(args.repeats):
            for name, where in places.items():
                scratch[name].append(scratch_trip(data, where))
        receive, write = received_and_written(data, folder, args.repeats)
        fresh, _ = received_and_written(data, folder, args.repeats, fresh=True)
    print(f"one Fig. 10 campaign log, {len(data) / 1e6:.1f} MB; CPU ms per log, median (min–max) of "
          f"{args.repeats} (python {sys.version.split()[0]}, {os.cpu_count()} cores):")
    for name, seconds in scratch.items():
        print(f"  worker's scratch file (written, read back, unlinked), {name}: {spread(seconds)}")
    print(f"  client: received over localhost TCP into one buffer: {spread(receive)}; into a fresh one each "
          f"time: {spread(fresh)}")
    print(f"  client: written into a file: {spread(write)}")
    floor = [r + w for r, w in zip(receive, write, strict=True)]
    print(f"  client's floor (received + written): {spread(floor)}, against logs back's goal of 20 ms a run "
          "over the local pool for the worker and the client together")


if __name__ == "__main__":
    main()
