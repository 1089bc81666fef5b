"""How closely other FMI masters run armcosim's SSP archives: fig10, fig12_proposed and fig14_2dof
exported by ``armcosim ssp``, run from the archive alone by libcosim, ecos and FMPy (our
workaround on FMPy's reader, tests/fmpy_ssp.py), against armcosim's Jacobi run of the same archive;
and the round trip (the archive under its own annotation against the scenario's injected run).
Prints max |Δθ| (rad) over each whole run and each master's wall time.

    python benchmarks/ssp_masters.py [--fmus DIR]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from ssp_masters import MASTERS  # noqa: E402

from armcosim import scenario  # noqa: E402
from armcosim.cli import main  # noqa: E402
from armcosim.exchange.ssp_export import write_ssp  # noqa: E402
from armcosim.mcaplog import read_log  # noqa: E402

SCENARIOS = {"fig10": ["plant.theta"], "fig12_proposed": ["plant.theta"],
             "fig14_2dof": ["plant.theta1", "plant.theta2"]}


def _worst(a: dict, b: dict) -> float:
    return max(float(np.max(np.abs(a[r][:b[r].size] - b[r]))) for r in b)


def measure(fmus: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        print(f"{'scenario':16} {'master':10} {'max |dθ| (rad)':>15} {'wall (s)':>9}")
        for name, refs in SCENARIOS.items():
            folder = Path(tmp) / name
            path = write_ssp(scenario.load(name), folder / f"{name}.ssp", fmus).path
            main(["run", str(path), "-o", str(folder / "jacobi"), "--algorithm", "jacobi", "--no-report"])
            log = read_log(folder / "jacobi" / f"{name}.mcap")
            ours = {r: log.signal(r) for r in refs}
            n = ours[refs[0]].size
            for master, run in MASTERS.items():
                t0 = time.perf_counter()
                try:
                    theirs = run(path, refs, n)
                except (ImportError, OSError, RuntimeError) as exc:
                    print(f"{name:16} {master:10} {'not run: ' + str(exc)[:60]}")
                    continue
                print(f"{name:16} {master:10} {_worst(theirs, ours):15.3g} {time.perf_counter() - t0:9.2f}")
            main(["run", name, "-o", str(folder / "injected"), "--fmus", fmus, "--no-report"])
            main(["run", str(path), "-o", str(folder / "archive"), "--no-report"])
            injected = read_log(folder / "injected" / f"{name}.mcap")
            archive = read_log(folder / "archive" / f"{name}.mcap")
            worst = max(float(np.max(np.abs(archive.topics[f][k] - v)))
                        for f in scenario.load(name).fmus for k, v in injected.topics[f].items())
            print(f"{name:16} {'round trip':10} {worst:15.3g}   (every field of every arm FMU's channel)")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmus", default="fmus", help="FMU folder (built if missing)")
    measure(ap.parse_args().fmus)
