"""A campaign on a real Dask cluster whose workers share no disk with the client: a scheduler and
two `dask worker` processes, each in a mount namespace where the client's files (its scenario,
the files it names, its FMUs) are hidden under an empty tmpfs. The runs must still be the user's
own scenario, not a built-in of the same name, and every log must come back to the client."""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from loop_scenario import write_loop

from armcosim.campaign.runner import run_campaign
from armcosim.mcaplog import read_log

DASK = Path(sys.executable).with_name("dask")


def _why_not() -> str | None:
    if os.geteuid() != 0 or not shutil.which("unshare"):
        return "hiding the client's disk from the workers needs root and unshare (util-linux)"
    if not DASK.exists():
        return f"no dask command beside {sys.executable}"
    probe = subprocess.run(["unshare", "-m", "sh", "-c", "mount -t tmpfs none /mnt && umount /mnt"],
                           capture_output=True, text=True)
    if probe.returncode:
        return f"cannot mount a tmpfs in a new mount namespace here: {probe.stderr.strip()}"
    return None


@pytest.fixture()
def cluster(tmp_path_factory):
    """(scheduler address, hidden folder): the workers cannot see anything under the folder."""
    reason = _why_not()
    if reason:
        pytest.skip(reason)
    hidden = tmp_path_factory.getbasetemp()  # the client's scenario, its files and its FMUs live here
    home = Path(tempfile.mkdtemp(prefix="armcosim-cluster-"))  # outside: the scheduler file, the workers' dirs
    sched_file = home / "scheduler.json"
    procs = [subprocess.Popen([str(DASK), "scheduler", "--scheduler-file", str(sched_file), "--port", "0",
                               "--dashboard-address", ":0"], cwd=home, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        for i in range(2):
            wd = home / f"worker{i}"
            wd.mkdir()
            # no C compiler either (none on PATH, CC unset): a worker must run the C stepper it is sent
            script = (f"mount -t tmpfs none {hidden} && unset CC && PATH={DASK.parent} exec {DASK} worker {address} "
                      f"--nworkers 1 --nthreads 1 --local-directory {wd} --no-dashboard")
            procs.append(subprocess.Popen(["unshare", "-m", "sh", "-c", script], cwd=wd,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from dask.distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address, hidden
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs[::-1]:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        shutil.rmtree(home, ignore_errors=True)


def test_a_cluster_that_shares_no_disk_runs_the_users_own_scenario(cluster, tmp_path, fmu_dir):
    address, hidden = cluster
    assert tmp_path.is_relative_to(hidden) and Path(fmu_dir).is_relative_to(hidden)
    user = tmp_path / "my"
    user.mkdir()
    (user / "push.csv").write_text("# time, torque\n0.0, 0.0\n0.25, 4.0\n0.5, 4.0\n")
    # named like the built-in: a worker that fell back to the built-in fig10 would run 40 s, not 0.5 s
    base = write_loop(user, name="fig10", duration=0.5, seed=3, noise=1e-10, design="", rate="",
                      human='{ kind = "csv", file = "push.csv" }')
    base.rename(user / "common.toml")
    (user / "fig10.toml").write_text('base = "common.toml"\n[fmus.controller.parameters]\nK3 = 3.0\n')
    from dask.distributed import Client

    with Client(address) as client:  # the workers really cannot see the client's files
        seen = client.run(os.path.exists, str(user / "fig10.toml"))
        assert len(seen) == 2 and not any(seen.values())
        assert not any(client.run(os.path.exists, str(fmu_dir)).values())
        assert not any(client.run(shutil.which, "cc").values()) and not any(client.run(shutil.which, "gcc").values())
    out = tmp_path / "campaign"
    table = run_campaign(str(user / "fig10.toml"), out, sweep={"controller.K3": [2.0, 4.0]}, monte_carlo=2,
                         engine="dask", scheduler=address, fmu_dir=str(fmu_dir), progress=lambda s: None)
    rows = list(csv.DictReader(open(table)))
    assert len(rows) == 4 and all(r["completed"] == "True" and r["checks_passed"] == "True" for r in rows), rows
    for r in rows:
        log = read_log(out / r["log"])  # came back from a worker to the client's -o
        assert not log.problems and log.topics["plant"]["time"].size == 500
        tau = log.signal("plant.tau")
        assert tau[-1] == pytest.approx(4.0) and tau[0] == 0.0  # the user's CSV, carried to the worker
        assert json.loads(log.info["parameters"]) == {"controller.K3": float(r["controller.K3"])}
        assert log.metadata["result"]["loop"] == "native"  # the client's C stepper, shipped with the FMUs


def test_a_store_only_the_workers_see_is_one_line_at_the_first_run_not_all_passed(cluster, tmp_path, fmu_dir):
    """--store under a folder the workers have a private tmpfs over: each wrote its log where the
    client cannot read it, and the campaign said 'all passed' with every log lost."""
    address, hidden = cluster
    store = tmp_path / "store"  # under the hidden folder: the workers write into their own tmpfs
    res = subprocess.run([sys.executable, "-m", "armcosim", "campaign",
                          str(write_loop(tmp_path, name="mini", duration=0.2, seed=3, noise=1e-10, design="", rate="")),
                          "-o", str(tmp_path / "c"), "--scheduler", address, "--store", str(store),
                          "--monte-carlo", "4", "--fmus", str(fmu_dir)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 2, res.stdout + res.stderr
    line = res.stderr.strip().splitlines()[-1]
    assert line.startswith(f"armcosim: error: --store {store}: run ") and "this client cannot read it at" in line
    rows = json.loads((tmp_path / "c" / "results.json").read_text())
    assert rows == []  # no run recorded as done with a log nobody can read
