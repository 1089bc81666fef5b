"""The whole scenario travels: fig10, fig12_proposed and fig14_2dof, exported by ``armcosim ssp``
(their signals, noise, events and operators as FMUs), run from the archive alone by libcosim, ecos
and FMPy, each against armcosim's own Jacobi run of the same archive (what those masters do:
every FMU steps on the outputs of the step before). And the round trip: the archive run under its
own annotation (Gauss-Seidel) gives the scenario's log."""

from __future__ import annotations

import json

import numpy as np
import pytest
from ssp_masters import MASTERS

from armcosim import scenario
from armcosim.cli import main
from armcosim.exchange.ssp_export import write_ssp
from armcosim.mcaplog import read_log

SCENARIOS = {"fig10": ["plant.theta"], "fig12_proposed": ["plant.theta"],
             "fig14_2dof": ["plant.theta1", "plant.theta2"]}
TOLERANCE = 1e-9  # rad, max |Δθ| over the whole run


@pytest.fixture(scope="module")
def archives(fmu_dir, tmp_path_factory):
    """Per scenario: (archive, the log of armcosim's Jacobi run of it)."""
    out = {}
    for name in SCENARIOS:
        folder = tmp_path_factory.mktemp(name)
        path = write_ssp(scenario.load(name), folder / f"{name}.ssp", fmu_dir).path
        assert main(["run", str(path), "-o", str(folder), "--algorithm", "jacobi", "--no-report"]) == 0
        out[name] = (path, read_log(folder / f"{name}.mcap"))
    return out


def _ours(log, refs) -> dict[str, np.ndarray]:
    return {ref: log.signal(ref) for ref in refs}


def _assert_matches(name, ours, theirs) -> None:
    for ref, mine in ours.items():
        other = theirs[ref][:mine.size]
        assert other.size == mine.size, (name, ref)
        assert np.ptp(mine) > 0.1  # the arm moves: the archive carries what drives it
        assert np.max(np.abs(other - mine)) <= TOLERANCE, (name, ref, float(np.max(np.abs(other - mine))))


def _available(master: str) -> None:
    """Skip, saying why, when a master's Python package cannot be loaded here."""
    if master == "libcosim":
        pytest.importorskip("libcosimpy.CosimExecution", reason="libcosimpy has wheels for Linux x86_64 only")
    elif master == "ecos":
        try:
            import ecospy  # noqa: F401
        except (ImportError, OSError) as exc:
            pytest.skip(f"ecospy cannot be loaded: {exc} (pip install ecospy; apt-get install libtbb12)")


@pytest.mark.parametrize("master", list(MASTERS))
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_another_master_runs_the_archive_as_armcosim_does(archives, name, master):
    _available(master)
    path, log = archives[name]
    ours = _ours(log, SCENARIOS[name])
    n = next(iter(ours.values())).size
    _assert_matches(name, ours, MASTERS[master](path, list(ours), n))


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_the_round_trip_gives_the_scenarios_own_log(archives, fmu_dir, tmp_path, name):
    """Export, then import: the archive run under its own annotation (the scenario's Gauss-Seidel
    order, the sources first) equals the scenario run with the master's injection, every signal
    of every FMU's channel (measured: bit for bit)."""
    path, _ = archives[name]
    assert main(["run", name, "-o", str(tmp_path / "injected"), "--fmus", str(fmu_dir), "--no-report"]) == 0
    assert main(["run", str(path), "-o", str(tmp_path / "archive"), "--no-report"]) == 0
    injected = read_log(tmp_path / "injected" / f"{name}.mcap")
    imported = read_log(tmp_path / "archive" / f"{name}.mcap")
    sc = scenario.load(name)
    assert imported.metadata["run"]["algorithm"] == sc.algorithm
    compared = 0
    for fmu in sc.fmus:
        for field, values in injected.topics[fmu].items():
            assert np.max(np.abs(imported.topics[fmu][field] - values)) <= 1e-12, (fmu, field)
            compared += 1
    assert compared >= 15
    # the signals the master injected are the source FMUs' outputs
    for inj in sc.injections:
        output = "tau" if inj.operator else "value"
        assert np.max(np.abs(imported.signal(f"{inj.name}.{output}") - injected.signal(f"{inj.name}.value"))) <= 1e-12


