"""The chapter-5 control models: Base CNN, L1, L2, L2 Fb, L2 Fb Skip.

Our reading of Figs. 5.1-5.4 (``specs/seed.md``): f_t is the backbone's feature vector,
y_{t-1} = (steering, throttle) of the previous step (y_{-1} = 0), a final FC maps the last
LSTM's output to y_t:

    base       y_t = FC(ReLU(f_t))
    l1         h1 = LSTM1([f_t, y_{t-1}])                 y its own output, always
    l2         h1 = LSTM1(f_t);            h2 = LSTM2(h1)
    l2fb       h1 = LSTM1([f_t, y_{t-1}]); h2 = LSTM2(h1)
    l2fbskip   h1 = LSTM1(y_{t-1});        h2 = LSTM2([h1, f_t])

For l2fb / l2fbskip, ``feedback`` chooses y_{t-1} *during training*: the ground truth ("gt")
or the model's own prediction ("pre", gradients flow through it: full BPTT inside the
window). Evaluation and live driving always feed back the model's own outputs: no model sees
a ground-truth past command at test time. A "gt" model is therefore trained on inputs it never
gets when driving (exposure bias); scheduled sampling (``own`` in ``forward``) feeds back its
own output at a growing share of the training steps.

Input: float ``(N, M, 3, H, W)`` RGB in [0, 1] (N sequences, M frames); output
``(N, M, 2)`` = steering, throttle. ``step(frame)`` is the streaming form for live use.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from roadsight.core.config import config_from_dict
from roadsight.core.errors import ConfigError
from roadsight.datasets.steering import prepare_frame
from roadsight.drive.backbones import BackboneConfig, build_backbone

ARCHITECTURES = ("base", "l1", "l2", "l2fb", "l2fbskip")
FEEDBACK_ARCHS = ("l2fb", "l2fbskip")
# Table 5.1's rows: (label, arch, feedback) and the document's simulator MAE / Std.
TABLE_ROWS = (
    ("Base CNN", "base", None, 0.036, 0.084),
    ("L1", "l1", None, 0.045, 0.081),
    ("L2", "l2", None, 0.041, 0.092),
    ("L2 Fb GT", "l2fb", "gt", 0.039, 0.087),
    ("L2 Fb PRE", "l2fb", "pre", 0.043, 0.080),
    ("L2 Fb Skip GT", "l2fbskip", "gt", 0.036, 0.083),
    ("L2 Fb Skip PRE", "l2fbskip", "pre", 0.046, 0.075),
)
N_COMMANDS = 2  # steering, throttle


@dataclass
class ModelConfig:
    """One chapter-5 model."""

    arch: str = "l2fbskip"
    feedback: str | None = None  # l2fb / l2fbskip only: "gt" or "pre" (None: "gt")
    hidden: int = 32  # LSTM size (the document does not give it)
    frame_size: tuple[int, int] = (40, 80)  # (H, W) live frames are resized to, as in training
    backbone: BackboneConfig = dataclasses.field(default_factory=BackboneConfig)


def parse_arch(name: str) -> tuple[str, str | None]:
    """``l2-fb-skip-gt`` / ``L2 Fb Skip GT`` / ``l2fbskip`` -> (arch, feedback)."""
    key = name.lower().replace("-", "").replace("_", "").replace(" ", "")
    key = key.removesuffix("cnn")
    for suffix in ("gt", "pre", "op"):
        if key.endswith(suffix) and key[: -len(suffix)] in FEEDBACK_ARCHS:
            return key[: -len(suffix)], "pre" if suffix == "op" else suffix
    if key in ARCHITECTURES:
        return key, ("gt" if key in FEEDBACK_ARCHS else None)
    raise ConfigError(f"unknown architecture {name!r}; choose one of {', '.join(ARCHITECTURES)} "
                      "(l2fb / l2fbskip with -gt or -pre)")


def check_model_config(config: ModelConfig) -> ModelConfig:
    """Normalize feedback (l1 always 'pre', base/l2 none) and reject impossible pairs."""
    if config.arch not in ARCHITECTURES:
        raise ConfigError(f"model.arch: {config.arch!r} is not one of {list(ARCHITECTURES)}")
    if config.arch in FEEDBACK_ARCHS:
        if config.feedback is None:
            return dataclasses.replace(config, feedback="gt")
        if config.feedback not in ("gt", "pre"):
            raise ConfigError(f"model.feedback: {config.arch} needs 'gt' or 'pre', not "
                              f"{config.feedback!r}")
        return config
    if config.feedback is not None and not (config.arch == "l1" and config.feedback == "pre"):
        raise ConfigError(f"model.feedback: {config.arch} takes no --feedback (only l2fb and "
                          "l2fbskip are trained with GT or PRE feedback; l1 always feeds back "
                          "its own output)")
    return dataclasses.replace(config, feedback="pre" if config.arch == "l1" else None)


def frames_to_tensor(frames: np.ndarray | torch.Tensor) -> torch.Tensor:
    """uint8 ``(..., H, W, 3)`` -> float ``(..., 3, H, W)`` in [0, 1]."""
    if isinstance(frames, np.ndarray):
        frames = torch.from_numpy(np.require(frames, requirements=["C", "W"]))
    x = frames
    return x.movedim(-1, -3).float().div_(255.0)


State = tuple[torch.Tensor, ...]


class SteeringModel(nn.Module):
    """A backbone plus one of the five heads; see the module docstring for the wiring.

    Args:
        backbone: module mapping ``(B, 3, H, W)`` in [0, 1] to ``(B, F)``, with ``out_features``.
        arch: one of ``ARCHITECTURES``.
        feedback: "gt" or "pre" for l2fb / l2fbskip (training only), "pre" for l1, else None.
        hidden: LSTM hidden size.
        frame_size: ``(H, W)`` frames are resized to by ``step`` (as the training data was).
    """

    def __init__(self, backbone: nn.Module, arch: str, feedback: str | None, hidden: int,
                 frame_size: tuple[int, int]) -> None:
        super().__init__()
        self.backbone = backbone
        self.arch = arch
        self.feedback = feedback
        self.frame_size = tuple(frame_size)
        f, h, y = backbone.out_features, hidden, N_COMMANDS
        if arch == "base":
            self.head = nn.Sequential(nn.ReLU(), nn.Linear(f, y))
        else:
            first_in = {"l1": f + y, "l2": f, "l2fb": f + y, "l2fbskip": y}[arch]
            self.lstm1 = nn.LSTMCell(first_in, h)
            if arch != "l1":
                self.lstm2 = nn.LSTMCell(h + f if arch == "l2fbskip" else h, h)
            self.head = nn.Linear(h, y)
        self._live: tuple[torch.Tensor, State | None] | None = None
        self._recent: torch.Tensor | None = None  # the last live frames (motion input)

    @property
    def recurrent(self) -> bool:
        return self.arch != "base"

    @property
    def motion(self) -> int:
        """Frames back of the second stacked input frame (0: one frame per step)."""
        return getattr(self.backbone, "motion", 0)

    def features(self, frames: torch.Tensor) -> torch.Tensor:
        """``(N, M, 3, H, W)`` -> ``(N, M, F)``: the CNN runs on all frames at once.

        With ``motion`` g, frame t is stacked with frame t - g of the window, or with its
        first frame where t < g (live driving does the same from the last reset).
        """
        n, m = frames.shape[:2]
        if self.motion:
            earlier = (torch.arange(m, device=frames.device) - self.motion).clamp(min=0)
            frames = torch.cat([frames, frames[:, earlier]], dim=2)
        return self.backbone(frames.flatten(0, 1)).view(n, m, -1)

    @torch.no_grad()
    def live_features(self, frames: torch.Tensor) -> torch.Tensor:
        """``(T, 3, H, W)`` consecutive live frames -> ``(T, F)``, remembering the last
        ``motion`` frames across calls (``reset`` forgets them)."""
        if not self.motion:
            return self.backbone(frames)
        if len(frames) == 1 and self.motion == 1:
            # Live driving's one frame a step: the same stack as below in two ops, not six (a
            # step() is a few dozen small ops, each ~5 us on a slow core).
            earlier = frames if self._recent is None else self._recent
            self._recent = frames
            return self.backbone(torch.cat([frames, earlier], dim=1))
        seen = frames if self._recent is None else torch.cat([self._recent, frames])
        first = len(seen) - len(frames)
        earlier = (torch.arange(first, len(seen), device=frames.device)
                   - self.motion).clamp(min=0)
        self._recent = seen[-self.motion:]
        return self.backbone(torch.cat([frames, seen[earlier]], dim=1))

    def forward(self, frames: torch.Tensor, targets: torch.Tensor | None = None,
                return_hidden: bool = False, own: torch.Tensor | None = None
                ) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        """Commands ``(N, M, 2)`` for a batch of sequences, starting from zero state.

        ``targets`` ``(N, M, 2)`` are the ground-truth commands, used as y_{t-1} only in
        training mode with GT feedback. ``own`` ``(N, M)`` bool (scheduled sampling) marks
        the steps whose own output is fed back instead of the truth. ``return_hidden`` also
        returns LSTM1's outputs ``(N, M, hidden)`` (for wiring checks).
        """
        feats = self.features(frames)
        use_gt = self.training and self.feedback == "gt" and targets is not None
        out, h1s, _ = self.recur(feats, None, None, targets if use_gt else None,
                                 own if use_gt else None)
        return (out, h1s) if return_hidden else out

    def recur(self, feats: torch.Tensor, y_prev: torch.Tensor | None, state: State | None,
              teacher: torch.Tensor | None = None, own: torch.Tensor | None = None
              ) -> tuple[torch.Tensor, torch.Tensor, tuple[torch.Tensor, State | None]]:
        """Run the head over ``(N, M, F)`` features from (``y_prev``, ``state``).

        Returns the commands ``(N, M, 2)``, LSTM1's outputs ``(N, M, hidden)`` (empty for
        base) and the carry (y of the last step, LSTM states) for streaming.
        """
        n, m, _ = feats.shape
        if self.arch == "base":
            out = self.head(feats)
            return out, feats.new_zeros(n, m, 0), (out[:, -1], None)
        y = feats.new_zeros(n, N_COMMANDS) if y_prev is None else y_prev
        s1 = s2 = None
        if state is not None:
            s1 = (state[0], state[1])
            if len(state) == 4:
                s2 = (state[2], state[3])
        outs, h1s = [], []
        for t in range(m):
            f = feats[:, t]
            if self.arch in ("l1", "l2fb"):
                first_in = torch.cat([f, y], 1)
            else:
                first_in = f if self.arch == "l2" else y  # l2fbskip: fed-back commands only
            s1 = self.lstm1(first_in, s1)
            if self.arch == "l1":
                top = s1[0]
            else:
                second_in = torch.cat([s1[0], f], 1) if self.arch == "l2fbskip" else s1[0]
                s2 = self.lstm2(second_in, s2)
                top = s2[0]
            out = self.head(top)
            outs.append(out)
            h1s.append(s1[0])
            y = out
            if teacher is not None:
                # GT feedback: the true commands of t; throttle the model's own where unknown.
                truth = teacher[:, t]
                if own is not None:
                    truth = torch.where(own[:, t, None], torch.nan, truth)
                y = torch.where(torch.isnan(truth), out.detach(), truth)
        carry_state = (*s1, *s2) if s2 is not None else (*s1,)
        return torch.stack(outs, 1), torch.stack(h1s, 1), (y, carry_state)

    # ---- streaming (live driving, evaluation) ------------------------------------------------
    def reset(self) -> None:
        """Forget the recurrent state, the fed-back commands (y_{-1} = 0) and the frames."""
        self._live = None
        self._recent = None

    @torch.no_grad()
    def step_features(self, feats: torch.Tensor) -> torch.Tensor:
        """Advance the live state by ``(M, F)`` features of consecutive frames; ``(M, 2)``."""
        y_prev, state = self._live if self._live is not None else (None, None)
        out, _, carry = self.recur(feats[None], y_prev, state)
        self._live = carry
        return out[0]

    def step(self, frame: np.ndarray) -> tuple[float, float]:
        """One live frame (RGB uint8 ``H x W x 3``, any size) -> (steering, throttle).

        Keeps the LSTM state and feeds back its own output; call ``eval()`` first (models from
        ``roadsight.load`` already are) and ``reset()`` at the start of each drive.
        """
        x = frames_to_tensor(prepare_frame(frame, self.frame_size))[None]
        # inference_mode, not no_grad: a step is a few dozen tiny ops, and skipping their
        # version counters and view tracking is ~10 % of it.
        with torch.inference_mode():
            x = x.to(next(self.parameters()).device)
            steering, throttle = self.step_features(self.live_features(x))[-1].tolist()
        return steering, throttle


LOSSES = ("mse", "l1", "huber")


def steering_loss(pred: torch.Tensor, steering: torch.Tensor, throttle: torch.Tensor,
                  throttle_mask: torch.Tensor, kind: str = "mse",
                  steering_mask: torch.Tensor | None = None, huber_delta: float = 0.1
                  ) -> dict[str, torch.Tensor]:
    """Eq. 5.1: mean over the N x M frames of squared steering + squared throttle error;
    the throttle term is masked where the data has no throttle (real road), the steering
    term where ``steering_mask`` is 0 (labels hidden by the random-frames protocol).

    ``kind="l1"`` uses absolute errors instead: the loss whose optimum is the conditional
    median, i.e. what the MAE of eq. 5.2 rewards (keyboard-driven logs are mostly exact zeros
    with short spikes, where the squared loss's conditional mean loses to predicting 0).
    ``"huber"`` is squared below ``huber_delta`` and absolute above.
    """
    if kind not in LOSSES:
        raise ConfigError(f"loss: {kind!r} is not one of {', '.join(LOSSES)} (mse = eq. 5.1)")
    if kind == "mse":
        def error(d: torch.Tensor) -> torch.Tensor:
            return d.pow(2)
    elif kind == "l1":
        error = torch.abs
    else:
        def error(d: torch.Tensor) -> torch.Tensor:
            return torch.nn.functional.huber_loss(d, torch.zeros_like(d), reduction="none",
                                                  delta=huber_delta)
    if steering_mask is None:
        steer_term = error(pred[..., 0] - steering).mean()
    else:
        diff = torch.where(steering_mask > 0, pred[..., 0] - steering.nan_to_num(0.0), 0.0)
        steer_term = (error(diff) * steering_mask).sum() / steering_mask.sum().clamp(min=1)
    throttle_term = (error(pred[..., 1] - throttle) * throttle_mask).mean()
    return {"loss": steer_term + throttle_term, "steering": steer_term, "throttle": throttle_term}


def build_model(config: ModelConfig) -> SteeringModel:
    """The model a (checked) ``ModelConfig`` describes."""
    config = check_model_config(config)
    return SteeringModel(build_backbone(config.backbone), config.arch, config.feedback,
                         config.hidden, config.frame_size)


def build_from_config(config: dict[str, Any]) -> SteeringModel:
    """Rebuild from a checkpoint's config (``roadsight.load``); the weights come from the
    checkpoint, so a frozen backbone is built without fetching its pretrained weights."""
    model_dict = dict(config["model"])
    model_config = config_from_dict(ModelConfig, model_dict, "model")
    model_config = dataclasses.replace(
        model_config, backbone=dataclasses.replace(model_config.backbone, weights=None))
    return build_model(model_config)
