"""``quadii fly --live``: a real WebSocket client sees the flight while it runs.

``quadii fly --sim --lockstep --live --live-port 0`` (a free port, printed on stderr) against the
loopback vehicle; the client (the ``websockets`` library, speaking the Foxglove WebSocket
protocol: subscribe, then binary message frames ``0x01 | subscription u32 | time u64 | JSON``)
subscribes to the pose, the transform and the path, decodes them, checks them against the
log's schemas and sees the vehicle climb. The same flight's log then holds the transform and the
path beside the pose.
"""

from __future__ import annotations

import asyncio
import json
import math
import re
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

import jsonschema
import pytest

from quadii.flightlog import read_log
from quadii.flightlog.topics import TOPICS

from .conftest import ROOT

pytestmark = pytest.mark.integration

WATCHED = ("/vehicle/pose", "/vehicle/tf", "/vehicle/path")


async def _watch(url: str, until_z_m: float, timeout_s: float) -> dict[str, list[dict[str, Any]]]:
    """Subscribe to WATCHED; collect decoded messages until a pose at or above ``until_z_m`` and a
    path came (a pose above -inf: the first of each)."""
    import websockets
    from websockets.typing import Subprotocol

    got: dict[str, list[dict[str, Any]]] = {t: [] for t in WATCHED}
    async with websockets.connect(url, subprotocols=[Subprotocol("foxglove.sdk.v1"),
                                                     Subprotocol("foxglove.websocket.v1")]) as ws:
        by_sub: dict[int, str] = {}
        schemas: dict[str, str] = {}

        async def run() -> None:
            while True:
                frame = await ws.recv()
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg["op"] == "advertise":
                        wanted = [c for c in msg["channels"] if c["topic"] in WATCHED]
                        subs = []
                        for c in wanted:
                            sub_id = len(by_sub) + 100
                            by_sub[sub_id] = c["topic"]
                            schemas[c["topic"]] = c["schemaName"]
                            subs.append({"id": sub_id, "channelId": c["id"]})
                        if subs:
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    continue
                assert frame[0] == 0x01, f"opcode {frame[0]}"
                sub_id, _stamp_ns = struct.unpack_from("<IQ", frame, 1)
                topic = by_sub[sub_id]
                got[topic].append(json.loads(frame[13:]))
                poses = got["/vehicle/pose"]
                if got["/vehicle/path"] and got["/vehicle/tf"] and poses and \
                        poses[-1]["pose"]["position"]["z"] >= until_z_m:
                    return

        await asyncio.wait_for(run(), timeout_s)
        assert schemas == {t: TOPICS[t].schema_name for t in WATCHED}
    return got


def test_a_websocket_client_decodes_the_pose_transform_and_path_while_it_flies(tmp_path: Path) -> None:
    log = tmp_path / "live.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "quadii.cli", "fly", "--sim", "--lockstep", "--duration", "3",
                             "--live", "--live-port", "0", "--log", str(log), "--json"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        got = asyncio.run(_watch(_live_url(proc.stderr), until_z_m=0.3, timeout_s=120.0))
        out, err = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert json.loads(out)["outcome"] == "completed"
    for topic, messages in got.items():
        validator = jsonschema.Draft202012Validator(TOPICS[topic].schema)
        for payload in messages[-20:]:
            validator.validate(payload)
    tf = got["/vehicle/tf"][-1]
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("world", "base_link")
    # the body frame follows the vehicle: the transform is the pose of the same sample
    same = [p for p in got["/vehicle/pose"] if p["timestamp"] == tf["timestamp"]]
    assert same and same[0]["pose"]["position"] == tf["translation"]
    assert same[0]["pose"]["orientation"] == tf["rotation"]
    assert max(p["pose"]["position"]["z"] for p in got["/vehicle/pose"]) > 0.3      # seen while flying

    data = read_log(log)
    poses, tfs, paths = (data.payloads(t) for t in WATCHED)
    assert len(tfs) == len(poses) > 100
    positions = [p["position_m"] for p in data.payloads("/vehicle/local_position")]
    last = paths[-1]["poses"]
    assert 50 <= len(last) <= 101                  # the last 10 s at 10 Hz
    end = last[-1]["position"]
    assert any(abs(end["x"] - x) < 1e-9 and abs(end["y"] - y) < 1e-9 and abs(end["z"] - z) < 1e-9
               for x, y, z in positions[-200:]), "the path ends at a logged position"
    assert len(paths) >= 5                         # about 1 Hz of a ~15 s flight


def test_live_without_a_log_is_refused(tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, "-m", "quadii.cli", "fly", "--sim", "--lockstep", "--live", "--no-log"],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "--live" in done.stderr and "--no-log" in done.stderr


def _live_url(stream: Any) -> str:
    """The ``ws://`` address from a ``... live on ws://127.0.0.1:PORT ...`` line of ``stream``."""
    for line in stream:
        m = re.search(r"live on (ws://127\.0\.0\.1:\d+)", line)
        if m:
            return m.group(1)
    raise AssertionError("no 'live on ws://...' line")


def test_the_sim_streams_its_vehicle_live(tmp_path: Path) -> None:
    """``quadii sim --live``: the vehicle's true state (on the ground, no ground station) reaches a client."""
    proc = subprocess.Popen([sys.executable, "-m", "quadii.cli", "sim", "--connect", "udpin:127.0.0.1:0",
                             "--live", "--live-port", "0", "--duration", "30", "--quiet"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        got = asyncio.run(_watch(_live_url(proc.stdout), until_z_m=-math.inf, timeout_s=60.0))
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    for topic, messages in got.items():
        jsonschema.Draft202012Validator(TOPICS[topic].schema).validate(messages[-1])
    position = got["/vehicle/pose"][-1]["pose"]["position"]
    assert abs(position["z"]) < 0.05 and got["/vehicle/tf"][-1]["child_frame_id"] == "base_link"
