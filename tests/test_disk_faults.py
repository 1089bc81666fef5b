"""Full and read-only disks: nothing produced is lost, nothing half-written is left, one line each.

Needs a small tmpfs, which root can mount (CI runs as root); elsewhere the tests say why they skip."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from armcosim.mcaplog import read_log


def _tmpfs(where, size: str, options: str = ""):
    where.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root (CI runs as root)")
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", f"{options}size={size}", "tmpfs", str(where)],
                         capture_output=True, text=True)
    if res.returncode:
        pytest.skip(f"cannot mount a tmpfs here: {res.stderr.strip()}")
    return where


@pytest.fixture
def small_disk(tmp_path):
    """A 3 MB tmpfs: fig10's log (12 MB) fills it after about 11 s of simulated time."""
    yield _tmpfs(tmp_path / "disk", "3m")
    subprocess.run(["umount", "-l", str(tmp_path / "disk")], check=False)


@pytest.fixture
def read_only_dir(tmp_path):
    """A read-only tmpfs: nothing can be written into it."""
    yield _tmpfs(tmp_path / "ro", "1m", "ro,")
    subprocess.run(["umount", "-l", str(tmp_path / "ro")], check=False)


@pytest.fixture
def tiny_disk(tmp_path):
    """A 1 MB tmpfs: one FMU (≈ 0.75 MB) fits, the second does not."""
    yield _tmpfs(tmp_path / "tiny", "1m")
    subprocess.run(["umount", "-l", str(tmp_path / "tiny")], check=False)


def test_build_and_ssp_on_a_full_disk_leave_whole_files_or_none(tiny_disk, fmu_dir, natives):
    from zipfile import ZipFile

    res = armcosim("build", "--dest", str(tiny_disk / "fmus"))
    assert res.returncode == 2 and errors(res)[-1].endswith("No space left on device"), res.stderr
    built = list((tiny_disk / "fmus" / "python").iterdir())
    assert [p.name for p in built] == ["ArmController.fmu"]  # the one that fitted, whole
    assert ZipFile(built[0]).testzip() is None
    res = armcosim("ssp", "fig10", "-o", str(tiny_disk / "f.ssp"), "--fmus", str(fmu_dir))  # ≈ 0.25 MB left
    assert res.returncode == 2 and errors(res) == [f"armcosim: error: {tiny_disk / 'f.ssp'}: No space left on device"]
    # the build lock is an empty file: what the disk holds besides is the FMU that fitted
    assert sorted(p.name for p in tiny_disk.rglob("*") if p.is_file()) == [".build.lock", "ArmController.fmu"]


def _fill(disk):
    """A file that fills ``disk`` but for a few kB."""
    filler = disk / "filler"
    with open(filler, "wb") as fh:
        try:
            while True:
                fh.write(b"\0" * 65536)
        except OSError:
            pass
    return filler


def armcosim(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "armcosim", *args], capture_output=True, text=True, timeout=300,
                          cwd=cwd)


def errors(res) -> list[str]:
    return [x for x in res.stderr.splitlines() if not x.startswith("run ")]


@pytest.mark.parametrize("paced", [[], ["--speed", "1000"]], ids=["unpaced", "paced"])
def test_a_run_that_fills_the_disk_keeps_a_valid_log_of_what_it_flushed(small_disk, fmu_dir, natives, paced):
    """Paced, the blocks are 100 steps: the log and the message still say where it stopped."""
    res = armcosim("run", "fig10", "-o", str(small_disk), "--fmus", str(fmu_dir), "--no-report", *paced)
    assert res.returncode == 2 and len(errors(res)) == 1, res.stderr
    assert "No space left on device: the run stopped at t = " in errors(res)[0]
    log = read_log(small_disk / "fig10.mcap")
    assert log.complete and not log.problems  # a footer, and every CRC right
    steps = int(log.metadata["result"]["steps"])
    assert 1000 <= steps < 40_000 and steps % (100 if paced else 1000) == 0  # whole blocks
    assert log.topics["plant"]["time"].size == steps
    assert f"the run stopped at t = {steps / 1000:.3f} s" in errors(res)[0]
    assert "No space left on device" in log.metadata["result"]["diagnosis"]
    check = armcosim("check", str(small_disk / "fig10.mcap"))
    assert check.returncode == 1 and "FAIL  run completed" in check.stdout


def test_a_design_or_junit_on_a_full_disk_leaves_no_truncated_file(small_disk, tmp_path):
    filler = _fill(small_disk)
    res = armcosim("design", "-o", str(small_disk / "d.json"), "--plots", str(small_disk / "plots"))
    assert res.returncode == 2 and errors(res)[-1].startswith("armcosim: error: ")
    assert "No space left on device" in errors(res)[-1] and len(errors(res)) == 1
    leftovers = [p for p in small_disk.rglob("*") if p.is_file() and p != filler]
    assert all(p.stat().st_size > 0 and not p.name.endswith(".part") for p in leftovers), leftovers
    assert not (small_disk / "d.json").exists()


