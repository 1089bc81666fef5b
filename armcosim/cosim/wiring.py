"""What a run connects, and where each signal lives: the FMU participants with their ports, the
connections, the injected signals and the frame, the run's sample memory, built once from a
scenario before the first step (the master's algorithm is in ``master.py``).

The frame has one row per step of a flush block and one column per logged signal; each
participant owns the columns [outputs | injected inputs | connected inputs], in the order of its
log channel, so an FMI call can read or write a whole group at a row's address.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..errors import ArmcosimError
from ..mcaplog import FieldInfo, field_metadata
from ..scenario import Scenario, split_ref
from ..scenario.operator import Operator
from ..scenario.signals import state_terms
from .instance import Instance, Port
from .manipulators import InjectedSignal, Realisation

DISCRETE = ("Boolean", "Integer")
DIVERGENCE_LIMIT = 1e4  # |value| of any plant output beyond which the run is declared divergent


@dataclass
class Participant:
    """One FMU instance, its ports, and its columns in the frame:
    [outputs | injected before the read | injected with the sweep | connected].

    A plant's injected inputs are written before its outputs are read at t_k (the torque sensor's
    feedthrough then shows τ(t_k)); a state-dependent signal into an input that no output follows
    is written with the sweep instead, after the read, so it sees the plant at t_k at no extra call.
    A sampled participant gets all its inputs in the sweep."""

    name: str
    inst: Instance
    sampled: bool  # a digital controller: its outputs hold over the step they were computed in
    out_port: Port | None = None
    pre_port: Port | None = None  # injected, written before the outputs are read
    late_port: Port | None = None  # injected, written with the sweep
    conn_port: Port | None = None
    sweep_port: Port | None = None  # what the sweep writes before doStep
    col: int = 0  # its first column in the frame
    fields: list = field(default_factory=list)  # its Real columns' names
    connections: list = field(default_factory=list)  # of Link
    discrete_in: list = field(default_factory=list)  # Integer / Boolean inputs the master sets (events, links)
    discrete_out: list = field(default_factory=list)  # its Integer / Boolean outputs
    dcol: int = 0  # its first column in the discrete frame: [discrete_in | discrete_out]

    @property
    def out_col(self) -> int:
        """The frame column of its first output."""
        return self.col

    @property
    def pre_col(self) -> int:
        """The frame column of its first input written before the sweep (injected signals)."""
        return self.col + len(self.out_port.names)

    @property
    def conn_col(self) -> int:
        """The frame column of its first connected input."""
        return self.pre_col + len(self.pre_port.names) + len(self.late_port.names)

    @property
    def sweep_col(self) -> int:
        """The frame column of its first input written in the sweep."""
        return self.pre_col if self.sampled else self.pre_col + len(self.pre_port.names)

    def input_col(self, var: str) -> int:
        """The frame column of one of its inputs, by name."""
        names = self.pre_port.names + self.late_port.names + self.conn_port.names
        return self.pre_col + names.index(var)


class Link(NamedTuple):
    """A connection as the loop applies it: row[dst] = (this row or the previous)[src] · gain + noise[k]."""

    dst: int  # the input's column
    this_step: bool  # the source's value of this step (a plant read, an earlier controller), else the last
    src: int  # the source output's column
    gain: float
    noise: list  # per row of the block (refilled each block)


class DiscreteLink(NamedTuple):
    """A Boolean or Integer connection: set by value when it changes, not through the frame."""

    source: tuple  # (participant name, variable)
    target: object  # the receiving Instance
    variable: str


class Wiring:
    """Ports, connections, injections, the frame and the log channels of one run, built once.

    The frame is the run's sample memory: one row per step of a flush block, one column per logged
    signal. The FMUs' calls read and write its rows directly (fmi2GetReal writes the outputs into
    the row that is logged), so the step loop copies nothing. Row −1 (the block's last row) holds
    the previous step, and before the first step the initial outputs."""

    @staticmethod
    def _discrete_links(scenario: Scenario, participants: dict[str, Participant]) -> dict[str, list[DiscreteLink]]:
        """The connections into Integer or Boolean inputs, by receiver: each takes an output of its own
        type as it is (no gain, no noise), or the scenario is refused in one line."""
        links: dict[str, list[DiscreteLink]] = {n: [] for n in participants}
        for c in scenario.connections:
            dst, var = split_ref(c.target)
            kind = participants[dst].inst.value_type(var)
            if kind not in DISCRETE:
                continue
            src, src_var = split_ref(c.source)
            if participants[src].inst.value_type(src_var) != kind or c.noise_psd > 0 or c.gain != 1.0:
                raise ArmcosimError(f"{scenario.path}: {c.source} -> {c.target}: a {kind} input takes an output "
                                    "of its own type, with no gain and no noise")
            links[dst].append(DiscreteLink((src, src_var), participants[dst].inst, var))
        return links

    def __init__(self, scenario: Scenario, participants: dict[str, Participant], rng, writer, rows: int):
        h = scenario.step
        self.participants = participants
        self.order = [participants[n] for n in scenario.order]
        injected_in = {n: [] for n in participants}
        connected_in = {n: [] for n in participants}
        self.realisation = Realisation(scenario, rng)  # drawn block by block (see _Stepper._tabulate)
        self.rows = rows
        self.discrete = self._discrete_links(scenario, participants)  # by receiver
        for i, c in enumerate(scenario.connections):
            dst, var = split_ref(c.target)
            if participants[dst].inst.value_type(var) not in DISCRETE:
                connected_in[dst].append((var, c, i, [0.0] * rows))  # the noise of the block's rows
        late_in = {n: [] for n in participants}
        late = {}  # injection name -> written with the sweep
        for inj in scenario.injections:
            tgt, var = split_ref(inj.target)
            target = participants[tgt]
            feedthrough = target.inst.feedthrough()
            dynamic = bool(state_terms(inj.terms)) or inj.operator is not None
            late[inj.name] = dynamic and (target.sampled or (feedthrough is not None and var not in feedthrough))
            (late_in if late[inj.name] else injected_in)[tgt].append(var)
            if inj.rate_target:
                injected_in[split_ref(inj.rate_target)[0]].append(split_ref(inj.rate_target)[1])
        col = dcol = 0
        discrete_set = {split_ref(key) for ev in scenario.events for key in ev.set}
        for name, p in participants.items():
            names = injected_in[name] + late_in[name] + [v for v, _, _, _ in connected_in[name]]
            if len(set(names)) != len(names):
                raise ArmcosimError(f"{scenario.path}: an input of {name} is driven twice ({names})")
            for var in names:
                if p.inst.causality(var) != "input":
                    raise ArmcosimError(f"{scenario.path}: {name}.{var} is driven but is not an input "
                                        f"(causality {p.inst.causality(var)})")
            p.out_port = p.inst.port(p.inst.real_outputs())
            p.pre_port = p.inst.port(injected_in[name])
            p.late_port = p.inst.port(late_in[name])
            p.conn_port = p.inst.port([v for v, _, _, _ in connected_in[name]])
            p.sweep_port = p.inst.port(names if p.sampled else late_in[name] + p.conn_port.names)
            p.col = col
            p.fields = p.out_port.names + [n if n not in p.out_port.names else f"in_{n}" for n in names]
            col += len(p.fields)
            p.discrete_in = sorted({v for f, v in discrete_set if f == name and p.inst.value_type(v) in DISCRETE} |
                                   {link.variable for link in self.discrete[name]})
            p.discrete_out = p.inst.discrete_outputs()
            p.dcol = dcol
            dcol += len(p.discrete_in) + len(p.discrete_out)
            described = [(f, v, "output" if f in p.out_port.names else "input")
                         for f, v in zip(p.fields, p.out_port.names + names, strict=True)]
            described += [(v, v, "input") for v in p.discrete_in] + [(v, v, "output") for v in p.discrete_out]
            writer.add_channel(f"/{name}", [f for f, _, _ in described], f"armcosim/{scenario.fmus[name].model}",
                               field_metadata({f: FieldInfo(c, p.inst.unit(v), v) for f, v, c in described}))
        self.width = col
        # the discrete outputs someone reads, by the participant that makes them
        self.published: dict[str, list[str]] = {n: [] for n in participants}
        for links in self.discrete.values():
            for (src, var), _, _ in links:
                if var not in self.published[src]:
                    self.published[src].append(var)
        self.column = {(n, v): p.col + i for n, p in participants.items() for i, v in enumerate(p.out_port.names)}
        position = {p.name: i for i, p in enumerate(self.order)}
        jacobi = scenario.algorithm.startswith("jacobi")
        self.noise_buffers: list[tuple[int, list]] = []  # (connection index, its block's noise)
        for name, p in participants.items():
            p.connections = []
            for i, (_, c, index, noise) in enumerate(connected_in[name]):
                if c.noise_psd > 0:
                    self.noise_buffers.append((index, noise))
                src, var = split_ref(c.source)
                if (src, var) not in self.column:
                    raise ArmcosimError(f"{scenario.path}: {c.source!r} is not a Real output")
                source = participants[src]
                # a plant is read at the start of the step; a controller's outputs of this step
                # exist only once it has stepped, i.e. if it comes earlier in a Gauss-Seidel sweep
                this_step = not source.sampled or (not jacobi and position[src] < position[name])
                p.connections.append(Link(p.conn_col + i, this_step, self.column[(src, var)], c.gain, noise))
        # Gauss-Seidel: a plant whose feedthrough input an earlier sampled participant drives is read
        # again right after that one's step, so that later readers see the output of t_k
        self.refresh: dict[str, list[Participant]] = {n: [] for n in participants}
        for name, p in participants.items():
            through = p.inst.feedthrough() if not p.sampled else set()
            for _, c, _, _ in connected_in[name]:
                src = split_ref(c.source)[0]
                fed = through is None or split_ref(c.target)[1] in through
                if fed and participants[src].sampled and position[src] < position[name] and \
                        p not in self.refresh[src]:
                    self.refresh[src].append(p)
        self.injections: list[InjectedSignal] = []
        for inj in scenario.injections:
            terms = state_terms(inj.terms)
            operator = Operator(inj.operator, h, rng) if inj.operator else None
            refs = sorted({t.source for t in terms} | ({operator.source} if operator else set()))
            for ref in refs:
                if split_ref(ref) not in self.column:
                    raise ArmcosimError(f"{scenario.path}: {ref!r} is not a Real output")
            tgt, var = split_ref(inj.target)
            target = participants[tgt]
            rate_col = -1
            if inj.rate_target:
                rp, rvar = split_ref(inj.rate_target)
                rate_col = participants[rp].input_col(rvar)
            def now(ref: str) -> bool:  # a plant's outputs at t_k can be read before its inputs are written
                return not participants[split_ref(ref)[0]].sampled

            j = InjectedSignal(inj.name, [False] * rows, [0.0] * rows, np.zeros(rows) if inj.rate_target else None,
                               [(t, self.column[split_ref(t.source)], now(t.source)) for t in terms], operator,
                               self.column[split_ref(operator.source)] if operator else -1,
                               operator is not None and now(operator.source), late[inj.name],
                               [] if late[inj.name] else sorted({split_ref(ref)[0] for ref in refs if now(ref)}),
                               target.input_col(var), rate_col)
            injected = {"value": FieldInfo("injected", target.inst.unit(var), inj.target)}
            if inj.rate_target:
                injected["rate"] = FieldInfo("injected", participants[rp].inst.unit(rvar), inj.rate_target)
            writer.add_channel(f"/{inj.name}", list(injected), "armcosim/Injection", field_metadata(injected))
            self.injections.append(j)
        self.frame = np.zeros((rows, self.width))
        # the Integer and Boolean values, as FMI holds them (int32), logged beside the Real ones
        self.discrete_frame = np.zeros((rows, dcol), dtype=np.int32)
        bound = min(float(scenario.checks.get("theta_bound", DIVERGENCE_LIMIT)), DIVERGENCE_LIMIT)
        # an angle is what its FMU declares in rad (the 2-DOF plant's theta1 and theta2 alike)
        self.limits = {p.name: np.array([bound if p.inst.unit(n) == "rad" else DIVERGENCE_LIMIT
                                         for n in p.out_port.names]) for p in self.order if not p.sampled}

    def blocks(self, rows: int, start: int = 0) -> dict[str, np.ndarray]:
        """Rows [start, rows) of every log channel (the first ``rows`` by default)."""
        f, d = self.frame[start:rows], self.discrete_frame[start:rows]
        out = {}
        for p in self.order:
            n = len(p.discrete_in) + len(p.discrete_out)
            real = f[:, p.col:p.col + len(p.fields)]
            out[f"/{p.name}"] = np.column_stack([real, d[:, p.dcol:p.dcol + n]]) if n else real
        for j in self.injections:
            out[f"/{j.name}"] = f[:, [j.col, j.rate_col]] if j.rate_col >= 0 else f[:, j.col:j.col + 1]
        return out

    def divergence(self, rows: int, first_step: int, h: float) -> tuple[int, str] | None:
        """(row, message) of the first plant output in the first ``rows`` rows that is non-finite
        or out of bounds, or None."""
        for p in self.order:
            if p.sampled:
                continue
            names = p.out_port.names
            block = self.frame[:rows, p.out_col:p.out_col + len(names)]
            bad = ~np.isfinite(block) | (np.abs(block) > self.limits[p.name])
            if bad.any():
                r, c = np.argwhere(bad)[0]
                return int(r), (f"t = {(first_step + r) * h:.3f} s: {p.name}.{names[c]} = {block[r, c]:.4g} "
                                f"(diverged: beyond ±{self.limits[p.name][c]:g} or not finite)")
        return None
