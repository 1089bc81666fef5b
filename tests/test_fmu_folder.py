"""The user's FMU folder: built once, reused from any folder, safe for two builders at once."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

from loop_scenario import write_loop

from armcosim import __version__
from armcosim.builder import folder as fmu_folder
from armcosim.builder.pythonfmu import FMUS, fmu_file

# what a run of the loop scenario (native controller and plant) builds in a cold folder: every
# pythonfmu FMU (the native kind takes its interface from them) and the two native FMUs it runs
COLD_BUILD = len(FMUS) + 2


def _run(scenario: Path, cwd: Path, cache: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "armcosim", "run", str(scenario), "-o", "out", "--no-report"],
                            cwd=cwd, env={**os.environ, fmu_folder.ENVIRONMENT: str(cache)},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_the_default_folder_is_per_user_and_version_and_the_environment_overrides_it(monkeypatch, tmp_path):
    monkeypatch.delenv(fmu_folder.ENVIRONMENT, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert fmu_folder.default() == tmp_path / "cache" / "armcosim" / f"fmus-{__version__}"
    assert fmu_folder.chosen(None) == fmu_folder.chosen("") == fmu_folder.default()
    monkeypatch.setenv(fmu_folder.ENVIRONMENT, str(tmp_path / "mine"))
    assert fmu_folder.default() == tmp_path / "mine" and fmu_folder.chosen("x") == Path("x")


def test_two_runs_on_a_cold_folder_build_each_fmu_once_and_a_run_elsewhere_reuses_them(tmp_path):
    """Started together on an empty FMU folder: both succeed, the lock lets one build while the
    other waits, so each FMU is built exactly once and every file is whole. A third run, in
    another current folder, builds nothing and leaves the files as they were."""
    cache = tmp_path / "cache"
    scenario = write_loop(tmp_path, name="cold", duration=0.2, seed=3, noise=1e-10, design="")
    for name in ("a", "b", "c"):
        (tmp_path / name).mkdir()
    procs = [_run(scenario, tmp_path / name, cache) for name in ("a", "b")]
    results = [(p.wait(timeout=600), *p.communicate()) for p in procs]
    assert [code for code, _, _ in results] == [0, 0], [err[-2000:] for _, _, err in results]
    building = [line for _, _, err in results for line in err.splitlines() if line.startswith("building ")]
    assert len(building) == COLD_BUILD and len(set(building)) == COLD_BUILD, building
    assert all((tmp_path / name / "out" / "cold.mcap").is_file() for name in ("a", "b"))
    built = sorted(p for p in cache.rglob("*.fmu"))
    assert built == sorted([*(fmu_file(cache, s.model, "python") for s in FMUS),
                            fmu_file(cache, "ArmController"), fmu_file(cache, "ArmPlant")])
    for path in built:
        with zipfile.ZipFile(path) as z:
            assert z.testzip() is None, path
    assert not [p for p in cache.rglob("*") if ".part" in p.name]
    stamps = {p: p.stat().st_mtime_ns for p in built}
    third = _run(scenario, tmp_path / "c", cache)
    code, _, err = (third.wait(timeout=600), *third.communicate())
    assert code == 0 and "building" not in err, err
    assert {p: p.stat().st_mtime_ns for p in built} == stamps
