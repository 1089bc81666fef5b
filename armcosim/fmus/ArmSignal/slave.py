"""A signal source FMU: one of a scenario's injected signals, a connection's noise or an event's
switching, as an FMU, so an SSP archive carries what drives the scenario (pythonfmu).

It plays a column of the signal table in its resources (``resources/signals.bin``, written by
``armcosim ssp``: the master's own tabulation, seeded noise and event switching included) and adds
what depends on the loop:

    value = on · (table[column] + a · g(x)) + link_gain · link_in,    g = sin or identity

with the state term a · g(x) only for ``state_start <= t < state_stop``. It is a sampled source,
like the controller: after doStep(t, h) its outputs hold the values for [t, t + h), computed from
the inputs as they were set before the step. Before its first step it shows the table's values at
the start time, without the inputs' terms: its inputs are first sampled by its first step, so
whether a master hands values on during initialisation (libcosim does, ecos and armcosim do not)
changes nothing. ``rate`` plays ``rate_column`` (a first-order hold's slope), ``flag`` the Boolean of
``flag_column`` (an event's ``set`` of a Boolean input, such as the regulator switch).
"""

from __future__ import annotations

import math
from pathlib import Path

from pythonfmu import Boolean, Fmi2Causality, Integer
from pythonfmu.enums import Fmi2Initial, Fmi2Variability

from armcosim.runtime import signal_table
from armcosim.runtime.fmi_base import GuardedSlave

PAR, OUT = Fmi2Causality.parameter, Fmi2Causality.output
COLUMNS = ("column", "rate_column", "on_column", "flag_column")
STATE_STOP = 1e300  # "never stops" (FMI start values are finite numbers)


class ArmSignal(GuardedSlave):
    """The signal FMU's slave: a scenario's tabulated signal, noise, switching and state term, played back."""
    author = "armcosim"
    description = "A scenario's injected signal, connection noise or event switching, played from its table"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.columns = dict.fromkeys(COLUMNS, -1)
        self.state = {"state_amplitude": 0.0, "state_start": 0.0, "state_stop": STATE_STOP, "link_gain": 1.0}
        self.state_sine = False
        self.table = None
        self.step_of_table = 1.0
        self.start_time = 0.0
        self.out = [0.0, 0.0]
        self.flag = False
        for name, desc in (("column", "table column of the value (-1: none)"),
                           ("rate_column", "table column of the rate (-1: none)"),
                           ("on_column", "table column that switches the signal on (1) and off (0); -1: always on"),
                           ("flag_column", "table column of the Boolean output (-1: none)")):
            self.register_variable(Integer(name, causality=PAR, variability=Fmi2Variability.fixed, description=desc,
                                           start=-1, getter=lambda n=name: self.columns[n],
                                           setter=lambda v, n=name: self._set_column(n, v)))
        # the signal's variables have no unit: theirs is that of what they drive (a torque, an angle)
        for name, unit, desc in (("state_amplitude", "", "amplitude a of the state term a · g(x)"),
                                 ("state_start", "s", "the state term acts from this time"),
                                 ("state_stop", "s", "the state term acts until this time (1e300: never stops)"),
                                 ("link_gain", "1", "gain of link_in in the value (a connection's noise; 1: as is)")):
            self.add_real(name, unit, PAR, desc, getter=lambda n=name: self.state[n],
                          setter=lambda v, n=name: self._set_state(n, v))
        self.register_variable(Boolean("state_sine", causality=PAR, variability=Fmi2Variability.fixed,
                                       description="true: g = sin (sin_of); false: g(x) = x (gain_of)",
                                       getter=lambda: self.state_sine,
                                       setter=lambda v: setattr(self, "state_sine", bool(v))))
        self.add_input("x", "", "the output the state term reads (for example plant.theta)")
        self.add_input("link_in", "", "the connection's source, when the signal is its noise")
        self.add_real("value", "", OUT, "the signal (in the unit of what it drives)", getter=lambda: self.out[0])
        self.add_real("rate", "", OUT, "its time derivative (rate_column)", getter=lambda: self.out[1])
        self.register_variable(Boolean("flag", causality=OUT, variability=Fmi2Variability.discrete,
                                       initial=Fmi2Initial.exact, description="the Boolean of flag_column",
                                       getter=lambda: self.flag))

    output_order = ("value", "rate")
    output_dependencies: dict = {}  # a sampled source: its outputs change only in doStep

    def output_list(self) -> list:
        """The Real outputs, value and rate (the Boolean flag is read apart)."""
        return self.out

    def _set_column(self, name: str, v) -> None:
        if self.guard_parameter(name, int(v)):
            self.columns[name] = int(v)

    def _set_state(self, name: str, v: float) -> None:
        if self.guard_parameter(name, float(v)):
            self.state[name] = float(v)

    def setup_experiment(self, start_time, stop_time, tolerance):
        """Keep the start time: the signal's rows are at start + k h."""
        super().setup_experiment(start_time, stop_time, tolerance)
        self.start_time = float(start_time)

    def initialise(self) -> None:
        """Load the table from the FMU's resources when a parameter names a column, check those
        columns, and sample the first row."""
        used = {n: c for n, c in self.columns.items() if c != -1}
        if used:
            path = Path(self.resources or "") / signal_table.FILE_NAME
            try:
                self.table, self.step_of_table = signal_table.decode(path.read_bytes())
            except OSError as exc:
                raise ValueError(f"{', '.join(used)} name a table column, but the FMU has no signal table "
                                 f"({path}: {exc.strerror})") from None
            for name, c in used.items():
                if not 0 <= c < self.table.shape[1]:
                    raise ValueError(f"{name} = {c}: allowed range is -1..{self.table.shape[1] - 1} "
                                     f"(the table has {self.table.shape[1]} columns)")
        self._sample(self.start_time, inputs=False)

    def _sample(self, t: float, inputs: bool = True) -> None:
        c, s = self.columns, self.state
        row = None
        if self.table is not None:
            k = signal_table.row_index(t, self.step_of_table)
            if not 0 <= k < self.table.shape[0]:
                raise ValueError(f"t = {t:.6f} s is beyond the signal table ({self.table.shape[0]} rows of "
                                 f"{self.step_of_table:g} s)")
            row = self.table[k]
            t = k * self.step_of_table  # the row's time: k·h exactly, however the host adds up time
        on = row[c["on_column"]] != 0.0 if c["on_column"] >= 0 else True
        value = 0.0
        if on:
            value = float(row[c["column"]]) if c["column"] >= 0 else 0.0
            if inputs and s["state_amplitude"] != 0.0 and s["state_start"] <= t < s["state_stop"]:
                x = self.inp["x"]
                value += s["state_amplitude"] * (math.sin(x) if self.state_sine else x)
        if inputs and s["link_gain"] != 0.0:
            value = self.inp["link_in"] * s["link_gain"] + value
        rate = float(row[c["rate_column"]]) if c["rate_column"] >= 0 and on else 0.0
        self.flag = bool(row[c["flag_column"]] != 0.0) if c["flag_column"] >= 0 else False
        if not math.isfinite(value):
            raise ValueError(f"t = {t:.6f} s: the value is not finite (x = {self.inp['x']}, "
                             f"link_in = {self.inp['link_in']})")
        self.out = [value, rate]

    def step(self, current_time: float, step_size: float) -> bool:
        """Play the row of this step (its own clock) and the state term on the input x."""
        for name in ("x", "link_in"):
            if not math.isfinite(self.inp[name]):
                return self.fail(f"t = {current_time:.6f} s: non-finite input {name} = {self.inp[name]}")
        self._sample(current_time)
        return True
