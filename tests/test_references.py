"""Each FMU folder, the Reference-FMUs way: its README lists every variable, and its reference
output is what the built FMU gives today (replayed through fmpy's own simulate_fmu)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from fmpy import read_model_description

from armcosim.build import FMUS, fmu_path
from armcosim.cli import main
from armcosim.fmus.reference import HERE, read_csv, simulate, to_csv

MODELS = [s.model for s in FMUS]


@pytest.mark.parametrize("model", MODELS)
def test_the_built_fmu_reproduces_its_reference_output(fmu_dir, model):
    spec = next(s for s in FMUS if s.model == model)
    got = simulate(model, fmu_path(fmu_dir, spec))
    ref = read_csv(HERE / model / "reference.csv")
    assert got.dtype.names == ref.dtype.names and got.size == ref.size == 201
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
