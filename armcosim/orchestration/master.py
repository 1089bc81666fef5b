"""The co-simulation master: fixed-step Gauss-Seidel (default) or Jacobi over fmpy FMU instances.

Per communication step k (t_k = k·h):
1. events due at t_k are applied (set an FMU input, enable or disable an injected signal);
2. Gauss-Seidel, in scenario order (controllers first): each FMU's inputs are gathered from the
   latest outputs of their sources (+ seeded noise on the connection) and from the injected
   signals, then it steps. A controller therefore samples the plant at t_k and the plant applies
   that very u[k] over [t_k, t_k+1): zero delay, as a digital controller with ZOH output sees it.
   Jacobi gathers every input from the outputs at t_k before any FMU steps: the plant then applies
   u[k−1], one step of delay;
3. the samples are stored in preallocated arrays and flushed to MCAP every ``flush_steps``.

Log times: a plant's outputs are logged at the time they refer to (state at t_k, read before its
step k); a sampled controller's outputs after its step k (u[k] holds over [t_k, t_k+1)). Inputs are
logged with the step whose interval they are applied over.

A run that fails (an FMU error, a non-finite or diverging value) stops at once, keeps its log up to
that step, and records the diagnosis in the log's ``result`` metadata.
"""

from __future__ import annotations

import json
import math
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__
from ..build import FMUS, build_all, fmu_path
from ..errors import ArmcosimError
from .controllers import controller_parameters
from .fmu_instance import FmuCallError, FmuInstance
from .human import Operator
from .local_instance import LocalInstance
from .mcaplog import McapLogWriter
from .scenario import Scenario
from .signals import state_value, table

DIVERGENCE_LIMIT = 1e4  # |value| of any logged plant signal beyond which the run is declared divergent


@dataclass
class RunResult:
    log_path: Path
    steps: int
    completed: bool
    diagnosis: str | None
    wall_seconds: float
    sim_seconds: float
    designs: dict = field(default_factory=dict)
    loop_seconds: float = math.nan  # the stepping loop alone (no FMU loading, no design)

    @property
    def real_time_factor(self) -> float:
        return self.sim_seconds / self.wall_seconds if self.wall_seconds > 0 else math.inf


@dataclass
class _Participant:
    name: str
    inst: FmuInstance
    sampled: bool
    out_port: object = None
    inj_port: object = None
    conn_port: object = None
    sources: list = field(default_factory=list)
    in_names: list = field(default_factory=list)


