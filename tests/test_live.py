"""A run served live to Foxglove (issue 26): a WebSocket client of Foxglove's protocol receives the
log's channels, subscribes to the plant, decodes its CDR messages and sees θ move, bit for bit
what the log keeps; a client that drops out and one that connects late do not stall the run.

foxglove-sdk's server speaks the protocol under the subprotocol name ``foxglove.sdk.v1``, the
successor name of ``foxglove.websocket.v1`` (the same messages; the SDK refuses the old name): the
client offers both, as Foxglove's app does, and the test says which was agreed."""

from __future__ import annotations

import asyncio
import json
import signal
import socket
import struct
import subprocess
import sys

import numpy as np
import pytest

from armcosim.mcaplog import read_log

websockets = pytest.importorskip("websockets", reason="the live test's client: pip install -e '.[test]' "
                                                      "(.ci/run installs it)")
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01  # the protocol's binary opcode of a message


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def _connect(port: int, proc: subprocess.Popen):
    """A connection once the run serves (it loads the scenario and FMUs first)."""
    while proc.poll() is None:
        try:
            return await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS, max_size=None)
        except OSError:
            await asyncio.sleep(0.05)
    raise AssertionError(f"the run ended before it served: {proc.stderr.read()}")


async def _watch(port: int, proc: subprocess.Popen, topic: str, count: int) -> dict:
    """Advertised channels, then ``count`` decoded messages of ``topic``."""
    ws = await _connect(port, proc)
    channels, got = {}, []
    while len(got) < count:
        frame = await asyncio.wait_for(ws.recv(), 60)
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg["op"] == "advertise":
                channels.update({c["topic"]: c for c in msg["channels"]})
                if topic in channels:
                    await ws.send(json.dumps({"op": "subscribe",
                                              "subscriptions": [{"id": 1, "channelId": channels[topic]["id"]}]}))
        elif frame[0] == MESSAGE_DATA:
            _, sub, log_time = struct.unpack_from("<BIQ", frame)
            assert sub == 1 and frame[13:17] == b"\x00\x01\x00\x00"  # CDR, little-endian
            got.append((log_time, struct.unpack_from(f"<{(len(frame) - 17) // 8}d", frame, 17)))
    return {"ws": ws, "channels": channels, "messages": got, "subprotocol": ws.subprotocol}


def test_a_foxglove_client_sees_the_runs_channels_and_the_arm_move_live(natives, tmp_path):
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "armcosim", "run", "fig10", "--live", str(port), "--duration", "30",
                             "--no-report", "-o", str(tmp_path), "--fmus", str(natives["ArmPlant"].parent)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    async def two_clients():
        first = await _watch(port, proc, "/plant", 30)
        first["ws"].transport.abort()  # a client that drops out without closing (its TCP connection cut) ...
        late = await _watch(port, proc, "/plant", 10)  # ... and one that comes late: both served
        await late["ws"].close()
        return first, late

    try:
        first, late = asyncio.run(two_clients())
        assert proc.poll() is None  # still running: nothing stalled or broke it
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err  # interrupted, its log kept
    assert first["subprotocol"] in SUBPROTOCOLS and out.startswith(f"live: ws://127.0.0.1:{port} ")
    log = read_log(tmp_path / "fig10.mcap")
    assert sorted(first["channels"]) == sorted(f"/{t}" for t in log.topics)
    plant = first["channels"]["/plant"]
    assert plant["encoding"] == "cdr" and plant["schemaEncoding"] == "ros2msg"
    assert plant["schema"].startswith("float64 theta  # rad, output\nfloat64 omega  # rad/s, output")
    fields = [f for f in log.topics["plant"] if f != "time"]
    for got in (first, late):
        times = np.array([t for t, _ in got["messages"]])
        assert np.all(np.diff(times) == 10_000_000)  # 100 Hz: every 10th step of 1 ms
        # the same bits as the log at those times
        at = np.searchsorted(np.round(log.time("plant") * 1e9).astype(np.int64), times)
        for field, values in zip(fields, zip(*(v for _, v in got["messages"]), strict=True), strict=True):
            assert np.array_equal(np.array(values), log.topics["plant"][field][at]), field
    theta = np.array([v[0] for _, v in first["messages"]])
    assert np.ptp(theta) > 1e-3  # the arm moves
    assert late["messages"][0][0] > first["messages"][-1][0]  # the late one sees the run as it is now


def test_a_port_that_cannot_be_served_is_refused_in_one_line_before_any_log(natives, tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        res = subprocess.run([sys.executable, "-m", "armcosim", "run", "fig10", "--live", f"127.0.0.1:{port}",
                              "--no-report", "-o", str(tmp_path), "--fmus", str(natives["ArmPlant"].parent)],
                             capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and res.stderr.startswith(f"armcosim: error: --live 127.0.0.1:{port}: cannot serve")
    assert len(res.stderr.strip().splitlines()) == 1 and not (tmp_path / "fig10.mcap").exists()
    res = subprocess.run([sys.executable, "-m", "armcosim", "run", "fig10", "--live", "host:http", "-o", str(tmp_path)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 2 and "--live 'host:http': use [HOST:]PORT with a port in 1..65535" in res.stderr
