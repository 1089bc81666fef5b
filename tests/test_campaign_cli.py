"""Campaigns on both engines and the command line's contract (exit codes, one-line errors)."""

from __future__ import annotations

import csv
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from loop_scenario import write_loop
from saved_figures import legend_outside, saved_figures

from armcosim.campaign.runner import parse_sweep, points, run_campaign
from armcosim.cli import main
from armcosim.errors import ArmcosimError


def _mini(directory, extra=""):
    """A short noisy loop without a design section (the controller's default gains)."""
    return write_loop(directory, name="mini", duration=0.5, seed=3, noise=1e-10, design="", rate="", extra=extra,
                      human='{ kind = "sine", amplitude = 5.0, frequency = 1.0 }')



def test_sweep_points_cover_the_grid_times_the_seeds():
    tasks = points(parse_sweep(["controller.K3=3,4", "plant.b=7.232,8"]), 3, 10)
    assert len(tasks) == 12 and {t["seed"] for t in tasks} == {10, 11, 12}
    assert tasks[0]["parameters"] == {"controller.K3": 3, "plant.b": 7.232}


@pytest.mark.parametrize("engine", ["local", "dask"])
def test_campaign_runs_every_point_and_tables_the_results(engine, tmp_path, fmu_dir):
    path = _mini(tmp_path)
    table = run_campaign(str(path), tmp_path / engine, sweep={"controller.K3": [2.0, 4.0]}, monte_carlo=2,
                         engine=engine, workers=2, fmu_dir=str(fmu_dir), progress=lambda s: None)
    rows = list(csv.DictReader(open(table)))
    assert len(rows) == 4 and all(r["completed"] == "True" for r in rows)
    journal = [json.loads(line) for line in (tmp_path / engine / "results.jsonl").read_text().splitlines()]
    assert sorted(r["index"] for r in journal) == [0, 1, 2, 3]  # each run recorded as it finished
    assert all((tmp_path / engine / r["log"]).is_file() for r in rows)
    # same point, different seed: different noise, so different errors
    by = {(float(r["controller.K3"]), int(r["seed"])): float(r["max_error[run] (rad)"]) for r in rows}
    assert by[(2.0, 3)] != by[(2.0, 4)]
    # the same rows as a typed table pandas loads: verdicts are bools, units in the fields' metadata
    import pandas as pd
    import pyarrow.parquet as pq

    df = pd.read_parquet(tmp_path / engine / "results.parquet")
    assert df["index"].tolist() == [0, 1, 2, 3] and df["controller.K3"].tolist() == [2.0, 2.0, 4.0, 4.0]
    assert df["completed"].dtype == bool and df["checks_passed"].dtype == bool
    full = json.loads((tmp_path / engine / "results.json").read_text())  # the CSV rounds to 6 digits
    assert df["max_error[run] (rad)"].tolist() == [r["max_error[run] (rad)"] for r in full]
    schema = pq.read_schema(tmp_path / engine / "results.parquet")
    assert schema.field("max_error[run] (rad)").metadata == {b"unit": b"rad"}
    assert json.loads(schema.metadata[b"armcosim.campaign.scenario"]) == "mini"


def test_a_campaign_that_fails_on_its_way_starts_no_more_runs(tmp_path, fmu_dir):
    """An error while the rows come in (here the caller's progress callback) ends the campaign:
    the runs still queued are cancelled, not all run before the error shows."""
    import psutil

    from armcosim.display.progress import CampaignStatus

    def failing(status) -> None:
        if isinstance(status, CampaignStatus):
            raise RuntimeError("the caller's display broke")

    with pytest.raises(RuntimeError, match="display broke"):
        run_campaign(str(_mini(tmp_path)), tmp_path / "c", monte_carlo=20, workers=1, fmu_dir=str(fmu_dir),
                     progress=failing)
    workers = [c for c in psutil.Process().children() if "resource_tracker" not in " ".join(c.cmdline())]
    psutil.wait_procs(workers, timeout=120)  # the worker ends once the runs it was handed have
    logs = sorted(p.name for p in (tmp_path / "c").glob("mini_*.mcap"))
    # the first run and the few the pool had queued for its worker already, of 20
    assert 1 <= len(logs) <= 5, logs
    assert len((tmp_path / "c" / "results.jsonl").read_text().splitlines()) == 1  # the row that did come in


def test_a_sweep_point_the_fmu_would_refuse_stops_the_campaign_before_any_run(tmp_path, fmu_dir):
    with pytest.raises(ArmcosimError, match=r"--sweep controller.K3: = 'abc' must be a number"):
        run_campaign(str(_mini(tmp_path)), tmp_path / "c", sweep={"controller.K3": ["abc", 4.0]},
                     workers=2, fmu_dir=str(fmu_dir), progress=lambda s: None)
    with pytest.raises(ArmcosimError, match=r"--sweep controller: md = -1.0: must be finite and > 0"):
        run_campaign(str(_mini(tmp_path)), tmp_path / "c", sweep={"controller.md": [0.24, -1.0]},
                     workers=2, fmu_dir=str(fmu_dir), progress=lambda s: None)
    assert not (tmp_path / "c" / "results.jsonl").exists()


def test_cli_design_writes_json_with_the_documented_keys(tmp_path, capsys):
    out = tmp_path / "d.json"
    assert main(["design", "-o", str(out)]) == 0
    d = json.loads(out.read_text())
    for key in ("mu1", "gamma1", "mu2", "hinf_z1w1", "passive", "stable", "inputs", "plant", "desired", "analysis"):
        assert key in d
    assert sorted(d["gains"]) == sorted(("K1", "L", "K2", "K3", "Af", "Bf", "Cf"))
    assert not {"K1", "Af"} & set(d)  # each gain stored once
    assert "mu2" in capsys.readouterr().out