@pytest.mark.parametrize("name", ["fig10", "fig12_proposed"])
def test_the_source_fmus_of_both_kinds_drive_the_same_run(archives, fmu_dir, tmp_path, name):
    """The pythonfmu kind of ArmSignal and ArmOperator (with the pythonfmu arm FMUs) against the
    native archive's run: the same trajectories to 1e-9, as the arm FMUs' own kinds."""
    python = tmp_path / f"{name}.ssp"
    assert main(["ssp", name, "--fmu-kind", "python", "-o", str(python), "--fmus", str(fmu_dir)]) == 0
    assert main(["run", str(python), "-o", str(tmp_path), "--no-report"]) == 0
    ours = read_log(tmp_path / f"{name}.mcap")
    assert main(["run", str(archives[name][0]), "-o", str(tmp_path / "native"), "--no-report"]) == 0
    native = read_log(tmp_path / "native" / f"{name}.mcap")
    assert json.loads(ours.metadata["run"]["kinds"])["controller"] == "python"
    for ref in ("plant.theta", "controller.u", "human.tau" if name != "fig10" else "human.value"):
        assert np.max(np.abs(ours.signal(ref) - native.signal(ref))) <= 1e-9, ref


ALL_KINDS = """
[[inputs]]
name = "disturbance"
to = "plant.d"
enabled = false
signal = [
  { kind = "constant", value = 2.0, start = 0.5, stop = 2.5 },
  { kind = "chirp", amplitude = 3.0, f0 = 0.2, f1 = 2.0 },
  { kind = "multisine", amplitude = 4.0, frequencies = [0.3, 0.7, 1.3] },
  { kind = "step", amplitude = -1.0, start = 1.0 },
  { kind = "pulse", amplitude = 5.0, period = 0.4, width = 0.1 },
  { kind = "csv", file = "push.csv" },
  { kind = "gain_of", of = "plant.omega", amplitude = -0.5, start = 1.5 },
]
[[inputs]]
name = "process_noise"
to = "plant.noise_torque"
signal = { kind = "white", psd = 1e-4, stop = 3.0 }
[[events]]
time = 0.25
enable = ["disturbance"]
[[events]]
time = 3.2
disable = ["disturbance"]
set = { "controller.regulator_on" = false }
[checks]
max_error = 0.5
"""


def test_every_signal_kind_travels_in_the_archive(fmu_dir, tmp_path):
    """A scenario with every signal kind (start and stop, a csv table, white noise, a state term),
    events that enable, disable and set, and noise on a connection: its archive's round trip
    gives its own log, and libcosim runs the archive as armcosim's Jacobi run does."""
    from loop_scenario import write_loop

    (tmp_path / "push.csv").write_text("time, torque\n0, 0\n1, 3\n2, -1\n4, 0\n")
    path = write_loop(tmp_path, name="kinds", noise=1e-10, extra=ALL_KINDS)
    sc = scenario.load(path)
    archive = write_ssp(sc, tmp_path / "kinds.ssp", fmu_dir).path
    assert main(["run", str(path), "-o", str(tmp_path / "injected"), "--fmus", str(fmu_dir), "--no-report"]) == 0
    assert main(["run", str(archive), "-o", str(tmp_path / "archive"), "--no-report"]) == 0
    injected = read_log(tmp_path / "injected" / "kinds.mcap")
    imported = read_log(tmp_path / "archive" / "kinds.mcap")
    for fmu in sc.fmus:
        for field, values in injected.topics[fmu].items():
            assert np.array_equal(imported.topics[fmu][field], values), (fmu, field)
    d = imported.signal("disturbance.value")
    assert np.ptp(d) > 5 and d[:250].max() == 0 and d[3200:].max() == 0  # switched on at 0.25 s, off at 3.2 s
    _available("libcosim")  # the round trip held; the rest needs libcosim
    assert main(["run", str(archive), "-o", str(tmp_path / "jacobi"), "--algorithm", "jacobi", "--no-report"]) == 0
    ours = read_log(tmp_path / "jacobi" / "kinds.mcap").signal("plant.theta")
    theirs = MASTERS["libcosim"](archive, ["plant.theta"], ours.size)["plant.theta"][:ours.size]
    assert np.max(np.abs(theirs - ours)) <= 1e-9