def run(scenario: Scenario, out_dir: str | Path, fmu_dir: str | Path = "fmus", progress=None,
        seed: int | None = None, parameters: dict | None = None, log_name: str | None = None,
        flush_steps: int = 1000, backend: str = "fmu") -> RunResult:
    """Run one scenario; ``parameters`` overrides FMU parameters as {"fmu.name": value}.

    ``backend`` 'fmu' loads the built FMUs through fmpy; 'local' drives the same slave classes in
    this process (the reference the FMU run must reproduce)."""
    if backend not in ("fmu", "local"):
        raise ArmcosimError(f"backend = {backend!r}: allowed values are 'fmu' and 'local'")
    seed = scenario.seed if seed is None else seed
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu_dir = Path(fmu_dir)
    if backend == "fmu":
        build_all(fmu_dir, only_stale=True, progress=lambda s: None)
    models = {s.model: fmu_path(fmu_dir, s) for s in FMUS}
    log_path = out_dir / (log_name or f"{scenario.name}.mcap")
    h, N = scenario.step, scenario.steps
    rng = np.random.default_rng(seed)
    overrides: dict[str, dict] = {}
    for key, value in (parameters or {}).items():
        fmu, var = key.split(".", 1)
        if fmu not in scenario.fmus:
            raise ArmcosimError(f"parameter override {key!r}: no FMU named {fmu!r}")
        overrides.setdefault(fmu, {})[var] = value

    # designs and parameters, before any FMU is loaded (a bad design fails here)
    starts, designs = {}, {}
    for name, entry in scenario.fmus.items():
        params = dict(entry.parameters)
        if entry.model == "ArmController":
            gains, design = controller_parameters(entry, scenario.path.parent)
            params = {**gains, **params}
            designs[name] = design
        params.update(overrides.get(name, {}))
        starts[name] = params

    writer = McapLogWriter(log_path)
    writer.add_metadata("run", {"scenario": scenario.name, "seed": seed, "step": h, "duration": scenario.duration,
                                "algorithm": scenario.algorithm, "armcosim": __version__,
                                "python": platform.python_version(), "numpy": np.__version__,
                                "parameters": json.dumps(parameters or {})})
    writer.add_attachment("scenario.toml", scenario.text.encode(), "application/toml")
    for name, design in designs.items():
        writer.add_attachment(f"design_{name}.json", json.dumps(design, indent=1).encode(), "application/json")

    participants: dict[str, _Participant] = {}
    t_wall = time.perf_counter()
    loop_seconds = math.nan
    completed, diagnosis, k = False, None, 0
    try:
        for name in scenario.order:
            entry = scenario.fmus[name]
            inst = FmuInstance(models[entry.model], name) if backend == "fmu" else LocalInstance(entry.model, name)
            inst.set_start(starts[name])
            participants[name] = _Participant(name, inst, entry.model == "ArmController")
        # inputs of each FMU: connections and injections
        inputs: dict[str, list[tuple[str, tuple]]] = {n: [] for n in participants}
        for c in scenario.connections:
            src, src_var = c.source.split(".")
            dst, dst_var = c.target.split(".")
            noise = (rng.standard_normal(N) * math.sqrt(c.noise_psd / h)) if c.noise_psd > 0 else None
            inputs[dst].append((dst_var, ("conn", src, src_var, c.gain, noise)))
        t_grid = np.arange(N) * h
        injected = {}
        for inj in scenario.injections:
            value, rate = table(inj.terms, t_grid, rng, h)
            state_terms = [t for t in inj.terms if t.depends_on]
            operator = Operator(inj.operator, h, rng) if inj.operator else None
            injected[inj.name] = {"value": value, "rate": rate, "state": state_terms, "on": inj.enabled,
                                  "operator": operator, "current": 0.0, "current_rate": 0.0}
            dst, dst_var = inj.target.split(".")
            inputs[dst].append((dst_var, ("inj", inj.name, "value")))
            if inj.rate_target:
                rdst, rvar = inj.rate_target.split(".")
                inputs[rdst].append((rvar, ("inj", inj.name, "rate")))
        for name, p in participants.items():
            names = [v for v, _ in inputs[name]]
            if len(set(names)) != len(names):
                raise ArmcosimError(f"{scenario.path}: an input of {name} is driven twice ({names})")
            # injected inputs are known at t_k before anything steps; connected ones follow the sweep
            injected_in = [(v, s) for v, s in inputs[name] if s[0] == "inj"]
            connected_in = [(v, s) for v, s in inputs[name] if s[0] == "conn"]
            p.inj_port = p.inst.port([v for v, _ in injected_in])
            p.conn_port = p.inst.port([v for v, _ in connected_in])
            p.sources = [s for _, s in injected_in + connected_in]
            p.in_names = [v for v, _ in injected_in + connected_in]
            p.out_port = p.inst.port(p.inst.real_outputs())
        for p in participants.values():
            p.inst.initialise(0.0, scenario.duration)
            p.inst.read(p.out_port)
        # logging buffers
        B = flush_steps
        buffers = {}
        for name, p in participants.items():
            fields = p.out_port.names + [n if n not in p.out_port.names else f"in_{n}" for n in p.in_names]
            writer.add_channel(f"/{name}", fields, f"armcosim/{scenario.fmus[name].model}")
            buffers[name] = np.zeros((B, len(fields)))
        for inj in scenario.injections:
            fields = ["value", "rate"] if inj.rate_target else ["value"]
            writer.add_channel(f"/{inj.name}", fields, "armcosim/Injection")
            buffers[inj.name] = np.zeros((B, len(fields)))
        order = [participants[n] for n in scenario.order]
        outputs_index = {(n, v): i for n, p in participants.items() for i, v in enumerate(p.out_port.names)}
        state_refs = sorted({t.depends_on for d in injected.values() for t in d["state"]}
                            | {d["operator"].source for d in injected.values() if d["operator"]})
        for ref in state_refs:
            if tuple(ref.split(".")) not in outputs_index:
                raise ArmcosimError(f"{scenario.path}: {ref!r} is not a Real output")
        # each participant: its connections (source values, index, gain, noise) and its log slices
        plans = []
        for p in order:
            conn = []
            for i, src in enumerate(p.sources[len(p.inj_port.names):]):
                _, sname, svar, gain, noise = src
                noise_list = noise.tolist() if noise is not None else [0.0] * N
                conn.append((i, participants[sname].out_port.values, outputs_index[(sname, svar)], gain, noise_list))
            nout, ninj = len(p.out_port.names), len(p.inj_port.names)
            plans.append((p, p.inst, conn, nout, nout + ninj, ninj > 0, p.sampled, buffers[p.name]))
        # each injected signal: where its value (and slope) goes, and how it is computed at step k
        inj_plans = []
        for inj in scenario.injections:
            d = injected[inj.name]
            tgt = participants[inj.target.split(".")[0]]
            tgt_i = tgt.inj_port.names.index(inj.target.split(".")[1])
            rate_tgt = rate_i = None
            if inj.rate_target:
                rate_tgt = participants[inj.rate_target.split(".")[0]].inj_port.values
                rate_i = participants[inj.rate_target.split(".")[0]].inj_port.names.index(inj.rate_target.split(".")[1])
            src = [(ref, participants[ref.split(".")[0]].out_port.values, outputs_index[tuple(ref.split("."))])
                   for ref in state_refs]
            dynamic = bool(d["state"]) or d["operator"] is not None
            inj_plans.append((d, src, dynamic, buffers[inj.name], tgt.inj_port.values, tgt_i, rate_tgt, rate_i,
                              d["value"].tolist(), d["rate"].tolist()))
        events = list(scenario.events)
        ev_i = 0
        jacobi = scenario.algorithm == "jacobi"
        row = done = 0

        def flush(rows: int) -> None:
            if rows:
                first = done - rows
                t_ns = np.round(np.arange(first, first + rows) * h * 1e9).astype(np.uint64)
                writer.write_block(t_ns, {f"/{n}": b[:rows] for n, b in buffers.items()})

        # a plant angle beyond the scenario's theta_bound, or any plant output beyond DIVERGENCE_LIMIT
        theta_bound = float(scenario.checks.get("theta_bound", DIVERGENCE_LIMIT))
        limits = {p.name: np.array([min(theta_bound, DIVERGENCE_LIMIT) if n.startswith("theta") else DIVERGENCE_LIMIT
                                    for n in p.out_port.names]) for p in order if not p.sampled}

        def divergence(rows: int) -> str | None:
            for p in order:
                if p.sampled:
                    continue
                block = buffers[p.name][:rows, :len(p.out_port.names)]
                bad = ~np.isfinite(block) | (np.abs(block) > limits[p.name])
                if bad.any():
                    r, c = np.argwhere(bad)[0]
                    t_bad = (k - rows + 1 + r) * h
                    return (f"t = {t_bad:.3f} s: {p.name}.{p.out_port.names[c]} = {block[r, c]:.4g} "
                            f"(diverged: beyond ±{limits[p.name][c]:g} or not finite)")
            return None

        t_loop = time.perf_counter()
        event_steps = [int(math.floor(ev.time / h + 1e-9)) for ev in events]
        for k in range(N):
            t = k * h
            while ev_i < len(events) and event_steps[ev_i] <= k:
                ev = events[ev_i]
                for key, value in ev.set.items():
                    fname, var = key.split(".")
                    participants[fname].inst.set_value(var, value)
                for n in ev.enable:
                    injected[n]["on"] = True
                for n in ev.disable:
                    injected[n]["on"] = False
                ev_i += 1
            for d, src, dynamic, buf, tgt, ti, rtgt, ri, values, rates in inj_plans:
                if d["on"]:
                    v = values[k]
                    if dynamic:
                        current = {ref: vals[si] for ref, vals, si in src}
                        if d["state"]:
                            v += state_value(d["state"], current, t)
                        if d["operator"] is not None:
                            v += d["operator"].torque(t, current[d["operator"].source])
                    r = rates[k]
                else:
                    v = r = 0.0
                tgt[ti] = v
                buf[row, 0] = v
                if rtgt is not None:
                    rtgt[ri] = r
                    buf[row, 1] = r
            for p, inst, _conn, nout, nlog, pre, sampled, buf in plans:
                if pre:  # injected inputs first, so a feedthrough output shows their value at t_k
                    inst.write(p.inj_port)
                    inst.read(p.out_port)
                    buf[row, nout:nlog] = p.inj_port.values
                if not sampled:  # a plant's outputs at t_k, before it steps
                    buf[row, :nout] = p.out_port.values
            if jacobi:
                for p, _inst, conn, *_ in plans:
                    vals = p.conn_port.values
                    for i, src_vals, si, gain, noise in conn:
                        vals[i] = src_vals[si] * gain + noise[k]
            for p, inst, conn, nout, nlog, pre, sampled, buf in plans:
                vals = p.conn_port.values
                if not jacobi:
                    for i, src_vals, si, gain, noise in conn:
                        vals[i] = src_vals[si] * gain + noise[k]
                inst.exchange(p.conn_port, p.out_port, t, h, read=sampled or not pre)
                if sampled:
                    buf[row, :nout] = p.out_port.values
                if conn:
                    buf[row, nlog:] = vals
            row += 1
            done = k + 1
            if row == B:
                problem = divergence(row)
                flush(row)
                row = 0
                if problem:
                    raise _Diverged(problem)
                if progress:
                    progress((k + 1) / N)
        problem = divergence(row) if row else None
        flush(row)
        row = 0
        if problem:
            raise _Diverged(problem)
        completed = True
        k = N
        loop_seconds = time.perf_counter() - t_loop
    except (_Diverged, FmuCallError) as exc:
        diagnosis = str(exc)
        flush(row) if "flush" in locals() else None
    except KeyboardInterrupt:
        diagnosis = f"interrupted at t = {k * h:.3f} s"
        flush(row) if "flush" in locals() else None
    finally:
        wall = time.perf_counter() - t_wall
        writer.add_metadata("result", {"completed": str(completed).lower(), "steps": str(k + (0 if completed else 1)),
                                       "diagnosis": diagnosis or "", "wall_seconds": f"{wall:.3f}"})
        writer.close()
        for p in participants.values():
            p.inst.close()
    return RunResult(log_path, k, completed, diagnosis, wall, k * h, designs, loop_seconds)


class _Diverged(RuntimeError):
    pass
