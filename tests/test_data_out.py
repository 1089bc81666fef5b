"""A log's data out (CSV, Parquet, pandas, a plot of any field) and what a log says about itself."""

from __future__ import annotations

import datetime
import hashlib
import json
import shutil
import socket
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from loop_scenario import write_loop

from armcosim import provenance, scenario
from armcosim.cli import main
from armcosim.cosim import master
from armcosim.mcaplog import read_log

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def log(fmu_dir, tmp_path_factory):
    folder = tmp_path_factory.mktemp("data-out")
    path = write_loop(folder, name="dataout", duration=0.5, seed=3, noise=1e-10, design="")
    return read_log(master.run(scenario.load(path), folder, fmu_dir).log_path)


def test_csv_has_a_units_row_and_numbers_that_read_back_to_the_bit(log, tmp_path, capsys):
    out = tmp_path / "t.csv"
    assert main(["export", str(log.path), "-o", str(out), "--channels", "plant", "controller.u"]) == 0
    rows = out.read_text().splitlines()
    names, units = rows[0].split(","), rows[1].split(",")
    plant = [f"plant.{f}" for f in log.topics["plant"] if f != "time"]
    assert names == ["time", *plant, "controller.u"]
    assert dict(zip(names, units, strict=True))["time"] == "s"
    assert dict(zip(names, units, strict=True))["plant.theta"] == "rad"
    assert dict(zip(names, units, strict=True))["controller.u"] == "N.m"
    data = np.array([[float(v) for v in r.split(",")] for r in rows[2:]])
    assert data.shape == (log.topics["plant"]["time"].size, len(names))
    assert np.array_equal(data[:, 0], log.time("plant"))
    assert np.array_equal(data[:, names.index("plant.theta")], log.signal("plant.theta"))
    assert np.array_equal(data[:, -1], log.signal("controller.u"))
    assert main(["export", str(log.path), "-o", str(out), "--channels", "plant.theta", "--every", "7"]) == 0
    assert len(out.read_text().splitlines()) == 2 + len(range(0, log.time("plant").size, 7))


