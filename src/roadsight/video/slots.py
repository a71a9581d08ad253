"""Chapter 4's temporal model: an LSTM per candidate slot that refines the detector's output.

Per frame the frozen detector gives K pre-NMS candidates (``video.candidates``). Each slot's
LSTM input is, by variant (the document's names):

- **D**: the candidate itself — its box (normalised by the image size) and class scores;
- **F**: visual features — the global average-pooled feature of the tap (the document's
  "visual feature vector", the same for every slot) and the slot's own RoI feature
  (``torchvision.ops.roi_align``, ``roi_size``² cells, on the tap first reduced by a 1×1
  conv to ``feature_dim`` channels: aligning 64 RoIs on all 768 channels of SqueezeNet's
  fire11 and projecting 768·9 values per slot made an F step 3× slower on a CPU and gave the
  LSTM more weights than six training sequences can constrain);
- **FD**: both, concatenated.

The cell is the standard LSTM of eq. 4.1-4.6 (``nn.LSTMCell``: input, forget and output
gates, tanh candidate, c_t = f ⊙ c_{t-1} + i ⊙ g, h_t = o ⊙ tanh(c_t)). From h_t two linear
heads give per-class score corrections and eq. 3.1 box deltas, **residual on the detector**:
refined score = σ(logit(p_detector) + Δ), refined box = decode(δ, candidate box). Both heads
start at zero, so an untrained model *is* the Base detector and training can only move away
from it where the data says so (this is what keeps every variant near or above Base).

State carry (issue 5): slots of two frames are different candidates, so slot k's state must
follow its object, not its index. Each new candidate takes (h, c) of the previous frame's
slot whose *refined* box overlaps it most, if that IoU >= ``carry_iou``; otherwise it starts
from zeros. Several new candidates may inherit one old slot: pre-NMS candidates cluster on
an object, and all of them should see that object's history. We chose this over a dense
per-anchor state because the document's LSTM reads *detections*, and a per-anchor state would
stay behind when an object moves to the next anchor cell.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn
from torchvision.ops import box_iou, roi_align

from roadsight.video.candidates import FrameCandidates

VARIANTS = ("D", "F", "FD")
_EPS = 1e-4


@dataclass(frozen=True)
class SlotState:
    """Recurrent state of the K slots of each image: refined boxes (B, K, 4), h and c (B, K, H)."""

    boxes: Tensor
    hidden: Tensor
    cell: Tensor


@dataclass(frozen=True)
class SlotOutput:
    """One frame's refinement: boxes (B, K, 4) input pixels, scores (B, K, C) in [0, 1], and
    what the loss is computed on: score logits (B, K, C) and box deltas (B, K, 4) relative
    to the candidates."""

    boxes: Tensor
    scores: Tensor
    logits: Tensor
    deltas: Tensor


def decode_deltas(deltas: Tensor, boxes: Tensor) -> Tensor:
    """Eq. 3.1 on (…, 4) candidate boxes: centre moves by (w·dx, h·dy), sides scale by exp."""
    w = (boxes[..., 2] - boxes[..., 0]).clamp(min=1.0)
    h = (boxes[..., 3] - boxes[..., 1]).clamp(min=1.0)
    cx = (boxes[..., 0] + boxes[..., 2]) / 2 + w * deltas[..., 0]
    cy = (boxes[..., 1] + boxes[..., 3]) / 2 + h * deltas[..., 1]
    w = w * deltas[..., 2].clamp(max=4.0).exp()
    h = h * deltas[..., 3].clamp(max=4.0).exp()
    return torch.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], dim=-1)


def encode_boxes(targets: Tensor, boxes: Tensor) -> Tensor:
    """Inverse of :func:`decode_deltas` (eq. 3.5): the deltas that move ``boxes`` to ``targets``."""
    w = (boxes[..., 2] - boxes[..., 0]).clamp(min=1.0)
    h = (boxes[..., 3] - boxes[..., 1]).clamp(min=1.0)
    tw = (targets[..., 2] - targets[..., 0]).clamp(min=1.0)
    th = (targets[..., 3] - targets[..., 1]).clamp(min=1.0)
    dx = ((targets[..., 0] + targets[..., 2]) - (boxes[..., 0] + boxes[..., 2])) / (2 * w)
    dy = ((targets[..., 1] + targets[..., 3]) - (boxes[..., 1] + boxes[..., 3])) / (2 * h)
    return torch.stack([dx, dy, (tw / w).log(), (th / h).log()], dim=-1)


def carry_state(previous: SlotState, boxes: Tensor, min_iou: float) -> tuple[Tensor, Tensor]:
    """(h, c) for new candidates ``boxes`` (B, K, 4): the best-IoU old slot's, else zeros."""
    hidden, cell = [], []
    for b in range(boxes.shape[0]):
        iou = box_iou(boxes[b], previous.boxes[b])               # (K_new, K_old)
        best, source = iou.max(dim=1)
        keep = (best >= min_iou).to(previous.hidden.dtype)[:, None]
        hidden.append(previous.hidden[b, source] * keep)
        cell.append(previous.cell[b, source] * keep)
    return torch.stack(hidden), torch.stack(cell)


