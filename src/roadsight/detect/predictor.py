"""Run a detector on RGB images: the PyTorch model or its ONNX export, one interface.

Both resize every image to the network input, batch, run, post-process with the same
``detect.postprocess`` code and map boxes back to each image's own pixels, so predictions
and evaluations cannot drift apart between the two runtimes. Calling a predictor runs its
three phases, which ``detect.evaluate.Timing`` also times one by one (Ultralytics' speed
line): ``preprocess`` (resize, batch, to the device), ``infer`` (the network) and
``postprocess`` (decode where the graph does not, scores, NMS, boxes to image pixels).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from roadsight.core.checkpoint import ONNX_CONFIG_KEY
from roadsight.core.errors import RoadsightError
from roadsight.detect.config import ModelConfig
from roadsight.detect.model import Detector, rescale
from roadsight.detect.postprocess import Postprocess, class_scores

CONFIG_KEY = ONNX_CONFIG_KEY  # the ONNX metadata key of the model config


class Predictor(Protocol):
    """Anything that turns RGB uint8 ``H×W×3`` images into per-image detections, in three
    phases: ``postprocess(infer(preprocess(images)), sizes)`` is ``__call__(images)``."""

    classes: list[str]
    input_size: tuple[int, int]

    def __call__(self, images: Sequence[np.ndarray]) -> list[dict[str, np.ndarray]]: ...

    def preprocess(self, images: Sequence[np.ndarray]) -> Tensor: ...

    def infer(self, x: Tensor) -> object: ...

    def postprocess(self, raw: object, sizes: list[tuple[int, int]]
                    ) -> list[dict[str, np.ndarray]]: ...

    def synchronize(self) -> None:
        """Wait for queued device work, so a phase's time is its own (CUDA is asynchronous)."""


def to_input(images: Sequence[np.ndarray], input_size: tuple[int, int]) -> Tensor:
    """RGB uint8 images of any sizes -> ``(B, 3, H, W)`` float in [0, 1] at ``input_size``."""
    batch = []
    for rgb in images:
        x = torch.from_numpy(np.array(rgb)).permute(2, 0, 1)[None].float() / 255
        if tuple(x.shape[-2:]) != input_size:
            # antialias, like the training resize (datasets.transforms), so a 2× downscale
            # looks the same at training and at test time.
            x = F.interpolate(x, size=input_size, mode="bilinear", align_corners=False,
                              antialias=True)
        batch.append(x)
    return torch.cat(batch)


def image_sizes(images: Sequence[np.ndarray]) -> list[tuple[int, int]]:
    """Each image's ``(H, W)``: the pixels its boxes are returned in."""
    return [tuple(rgb.shape[:2]) for rgb in images]


def _numpy(detections: list[dict[str, Tensor]]) -> list[dict[str, np.ndarray]]:
    return [{k: v.detach().cpu().numpy() for k, v in d.items()} for d in detections]


