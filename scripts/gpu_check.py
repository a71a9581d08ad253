"""One short check of a GPU machine (run by scripts/gpu_check.sh; about 5 minutes on one GPU).

1. Training throughput: ``roadsight detect train`` of squeezenet-v1 at 1248x384, 200 steps of
   batch 20 on frames of the synthetic world, with the speed settings chosen for the GPU
   (mixed precision, channels_last, pinned memory, loader workers); images/s from the training
   loop's own clock (``metrics.csv``) after 20 warm-up steps.
2. Inference: every detect preset at batch 1 (``model(images)`` in eval mode: network, box
   decoding and NMS, random weights) in fp32 and fp16 autocast, frames per second next to the
   document's Table 3.1 / 3.2 FPS on a Titan Xp.

``--device cpu --quick`` runs the same code at a tiny size, to check the script itself on a
machine without a GPU.
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from roadsight.detect.anchors import SQUEEZEDET_ANCHORS
from roadsight.detect.config import load_detect_config
from roadsight.detect.model import build_detector
from roadsight.synth.object_set import write_object_set

PRESETS = ["vgg16", "resnet50", "resnet101", "squeezenet-v1", "squeezenet-v2", "mobilenet",
           "vgg16-2tap", "vgg16-3tap", "squeezenet-v2-2tap", "squeezenet-v2-3tap"]
# FPS on a Titan Xp in the source document (Table 3.1, and 3.2 for the multi-map rows).
DOCUMENT_FPS = {"vgg16": 17.3, "resnet50": 23.5, "resnet101": 20.4, "squeezenet-v1": 56.3,
                "squeezenet-v2": 33.2, "mobilenet": 67.4, "vgg16-3tap": 13.8,
                "squeezenet-v2-3tap": 28.9}


def train_images_per_second(device: str, size: tuple[int, int], steps: int, batch: int,
                            frames: int, work: Path) -> float:
    data = work / "kitti"
    write_object_set(data, frames, seed=0)
    out = work / "train"
    argv = [sys.executable, "-m", "roadsight", "detect", "train", "--config", "squeezenet-v1",
            "--data", str(data), "--out", str(out), "--steps", str(steps), "--batch-size",
            str(batch), "--weights", "none", "--device", device,
            f"model.input_size=[{size[0]},{size[1]}]", "loop.log_every=1", "loop.eval_every=0",
            "data.val_max_frames=2", f"loop.checkpoint_every={steps}"]
    done = subprocess.run(argv, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"detect train failed:\n{done.stderr[-2000:]}")
    with (out / "metrics.csv").open(newline="") as handle:
        rows = [(int(r["step"]), float(r["seconds"])) for r in csv.DictReader(handle)]
    warm = max(1, steps // 10)
    (s0, t0), (s1, t1) = next(r for r in rows if r[0] >= warm), rows[-1]
    return batch * (s1 - s0) / (t1 - t0)


def inference_fps(name: str, device: str, size: tuple[int, int], half: bool,
                  repeats: int) -> float:
    config = load_detect_config(name).model
    config.input_size = [size[0], size[1]]
    if config.anchors is None:  # k-means presets: SqueezeDet's shapes (cost is the count)
        config.anchors = [list(SQUEEZEDET_ANCHORS[i % len(SQUEEZEDET_ANCHORS)])
                          for i in range(config.anchors_k)]
    model = build_detector(config, weights=None).eval().to(device)
    images = torch.rand(1, 3, size[1], size[0], device=device)
    kind = torch.device(device).type

    def once() -> None:
        with torch.no_grad(), torch.autocast(kind, dtype=torch.float16, enabled=half):
            model(images)

    for _ in range(max(2, repeats // 5)):
        once()
    if kind == "cuda":
        torch.cuda.synchronize()
    start = time.perf_counter()
    for _ in range(repeats):
        once()
    if kind == "cuda":
        torch.cuda.synchronize()
    return repeats / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--quick", action="store_true",
                        help="tiny sizes and counts: checks the script, measures nothing")
    args = parser.parse_args()
    if args.device.startswith("cuda") and not torch.cuda.is_available():
        sys.exit("no CUDA device here: run with --device cpu --quick to check the script")
    if args.quick:
        size, steps, batch, frames, repeats = (160, 48), 4, 2, 4, 2
    else:
        size, steps, batch, frames, repeats = (1248, 384), 200, 20, 40, 50
    name = torch.cuda.get_device_name(args.device) if args.device.startswith("cuda") \
        else "CPU"
    print(f"device: {name}; torch {torch.__version__}; input {size[0]}x{size[1]}"
          + ("; QUICK: tiny sizes, the numbers mean nothing" if args.quick else ""))
    with tempfile.TemporaryDirectory(prefix="roadsight-gpu-check-") as folder:
        ips = train_images_per_second(args.device, size, steps, batch, frames, Path(folder))
    print(f"train squeezenet-v1, batch {batch}, {steps} steps, synthetic frames: "
          f"{ips:.1f} images/s")
    print(f"{'preset':<20} {'fp32 FPS':>9} {'fp16 FPS':>9} {'Titan Xp FPS':>13}")
    for preset in PRESETS:
        fp32 = inference_fps(preset, args.device, size, False, repeats)
        fp16 = inference_fps(preset, args.device, size, True, repeats)
        doc = DOCUMENT_FPS.get(preset)
        print(f"{preset:<20} {fp32:9.1f} {fp16:9.1f} {f'{doc:.1f}' if doc else '-':>13}")
    print("FPS: batch 1, model(images) in eval mode (network + box decoding + NMS), random "
          "weights; Titan Xp: the document's Table 3.1 / 3.2 (its own code and GPU).")


if __name__ == "__main__":
    os.environ.setdefault("PYTHONWARNINGS", "ignore")
    main()
