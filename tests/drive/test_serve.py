"""The simulator server, tested the way the simulator connects: a raw WebSocket straight to
``/socket.io/?EIO=4&transport=websocket``, lock-step telemetry, one ``steer`` per frame."""

from __future__ import annotations

import base64
import io
import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from roadsight.core.checkpoint import save_checkpoint
from roadsight.core.config import config_to_dict
from roadsight.drive.config import DriveConfig
from roadsight.drive.models import ModelConfig, build_model
from roadsight.drive.serve import PIController, SimulatorDriver, command, parse_telemetry
from roadsight.formats.udacity import read_driving_log


def jpeg_b64(seed: int) -> str:
    pixels = np.random.default_rng(seed).integers(0, 255, (160, 320, 3), dtype=np.uint8)
    buffer = io.BytesIO()
    Image.fromarray(pixels).save(buffer, format="JPEG")
    return base64.b64encode(buffer.getvalue()).decode()


def telemetry(seed: int, speed: float = 5.0) -> dict[str, str]:
    return {"steering_angle": "0.0", "throttle": "0.1", "speed": repr(speed),
            "image": jpeg_b64(seed)}


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    config = DriveConfig(model=ModelConfig(arch="l2fbskip", feedback="gt", hidden=8))
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ckpt") / "model.pt"
    save_checkpoint(path, task="drive", config=config_to_dict(config),
                    model=build_model(config.model))
    return path


def test_driver_answers_steer_manual_and_safe_zero_for_bad_messages(tmp_path: Path) -> None:
    model = build_model(ModelConfig(hidden=8)).eval()
    driver = SimulatorDriver(model=model, record_dir=tmp_path)
    event, payload = driver.on_telemetry(telemetry(0))
    assert event == "steer" and set(payload) == {"steering_angle", "throttle"}
    assert all(isinstance(v, str) and "," not in v for v in payload.values())
    assert -1 <= float(payload["steering_angle"]) <= 1
    assert driver.on_telemetry({}) == ("manual", {})
    bad = [{"speed": "fast", "image": jpeg_b64(1)}, {"speed": "1.0", "image": "***"},
           {"speed": "1.0"}, {"speed": "1.0", "image": 7}, "just text",
           {"speed": "1.0", "image": base64.b64encode(b"not a jpeg").decode()},
           {"speed": "1.0", "image": "A" * 3_000_000}]
    for message in bad:
        assert driver.on_telemetry(message) == ("steer", {"steering_angle": "0.0",
                                                          "throttle": "0.0"})
    assert driver.rejected == len(bad) and driver.answered == 1
    driver.finish()
    recorded = read_driving_log(tmp_path / "driving_log.csv")
    assert len(recorded) == 1


def test_pi_controller_speeds_up_below_set_speed_and_command_clips() -> None:
    pi = PIController(set_speed=9.0)
    assert pi.update(0.0) == pytest.approx(0.1 * 9 + 0.002 * 9)
    assert pi.update(12.0) < 0
    assert command(3.0, 0.5) == {"steering_angle": "1.0", "throttle": "0.5"}
    with pytest.raises(ValueError, match="base64"):
        parse_telemetry({"speed": "1", "image": "a!b"})


@pytest.mark.parametrize("speed", ["nan", "inf", "-inf", "1e999"])
def test_a_non_finite_speed_is_malformed_and_keeps_the_pi_integral_finite(speed: str) -> None:
    with pytest.raises(ValueError, match="not a finite number"):
        parse_telemetry({"speed": speed, "image": jpeg_b64(0)})
    driver = SimulatorDriver(model=build_model(ModelConfig(hidden=8)).eval())
    assert driver.on_telemetry(telemetry(0) | {"speed": speed}) == (
        "steer", {"steering_angle": "0.0", "throttle": "0.0"})
    assert driver.controller.integral == 0.0 and driver.rejected == 1
    _, payload = driver.on_telemetry(telemetry(1))
    assert np.isfinite(float(payload["throttle"]))


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def connect(port: int, server: subprocess.Popen):
    """The simulator's raw WebSocket, retried while the server starts."""
    import websocket

    deadline = time.time() + 30
    while True:
        try:
            return websocket.create_connection(
                f"ws://127.0.0.1:{port}/socket.io/?EIO=4&transport=websocket", timeout=10)
        except (ConnectionRefusedError, OSError):
            if time.time() > deadline or server.poll() is not None:
                raise
            time.sleep(0.2)


def start_server(checkpoint: Path, port: int, log: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "roadsight", "drive", "serve", "--model", str(checkpoint),
         "--port", str(port), *extra], stdout=subprocess.PIPE, stderr=log.open("w"), text=True)


