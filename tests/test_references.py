"""Each FMU folder, the Reference-FMUs way: its README lists every variable, and its reference
output is what the built FMU gives today (replayed through fmpy's own simulate_fmu)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from fmpy import read_model_description

from armcosim.builder.pythonfmu import FMUS, fmu_path
from armcosim.cli import main
from armcosim.fmus.reference import HERE, STANDARD_RUNS, read_csv, simulate, to_csv

MODELS = [s.model for s in FMUS]


@pytest.mark.parametrize("model", MODELS)
def test_the_built_fmu_reproduces_its_reference_output(fmu_dir, model):
    spec = next(s for s in FMUS if s.model == model)
    got = simulate(model, fmu_path(fmu_dir, spec))
    ref = read_csv(HERE / model / "reference.csv")
    rows = round(2.0 / STANDARD_RUNS[model].interval) + 1
    assert got.dtype.names == ref.dtype.names and got.size == ref.size == rows
    for name in ref.dtype.names:
        scale = max(1.0, float(np.max(np.abs(ref[name]))))
        assert np.max(np.abs(got[name] - ref[name])) <= 1e-12 * scale, name
    assert np.ptp(ref[ref.dtype.names[1]]) > 0  # the standard run moves something


# another CPU, or numpy's generic kernels, changes the last bits of the controller's design
# arithmetic (its discretisation runs through numpy's matrix kernels), and 200 samples carry them
# on: its u came out 3e-15 relative off on an AMD EPYC and 9e-14 under OPENBLAS_CORETYPE=Prescott
# (400 ulps). The committed files are compared as numbers, each column within this relative
# tolerance of its largest value, as the FMUs' own replay above is
RELATIVE = 1e-12


def test_the_reference_command_writes_the_committed_files(fmu_dir, tmp_path):
    assert main(["reference", "--fmus", str(fmu_dir), "--dest", str(tmp_path)]) == 0
    for model in MODELS:
        assert (tmp_path / model / "reference.opt").read_text() == (HERE / model / "reference.opt").read_text()
        for name in ("input.csv", "reference.csv"):
            got, ref = read_csv(tmp_path / model / name), read_csv(HERE / model / name)
            assert got.dtype.names == ref.dtype.names and got.size == ref.size, f"{model}/{name}"
            assert np.array_equal(got["time"], ref["time"]), f"{model}/{name}: time"
            for column in ref.dtype.names[1:]:
                scale = max(1.0, float(np.max(np.abs(ref[column]))))
                tolerance = RELATIVE * scale
                assert np.max(np.abs(got[column] - ref[column])) <= tolerance, f"{model}/{name}: {column}"


def test_csv_values_round_trip_exactly():
    table = np.array([(0.1, 1 / 3, True)], dtype=[("time", float), ("x", float), ("on", bool)])
    assert to_csv(table) == "time,x,on\n0.1,0.3333333333333333,1\n"


def _options(path) -> dict[str, float]:
    """An FMI Cross-Check ``*_ref.opt`` file: 'Name, value' per line."""
    return {k.strip(): float(v) for k, v in (line.split(",", 1) for line in path.read_text().splitlines() if line)}


@pytest.mark.parametrize("kind", ["python", "native"])
@pytest.mark.parametrize("model", MODELS)
def test_a_tool_replays_the_standard_run_from_the_files_alone(fmu_dir, natives, model, kind):
    """What another tool has: the FMU, input.csv and reference.opt, nothing of armcosim. fmpy's
    simulate_fmu with those (and no start value) gives reference.csv: the standard runs use the
    FMUs' defaults (ArmSignal and ArmOperator needed start values only this module knew)."""
    from fmpy import simulate_fmu
    from fmpy.util import read_csv as fmpy_read_csv

    from armcosim.builder.pythonfmu import fmu_file

    folder = HERE / model
    opt = _options(folder / "reference.opt")
    assert set(opt) == {"StartTime", "StopTime", "StepSize", "RelTol"}
    ref = read_csv(folder / "reference.csv")
    got = simulate_fmu(str(fmu_file(fmu_dir, model, kind)), start_time=opt["StartTime"], stop_time=opt["StopTime"],
                       output_interval=opt["StepSize"], input=fmpy_read_csv(str(folder / "input.csv")),
                       output=list(ref.dtype.names[1:]))
    tolerance = 1e-12 if kind == "python" else 1e-9
    assert got.size == ref.size and np.array_equal(got["time"], ref["time"])
    for name in ref.dtype.names[1:]:
        scale = max(1.0, float(np.max(np.abs(ref[name]))))
        assert np.max(np.abs(got[name] - ref[name])) <= tolerance * scale, name


@pytest.mark.parametrize("model", MODELS)
def test_the_readme_lists_every_variable_with_its_unit_and_causality(fmu_dir, model):
    spec = next(s for s in FMUS if s.model == model)
    text = (HERE / model / "README.md").read_text(encoding="utf-8")
    rows = {m.group(1): m.group(0) for m in re.finditer(r"^\| `([^`]+)` \|.*$", text, re.M)}
    for v in read_model_description(str(fmu_path(fmu_dir, spec))).modelVariables:
        name = re.sub(r"\[\d+,\d+\]$", "[i,j]", re.sub(r"\[\d+\]$", "[i]", v.name))
        assert name in rows, f"{model}: {v.name} is not in its README"
        cells = [c.strip() for c in rows[name].strip("|").split("|")]
        assert cells[1:4] == [v.causality, v.type, v.unit or ""], f"{model}: {v.name}"