@pytest.mark.parametrize("argv,match", [
    (["design", "--ratios", "0", "0.2", "0.2"], "--ratios = 0.0: allowed range is 0.001 .. 1000"),
    (["design", "--ratios", "nan", "0.2", "0.2"], "--ratios = nan: allowed range"),
    (["design", "--desired", "0.24", "1.4", "-2"], "--desired = -2.0: allowed range"),
    (["design", "--m", "1e-308"], "--m = 1e-308: allowed range is 1e-06 .. 1e+06"),
    (["design", "--seed", "-1"], "--seed = -1: allowed range is 0 .. "),
    (["design", "--nf", "13"], "--nf = 13: allowed range is 1 .. 12"),
    (["design", "--regulator", "synthesize", "--nf", "12", "--timeout", "0.5"], "stopped at its time budget (0.5 s"),
    (["design", "--plots", __file__], "is a file; give a folder"),
    (["design", "--regulator", "youla", "--gamma2", "0.9"], "smallest achievable"),
    (["design", "--m", "-1"], "--m = -1.0: allowed range"),
    (["run", "no_such_scenario"], "not found"),
    (["check", "missing.mcap"], "not found"),
    (["run", "fig10", "--seed", "-1"], "seed = -1: must be an integer >= 0"),
])
def test_cli_bad_input_is_one_line_and_exit_code_2(argv, match, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("armcosim: error:") and match in err[0]


def test_cli_refuses_a_file_that_is_not_mcap_and_an_unknown_parameter(tmp_path, fmu_dir, capsys):
    bad = tmp_path / "bad.mcap"
    bad.write_text("garbage")
    junit = tmp_path / "bad.xml"
    assert main(["check", str(bad), "--junit", str(junit)]) == 1  # a failed check, not a usage error
    assert "FAIL  log integrity" in capsys.readouterr().out and "is not an MCAP file" in junit.read_text()
    assert main(["run", "fig10", "-o", str(tmp_path), "--fmus", str(fmu_dir), "--set", "controller.foo=1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "has no variable 'foo'" in err[0]


def test_cli_run_with_an_out_of_range_parameter_is_refused_before_the_run(tmp_path, fmu_dir, capsys):
    assert main(["run", "fig10", "-o", str(tmp_path), "--fmus", str(fmu_dir), "--set", "controller.md=-1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "override controller: md = -1.0: must be finite and > 0" in err[0]
    assert not (tmp_path / "fig10.mcap").exists()  # no run, so no empty log


def test_cli_run_and_check_end_to_end_with_junit(tmp_path, fmu_dir):
    path = _mini(tmp_path, extra="[checks]\nmax_error = 0.05")
    out = tmp_path / "out"
    res = subprocess.run([sys.executable, "-m", "armcosim", "run", str(path), "-o", str(out), "--fmus", str(fmu_dir)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert (out / "mini.mcap").is_file() and (out / "mini.png").is_file() and (out / "mini.md").is_file()
    junit = tmp_path / "j.xml"
    assert main(["check", str(out / "mini.mcap"), "--junit", str(junit)]) == 0
    assert b'failures="0"' in junit.read_bytes()
    assert main(["check", str(out / "mini.mcap"), "--max-error", "1e-9"]) == 1


def test_every_command_option_is_in_the_readme_and_every_documented_one_exists():
    # the README's "Commands" block is the reference users read: it must match the parser both ways
    import re
    from pathlib import Path

    from armcosim.cli import parser

    text = Path(__file__).resolve().parents[1].joinpath("README.md").read_text(encoding="utf-8")
    block = text.split("## Commands", 1)[1].split("```text", 1)[1].split("```", 1)[0]
    documented: dict[str, set[str]] = {}
    top: set[str] = set()  # armcosim --version
    command = None
    for line in block.splitlines():
        words = line.split()
        if words and words[0] == "armcosim":
            command = None if words[1].startswith("-") else words[1]
            if command is None:
                top |= set(words[1:])
                continue
            documented[command] = set()
        if command:
            documented[command] |= set(re.findall(r"(?<![\w-])(--?[a-z][\w-]*)", line))
    main_parser = parser()
    sub = next(a for a in main_parser._actions if a.dest == "command")
    assert set(documented) == set(sub.choices)
    assert top == {o for a in main_parser._actions if a.option_strings and "-h" not in a.option_strings
                   for o in a.option_strings}
    for name, p in sub.choices.items():
        actions = [a for a in p._actions if a.option_strings and "-h" not in a.option_strings]
        missing = [a.option_strings for a in actions if not documented[name] & set(a.option_strings)]
        unknown = documented[name] - {o for a in actions for o in a.option_strings}
        assert not missing and not unknown, (name, missing, unknown)
        # and every argument, positional or not, says what it is in --help
        assert [a.dest for a in p._actions if not a.help] == [], name


def test_cli_ssp_writes_the_archive_and_refuses_another_suffix(tmp_path, fmu_dir, capsys):
    out = tmp_path / "fig10.ssp"
    assert main(["ssp", "fig10", "-o", str(out), "--fmus", str(fmu_dir)]) == 0
    assert out.is_file() and "not in the archive" in capsys.readouterr().out
    assert main(["ssp", "fig10", "-o", str(tmp_path / "fig10.zip"), "--fmus", str(fmu_dir)]) == 2
    assert capsys.readouterr().err.strip() == (f"armcosim: error: output {tmp_path / 'fig10.zip'}: "
                                               "an SSP archive must end in .ssp")


@pytest.mark.parametrize("unbuffered", ["", "1"])
def test_a_closed_pipe_is_not_an_error(unbuffered):
    """`armcosim scenarios | head -0`: the reader is gone before the first line (the command takes
    far longer to start than this takes to close), so the first write meets a broken pipe. With
    stdout buffered, as a user's shell has it, that write is the flush at exit (which exited 120
    while CI, with PYTHONUNBUFFERED=1 set, saw 0); unbuffered, it is the first print."""
    import os

    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    if unbuffered:
        env["PYTHONUNBUFFERED"] = unbuffered
    proc = subprocess.Popen([sys.executable, "-m", "armcosim", "scenarios"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=env)
    proc.stdout.close()
    assert proc.wait(timeout=60) == 0
    assert b"error" not in proc.stderr.read()


@pytest.mark.parametrize("engine", ["local", "dask"])
def test_sigint_stops_a_campaign_records_the_runs_in_flight_and_exits_130(tmp_path, fmu_dir, engine):
    # local: the runs in flight finish and are recorded; Dask: they are cancelled on the cluster,
    # and the logs they were writing into -o (a LocalCluster's workers write there) are removed
    import signal

    longer = write_loop(tmp_path, name="longer", duration=20.0, seed=3, noise=1e-10, design="", rate="",
                        human='{ kind = "sine", amplitude = 5.0, frequency = 1.0 }')  # ≈ 0.1 s a run
    # 200 runs: far more than can finish while the signal is on its way, even on a loaded core
    proc = subprocess.Popen([sys.executable, "-m", "armcosim", "campaign", str(longer), "--monte-carlo", "200",
                             "-o", str(tmp_path / "c"), "--fmus", str(fmu_dir), "--workers", "2", "--engine", engine],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for line in proc.stdout:  # the first run is done: the campaign is under way
        if "runs done" in line:
            break
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    rows = list(csv.DictReader(open(tmp_path / "c" / "results.csv")))
    journal = (tmp_path / "c" / "results.jsonl").read_text().splitlines()
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == (f"armcosim: campaign interrupted: {len(rows)} of 200 runs recorded in "
                                            f"{tmp_path / 'c' / 'results.csv'}")
    assert 1 <= len(rows) < 200 and len(journal) == len(rows)
    assert all(r["completed"] == "True" for r in rows)  # runs in flight were finished, not cut
    assert sorted(p.name for p in (tmp_path / "c").glob("*.mcap")) == sorted(r["log"] for r in rows)


def test_a_campaign_exits_1_when_a_run_fails_its_checks_unless_failures_are_allowed(tmp_path, fmu_dir, capsys):
    strict = _mini(tmp_path, extra="[checks]\nmax_error = 1e-9")  # no run can meet it
    argv = ["campaign", str(strict), "--monte-carlo", "2", "-o", str(tmp_path / "c"), "--fmus", str(fmu_dir),
            "--workers", "1"]
    assert main(argv) == 1
    assert "2 runs: 0 completed and passed their checks, 2 did not" in capsys.readouterr().out
    rows = list(csv.DictReader(open(tmp_path / "c" / "results.csv")))
    assert [r["checks_passed"] for r in rows] == ["False", "False"] and all(r["completed"] == "True" for r in rows)
    assert all(r["checks_failed"] == "error: run" for r in rows)  # the same verdict as `armcosim check`
    assert main(["check", str(tmp_path / "c" / rows[0]["log"])]) == 1
    assert main([*argv, "--allow-failures"]) == 0
    assert main(["campaign", str(_mini(tmp_path)), "-o", str(tmp_path / "ok"), "--fmus", str(fmu_dir),
                 "--workers", "1"]) == 0


def test_scheduler_options_that_conflict_or_a_scheduler_that_does_not_answer_are_one_line(tmp_path, capsys):
    kept = tmp_path / "c" / "results.csv"
    kept.parent.mkdir()
    kept.write_text("from an earlier campaign\n")
    base = ["campaign", str(_mini(tmp_path)), "-o", str(kept.parent), "--fmus", str(tmp_path / "fmus")]
    assert main([*base, "--scheduler", "tcp://127.0.0.1:9", "--engine", "local"]) == 2
    assert main([*base, "--scheduler", "tcp://127.0.0.1:9", "--workers", "3"]) == 2
    assert main([*base, "--scheduler", "tcp://127.0.0.1:9"]) == 2  # nothing listens on port 9
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0] == "armcosim: error: --scheduler needs --engine dask (or no --engine: a scheduler implies Dask)"
    assert err[1].startswith("armcosim: error: --workers does not apply with --scheduler")
    assert err[2].startswith("armcosim: error: --scheduler tcp://127.0.0.1:9: no Dask scheduler answered within 10 s")
    assert len(err) == 3 and kept.read_text() == "from an earlier campaign\n"  # the old tables untouched


def test_a_scheduler_port_that_accepts_but_never_answers_is_one_line_not_a_hang(tmp_path):
    """The dashboard's port given by mistake, or a hung scheduler: the TCP connect succeeds, the
    handshake never comes (the campaign waited for over 150 s)."""
    import socket

    with socket.socket() as mute:
        mute.bind(("127.0.0.1", 0))
        mute.listen(16)  # accepted by the kernel, never answered
        port = mute.getsockname()[1]
        res = subprocess.run([sys.executable, "-m", "armcosim", "campaign", str(_mini(tmp_path)), "-o",
                              str(tmp_path / "c"), "--scheduler", f"tcp://127.0.0.1:{port}"],
                             capture_output=True, text=True, timeout=240)
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip() == (f"armcosim: error: --scheduler tcp://127.0.0.1:{port}: the port accepted the "
                                  "connection but no Dask scheduler answered within 10 s (a dashboard port, or a hung "
                                  "scheduler?)")


def test_a_rerun_into_the_same_folder_resumes_and_another_campaign_there_is_refused(tmp_path, fmu_dir):
    path, out, lines = _mini(tmp_path), tmp_path / "c", []
    sweep = {"controller.K3": [2.0, 4.0]}

    def campaign(**kw):
        return run_campaign(str(path), out, sweep=kw.pop("sweep", sweep), workers=2, fmu_dir=str(fmu_dir),
                            progress=lines.append, **kw)

    campaign()
    logs = {p.name: p.stat().st_mtime_ns for p in out.glob("*.mcap")}
    assert len(logs) == 2
    campaign()  # nothing left to do: no run, the logs untouched, the tables whole
    assert any("resuming: 2 of 2 runs already done" in str(x) for x in lines)
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.mcap")} == logs
    assert len(list(csv.DictReader(open(out / "results.csv")))) == 2
    journal = (out / "results.jsonl").read_text().splitlines()
    (out / "results.jsonl").write_text(journal[0] + "\n")  # as if killed after the first run
    campaign()
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert sorted(int(r["index"]) for r in rows) == [0, 1] and all(r["completed"] == "True" for r in rows)
    changed = [n for n, t in logs.items() if (out / n).stat().st_mtime_ns != t]
    assert len(changed) == 1  # only the run the journal had lost ran again
    with pytest.raises(ArmcosimError, match="holds another campaign"):
        campaign(sweep={"controller.K3": [3.0]})
    campaign(sweep={"controller.K3": [3.0]}, fresh=True)
    assert len(list(csv.DictReader(open(out / "results.csv")))) == 1


def test_a_campaign_draws_its_distribution_one_dot_per_run(tmp_path, fmu_dir):
    from armcosim.evaluation.campaign_figure import distribution_figure

    run_campaign(str(_mini(tmp_path)), tmp_path / "c", sweep={"controller.K3": [2.0, 4.0]}, monte_carlo=2,
                 workers=2, fmu_dir=str(fmu_dir), progress=lambda s: None)
    png = tmp_path / "c" / "results.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    rows = json.loads((tmp_path / "c" / "results.json").read_text())
    (fig,) = saved_figures(distribution_figure, rows, tmp_path / "again.png", "t")
    # the dots: lines of markers only (a limit is a dashed line)
    drawn = [len(line.get_xdata()) for ax in fig.axes for line in ax.get_lines() if line.get_linestyle() == "None"]
    assert sum(drawn) == len(rows) == 4
    assert distribution_figure([{"index": 0, "point": 0, "completed": False}], tmp_path / "none.png", "t") is None


def _drawn(draw, *args) -> list[dict]:
    """What ``draw`` put on each axes: its y label, its dots by colour, its horizontal lines' y,
    and whether its legend lies outside it."""
    from matplotlib.colors import to_hex

    seen: list[dict] = []
    for fig in saved_figures(draw, *args):
        for ax in fig.axes:
            dots: dict = {}
            for line in ax.get_lines():
                if line.get_linestyle() == "None":
                    dots.setdefault(to_hex(line.get_color()), []).extend(line.get_ydata())
            seen.append({"ylabel": ax.get_ylabel(), "dots": dots,
                         "lines": [line.get_ydata()[0] for line in ax.get_lines() if line.get_linestyle() == "--"],
                         "legend_outside": legend_outside(fig, ax)})
    return seen


def test_campaign_figures_colour_each_phase_by_its_own_check_and_draw_its_limit(tmp_path):
    """A run that failed one phase's error check but passed the other's was red in both; the
    limits were not drawn, a legend covered dots and the unit stood twice in the label."""
    from armcosim.evaluation.campaign_figure import distribution_figure
    from armcosim.evaluation.campaign_report import against_parameters

    rows = [{"index": i, "point": i, "seed": 1, "controller.K3": k, "completed": True, "checks_passed": ok_a and ok_b,
             "max_error[a] (rad)": ea, "max_error[b] (rad)": eb, "check[error: a]": ok_a, "check[error: b]": ok_b,
             "check[error: a] limit (rad)": 0.002, "check[error: b] limit (rad)": 0.5}
            for i, (k, ea, eb, ok_a, ok_b) in enumerate([(3.0, 0.01, 0.1, False, True), (4.0, 0.001, 0.2, True, True)])]
    red, blue = "#d62728", "#1f77b4"
    for seen in (_drawn(distribution_figure, rows, tmp_path / "d.png", "t"),
                 _drawn(against_parameters, rows, ["max_error[a] (rad)", "max_error[b] (rad)"], ["controller.K3"],
                        tmp_path / "p.png", "t")):
        a, b = seen
        assert a["dots"] == {red: [0.01], blue: [0.001]} and b["dots"] == {blue: [0.1, 0.2]}
        assert a["lines"] == [0.002] and b["lines"] == [0.5]
        assert a["ylabel"] == "max |e|, a (rad)" and b["ylabel"].count("(rad)") == 1
        assert all(s["legend_outside"] for s in seen)


def test_a_bundle_carries_the_files_a_scenario_names_by_their_place_beside_it(tmp_path, fmu_dir, monkeypatch):
    from pathlib import Path

    from armcosim import scenario
    from armcosim.builder.native import scenario_fmus
    from armcosim.campaign.shipping import bundle, unpacked

    monkeypatch.chdir(tmp_path)
    (tmp_path / "my").mkdir()
    (tmp_path / "my" / "push.csv").write_text("# t, v\n0.0, 0.0\n0.5, 4.0\n")
    write_loop(Path("my"), name="rel", duration=0.5, seed=3, noise=1e-10, design="", rate="",
               human='{ kind = "csv", file = "push.csv" }')
    sc = scenario.load("my/rel.toml")  # a scenario given by a relative path
    scenario_fmus(sc, fmu_dir)  # what a campaign builds before it bundles
    b = bundle(sc, Path(fmu_dir))
    assert sorted(b.files) == ["push.csv", "rel.toml"]
    from armcosim.cosim import native_loop

    stepper = f"stepper/{native_loop.library(fmu_dir).name}"  # the C stepper too, so no worker needs a compiler
    assert sorted(b.fmus) == ["ArmController.fmu", "ArmPlant.fmu", stepper]  # what it runs, no more
    assert b.fmus[stepper] == (Path(fmu_dir) / stepper).read_bytes()
    path, fmus = unpacked(b)
    assert (fmus / stepper).read_bytes() == b.fmus[stepper]
    assert (path.parent / "push.csv").read_bytes() == (tmp_path / "my" / "push.csv").read_bytes()
    assert scenario.load(path).name == "rel" and (fmus / "ArmPlant.fmu").is_file()
    outside = tmp_path / "outside.csv"
    outside.write_text("# t, v\n0.0, 1.0\n0.5, 1.0\n")
    write_loop(Path("my"), name="far", duration=0.5, seed=3, noise=1e-10, design="", rate="",
               human=f'{{ kind = "csv", file = "{outside}" }}')
    with pytest.raises(ArmcosimError, match="lies outside the scenario's folder"):
        bundle(scenario.load("my/far.toml"), Path(fmu_dir))



@pytest.mark.parametrize("runs, workers, started", [(1, 2, 1), (3, 2, 2), (2, 4, 2)])
def test_a_local_campaign_starts_no_more_worker_processes_than_it_has_runs(tmp_path, fmu_dir, monkeypatch, runs,
                                                                           workers, started):
    """Each worker is a spawned interpreter (half a second of start-up on a core the runs need): a
    1-run campaign asked for 2 workers starts one, and leaves the other core to the figure."""
    from concurrent.futures import ProcessPoolExecutor

    from armcosim.campaign import local_pool

    sizes = []

    class Counted(ProcessPoolExecutor):
        def __init__(self, max_workers=None, **kwargs):
            sizes.append(max_workers)
            super().__init__(max_workers=max_workers, **kwargs)

    monkeypatch.setattr(local_pool, "ProcessPoolExecutor", Counted)
    table = run_campaign(str(_mini(tmp_path)), tmp_path / "c", monte_carlo=runs, workers=workers, engine="local",
                         fmu_dir=str(fmu_dir), progress=lambda s: None)
    rows = json.loads((table.parent / "results.json").read_text())
    assert len(rows) == runs and all(r["completed"] for r in rows)
    assert sizes == [started]


def test_a_local_cluster_starts_no_more_workers_than_its_campaign_has_runs(tmp_path, fmu_dir, monkeypatch):
    from armcosim.campaign import on_dask

    sizes, made = [], on_dask.dask_client

    def counted(workers, scheduler):
        sizes.append(workers)
        return made(workers, scheduler)

    monkeypatch.setattr(on_dask, "dask_client", counted)
    table = run_campaign(str(_mini(tmp_path)), tmp_path / "c", monte_carlo=1, workers=2, engine="dask",
                         fmu_dir=str(fmu_dir), progress=lambda s: None)
    assert [r["completed"] for r in json.loads((table.parent / "results.json").read_text())] == [True]
    assert sizes == [1]

def test_a_campaign_row_names_its_scenario_host_attempts_and_each_check_with_its_unit(tmp_path, fmu_dir):
    import socket

    from armcosim.evaluation.check import run_checks
    from armcosim.evaluation.results import UNITS
    from armcosim.mcaplog import read_log

    table = run_campaign(str(_mini(tmp_path)), tmp_path / "c", monte_carlo=2, fmu_dir=str(fmu_dir),
                         progress=lambda s: None)
    rows = json.loads((table.parent / "results.json").read_text())
    assert len(rows) == 2
    for r in rows:
        assert r["scenario"] == "mini" and r["host"] == socket.gethostname() and r["attempts"] == 1
        assert (tmp_path / "c" / r["log"]).is_file() and "/" not in r["log"]  # relative to -o
        checks = run_checks(read_log(tmp_path / "c" / r["log"]))
        assert {c.name for c in checks} and all(r[f"check[{c.name}]"] == c.passed for c in checks)
        for c in checks:
            assert c.unit == UNITS["error" if c.name.startswith("error: ") else c.name]
            if c.unit:
                assert r[f"check[{c.name}] ({c.unit})"] == pytest.approx(c.value, nan_ok=True)
        assert r["check[run completed]"] is True and r["check[run completed] (steps)"] == 500
        assert "max_error[run] (rad)" in r and "rms_error[run] (rad)" in r
        assert r["wall (s)"] > r["stepping (s)"] > 0


@pytest.mark.parametrize("runs, tasks_per_worker", [(3, None), (6, 1)])
def test_a_run_retried_after_its_worker_was_lost_says_so_in_its_row(tmp_path, fmu_dir, monkeypatch, runs,
                                                                     tasks_per_worker):
    """A Dask worker killed during a run: the scheduler reruns it elsewhere, and the row counts
    the attempts (each attempt announces itself as a Dask event). Also where a task runs several
    runs (6 runs on 2 workers, 3 a task): the lost task's runs are all run again, each counted."""
    import os
    import signal
    import threading
    import time

    from dask.distributed import Client, LocalCluster
    from loop_scenario import write_loop

    from armcosim.campaign import on_dask
    from armcosim.campaign.runs import ATTEMPT_TOPIC

    if tasks_per_worker:
        monkeypatch.setattr(on_dask, "TASKS_PER_WORKER", tasks_per_worker)
    assert on_dask.runs_per_task(runs, 2) == runs // 2 if tasks_per_worker else 1
    path = write_loop(tmp_path, name="long", duration=40.0, seed=3, noise=1e-10, design="", rate="")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        done = {}
        worker = threading.Thread(target=lambda: done.update(table=run_campaign(
            str(path), tmp_path / "c", monte_carlo=runs, engine="dask", scheduler=cluster.scheduler_address,
            fmu_dir=str(fmu_dir), progress=lambda s: None, fmu_kind="python")))
        worker.start()
        deadline, victim = time.monotonic() + 120, None
        while victim is None and time.monotonic() < deadline:
            # a worker has started a run (of ≈ 1 s): it logged the attempt; killed now, the run is
            # lost and sent again
            started = [event["worker"] for _, event in client.get_events(ATTEMPT_TOPIC)]
            if started:  # the worker that announced the run
                victim = started[0]
                os.kill(client.run(os.getpid, workers=[victim])[victim], signal.SIGKILL)
            time.sleep(0.05)
        worker.join(timeout=300)
    assert victim is not None and "table" in done
    rows = json.loads((done["table"].parent / "results.json").read_text())
    assert len(rows) == runs and all(r["completed"] for r in rows), rows
    assert sorted(r["index"] for r in rows) == list(range(runs))
    assert sorted(r["attempts"] for r in rows)[-1] >= 2, [r["attempts"] for r in rows]


@pytest.mark.parametrize("runs, workers, size", [(300, 2, 8), (100, 2, 6), (20, 2, 1), (16, 2, 1), (5, 0, 1),
                                                 (10_000, 50, 8), (0, 2, 1)])
def test_a_dask_task_runs_several_runs_while_every_worker_still_gets_eight_tasks(runs, workers, size):
    """Dask's cost is per task (its messages, the result's fetch and release: +24 to +61 ms of CPU
    per run with one run a task, bench_campaign.py), so a task runs up to 8 runs; but every worker
    gets 8 tasks or more, so that the campaign's end is not one worker's long task."""
    from armcosim.campaign.on_dask import runs_per_task

    assert runs_per_task(runs, workers) == size


def test_runs_several_to_a_dask_task_give_the_rows_and_logs_of_one_run_a_task(tmp_path, fmu_dir, monkeypatch):
    """8 runs on a LocalCluster of 2 workers, 4 runs a task, against the local pool: every row's
    numbers and every log the same."""
    from armcosim.campaign import on_dask
    from armcosim.mcaplog import read_log

    monkeypatch.setattr(on_dask, "TASKS_PER_WORKER", 1)
    assert on_dask.runs_per_task(8, 2) == 4
    tables = {engine: run_campaign(str(_mini(tmp_path)), tmp_path / engine, monte_carlo=8, engine=engine, workers=2,
                                   fmu_dir=str(fmu_dir), progress=lambda s: None) for engine in ("dask", "local")}
    rows = {engine: sorted(json.loads((t.parent / "results.json").read_text()), key=lambda r: r["index"])
            for engine, t in tables.items()}
    judged = [k for k in rows["local"][0] if k.startswith(("check[", "max_error", "rms_error"))]
    assert len(judged) >= 4
    for dask_row, local_row in zip(rows["dask"], rows["local"], strict=True):
        assert dask_row["completed"] and dask_row["attempts"] == 1
        assert {k: dask_row[k] for k in judged} == {k: local_row[k] for k in judged}
        a, b = read_log(tmp_path / "dask" / dask_row["log"]), read_log(tmp_path / "local" / local_row["log"])
        assert a.topics.keys() == b.topics.keys() and all(
            np.array_equal(a.topics[t][f], b.topics[t][f]) for t in a.topics for f in a.topics[t])


def test_a_stopped_campaigns_task_runs_none_of_its_runs_not_yet_started(tmp_path, fmu_dir):
    """Once the campaign's stop is set, a task's runs that have not started come back as stopped
    (not run: no row, no log; a rerun runs them)."""
    from dask.distributed import Client, Event, LocalCluster

    from armcosim.campaign.runs import run_shipped_tasks, stop_event_name
    from armcosim.campaign.shipping import bundle
    from armcosim.scenario import load

    sc = load(str(_mini(tmp_path)))
    tasks = [{**t, "campaign": "stopped-one"} for t in points({}, 3, sc.seed)]
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as lc, \
            Client(lc) as client:
        shipped = bundle(sc, fmu_dir)
        live = client.submit(run_shipped_tasks, shipped, [{**t, "campaign": "live-one"} for t in tasks],
                             out_dir=str(tmp_path / "live"), pure=False).result()
        Event(stop_event_name("stopped-one"), client=client).set()
        stopped = client.submit(run_shipped_tasks, shipped, tasks, out_dir=str(tmp_path / "stopped"),
                                pure=False).result()
    assert [(row["index"], row["completed"]) for row, _ in live] == [(0, True), (1, True), (2, True)]
    assert [row for row, _ in stopped] == [{"index": i, "stopped": True} for i in range(3)]
    assert not list(tmp_path.glob("stopped/*.mcap")) and len(list(tmp_path.glob("live/*.mcap"))) == 3


def test_campaign_progress_is_a_bar_on_a_terminal_and_a_line_every_few_seconds_elsewhere():
    import io

    from armcosim.display.progress import CampaignDisplay, CampaignStatus

    now = [0.0]
    log = io.StringIO()  # not a terminal
    display = CampaignDisplay(log, every=5.0, clock=lambda: now[0])
    for k in range(1, 21):  # 20 runs, one a second
        now[0] = float(k)
        display(CampaignStatus("campaign", k, 20, k, 20, k // 10, float(k)))
    display("wrote results.png")
    display.close()
    lines = log.getvalue().splitlines()
    assert lines[0] == "campaign: 1/20 runs done, 0 failed or failing their checks, 1.0 s, about 19 s left"
    done = [int(line.split(": ")[1].split("/")[0]) for line in lines if "runs done" in line]
    assert done == [1, 6, 11, 16, 20]  # the first, then one line per 5 s, and the last
    assert lines[-1] == "wrote results.png" and "2 failed" in lines[-2]

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    tty = Terminal()
    display = CampaignDisplay(tty)
    for k in range(3, 9):  # resumed: 2 runs kept
        display(CampaignStatus("campaign", k - 2, 6, k, 8, 1, float(k)))
    display.close()
    text = tty.getvalue()
    assert "8/8" in text and "1 failed" in text and ("run/s" in text or "s/run" in text)  # tqdm's bar


def test_a_campaign_folder_gets_a_report_of_its_distributions_and_check_pass_rates(tmp_path, fmu_dir, capsys):
    from armcosim.cli import main

    table = run_campaign(str(_mini(tmp_path)), tmp_path / "c", sweep={"controller.K3": [3.0, 4.0]}, monte_carlo=2,
                         fmu_dir=str(fmu_dir), progress=lambda s: None)
    rows = json.loads((table.parent / "results.json").read_text())
    assert main(["report", str(tmp_path / "c"), "-o", str(tmp_path / "r")]) == 0
    md = (tmp_path / "r" / "campaign.md").read_text()
    for check in [k[len("check["):-1] for k in rows[0] if k.startswith("check[") and k.endswith("]")]:
        passed = sum(r[f"check[{check}]"] for r in rows)
        assert f"| {check} | 4 | {passed} | {100 * passed / 4:.0f} % |" in md, check
    for k3 in ("3.0", "4.0"):
        mine = [r for r in rows if r["controller.K3"] == float(k3)]
        assert f"| K3={k3} | 2 | {sum(r['completed'] for r in mine)} | " in md
    for png in ("campaign_histograms.png", "campaign_parameters.png"):
        assert (tmp_path / "r" / png).stat().st_size > 10_000 and f"]({png})" in md
    assert main(["report", str(tmp_path), "-o", str(tmp_path / "x")]) == 2  # no results.json: one line
    assert "not a campaign folder" in capsys.readouterr().err


def test_the_campaign_report_renders_in_a_headless_browser(tmp_path, fmu_dir):
    """What a user sees: the HTML page, with its tables and figures, in Chromium."""
    import shutil

    browser = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if browser is None:
        pytest.skip("no headless browser (apt-get install chromium; .ci/run installs it)")
    from matplotlib.image import imread

    from armcosim.evaluation.campaign_report import write_campaign_report

    run_campaign(str(_mini(tmp_path)), tmp_path / "c", sweep={"controller.K3": [3.0, 4.0]}, monte_carlo=2,
                 fmu_dir=str(fmu_dir), progress=lambda s: None)
    page = write_campaign_report(tmp_path / "c", tmp_path / "r")
    shot = tmp_path / "shot.png"
    res = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                          "--window-size=1100,2400", f"--screenshot={shot}", page.as_uri()],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and shot.is_file(), res.stderr[-800:]
    pixels = imread(shot)
    assert pixels.shape[:2] == (2400, 1100)
    rows_drawn = (pixels[:, :, :3].std(axis=1) > 0.02).sum()  # pixel rows with something on them
    assert rows_drawn > 1000, rows_drawn  # the tables and both figures, not a blank or broken page


@pytest.mark.parametrize("engine", ["local", "dask"])
def test_with_a_store_the_workers_write_the_logs_there_and_a_rerun_finds_them(tmp_path, fmu_dir, engine):
    store = tmp_path / "store"
    kwargs = {"monte_carlo": 2, "engine": engine, "fmu_dir": str(fmu_dir), "progress": lambda s: None,
              "store": f"file://{store}"}
    table = run_campaign(str(_mini(tmp_path)), tmp_path / "c", **kwargs)
    rows = json.loads((table.parent / "results.json").read_text())
    assert sorted(r["log"] for r in rows) == [f"file://{store}/mini_0000.mcap", f"file://{store}/mini_0001.mcap"]
    assert not list((tmp_path / "c").glob("*.mcap")) and sorted(p.name for p in store.iterdir()) == [
        "mini_0000.mcap", "mini_0001.mcap"]  # nothing half-written left (.part)
    from armcosim.mcaplog import read_log

    assert read_log(store / "mini_0000.mcap").topics["plant"]["time"].size == 500
    lines = []
    run_campaign(str(_mini(tmp_path)), tmp_path / "c", **{**kwargs, "progress": lines.append})
    assert any("resuming: 2 of 2 runs already done" in str(line) for line in lines)  # found in the store
    (store / "mini_0001.mcap").unlink()
    run_campaign(str(_mini(tmp_path)), tmp_path / "c", **{**kwargs, "progress": lines.append})
    assert (store / "mini_0001.mcap").is_file()  # the missing one ran again


def test_a_run_writes_its_log_in_place_on_this_machine_and_copies_it_to_a_remote_store(tmp_path, fmu_dir):
    """A LocalCluster's worker is given -o and writes the log there as a local worker does: no bytes
    travel back. A remote store (here fsspec's in-memory one) gets the whole log through a scratch
    folder; with neither, the bytes go back to the client. All three hold the same samples."""
    import fsspec
    import numpy as np

    from armcosim import scenario
    from armcosim.builder.native import scenario_fmus
    from armcosim.campaign.runs import run_shipped
    from armcosim.campaign.shipping import bundle
    from armcosim.mcaplog import read_log

    sc = scenario.load(_mini(tmp_path))
    scenario_fmus(sc, fmu_dir)
    b, task = bundle(sc, Path(fmu_dir)), points({}, 1, sc.seed)[0]
    (tmp_path / "o").mkdir()
    row, data = run_shipped(b, task, out_dir=str(tmp_path / "o"))
    assert data == b"" and row["log"] == "mini_0000.mcap" and row["checks_passed"]
    row, data = run_shipped(b, task)
    assert row["log"] == "mini_0000.mcap" and len(data)
    # the log travels beside Dask's message, as a frame of its own (not copied into the pickle),
    # and the worker's memory accounting counts its bytes
    from dask.sizeof import sizeof
    from distributed.protocol.serialize import merge_and_deserialize, serialize_and_split

    header, frames = serialize_and_split([(row, data)])
    size = memoryview(data).nbytes
    assert sizeof([(row, data)]) >= size
    sizes = sorted(memoryview(f).nbytes for f in frames)
    assert size > 50_000 and sizes[-1] == size and sum(sizes[:-1]) < 10_000, sizes
    [(_, received)] = merge_and_deserialize(header, frames)
    assert memoryview(received).nbytes == size
    (tmp_path / "back.mcap").write_bytes(received)
    row, data = run_shipped(b, task, store="memory://runs")
    assert data == b"" and row["log"] == "memory://runs/mini_0000.mcap"
    fs = fsspec.filesystem("memory")
    assert not fs.exists("/runs/mini_0000.mcap.part")
    (tmp_path / "remote.mcap").write_bytes(fs.cat_file("/runs/mini_0000.mcap"))
    logs = [read_log(tmp_path / "o" / "mini_0000.mcap"), read_log(tmp_path / "back.mcap"),
            read_log(tmp_path / "remote.mcap")]
    assert logs[0].topics["plant"]["time"].size == 500
    for log in logs[1:]:
        assert not log.problems and all(np.array_equal(log.topics["plant"][k], logs[0].topics["plant"][k])
                                        for k in logs[0].topics["plant"])


def test_a_local_cluster_starts_its_workers_without_the_dashboards_profiler_and_monitor(tmp_path, monkeypatch):
    """No dashboard shows them, and both cost every run CPU (benchmarks/bench_local_cluster_config.py);
    nor with the nanny's fixed malloc trim threshold (35-50 % of a run's CPU,
    benchmarks/bench_malloc_thresholds.py), which the nanny also wrote into this process's own
    environment, for the workers of a local campaign after it. Without the variable glibc's
    sliding threshold still began at 128 KiB: 2400 page faults a run against 180 widened."""
    import dask
    from test_malloc_thresholds import PROBE

    from armcosim.campaign.on_dask import LOCAL_CLUSTER_CONFIG, dask_client

    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    client, cluster, _ = dask_client(1, None)

    def mmapped() -> bool:  # whether a 1 MiB allocation on the worker is an mmap of its own
        probe: dict = {}
        exec(PROBE, probe)  # noqa: S102 - the test's own probe, run on the worker
        return probe["mmapped"]()

    try:
        seen = client.run(lambda: {k: dask.config.get(k) for k in LOCAL_CLUSTER_CONFIG})
        environ = client.run(lambda: sorted(k for k in os.environ if k.startswith("MALLOC_")))
        widened = client.run(mmapped)
    finally:
        client.close()
        cluster.close()
    assert list(seen.values()) == [{"distributed.worker.profile.enabled": False,
                                    "distributed.admin.system-monitor.interval": "5s",
                                    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}]
    assert list(environ.values()) == [[]]
    # and glibc's thresholds widened from the worker's start (its preload), as a local pool's worker's
    assert list(widened.values()) == [False]
    assert "MALLOC_TRIM_THRESHOLD_" not in os.environ
    assert dask.config.get("distributed.worker.profile.enabled") is True  # this process's config is untouched


def test_a_store_that_cannot_be_written_is_one_line(tmp_path, fmu_dir, capsys):
    from armcosim.cli import main

    (tmp_path / "file").write_text("x")
    code = main(["campaign", str(_mini(tmp_path)), "-o", str(tmp_path / "c"), "--fmus", str(fmu_dir),
                 "--store", str(tmp_path / "file" / "sub")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--store" in err[0] and "cannot be written" in err[0]


def test_the_readme_cluster_example_runs_against_a_localhost_cluster(tmp_path, fmu_dir):
    """The README's "Running on a cluster" commands, as written (HOST = 127.0.0.1): a scheduler,
    two workers, the campaign of the built-in fig10 through them."""
    import os
    import shlex
    import socket
    from pathlib import Path


    with socket.socket() as probe:
        if probe.connect_ex(("127.0.0.1", 8786)) == 0:
            pytest.skip("port 8786 (the README's scheduler port) is in use here")
    text = Path(__file__).resolve().parents[1].joinpath("README.md").read_text(encoding="utf-8")
    block = text.split("### Running on a cluster", 1)[1].split("```bash", 1)[1].split("```", 1)[0]
    lines = [line.split("  #")[0].strip().replace("HOST", "127.0.0.1") for line in block.strip().splitlines()]
    assert [shlex.split(line)[:2] for line in lines] == [["dask", "scheduler"], ["dask", "worker"],
                                                          ["armcosim", "campaign"]]
    # the FMUs: the session's user FMU folder (ARMCOSIM_FMUS), built already
    background = [line.removesuffix("&") + " >>cluster.log 2>&1 &" for line in lines[:2]]  # scheduler, workers
    script = "\n".join([*background, lines[2], "rc=$?", "kill $(jobs -p) 2>/dev/null; wait", "exit $rc"])
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ['PATH']}"}
    res = subprocess.run(["bash", "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=300, env=env)
    assert res.returncode == 0, (res.stdout[-1000:], res.stderr[-1000:],
                                 (tmp_path / "cluster.log").read_text()[-1000:])
    rows = {float(r["controller.K3"]): r for r in csv.DictReader(open(tmp_path / "runs" / "results.csv"))}
    assert sorted(rows) == [3.0, 4.0]
    assert all(r["completed"] == "True" and (tmp_path / "runs" / r["log"]).is_file() for r in rows.values())
    assert rows[4.0]["checks_passed"] == "True" and rows[3.0]["checks_passed"] == "False"
    assert rows[3.0]["checks_failed"].startswith("error: nominal")
    assert "2 runs: 1 completed and passed their checks, 1 did not" in res.stdout


def test_every_check_the_evaluators_make_has_a_unit():
    """Read from the evaluators' source: each CheckResult's name (a literal, or 'error: PHASE') has
    an entry in results.UNITS, so a campaign row can name the unit of every check's value."""
    import ast
    from pathlib import Path

    import armcosim.evaluation as evaluation
    from armcosim.evaluation.results import UNITS

    names = set()
    for path in Path(evaluation.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "CheckResult" and node.args:
                first = node.args[0]
                if isinstance(first, ast.Constant):
                    names.add(first.value)
                elif isinstance(first, ast.JoinedStr):  # f"error: {phase}"
                    names.add(first.values[0].value.split(":")[0])
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "peak_check":  # (log, NAME, ...)
                names.add(node.args[1].value)
    assert len(names) >= 10 and names <= set(UNITS), names - set(UNITS)


def _tiny(directory):
    """A 20-step loop: a campaign of many runs where the runs cost little beside their count."""
    return write_loop(directory, name="tiny", duration=0.02, seed=3, noise=1e-10, design="", rate="",
                      human='{ kind = "sine", amplitude = 5.0, frequency = 1.0 }')


@pytest.mark.parametrize("engine, kind, workers, runs", [("local", "python", 1, 160), ("dask", "native", 2, 320)])
def test_a_campaign_of_more_than_three_pools_worth_of_runs_per_worker_finishes(tmp_path, fmu_dir, engine, kind,
                                                                               workers, runs):
    """Over 3 × 50 runs per worker: the local pool of the pythonfmu kind is replaced every 50 runs
    per worker (memory), which ProcessPoolExecutor's max_tasks_per_child did with a deadlock at the
    first replacement (CPython gh-115634: the campaign stopped for good at row 50)."""
    from armcosim.campaign.local_pool import RUNS_PER_WORKER

    assert runs >= 3 * RUNS_PER_WORKER * workers
    proc = subprocess.run([sys.executable, "-m", "armcosim", "campaign", str(_tiny(tmp_path)), "--monte-carlo",
                           str(runs), "--workers", str(workers), "--engine", engine, "--fmu-kind", kind, "-o",
                           str(tmp_path / "c"), "--fmus", str(fmu_dir)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stderr == ""  # no warning noise from Dask or matplotlib in a normal campaign
    rows = json.loads((tmp_path / "c" / "results.json").read_text())
    assert len(rows) == runs and all(r["completed"] for r in rows)
    assert sorted(r["seed"] for r in rows) == list(range(3, 3 + runs))


def test_sigterm_ends_a_local_campaign_past_its_first_pool(tmp_path, fmu_dir):
    """SIGTERM once the first pool (50 runs on one worker) has been replaced: exit 130, every run
    done has its row and its log. 1000 runs: with 200, the runs (20 steps each) once all ended
    between the progress line the test waits for and the signal."""
    import signal

    proc = subprocess.Popen([sys.executable, "-m", "armcosim", "campaign", str(_tiny(tmp_path)), "--monte-carlo",
                             "1000", "--workers", "1", "--fmu-kind", "python", "-o", str(tmp_path / "c"), "--fmus",
                             str(fmu_dir)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for line in proc.stdout:  # wait for the state: more rows than one pool holds
        done = re.search(r"(\d+)/1000 runs done", line)
        if done and int(done.group(1)) > 55:
            break
    else:
        pytest.fail("the campaign ended before the state the test waits for")
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    rows = list(csv.DictReader(open(tmp_path / "c" / "results.csv")))
    assert 55 < len(rows) < 1000 and all(r["completed"] == "True" for r in rows)
    assert sorted(p.name for p in (tmp_path / "c").glob("*.mcap")) == sorted(r["log"] for r in rows)


@pytest.mark.parametrize("store, message", [
    ("memory://runs", "lives in each worker's memory"),
    ("", "give a folder or a URL"),
    ("file://runs", "needs an absolute path"),
])
def test_a_store_whose_logs_would_not_outlive_the_workers_is_refused(tmp_path, fmu_dir, capsys, store, message):
    """memory:// rows pointed at logs gone with the workers; '' and file://runs wrote into the
    current folder. Refused before anything runs, one line, exit 2."""
    code = main(["campaign", str(_mini(tmp_path)), "-o", str(tmp_path / "c"), "--fmus", str(fmu_dir),
                 "--store", store])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0], err
    assert not (tmp_path / "c").exists() and not (Path.cwd() / "runs").exists()


@pytest.mark.parametrize("engine, signal_name", [("local", "SIGINT"), ("dask", "SIGINT"), ("dask", "SIGTERM")])
def test_a_signal_to_the_process_group_records_every_finished_run_and_prints_one_line(tmp_path, fmu_dir, engine,
                                                                                       signal_name):
    """Ctrl-C reaches the workers too: an idle one printed a KeyboardInterrupt traceback, a busy
    one cut its run short; a LocalCluster's worker died of it, and the scheduler and a bug of
    distributed's sync() printed 30-100 lines. The workers leave the signal to the campaign: every
    log has its row, and stderr has one line."""
    import os
    import signal

    longer = write_loop(tmp_path, name="longer", duration=20.0, seed=3, noise=1e-10, design="", rate="",
                        human='{ kind = "sine", amplitude = 5.0, frequency = 1.0 }')
    proc = subprocess.Popen([sys.executable, "-m", "armcosim", "campaign", str(longer), "--monte-carlo", "1000",
                             "-o", str(tmp_path / "c"), "--fmus", str(fmu_dir), "--workers", "2", "--engine", engine],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    # a few runs are done: the campaign is under way. Its progress comes as a line every 5 s (no
    # terminal): 1000 runs, so that the campaign is still under way at its second line
    for line in proc.stdout:
        done = re.search(r"(\d+)/1000 runs done", line)
        if done and int(done.group(1)) >= 3:
            break
    else:
        pytest.fail("the campaign ended before the state the test waits for")
    os.killpg(proc.pid, getattr(signal, signal_name))
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert len(err.strip().splitlines()) == 1 and "campaign interrupted" in err, err
    rows = list(csv.DictReader(open(tmp_path / "c" / "results.csv")))
    assert 3 <= len(rows) < 1000 and all(r["completed"] == "True" for r in rows)
    assert sorted(p.name for p in (tmp_path / "c").glob("*.mcap")) == sorted(r["log"] for r in rows)
    assert not list((tmp_path / "c").glob(".*.part"))


def test_a_local_clusters_workers_drop_only_the_teardown_noise_they_log(capsys, monkeypatch):
    """A LocalCluster's worker (its preload, campaign_signals.dask_setup) drops the two messages
    a campaign's own ending causes (a task cancelled on SIGINT; a last heartbeat to the closed
    scheduler, which CI saw printed after a plain script's table) and nothing else."""
    import logging

    from armcosim.campaign import signals as campaign_signals

    monkeypatch.setattr(campaign_signals, "leave_signals", lambda: None)  # not the test process's signals
    worker = logging.getLogger("distributed.worker")
    state_machine = logging.getLogger("distributed.worker.state_machine")
    handler = logging.StreamHandler()  # on the parent: the state machine's records reach it too
    kept = {lg: list(lg.filters) for lg in (worker, state_machine)}
    worker.addHandler(handler)
    try:
        campaign_signals.dask_setup(None)
        worker.error("Failed to communicate with scheduler during heartbeat.")
        state_machine.warning("Async instruction for <Task pending> ended with CancelledError")
        worker.error("Failed to start worker")
        state_machine.warning("Async instruction for <Task pending> ended with ValueError")
    finally:
        for lg, filters in kept.items():
            lg.filters[:] = filters
        worker.removeHandler(handler)
    err = capsys.readouterr().err
    assert err.splitlines() == ["Failed to start worker", "Async instruction for <Task pending> ended with ValueError"]


@pytest.mark.parametrize("name,parameters", [("fig10", {}), ("fig10", {"controller.K3": 3.0}), ("fig14_2dof", {})])
def test_a_campaign_row_judged_from_memory_has_the_numbers_check_gives_on_the_log(natives, tmp_path, name,
                                                                                  parameters):
    """A run's checks are computed from what it logged, kept in memory, not by reading the log back:
    every verdict, value and limit, and every phase's error, equal to `armcosim check` on the file."""
    from armcosim import scenario
    from armcosim.campaign.runs import run_and_judge
    from armcosim.evaluation.check import run_checks
    from armcosim.evaluation.metrics import phase_stats
    from armcosim.mcaplog import read_log

    sc = scenario.with_duration(scenario.load(name), 12.0 if name == "fig10" else 5.0)  # fig10: two phases
    task = {"index": 0, "point": 0, "seed": sc.seed, "parameters": parameters}
    row = run_and_judge(sc, task, str(tmp_path), str(natives["ArmPlant"].parent), "fmu", True)
    log = read_log(tmp_path / row["log"])
    checks = run_checks(log)
    assert row["checks_passed"] == all(c.passed for c in checks) and (parameters == {}) == row["checks_passed"]
    for c in checks:
        assert row[f"check[{c.name}]"] == c.passed, c.name
        if c.unit:
            assert row[f"check[{c.name}] ({c.unit})"] == c.value or (math.isnan(c.value) and math.isnan(
                row[f"check[{c.name}] ({c.unit})"])), c.name
    for st in phase_stats(log):
        assert row[f"max_error[{st.name}] (rad)"] == st.max_error and row[f"rms_error[{st.name}] (rad)"] == st.rms_error
