"""``roadsight detect ...`` on a tiny KITTI root: help, anchors, train, val, predict, export."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from roadsight.cli.main import main, main_group


def run(*args: str) -> str:
    result = CliRunner().invoke(main_group, list(args), catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result.output


@pytest.mark.parametrize("command", ["anchors", "train", "val", "predict", "export",
                                     "cv-ensemble"])
def test_every_command_explains_itself(command: str) -> None:
    text = run("detect", command, "--help")
    assert "Usage:" in text and len(text.splitlines()) > 5


def test_anchors_prints_kmeans_shapes_and_saves_a_config(tiny_kitti, tmp_path) -> None:
    text = run("detect", "anchors", "--data", str(tiny_kitti), "--k", "3",
               "--save", str(tmp_path / "a.yaml"))
    assert "anchors: [[" in text and "mean best IoU" in text
    assert "anchors:" in (tmp_path / "a.yaml").read_text()


@pytest.fixture(scope="module")
def trained(tiny_kitti, tmp_path_factory):
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # see conftest.one_torch_thread (module scope runs before it)
    run_dir = tmp_path_factory.mktemp("cli") / "run"
    text = run("detect", "train", "--config", "squeezenet-v1", "--data", str(tiny_kitti),
               "--steps", "2", "--batch-size", "2", "--weights", "none", "--device", "cpu",
               "--out", str(run_dir), "model.input_size=[96,48]", "model.classes=[Car]",
               "model.anchors=null", "model.anchors_k=3", "loop.log_every=1")
    torch.set_num_threads(threads)
    assert "step 2" in text
    return run_dir


def test_train_writes_run_folder(trained) -> None:
    assert (trained / "checkpoints" / "last.pt").exists()
    assert (trained / "config.yaml").exists() and (trained / "metrics.csv").exists()
    header = (trained / "metrics.csv").read_text().splitlines()[0]
    assert {"loss", "loss_cls", "loss_bg", "loss_box"} <= set(header.split(","))


def test_val_prints_the_kitti_table_and_costs(trained, tiny_kitti, tmp_path) -> None:
    text = run("detect", "val", "--model", str(trained / "checkpoints" / "last.pt"),
               "--data", str(tiny_kitti), "--out", str(tmp_path))
    assert "GFLOPs" in text and "FPS" in text and "parameters" in text
    assert len(list((tmp_path / "data").glob("*.txt"))) == 6


def test_predict_writes_results_and_drawings(trained, tiny_kitti, tmp_path) -> None:
    run("detect", "predict", "--model", str(trained / "checkpoints" / "last.pt"),
        str(tiny_kitti), "--out", str(tmp_path))
    assert len(list((tmp_path / "data").glob("*.txt"))) == 6
    assert len(list((tmp_path / "images").glob("*.png"))) == 6


def test_val_of_a_checkpoint_twice_is_an_ensemble_with_the_same_boxes_at_twice_the_cost(
        trained, tiny_kitti, tmp_path) -> None:
    import json

    last = str(trained / "checkpoints" / "last.pt")
    run("detect", "val", "--model", last, "--data", str(tiny_kitti), "--out", str(tmp_path / "a"))
    text = run("detect", "val", "--model", last, "--model", last, "--data", str(tiny_kitti),
               "--out", str(tmp_path / "b"))
    assert f"model {last} + {last}" in text
    one, two = (json.loads((tmp_path / d / "val.json").read_text())["model_size"]
                for d in ("a", "b"))
    assert two["parameters"] == 2 * one["parameters"]
    # Two identical models: every box twice, NMS keeps one, the vote averages equal boxes.
    files = sorted((tmp_path / "a" / "data").glob("*.txt"))
    assert len(files) == 6 and sum(len(p.read_text().splitlines()) for p in files) > 6
    for path in files:
        assert (tmp_path / "b" / "data" / path.name).read_text() == path.read_text()


def test_an_ensemble_refuses_onnx_members_and_models_that_disagree(trained, tiny_config,
                                                                   tmp_path, capsys) -> None:
    from roadsight.core.errors import RoadsightError
    from roadsight.detect.model import build_detector
    from roadsight.detect.predictor import EnsemblePredictor, TorchPredictor

    last = str(trained / "checkpoints" / "last.pt")
    onnx_path = tmp_path / "m.onnx"
    run("detect", "export", "--model", last, "--out", str(onnx_path))
    with pytest.raises(SystemExit) as stop:
        main(["detect", "predict", "--model", last, "--model", str(onnx_path), str(tmp_path),
              "--out", str(tmp_path / "p")])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert f"{onnx_path}: an ensemble runs .pt checkpoints only" in err
    assert "Traceback" not in err and not (tmp_path / "p").exists()
    small = TorchPredictor(build_detector(tiny_config()))
    wide = TorchPredictor(build_detector(tiny_config(input_size="[128,48]")))
    with pytest.raises(RoadsightError, match=r"b.pt: input_size \(48, 128\) differs from a.pt"):
        EnsemblePredictor([small, wide], ["a.pt", "b.pt"])


def test_export_then_predict_with_onnx_runtime(trained, tiny_kitti, tmp_path) -> None:
    onnx_path = tmp_path / "m.onnx"
    text = run("detect", "export", "--model", str(trained / "checkpoints" / "last.pt"),
               "--out", str(onnx_path))
    assert f"wrote {onnx_path} (onnx fp32" in text
    image = next((tiny_kitti / "training" / "image_2").glob("*.png"))
    run("detect", "predict", "--model", str(onnx_path), str(image), "--out", str(tmp_path / "p"))
    assert (tmp_path / "p" / "data" / f"{image.stem}.txt").exists()


def test_int8_export_writes_the_int8_model_to_out_and_nothing_else(trained, tiny_kitti,
                                                                  tmp_path) -> None:
    import onnx

    out = tmp_path / "x.onnx"
    text = run("detect", "export", "--model", str(trained / "checkpoints" / "last.pt"),
               "--out", str(out), "--int8", "--calib", str(tiny_kitti), "--calib-frames", "2")
    assert f"wrote {out} (onnx static INT8" in text
    assert [p.name for p in tmp_path.iterdir()] == ["x.onnx"]
    ops = {node.op_type for node in onnx.load(str(out)).graph.node}
    assert "QuantizeLinear" in ops and "DequantizeLinear" in ops


@pytest.mark.parametrize(("extra", "said"), [
    (["--int8", "--calib", "EMPTY"], "EMPTY: no images"),
    (["--int8", "--calib", "EMPTY", "--opset", "12"], "--int8 needs --opset 13 or more"),
    (["--int8"], "--int8 needs --calib"),
    (["--calib", "EMPTY"], "--calib is only used with --int8"),
], ids=["empty-calib", "old-opset", "no-calib", "calib-without-int8"])
def test_export_checks_every_input_before_writing_anything(trained, tmp_path, capsys, extra,
                                                           said) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    out = tmp_path / "x.onnx"
    with pytest.raises(SystemExit) as stop:
        main(["detect", "export", "--model", str(trained / "checkpoints" / "last.pt"),
              "--out", str(out), *[str(empty) if a == "EMPTY" else a for a in extra]])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and said.replace("EMPTY", str(empty)) in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty"]


def test_export_out_must_be_an_onnx_file(trained, tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["detect", "export", "--model", str(trained / "checkpoints" / "last.pt"),
              "--out", str(tmp_path / "model.pt")])
    assert stop.value.code == 2 and "name an .onnx file" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_unknown_preset_is_a_one_line_error(tiny_kitti, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["detect", "train", "--config", "no-such-preset", "--data", str(tiny_kitti)])
    assert stop.value.code == 2
    assert "no detector preset 'no-such-preset'" in capsys.readouterr().err


def test_predict_runs_and_draws_on_real_kitti_frames(trained, shared_data, tmp_path) -> None:
    root = shared_data / "kitti_object"
    text = run("detect", "predict", "--model", str(trained / "checkpoints" / "last.pt"),
               str(root), "--out", str(tmp_path), "--draw-score", "0")
    assert "20 images" in text
    drawn = sorted((tmp_path / "images").glob("*.png"))
    assert len(drawn) == 20
    from roadsight.formats.kitti_object import read_image, read_results

    # Drawn at the frame's own size (sizes vary in KITTI), results inside the frame.
    original = read_image(root / "training" / "image_2" / drawn[0].name)
    assert read_image(drawn[0]).shape == original.shape
    results = read_results(tmp_path / "data" / f"{drawn[0].stem}.txt")
    assert (results.bbox[:, 2] <= original.shape[1]).all()


def test_kmeans_anchors_on_too_few_boxes_say_how_many_and_what_to_do(tiny_kitti, tmp_path,
                                                                     capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["detect", "train", "--data", str(tiny_kitti), "--steps", "1", "--weights", "none",
              "--out", str(tmp_path / "run"), "model.anchors=null", "model.classes=[Car]",
              "model.input_size=[96,48]", "model.anchors_k=30"])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and len(err.strip().splitlines()) == 1
    assert "need at least 30 boxes (model.anchors_k=30)" in err
    assert "the 6 frames used hold" in err and "lower model.anchors_k" in err
    assert not (tmp_path / "run").exists()


def test_resume_refuses_an_override_that_changes_the_model(trained, tiny_kitti, tmp_path,
                                                           capsys) -> None:
    import shutil

    run_dir = tmp_path / "run"
    shutil.copytree(trained, run_dir)
    before = {p: p.read_bytes() for p in (run_dir / "config.yaml",
                                          run_dir / "checkpoints" / "last.pt")}
    with pytest.raises(SystemExit) as stop:
        main(["detect", "train", "--data", str(tiny_kitti), "--out", str(run_dir), "--resume",
              "--steps", "3", "--lr", "0.5", "model.input_size=[128,64]", "loop.log_every=2"])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and len(err.strip().splitlines()) == 1
    assert "model.input_size: [96, 48] -> [128, 64]" in err and "optim.lr" in err
    assert "loop.steps:" not in err and "loop.log_every:" not in err
    assert all(p.read_bytes() == data for p, data in before.items())


def test_resume_accepts_more_steps_and_another_cadence(trained, tiny_kitti, tmp_path) -> None:
    import shutil

    run_dir = tmp_path / "run"
    shutil.copytree(trained, run_dir)
    text = run("detect", "train", "--data", str(tiny_kitti), "--out", str(run_dir), "--resume",
               "--steps", "3", "--device", "cpu", "loop.log_every=2")
    assert "step 3" in text


@pytest.mark.parametrize("argv", [["detect", "train"], ["video", "train"], ["drive", "train"],
                                  ["drive", "carracing", "train"]])
def test_every_resume_option_says_what_may_change(argv) -> None:
    text = " ".join(run(*argv, "--help").split())
    assert "--resume" in text and "loop.steps, loop.log_every" in text and "refused" in text


@pytest.mark.parametrize(("override", "key"), [
    ("model.input_size=[0,0]", "model.input_size"), ("model.input_size=[1248]", "model.input_size"),
    ("model.classes=[]", "model.classes"), ("model.classes=[Bus]", "model.classes"),
    ("model.classes=[car]", "model.classes"), ("model.anchors_k=0", "model.anchors_k"),
    ("optim.batch_size=0", "optim.batch_size"), ("optim.lr=-1", "optim.lr"),
    ("model.postprocess.nms_iou=2", "model.postprocess.nms_iou"),
])
def test_train_refuses_a_broken_config_before_reading_data(tiny_kitti, tmp_path, capsys,
                                                          override, key) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["detect", "train", "--data", str(tiny_kitti), "--steps", "1", "--weights", "none",
              "--out", str(tmp_path / "run"), "model.input_size=[96,48]", "model.anchors=null",
              override])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err.startswith(f"error: {key}:"), err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "run").exists()


@pytest.mark.parametrize(("make", "said"), [
    (lambda p: __import__("torch").save(__import__("torch").nn.Sequential(), p),
     "a pickled Python object that needs code to load (torch.nn.modules.container.Sequential"),
    (lambda p: p.write_text("squeezenet\n"), "a text file, not a PyTorch file"),
    (lambda p: __import__("roadsight.core.checkpoint", fromlist=["x"]).save_checkpoint(
        p, task="drive", config={}, model=__import__("torch").nn.Linear(1, 1)),
     "a roadsight 'drive' checkpoint"),
], ids=["pickled-module", "text", "roadsight-checkpoint"])
def test_train_weights_that_are_not_a_state_dict_say_what_they_are(tiny_kitti, tmp_path, capsys,
                                                                   make, said) -> None:
    weights = tmp_path / "w.pt"
    make(weights)
    with pytest.raises(SystemExit) as stop:
        main(["detect", "train", "--data", str(tiny_kitti), "--steps", "1", "--weights",
              str(weights), "--out", str(tmp_path / "run"), "model.input_size=[96,48]"])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and len(err.strip().splitlines()) == 1, err
    assert f"{weights}: not a backbone state dict" in err and said in err
    assert "weights_only" not in err


def test_train_help_states_defaults_that_match_the_presets() -> None:
    from roadsight.detect.config import load_detect_config

    text = " ".join(run("detect", "train", "--help").split())
    fast, document = load_detect_config("synth-cpu-10m"), load_detect_config("squeezenet-v1")
    assert f"the document's presets {document.loop.steps}, synth-cpu-10m {fast.loop.steps}" \
        in text.replace("synth- cpu", "synth-cpu")
    assert f"the document's {document.optim.batch_size}" in text
    assert fast.model.backbone.weights is None and "none in synth-cpu-*" in text
