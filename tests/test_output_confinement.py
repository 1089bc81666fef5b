"""Every file run, ssp, report, campaign and check write lies inside the output they were given.

Each command runs as a user would start it: a process of its own, in an empty current folder,
with its own HOME and TMPDIR. Every file under the sandbox is listed before and after; what is new
must lie in the command's output (or be the stepper cache the FMU folder given with --fmus holds).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from loop_scenario import write_loop


def _files(root: Path) -> set[Path]:
    return {p.relative_to(root) for p in root.rglob("*") if p.is_file() or p.is_symlink()}


def _allowed(path: Path) -> bool:
    """What a command may write besides its output: the C stepper's cache in the FMU folder given,
    and matplotlib's own font cache and config in HOME (matplotlib's, made once per user)."""
    parts = path.parts
    return ((parts[0] == "fmus" and path.name.startswith("armcosim-loop-") and path.suffix == ".so")
            or parts[:3] in {("home", ".cache", "matplotlib"), ("home", ".config", "matplotlib")})


@pytest.fixture()
def sandbox(tmp_path, fmu_dir, natives):
    for name in ("cwd", "home", "tmp", "scenario"):
        (tmp_path / name).mkdir()
    shutil.copytree(fmu_dir, tmp_path / "fmus", symlinks=True)
    scenario = write_loop(tmp_path / "scenario", name="confined", duration=0.5, seed=3, noise=1e-10, design="",
                          extra="[checks]\nmax_error = 0.5")
    env = {**os.environ, "HOME": str(tmp_path / "home"), "TMPDIR": str(tmp_path / "tmp"),
           "XDG_CACHE_HOME": str(tmp_path / "home" / ".cache"), "XDG_CONFIG_HOME": str(tmp_path / "home" / ".config")}
    env.pop("MPLCONFIGDIR", None)

    def armcosim(*argv: str) -> None:
        fmus = () if argv[0] == "check" else ("--fmus", str(tmp_path / "fmus"))
        proc = subprocess.run([sys.executable, "-m", "armcosim", *argv, *fmus],
                              cwd=tmp_path / "cwd", env=env, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, f"{argv}: {proc.stderr[-2000:]}"

    return tmp_path, scenario, armcosim


def test_every_file_a_command_writes_lies_inside_its_output(sandbox):
    root, scenario, armcosim = sandbox
    before = _files(root)
    armcosim("run", str(scenario), "-o", str(root / "o-run"))
    armcosim("ssp", str(scenario), "-o", str(root / "o-ssp" / "confined.ssp"))
    armcosim("run", str(root / "o-ssp" / "confined.ssp"), "-o", str(root / "o-ssp-run"))
    armcosim("report", str(root / "o-run" / "confined.mcap"), "-o", str(root / "o-report"))
    armcosim("check", str(root / "o-run" / "confined.mcap"), "--junit", str(root / "o-check" / "junit.xml"))
    armcosim("campaign", str(scenario), "--monte-carlo", "3", "--workers", "2", "-o", str(root / "o-local"))
    armcosim("campaign", str(scenario), "--monte-carlo", "3", "--workers", "2", "--engine", "dask",
             "-o", str(root / "o-dask"))
    armcosim("report", str(root / "o-local"), "-o", str(root / "o-campaign-report"))
    new = _files(root) - before
    outputs = {"o-run", "o-ssp", "o-ssp-run", "o-report", "o-check", "o-local", "o-dask", "o-campaign-report"}
    stray = sorted(str(p) for p in new if p.parts[0] not in outputs and not _allowed(p))
    assert stray == []
    # each output got what its command makes (the listing above would pass a command that wrote nothing)
    made = {name: sorted(p.name for p in new if p.parts[0] == name) for name in outputs}
    assert "confined.mcap" in made["o-run"] and "confined.mcap" in made["o-ssp-run"]
    assert made["o-ssp"] == ["confined.ssp"] and made["o-check"] == ["junit.xml"]
    assert {"results.csv", "results.json"} <= set(made["o-local"]) & set(made["o-dask"])
    assert any(name.endswith(".html") for name in made["o-report"] + made["o-campaign-report"])
    # nothing left in the scratch folder either, and no link in an output points out of it
    assert list((root / "tmp").iterdir()) == []
    assert [p for p in new if (root / p).is_symlink()] == []
