"""`run --foxglove`: the recorder streams its channels live over foxglove-sdk's WebSocket server, read here
by a real WebSocket client speaking Foxglove's protocol (foxglove.sdk.v1, the SDK's name for it)."""

from __future__ import annotations

import json
import struct

import foxglove.messages as fm
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from websockets.sync.client import connect

from dronevla_cli.config import load_platform, load_world
from dronevla_cli.record.recorder import McapRecorder, RecorderError


def _metadata():
    platform, path = load_platform()
    world = load_world(platform, path)
    return {"prompt": "bring me the red cup", "seed": 0, "platform": platform.model_dump(mode="json"),
            "world": world.model_dump(mode="json")}  # fmt: skip


def _frame_transforms_class():
    schema = fm.FrameTransforms.get_schema()
    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


def test_a_foxglove_client_sees_the_channels_and_the_frame_tree_live(tmp_path):
    with McapRecorder(tmp_path / "m.mcap", _metadata(), live_port=0) as rec:
        url = f"ws://127.0.0.1:{rec.live_port}"
        with connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=5) as ws:
            channels = {}
            while "/tf" not in channels:
                msg = json.loads(ws.recv(timeout=5))
                if msg["op"] == "advertise":
                    channels.update({c["topic"]: c for c in msg["channels"]})
            assert {"/meta", "/scene", "/camera/calibration", "/log"} <= set(channels)
            assert channels["/tf"]["schemaName"] == "foxglove.FrameTransforms"
            sub = {"op": "subscribe", "subscriptions": [{"id": 7, "channelId": channels["/tf"]["id"]}]}
            ws.send(json.dumps(sub))
            frame = None
            for i in range(200):  # the subscription takes effect a moment later: fly on until a frame comes
                rec.log_pose("/vehicle/pose", [1.0, 2.0, 1.5 + 0.001 * i], [1.0, 0.0, 0.0, 0.0], t=0.02 * i)
                try:
                    data = ws.recv(timeout=0.05)
                except TimeoutError:
                    continue
                if isinstance(data, bytes) and data[0] == 1:
                    frame = data
                    break
            assert frame is not None
            op, sub_id, _stamp_ns = struct.unpack_from("<BIQ", frame)
            assert sub_id == 7
            tfs = _frame_transforms_class().FromString(frame[13:])
            base = next(t for t in tfs.transforms if t.child_frame_id == "base_link")
            assert (base.translation.x, base.translation.y) == (1.0, 2.0)


def test_a_port_in_use_is_one_clear_error_and_no_log(tmp_path):
    with McapRecorder(tmp_path / "a.mcap", {"prompt": "x"}, live_port=0) as rec:
        with pytest.raises(RecorderError, match=f"port {rec.live_port}"):
            McapRecorder(tmp_path / "b.mcap", {"prompt": "x"}, live_port=rec.live_port)
    assert not (tmp_path / "b.mcap").exists()


def test_run_foxglove_on_a_busy_port_is_exit_2_before_anything_flies(tmp_path):
    from typer.testing import CliRunner

    from dronevla_cli.cli import app

    with McapRecorder(tmp_path / "a.mcap", {"prompt": "x"}, live_port=0) as rec:
        args = ["run", "bring me the red cup", "--foxglove", "--foxglove-port", str(rec.live_port),
                "--policy", "geometric", "--log-dir", str(tmp_path / "logs"), "--json"]  # fmt: skip
        r = CliRunner().invoke(app, args)
    assert r.exit_code == 2 and "live view on port" in r.output
    assert not list((tmp_path / "logs").glob("*.mcap"))
