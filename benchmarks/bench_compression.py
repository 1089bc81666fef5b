"""lz4 (what the logs use) against zstd for a log's chunks (issue 28: "consider zstd chunks"): the
records of every chunk of one Fig. 10 run (40 s, 40 chunks) captured as the writer compresses
them, then each compressor timed on the same bytes (best of 3) with the total size it gives, and
the time to decompress them all (what ``read_log`` pays)."""

from __future__ import annotations

import argparse
import tempfile
import time

import lz4.frame

from armcosim import mcaplog, scenario
from armcosim.cosim import master


def captured_chunks(name: str) -> list[bytes]:
    chunks: list[bytes] = []
    real = mcaplog.lz4.frame.compress

    def keep(data, *args, **kwargs):
        chunks.append(bytes(data))
        return real(data, *args, **kwargs)

    mcaplog.lz4.frame.compress = keep
    try:
        with tempfile.TemporaryDirectory() as tmp:
            master.run(scenario.load(name), tmp)
    finally:
        mcaplog.lz4.frame.compress = real
    return chunks


def best(fn, chunks) -> tuple[float, list[bytes]]:
    times, out = [], []
    for _ in range(3):
        t = time.perf_counter()
        out = [fn(c) for c in chunks]
        times.append(time.perf_counter() - t)
    return min(times), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="fig10", help="a built-in scenario or a file (default fig10)")
    args = ap.parse_args()
    import zstandard

    chunks = captured_chunks(args.scenario)
    raw = sum(len(c) for c in chunks)
    print(f"{args.scenario}: {len(chunks)} chunks, {raw / 1e6:.2f} MB of records")
    codecs = {"lz4 (default, as written)": (lz4.frame.compress, lz4.frame.decompress)}
    for level in (1, 3, 9):
        c, d = zstandard.ZstdCompressor(level=level), zstandard.ZstdDecompressor()
        codecs[f"zstd level {level}"] = (c.compress, d.decompress)
    for name, (compress, decompress) in codecs.items():
        seconds, packed = best(compress, chunks)
        unpack, _ = best(decompress, packed)
        size = sum(len(p) for p in packed)
        print(f"{name:26} {size / 1e6:6.2f} MB ({size / raw:.3f} of raw)  compress {seconds * 1e3:6.1f} ms  "
              f"decompress {unpack * 1e3:5.1f} ms")


if __name__ == "__main__":
    main()
