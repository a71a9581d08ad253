"""Every command that takes a model file checks its task before doing any work."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from roadsight.cli.main import main
from roadsight.core.checkpoint import save_checkpoint


@pytest.fixture
def files(tmp_path: Path) -> dict[str, Path]:
    """A checkpoint of each task (only the header matters to the check), a data folder, and
    ONNX files: one not exported by roadsight, one carrying a detector's metadata."""
    import onnx
    from onnx import TensorProto, helper

    made = {}
    for task in ("detect", "video", "drive"):
        made[task] = tmp_path / f"{task}.pt"
        save_checkpoint(made[task], task=task, config={}, model=torch.nn.Linear(2, 2))
    graph = helper.make_graph([helper.make_node("Identity", ["x"], ["y"])], "g",
                              [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1])],
                              [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1])])
    foreign = helper.make_model(graph)
    made["foreign.onnx"] = tmp_path / "foreign.onnx"
    onnx.save(foreign, str(made["foreign.onnx"]))
    entry = foreign.metadata_props.add()
    entry.key, entry.value = "roadsight_model_config", "{}"
    made["detect.onnx"] = tmp_path / "detect.onnx"
    onnx.save(foreign, str(made["detect.onnx"]))
    made["data"] = tmp_path / "data"
    made["data"].mkdir()
    made["out"] = tmp_path / "out"
    return made


# (argv with MODEL in the model's place, the file to give, what the refusal names)
CASES = [
    (["detect", "val", "--model", "MODEL", "--data", "DATA"], "drive", "'detect'"),
    (["detect", "val", "--model", "MODEL", "--data", "DATA"], "foreign.onnx", "not exported"),
    (["detect", "predict", "--model", "MODEL", "DATA", "--out", "OUT"], "video", "'detect'"),
    (["detect", "export", "--model", "MODEL", "--out", "OUT"], "drive", "'detect'"),
    (["detect", "export", "--model", "MODEL", "--out", "OUT"], "detect.onnx", "an ONNX export"),
    (["video", "train", "--detector", "MODEL", "--data", "DATA", "--out", "OUT"], "drive",
     "'detect'"),
    (["video", "val", "--detector", "MODEL", "--data", "DATA"], "video", "'detect'"),
    (["video", "val", "--model", "MODEL", "--detector", "DETECT", "--data", "DATA"], "detect",
     "'video'"),
    (["video", "predict", "--model", "MODEL", "--data", "DATA", "--out", "OUT"], "drive",
     "'video' (temporal detector) or 'detect'"),
    (["track", "predict", "--model", "MODEL", "DATA", "--out", "OUT"], "drive", "'detect'"),
    (["track", "predict", "--model", "MODEL", "DATA", "--out", "OUT"], "detect.onnx",
     "an ONNX export"),
    (["drive", "val", "--model", "MODEL", "--data", "DATA"], "detect", "'drive'"),
    (["drive", "predict", "--model", "MODEL", "--data", "DATA", "--out", "OUT"], "video",
     "'drive'"),
    (["drive", "serve", "--model", "MODEL", "--timeout", "0.1", "--port", "45999"], "detect",
     "'drive' (steering model)"),
    (["drive", "closed-loop", "--model", "MODEL", "--steps", "1"], "detect", "'drive'"),
    (["drive", "carracing", "eval", "--model", "MODEL", "--seeds", "0"], "detect", "'drive'"),
    (["drive", "carracing", "dagger", "--model", "MODEL", "--data", "DATA", "--out", "OUT"],
     "video", "'drive'"),
]


@pytest.mark.parametrize(("argv", "given", "named"), CASES,
                         ids=[" ".join(c[0][:2]) + f" {c[1]}" for c in CASES])
def test_a_model_of_the_wrong_task_is_one_line_and_exit_2(files, capsys, argv, given,
                                                           named) -> None:
    args = [str({"MODEL": files[given], "DATA": files["data"], "OUT": files["out"],
                 "DETECT": files["detect"]}.get(a, a)) for a in argv]
    with pytest.raises(SystemExit) as stop:
        main(args)
    err = capsys.readouterr().err
    assert stop.value.code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert str(files[given]) in err and named in err
    assert not files["out"].exists()


def test_the_refusal_names_the_file_its_task_and_the_task_needed(files, capsys) -> None:
    with pytest.raises(SystemExit):
        main(["drive", "serve", "--model", str(files["detect"]), "--timeout", "0.1"])
    err = capsys.readouterr().err
    assert (f"{files['detect']}: a checkpoint of task 'detect' (detector), but this command "
            f"needs task 'drive' (steering model)") in err


def test_the_right_task_passes_the_check(files) -> None:
    from roadsight.core.checkpoint import require_task

    assert require_task(files["video"], ("detect", "video")) == "video"
    assert require_task(files["detect.onnx"], "detect", onnx=True) == "detect"
