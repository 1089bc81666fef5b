"""The README's "From Python" block, run as a user runs it: a plain script, in a process of its own."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_from_python_block_runs_as_a_plain_script_without_a_main_guard(fmu_dir, tmp_path):
    pytest.importorskip("pandas", reason="the block uses pandas (the data extra, installed by the test extra)")
    text = README.read_text(encoding="utf-8")
    code = text.split("## From Python", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    assert 'if __name__ == "__main__"' not in code
    tail = "\nprint('K3-ROWS', len(runs), sorted(float(k) for k in runs['controller.K3']))\n"
    (tmp_path / "example.py").write_text(code + tail)
    proc = subprocess.run([sys.executable, "example.py"], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr and "BrokenProcessPool" not in proc.stderr, proc.stderr[-3000:]
    first = proc.stdout.splitlines()[0].split()
    assert float(first[0]) > 1 and 0.01 < float(first[1]) < 0.5 and first[2] == "True"  # Fig. 10's disturbed error
    assert "K3-ROWS 2 [2.0, 4.0]" in proc.stdout
    assert (tmp_path / "out" / "fig10.mcap").is_file() and (tmp_path / "k3-sweep" / "results.csv").is_file()


def test_a_dask_campaign_runs_from_a_plain_script_too(fmu_dir, tmp_path):
    """A LocalCluster's workers start the way a local pool's do (spawn): without the guard they
    ran the script again ('Nanny failed to start')."""
    (tmp_path / "example.py").write_text(
        "from armcosim.campaign import run_campaign\n"
        "table = run_campaign('fig10', 'c', monte_carlo=2, engine='dask', workers=2, progress=lambda line: None)\n"
        "print('ROWS', len(open(table).read().splitlines()) - 1)\n")
    proc = subprocess.run([sys.executable, "example.py"], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0 and "ROWS 2" in proc.stdout, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
