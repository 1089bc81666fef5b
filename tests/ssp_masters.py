"""The three other masters, each running an SSP archive from the file alone and observing
outputs at t_k = k·h: libcosim (libcosimpy), ecos (ecospy) and FMPy (``fmpy_ssp``, our
workaround on FMPy's own SSP reader). Used by tests/test_ssp_masters.py and
benchmarks/ssp_masters.py."""

from __future__ import annotations

import numpy as np
from fmpy_ssp import simulate as fmpy_simulate

from armcosim.exchange.ssp_export import PARAMETER_SET


def libcosim(path, refs: list[str], n: int) -> dict[str, np.ndarray]:
    """libcosim's own SSP loader and fixed-step algorithm (the step from OSP's annotation)."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_ssp_file(str(path))
    idx = {s.name.decode(): s.index for s in ex.slave_infos()}
    vr = {k: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for k, i in idx.items()}
    observer = CosimObserver.create_time_series(buffer_size=n + 2)  # its default keeps the last 10 000 samples
    ex.add_observer(observer)
    for ref in refs:
        comp, var = ref.split(".")
        observer.start_time_series(idx[comp], vr[comp][var], CosimVariableType.REAL)
    if not ex.simulate_until(n * 1_000_000):
        raise RuntimeError(f"libcosim stopped running {path}")
    out = {}
    for ref in refs:
        comp, var = ref.split(".")
        times, _, values = observer.time_series_real_samples(idx[comp], vr[comp][var], from_step=0,
                                                             sample_count=n + 1)
        if times[:3] != [0, 1_000_000, 2_000_000]:
            raise RuntimeError(f"libcosim sampled {ref} at {times[:3]} ns")
        out[ref] = np.array(values)
    return out


def ecos(path, refs: list[str], n: int) -> dict[str, np.ndarray]:
    """ecos' own SSP loader; it takes the step as an argument and the parameter set by name."""
    from ecospy import EcosSimulation

    out = {ref: np.empty(n) for ref in refs}
    with EcosSimulation(step_size=1e-3, ssp_path=str(path)) as sim:
        sim.init(parameter_set=PARAMETER_SET)  # the name the archive documents
        for k in range(n):
            for ref in refs:
                out[ref][k] = sim.get_real(ref.replace(".", "::"))
            sim.step()
        sim.terminate()
    return out


def fmpy(path, refs: list[str], n: int) -> dict[str, np.ndarray]:
    return fmpy_simulate(str(path), 1e-3, n * 1e-3, refs)


MASTERS = {"libcosim": libcosim, "ecos": ecos, "fmpy": fmpy}
