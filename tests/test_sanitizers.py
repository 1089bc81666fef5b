"""The native FMUs' own sources (as each FMU ships them in sources/) built with AddressSanitizer and
UndefinedBehaviorSanitizer into a C host (tests/native/sanitize.c) and driven with the corpora
that once crashed a host: design files (a 13th Af row overflowed a stack array), signal tables,
and FMU states with every byte edited (a column index or law index read out of bounds). Any
sanitizer report fails the test; the crash inputs found so far stay in the corpora."""

from __future__ import annotations

import json
import random
import shutil
import struct
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from armcosim.builder.native import compiler, fmi_headers

HOST = Path(__file__).parent / "native" / "sanitize.c"
FLAGS = ["-std=c99", "-g", "-O1", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
         "-fno-omit-frame-pointer"]
REPORTS = ("ERROR: AddressSanitizer", "runtime error:", "ERROR: LeakSanitizer")


@pytest.fixture(scope="module")
def hosts(natives, tmp_path_factory):
    """model -> (sanitized host, value references by name), built from the FMU's sources/."""
    out = {}
    for model, fmu in natives.items():
        folder = tmp_path_factory.mktemp(f"san-{model}")
        with zipfile.ZipFile(fmu) as z:
            z.extractall(folder)
        src = folder / "sources"
        host = folder / "host"
        res = subprocess.run([compiler(), *FLAGS, f"-I{fmi_headers()}", f"-I{src}", *map(str, sorted(src.glob("*.c"))),
                              str(HOST), "-lm", "-o", str(host)], capture_output=True, text=True)
        if res.returncode:
            pytest.skip(f"no sanitizer build here ({res.stderr.strip()[-300:]}): gcc with libasan and libubsan "
                        "(Debian's gcc has both)")
        vrs = {v.name: v.valueReference for v in read_model_description(str(fmu)).modelVariables}
        out[model] = (host, vrs)
    return out


def _run(host: Path, *args: str) -> subprocess.CompletedProcess:
    res = subprocess.run([str(host), *args], capture_output=True, text=True, timeout=300,
                         env={"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0", "UBSAN_OPTIONS": "print_stacktrace=1"})
    report = next((line for line in res.stderr.splitlines() if any(r in line for r in REPORTS)), None)
    assert res.returncode == 0 and report is None, (args[:2], report, res.stderr[-3000:])
    return res


def _design_corpus(folder: Path) -> list[Path]:
    """The shared corpus of tests/test_design_files.py, the crash inputs, and seeded mutants."""
    from test_design_files import CORPUS, TEXT

    files = [data for _, data, _ in CORPUS]
    gains = json.loads(TEXT)["gains"]
    for nf in (12, 13, 14, 40, 200):  # a 13th row was written past the 144-double array
        files.append(json.dumps({"gains": {**gains, "Af": [[-1.0] * min(nf, 13)] * nf, "Bf": [[1.0]] * nf,
                                           "Cf": [[0.0] * nf]}}).encode())
    files += [b"{" * 100000, b"[" * 5000 + b"]" * 5000, b'{"gains": {"Af": [' + b"[1]," * 100 + b"[1]]}}"]
    rng = random.Random(11)
    base = TEXT.encode()
    for _ in range(100):
        data = bytearray(base)
        for _ in range(rng.randint(1, 4)):
            at = rng.randrange(len(data))
            data[at:at + rng.choice((0, 1))] = bytes([rng.choice(b'0123456789.+-eE[]{},:" \\\x00\xff')])
        files.append(bytes(data))
    paths = []
    for i, data in enumerate(files):
        path = folder / f"d{i:04d}.json"
        path.write_bytes(data)
        paths.append(path)
    return paths


def test_hostile_design_files_under_the_sanitizers(hosts, tmp_path):
    host, vrs = hosts["ArmController"]
    paths = _design_corpus(tmp_path)
    for first in range(0, len(paths), 100):
        _run(host, "design", str(vrs["design_file"]), *map(str, paths[first:first + 100]))


def _table(rows: int, cols: int, step: float, magic: bytes = b"ACSTAB1\0", values: int | None = None) -> bytes:
    count = rows * cols if values is None else values
    return magic + struct.pack("<QQd", rows, cols, step) + struct.pack(f"<{count}d", *([0.5] * count))


TABLES = [
    _table(100, 2, 1e-3),  # a good one
    _table(100, 2, 1e-3, values=199),  # cut short
    _table(100, 2, 1e-3, values=201),  # a value too many
    _table(100, 2, 1e-3, magic=b"ACSTAB2\0"),
    _table(0, 2, 1e-3, values=0),
    _table(100, 0, 1e-3, values=0),
    _table(2**40, 2**20, 1e-3, values=4),  # sizes whose product overflows
    _table(100, 2, 0.0),
    _table(100, 2, float("nan")),
    _table(100, 2, -1e-3),
    _table(1, 1, 1e300, values=1),
    b"ACSTAB1\0" + b"\xff" * 7,  # a header cut short
    b"",
]


def test_hostile_signal_tables_under_the_sanitizers(hosts, tmp_path):
    host, vrs = hosts["ArmSignal"]
    for i, data in enumerate(TABLES):
        folder = tmp_path / f"t{i}"
        folder.mkdir()
        (folder / "signals.bin").write_bytes(data)
        _run(host, "table", folder.as_uri(), str(vrs["column"]))


@pytest.mark.parametrize("model", ["ArmController", "ArmPlant", "ArmPlant2Dof", "ArmSignal", "ArmOperator"])
def test_every_byte_of_an_fmu_state_edited_under_the_sanitizers(hosts, tmp_path, model):
    host, vrs = hosts[model]
    if model == "ArmSignal":  # with a table, so that its columns index something
        shutil.rmtree(tmp_path / "t", ignore_errors=True)
        (tmp_path / "t").mkdir()
        (tmp_path / "t" / "signals.bin").write_bytes(TABLES[0])
        res = _run(host, "state", (tmp_path / "t").as_uri(), str(vrs["column"]))
    else:
        res = _run(host, "state")
    assert "edited states accepted" in res.stdout
