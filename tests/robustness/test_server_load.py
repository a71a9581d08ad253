"""The Udacity simulator server under load and bad telemetry: every message is answered with
a usable ``steer`` (finite numbers; 0, 0 for a malformed message), nothing crashes, and the
answer latency is measured (p50 / p99 printed at the end of the run).

The full load (2000 messages at full speed, 10% malformed, through a raw WebSocket as the
simulator connects) is ``slow``; the driver-level checks run by default.
"""

from __future__ import annotations

import base64
import importlib.util
import io
import json
import math
import socket
import struct
import subprocess
import sys
import time
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from roadsight.core.checkpoint import save_checkpoint
from roadsight.core.config import config_to_dict
from roadsight.drive.config import DriveConfig
from roadsight.drive.models import ModelConfig, build_model
from roadsight.drive.serve import SAFE_STEER, SimulatorDriver

MESSAGES = 2000
MALFORMED_EVERY = 10  # 10% of the messages
PING_EVERY_S = 5.0  # well inside Engine.IO's ping interval


def _jpeg_b64(seed: int, size: tuple[int, int] = (320, 160)) -> str:
    pixels = np.random.default_rng(seed).integers(0, 255, (size[1], size[0], 3), dtype=np.uint8)
    buffer = io.BytesIO()
    Image.fromarray(pixels).save(buffer, format="JPEG")
    return base64.b64encode(buffer.getvalue()).decode()


def _png_bomb_b64() -> str:
    """A PNG header claiming 20000 x 20000 pixels (PIL's decompression-bomb limit)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data)))

    data = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 20000, 20000, 8, 2,
                                                               0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"\x00" * 64)) + chunk(b"IEND", b""))
    return base64.b64encode(data).decode()


GOOD_IMAGE = _jpeg_b64(0)
# Malformed telemetry the server promises to answer with steer 0, 0 (drive/serve.py).
MALFORMED = [
    {"speed": "5", "image": "@@not base64@@"},
    {"speed": "5", "image": base64.b64encode(b"not an image at all").decode()},
    {"speed": "5", "image": base64.b64encode(base64.b64decode(GOOD_IMAGE)[:300]).decode()},
    {"speed": "5"},
    {"image": GOOD_IMAGE},
    {"speed": "fast", "image": GOOD_IMAGE},
    {"speed": "5", "image": 12345},
    ["speed", "5"],
    "telemetry",
    {"speed": "5", "image": GOOD_IMAGE[: len(GOOD_IMAGE) // 2 + 1]},
]


def _model() -> torch.nn.Module:
    torch.manual_seed(0)
    return build_model(DriveConfig(model=ModelConfig(arch="l2fbskip", feedback="gt",
                                                     hidden=8)).model).eval()


def _finite_steer(event: str, payload: dict[str, str]) -> bool:
    return (event == "steer" and math.isfinite(float(payload["steering_angle"]))
            and math.isfinite(float(payload["throttle"])))


def test_driver_answers_every_malformed_kind_with_a_safe_steer() -> None:
    driver = SimulatorDriver(model=_model())
    for message in MALFORMED:
        assert driver.on_telemetry(message) == ("steer", SAFE_STEER), message
    assert _finite_steer(*driver.on_telemetry({"speed": "5", "image": GOOD_IMAGE}))
    assert (driver.rejected, driver.answered) == (len(MALFORMED), 1)


@pytest.mark.parametrize("speed", ["nan", "inf"])
def test_a_non_finite_speed_does_not_poison_later_answers(speed: str) -> None:
    driver = SimulatorDriver(model=_model())
    driver.on_telemetry({"speed": speed, "image": GOOD_IMAGE})
    assert _finite_steer(*driver.on_telemetry({"speed": "5", "image": GOOD_IMAGE}))


def test_a_decompression_bomb_frame_is_answered_with_a_safe_steer() -> None:
    driver = SimulatorDriver(model=_model())
    assert driver.on_telemetry({"speed": "5", "image": _png_bomb_b64()}) == ("steer",
                                                                            SAFE_STEER)


def _next_event(ws: object) -> str:
    """The next socket.io event frame, answering or skipping Engine.IO pings and pongs."""
    while True:
        frame = ws.recv()
        if frame == "2":
            ws.send("3")
        elif frame != "3":
            return frame


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.mark.slow
def test_server_answers_2000_messages_with_10_percent_malformed(
        tmp_path: Path, figures: list[str], require: Callable[[bool, str], None]) -> None:
    require(importlib.util.find_spec("websocket") is not None,
            "the raw WebSocket client needs websocket-client")
    import websocket
    checkpoint = tmp_path / "model.pt"
    config = DriveConfig(model=ModelConfig(arch="l2fbskip", feedback="gt", hidden=8))
    save_checkpoint(checkpoint, task="drive", config=config_to_dict(config), model=_model())
    port = _free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "roadsight", "drive", "serve", "--model", str(checkpoint),
         "--port", str(port), "--max-messages", str(MESSAGES), "--timeout", "900"],
        stdout=subprocess.PIPE, stderr=(tmp_path / "server.log").open("w"), text=True)
    frames = [json.dumps(["telemetry", {"steering_angle": "0.0", "throttle": "0.1",
                                        "speed": "5.0", "image": _jpeg_b64(i)}])
              for i in range(8)]
    latencies, answers, malformed_sent = [], [], 0
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                ws = websocket.create_connection(
                    f"ws://127.0.0.1:{port}/socket.io/?EIO=4&transport=websocket", timeout=30)
                break
            except OSError:
                if time.monotonic() > deadline or server.poll() is not None:
                    raise
                time.sleep(0.2)
        ws.recv(), ws.recv(), ws.recv()  # open, connect, the greeting steer
        last_ping = time.monotonic()
        for i in range(MESSAGES):
            if time.monotonic() - last_ping > PING_EVERY_S:
                ws.send("2")  # the simulator's socket.io client keeps the connection alive
                last_ping = time.monotonic()
            if i % MALFORMED_EVERY == MALFORMED_EVERY - 1:
                text = json.dumps(["telemetry", MALFORMED[malformed_sent % len(MALFORMED)]])
                malformed_sent += 1
            else:
                text = frames[i % len(frames)]
            start = time.perf_counter()
            ws.send("42" + text)
            answers.append((i, _next_event(ws)))
            latencies.append(time.perf_counter() - start)
        ws.close()
        out, _ = server.communicate(timeout=60)
    finally:
        if server.poll() is None:
            server.kill()
    assert server.returncode == 0, (tmp_path / "server.log").read_text()[-2000:]
    for i, answer in answers:
        event, payload = json.loads(answer[2:])
        assert _finite_steer(event, payload), (i, answer)
        if i % MALFORMED_EVERY == MALFORMED_EVERY - 1:
            assert payload == SAFE_STEER, (i, answer)
    assert f"answered {MESSAGES - malformed_sent} telemetry messages, rejected " \
           f"{malformed_sent}" in out
    ms = np.array(latencies) * 1000
    figures.append(f"drive serve under load: {MESSAGES} messages ({malformed_sent} malformed) "
                   f"all answered; latency p50 {np.percentile(ms, 50):.1f} ms, p99 "
                   f"{np.percentile(ms, 99):.1f} ms, max {ms.max():.1f} ms")