def test_raw_websocket_client_gets_one_steer_per_telemetry_frame(checkpoint: Path,
                                                                  tmp_path: Path) -> None:
    port = free_port()
    frames = 100
    server = subprocess.Popen(
        [sys.executable, "-m", "roadsight", "drive", "serve", "--model", str(checkpoint),
         "--port", str(port), "--max-messages", str(frames + 1), "--timeout", "60"],
        stdout=subprocess.PIPE, stderr=(tmp_path / "server.log").open("w"), text=True)
    try:
        ws = connect(port, server)
        opened = ws.recv()
        assert opened.startswith("0{") and "sid" in json.loads(opened[1:])
        assert ws.recv() == "40"
        first = ws.recv()
        assert first.startswith('42["steer"')
        answers = []
        for i in range(frames):
            ws.send("42" + json.dumps(["telemetry", telemetry(i)]))
            answers.append(ws.recv())
        ws.send('42["telemetry",{"speed":"1","image":"@@not base64@@"}]')
        bad_answer = ws.recv()
        ws.close()
        out, _ = server.communicate(timeout=30)
    finally:
        if server.poll() is None:
            server.kill()
    for answer in answers:
        assert answer.startswith("42")
        event, payload = json.loads(answer[2:])
        assert event == "steer"
        assert -1.0 <= float(payload["steering_angle"]) <= 1.0
        float(payload["throttle"])
    assert json.loads(bad_answer[2:]) == ["steer", {"steering_angle": "0.0", "throttle": "0.0"}]
    assert server.returncode == 0, (tmp_path / "server.log").read_text()
    assert f"answered {frames} telemetry messages, rejected 1" in out


def test_sigterm_keeps_every_answered_frame_of_a_recording(checkpoint: Path,
                                                           tmp_path: Path) -> None:
    """A supervisor stops the server with SIGTERM mid-drive: the recording is complete."""
    import signal

    port, record, frames = free_port(), tmp_path / "record", 12
    server = start_server(checkpoint, port, tmp_path / "server.log", "--record", str(record))
    try:
        ws = connect(port, server)
        for _ in range(3):
            ws.recv()  # open, connect, the first steer
        for i in range(frames):
            ws.send("42" + json.dumps(["telemetry", telemetry(i, speed=0.5 * i)]))
            assert ws.recv().startswith('42["steer"')
        server.send_signal(signal.SIGTERM)  # the client is still connected
        out, _ = server.communicate(timeout=30)
        ws.close()
    finally:
        if server.poll() is None:
            server.kill()
    assert server.returncode == 0, (tmp_path / "server.log").read_text()
    assert f"answered {frames} telemetry messages" in out
    log = read_driving_log(record / "driving_log.csv")
    assert len(log) == frames
    assert log.speed.tolist() == [0.5 * i for i in range(frames)]
    assert all(Path(p).stat().st_size > 0 for p in log.center)
    assert (record / "driving_log.csv").read_bytes().endswith(b"\n")


def test_recorded_rows_are_on_disk_as_they_come(tmp_path: Path) -> None:
    """Not at the end: a SIGKILL (no clean-up at all) keeps what was answered."""
    driver = SimulatorDriver(model=build_model(ModelConfig(hidden=8)).eval(),
                             record_dir=tmp_path)
    for i in range(3):
        driver.on_telemetry(telemetry(i, speed=float(i)))
        assert len(read_driving_log(tmp_path / "driving_log.csv")) == i + 1
    driver.finish()
    assert sorted(p.name for p in (tmp_path / "IMG").iterdir()) == [
        Path(p).name for p in read_driving_log(tmp_path / "driving_log.csv").center]


def test_a_recording_continues_an_existing_log_and_cuts_a_partial_last_line(
        tmp_path: Path) -> None:
    from roadsight.formats.udacity import DrivingLogAppender, DrivingLogRow, write_driving_log

    (tmp_path / "a.jpg").write_bytes(b"x")
    row = DrivingLogRow("a.jpg", "a.jpg", "a.jpg", 0.25, 0.5, 0.0, 9.0)
    path = tmp_path / "driving_log.csv"
    write_driving_log(path, [row])
    with path.open("a") as handle:
        handle.write("a.jpg,a.jpg,a.jpg,0.1,0")  # killed mid-row by something else
    log = DrivingLogAppender(path)
    with pytest.warns(UserWarning, match="partial last line"):
        log.append(row)
    log.close()
    assert len(read_driving_log(path)) == 2
    path.write_text(path.read_text().rstrip("\n"))  # whole row, no final newline: kept
    log = DrivingLogAppender(path)
    log.append(row)
    log.close()
    assert read_driving_log(path).steering.tolist() == [0.25, 0.25, 0.25]


def test_a_record_folder_that_cannot_be_made_is_refused_before_serving(tmp_path: Path) -> None:
    from roadsight.core.errors import RoadsightError
    from roadsight.drive.serve import serve

    (tmp_path / "IMG").write_text("a file where the image folder goes")
    with pytest.raises(RoadsightError, match="cannot create the folder"):
        serve(build_model(ModelConfig(hidden=8)).eval(), port=free_port(), record_dir=tmp_path,
              timeout_s=5)


def test_a_failing_recording_stops_but_the_car_is_still_answered(tmp_path: Path) -> None:
    driver = SimulatorDriver(model=build_model(ModelConfig(hidden=8)).eval(),
                             record_dir=tmp_path)
    driver.on_telemetry(telemetry(0))
    for image in (tmp_path / "IMG").iterdir():
        image.unlink()
    (tmp_path / "IMG").rmdir()
    (tmp_path / "IMG").write_text("the disk is gone")  # every later image write fails
    for i in (1, 2):
        event, payload = driver.on_telemetry(telemetry(i))
        assert event == "steer" and payload != {"steering_angle": "0.0", "throttle": "0.0"}
    driver.finish()
    assert driver.answered == 3 and driver.recording_error
    assert len((tmp_path / "driving_log.csv").read_text().splitlines()) == 1
