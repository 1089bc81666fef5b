"""A log as Foxglove reads it: Foxglove's TypeScript MCAP reader (@mcap/core, with its lz4
decompressor) and ros2msg parser (@foxglove/rosmsg), under Node.js.

The packages are installed with npm into pytest's cache folder once (the versions pinned in
tests/foxglove/package.json); without node and npm, or without the npm registry, the test says so in
its skip reason (.ci/run installs node and npm)."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent / "foxglove"


@pytest.fixture(scope="module")
def foxglove_reader(request, tmp_path_factory) -> Path:
    if not shutil.which("node") or not shutil.which("npm"):
        pytest.skip("Node.js and npm are needed to run Foxglove's TypeScript readers (.ci/run installs them)")
    cache = getattr(request.config, "cache", None)  # none under -p no:cacheprovider: installed afresh then
    folder = Path(cache.mkdir("foxglove-readers")) if cache is not None else tmp_path_factory.mktemp("foxglove")
    for name in ("package.json", "read_log.mjs"):
        shutil.copyfile(HERE / name, folder / name)
    if not (folder / "node_modules" / "@mcap" / "core").is_dir():
        res = subprocess.run(["npm", "install", "--no-audit", "--no-fund", "--silent"], cwd=folder,
                             capture_output=True, text=True, timeout=300)
        if res.returncode:
            pytest.skip(f"npm could not install Foxglove's readers here: {' '.join(res.stderr.split())[:300]}")
    return folder / "read_log.mjs"


def test_foxglove_reads_every_channel_its_units_and_the_run_metadata(foxglove_reader, fmu_dir, tmp_path):
    from armcosim import scenario
    from armcosim.cosim import master
    from armcosim.mcaplog import read_log

    log = read_log(master.run(scenario.with_duration(scenario.load("fig10"), 2.0), tmp_path, fmu_dir).log_path)
    res = subprocess.run(["node", str(foxglove_reader), str(log.path)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    seen = json.loads(res.stdout)
    assert sorted(seen["channels"]) == sorted(f"/{t}" for t in log.topics)
    for topic, data in log.topics.items():
        ch = seen["channels"][f"/{topic}"]
        assert ch["encoding"] == "ros2msg" and ch["messageEncoding"] == "cdr"
        assert ch["fields"] == [[f, "float64"] for f in data if f != "time"]
        assert ch["messages"] == data["time"].size == 2000
        units = {name: info["unit"] for name, info in json.loads(ch["metadata"]["armcosim.fields"]).items()}
        assert units == {name: info.unit for name, info in log.fields(topic).items()}
        first = np.array(ch["first"]["values"])
        assert np.array_equal(first, [data[f][0] for f in data if f != "time"])  # the same bits
        assert ch["first"]["logTime"] == 0
    assert seen["metadata"]["run"]["scenario"] == "fig10" and seen["metadata"]["run"]["duration"] == "2.0"
