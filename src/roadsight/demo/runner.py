"""Stages with cached outputs and a live progress display that shows the time left.

Each stage writes into its own folder under the demo run and finishes by writing
``stage.json`` (its summary, wall time and cache key). The key is a hash of everything that
determines the stage's output: its name, its ``config`` (seed, budget sizes, preset, ...) and
the keys of the stages it ``needs``, so a change anywhere upstream reaches every stage that
reads it. A stage whose ``stage.json`` carries the current key is skipped on a rerun unless
``force`` is set, so an interrupted demo picks up where it stopped; one made with other
inputs (``--seed 1`` or ``--budget full`` into the same folder) is redone, never reported under
the new label. Presets are keyed by name: after editing the code or a preset file, ``force``.

On a terminal, one status line at the top (a tqdm bar over the whole demo in seconds of
estimated work, redrawn once a second by a background thread) shows the stage, the time spent
in it, the progress of the stage's own innermost tqdm bar, and the demo's time left; the
stages' own bars nest below it (tqdm positions), and the start / end lines are written above
it with ``tqdm.write``. Elsewhere (CI logs) the runner prints one line per stage start and end.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from roadsight.core.atomic import atomic_write_text

# The measured / estimated ratio corrects the estimates of the stages still to run; clamped,
# because one stage that is far off (a cached dataset, a cold disk) says little of the rest.
FACTOR_RANGE = (0.25, 4.0)
# Both sides of that ratio start with this many seconds "as estimated", so the first short
# stages (seconds of synthesis) cannot scale a ten-minute training: the correction grows with
# the share of the demo's work actually measured.
FACTOR_PRIOR_S = 120.0


@dataclass
class Stage:
    """One step of the pipeline; ``estimate_s`` is its expected wall time for the ETA.

    ``config`` (JSON values) holds every input of ``run`` other than the stages it reads, whose
    names are ``needs``: together they are the stage's cache key.
    """

    name: str
    title: str
    run: Callable[[Path], dict[str, Any]]
    estimate_s: float
    config: dict[str, Any] = field(default_factory=dict)
    needs: tuple[str, ...] = ()


def stage_keys(stages: list[Stage]) -> list[str]:
    """Each stage's cache key: a hash of its name, config and the keys of the stages it needs."""
    keys: dict[str, str] = {}
    for stage in stages:
        missing = [name for name in stage.needs if name not in keys]
        if missing:
            raise ValueError(f"stage {stage.name!r} needs {missing}, which do not run before it")
        blob = json.dumps({"stage": stage.name, "config": stage.config,
                           "needs": {name: keys[name] for name in stage.needs}},
                          sort_keys=True)
        keys[stage.name] = hashlib.sha256(blob.encode()).hexdigest()[:16]
    return [keys[stage.name] for stage in stages]


def stale_reason(stage: Stage, key: str, marker: Path) -> str | None:
    """None when ``marker`` records a finished run of ``stage`` with ``key``; else why not."""
    if not marker.exists():
        return "not run yet"
    saved = json.loads(marker.read_text(encoding="utf-8"))
    if saved.get("key") == key:
        return None
    before = saved.get("config")
    if before is None:
        return "made without a cache key"
    now = json.loads(json.dumps(stage.config))  # tuples as the saved lists
    changed = sorted(name for name in {*before, *now} if before.get(name) != now.get(name))
    if changed:
        return "inputs changed: " + ", ".join(
            f"{name} {before.get(name)!r} -> {now.get(name)!r}" for name in changed)
    return f"a stage it reads changed ({', '.join(stage.needs)})"


@dataclass
class StageOutcome:
    name: str
    title: str
    seconds: float
    cached: bool
    summary: dict[str, Any]
    folder: Path


@dataclass
class Eta:
    """The demo's time left: the estimates of the stages to run, scaled by how long the stages
    that ran in this invocation took compared with their estimates."""

    estimates: list[float]
    to_run: list[bool]  # False for stages that a cached ``stage.json`` will skip
    measured: dict[int, float] = field(default_factory=dict)  # index -> seconds

    def factor(self) -> float:
        estimated = sum(self.estimates[i] for i in self.measured) + FACTOR_PRIOR_S
        measured = sum(self.measured.values()) + FACTOR_PRIOR_S
        low, high = FACTOR_RANGE
        return min(max(measured / estimated, low), high)

    def left(self, current: int | None = None, elapsed: float = 0.0) -> float:
        """Seconds left, with stage ``current`` (0-based) running for ``elapsed`` seconds."""
        factor = self.factor()
        start = 0 if current is None else current + 1
        rest = sum(self.estimates[i] for i in range(start, len(self.estimates))
                   if self.to_run[i] and i not in self.measured)
        now = 0.0 if current is None else max(self.estimates[current] * factor - elapsed, 0.0)
        return now + rest * factor

    def done(self, elapsed: float = 0.0) -> float:
        """Seconds of work done: the stages measured so far plus the running one."""
        return sum(self.measured.values()) + elapsed


def clock(seconds: float) -> str:
    """``M:SS``, or ``H:MM:SS`` past an hour."""
    seconds = round(seconds)
    hours, rest = divmod(seconds, 3600)
    return (f"{hours}:{rest // 60:02d}:{rest % 60:02d}" if hours
            else f"{rest // 60}:{rest % 60:02d}")


