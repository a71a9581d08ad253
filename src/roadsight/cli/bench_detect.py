"""``roadsight bench detect``: detector speed vs torchvision SSDlite and YOLO11n (eager, ONNX)."""

from __future__ import annotations

import click

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}
DEFAULT_PRESETS = ("squeezenet-v1", "squeezenet-v2", "squeezenet-v2-3tap", "mobilenet")


@click.command(context_settings=CONTEXT)
@click.option("--presets", default=",".join(DEFAULT_PRESETS), show_default=True,
              help="Comma-separated presets from configs/detect ('all' for every preset).")
@click.option("--repeats", type=click.IntRange(min=1), default=10, show_default=True,
              help="Timed runs per network and runtime (median reported), after 2 warm-ups.")
@click.option("--int8/--no-int8", default=True, show_default=True,
              help="Also time static INT8 onnxruntime models of our presets.")
@click.option("--calib", type=click.Path(file_okay=False), default=None,
              help="Frames (KITTI root or image folder) to calibrate INT8 on; default: random "
                   "images (timing only, no accuracy).")
@click.option("--peers/--no-peers", default=True, show_default=True,
              help="Time torchvision SSDlite and, if installed, Ultralytics YOLO11n.")
def command(presets: str, repeats: int, int8: bool, calib: str | None, peers: bool) -> None:
    """Batch-1 latency at 1248×384 with random weights: every preset in eager PyTorch and ONNX
    Runtime (fp32, INT8) next to the peers, with ratios to the reference peer."""
    import numpy as np

    from roadsight.detect.bench import format_rows, machine, run_bench
    from roadsight.detect.config import PRESET_DIR

    names = (sorted(p.stem for p in PRESET_DIR.glob("*.yaml")) if presets == "all"
             else [p.strip() for p in presets.split(",") if p.strip()])
    if calib:
        from roadsight.detect.predict import image_sources, read_any_image

        frames = [read_any_image(p) for p in image_sources(calib)[:8]]
    else:
        rng = np.random.default_rng(0)
        frames = [rng.integers(0, 256, size=(375, 1242, 3), dtype=np.uint8) for _ in range(4)]
    rows = run_bench(names, repeats, int8, peers, frames,
                     lambda name: click.echo(f"timing {name} ...", err=True))
    click.echo(f"machine: {machine()}")
    click.echo("batch 1, input 1248x384, random weights, median of "
               f"{repeats} runs; NMS not timed")
    click.echo(format_rows(rows))
