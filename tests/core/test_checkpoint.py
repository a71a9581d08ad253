from __future__ import annotations

import pickle

import pytest
import torch

from roadsight.core.checkpoint import load_checkpoint, save_checkpoint
from roadsight.core.errors import CheckpointError


def _save(path, task="detect"):
    model = torch.nn.Linear(3, 2)
    optim = torch.optim.SGD(model.parameters(), lr=0.1, momentum=0.9)
    save_checkpoint(path, task=task, config={"name": "tiny"}, model=model, optimizer=optim,
                    step=7, metrics={"map": 0.5})
    return model


def test_round_trip_keeps_every_field(tmp_path):
    path = tmp_path / "c.pt"
    model = _save(path)
    state = load_checkpoint(path, "detect")
    assert set(state) == {"format", "version", "task", "config", "model", "optimizer",
                          "scheduler", "step", "rng", "metrics"}
    assert state["step"] == 7 and state["config"] == {"name": "tiny"}
    assert torch.equal(state["model"]["weight"], model.weight)


def test_wrong_task_is_refused(tmp_path):
    path = tmp_path / "c.pt"
    _save(path, task="drive")
    with pytest.raises(CheckpointError, match="for task 'drive', not 'detect'"):
        load_checkpoint(path, "detect")


def test_truncated_checkpoint_is_a_clear_error(tmp_path):
    path = tmp_path / "c.pt"
    _save(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        load_checkpoint(path)


def test_a_flipped_bit_in_the_weights_is_refused(tmp_path):
    # torch.load itself would load the damaged tensor without complaint.
    path = tmp_path / "c.pt"
    model = _save(path)
    data = bytearray(path.read_bytes())
    at = data.find(model.weight.detach().numpy().tobytes())
    assert at > 0
    data[at + 1] ^= 0x04
    path.write_bytes(bytes(data))
    assert not torch.equal(torch.load(path, weights_only=True)["model"]["weight"], model.weight)
    with pytest.raises(CheckpointError, match="CRC mismatch"):
        load_checkpoint(path)


class _Evil:
    def __reduce__(self):
        return (print, ("pwned",))


def test_pickle_with_code_is_refused(tmp_path):
    path = tmp_path / "evil.pt"
    torch.save({"format": "roadsight", "payload": _Evil()}, path)
    with pytest.raises(CheckpointError, match=r"needs code to load \(__builtin__.print") as refused:
        load_checkpoint(path)
    assert "weights_only" not in str(refused.value)
    plain = tmp_path / "plain.pkl"
    plain.write_bytes(pickle.dumps(_Evil()))
    with pytest.raises(CheckpointError):
        load_checkpoint(plain)


def test_missing_file_and_foreign_payload(tmp_path):
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(tmp_path / "none.pt")
    foreign = tmp_path / "foreign.pt"
    torch.save({"state_dict": {}}, foreign)
    with pytest.raises(CheckpointError, match="not a roadsight checkpoint"):
        load_checkpoint(foreign)


@pytest.mark.parametrize(("make", "said"), [
    (lambda p: torch.save(torch.nn.Linear(3, 2).state_dict(), p),
     "a plain PyTorch file holding a state_dict of 2 tensors (first 'weight')"),
    (lambda p: torch.save(torch.nn.Sequential(torch.nn.Linear(3, 2)), p),
     "a pickled Python object that needs code to load (torch.nn.modules.container.Sequential"),
    (lambda p: torch.save({"state_dict": {}, "epoch": 3}, p),
     "a plain PyTorch file holding a dict with keys 'state_dict', 'epoch'"),
    (lambda p: torch.save(torch.zeros(4, 2), p), "holding one tensor of shape (4, 2)"),
    (lambda p: p.write_bytes(bytes(range(256)) * 4), "not a PyTorch file"),
    (lambda p: p.write_text("model = resnet18\n"), "a text file, not a PyTorch file"),
], ids=["state_dict", "whole-module", "training-dict", "tensor", "random-bytes", "text"])
def test_a_foreign_pt_file_is_described_never_loaded_unsafely(tmp_path, make, said):
    path = tmp_path / "foreign.pt"
    make(path)
    with pytest.raises(CheckpointError) as refused:
        load_checkpoint(path)
    message = str(refused.value)
    assert message.startswith(f"{path}: not a roadsight checkpoint: ")
    assert said in message
    assert "weights_only" not in message and "\n" not in message