def inner_progress(own) -> str:
    """``desc n/total`` of the outermost tqdm bar that is not ``own`` (the stage's own bar)."""
    from tqdm import tqdm

    try:
        bars = [b for b in list(tqdm._instances) if b is not own and not b.disable]
    except RuntimeError:  # the set changed while copying: try again on the next redraw
        return ""
    bars = sorted(bars, key=lambda b: abs(getattr(b, "pos", 0)))
    if not bars:
        return ""
    bar = bars[0]
    done = f"{bar.n}/{bar.total}" if bar.total else f"{bar.n}"
    return f"{bar.desc.rstrip(': ')} {done}".strip()


class LiveDisplay:
    """The terminal status line, redrawn by a daemon thread every ``interval`` seconds."""

    def __init__(self, eta: Eta, n_stages: int, file: TextIO | None = None,
                 interval: float = 1.0) -> None:
        from tqdm import tqdm

        self.eta, self.n_stages, self.interval = eta, n_stages, interval
        self.file = file or sys.stderr
        self.bar = tqdm(total=max(round(eta.left()), 1), position=0, file=self.file,
                        bar_format="{desc} |{bar:12}| {percentage:3.0f}%", leave=True,
                        dynamic_ncols=True, unit="s")
        self._lock = threading.Lock()
        self._stage: tuple[int, str, float] | None = None  # index, title, start
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="demo-progress", daemon=True)
        self._thread.start()

    def write(self, text: str) -> None:
        """A log line above the status line."""
        self.bar.write(text, file=self.file)

    def start(self, index: int, title: str) -> None:
        with self._lock:
            self._stage = (index, title, time.perf_counter())
        self.redraw()

    def finish(self) -> None:
        with self._lock:
            self._stage = None
        self.redraw()

    def redraw(self) -> None:
        with self._lock:
            stage = self._stage
        if stage is None:
            left, done = self.eta.left(), self.eta.done()
            text = f"demo: {len(self.eta.measured)} stages run"
        else:
            index, title, started = stage
            elapsed = time.perf_counter() - started
            left, done = self.eta.left(index, elapsed), self.eta.done(elapsed)
            inner = inner_progress(self.bar)
            text = (f"[{index + 1}/{self.n_stages}] {title} · stage {clock(elapsed)}"
                    + (f" · {inner}" if inner else ""))
        self.bar.total = max(round(done + left), 1)
        self.bar.n = min(round(done), self.bar.total)
        self.bar.set_description_str(f"{text} · demo {clock(left)} left", refresh=False)
        with self.bar.get_lock():
            # Erase the whole line first: a closing stage bar (leave=True) is drawn over this
            # line, and tqdm pads only to the length of its own last line.
            self.file.write("\r\x1b[K")
            self.bar.refresh()

    def _loop(self) -> None:
        while not self._stop.wait(self.interval):
            self.redraw()

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.redraw()
        self.bar.close()


def run_stages(stages: list[Stage], out_dir: Path, force: bool = False,
               echo: Callable[[str], None] | None = None,
               live: bool | None = None) -> list[StageOutcome]:
    """Run ``stages`` in order, skipping those already done; returns their outcomes.

    ``live`` (default: stderr is a terminal and no ``echo`` was given) shows the status line;
    otherwise ``echo`` (default: print to stderr) gets one line per stage start and end.
    """
    if live is None:
        live = echo is None and sys.stderr.isatty()
    markers = [out_dir / stage.name / "stage.json" for stage in stages]
    keys = stage_keys(stages)
    reasons = ["--force" if force else stale_reason(stage, key, marker)
               for stage, key, marker in zip(stages, keys, markers, strict=True)]
    eta = Eta([s.estimate_s for s in stages], [reason is not None for reason in reasons])
    display = LiveDisplay(eta, len(stages)) if live else None
    if display is not None:
        echo = display.write
    echo = echo or (lambda text: print(text, file=sys.stderr, flush=True))
    try:
        return _run(stages, markers, keys, reasons, eta, echo, display)
    finally:
        if display is not None:
            display.close()


def _run(stages: list[Stage], markers: list[Path], keys: list[str],
         reasons: list[str | None], eta: Eta, echo: Callable[[str], None],
         display: LiveDisplay | None) -> list[StageOutcome]:
    outcomes = []
    started = time.perf_counter()
    for index, (stage, marker, key, reason) in enumerate(zip(stages, markers, keys, reasons,
                                                             strict=True)):
        folder = marker.parent
        head = f"[{index + 1}/{len(stages)}] {stage.title}"
        if reason is None:
            saved = json.loads(marker.read_text(encoding="utf-8"))
            echo(f"{head}: done before with the same inputs, skipped")
            outcomes.append(StageOutcome(stage.name, stage.title, saved["seconds"], True,
                                         saved["summary"], folder))
            continue
        redo = "" if reason == "not run yet" else f"; redone: {reason}"
        echo(f"{head} (about {clock(eta.left())} left in the demo{redo})")
        if folder.exists():
            shutil.rmtree(folder)  # a half-done stage from an interrupted run
        folder.mkdir(parents=True)
        if display is not None:
            display.start(index, stage.title)
        t0 = time.perf_counter()
        summary = stage.run(folder)
        seconds = time.perf_counter() - t0
        atomic_write_text(marker, json.dumps({"key": key, "config": stage.config,
                                              "seconds": seconds, "summary": summary},
                                             indent=1))
        eta.measured[index] = seconds
        if display is not None:
            display.finish()
        outcomes.append(StageOutcome(stage.name, stage.title, seconds, False, summary, folder))
        echo(f"      {stage.title}: {clock(seconds)} (estimate {clock(stage.estimate_s)}; "
             f"demo so far {clock(time.perf_counter() - started)})")
    return outcomes