class SlotLSTM(nn.Module):
    """Refines K detector candidates per frame with a per-slot LSTM (module docstring).

    Args:
        variant: "D", "F" or "FD" (which inputs the LSTM reads).
        num_classes: C, the detector's object classes.
        feature_channels: channels of the detector tap used for F.
        hidden: LSTM state size H.
        feature_dim: size each visual feature (global, RoI) is projected to before the LSTM.
        roi_size: RoI-align output cells per side.
        carry_iou: minimum IoU for a new candidate to inherit an old slot's state.
    """

    def __init__(self, variant: str, num_classes: int, feature_channels: int, hidden: int = 128,
                 feature_dim: int = 64, roi_size: int = 3, carry_iou: float = 0.3) -> None:
        super().__init__()
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, not {variant!r}")
        self.variant = variant
        self.uses_detections = "D" in variant
        self.uses_features = "F" in variant
        self.num_classes = num_classes
        self.roi_size = roi_size
        self.carry_iou = carry_iou
        inputs = 0
        if self.uses_detections:
            inputs += 4 + num_classes
        if self.uses_features:
            self.global_proj = nn.Sequential(nn.Linear(feature_channels, feature_dim), nn.ReLU())
            self.roi_reduce = nn.Sequential(nn.Conv2d(feature_channels, feature_dim, 1),
                                            nn.ReLU())
            self.roi_proj = nn.Sequential(
                nn.Linear(feature_dim * roi_size * roi_size, feature_dim), nn.ReLU())
            inputs += 2 * feature_dim
        self.cell = nn.LSTMCell(inputs, hidden)
        self.score_head = nn.Linear(hidden, num_classes)
        self.box_head = nn.Linear(hidden, 4)
        for head in (self.score_head, self.box_head):
            nn.init.zeros_(head.weight)
            nn.init.zeros_(head.bias)

    def initial_state(self, frame: FrameCandidates) -> SlotState:
        b, k = frame.boxes.shape[:2]
        zeros = frame.boxes.new_zeros(b, k, self.cell.hidden_size)
        return SlotState(boxes=frame.boxes.detach(), hidden=zeros, cell=zeros)

    def _inputs(self, frame: FrameCandidates) -> Tensor:
        b, k = frame.boxes.shape[:2]
        parts = []
        if self.uses_detections:
            height, width = frame.image_size
            scale = frame.boxes.new_tensor([width, height, width, height])
            parts += [frame.boxes / scale, frame.scores]
        if self.uses_features:
            pooled = frame.features.mean(dim=(2, 3))                          # (B, Cf)
            parts.append(self.global_proj(pooled)[:, None].expand(b, k, -1))
            reduced = self.roi_reduce(frame.features)                         # (B, Fd, h, w)
            rois = roi_align(reduced, list(frame.boxes.unbind(0)), self.roi_size,
                             spatial_scale=1.0 / frame.stride, aligned=True)  # (B*K, Fd, r, r)
            parts.append(self.roi_proj(rois.flatten(1)).view(b, k, -1))
        return torch.cat(parts, dim=-1)

    def forward(self, frame: FrameCandidates, state: SlotState | None,
                ) -> tuple[SlotOutput, SlotState]:
        """One frame: refine its candidates given the previous frame's state (None: reset)."""
        b, k = frame.boxes.shape[:2]
        if state is None:
            state = self.initial_state(frame)
            hidden, cell = state.hidden, state.cell
        else:
            hidden, cell = carry_state(state, frame.boxes, self.carry_iou)
        x = self._inputs(frame)
        h, c = self.cell(x.reshape(b * k, -1), (hidden.reshape(b * k, -1),
                                                cell.reshape(b * k, -1)))
        h, c = h.view(b, k, -1), c.view(b, k, -1)
        base = frame.scores.clamp(_EPS, 1 - _EPS)
        logits = torch.logit(base) + self.score_head(h)
        deltas = self.box_head(h)
        boxes = decode_deltas(deltas, frame.boxes)
        output = SlotOutput(boxes=boxes, scores=torch.sigmoid(logits), logits=logits,
                            deltas=deltas)
        return output, SlotState(boxes=boxes.detach(), hidden=h, cell=c)
