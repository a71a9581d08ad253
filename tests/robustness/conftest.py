"""Fixtures of the robustness suite (scratch space, small training data made with our own
writers, an in-process CLI runner), and the figures printed at the end of a run.

The issue asks for the number of cases each parser was fuzzed with (and the server's latency
under load) to be reported, so tests record them in :data:`FUZZ_COUNTS` / :data:`FIGURES`
and the terminal summary prints them.
"""

from __future__ import annotations

import contextlib
import os
import signal
import tempfile
from collections import Counter, defaultdict
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from roadsight.cli.main import main
from roadsight.formats.kitti_object import ObjectLabels, write_image, write_labels, write_split

# parser name -> Counter with "cases", "parsed" (read and round-tripped), "refused" (FormatError)
# and, where a known bug stops a round trip, the number of cases it affected under its name
FUZZ_COUNTS: defaultdict[str, Counter[str]] = defaultdict(Counter)
TMPFS = Path("/dev/shm")
# A command that has not failed by then is doing work it should have refused to start.
CLI_DEADLINE_S = 60
# Other measured figures (e.g. server latency under load), one printed line each.
FIGURES: list[str] = []




@pytest.fixture(scope="session")
def figures() -> list[str]:
    """Where tests record a measured robustness figure to print at the end of the run."""
    return FIGURES


@pytest.fixture(scope="session")
def fuzz_counts() -> defaultdict[str, Counter[str]]:
    """Where fuzz tests record their cases (printed as "fuzzed N cases of <parser>")."""
    return FUZZ_COUNTS


@pytest.fixture
def scratch() -> Iterator[Path]:
    """A fresh folder for thousands of small files, in RAM when the machine has a tmpfs.

    Why RAM: our writers are atomic and fsync every file; on a disk that costs ~7 ms per
    write, which would make 1000 fuzz cases take minutes instead of seconds.
    """
    parent = TMPFS if TMPFS.is_dir() and os.access(TMPFS, os.W_OK) else None
    with tempfile.TemporaryDirectory(dir=parent, prefix="roadsight-robustness-") as folder:
        yield Path(folder)


@pytest.fixture
def training_root(tmp_path: Path) -> Path:
    """A KITTI object root with splits: eight frames of red boxes on grey, enough for a tiny
    detector to take real training steps."""
    root = tmp_path / "kitti"
    rng = np.random.default_rng(0)
    ids = [f"{i:06d}" for i in range(8)]
    for fid in ids:
        rgb = np.full((96, 192, 3), 110, np.uint8)
        x, y = int(rng.integers(0, 130)), int(rng.integers(20, 50))
        rgb[y:y + 36, x:x + 56] = (220, 30, 30)
        write_image(root / "training" / "image_2" / f"{fid}.png", rgb)
        write_labels(root / "training" / "label_2" / f"{fid}.txt", ObjectLabels.from_rows(
            [("Car", 0.0, 0, -10, x, y, x + 55, y + 35, -1, -1, -1, -1000, -1000, -1000, -10)]))
    write_split(root / "ImageSets" / "train.txt", ids)
    write_split(root / "ImageSets" / "val.txt", ids[:2])
    return root


@pytest.fixture
def tiny_detector() -> list[str]:
    """``detect train`` overrides for a detector small enough to train here (96 x 48 input,
    SqueezeNet cut at fire5, one class, fixed anchors)."""
    return ["model.backbone.taps=[fire5]", "model.backbone.batch_norm=true",
            "model.input_size=[96,48]", "model.classes=[Car]",
            "model.anchors=[[15,12],[25,18],[35,25]]", "loop.eval_every=0"]


@pytest.fixture
def driving_log(tmp_path: Path, write_bar_log) -> Path:
    """A simulator driving_log.csv with real JPEGs: 40 frames of a bright bar whose position
    is the steering angle, on all three cameras."""
    return write_bar_log(tmp_path / "log", 40)


@contextlib.contextmanager
def _deadline(seconds: int) -> Iterator[None]:
    def expired(signum: int, frame: object) -> None:
        raise TimeoutError(f"still running after {seconds} s: the bad input was not refused")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str]) -> Callable[..., tuple[int, str, str]]:
    """Run ``roadsight ARGV`` in this process: (exit code, stdout, stderr).

    A non-RoadsightError escapes ``main`` (that is the traceback a user would see) and fails
    the calling test; so does a command still running after ``deadline_s``.
    """

    def run(argv: list[str], deadline_s: int = CLI_DEADLINE_S) -> tuple[int, str, str]:
        capsys.readouterr()
        with pytest.raises(SystemExit) as stop, _deadline(deadline_s):
            main(argv)
        captured = capsys.readouterr()
        assert "Traceback" not in captured.err, captured.err
        return stop.value.code, captured.out, captured.err

    return run


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    if FIGURES:
        terminalreporter.section("robustness figures")
        for line in FIGURES:
            terminalreporter.write_line(line)
    if not FUZZ_COUNTS:
        return
    terminalreporter.section("parser fuzzing")
    for parser, counts in sorted(FUZZ_COUNTS.items()):
        others = "".join(f", {n} {what}" for what, n in counts.items()
                         if what not in ("cases", "parsed", "refused"))
        terminalreporter.write_line(
            f"fuzzed {counts['cases']} cases of {parser} ({counts['parsed']} parsed and "
            f"round-tripped exactly, {counts['refused']} refused with FormatError{others})")
