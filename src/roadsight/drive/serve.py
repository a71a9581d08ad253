"""Drive the Udacity simulator: the socket.io server its autonomous mode connects to.

The simulator is a socket.io *client* speaking the old wire protocol (socket.io 1/2, Engine.IO
3 semantics) and opening its WebSocket directly, without long-polling first; python-socketio
4.6 + python-engineio 3.13 on eventlet is the combination that accepts that
(``specs/udacity.md``). It sends ``telemetry`` (every value a string: ``steering_angle`` in
degrees, ``throttle``, ``speed`` in mph, ``image`` a base64 JPEG) and waits for one ``steer``
answer before the next frame (lock-step); an empty payload means manual driving and is
answered with ``manual``. A malformed message is logged and answered with a safe ``steer``
of 0, 0: the car stops steering rather than the server dying.
"""

from __future__ import annotations

import base64
import binascii
import logging
import math
import warnings
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from pathlib import Path

from roadsight.core.atomic import atomic_write_bytes
from roadsight.core.errors import FormatError, RoadsightError
from roadsight.formats.udacity import (
    DrivingLogRow,
    decode_jpeg,
    udacity_image_name,
    write_driving_log,
)

LOG = logging.getLogger("roadsight.drive.serve")
MAX_IMAGE_BYTES = 2_000_000  # a 320x160 JPEG is ~15 kB; anything this large is not a frame
SAFE_STEER = {"steering_angle": "0.0", "throttle": "0.0"}


def command(steering: float, throttle: float) -> dict[str, str]:
    """The ``steer`` payload: strings, always with a '.' decimal point (the locale bug)."""
    steering = min(max(float(steering), -1.0), 1.0)
    return {"steering_angle": repr(steering), "throttle": repr(float(throttle))}


@dataclass
class PIController:
    """The classic server's speed loop: throttle = Kp * e + Ki * sum(e), e = set - speed."""

    set_speed: float = 9.0
    kp: float = 0.1
    ki: float = 0.002
    integral: float = 0.0

    def update(self, speed: float) -> float:
        error = self.set_speed - speed
        self.integral += error
        return self.kp * error + self.ki * self.integral


@dataclass
class SimulatorDriver:
    """Turns telemetry into commands; knows nothing about sockets (tested directly).

    ``throttle="pi"`` holds ``set_speed`` with the PI loop (as the classic server does);
    ``"model"`` uses the model's own throttle output.
    """

    model: object  # SteeringModel: step(frame) -> (steering, throttle), reset()
    controller: PIController = field(default_factory=PIController)
    throttle: str = "pi"
    record_dir: Path | None = None
    answered: int = 0
    rejected: int = 0
    _rows: list[DrivingLogRow] = field(default_factory=list)
    _start: datetime = field(default_factory=datetime.now)

    def reset(self) -> None:
        """A new connection is a new drive: fresh recurrent state and speed integral."""
        self.model.reset()
        self.controller.integral = 0.0

    def on_telemetry(self, data: object) -> tuple[str, dict[str, str]]:
        """(event, payload) to send back for one ``telemetry`` message."""
        if not data:
            return "manual", {}
        try:
            speed, image_bytes = parse_telemetry(data)
            # decode_jpeg turns every decoder failure (a decompression bomb too) into a
            # FormatError, so a bad frame is answered: the lock-step simulator waits otherwise.
            frame = decode_jpeg(image_bytes, "telemetry image")
        except (FormatError, ValueError, TypeError, KeyError) as problem:
            self.rejected += 1
            LOG.warning("bad telemetry message (%s); answering steer 0, 0", problem)
            return "steer", dict(SAFE_STEER)
        steering, model_throttle = self.model.step(frame)
        throttle = self.controller.update(speed) if self.throttle == "pi" else model_throttle
        self.answered += 1
        if self.record_dir is not None:
            self._record(image_bytes, steering, throttle, speed)
        return "steer", command(steering, throttle)

    def _record(self, image: bytes, steering: float, throttle: float, speed: float) -> None:
        when = self._start + timedelta(milliseconds=100 * self.answered)
        name = udacity_image_name("center", when)
        atomic_write_bytes(self.record_dir / "IMG" / name, image)
        path = f"IMG/{name}"
        self._rows.append(DrivingLogRow(path, path, path, float(steering), float(throttle),
                                        0.0, float(speed)))

    def finish(self) -> None:
        """Write the recorded drive as a driving_log.csv (centre camera in all three columns)."""
        if self.record_dir is not None and self._rows:
            write_driving_log(self.record_dir / "driving_log.csv", self._rows)


