"""Every shell block of the README runs as written and exits as the README says.

Each block is recognised by its commands; a block this file does not know fails the test, so a new
example cannot go in untested. The install steps are what .ci/run does in a fresh virtual
environment; here the commands after them run in an empty folder."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BLOCKS = re.findall(r"```(?:bash|sh)\n(.*?)```", (ROOT / "README.md").read_text(encoding="utf-8"), re.S)


def _block(start: str) -> str:
    found = [b for b in BLOCKS if b.lstrip().startswith(start)]
    assert len(found) == 1, (start, found)
    return found[0]


def _bash(script: str, cwd: Path) -> subprocess.CompletedProcess:
    env_path = f"{Path(sys.executable).parent}:"  # this environment's armcosim and python first
    return subprocess.run(["bash", "-c", f'export PATH="{env_path}$PATH"\n{script}'], cwd=cwd, capture_output=True,
                          text=True, timeout=600)


def test_the_readme_has_the_blocks_this_file_runs():
    known = ("python3 -m venv .venv && . .venv/bin/activate && pip install -e . &&",
             'python3 -m venv .venv && . .venv/bin/activate && pip install -e ".[test]" &&',
             "dask scheduler", "armcosim run fig10 -o out --no-report")
    assert sorted(next(k for k in known if b.lstrip().startswith(k)) for b in BLOCKS) == sorted(known), BLOCKS


def test_the_main_job_writes_the_log_the_figure_and_the_table(tmp_path):
    block = _block("python3 -m venv .venv && . .venv/bin/activate && pip install -e . &&")
    command = block.split("&&")[-1].strip()
    assert command == "armcosim run fig10 -o out"
    res = _bash(command, tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "fig10.layout.json", "fig10.mcap", "fig10.md", "fig10.png", "fig10_layout.png", "fig10_step_time.png"]


def test_the_test_command_is_the_one_ci_runs():
    block = _block('python3 -m venv .venv && . .venv/bin/activate && pip install -e ".[test]" &&')
    ci = (ROOT / ".ci" / "run").read_text()
    assert 'pip install --quiet -e ".[test]"' in ci and block.split("&&")[-1].strip() == "python -m pytest -q"
    assert "\npython -m pytest -q\n" in ci


def test_the_ci_block_exits_0_and_writes_the_junit_file(tmp_path):
    res = _bash("set -e\n" + _block("armcosim run fig10 -o out --no-report"), tmp_path)
    assert res.returncode == 0, (res.stdout[-2000:], res.stderr[-2000:])
    assert "11 passed, 0 failed" in res.stdout and (tmp_path / "out" / "fig10-checks.xml").is_file()


def test_the_cluster_block_is_run_by_its_own_test():
    import inspect

    from test_campaign_cli import test_the_readme_cluster_example_runs_against_a_localhost_cluster as runs_it

    assert 'split("### Running on a cluster", 1)' in inspect.getsource(runs_it)  # it reads this very block
    assert _block("dask scheduler").strip().splitlines()[-1].startswith("armcosim campaign fig10 --scheduler")
