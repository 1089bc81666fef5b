"""Real-time factor of the Fig. 10 co-simulation: FMUs through fmpy (with MCAP logging), the same
slaves driven in process (with logging), and the bare laws and plant in a plain loop (no logging).

Goal (issue 3): ≥ 50× real time on one core (40 s simulated in ≤ 0.8 s), within 3× of in-process.
Runs are interleaved and repeated; medians and the ratios between them are printed.
"""

from __future__ import annotations

import math
import statistics
import sys
import tempfile
import time

import numpy as np

from armcosim import scenario
from armcosim.builder.pythonfmu import build_all
from armcosim.cosim import master
from armcosim.runtime.laws import make_law
from armcosim.runtime.plant.arm import Arm1Dof, ArmParams


def bare_loop(sc) -> float:
    """The laws and the plant of Fig. 10 with the same signals, no FMI, no master, no log."""
    h, n = sc.step, sc.steps
    law, arm = make_law("complementary", {}), Arm1Dof(ArmParams(linear=True))
    rng = np.random.default_rng(1)
    noise = (rng.standard_normal(n) * math.sqrt(1e-12 / h)).tolist()
    proc = (rng.standard_normal(n) * math.sqrt(1.44e-6 / h)).tolist()
    t0 = time.perf_counter()
    for k in range(n):
        t = k * h
        tau = 10.0 * math.sin(math.pi * t)
        rate = 10.0 * math.pi * math.cos(math.pi * t)
        d = 0.0
        if t >= 20.0:
            d = -50.0 + (100.0 if (t % 0.6) < 0.3 else 0.0) + 30.0 * math.sin(arm.theta)
        u = law.step(arm.theta + noise[k], tau, t >= 30.0 or 10.0 <= t < 20.0)
        arm.step(u, tau, d + proc[k], h, rate)
    return time.perf_counter() - t0


def fmi_floor(fmu_dir: str, sc, kind: str = "python") -> float:
    """Only the seven FMI calls of a Gauss-Seidel step, on the real FMUs of ``kind``, made the way
    the master makes them (raw calls on fixed addresses): no master logic, no log."""
    from armcosim.builder.pythonfmu import fmu_file
    from armcosim.cosim.fmu_instance import FmuInstance

    c = FmuInstance(fmu_file(fmu_dir, "ArmController", kind), "c")
    p = FmuInstance(fmu_file(fmu_dir, "ArmPlant", kind), "p")
    p.set_start({"linear": True})
    ci, co = c.port(["theta_meas", "tau_meas"]), c.port(["u", "u1", "u2", "u3", "theta_d", "f"])
    pinj, pu = p.port(["tau", "tau_rate", "d", "noise_torque"]), p.port(["u"])
    po = p.port(["theta", "omega", "theta_meas", "tau_meas", "u_applied"])
    c.initialise(0.0, sc.duration)
    p.initialise(0.0, sc.duration)
    row = np.zeros(18)  # the layout of one frame row: plant outputs, inputs, controller outputs, inputs
    a = row.ctypes.data
    cc, pc = c.calls(), p.calls()
    h = sc.step
    t0 = time.perf_counter()
    for k in range(sc.steps):
        t = k * h
        pc.set_real(pc.comp, pinj.handle, 4, a + 40)
        pc.get_real(pc.comp, po.handle, 5, a)
        cc.set_real(cc.comp, ci.handle, 2, a + 128)
        cc.do_step(cc.comp, t, h, 1)
        cc.get_real(cc.comp, co.handle, 6, a + 80)
        pc.set_real(pc.comp, pu.handle, 1, a + 72)
        pc.do_step(pc.comp, t, h, 1)
    elapsed = time.perf_counter() - t0
    c.close()
    p.close()
    return elapsed


def main(repeats: int = 5) -> None:
    sc = scenario.with_kind(scenario.load("fig10"), "python")  # the pythonfmu kind: its slaves run in process too
    with tempfile.TemporaryDirectory() as tmp:
        build_all(f"{tmp}/fmus", progress=lambda s: None)
        fmu, local, bare, floor = [], [], [], []
        for _ in range(repeats):
            fmu.append(master.run(sc, tmp, f"{tmp}/fmus").loop_seconds)
            local.append(master.run(sc, tmp, f"{tmp}/fmus", backend="local").loop_seconds)
            bare.append(bare_loop(sc))
            floor.append(fmi_floor(f"{tmp}/fmus", sc))
    f, lo, b, fl = (statistics.median(x) for x in (fmu, local, bare, floor))
    print(f"Fig. 10, {sc.duration:g} s simulated at {1 / sc.step:g} Hz, median of {repeats} "
          f"(python {sys.version.split()[0]})")
    print(f"  FMU co-simulation + MCAP     {f:6.3f} s   {sc.duration / f:6.1f}x real time")
    print(f"  same slaves in process + MCAP{lo:6.3f} s   {sc.duration / lo:6.1f}x real time")
    print(f"  bare laws + plant, no log    {b:6.3f} s   {sc.duration / b:6.1f}x real time")
    print(f"  the 7 FMI calls/step alone   {fl:6.3f} s   {sc.duration / fl:6.1f}x real time (slaves' code, no master)")
    print(f"  FMU / in-process slaves = {f / lo:.2f}   FMU / bare laws = {f / b:.2f}   goal: 40 s in <= 0.8 s -> "
          f"{f / 0.8:.2f} of budget")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5, help="repeats of each measurement (default 5)")
    main(ap.parse_args().repeats)
