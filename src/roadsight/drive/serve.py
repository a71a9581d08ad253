"""Drive the Udacity simulator: the socket.io server its autonomous mode connects to.

The simulator is a socket.io *client* speaking the old wire protocol (socket.io 1/2, Engine.IO
3 semantics) and opening its WebSocket directly, without long-polling first; python-socketio
4.6 + python-engineio 3.13 on eventlet is the combination that accepts that
(``specs/udacity.md``). It sends ``telemetry`` (every value a string: ``steering_angle`` in
degrees, ``throttle``, ``speed`` in mph, ``image`` a base64 JPEG) and waits for one ``steer``
answer before the next frame (lock-step); an empty payload means manual driving and is
answered with ``manual``. A malformed message is logged and answered with a safe ``steer``
of 0, 0: the car stops steering rather than the server dying.

A recording (``record_dir``) is written as the drive goes: each frame's JPEG atomically, then
its row appended to ``driving_log.csv`` (whole rows only), before the answer leaves. So a
server stopped any way (Ctrl-C, SIGTERM from a supervisor, even SIGKILL) keeps every frame
it answered. SIGTERM stops it the same clean way as Ctrl-C.
"""

from __future__ import annotations

import base64
import binascii
import logging
import math
import signal
import threading
import warnings
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from pathlib import Path

from roadsight.core.atomic import atomic_write_bytes
from roadsight.core.errors import FormatError, RoadsightError
from roadsight.formats.udacity import (
    DrivingLogAppender,
    DrivingLogRow,
    decode_jpeg,
    udacity_image_name,
)

LOG = logging.getLogger("roadsight.drive.serve")
MAX_IMAGE_BYTES = 2_000_000  # a 320x160 JPEG is ~15 kB; anything this large is not a frame
SAFE_STEER = {"steering_angle": "0.0", "throttle": "0.0"}
SIGNAL_POLL_S = 0.2  # how soon a SIGINT / SIGTERM stops the server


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
    recording_error: str | None = None
    _log: DrivingLogAppender | None = None
    _start: datetime = field(default_factory=datetime.now)

    def __post_init__(self) -> None:
        if self.record_dir is not None:
            self._log = DrivingLogAppender(self.record_dir / "driving_log.csv")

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
        if self._log is not None:
            try:
                self._record(image_bytes, steering, throttle, speed)
            except OSError as problem:
                # The car is answered first: the simulator waits for every answer. The log
                # keeps its whole rows; later frames are not recorded.
                LOG.error("recording stopped after %d frames (%s); still driving",
                          self._log.rows, problem)
                self.recording_error = f"{problem}"
                self._log.close()
                self._log = None
        return "steer", command(steering, throttle)

    def _record(self, image: bytes, steering: float, throttle: float, speed: float) -> None:
        when = self._start + timedelta(milliseconds=100 * self.answered)
        name = udacity_image_name("center", when)
        atomic_write_bytes(self.record_dir / "IMG" / name, image)  # the image before its row
        path = f"IMG/{name}"
        self._log.append(DrivingLogRow(path, path, path, float(steering), float(throttle),
                                       0.0, float(speed)))  # centre camera in all three

    def finish(self) -> None:
        """Close the recording (every row is on disk already)."""
        if self._log is not None:
            self._log.close()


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
    if record_dir is not None:
        images = Path(record_dir) / "IMG"
        try:  # now, not at the first frame: a failed write there would leave the car unanswered
            images.mkdir(parents=True, exist_ok=True)
        except OSError as problem:
            raise RoadsightError(f"--record: cannot create the folder {images} "
                                 f"({problem.strerror})") from None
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
    stopped = _stop_on_signals()
    try:
        with eventlet.Timeout(timeout_s, False):
            while not done.ready() and not stopped.signals:
                # The handlers only note the signal: raising inside the hub or a handler's
                # greenlet can be swallowed there and leave the server hanging.
                with eventlet.Timeout(SIGNAL_POLL_S, False):
                    done.wait()
        if stopped.signals:
            LOG.info("stopping on %s", signal.Signals(stopped.signals[0]).name)
        eventlet.sleep(0.2)  # let the last answer leave before closing
    finally:
        stopped.restore()
        server.kill()
        listener.close()
        driver.finish()
    return driver


@dataclass
class _Signals:
    """SIGINT (Ctrl-C) and SIGTERM (what supervisors, ``kill`` and ``docker stop`` send)
    both stop the server the same clean way; ``signals`` lists those received."""

    previous: dict[int, object] = field(default_factory=dict)
    signals: list[int] = field(default_factory=list)

    def restore(self) -> None:
        for number, handler in self.previous.items():
            signal.signal(number, signal.SIG_DFL if handler is None else handler)


def _stop_on_signals() -> _Signals:
    """Note SIGINT / SIGTERM instead of dying; Python sets handlers on the main thread only
    (elsewhere the caller owns the signals)."""
    stopped = _Signals()
    if threading.current_thread() is threading.main_thread():
        for number in (signal.SIGINT, signal.SIGTERM):
            stopped.previous[number] = signal.signal(
                number, lambda signum, frame: stopped.signals.append(signum))
    return stopped
