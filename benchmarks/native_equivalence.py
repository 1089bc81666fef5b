"""How close the native FMUs come to the pythonfmu FMUs on every figure scenario: both FMU kinds
run the same scenario and seed, and the largest differences over the whole run are printed, in θ
(every plant angle) and in u (every controller torque and the plant's applied torque). The test
suite asserts ≤ 1e-9 for both (tests/test_native.py); this prints the measured values."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from armcosim import scenario
from armcosim.cosim import master
from armcosim.mcaplog import read_log

FIGURES = ["fig10", "fig12_nac", "fig12_tda", "fig12_eso", "fig12_proposed", "fig13_workload", "fig14_2dof"]


def main(fmu_dir: str | None = None) -> None:
    print(f"{'scenario':16s} {'steps':>6s}  {'max |Δθ| (rad)':>15s}  {'max |Δu| (N·m)':>15s}")
    with tempfile.TemporaryDirectory() as tmp:
        for name in FIGURES:
            sc = scenario.load(name)
            logs = {kind: read_log(master.run(scenario.with_kind(sc, kind), Path(tmp) / kind, fmu_dir).log_path)
                    for kind in ("python", "native")}
            a, b = logs["native"], logs["python"]
            theta = u = 0.0
            for topic, fields in b.topics.items():
                for field in fields:
                    ref = f"{topic}.{field}"
                    gap = float(np.max(np.abs(a.signal(ref) - b.signal(ref))))
                    if topic == "plant" and field.startswith("theta"):
                        theta = max(theta, gap)
                    elif field.startswith("u"):
                        u = max(u, gap)
            print(f"{name:16s} {b.signal('plant.time').size:6d}  {theta:15.2e}  {u:15.2e}")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--fmus", metavar="DIR", help="FMU folder; what is missing or stale is built (default: the "
                                                 "user's FMU folder, as for 'armcosim run')")
    main(ap.parse_args().fmus)
