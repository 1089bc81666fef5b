"""The README's table of the FMI tools the FMUs and archives were run in, made from the tests.

Each row names the test that runs the tool, and its bound is the one that test asserts (imported
from it where the test keeps it as a constant), so the table cannot promise what no test checks.
``tests/test_interop_table.py`` fails when the README's table is not this one;
``python tests/interop_table.py`` prints it.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import NamedTuple

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


class Row(NamedTuple):
    tool: str
    runs: str
    difference: str
    command: str
    test: str  # file::function


def _bound(x: float) -> str:
    """1e-09 as the README writes it: 1e−9."""
    mantissa, exponent = f"{x:.0e}".split("e")
    return f"{mantissa}e−{int(exponent[1:])}" if exponent.startswith("-") else f"{x:g}"


def rows() -> list[Row]:
    from test_omsimulator import ARCHIVES, EVERY
    from test_ssp_masters import SCENARIOS, TOLERANCE

    from armcosim.scenario import builtin_scenarios

    archives = ", ".join(SCENARIOS)
    assert tuple(SCENARIOS) == ARCHIVES  # the masters and OMSimulator run the same three archives
    assert list(EVERY) == builtin_scenarios()  # and OMSimulator every built-in one
    return [
        Row("FMPy `simulate_fmu`", "each FMU's standard run, both kinds, from `input.csv` and `reference.opt` alone",
            "≤ 1e−12 of each output's peak (pythonfmu), ≤ 1e−9 (native)",
            "`simulate_fmu(fmu, stop_time=2, output_interval=StepSize, input=read_csv('input.csv'))`",
            "test_references.py::test_a_tool_replays_the_standard_run_from_the_files_alone"),
        Row("a C host without Python", "the native plant's standard run (`tests/native/host.c`, dlopen)",
            "≤ 1e−12 of each output's peak", "`host ArmPlant.so GUID file:///… 2.0 0.01 …`",
            "test_native.py::test_a_c_host_without_python_runs_the_native_fmu"),
        Row("fmpy validate, fmutool -check", "every FMU of both kinds", "no problem",
            "`fmpy validate X.fmu`, `fmutool -input X.fmu -check`",
            "test_fmus.py::test_fmutool_finds_no_problem_in_any_fmu_of_either_kind"),
        Row("libcosim (libcosimpy)", f"the {archives} archives", f"≤ {_bound(TOLERANCE)} rad in θ, against armcosim's "
            "Jacobi run of the archive", "`CosimExecution.from_ssp_file(...)`",
            "test_ssp_masters.py::test_another_master_runs_the_archive_as_armcosim_does"),
        Row("ecos (ecospy)", f"the {archives} archives",
            f"≤ {_bound(TOLERANCE)} rad in θ, against armcosim's Jacobi run",
            "`EcosSimulation(step_size=1e-3, ssp_path=…)`, `init(parameter_set=\"scenario\")`",
            "test_ssp_masters.py::test_another_master_runs_the_archive_as_armcosim_does"),
        Row("FMPy (`read_ssd`, `FMU2Slave`)", f"the {archives} archives", f"≤ {_bound(TOLERANCE)} rad in θ, against "
            "armcosim's Jacobi run", "`tests/fmpy_ssp.py`",
            "test_ssp_masters.py::test_another_master_runs_the_archive_as_armcosim_does"),
        Row("OMSimulator 2.1.2", "the archive of every built-in scenario, unmodified",
            "≤ 1e−10 of each plant output's peak, ≤ 1e−9 of each controller output's, against armcosim "
            "`--algorithm jacobi-feedthrough`", "`OMSimulator fig10.ssp --stopTime=40 --resultFile=fig10.csv`",
            "test_omsimulator.py::test_armcosim_runs_the_archive_as_omsimulator_does_with_its_exchange"),
        Row("OMSimulator's `capi.py`", "the native controller and plant wired by hand",
            "≤ 1e−9 rad in θ, against FMPy with the same exchange", "`oms_addSubModel`, `oms_addConnection`, …",
            "test_omsimulator.py::test_the_controller_and_plant_wired_by_hand_through_the_capi"),
    ]


def render() -> str:
    lines = ["| tool | what runs | difference (the test's bound) | how | test |", "|---|---|---|---|---|"]
    lines += [f"| {r.tool} | {r.runs} | {r.difference} | {r.command} | `tests/{r.test.split('::')[0]}` |"
              for r in rows()]
    return "\n".join(lines)


if __name__ == "__main__":
    print(render())
