"""The co-simulation master: fixed-step Gauss-Seidel (default) or Jacobi over fmpy FMU instances.

Per communication step k (t_k = k·h):
1. events due at t_k are applied (set an FMU input, enable or disable an injected signal);
2. injected signals (human torque, disturbance, noise) are evaluated at t_k and written into the
   FMUs they drive, and those FMUs' outputs are read: a direct feedthrough such as the torque
   sensor then shows the torque of t_k;
3. Gauss-Seidel, in scenario order (controllers first): each FMU's connected inputs are gathered
   from the latest outputs of their sources (+ seeded noise on the connection), then it steps. A
   controller therefore samples the plant at t_k and the plant applies that very u[k] over
   [t_k, t_k+1): zero delay, as a digital controller with ZOH output sees it. Jacobi gathers every
   connected input before any FMU steps: the plant then applies u[k−1], one step of delay;
4. the samples are stored in preallocated arrays and flushed to MCAP every ``flush_steps``.

Log times: a plant's outputs are logged at the time they refer to (state at t_k, read before its
step k); a sampled controller's outputs after its step k (u[k] holds over [t_k, t_k+1)). Inputs are
logged with the step whose interval they are applied over.

A run that fails (an FMU error, a non-finite or diverging value) stops at once, keeps its log up to
that step, and records the diagnosis in the log's ``result`` metadata. The master keeps the
algorithm (here), the observers (the MCAP logger) and the manipulators (signals, noise) apart.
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
from .signals import state_terms, table

DIVERGENCE_LIMIT = 1e4  # |value| of any plant output beyond which the run is declared divergent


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


class Diverged(RuntimeError):
    """A plant output left its bound or became non-finite."""


@dataclass
class _Participant:
    """One FMU instance with its three ports: outputs, injected inputs, connected inputs."""

    name: str
    inst: FmuInstance | LocalInstance
    sampled: bool  # a digital controller: its outputs hold over the step they were computed in
    out_port: object = None
    inj_port: object = None
    conn_port: object = None
    connections: list = field(default_factory=list)  # (input index, source values, source index, gain, noise)
    buffer: np.ndarray | None = None


@dataclass
class _Injection:
    """An injected signal: tabulated time terms, state-dependent terms, an optional operator."""

    name: str
    values: list
    rates: list
    state_terms: list  # (StateTerm, values array, index) per term that reads a plant output
    operator: Operator | None
    on: bool
    target: np.ndarray  # the injected-input values array of the driven FMU
    index: int
    rate_target: np.ndarray | None
    rate_index: int
    operator_source: tuple | None  # (values array, index) of the output the operator sees
    buffer: np.ndarray | None = None
    logged: list = field(default_factory=list)  # values of the steps not yet flushed (appending is cheap)
    logged_rates: list = field(default_factory=list)


def _split(ref: str) -> tuple[str, str]:
    fmu, var = ref.split(".", 1)
    return fmu, var


def _start_values(scenario: Scenario, parameters: dict | None) -> tuple[dict, dict]:
    """FMU start values (designs synthesised first, so a bad design fails before anything loads)."""
    overrides: dict[str, dict] = {}
    for key, value in (parameters or {}).items():
        fmu, var = _split(key)
        if fmu not in scenario.fmus:
            raise ArmcosimError(f"parameter override {key!r}: no FMU named {fmu!r}")
        overrides.setdefault(fmu, {})[var] = value
    starts, designs = {}, {}
    for name, entry in scenario.fmus.items():
        params = dict(entry.parameters)
        if entry.model == "ArmController":
            gains, design = controller_parameters(entry, scenario.path.parent)
            params = {**gains, **params}
            designs[name] = design
        params.update(overrides.get(name, {}))
        starts[name] = params
    return starts, designs


def _open_log(path: Path, scenario: Scenario, seed: int, parameters: dict | None, designs: dict) -> McapLogWriter:
    writer = McapLogWriter(path)
    writer.add_metadata("run", {"scenario": scenario.name, "seed": seed, "step": scenario.step,
                                "duration": scenario.duration, "algorithm": scenario.algorithm,
                                "armcosim": __version__, "python": platform.python_version(),
                                "numpy": np.__version__, "parameters": json.dumps(parameters or {})})
    writer.add_attachment("scenario.toml", scenario.text.encode(), "application/toml")
    for name, design in designs.items():
        writer.add_attachment(f"design_{name}.json", json.dumps(design, indent=1).encode(), "application/json")
    return writer


class _Wiring:
    """Ports, connections, injections and log channels of one run, built once before stepping."""

    def __init__(self, scenario: Scenario, participants: dict[str, _Participant], rng, writer, rows: int):
        N, h = scenario.steps, scenario.step
        self.participants = participants
        self.order = [participants[n] for n in scenario.order]
        injected_in = {n: [] for n in participants}
        connected_in = {n: [] for n in participants}
        for c in scenario.connections:
            dst, var = _split(c.target)
            noise = (rng.standard_normal(N) * math.sqrt(c.noise_psd / h)).tolist() if c.noise_psd > 0 else [0.0] * N
            connected_in[dst].append((var, c, noise))
        tables = {}
        for inj in scenario.injections:
            tables[inj.name] = table(inj.terms, np.arange(N) * h, rng, h)
            injected_in[_split(inj.target)[0]].append(_split(inj.target)[1])
            if inj.rate_target:
                injected_in[_split(inj.rate_target)[0]].append(_split(inj.rate_target)[1])
        for name, p in participants.items():
            names = injected_in[name] + [v for v, _, _ in connected_in[name]]
            if len(set(names)) != len(names):
                raise ArmcosimError(f"{scenario.path}: an input of {name} is driven twice ({names})")
            p.inj_port = p.inst.port(injected_in[name])
            p.conn_port = p.inst.port([v for v, _, _ in connected_in[name]])
            p.out_port = p.inst.port(p.inst.real_outputs())
        self.index = {(n, v): i for n, p in participants.items() for i, v in enumerate(p.out_port.names)}
        for name, p in participants.items():
            p.connections = []
            for i, (_, c, noise) in enumerate(connected_in[name]):
                src, var = _split(c.source)
                if (src, var) not in self.index:
                    raise ArmcosimError(f"{scenario.path}: {c.source!r} is not a Real output")
                p.connections.append((i, participants[src].out_port.values, self.index[(src, var)], c.gain, noise))
            fields = p.out_port.names + [n if n not in p.out_port.names else f"in_{n}"
                                         for n in p.inj_port.names + p.conn_port.names]
            writer.add_channel(f"/{name}", fields, f"armcosim/{scenario.fmus[name].model}")
            p.buffer = np.zeros((rows, len(fields)))
        self.injections = []
        for inj in scenario.injections:
            terms = state_terms(inj.terms)
            operator = Operator(inj.operator, h, rng) if inj.operator else None
            refs = sorted({t.source for t in terms} | ({operator.source} if operator else set()))
            for ref in refs:
                if _split(ref) not in self.index:
                    raise ArmcosimError(f"{scenario.path}: {ref!r} is not a Real output")

            def reading(ref):
                return participants[_split(ref)[0]].out_port.values, self.index[_split(ref)]

            tgt = participants[_split(inj.target)[0]]
            rate_tgt, rate_index = None, -1
            if inj.rate_target:
                rp = participants[_split(inj.rate_target)[0]]
                rate_tgt, rate_index = rp.inj_port.values, rp.inj_port.names.index(_split(inj.rate_target)[1])
            value, rate = tables[inj.name]
            j = _Injection(inj.name, value.tolist(), rate.tolist(), [(t, *reading(t.source)) for t in terms],
                           operator, inj.enabled, tgt.inj_port.values, tgt.inj_port.names.index(_split(inj.target)[1]),
                           rate_tgt, rate_index, reading(operator.source) if operator else None)
            fields = ["value", "rate"] if inj.rate_target else ["value"]
            writer.add_channel(f"/{inj.name}", fields, "armcosim/Injection")
            j.buffer = np.zeros((rows, len(fields)))
            self.injections.append(j)
        self.by_name = {j.name: j for j in self.injections}
        bound = min(float(scenario.checks.get("theta_bound", DIVERGENCE_LIMIT)), DIVERGENCE_LIMIT)
        self.limits = {p.name: np.array([bound if n.startswith("theta") else DIVERGENCE_LIMIT
                                         for n in p.out_port.names]) for p in self.order if not p.sampled}

    def buffers(self) -> dict[str, np.ndarray]:
        return {**{f"/{p.name}": p.buffer for p in self.order}, **{f"/{j.name}": j.buffer for j in self.injections}}

    def divergence(self, rows: int, first_step: int, h: float) -> str | None:
        """The first plant output in the last ``rows`` samples that is non-finite or out of bounds."""
        for p in self.order:
            if p.sampled:
                continue
            block = p.buffer[:rows, :len(p.out_port.names)]
            bad = ~np.isfinite(block) | (np.abs(block) > self.limits[p.name])
            if bad.any():
                r, c = np.argwhere(bad)[0]
                return (f"t = {(first_step + r) * h:.3f} s: {p.name}.{p.out_port.names[c]} = {block[r, c]:.4g} "
                        f"(diverged: beyond ±{self.limits[p.name][c]:g} or not finite)")
        return None


class _Stepper:
    """The stepping loop; it keeps what it has done so that a failure still flushes every row."""

    def __init__(self, scenario: Scenario, wiring: _Wiring, writer: McapLogWriter, rows: int, progress):
        self.scenario, self.wiring, self.writer, self.rows, self.progress = scenario, wiring, writer, rows, progress
        self.done = 0  # completed steps
        self.row = 0  # completed steps not yet flushed

    def flush(self) -> None:
        rows, h = self.row, self.scenario.step
        for j in self.wiring.injections:
            if rows:
                j.buffer[:rows, 0] = j.logged[:rows]
                if j.rate_target is not None:
                    j.buffer[:rows, 1] = j.logged_rates[:rows]
            j.logged.clear()
            j.logged_rates.clear()
        if rows:
            first = self.done - rows
            t_ns = np.round(np.arange(first, first + rows) * h * 1e9).astype(np.uint64)
            self.writer.write_block(t_ns, {k: b[:rows] for k, b in self.wiring.buffers().items()})
            problem = self.wiring.divergence(rows, first, h)
            self.row = 0
            if problem:
                raise Diverged(problem)

    def _apply(self, event) -> None:
        for key, value in event.set.items():
            fmu, var = _split(key)
            self.wiring.participants[fmu].inst.set_value(var, value)
        for n in event.enable:
            self.wiring.by_name[n].on = True
        for n in event.disable:
            self.wiring.by_name[n].on = False

    def run(self) -> None:
        sc, w = self.scenario, self.wiring
        h, N, B = sc.step, sc.steps, self.rows
        events = list(sc.events)
        event_steps = [int(math.floor(ev.time / h + 1e-9)) for ev in events]
        ev_i = 0
        jacobi = sc.algorithm == "jacobi"
        plans = [(p, p.inst, p.connections, len(p.out_port.names), len(p.out_port.names) + len(p.inj_port.names),
                  len(p.inj_port.names) > 0, p.sampled, p.buffer, p.inj_port, p.conn_port, p.out_port)
                 for p in w.order]
        injections = [(j, j.values, j.rates, j.target, j.index, j.rate_target, j.rate_index, j.logged.append,
                       j.logged_rates.append) for j in w.injections]
        progress = self.progress
        if progress:
            progress(0.0)
        for k in range(N):
            t = k * h
            row = self.row
            while ev_i < len(events) and event_steps[ev_i] <= k:
                self._apply(events[ev_i])
                ev_i += 1
            for j, values, rates, target, index, rate_target, rate_index, log, log_rate in injections:
                if j.on:
                    v = values[k]
                    for term, vals, si in j.state_terms:
                        v += term.value(vals[si], t)
                    if j.operator is not None:
                        vals, si = j.operator_source
                        v += j.operator.torque(t, vals[si])
                    r = rates[k]
                else:
                    v = r = 0.0
                target[index] = v
                log(v)
                if rate_target is not None:
                    rate_target[rate_index] = r
                    log_rate(r)
            for _p, inst, _conn, nout, nlog, pre, sampled, buf, inj_port, _cp, out_port in plans:
                if pre:  # injected inputs first, so a feedthrough output shows their value at t_k
                    inst.write(inj_port)
                    inst.read(out_port)
                    buf[row, nout:nlog] = inj_port.values
                if not sampled:  # a plant's outputs at t_k, before it steps
                    buf[row, :nout] = out_port.values
            if jacobi:
                for _p, _inst, conn, *_rest, conn_port, _op in plans:
                    vals = conn_port.values
                    for i, src_vals, si, gain, noise in conn:
                        vals[i] = src_vals[si] * gain + noise[k]
            for _p, inst, conn, nout, nlog, pre, sampled, buf, _ip, conn_port, out_port in plans:
                vals = conn_port.values
                if not jacobi:
                    for i, src_vals, si, gain, noise in conn:
                        vals[i] = src_vals[si] * gain + noise[k]
                inst.exchange(conn_port, out_port, t, h, read=sampled or not pre)
                if sampled:
                    buf[row, :nout] = out_port.values
                if conn:
                    buf[row, nlog:] = vals
            self.row = row + 1
            self.done = k + 1
            if self.row == B:
                self.flush()
                if progress:
                    progress(self.done / N)
        self.flush()


def run(scenario: Scenario, out_dir: str | Path, fmu_dir: str | Path = "fmus", progress=None,
        seed: int | None = None, parameters: dict | None = None, log_name: str | None = None,
        flush_steps: int = 1000, backend: str = "fmu") -> RunResult:
    """Run one scenario; ``parameters`` overrides FMU parameters as {"fmu.name": value}.

    ``backend`` 'fmu' loads the built FMUs through fmpy; 'local' drives the same slave classes in
    this process (the reference the FMU run must reproduce)."""
    if backend not in ("fmu", "local"):
        raise ArmcosimError(f"backend = {backend!r}: allowed values are 'fmu' and 'local'")
    seed = scenario.seed if seed is None else seed
    out_dir, fmu_dir = Path(out_dir), Path(fmu_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if backend == "fmu":
        build_all(fmu_dir, only_stale=True, progress=lambda s: None)
    models = {s.model: fmu_path(fmu_dir, s) for s in FMUS}
    log_path = out_dir / (log_name or f"{scenario.name}.mcap")
    starts, designs = _start_values(scenario, parameters)
    writer = _open_log(log_path, scenario, seed, parameters, designs)
    participants: dict[str, _Participant] = {}
    stepper = None
    completed, diagnosis, loop_seconds = False, None, math.nan
    t_wall = time.perf_counter()
    try:
        for name in scenario.order:
            entry = scenario.fmus[name]
            inst = FmuInstance(models[entry.model], name) if backend == "fmu" else LocalInstance(entry.model, name)
            participants[name] = _Participant(name, inst, entry.model == "ArmController")
            inst.set_start(starts[name])
        wiring = _Wiring(scenario, participants, np.random.default_rng(seed), writer, flush_steps)
        for p in participants.values():
            p.inst.initialise(0.0, scenario.duration)
            p.inst.read(p.out_port)
        stepper = _Stepper(scenario, wiring, writer, flush_steps, progress)
        t_loop = time.perf_counter()
        stepper.run()
        loop_seconds = time.perf_counter() - t_loop
        completed = True
    except (Diverged, FmuCallError, KeyboardInterrupt) as exc:
        diagnosis = str(exc) if not isinstance(exc, KeyboardInterrupt) else "interrupted"
        if stepper is not None:
            try:
                stepper.flush()  # keep every completed step
            except Diverged as first:
                diagnosis = str(first)
    finally:
        done = stepper.done if stepper is not None else 0
        wall = time.perf_counter() - t_wall
        writer.add_metadata("result", {"completed": str(completed).lower(), "steps": str(done),
                                       "diagnosis": diagnosis or "", "wall_seconds": f"{wall:.3f}"})
        writer.close()
        for p in participants.values():
            p.inst.close()
    return RunResult(log_path, done, completed, diagnosis, wall, done * scenario.step, designs, loop_seconds)