class TorchPredictor:
    """A :class:`Detector` in eval mode on ``device``."""

    def __init__(self, model: Detector, device: str | torch.device = "cpu") -> None:
        self.model = model.eval().to(device)
        self.device = device
        self.classes = model.classes
        self.input_size = model.input_size

    def __call__(self, images: Sequence[np.ndarray]) -> list[dict[str, np.ndarray]]:
        return self.postprocess(self.infer(self.preprocess(images)), image_sizes(images))

    def preprocess(self, images: Sequence[np.ndarray]) -> Tensor:
        return to_input(images, self.input_size).to(self.device)

    @torch.no_grad()
    def infer(self, x: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        return self.model.predict_raw(x)

    @torch.no_grad()
    def postprocess(self, raw: tuple[Tensor, Tensor, Tensor], sizes: list[tuple[int, int]]
                    ) -> list[dict[str, np.ndarray]]:
        return _numpy(self.model.detections(*raw, sizes))

    def synchronize(self) -> None:
        if torch.device(self.device).type == "cuda":
            torch.cuda.synchronize(self.device)


class EnsemblePredictor:
    """Several detectors as one: every model sees the same input (with its own test-time views),
    and one post-processing (the first model's) merges all their candidates
    (``Postprocess.merged``). Why: on few real frames a detector's quality is a lottery over
    its training seed, and averaging independently trained models is what evens it out
    (``docs/kitti-fewshot.md``, ensembles); YOLOv5's ``--weights a.pt b.pt`` does the same.
    The models must agree on classes and input size; each costs its own passes."""

    def __init__(self, members: Sequence[TorchPredictor], names: Sequence[str]) -> None:
        if len(members) < 2:
            raise RoadsightError("an ensemble needs at least two models")
        first = members[0]
        for member, name in zip(members[1:], names[1:], strict=True):
            for what in ("classes", "input_size"):
                if getattr(member, what) != getattr(first, what):
                    raise RoadsightError(
                        f"{name}: {what} {getattr(member, what)} differs from {names[0]}'s "
                        f"{getattr(first, what)}; an ensemble's models must agree on them")
        self.members = list(members)
        self.classes = first.classes
        self.input_size = first.input_size
        self.device = first.device

    def __call__(self, images: Sequence[np.ndarray]) -> list[dict[str, np.ndarray]]:
        return self.postprocess(self.infer(self.preprocess(images)), image_sizes(images))

    def preprocess(self, images: Sequence[np.ndarray]) -> Tensor:
        return self.members[0].preprocess(images)

    @torch.no_grad()
    def infer(self, x: Tensor) -> list[tuple[Tensor, Tensor]]:
        """Each model's decoded boxes and class scores, ``(B, A_m, 4)`` and ``(B, A_m, C)``."""
        return [member.model.boxes_and_scores(*member.model.predict_raw(x))
                for member in self.members]

    @torch.no_grad()
    def postprocess(self, raw: list[tuple[Tensor, Tensor]], sizes: list[tuple[int, int]]
                    ) -> list[dict[str, np.ndarray]]:
        first = self.members[0].model
        detections = first.postprocess.merged(raw, first.input_size)
        return _numpy([rescale(d, first.input_size, size)
                       for d, size in zip(detections, sizes, strict=True)])

    def synchronize(self) -> None:
        self.members[0].synchronize()


def config_from_metadata(meta: Mapping[str, str], path: str | Path) -> ModelConfig:
    """The model config an ONNX export carries in its metadata (``export.export_onnx``)."""
    from roadsight.core.config import config_from_dict

    if CONFIG_KEY not in meta:
        raise RoadsightError(f"{path}: not a roadsight detector export (no {CONFIG_KEY})")
    return config_from_dict(ModelConfig, json.loads(meta[CONFIG_KEY]), where=str(path))


class OnnxPredictor:
    """An exported model (``detect.export``) on ONNX Runtime; decoding is in the graph, the
    score selection and NMS run here, in the same code as the PyTorch path."""

    def __init__(self, path: str | Path, threads: int | None = None) -> None:
        try:
            import onnxruntime as ort
        except ImportError:
            raise RoadsightError("running .onnx models needs onnxruntime "
                                 "(pip install onnxruntime)") from None
        options = ort.SessionOptions()
        if threads:
            options.intra_op_num_threads = threads
        try:
            self.session = ort.InferenceSession(str(path), options,
                                                providers=["CPUExecutionProvider"])
        except Exception as problem:  # onnxruntime raises its own untyped errors
            raise RoadsightError(f"{path}: cannot load ONNX model ({problem})") from None
        config = config_from_metadata(self.session.get_modelmeta().custom_metadata_map, path)
        self.classes = config.classes
        self.input_size = (config.input_size[1], config.input_size[0])
        self.background = config.loss.background
        self.nms: Postprocess = config.postprocess

    def raw(self, x: Tensor) -> dict[str, np.ndarray]:
        """Graph outputs ``deltas, logits, boxes`` for an input batch."""
        names = [o.name for o in self.session.get_outputs()]
        values = self.session.run(names, {"images": x.numpy()})
        return dict(zip(names, values, strict=True))

    def __call__(self, images: Sequence[np.ndarray]) -> list[dict[str, np.ndarray]]:
        return self.postprocess(self.infer(self.preprocess(images)), image_sizes(images))

    def preprocess(self, images: Sequence[np.ndarray]) -> Tensor:
        return to_input(images, self.input_size)

    def infer(self, x: Tensor) -> dict[str, np.ndarray]:
        return self.raw(x)

    def postprocess(self, raw: dict[str, np.ndarray], sizes: list[tuple[int, int]]
                    ) -> list[dict[str, np.ndarray]]:
        """Scores and NMS here (the graph decodes), in the same code as the PyTorch path."""
        scores = class_scores(torch.from_numpy(raw["logits"]), self.background)
        detections = self.nms(torch.from_numpy(raw["boxes"]), scores, self.input_size)
        return _numpy([rescale(d, self.input_size, size)
                       for d, size in zip(detections, sizes, strict=True)])

    def synchronize(self) -> None:
        """ONNX Runtime's CPU provider returns when the run is done."""


def load_predictor(path: str | Path, device: str = "cpu") -> Predictor:
    """A checkpoint (``.pt``) or an ONNX export (``.onnx``), ready to run."""
    path = Path(path)
    if not path.exists():
        raise RoadsightError(f"{path}: model file not found")
    if path.suffix == ".onnx":
        return OnnxPredictor(path)
    from roadsight.core.checkpoint import load_model

    return TorchPredictor(load_model(path, task="detect"), device)


def load_predictors(paths: Sequence[str | Path], device: str = "cpu") -> Predictor:
    """One model as :func:`load_predictor` loads it; several (checkpoints only) as an
    :class:`EnsemblePredictor`."""
    if len(paths) == 1:
        return load_predictor(paths[0], device)
    members = []
    for path in paths:
        if Path(path).suffix == ".onnx":
            raise RoadsightError(f"{path}: an ensemble runs .pt checkpoints only (ONNX "
                                 "exports are not supported in one); give the checkpoints")
        members.append(load_predictor(path, device))
    return EnsemblePredictor(members, [str(p) for p in paths])
