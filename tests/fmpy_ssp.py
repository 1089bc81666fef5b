"""Running an SSP archive with FMPy, by FMPy's own SSP reader and FMU classes: the workaround for
``fmpy.ssp.simulation.simulate_ssp`` (FMPy 0.3.x), which

- does not apply the components' ParameterBindings (only a ``parameter_set`` argument), reads a
  Boolean "false" as true (``value != 0.0`` on the text) and cannot set a String at all;
- starts every input at 0.0 instead of the outputs after initialisation, and accumulates time by
  adding the step (t drifts off k·h).

What is kept from FMPy: ``read_ssd`` (the archive read and validated against the SSP schema),
``find_components`` / ``get_connections``, ``extract``, ``read_model_description`` and
``FMU2Slave``. What is ours: the bindings applied with their types, one transfer of the
initialised outputs, and t_k = k·h. The algorithm is simulate_ssp's: every component steps on the
inputs of the step before (Jacobi), then the connections transfer.

``exchange="feedthrough"`` transfers as OMSimulator's fixed-step master does: the connections in
the order of the dependency graph (each FMU's ModelStructure: which outputs follow which inputs
without a step), so an output that follows an input (a torque sensor's) is read after that input
was set in the same exchange, not before.
"""

from __future__ import annotations

import shutil

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.ssp.ssd import find_components, get_connections, read_ssd

CAST = {"Real": float, "Integer": int, "Boolean": lambda text: text in ("true", "1"), "String": str}


def _setter(fmu, kind):
    return {"Real": fmu.setReal, "Integer": fmu.setInteger, "Boolean": fmu.setBoolean, "String": fmu.setString}[kind]


def _getter(fmu, kind):
    return {"Real": fmu.getReal, "Integer": fmu.getInteger, "Boolean": fmu.getBoolean}[kind]


def _in_dependency_order(connections: list, follows: dict) -> list:
    """``connections`` sorted so that a connection out of an output comes after every connection
    into an input that output follows (``follows[(component, output)]``: those inputs)."""
    into = {dst: (src, dst) for src, dst in connections}
    done: list = []
    seen: set = set()

    def visit(conn) -> None:
        if conn in seen:
            return
        seen.add(conn)
        (comp, out), _ = conn
        for var in follows.get((comp, out), ()):
            if (comp, var) in into:
                visit(into[(comp, var)])
        done.append(conn)

    for conn in connections:
        visit(conn)
    return done


def simulate(archive: str, step: float, stop: float, observe: list[str],
             exchange: str = "jacobi") -> dict[str, np.ndarray]:
    """Run ``archive`` for ``stop`` s at ``step``; each of ``observe`` ('component.variable') at
    t_k = k·h, k = 0..N (the outputs after each step, and the initialised ones first). With
    ``exchange="feedthrough"`` the connections transfer in dependency order (OMSimulator's)."""
    ssd = read_ssd(archive)
    components = find_components(ssd.system)
    connections = [((a.parent.name, a.name), (b.parent.name, b.name)) for a, b in get_connections(ssd.system)]
    unpacked = extract(archive)
    slaves, variables, folders, follows = {}, {}, [], {}
    try:
        for comp in components:
            path = f"{unpacked}/{comp.source}"
            md = read_model_description(path, validate=False)
            folders.append(extract(path))
            fmu = FMU2Slave(guid=md.guid, unzipDirectory=folders[-1], modelIdentifier=md.coSimulation.modelIdentifier,
                            instanceName=comp.name)
            fmu.instantiate()
            fmu.setupExperiment(startTime=0.0)
            variables[comp.name] = {v.name: v for v in md.modelVariables}
            for output in md.outputs:  # which inputs each output follows within a step
                follows[(comp.name, output.variable.name)] = [d.name for d in (output.dependencies or [])]
            for binding in comp.parameterBindings:
                for pset in binding.parameterValues:
                    for par in pset.parameters:
                        v = variables[comp.name][par.name]
                        _setter(fmu, par.type)([v.valueReference], [CAST[par.type](par.value)])
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            slaves[comp.name] = fmu

        def get(ref):
            name, var = ref
            v = variables[name][var]
            return _getter(slaves[name], v.type)([v.valueReference])[0]

        def transfer():
            if exchange == "feedthrough":  # one by one, each read after what it follows was set
                for src, (name, var) in ordered:
                    v = variables[name][var]
                    _setter(slaves[name], v.type)([v.valueReference], [get(src)])
                return
            values = [get(src) for src, _ in connections]
            for (_, (name, var)), value in zip(connections, values, strict=True):
                v = variables[name][var]
                _setter(slaves[name], v.type)([v.valueReference], [value])

        ordered = _in_dependency_order(connections, follows)
        refs = [tuple(r.split(".", 1)) for r in observe]
        n = int(round(stop / step))
        out = np.empty((n + 1, len(refs)))
        transfer()
        out[0] = [get(r) for r in refs]
        for k in range(n):
            for fmu in slaves.values():
                fmu.doStep(currentCommunicationPoint=k * step, communicationStepSize=step)
            transfer()
            out[k + 1] = [get(r) for r in refs]
        return {r: out[:, i] for i, r in enumerate(observe)}
    finally:
        for fmu in slaves.values():
            fmu.terminate()
            fmu.freeInstance()
        for folder in [unpacked, *folders]:
            shutil.rmtree(folder, ignore_errors=True)