def test_a_read_only_output_folder_is_one_line(read_only_dir, fmu_dir):
    ro = read_only_dir
    res = armcosim("run", "fig10", "-o", str(ro), "--fmus", str(fmu_dir), "--no-report")
    assert res.returncode == 2 and errors(res) == [f"armcosim: error: {ro / 'fig10.mcap'}: Read-only file system: "
                                                   "the run did not start; no log was left"]


def test_a_campaign_that_fills_the_disk_keeps_what_it_could_and_leaves_only_whole_files(small_disk, fmu_dir):
    """One worker, so the order is fixed: the first run fills the disk (its log keeps what it
    flushed), the journal records the runs while the space its cut-back chunk freed lasts (the
    tables too, or not: that depends on the bytes a chunk holds), and every file left is whole:
    valid logs (0 steps is a valid log that says why), no torso, no .part."""
    import json

    res = armcosim("campaign", "fig10", "--monte-carlo", "3", "--workers", "1", "-o", str(small_disk / "c"),
                   "--fmus", str(fmu_dir))
    if (small_disk / "c" / "results.json").is_file():  # the space the cut-back chunk freed held the tables too
        assert res.returncode == 1 and "0 completed and passed their checks, 3 did not" in res.stdout, res.stdout
    else:  # or not: one line
        assert res.returncode == 2 and len(errors(res)) == 1 and "No space left on device" in errors(res)[0], \
            res.stderr
    rows = [json.loads(line) for line in (small_disk / "c" / "results.jsonl").read_text().splitlines()]
    assert rows and rows[0]["index"] == 0 and rows[0]["log"] == "fig10_0000.mcap"
    for r in rows:
        assert not r["completed"] and "No space left on device" in r["diagnosis"] and not r["checks_passed"]
    assert int(read_log(small_disk / "c" / "fig10_0000.mcap").metadata["result"]["steps"]) >= 1000
    for path in (small_disk / "c").iterdir():
        assert ".part" not in path.name, path
        if path.suffix == ".mcap":
            log = read_log(path)
            assert log.complete and not log.problems, (path, log.problems)


def test_a_report_on_a_full_disk_is_one_line_and_leaves_no_truncated_file(small_disk, fmu_dir, tmp_path):
    run = armcosim("run", "fig10", "-o", str(tmp_path / "run"), "--fmus", str(fmu_dir), "--no-report")
    assert run.returncode == 0, run.stderr
    filler = _fill(small_disk)
    res = armcosim("report", str(tmp_path / "run" / "fig10.mcap"), "-o", str(small_disk / "report"))
    assert res.returncode == 2 and len(errors(res)) == 1, res.stderr
    assert errors(res)[0].startswith("armcosim: error: ") and "No space left on device" in errors(res)[0]
    leftovers = [p for p in small_disk.rglob("*") if p.is_file() and p != filler]
    assert all(p.stat().st_size > 0 and ".part" not in p.name for p in leftovers), leftovers


@pytest.mark.parametrize("command", ["report", "campaign"])
def test_a_read_only_output_folder_for_a_report_or_a_campaign_is_one_line(read_only_dir, tmp_path, fmu_dir,
                                                                         command):
    ro = read_only_dir
    if command == "report":
        run = armcosim("run", "fig10", "-o", str(tmp_path / "run"), "--fmus", str(fmu_dir), "--no-report")
        assert run.returncode == 0, run.stderr
        res = armcosim("report", str(tmp_path / "run" / "fig10.mcap"), "-o", str(ro / "report"))
    else:
        res = armcosim("campaign", "fig10", "--monte-carlo", "2", "-o", str(ro / "c"), "--fmus", str(fmu_dir))
    assert res.returncode == 2 and len(errors(res)) == 1, res.stderr
    assert errors(res)[0].startswith("armcosim: error: ") and "Read-only file system" in errors(res)[0]
    assert list(ro.iterdir()) == []


def test_an_archive_that_unpacks_past_the_free_space_is_refused_naming_it(tiny_disk, fmu_dir, tmp_path):
    """A zip bomb (8 MB of zeros, 8 kB packed) in an SSP whose scratch folder is a 1 MB disk: it
    filled the disk and ended in 'No space left on device' naming no file. Refused before anything
    is unpacked, one line naming the archive and the room."""
    import zipfile

    res = armcosim("ssp", "fig10", "-o", str(tmp_path / "bomb.ssp"), "--fmus", str(fmu_dir))
    assert res.returncode == 0, res.stderr
    with zipfile.ZipFile(tmp_path / "bomb.ssp", "a", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("resources/zeros.bin", b"\0" * (8 << 20))
    res = subprocess.run([sys.executable, "-m", "armcosim", "run", str(tmp_path / "bomb.ssp"), "-o",
                          str(tmp_path / "run"), "--fmus", str(fmu_dir)], capture_output=True, text=True,
                         timeout=300, env={**os.environ, "TMPDIR": str(tiny_disk)})
    assert res.returncode == 2 and len(errors(res)) == 1, res.stderr
    assert errors(res)[0].startswith(f"armcosim: error: {tmp_path / 'bomb.ssp'}: unpacks to ")
    assert " MB free (nothing was unpacked" in errors(res)[0]
    assert list(tiny_disk.iterdir()) == [] and not list((tmp_path / "run").glob("*.mcap"))
