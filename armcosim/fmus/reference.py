"""The reference output of each FMU, in the Reference-FMUs way: a short standard run of the FMU
alone, with its inputs in ``input.csv`` and its outputs in ``reference.csv`` beside its slave.

The run uses fmpy's own ``simulate_fmu`` (not armcosim's master) with the FMU's default
parameters only, for 2 s; it steps and records every 10 ms (simulate_fmu's communication step is
its output interval; a plant cuts a step into RK4 steps of at most 1 ms, a controller samples at
its own 1 ms), the operator every 1 ms (its default sample period). ``reference.opt`` says so in
the FMI Cross-Check format (StartTime, StopTime, StepSize, RelTol), so another FMI tool replays
``input.csv`` from the files alone and compares with ``reference.csv``. The tests rerun it on
freshly built FMUs, from those files only, and compare to 1e-12.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..filesystem.writes import write_text
from .registry import models

HERE = Path(__file__).resolve().parent
STEP, STOP, OUTPUT_INTERVAL = 1e-3, 2.0, 0.01  # STEP: simulate_fmu's solver step (ME only)


@dataclass(frozen=True)
class StandardRun:
    """A model's standard run: each input rises linearly from its value at 0 to its value at STOP
    (an input table of two rows, which every tool interpolates the same way); the inputs not named
    keep their start values."""

    model: str
    inputs: dict  # name -> (value at 0, value at STOP)
    interval: float = OUTPUT_INTERVAL  # s: communication step and output interval

    def options(self) -> str:
        """``reference.opt``, the FMI Cross-Check format: what a tool needs to replay the run."""
        return (f"StartTime, 0.0\nStopTime,  {STOP!r}\nStepSize,  {self.interval!r}\nRelTol,    0.0001\n")

    def input_table(self, fmu: Path) -> np.ndarray:
        """Every input of the FMU (so that no tool has to guess one): the named ones as given, the
        others at their start values."""
        from fmpy import read_model_description

        inputs = [v for v in read_model_description(str(fmu)).modelVariables if v.causality == "input"]
        unknown = sorted(set(self.inputs) - {v.name for v in inputs})
        if unknown:
            raise ValueError(f"{self.model}: no input named {', '.join(unknown)}")
        table = np.zeros(2, dtype=[("time", np.float64)] +
                         [(v.name, np.bool_ if v.type == "Boolean" else np.float64) for v in inputs])
        table["time"] = (0.0, STOP)
        for v in inputs:
            start = v.start in ("true", "1", True) if v.type == "Boolean" else float(v.start or 0.0)
            table[v.name] = self.inputs.get(v.name, (start, start))
        return table


# each model's standard run, as its folder's model.toml declares it
STANDARD_RUNS = {m.name: StandardRun(m.name, dict(m.standard_inputs), m.interval) for m in models()}


def real_outputs(fmu: Path) -> list[str]:
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    return [v.name for v in md.modelVariables if v.causality == "output" and v.type in ("Real", "Float64")]


def simulate(model: str, fmu: Path) -> np.ndarray:
    """The standard run of one FMU through fmpy's simulate_fmu: time and every Real output."""
    from fmpy import simulate_fmu

    # no logger= here: fmpy keeps the one it is given in a process-wide proxy that outlives the
    # call, so every later FMU on fmpy's default callbacks would call a freed function (a segfault)
    run = STANDARD_RUNS[model]
    return simulate_fmu(str(fmu), start_time=0.0, stop_time=STOP, step_size=STEP, output_interval=run.interval,
                        input=run.input_table(fmu), output=real_outputs(fmu))


def to_csv(table: np.ndarray) -> str:
    """Every value in round-trip precision (17 significant digits): 1e-12 comparisons mean something."""
    names = table.dtype.names
    lines = [",".join(names)]
    lines += [",".join(repr(float(row[n])) if table.dtype[n] != np.bool_ else str(int(row[n])) for n in names)
              for row in table]
    return "\n".join(lines) + "\n"


def read_csv(path: Path) -> np.ndarray:
    return np.genfromtxt(path, delimiter=",", names=True)


def write_references(fmus: dict[str, Path], dest: Path) -> list[Path]:
    """Write ``<dest>/<Model>/input.csv``, ``reference.csv`` and ``reference.opt`` of each model from
    its FMU (``fmus``: model -> the FMU file, the pythonfmu kind for the committed references)."""
    written = []
    for model, fmu in fmus.items():
        folder = Path(dest) / model
        folder.mkdir(parents=True, exist_ok=True)
        run = STANDARD_RUNS[model]
        for name, table in (("input.csv", run.input_table(fmu)), ("reference.csv", simulate(model, fmu))):
            write_text(folder / name, to_csv(table))
            written.append(folder / name)
        written.append(write_text(folder / "reference.opt", STANDARD_RUNS[model].options()))
    return written