def test_parquet_carries_the_units_in_its_schema(log, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet", reason="Parquet export needs pyarrow (the data extra)")
    out = tmp_path / "t.parquet"
    assert main(["export", str(log.path), "-o", str(out)]) == 0
    table = pq.read_table(out)
    every = [f"{t}.{f}" for t, d in log.topics.items() for f in d if f != "time"]
    assert table.column_names == ["time", *every]
    assert table.schema.field("plant.theta").metadata == {b"unit": b"rad"}
    assert table.schema.field("time").metadata == {b"unit": b"s"}
    assert table.schema.metadata[b"armcosim.run.scenario"] == b"dataout"
    assert np.array_equal(table.column("controller.u").to_numpy(), log.signal("controller.u"))
    every7 = tmp_path / "every7.parquet"  # a strided selection, written whole
    assert main(["export", str(log.path), "-o", str(every7), "--channels", "plant.theta", "--every", "7"]) == 0
    assert np.array_equal(pq.read_table(every7).column("plant.theta").to_numpy(), log.signal("plant.theta")[::7])
    # made from the arrays' buffers: pyarrow's conversion would have imported pandas (0.3 s)
    code = ("import sys; from armcosim.cli import main; "
            f"main(['export', {str(log.path)!r}, '-o', {str(tmp_path / 'again.parquet')!r}]); "
            "print('pandas' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO)
    assert out.stdout.strip().splitlines()[-1] == "False"


CAMPAIGN_ROWS = [  # every kind of column a campaign's table has, each with its gaps
    {"index": 0, "completed": True, "law": "sine", "max_error[a] (rad)": 0.25, "note": "ünïcode ✓", "n": 3},
    {"index": 1, "completed": False, "law": 2.5, "max_error[a] (rad)": float("nan"), "note": "", "n": None},
    {"index": 2, "completed": None, "max_error[a] (rad)": None, "n": -(2 ** 62)},
    {"index": 3, "completed": "", "law": "", "max_error[a] (rad)": 1, "note": None, "n": ""},
]


def test_the_results_parquet_holds_what_pyarrows_own_conversion_makes_of_the_rows(tmp_path):
    pa = pytest.importorskip("pyarrow", reason="results.parquet needs pyarrow (the data extra)")
    import pyarrow.parquet as pq

    from armcosim.evaluation.export import _column_type, write_results_parquet

    table = pq.read_table(write_results_parquet(CAMPAIGN_ROWS, tmp_path / "r.parquet", {"scenario": "x"}))
    table.validate(full=True)
    assert table.column_names == ["index", "completed", "law", "max_error[a] (rad)", "note", "n"]
    kinds = {"index": pa.int64(), "completed": pa.bool_(), "law": pa.string(), "max_error[a] (rad)": pa.float64(),
             "note": pa.string(), "n": pa.int64()}
    for name, kind in kinds.items():
        values = [r.get(name) for r in CAMPAIGN_ROWS]
        assert _column_type(values) == kind and table.schema.field(name).type == kind
        expected = pa.array([None if v == "" and kind != pa.string() else
                             (str(v) if kind == pa.string() and v is not None else
                              float(v) if kind == pa.float64() and v is not None else v) for v in values], kind)
        got = table.column(name).combine_chunks()
        assert got.is_null().equals(expected.is_null()), name
        assert repr(got.to_pylist()) == repr(expected.to_pylist()), name  # repr: a nan equals a nan
    assert table.column("law").to_pylist() == ["sine", "2.5", None, ""]
    assert table.column("note").to_pylist() == ["ünïcode ✓", "", None, None]
    assert table.column("n").to_pylist() == [3, None, -(2 ** 62), None]
    assert table.schema.field("max_error[a] (rad)").metadata == {b"unit": b"rad"}
    assert table.schema.metadata == {b"armcosim.campaign.scenario": b"x"}


def test_writing_the_results_parquet_leaves_pandas_unimported(tmp_path):
    """pyarrow's conversion of Python values imports pandas (a quarter of a second): a campaign's
    table is made from buffers instead, so its end does not wait for that import."""
    pytest.importorskip("pyarrow", reason="results.parquet needs pyarrow (the data extra)")
    code = ("import sys, json; from armcosim.evaluation.export import write_results_parquet; "
            f"rows = json.loads(sys.argv[1]); write_results_parquet(rows, {str(tmp_path / 'r.parquet')!r}); "
            "print('pandas' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code, json.dumps(CAMPAIGN_ROWS[:2])], capture_output=True, text=True,
                         check=True, cwd=REPO)
    assert out.stdout.strip() == "False" and (tmp_path / "r.parquet").stat().st_size > 0


def test_a_run_log_as_a_dataframe_and_its_short_repr(log):
    pytest.importorskip("pandas", reason="RunLog.to_pandas needs pandas (the data extra)")
    df = log.to_pandas()
    assert df.index.name == "time" and np.array_equal(df.index.to_numpy(), log.time("plant"))
    assert np.array_equal(df["plant.omega"].to_numpy(), log.signal("plant.omega"))
    assert df.shape[1] == sum(len(d) - 1 for d in log.topics.values())
    assert df.attrs["units"]["plant.omega"] == "rad/s"
    text = repr(log)
    assert len(text) < 300 and "dataout" in text and f"samples={log.time('plant').size}" in text


def _png_size(path: Path) -> tuple[int, int]:
    return struct.unpack(">II", path.read_bytes()[16:24])


def test_plot_draws_one_panel_per_unit(log, tmp_path):
    out = tmp_path / "f" / "p.png"
    assert main(["plot", str(log.path), "plant.theta", "controller.theta_d", "controller.u", "-o", str(out)]) == 0
    # two units (rad, N.m): 2.2 + 2 × 2.0 in at 110 dpi; one unit more adds a panel (2.0 in)
    assert _png_size(out) == (990, 682)
    assert main(["plot", str(log.path), "plant.*", "-o", str(out)]) == 0
    units = {log.fields("plant")[f].unit for f in log.topics["plant"] if f != "time"}
    assert len(units) >= 3 and _png_size(out)[1] == round((2.2 + 2.0 * len(units)) * 110)


@pytest.mark.parametrize("argv, message", [
    (["export", "LOG", "-o", "t.txt"], "-o t.txt: the file must end in .csv or .parquet"),
    (["export", "LOG", "-o", "t.csv", "--channels", "nope"], "--channels 'nope': matches no field of"),
    (["export", "LOG", "-o", "t.csv", "--every", "0"], "--every 0: must be an integer >= 1"),
    (["plot", "LOG", "plant.theta", "-o", "p.pdf"], "-o p.pdf: the figure must end in .png"),
    (["plot", "missing.mcap", "plant.theta", "-o", "p.png"], "log 'missing.mcap' not found"),
    (["run", "fig10", "--bogus"], "unrecognized arguments: --bogus (see 'armcosim run --help')"),
])
def test_bad_input_to_the_data_commands_is_one_line(log, tmp_path, monkeypatch, capsys, argv, message):
    monkeypatch.chdir(tmp_path)
    argv = [str(log.path) if a == "LOG" else a for a in argv]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("armcosim: error: ") and message in err[0], err
    assert not list(tmp_path.iterdir())


def test_the_log_names_its_fmus_by_digest_its_commit_host_and_date(log):
    info = log.info
    fmus = json.loads(info["fmus"])
    assert sorted(fmus) == ["controller", "plant"]
    for name, entry in fmus.items():
        assert entry["kind"] == json.loads(info["kinds"])[name] == "native"
        assert entry["file"] == {"plant": "ArmPlant.fmu", "controller": "ArmController.fmu"}[name]
    assert info["host"] == socket.gethostname()
    stamp = datetime.datetime.strptime(info["date"], "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=datetime.timezone.utc)
    assert abs((datetime.datetime.now(datetime.timezone.utc) - stamp).total_seconds()) < 3600
    assert info["commit"] == (provenance.commit() or "")


def test_the_digests_are_those_of_the_fmu_files_that_ran(fmu_dir, tmp_path):
    from armcosim.builder.native import scenario_fmus

    path = write_loop(tmp_path, name="digest", duration=0.05, seed=3, noise=1e-10, design="")
    sc = scenario.load(path)
    ran = read_log(master.run(sc, tmp_path, fmu_dir).log_path)
    files = scenario_fmus(sc, fmu_dir, build=False)
    assert {n: e["sha256"] for n, e in json.loads(ran.info["fmus"]).items()} == {
        n: hashlib.sha256(p.read_bytes()).hexdigest() for n, p in files.items()}


@pytest.mark.skipif(not (REPO / ".git").exists() or shutil.which("git") is None,
                    reason="the commit is read from a git checkout: this one is not (or git is missing)")
def test_version_names_the_commit_of_a_git_checkout():
    head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()
    out = subprocess.run([sys.executable, "-m", "armcosim", "--version"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == f"armcosim {provenance.__version__} (commit {head[:12]})"


def test_report_refuses_a_file_that_is_no_log_before_any_work(tmp_path, capsys, monkeypatch):
    """`report fig10.png` computed the design (seconds) before rejecting the file."""
    from armcosim.design import pipeline

    png = tmp_path / "fig10.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(64))
    monkeypatch.setattr(pipeline, "design_controller", lambda *a, **k: pytest.fail("the design was computed first"))
    assert main(["report", str(png), "-o", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"armcosim: error: {png} is not an MCAP file (it does not start with the MCAP magic)"]
    assert not (tmp_path / "r").exists()


def test_each_schema_names_its_fields_units_as_ros2msg_comments(log):
    """Read with the mcap library, as any MCAP tool reads it: every field's line carries the unit
    its FMU declares and its causality."""
    from mcap.reader import make_reader

    with open(log.path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    by_topic = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
    for topic, schema in by_topic.items():
        described = log.fields(topic.lstrip("/"))
        lines = schema.data.decode().splitlines()
        assert [line.split()[1] for line in lines] == [f for f in log.topics[topic.lstrip("/")] if f != "time"]
        for line in lines:
            name = line.split()[1]
            info = described[name]
            expected = ", ".join(x for x in (info.unit, info.causality) if x)
            assert line == f"float64 {name}  # {expected}", line
