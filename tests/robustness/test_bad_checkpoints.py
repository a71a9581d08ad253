"""Bad checkpoints: truncated, corrupted, another task's, not ours, or carrying code. Each is a
CheckpointError naming the file, and a pickle with code in it never runs that code.
"""

from __future__ import annotations

import io
import pickle
import zipfile
from pathlib import Path

import pytest
import torch

from roadsight.core.checkpoint import FORMAT, VERSION, load_checkpoint, load_model, save_checkpoint
from roadsight.core.errors import CheckpointError


class _CreatesFile:
    """Unpickling this creates ``marker``: proof that a loader ran code from the file."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[object, tuple[str, str]]:
        return open, (str(self.marker), "w")


def _checkpoint(path: Path, task: str = "detect") -> bytes:
    model = torch.nn.Linear(3, 2)
    optimizer = torch.optim.SGD(model.parameters(), lr=0.1, momentum=0.9)
    save_checkpoint(path, task=task, config={"hidden": 2}, model=model, optimizer=optimizer,
                    step=5, metrics={"loss": 0.25})
    return path.read_bytes()


def _refused(path: Path, task: str | None = None) -> str:
    """The CheckpointError's message from both loaders (one line, naming the file)."""
    with pytest.raises(CheckpointError) as caught:
        load_checkpoint(path, task)
    with pytest.raises(CheckpointError):
        load_model(path, task)
    message = str(caught.value)
    assert message.startswith(str(path)) and "\n" not in message, message
    return message


def test_a_checkpoint_cut_anywhere_is_refused(tmp_path: Path) -> None:
    data = _checkpoint(tmp_path / "whole.pt")
    assert load_checkpoint(tmp_path / "whole.pt", "detect")["step"] == 5
    cut_path = tmp_path / "cut.pt"
    # Every part of the zip: the local headers and pickle near the start, the tensors, and
    # the central directory at the end (where a cut-off download loses its bytes).
    cuts = sorted({*range(0, len(data), max(1, len(data) // 20)), *range(len(data) - 8,
                                                                         len(data))})
    for cut in cuts:
        cut_path.write_bytes(data[:cut])
        with pytest.raises(CheckpointError):
            load_checkpoint(cut_path)
    _refused(cut_path)


def test_another_tasks_checkpoint_names_both_tasks(tmp_path: Path) -> None:
    path = tmp_path / "drive.pt"
    _checkpoint(path, task="drive")
    message = _refused(path, task="detect")
    assert "'drive'" in message and "'detect'" in message


@pytest.mark.parametrize("where", ["plain pickle", "inside torch.save's zip"])
def test_a_pickle_with_code_is_refused_and_the_code_never_runs(where: str,
                                                                tmp_path: Path) -> None:
    proof = tmp_path / "plain-pickle-runs-it"
    pickle.loads(pickle.dumps(_CreatesFile(proof)))
    assert proof.exists(), "the payload must really run code when unpickled unsafely"
    marker = tmp_path / "code-ran"
    path = tmp_path / "evil.pt"
    payload = {"format": FORMAT, "version": VERSION, "task": "detect", "config": {},
               "model": _CreatesFile(marker)}
    if where == "plain pickle":
        path.write_bytes(pickle.dumps(payload, protocol=2))
    else:
        torch.save(payload, path)
    assert not marker.exists()
    message = _refused(path)
    assert "refused" in message
    assert not marker.exists(), "loading the checkpoint ran code from it"


def _zip(path: Path, members: dict[str, bytes]) -> None:
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)


@pytest.mark.parametrize("what", [
    "empty file", "text file", "folder", "missing file", "zip of text files", "empty zip",
    "weights without our header", "a bare tensor", "version 2", "format of another tool",
])
def test_files_that_are_not_roadsight_checkpoints_are_refused(what: str,
                                                              tmp_path: Path) -> None:
    path = tmp_path / "model.pt"
    if what == "empty file":
        path.write_bytes(b"")
    elif what == "text file":
        path.write_text("model: squeezenet\nsteps: 100\n")
    elif what == "folder":
        path.mkdir()
    elif what == "zip of text files":
        _zip(path, {"README.txt": b"not weights", "archive/data.pkl": b"not a pickle"})
    elif what == "empty zip":
        _zip(path, {})
    elif what == "weights without our header":
        torch.save(torch.nn.Linear(3, 2).state_dict(), path)
    elif what == "a bare tensor":
        torch.save(torch.zeros(3), path)
    elif what in ("version 2", "format of another tool"):
        buffer = io.BytesIO()
        torch.save({"format": FORMAT if what == "version 2" else "ultralytics",
                    "version": 2 if what == "version 2" else VERSION, "task": "detect",
                    "config": {}, "model": {}}, buffer)
        path.write_bytes(buffer.getvalue())
    _refused(path)


@pytest.mark.parametrize("pickle_bytes", [
    pytest.param(b"\x80\x02h\x05.", id="unknown memo key"),
    pytest.param(b".", id="stop with an empty stack"),
    pytest.param(b"\x80\x02}K\x01s.", id="setitem with one value"),
])
@pytest.mark.parametrize("where", ["plain", "inside the zip"])
def test_a_corrupt_pickle_stream_is_refused(pickle_bytes: bytes, where: str,
                                            tmp_path: Path) -> None:
    path = tmp_path / "corrupt.pt"
    if where == "plain":
        path.write_bytes(pickle_bytes)
    else:
        good = zipfile.ZipFile(io.BytesIO(_checkpoint(tmp_path / "good.pt")))
        _zip(path, {name: pickle_bytes if name.endswith("data.pkl") else good.read(name)
                    for name in good.namelist()})
    _refused(path)