def parse_telemetry(data: object) -> tuple[float, bytes]:
    """(speed mph, JPEG bytes) from a telemetry payload; ValueError/TypeError/KeyError if bad
    (a speed of NaN or infinity included)."""
    if not isinstance(data, dict):
        raise TypeError(f"payload is {type(data).__name__}, not an object")
    speed = float(data["speed"])
    if not math.isfinite(speed):
        # One NaN would enter the PI integral and make every later throttle NaN.
        raise ValueError(f"speed {data['speed']!r} is not a finite number")
    image = data["image"]
    if not isinstance(image, str):
        raise TypeError("image is not a base64 string")
    if len(image) > MAX_IMAGE_BYTES * 4 // 3 + 4:
        raise ValueError(f"image of {len(image)} base64 characters is oversized")
    try:
        raw = base64.b64decode(image, validate=True)
    except binascii.Error as problem:
        raise ValueError(f"image is not valid base64 ({problem})") from None
    return speed, raw


def serve(model, host: str = "127.0.0.1", port: int = 4567, set_speed: float = 9.0,
          throttle: str = "pi", record_dir: str | Path | None = None,
          max_messages: int | None = None, timeout_s: float | None = None) -> SimulatorDriver:
    """Serve until interrupted, or until ``max_messages`` telemetry answers / ``timeout_s``."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # eventlet's own notice
            import eventlet
            import eventlet.event
            import eventlet.wsgi
        import socketio
    except ImportError as problem:
        raise RoadsightError(f"serving the simulator needs python-socketio 4.6.1, "
                             f"python-engineio 3.13.2 and eventlet ({problem.name} missing)"
                             ) from None
    driver = SimulatorDriver(model=model, controller=PIController(set_speed=set_speed),
                             throttle=throttle,
                             record_dir=Path(record_dir) if record_dir else None)
    # always_connect: the "40" connect frame goes out before the handler's first "steer".
    sio = socketio.Server(async_mode="eventlet", logger=False, engineio_logger=False,
                          always_connect=True,
                          max_http_buffer_size=MAX_IMAGE_BYTES * 2)
    done = eventlet.event.Event()

    @sio.on("connect")
    def on_connect(sid, environ):
        LOG.info("simulator connected (%s)", sid)
        driver.reset()
        sio.emit("steer", data=dict(SAFE_STEER), room=sid)

    @sio.on("telemetry")
    def on_telemetry(sid, data):
        event, payload = driver.on_telemetry(data)
        sio.emit(event, data=payload, room=sid)
        if max_messages is not None and driver.answered + driver.rejected >= max_messages \
                and not done.ready():
            done.send()

    app = socketio.WSGIApp(sio)
    try:
        listener = eventlet.listen((host, port))
    except OSError as problem:
        raise RoadsightError(f"cannot listen on {host}:{port} ({problem.strerror})") from None
    LOG.info("listening on %s:%d", host, port)
    server = eventlet.spawn(eventlet.wsgi.server, listener, app, log_output=False)
    try:
        with eventlet.Timeout(timeout_s, False):
            done.wait()
        eventlet.sleep(0.2)  # let the last answer leave before closing
    except KeyboardInterrupt:
        pass
    finally:
        server.kill()
        listener.close()
        driver.finish()
    return driver
